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
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import SnoptSolver, Solve, SolverOptions

GRIPPER = "gripper"
DEFAULT_ANGLE_TOL_RAD = float(np.deg2rad(2.0))
# SNOPT stops here: an infeasible goal (a pose out of reach) otherwise runs for seconds before
# giving up; a feasible one converges in a few tens of major iterations from a nearby seed.
MAJOR_ITERATIONS_LIMIT = 150
# Damped least squares before SNOPT: iterations, damping (rad² per weighted error²), the
# longest joint step of one iteration, the weight of a metre against a radian, and the error
# at which it stops (weighted: 0.01 mm, 0.1 mrad).
DLS_ITERATIONS = 25
DLS_DAMPING = 1e-6
DLS_MAX_STEP_RAD = 0.3
DLS_POSITION_WEIGHT = 10.0
DLS_DONE = 1e-4
# SNOPT pushes arm links this much beyond a goal's arm-link distance when it must push them.
ARM_LINK_SOLVE_MARGIN_M = 0.002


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
    # The arm's links (not the gripper, not the held object) keep this from everything.
    arm_link_min_distance_m: float = 0.0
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


def solve_ik(scene, goal: IkGoal, seeds_q, snopt: bool = True) -> IkResult:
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
                q_try = _solve_dls(scene, goal, q_all, arm, seed, lower, upper)
                if q_try is None and not snopt:
                    if best is None:
                        best = (np.inf, IkResult(seed, False, attempt, np.nan,
                                                 f"goal '{goal.name}': damped least squares "
                                                 "did not converge"))
                    continue
                if q_try is None:
                    # Without the clearance constraint first (several times cheaper): most
                    # goals are clear as solved; only those that are not are solved again.
                    q_try = _solve_constrained(scene, goal, q_all, arm, seed, 0.0)
                # Whole turns of a joint that can turn more than once are the same pose:
                # keep the one nearest the first seed (the previous waypoint), or a straight
                # line's next step may be a full turn of the wrist.
                q_try[arm] = nearest_turn(q_try[arm], seeds[0], lower, upper)
                plant.SetPositions(ctx, q_try)
                clearance, arm_clearance = scene.clearances_m()
                # A pose missed without the clearance constraint is not reached with it: the
                # constrained solves (1.5-2.3 s each for an unreachable orientation, against
                # ~10 ms for a reachable one) are kept for solutions that only lack clearance.
                excess = _measure(scene, goal)
                posed = max(excess.values(), default=-1.0) <= 1e-6
                if (snopt and posed and goal.min_distance_m > 0
                        and clearance < goal.min_distance_m):
                    with scene.drake_filtered():
                        q_try = _solve_constrained(scene, goal, q_all, arm, q_try[arm],
                                                   goal.min_distance_m)
                    plant.SetPositions(ctx, q_try)
                    clearance, arm_clearance = scene.clearances_m()
                    excess = _measure(scene, goal)
                if snopt and posed and arm_clearance < goal.arm_link_min_distance_m:
                    # The arm's links alone pushed away (the hand may have to be closer), a
                    # little farther than needed: the path between the goals keeps it too.
                    with scene.drake_filtered(arm_links_only=True):
                        q_try = _solve_constrained(
                            scene, goal, q_all, arm, q_try[arm],
                            goal.arm_link_min_distance_m + ARM_LINK_SOLVE_MARGIN_M)
                    plant.SetPositions(ctx, q_try)
                    clearance, arm_clearance = scene.clearances_m()
                    excess = _measure(scene, goal)
                worst_name, worst = max(excess.items(), key=lambda kv: kv[1], default=("", -1.0))
                q_arm = q_try[arm]
                in_limits = bool(np.all((q_arm >= lower - 1e-6) & (q_arm <= upper + 1e-6)))
                arm_clear = arm_clearance >= goal.arm_link_min_distance_m - 1e-4
                if (worst <= 1e-6 and clearance >= goal.min_distance_m - 1e-4 and in_limits
                        and arm_clear):
                    return IkResult(q_try[arm], True, attempt, clearance, errors=excess)
                if not in_limits:
                    reason = "a joint limit is exceeded"
                elif worst > 1e-6:
                    reason = f"{worst_name} misses its tolerance by {worst * 1e3:.1f} mm/mrad"
                elif not arm_clear:
                    reason = (f"an arm link is {arm_clearance * 1e3:.1f} mm from something < "
                              f"{goal.arm_link_min_distance_m * 1e3:.1f} mm")
                else:
                    reason = (f"clearance {clearance * 1e3:.1f} mm < "
                              f"{goal.min_distance_m * 1e3:.1f} mm")
                score = max(worst, goal.min_distance_m - clearance,
                            goal.arm_link_min_distance_m - arm_clearance)
                if best is None or score < best[0]:
                    best = (score, IkResult(q_try[arm], False, attempt, clearance,
                                            f"goal '{goal.name}': {reason}", excess))
    finally:
        plant.SetPositions(ctx, q_all)
    result = best[1]
    return IkResult(result.q, False, len(seeds), result.clearance_m,
                    result.reason + f" (best of {len(seeds)} seeds)", result.errors)


def nearest_turn(q, reference, lower, upper) -> np.ndarray:
    """``q`` with each joint moved by whole turns (2π, within [lower, upper]) as near as it
    can get to ``reference``: the same pose of the arm."""
    q = np.asarray(q, dtype=float).copy()
    turns = np.round((np.asarray(reference, dtype=float) - q) / (2 * np.pi))
    shifted = q + 2 * np.pi * turns
    ok = (shifted >= lower) & (shifted <= upper)
    q[ok] = shifted[ok]
    return q


def _pose_errors(scene, goal: IkGoal, arm_cols):
    """Stacked, weighted pose errors (world frame: position, rotation vector, axis turn) of
    the goal at the scene's current positions, and their Jacobian in the arm's angles.

    Positions are weighted ``DLS_POSITION_WEIGHT`` per metre against radians; the errors are
    toward each goal's nominal point, rotation and direction (its tolerance's centre)."""
    plant, ctx = scene.plant, scene.plant_context
    W = plant.world_frame()
    errors, rows = [], []
    for p in goal.points:
        frame = _frame(scene, p.frame)
        p_FQ = np.asarray(p.p_FQ, dtype=float)
        p_WQ = frame.CalcPoseInWorld(ctx).multiply(p_FQ)
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kQDot, frame, p_FQ,
                                                    W, W)
        errors.append(DLS_POSITION_WEIGHT * (np.asarray(p.p_WQ, dtype=float) - p_WQ))
        rows.append(DLS_POSITION_WEIGHT * J[:, arm_cols])
    for o in goal.orientations:
        frame = _frame(scene, o.frame)
        R_WF = frame.CalcPoseInWorld(ctx).rotation()
        aa = (RotationMatrix(o.R_WF) @ R_WF.inverse()).ToAngleAxis()
        errors.append(aa.angle() * aa.axis())
        rows.append(_angular_jacobian(plant, ctx, frame)[:, arm_cols])
    for a in goal.axes:
        frame = _frame(scene, a.frame)
        u = frame.CalcPoseInWorld(ctx).rotation().matrix() @ np.asarray(a.a_F, dtype=float)
        u /= np.linalg.norm(u)
        b = np.asarray(a.b_W, dtype=float) / np.linalg.norm(a.b_W)
        c = np.cross(u, b)
        angle = np.arctan2(np.linalg.norm(c), u @ b)
        w = c / np.linalg.norm(c) * angle if np.linalg.norm(c) > 1e-12 else np.zeros(3)
        # A turn about u itself does not change the axis: drop that row's direction.
        P = np.eye(3) - np.outer(u, u)
        errors.append(P @ w)
        rows.append(P @ _angular_jacobian(plant, ctx, frame)[:, arm_cols])
    return np.concatenate(errors), np.vstack(rows)


def _angular_jacobian(plant, ctx, frame):
    W = plant.world_frame()
    return plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kQDot, frame, np.zeros(3),
                                             W, W)[:3]


def _solve_dls(scene, goal: IkGoal, q_all, arm, seed, lower, upper):
    """Damped least-squares steps (minimum-norm, so the arm stays near the seed) from
    ``seed`` toward the goal's nominal pose, within the joint limits; the full positions, or
    None when they do not meet every tolerance and limit after ``DLS_ITERATIONS``."""
    plant, ctx = scene.plant, scene.plant_context
    arm_cols = np.flatnonzero(arm)
    q = q_all.copy()
    q_arm = np.clip(np.asarray(seed, dtype=float), lower, upper)
    damping = None  # DLS_DAMPING · I, built once (as many rows as the goal's errors)
    for _ in range(DLS_ITERATIONS):
        q[arm] = q_arm
        plant.SetPositions(ctx, q)
        e, J = _pose_errors(scene, goal, arm_cols)
        if np.max(np.abs(e)) < DLS_DONE:
            break
        if damping is None:
            damping = DLS_DAMPING * np.eye(len(e))
        step = J.T @ np.linalg.solve(J @ J.T + damping, e)
        longest = np.max(np.abs(step))
        if longest > DLS_MAX_STEP_RAD:
            step *= DLS_MAX_STEP_RAD / longest
        q_arm = np.clip(q_arm + step, lower, upper)
    q[arm] = q_arm
    plant.SetPositions(ctx, q)
    excess = _measure(scene, goal)
    if max(excess.values(), default=-1.0) > 1e-6:
        return None
    return q


def _solve_constrained(scene, goal: IkGoal, q_all, arm, seed, min_distance_m) -> np.ndarray:
    """SNOPT on the goal's constraints from ``seed``; ``min_distance_m`` > 0: with a minimum
    distance between every pair the scene's SceneGraph filters leave in."""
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
    if min_distance_m > 0:
        ik.AddMinimumDistanceLowerBoundConstraint(min_distance_m, 0.02)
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
