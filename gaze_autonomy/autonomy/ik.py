"""Goal configurations by Drake InverseKinematics, tried from several seeds.

An ``IkGoal`` says where points of the gripper's grasp frame ``G`` or of the held object go
(world-frame boxes, with a cost pulling them to a nominal point), how frames are oriented
(a full rotation within a tolerance, or one axis within a cone), how far the robot (with the
held object) must stay from everything else, and which collision pairs the goal touches on
purpose (a lid on its seat). ``solve_ik`` tries the seeds in order and judges each solution by
what it achieves (recomputed on the plant), so a success means every constraint holds; a
failure carries a reason that names the worst violated constraint.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver, Solve, SolverOptions

GRIPPER = "gripper"
DEFAULT_ANGLE_TOL_RAD = float(np.deg2rad(2.0))
# SNOPT stops here: an infeasible goal (a pose out of reach) otherwise runs for seconds before
# giving up; a feasible one converges in a few tens of major iterations from a nearby seed.
MAJOR_ITERATIONS_LIMIT = 150


def _solver_options() -> SolverOptions:
    options = SolverOptions()
    options.SetOption(SnoptSolver.id(), "Major iterations limit", MAJOR_ITERATIONS_LIMIT)
    return options


@dataclass(frozen=True)
class PointGoal:
    """Point ``p_FQ`` of frame ``frame`` ('gripper' or the held object) at ``p_WQ`` ± ``tol_m``
    per axis (a box; ``tol_m`` may be a 3-vector)."""

    frame: str
    p_FQ: tuple
    p_WQ: tuple
    tol_m: object = 0.002


@dataclass(frozen=True)
class OrientationGoal:
    """Frame ``frame``'s rotation R_WF within ``tol_rad`` of ``R_WF`` (3×3)."""

    frame: str
    R_WF: np.ndarray
    tol_rad: float = np.deg2rad(2.0)


@dataclass(frozen=True)
class AxisGoal:
    """Axis ``a_F`` of frame ``frame`` within ``tol_rad`` of world direction ``b_W``."""

    frame: str
    a_F: tuple
    b_W: tuple
    tol_rad: float = np.deg2rad(3.0)


@dataclass(frozen=True)
class IkGoal:
    """A goal configuration: constraints, clearance, pairs in contact on purpose."""

    name: str
    points: tuple = ()
    orientations: tuple = ()
    axes: tuple = ()
    min_distance_m: float = 0.005
    ignore_pairs: tuple = ()
    # Weight of the cost that keeps the solution near the seed (regularises the posture).
    seed_weight: float = 1e-2


@dataclass(frozen=True)
class IkResult:
    q: np.ndarray
    success: bool
    attempts: int
    clearance_m: float
    reason: str = ""
    errors: dict = field(default_factory=dict)


def _frame(scene, name):
    return scene.gripper_frame if name == GRIPPER else scene.bodies[name].body_frame()


def _measure(scene, goal: IkGoal) -> dict:
    """Each constraint's achieved error (m or rad) minus its tolerance (> 0: violated)."""
    ctx = scene.plant_context
    excess = {}
    for k, p in enumerate(goal.points):
        X = _frame(scene, p.frame).CalcPoseInWorld(ctx)
        err = np.abs(X.multiply(np.asarray(p.p_FQ, dtype=float)) - np.asarray(p.p_WQ))
        excess[f"point {k} of {p.frame}"] = float(np.max(err - np.broadcast_to(p.tol_m, 3)))
    for o in goal.orientations:
        R = _frame(scene, o.frame).CalcPoseInWorld(ctx).rotation()
        angle = R.InvertAndCompose(RotationMatrix(o.R_WF)).ToAngleAxis().angle()
        excess[f"orientation of {o.frame}"] = float(angle - o.tol_rad)
    for k, a in enumerate(goal.axes):
        R = _frame(scene, a.frame).CalcPoseInWorld(ctx).rotation().matrix()
        u = R @ np.asarray(a.a_F, dtype=float)
        b = np.asarray(a.b_W, dtype=float)
        angle = np.arccos(np.clip(u @ b / np.linalg.norm(u) / np.linalg.norm(b), -1, 1))
        excess[f"axis {k} of {a.frame}"] = float(angle - a.tol_rad)
    return excess


def solve_ik(scene, goal: IkGoal, seeds_q) -> IkResult:
    """Arm angles meeting ``goal`` in ``scene`` (posed by ``set_snapshot``), or the reason why not.

    Every non-arm position stays where the scene's context has it. Seeds (N, 7) are tried in
    order; each solution is checked on the plant: joint limits, every constraint within its
    tolerance, clearance ≥ ``min_distance_m`` (all pairs the scene keeps, minus
    ``goal.ignore_pairs``). The scene's arm is left where it was.
    """
    plant, ctx = scene.plant, scene.plant_context
    q_all = plant.GetPositions(ctx).copy()
    arm = np.zeros(len(q_all), dtype=bool)
    arm[scene.arm_indices] = True
    lower = plant.GetPositionLowerLimits()[scene.arm_indices]
    upper = plant.GetPositionUpperLimits()[scene.arm_indices]
    best = None
    seeds = np.atleast_2d(np.asarray(seeds_q, dtype=float))
    try:
        with scene.ignoring(goal.ignore_pairs):
            for attempt, seed in enumerate(seeds, start=1):
                # Without the clearance constraint first (several times cheaper): most goals
                # are clear as solved; only those that are not are solved again with it.
                q_try = _solve_constrained(scene, goal, q_all, arm, seed, with_clearance=False)
                plant.SetPositions(ctx, q_try)
                clearance = scene.clearance_m()
                if goal.min_distance_m > 0 and clearance < goal.min_distance_m:
                    q_try = _solve_constrained(scene, goal, q_all, arm, q_try[arm], True)
                    plant.SetPositions(ctx, q_try)
                    clearance = scene.clearance_m()
                excess = _measure(scene, goal)
                worst_name, worst = max(excess.items(), key=lambda kv: kv[1], default=("", -1.0))
                q_arm = q_try[arm]
                in_limits = bool(np.all((q_arm >= lower - 1e-6) & (q_arm <= upper + 1e-6)))
                if worst <= 1e-6 and clearance >= goal.min_distance_m - 1e-4 and in_limits:
                    return IkResult(q_try[arm], True, attempt, clearance, errors=excess)
                if not in_limits:
                    reason = "a joint limit is exceeded"
                elif worst > 1e-6:
                    reason = f"{worst_name} misses its tolerance by {worst * 1e3:.1f} mm/mrad"
                else:
                    reason = (f"clearance {clearance * 1e3:.1f} mm < "
                              f"{goal.min_distance_m * 1e3:.1f} mm")
                score = max(worst, goal.min_distance_m - clearance)
                if best is None or score < best[0]:
                    best = (score, IkResult(q_try[arm], False, attempt, clearance,
                                            f"goal '{goal.name}': {reason}", excess))
    finally:
        plant.SetPositions(ctx, q_all)
    result = best[1]
    return IkResult(result.q, False, len(seeds), result.clearance_m,
                    result.reason + f" (best of {len(seeds)} seeds)", result.errors)


def _solve_constrained(scene, goal: IkGoal, q_all, arm, seed, with_clearance) -> np.ndarray:
    plant, ctx = scene.plant, scene.plant_context
    ik = InverseKinematics(plant, ctx, with_joint_limits=True)
    q = ik.q()
    prog = ik.prog()
    fixed = ~arm
    prog.AddBoundingBoxConstraint(q_all[fixed], q_all[fixed], q[fixed])
    W = plant.world_frame()
    for p in goal.points:
        frame = _frame(scene, p.frame)
        p_WQ = np.asarray(p.p_WQ, dtype=float)
        tol = np.broadcast_to(np.asarray(p.tol_m, dtype=float), 3)
        ik.AddPositionConstraint(frame, np.asarray(p.p_FQ, dtype=float), W, p_WQ - tol, p_WQ + tol)
        ik.AddPositionCost(W, p_WQ, frame, np.asarray(p.p_FQ, dtype=float), 1e3 * np.eye(3))
    for o in goal.orientations:
        frame = _frame(scene, o.frame)
        ik.AddOrientationConstraint(W, RotationMatrix(o.R_WF), frame, RotationMatrix(), o.tol_rad)
        ik.AddOrientationCost(W, RotationMatrix(o.R_WF), frame, RotationMatrix(), 1.0)
    for a in goal.axes:
        frame = _frame(scene, a.frame)
        ik.AddAngleBetweenVectorsConstraint(
            W, np.asarray(a.b_W, dtype=float), frame, np.asarray(a.a_F, dtype=float),
            0.0, a.tol_rad,
        )
    if with_clearance:
        ik.AddMinimumDistanceLowerBoundConstraint(goal.min_distance_m, 0.02)
    prog.AddQuadraticErrorCost(goal.seed_weight * np.eye(7), seed, q[arm])
    guess = q_all.copy()
    guess[arm] = seed
    solution = Solve(prog, guess, _solver_options())
    q_sol = q_all.copy()
    q_sol[arm] = solution.GetSolution(q)[arm]
    return q_sol


def pose_goal(name: str, frame: str, X_WF, p_FQ=(0.0, 0.0, 0.0), tol_m=0.002,
              tol_rad=DEFAULT_ANGLE_TOL_RAD, **kwargs) -> IkGoal:
    """A full pose goal: frame ``frame`` at X_WF (its point p_FQ where X_WF puts it)."""
    X_WF = RigidTransform(np.asarray(X_WF))
    p_WQ = X_WF.multiply(np.asarray(p_FQ, dtype=float))
    return IkGoal(
        name=name,
        points=(PointGoal(frame, tuple(p_FQ), tuple(p_WQ), tol_m),),
        orientations=(OrientationGoal(frame, X_WF.rotation().matrix(), tol_rad),),
        **kwargs,
    )
