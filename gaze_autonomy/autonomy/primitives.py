"""The action primitives as plans: IK goals chained into ruckig trajectories and gripper stages.

``PrimitivePlanner.plan(snapshot, request)`` turns a (verb, target[, subverb, gaze point])
request and what the executor knows now into a ``Plan``: an ordered list of ``Stage``s (a
joint trajectory, a gripper close that must end in a grasp, a release) and the
``PostCondition`` that says, in the simulated world, whether the primitive did what it is for.
A request that is not allowed (a reach with a full gripper, a pair not in the affordance
table, a goal IK cannot reach, a set-down spot off the table) gives a ``Refusal`` with its
reason and no motion; planning never raises for bad input.

The primitives (see autonomy/README.md for the geometry and why):
- reach: transit to a pre-grasp 8 cm back along the grasp frame's approach axis, approach
  along it, close, grasp.  Post-condition: the target is held.
- move: lift the held object to a carry height over everything, transit, descend onto the
  goal the affordance table names (spoon bowl into a container, pour point over a mouth, lid
  above its seat, nozzle facing a target).  Post-condition: held, within 1 cm / 10° of the goal.
- set down: the free table spot nearest the gaze point, upright, 3 mm above the top; release;
  retreat.  Post-condition: upright on the table within 2 cm of the spot, released.
- manipulate: stir (circles inside the container), scoop (dip, drag, lift), drop (roll the
  spoon over and back), pour (tilt about the pour point and return), spray (tilt the nozzle
  onto the target and return), open/unscrew (twist, lift), lift, close/insert/screw (lower
  onto the seat, twist, release when the lid stays).
"""

import time
from dataclasses import dataclass, field, replace

import numpy as np

from gaze_autonomy.autonomy import geometry as geo
from gaze_autonomy.autonomy import kinematics
from gaze_autonomy.autonomy.config import AffordanceTable, ExecutorConfig
from gaze_autonomy.autonomy.ik import (
    DEFAULT_ANGLE_TOL_RAD,
    GRIPPER,
    IkGoal,
    pose_goal,
    solve_ik,
)
from gaze_autonomy.autonomy.postconditions import AIM_TOL_M
from gaze_autonomy.autonomy.trajectory import (
    JointLimits,
    JointPath,
    JointState,
    JointTrajectory,
    PlanningError,
    braking_velocity_bound,
    gen3_planning_limits,
    plan_joint_path,
    retime_for_tool_speed,
)
from gaze_autonomy.autonomy.world import PlanningWorld, WorldSnapshot
from gaze_autonomy.errors import allowed
from gaze_autonomy.scene.arm import GRIPPER_STROKE_M, JERK_RAMP_TIME_S
from gaze_autonomy.scene.catalogue import (
    DONE_IN_PLACE,
    GRIPPER_FINGER_THICKNESS_M,
    GRIPPER_FINGERTIP_BEYOND_PINCH_M,
    GRIPPER_MAX_OPENING_M,
    SPRAY_PIVOT_HEIGHT_M,
    SUPPORT_SURFACE_NAME,
    TABLE_TOP_SIZE_M,
    object_spec,
)

VERBS = ("reach", "move", "set_down", "manipulate")
TABLE = SUPPORT_SURFACE_NAME

PRE_GRASP_M = 0.08           # pre-grasp distance back along the approach axis
# ... and nearer ones where the arm cannot reach that far back (a cap low on the table).
PRE_GRASP_CANDIDATES_M = (PRE_GRASP_M, 0.05)
# Orientation tolerances of the pre-grasp and approach (vias) and of the grasp itself (the
# grasp controller attaches within 20°; the approach converges on the frame).
PRE_GRASP_TOL_RAD = np.deg2rad(5.0)
GRASP_TOL_RAD = np.deg2rad(3.0)
# ... and where no approach meets that, one within this (still well inside the controller's
# 20°): the spray bottle turned 12.7° by the cap's unscrew could be grasped 3.15° off its
# frame at best, and every reach for it was refused by 2.7 mrad (cleaning sponge, intent,
# operator seed 9).
GRASP_LOOSE_TOL_RAD = np.deg2rad(6.0)
TRANSIT_RISE_M = 0.12       # a reach transit's detour height when the direct line fails
# ... and where 12 cm up does not clear what stands on the way (a 24 cm pitcher between a lid
# set down behind it and the spoon: the fingers grazed its rim between the vias), the detour at
# the grasp frame this far above the tallest object near the way: the fingertips (2.5 cm
# beyond G) and the fingers' half width when the gripper is tilted; then the whole gripper
# (every part of it is within 0.131 m of G).
TRANSIT_OVER_TOP_M = (0.06, 0.135)
# An object counts as near the way when its footprint comes this close to the straight line.
TRANSIT_NEAR_M = 0.06
# Tolerances of the via poses of a transit (only where it ends matters).
VIA_TOL_M = 0.02
VIA_TOL_RAD = np.deg2rad(15.0)
GOAL_TOL_RAD = np.deg2rad(1.0)  # orientation tolerance of a carried object's goal pose
CARRY_MARGIN_M = 0.05        # carried object's lowest point above the tallest other object
TRANSIT_CLEARANCE_M = 0.008  # IK clearance of transit goals
CONTACT_CLEARANCE_M = 0.0005  # IK clearance of goals next to what they touch
PATH_PENETRATION_M = 0.001   # a sampled path deeper than this into anything is refused
# Collision checks along a path: wherever a joint has moved this far since the last check
# (at the planner's fastest joint, 0.44 rad/s, every 68 ms; the tool moves <= ~24 mm), from
# samples this far apart in time. Only the first spacing: where two points' clearances
# cannot vouch for the motion between them (``_motion_bound_m``) the stretch is halved
# until they do. 0.015 checked twice the points in free space; 0.03 gives the three
# scripts' dry runs the same plans (one reach's deepest touch found differs, -0.37 against
# -0.03 mm, both allowed) at a median plan ~15-25 % cheaper; 0.045 and 0.06 cost more in
# all, the wider query each point then needs (docs/studies/planning_time/dry_runs.py).
PATH_CHECK_STEP_RAD = 0.03
# The most any joint may turn between consecutive IK points of a line (points 5 mm - 5 cm or
# ≤ 15° apart): the three scenarios' dry runs turn a joint at most 0.66 rad between points;
# a point solved from another seed on another branch jumped 3.5 rad (the spray bottle's reach)
# and 4.4 rad (the cap's insert), a swing of the whole arm between two points of a straight
# line. A continuous joint at the end of its ±2π range may unwind a whole turn (within this of
# it) while the gripper is empty: the wrist spins once in a transit (7.2 rad in the bottle's
# reach), which the path check sees; holding something, it would swing the object round.
CHAIN_MAX_STEP_RAD = 1.0
# The largest joint step between consecutive IK points of a twist on the seat (every
# SEATED_TWIST_STEP_RAD), and of that twist in a seating check: the scripts' screw and unscrew
# step at most 0.086 rad. In the closed loop's cleaning sponge (recogniser, tracker dropout,
# operator seed 1) the cap went over the bottle with joint 7 0.13 rad from its -2π bound:
# the seating check's 2° points then swung joints 2, 3 and 6 by up to 0.43 rad at a time
# (within CHAIN_MAX_STEP_RAD, so passed), the screw from the insert found no such way, its
# chain jumped branch (joint 1 by 3.37 rad), and it was refused 169 times in 430 s.
SEATED_TWIST_MAX_STEP_RAD = 0.25
# A carry's lift keeps the held object's pose this far up at least; above, where the pose
# cannot be kept, within the transit's tolerances (_lift_chain).
LIFT_STRICT_M = 0.06
# A transit by the home posture first rises this much along a line (_transit_via_home).
VIA_HOME_RISE_M = 0.15
# A transit that unwinds the wrist first rises the first of these that clears the hand's
# sweep (_transit_unwound): from the spray bottle's set-down (cleaning sponge, intent, seed 4)
# the wrist's turn 15 cm up passed the hand 39.6 mm into the table; 30 cm up it clears.
UNWIND_RISES_M = (0.30, VIA_HOME_RISE_M, 0.0)
# ...and goes home in joint space: all joints at once, or where that passes into something,
# the pitch joints first (2, 4 and 6, 0-based 1, 3, 5: the arm folds up off the table), then
# the others. Stretched low over the table (the cleaning sponge, seed 1: joint 2 at -1.71 rad,
# joint 6 at its limit) all joints at once passed 61 mm into the table; pitch first, 20 mm clear.
HOME_STAGES = ((), (1, 3, 5))
PATH_SAMPLE_S = 0.02
# Arm links (not the hand) keep this from everything, at IK's goals and along the path
# between them: the safety monitor's 1 mm and a margin for the tracking error between the
# planned and the measured arm. 3 mm was too little: reaching for the cap lying on the table,
# the station's arm lagged its command by 2.2 mm toward the table and a link came 0.8 mm from
# it (a violation; 43726b7, recogniser, cleaning sponge). 6 mm was too much: the closed loop's
# grasp of the spray bottle after the cap's set-down missed its orientation by 0.7 mrad (the
# links pushed 8 mm off), and a screw right after an insert passed 5.8 mm from the bottle.
ARM_LINK_CLEARANCE_M = 0.004
# A path that starts with an arm link nearer than that (the arm's tracking error at the end
# of the last primitive; only then) may not come nearer than where it starts, less
# ARM_LINK_START_SLACK_M (the check points' own spread), and never below ARM_LINK_FLOOR_M
# (the monitor's 1 mm and 1 mm of tracking): the bracelet came to rest 2.96 mm above the
# sponge after the grasp of the cap lying beside it (planned 4 mm), and every lift from
# there was refused ("an arm link passes 3.0 mm from something"; `execute`, cleaning
# sponge: 10 of 16 primitives). Moving away, a tracking lag keeps the link nearer its start.
ARM_LINK_START_SLACK_M = 0.0002
ARM_LINK_FLOOR_M = 0.002
# Transits (free space, the empty gripper) keep the whole robot, the hand included, this far
# from everything (elsewhere the hand may touch what it works with): the closed loop's
# retargeted reach brushed the spray bottle with a finger bar (planned 1.2 mm) and pushed it,
# stalling joint 7 (0.081 rad behind its command, a monitored stop).
TRANSIT_HAND_CLEARANCE_M = 0.005
# Between two check points a robot point moves at most its link frame's displacement plus the
# link's rotation times its reach (m): the Gen3's links reach <= 0.25 m from their frames, the
# bracelet with the gripper 0.22 m, a held object adds <= 0.30 m. A stretch whose check points
# are nearer than the clearance kept plus half that bound is split, until the bound is below
# PATH_REFINE_M: the check points alone (a joint 0.015 rad apart, ~1 cm of the forearm) see a
# close pass only where one of them falls.
LINK_REACH_M = 0.25
HAND_REACH_M = 0.22
HELD_REACH_M = 0.30
PATH_REFINE_M = 0.001
SET_DOWN_LIFT_M = 0.003      # release height of a set-down object above the table top
# IK clearance of the set-down pose (the held object may touch the table).
SET_DOWN_GOAL_CLEARANCE_M = 0.001
# How far from upright a set-down object may be released (it settles onto its feet).
SET_DOWN_TILT_RAD = np.deg2rad(4.0)
SPOT_MARGIN_M = 0.015        # free-spot gap between footprints
# A set-down spot may not take the last way to another object's grasp: the box the open
# gripper sweeps from PRE_GRASP_M (plus the hand back to joint 7's origin) behind a grasp frame
# to its fingertips, seen from above (half-sizes in the grasp frame's x and y: the palm and
# bracelet, the open fingers). The cleaning sponge's spray bottle, set down between the cap
# lying on the table and the robot, left the cap's only (side) grasp without a way in: every
# later reach for the cap was refused (closed loop, recogniser, seed 0: 95 vetoed triggers).
GRASP_CORRIDOR_HALF_M = (0.045, GRIPPER_MAX_OPENING_M / 2 + GRIPPER_FINGER_THICKNESS_M)
# How far a set-down footprint keeps from a way in that it leaves as the object's last: the
# pre-grasp's IK keeps TRANSIT_CLEARANCE_M (8 mm) from everything, and the collision boxes
# reach past the mesh outlines the footprints are (the spray bottle's body box, ~6 mm at its
# corners). Set down 2.5 mm beside the cap's one way in, the bottle took it: the finger bar
# came 4.4 mm into it at every pre-grasp, and every later reach for the cap was refused
# (cleaning sponge, recogniser, tracker dropout, operator seed 0).
CORRIDOR_MARGIN_M = SPOT_MARGIN_M
# Distinct free spots tried (each with every quarter turn of the object that fits there),
# nearest the gaze point first, 4 cm apart: 24 cover the table within ~12 cm of the gaze
# point (the arm may reach an object's upright pose only on one side of it: a cap held from
# behind, low over the table, puts the wrist into whatever stands behind it). All are looked
# at quickly (damped least squares); the nearest SET_DOWN_SNOPT_CANDIDATES again with SNOPT.
SET_DOWN_SPOTS = 24
SET_DOWN_SNOPT_CANDIDATES = 8
SPOT_SPREAD_M = 0.04
# Set-down spots keep joint 7's origin this far inside its reach sphere: at full stretch the
# arm is near its stretched-out singularity, and setting the spray bottle down with the wrist
# 5.8 cm inside the sphere (0.78 m out on the table) the station's controller went unstable
# as the bottle met the table (joint 3 at 1.4 rad/s against a 0.01 rad/s command, 19 safety
# violations; cleaning sponge, dwell trigger, seed 0).
SET_DOWN_REACH_MARGIN_M = 0.08
TABLE_EDGE_MARGIN_M = 0.03
SPOON_DEPTH_BELOW_RIM_M = 0.04
SPOON_TILT_RAD = np.deg2rad(30.0)
STIR_RADIUS_M = 0.010
STIR_CIRCLES = 2
STIR_POINTS_PER_CIRCLE = 8
SCOOP_DEPTHS_M = (0.02, 0.012, 0.006)
# A scoop ends with the bowl lifted this far above where it dipped in (out of the contents;
# the bowl stays inside the container: it went in SPOON_DEPTH_BELOW_RIM_M below the rim).
# Without it, a 6 mm dip (the coffee can's rim leaves no room for more) came back up 8 mm, and
# a person watching saw no scoop (human/world_view.py: SCOOP_SEEN_UP_M).
SCOOP_RISE_M = 0.015
DROP_ROLL_DEG = 45.0
POUR_TILT_RAD = {"pitcher": np.deg2rad(60.0), "spray_bottle": np.deg2rad(75.0)}
POUR_POINT = {"pitcher": ("spout", (-1.0, 0.0, 0.0)), "spray_bottle": ("lid_seat", (1.0, 0, 0))}
POUR_HOLD_S = 0.8
POUR_ABOVE_RIM_M = 0.03
SPRAY_DISTANCES_M = (0.25, 0.20, 0.15)
SPRAY_HOLD_S = 1.0
# The subverb hint that says the recipe has no manipulation of the pair left (refused).
NO_SUBVERB_LEFT = "none"
# A subverb that needs the held object on its seat, and the one that seats it: with the cap
# off its seat, the screw's hint gives the insert first (an insert a wrong trigger did early,
# the cap since taken off again, is needed again: the recipe's screw had been refused for ever).
SEATED_FIRST = {"screw": "insert"}
# How far outside its working place a held object may be for a manipulation to start (m):
# _check_at_target.
AT_TARGET_TOL_M = 0.02
# How far the aimed bottle may turn from facing the target (the spray tilt then aims it).
AIM_TOL_RAD = np.deg2rad(8.0)
ABOVE_SEAT_M = 0.03
TWIST_RAD = np.deg2rad(30.0)
TWIST_STEP_RAD = np.deg2rad(10.0)
# The IK points of a twist on the seat, followed exactly in between (trajectory.PathSegment).
SEATED_TWIST_STEP_RAD = np.deg2rad(2.0)
# The gripper's speed bound on a path followed exactly (a lid on its container's mouth): at the
# planner's full speed (0.22 m/s) the cap's 5 cm lift took 0.93 s, the arm lagged its command
# by 0.024 rad and the cap tilted 1.45° in the hand; at 0.05 m/s, 2.1 s, 0.019 rad and 1.17°.
# In the closed loop's intent run (operator seed 0) the screw turned the bottle 2.3° at full
# speed and 0.01° with the bound (one pair of runs, which part ways at the cap's lift).
SEATED_TOOL_SPEED_M_S = 0.05
UNSCREW_RAD = np.deg2rad(-40.0)
LIFT_OFF_M = 0.05
SEATED_TOL_M = 0.004
# IK tolerances while a lid's skirt or plug is around its container's mouth.
SEATED_IK_TOL_M = 0.0003
SEATED_IK_TOL_RAD = np.deg2rad(0.3)
GRIP_CLOSED_M = 0.0          # commanded width while holding (the fingers squeeze)
CLOSE_TIMEOUT_S = 2.5
RELEASE_TIMEOUT_S = 1.5


@dataclass(frozen=True)
class PrimitiveRequest:
    """What to do: a verb, a target (object name or 'table'), optional subverb and gaze point."""

    verb: str
    target: str
    subverb: str = ""
    gaze_point_W: tuple | None = None


@dataclass
class Stage:
    """One step of a plan: follow a trajectory, or close/open the gripper and wait."""

    label: str
    kind: str  # "motion" | "close" | "release" | "hold"
    trajectory: JointTrajectory | None = None
    gripper_width_m: float = GRIPPER_STROKE_M
    grasp_target: str = ""
    timeout_s: float = 0.0
    retargetable: bool = False
    monitored: bool = False


@dataclass
class PostCondition:
    """What must hold in the simulated world when the primitive ends (see postconditions.py)."""

    kind: str
    obj: str
    target: str = ""
    params: dict = field(default_factory=dict)


@dataclass
class Plan:
    request: PrimitiveRequest
    subverb: str
    held: str
    stages: list
    post: PostCondition
    ik_attempts: int
    min_clearance_m: float
    plan_ms: float = 0.0
    # IK goals posed while planning, and how many of them were solved (candidate goals that
    # could not be reached count as posed and unsolved).
    ik_goals: int = 0
    ik_solved: int = 0

    @property
    def planned_s(self) -> float:
        return sum(s.trajectory.duration for s in self.stages if s.trajectory is not None)


@dataclass
class Refusal:
    request: PrimitiveRequest
    reason: str
    ik_attempts: int = 0
    plan_ms: float = 0.0
    ik_goals: int = 0
    ik_solved: int = 0


class _Refuse(Exception):
    pass


def _tilt_axis(direction_W) -> np.ndarray:
    """The horizontal axis about which a positive turn tips an upright object's top toward
    ``direction_W`` (its horizontal part)."""
    d = np.array([direction_W[0], direction_W[1], 0.0])
    return np.cross((0.0, 0.0, 1.0), d / np.linalg.norm(d))


def executor_limits(config: ExecutorConfig) -> JointLimits:
    """The joint limits the planner keeps to: Kinova's planning set, its velocities scaled by
    ``joint_velocity_fraction``, accelerations capped at ``max_joint_acceleration_rad_s2``
    (jerk keeping its 0.1 s ramp), for the station's controller to track them closely."""
    limits = gen3_planning_limits()
    acceleration = np.minimum(limits.acceleration, config.max_joint_acceleration_rad_s2)
    return replace(limits, velocity=limits.velocity * config.joint_velocity_fraction,
                   acceleration=acceleration,
                   jerk=np.minimum(limits.jerk, acceleration / JERK_RAMP_TIME_S))


class PrimitivePlanner:
    """Plans primitives for one scenario (its planning scenes are built once and reused)."""

    def __init__(self, world: PlanningWorld, affordances: AffordanceTable,
                 config: ExecutorConfig | None = None, limits: JointLimits | None = None,
                 seed: int = 0):
        self.world = world
        self.affordances = affordances
        config = config or ExecutorConfig()
        self.max_tool_speed_m_s = config.max_tool_speed_m_s
        self.limits = limits or executor_limits(config)
        # The joints that may turn more than once (a ±2π range: 1, 3, 5, 7).
        self._turns = (self.limits.position_upper - self.limits.position_lower) > 2 * np.pi
        self.q_home = np.asarray(world.scenario.q_home_rad, dtype=float)
        self.table_z = float(world.scenario.table.xyz[2])
        self.table_center = np.asarray(world.scenario.table.xyz[:2], dtype=float)
        # The perturbation of the last point that ``_seeds`` adds: the same on every call,
        # drawn once (a generator made at each call cost ~30 µs of its ~90, ~25 calls a plan).
        self._seed_perturbation = np.random.default_rng(seed).uniform(-0.5, 0.5, 7)
        self._attempts = self._goals = self._solved = 0
        # Clearances IK measured at its solutions, by (scene, q, pairs ignored): a path
        # through them need not ask SceneGraph again (kept for one plan).
        self._clearances: dict = {}
        # The grasp frames each object can be come in by, per world (``_ways_in``).
        self._ways_in_cache: dict = {}
        # A sphere joint 7's origin never leaves, and where that origin is in the grasp frame
        # (kinematics.reach_sphere): set-down spots beyond it are not tried.
        self.reach_centre_W, self.reach_radius_m, self.p_G_wrist = kinematics.reach_sphere(
            world.scene("").chain, "wrist")
        # The sphere joint 7's origin keeps to for a set-down (SET_DOWN_REACH_MARGIN_M inside).
        self.set_down_reach_m = self.reach_radius_m - SET_DOWN_REACH_MARGIN_M

    # --- public -------------------------------------------------------------------------------
    def plan(self, snapshot: WorldSnapshot, request: PrimitiveRequest):
        """A ``Plan`` for ``request`` from ``snapshot``, or a ``Refusal`` with its reason."""
        start = time.perf_counter()
        self._attempts = self._goals = self._solved = 0
        self._clearances = {}
        try:
            self._check_request(snapshot, request)
            # A lid resting on the held container rides along with it (in the simulation by
            # contact); the planner, which leaves it where it was, does not let it collide.
            riders = [(name, "*") for name in self._riders(snapshot)]
            with self.world.scene(snapshot.held).ignoring(riders), \
                    self.world.scene("").ignoring(riders):
                plan = getattr(self, f"_plan_{request.verb}")(snapshot, request)
        except (_Refuse, PlanningError) as e:
            return Refusal(request, str(e), self._attempts, (time.perf_counter() - start) * 1e3,
                           self._goals, self._solved)
        plan.ik_attempts, plan.ik_goals, plan.ik_solved = (self._attempts, self._goals,
                                                           self._solved)
        plan.plan_ms = (time.perf_counter() - start) * 1e3
        return plan

    def _riders(self, snapshot):
        """Lids and caps seated on the held object."""
        if not snapshot.held:
            return []
        return [name for name in snapshot.object_poses_W
                if object_spec(name).fits_on == snapshot.held
                and self._seated(snapshot, name, snapshot.held)]

    # --- checks -------------------------------------------------------------------------------
    def _check_request(self, snapshot: WorldSnapshot, request: PrimitiveRequest):
        if request.verb not in VERBS:
            raise _Refuse(f"verb '{request.verb}' is unknown; verbs: {allowed(VERBS)}")
        names = self.world.object_names
        if request.target != TABLE and request.target not in names:
            raise _Refuse(f"target '{request.target}' is not in the scene; targets: "
                          f"{allowed([*names, TABLE])}")
        if not np.all(np.isfinite(snapshot.q)):
            raise _Refuse("the arm state is not finite")
        if snapshot.p_W_head is not None and not np.all(np.isfinite(snapshot.p_W_head)):
            raise _Refuse("the person's head pose is not finite")
        # What is held and the affordance table alone (the executor's trigger conditions on
        # the same rule with ``allowable_only``).
        reason = self.affordances.refusal(request.verb, request.target, snapshot.held, TABLE)
        if reason:
            raise _Refuse(reason)

    # --- building blocks ----------------------------------------------------------------------
    def _seeds(self, q_prev, q_start):
        """IK seeds: the last point, the start, home and a perturbed last point, each once (a
        seed met again is solved again to the same answer: callers often pass the start as
        the last point, or home as both)."""
        q_prev = np.asarray(q_prev, dtype=float)
        seeds = np.vstack([q_prev, q_start, self.q_home, q_prev + self._seed_perturbation])
        first = [k for k in range(len(seeds))
                 if not any(np.array_equal(seeds[k], seeds[j]) for j in range(k))]
        return seeds[first]

    def _ik(self, scene, goal: IkGoal, q_prev, q_start, raise_on_fail=True, snopt=True):
        result = solve_ik(scene, goal, self._seeds(q_prev, q_start), snopt=snopt)
        if result.success:
            self._clearances[self._clearance_key(scene, result.q, goal.ignore_pairs)] = \
                result.clearance_m
        self._attempts += result.attempts
        self._goals += 1
        self._solved += int(result.success)
        if not result.success and raise_on_fail:
            raise _Refuse(f"no IK solution: {result.reason}")
        return result

    def _ik_chain(self, scene, goals, q_start, q_prev=None, max_step_rad=CHAIN_MAX_STEP_RAD):
        """IK of each goal of a line, each seeded by the last solution (the first by
        ``q_prev``, default ``q_start``), then by ``q_start``; refused where a point can only
        be reached on another branch (a joint turning more than ``max_step_rad``)."""
        qs = []
        q_prev = np.asarray(q_start if q_prev is None else q_prev, dtype=float)
        for goal in goals:
            q = self._ik(scene, goal, q_prev, q_start).q
            step = np.abs(q - q_prev)
            if not scene.held:  # an empty gripper's wrist may unwind a whole turn
                unwound = self._turns & (np.abs(step - 2 * np.pi) <= CHAIN_MAX_STEP_RAD)
                step = np.where(unwound, np.abs(step - 2 * np.pi), step)
            if np.max(step) > max_step_rad:
                j = int(np.argmax(step))
                raise _Refuse(f"the line cannot be followed: at '{goal.name}' joint {j + 1} "
                              f"turns {step[j]:.2f} rad from the point before (> "
                              f"{max_step_rad} rad: another branch)")
            q_prev = q
            qs.append(q)
        return qs

    def _lift_chain(self, scene, held, lift, ignore, q_start):
        """IK of a carry's vertical lift: the object's pose held all the way up; where that
        cannot be followed, straight for the first ``LIFT_STRICT_M`` (off what it stood on or
        in) and above that within the transit's tolerances (``VIA_TOL_M``, ``VIA_TOL_RAD``):
        the closed loop held the spray bottle where every lift kept its orientation only to
        'lift 8' (24 cm up; the orientation then missed by 56-81 mrad), and neither the move to
        the sponge nor a set-down could be planned (cleaning sponge, recogniser, seed 1)."""
        goals = self._pose_goals("lift", held, lift, CONTACT_CLEARANCE_M, ignore)
        try:
            return self._ik_chain(scene, goals, q_start)
        except _Refuse as strict:
            z0 = lift[0][2, 3]
            near = [X for X in lift if X[2, 3] - z0 <= LIFT_STRICT_M + 1e-9]
            far = lift[len(near):]
            if not far:
                raise
            goals = (self._pose_goals("lift", held, near, CONTACT_CLEARANCE_M, ignore)
                     + self._pose_goals("lift (loose)", held, far, CONTACT_CLEARANCE_M,
                                        ignore, tol_m=VIA_TOL_M, tol_rad=VIA_TOL_RAD))
            try:
                return self._ik_chain(scene, goals, q_start)
            except _Refuse:
                raise strict from None

    @staticmethod
    def _pre_grasp_goal(frame, X_pre):
        """The empty gripper at a grasp frame's pre-grasp pose (the transit's clearance)."""
        return pose_goal(f"pre-grasp {frame}", GRIPPER, X_pre,
                         min_distance_m=TRANSIT_CLEARANCE_M, tol_rad=PRE_GRASP_TOL_RAD,
                         arm_link_min_distance_m=ARM_LINK_CLEARANCE_M)

    @staticmethod
    def _grasp_goal(frame, X_WF, tol_rad=GRASP_TOL_RAD):
        """The gripper on a grasp frame (within 1 mm and ``tol_rad``; contact clearance)."""
        return pose_goal(f"grasp {frame}", GRIPPER, X_WF, tol_m=0.001, tol_rad=tol_rad,
                         min_distance_m=CONTACT_CLEARANCE_M,
                         arm_link_min_distance_m=ARM_LINK_CLEARANCE_M)

    def _pose_goals(self, name, frame, poses, min_distance_m, ignore=(), tol_m=0.002,
                    tol_rad=DEFAULT_ANGLE_TOL_RAD):
        return [pose_goal(f"{name} {k}", frame, Xp, tol_m=tol_m, tol_rad=tol_rad,
                          min_distance_m=min_distance_m, ignore_pairs=tuple(ignore),
                          arm_link_min_distance_m=ARM_LINK_CLEARANCE_M)
                for k, Xp in enumerate(poses)]

    def _via_velocities(self, start_q, qs, limits: JointLimits, speed_fraction: float):
        """Finite-difference via velocities through ``qs`` (the arm keeps moving at the vias)."""
        points = np.vstack([start_q, qs])
        vias = []
        for k in range(1, len(points) - 1):
            dq = points[k + 1] - points[k - 1]
            dt = 2.0 * np.max(np.abs(dq) / (speed_fraction * limits.velocity)) + 1e-9
            vias.append(np.clip(dq / max(dt, 1e-3), -0.5 * limits.velocity,
                                0.5 * limits.velocity))
        return np.array(vias).reshape(-1, 7)

    def _trajectory(self, scene, start: JointState, qs, smooth=False, ignore=(),
                    label="motion", transit=False, follow=False, breaks=()):
        """Ruckig through ``qs``, re-timed for the tool speed, checked for penetration (and,
        a ``transit``, for the hand within ``TRANSIT_HAND_CLEARANCE_M`` of anything).
        ``follow``: the joint path through ``qs`` followed exactly (``JointPath``, at rest at
        the ``qs`` indices in ``breaks``; from rest, else as a chain)."""
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        moving = bool(np.any(start.v != 0.0) or np.any(start.a != 0.0))

        path = None
        if follow and not moving:
            try:  # the splines built once; each re-timing only times them
                path = JointPath(np.vstack([start.q, qs]), [k + 1 for k in breaks])
            except PlanningError:
                pass

        def plan(limits):
            if path is not None:
                try:
                    return path.timed(limits)
                except PlanningError:
                    pass  # its spline passes a joint's limit (or its timing failed): a chain
            vias = (self._via_velocities(start.q, qs, limits, 0.5) if smooth and len(qs) > 1
                    else None)
            return plan_joint_path(start, qs, limits, vias)

        bound = min(self.max_tool_speed_m_s, SEATED_TOOL_SPEED_M_S) if follow else (
            self.max_tool_speed_m_s)
        trajectory, _, _ = retime_for_tool_speed(
            plan, scene.tool_speed_m_s, self.limits, bound, dt_s=0.02, moving_start=moving)
        _, _, v, _ = trajectory.sample(0.02)
        fastest = np.max(np.abs(v), axis=0) / braking_velocity_bound(self.limits)
        if np.max(fastest) > 1.0 + 1e-6:
            joint = int(np.argmax(fastest))
            raise _Refuse(f"{label}: joint_{joint + 1} would move at "
                          f"{np.max(np.abs(v[:, joint])):.2f} rad/s from the current motion "
                          f"(the planner keeps {braking_velocity_bound(self.limits)[joint]:.2f})")
        clearance = self._path_clearance(
            scene, trajectory, qs, ignore, TRANSIT_HAND_CLEARANCE_M if transit else None)
        if clearance < -PATH_PENETRATION_M:
            raise _Refuse(f"{label}: the path passes {-clearance * 1e3:.1f} mm into something")
        return trajectory, clearance

    def _path_clearance(self, scene, trajectory, waypoints, ignore=(), hand_clearance_m=None):
        """The path's clearance: signed distance at its waypoints, and minus the deepest
        penetration found along it; arm links closer than ``ARM_LINK_CLEARANCE_M`` to
        anything refuse it (or than where they start if that is nearer, down to
        ``ARM_LINK_FLOOR_M``), and so does the whole robot closer than ``hand_clearance_m``
        (None: the hand may touch), or than where it starts if that is nearer. The check
        points (``path_check_points``) and, where they are too near for their spacing to
        vouch for the stretch between them (``_motion_bound_m``), points between them."""
        t, q = path_check_points(trajectory, with_times=True)
        need_all = -np.inf if hand_clearance_m is None else hand_clearance_m
        # The pairs in contact on purpose filtered in SceneGraph itself for the whole path
        # (≈ 1 ms to apply and remove): dropped only from the results, a spoon rolled in a mug
        # made every query measure its box pairs with the mug's.
        with scene.ignoring(ignore), scene.drake_filtered():
            bound = self._motion_bound_m(scene, q)
            query_m = (max(ARM_LINK_CLEARANCE_M, hand_clearance_m or 0.0)
                       + 0.5 * float(np.max(bound, initial=0.0)) + PATH_REFINE_M)
            found = [scene.clearances_m(qk, query_m) for qk in q]
            need_all = min(need_all, found[0][0] - PATH_REFINE_M)
            keep_arm = (ARM_LINK_CLEARANCE_M if found[0][1] >= ARM_LINK_CLEARANCE_M
                        else max(found[0][1] - ARM_LINK_START_SLACK_M, ARM_LINK_FLOOR_M))
            worst_all = min(d[0] for d in found)
            worst_arm = min(d[1] for d in found)
            stack = [(t[k], q[k], found[k], t[k + 1], q[k + 1], found[k + 1], bound[k])
                     for k in range(len(q) - 1)]
            keep_all = max(need_all, 0.0)  # no penetration, or the transit's clearance

            def refused():
                return worst_all < keep_all or worst_arm < keep_arm

            while stack and not refused():
                ta, qa, da, tb, qb, db, delta = stack.pop()
                low = 0.5 * delta
                if delta < PATH_REFINE_M or (min(da[0], db[0]) - low >= keep_all
                                             and min(da[1], db[1]) - low >= keep_arm):
                    continue
                tm = 0.5 * (ta + tb)
                qm = trajectory.value(trajectory.start_s + tm).q
                dm = scene.clearances_m(qm, query_m)
                worst_all, worst_arm = min(worst_all, dm[0]), min(worst_arm, dm[1])
                b1, b2 = self._motion_bound_m(scene, np.vstack([qa, qm, qb]))
                stack += [(ta, qa, da, tm, qm, dm, b1), (tm, qm, dm, tb, qb, db, b2)]
            # The arm links first: a shallow penetration elsewhere (the hand may touch) must
            # not excuse them (it did: a plan passed the forearm 0.25 mm into the mug, a
            # violation in closed loop, since any penetration returned before this check).
            if worst_arm < keep_arm:
                raise _Refuse(f"an arm link passes {worst_arm * 1e3:.1f} mm from something (the "
                              f"links keep {keep_arm * 1e3:.1f} mm)")
            if worst_all < min(need_all, 0.0):
                raise _Refuse(f"the path passes {-worst_all * 1e3:.1f} mm into something")
            if worst_all < need_all:
                raise _Refuse(f"the robot passes {worst_all * 1e3:.1f} mm from something (a "
                              f"transit keeps {hand_clearance_m * 1e3:.0f} mm)")
            if worst_all < 0.0:
                return worst_all
            return min(self._waypoint_clearance(scene, qk, ignore) for qk in waypoints)

    @staticmethod
    def _motion_bound_m(scene, q) -> np.ndarray:
        """(N-1,) a bound on how far any point of the robot (and of what it holds) moves
        between consecutive joint positions ``q`` (N, 7): per link, its frame's displacement
        plus its rotation angle times its reach."""
        _, X_WC = kinematics.link_poses(scene.chain, q)
        p, R = X_WC[:, :, :3, 3], X_WC[:, :, :3, :3]
        moved = np.linalg.norm(np.diff(p, axis=0), axis=2)  # (N-1, 7)
        cos = (np.einsum("nkij,nkij->nk", R[:-1], R[1:]) - 1.0) / 2.0
        turned = np.arccos(np.clip(cos, -1.0, 1.0))
        reach = np.full(7, LINK_REACH_M)
        reach[-1] = HAND_REACH_M + (HELD_REACH_M if scene.held else 0.0)
        return np.max(moved + turned * reach, axis=1)

    def _clearance_key(self, scene, q, ignore):
        return id(scene), np.asarray(q, dtype=float).tobytes(), tuple(ignore)

    def _waypoint_clearance(self, scene, q, ignore):
        """The clearance at a waypoint (IK's measurement when it solved it, with the same
        pairs ignored; else a query)."""
        known = self._clearances.get(self._clearance_key(scene, q, ignore))
        return known if known is not None else scene.clearance_m(q)

    def _carry_z_offset(self, snapshot: WorldSnapshot, held: str, R_WO, p_from, p_to) -> float:
        """Height the held object's origin must have to clear the objects near its way from
        ``p_from`` to ``p_to`` (world xy)."""
        r_held = geo.footprint_radius_m(held)
        a, b = np.asarray(p_from[:2]), np.asarray(p_to[:2])
        tops = [self.table_z]
        for n, X in snapshot.object_poses_W.items():
            if n == held:
                continue
            c = X[:2, 3]
            u = np.clip((c - a) @ (b - a) / max((b - a) @ (b - a), 1e-12), 0.0, 1.0)
            if np.linalg.norm(a + u * (b - a) - c) <= geo.footprint_radius_m(n) + r_held + 0.03:
                tops.append(geo.highest_z(n, X))
        return max(tops) + CARRY_MARGIN_M - geo.lowest_z(held, geo.X(R_WO))

    def _carry(self, scene, snapshot, start: JointState, X_WO_goal, ignore_start=(),
               ignore_goal=(), goal_clearance=TRANSIT_CLEARANCE_M, goal_tol_rad=GOAL_TOL_RAD,
               q_goal=None):
        """Lift the held object, transit above the goal, descend onto it: stages and clearance.

        Straight lines throughout (IK every 2-5 cm, each seeded by the last one). ``q_goal``:
        the goal's IK solution when the caller has it already.
        """
        held = snapshot.held
        X_WO = scene.X_WO(held, snapshot.q)
        way = (X_WO[:3, 3], X_WO_goal[:3, 3])
        z_carry = max(self._carry_z_offset(snapshot, held, X_WO[:3, :3], *way),
                      self._carry_z_offset(snapshot, held, X_WO_goal[:3, :3], *way),
                      X_WO[2, 3], X_WO_goal[2, 3])
        X_lift = X_WO.copy()
        X_lift[2, 3] = z_carry
        X_above = X_WO_goal.copy()
        X_above[2, 3] = z_carry
        # Straight lines all the way (IK every few cm, each seeded by the last): a joint-space
        # transit between far-apart poses can swing the held object through its neighbours.
        lift = geo.interpolate_poses(X_WO, X_lift, 0.03)
        transit = geo.interpolate_poses(X_lift, X_above, 0.05, np.deg2rad(15.0))
        descend = geo.interpolate_poses(X_above, X_WO_goal, 0.02)
        stages, clearances = [], []
        # The goal itself first: an unreachable goal is refused before the way is planned.
        final = self._pose_goals("goal", held, [X_WO_goal], goal_clearance, ignore_goal,
                                 tol_m=0.001, tol_rad=goal_tol_rad)
        if q_goal is None:
            q_goal = self._ik(scene, final[0], start.q, start.q).q
        q_lift = self._lift_chain(scene, held, lift, ignore_start, start.q)
        q_transit = self._ik_chain(scene, self._pose_goals(
            "carry", held, transit[:-1], TRANSIT_CLEARANCE_M, tol_m=VIA_TOL_M,
            tol_rad=VIA_TOL_RAD) + self._pose_goals("above goal", held, transit[-1:],
                                                    TRANSIT_CLEARANCE_M), q_lift[-1])
        q_down = self._ik_chain(scene, self._pose_goals("descend", held, descend[:-1],
                                                        CONTACT_CLEARANCE_M, ignore_goal,
                                                        tol_rad=max(goal_tol_rad,
                                                                    DEFAULT_ANGLE_TOL_RAD)),
                                q_transit[-1])
        # The goal seeded by the descent's last point first: the goal solved from the start
        # can lie on another branch (the wrist turned over), and the last segment then swings
        # the held object through the target to reach it.
        q_down.append(self._ik(scene, final[0], q_down[-1] if q_down else q_transit[-1],
                               q_goal).q)
        state = start
        for label, qs, ignore in (("lift", q_lift, ignore_start), ("transit", q_transit, ()),
                                  ("descend", q_down, ignore_goal)):
            trajectory, c = self._trajectory(scene, state, qs, smooth=True, ignore=ignore,
                                             label=label)
            stages.append(self._motion(label, trajectory))
            clearances.append(c)
            state = trajectory.final
        down = trajectory
        return stages, min(clearances), down.final

    def _motion(self, label, trajectory, **kwargs):
        return Stage(label, "motion", trajectory=trajectory, gripper_width_m=GRIP_CLOSED_M,
                     **kwargs)

    def _start_state(self, snapshot):
        return JointState(np.asarray(snapshot.q, dtype=float), np.asarray(snapshot.v, dtype=float),
                          np.asarray(snapshot.a, dtype=float))

    # --- reach --------------------------------------------------------------------------------
    def _plan_reach(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> Plan:
        target = request.target
        scene = self.world.posed(snapshot)
        start = self._start_state(snapshot)
        X_WO = snapshot.object_poses_W[target]
        reasons = []
        candidates = [(frame, back) for frame in geo.grasp_frame_names(target)
                      for back in PRE_GRASP_CANDIDATES_M]
        for frame, back in candidates:
            X_WF = X_WO @ geo.frame_in_object(target, frame)
            X_pre = X_WF @ geo.X(p=(0.0, 0.0, -back))
            try:
                # The pre-grasp itself first: an unreachable one is refused at once.
                self._ik(scene, self._pre_grasp_goal(frame, X_pre), snapshot.q, snapshot.q)
                transit, c1 = self._reach_transit(scene, snapshot, start, X_pre, frame)
                try:
                    approach_traj, c2 = self._approach(scene, transit.final, X_pre, X_WF, frame)
                except _Refuse as e:
                    # A straight transit may leave a continuous joint wound to its limit
                    # (joint 5 at 2π), where the grasp cannot be met: by the home posture,
                    # or unwound, the approach starts with room to turn (closed loop,
                    # cleaning sponge, the cap set down beside the bottle).
                    transit, c1, approach_traj, c2 = self._approach_unwound(
                        scene, snapshot, start, X_pre, X_WF, frame, e,
                        by_home=self._by_home(transit))
            except _Refuse as e:
                reasons.append(f"{frame}: {e}")
                continue
            stages = [
                Stage("transit", "motion", transit, GRIPPER_STROKE_M, retargetable=True),
                Stage("approach", "motion", approach_traj, GRIPPER_STROKE_M),
                Stage("close", "close", None, GRIP_CLOSED_M, grasp_target=target,
                      timeout_s=CLOSE_TIMEOUT_S),
            ]
            return Plan(request, "", "", stages, PostCondition("grasped", target), 0,
                        min(c1, c2))
        raise _Refuse(f"reach {target}: " + "; ".join(reasons))

    def _approach_unwound(self, scene, snapshot, start, X_pre, X_WF, frame, refused,
                          by_home=False):
        """Transit and approach where the approach from the transit first planned was
        ``refused``: by the first of ``_transit_via_home`` (unless that transit went
        ``by_home``) and ``_transit_unwound`` whose approach can be followed. Transit, its
        clearance, approach, its clearance."""
        reasons = [str(refused)]
        routes = (("via home", self._transit_via_home), ("unwound", self._transit_unwound))
        for name, route in routes[1:] if by_home else routes:
            try:
                transit, c1 = route(scene, snapshot, start, X_pre, frame)
                return (transit, c1) + self._approach(scene, transit.final, X_pre, X_WF, frame)
            except _Refuse as e:
                reasons.append(f"{name}: {e}")
        raise _Refuse("; ".join(reasons))

    def _approach(self, scene, at_pre: JointState, X_pre, X_WF, frame):
        """From the pre-grasp along the grasp frame's axis onto the grasp (IK every 2 cm,
        the grasp itself within GRASP_TOL_RAD). Trajectory and clearance."""
        line = geo.interpolate_poses(X_pre, X_WF, 0.02)
        vias = self._ik_chain(scene, self._pose_goals(
            f"approach {frame}", GRIPPER, line[:-1], CONTACT_CLEARANCE_M,
            tol_rad=PRE_GRASP_TOL_RAD), at_pre.q)
        last = vias[-1] if vias else at_pre.q
        strict = None
        for tol in (GRASP_TOL_RAD, GRASP_LOOSE_TOL_RAD):  # the loose one where strict fails
            try:
                grasp = self._ik_chain(scene, [self._grasp_goal(frame, X_WF, tol)], at_pre.q,
                                       q_prev=last)
            except _Refuse as e:
                strict = strict or e
                continue
            return self._trajectory(scene, at_pre, vias + grasp, smooth=True, label="approach")
        raise strict

    def _by_home(self, trajectory) -> bool:
        """Whether ``trajectory`` rests at the home posture on its way (_transit_via_home)."""
        return any(np.allclose(seg.at_time(seg.duration)[0], self.q_home, atol=1e-9)
                   for seg in trajectory.segments)

    def _reach_transit(self, scene, snapshot, start, X_pre, frame):
        """To the pre-grasp along straight lines of the gripper (IK every 5 cm, each seeded by
        the last, so the elbow keeps its side and clears the person's head): directly, or
        where that line cannot be followed, up 12 cm, over, and down onto it; or, where that
        is not high enough for what stands on the way, over it (``TRANSIT_OVER_TOP_M``)."""
        try:
            return self._line_routes(scene, snapshot, start, X_pre, frame)
        except _Refuse as e:
            reasons = [str(e)]
        for name, route in (("via home", self._transit_via_home),
                            ("unwound", self._transit_unwound)):
            try:
                return route(scene, snapshot, start, X_pre, frame)
            except _Refuse as e:
                reasons.append(f"{name}: {e}")
        raise _Refuse("transit: " + "; ".join(reasons))

    def _line_routes(self, scene, snapshot, start, X_pre, frame):
        """The straight routes of ``_reach_transit`` from ``start``: the first that can be
        followed, or a refusal with each one's reason. Trajectory and clearance."""
        X_now = scene.X_WG(start.q)
        routes = [[X_now, X_pre]]
        for z_over in self._transit_over_heights(snapshot, X_now[:3, 3], X_pre[:3, 3]):
            up_now, up_pre = X_now.copy(), X_pre.copy()
            up_now[2, 3] = max(X_now[2, 3] + TRANSIT_RISE_M, z_over)
            up_pre[2, 3] = max(X_pre[2, 3] + TRANSIT_RISE_M, z_over)
            routes.append([X_now, up_now, up_pre, X_pre])
        reasons = []
        for corners in routes:
            line = [p for a, b in zip(corners[:-1], corners[1:], strict=True)
                    for p in geo.interpolate_poses(a, b, 0.05, np.deg2rad(15.0))]
            try:
                qs = self._ik_chain(scene, self._transit_goals(frame, line), start.q)
                return self._trajectory(scene, start, qs, smooth=True, label="transit",
                                        transit=True)
            except _Refuse as e:
                reasons.append(str(e))
        raise _Refuse("; ".join(reasons))

    def _transit_goals(self, frame, line):
        """IK goals of a transit along ``line`` (gripper poses): loose vias, then the
        pre-grasp at its end."""
        goals = self._pose_goals(f"transit {frame}", GRIPPER, line[:-1], TRANSIT_CLEARANCE_M,
                                 tol_m=VIA_TOL_M, tol_rad=VIA_TOL_RAD)
        return goals + self._pose_goals(f"pre-grasp {frame}", GRIPPER, line[-1:],
                                        TRANSIT_CLEARANCE_M, tol_rad=PRE_GRASP_TOL_RAD)

    def _unwound(self, q) -> np.ndarray:
        """``q`` with each continuous joint (a ±2π range) more than π from 0 a whole turn
        nearer it: the same gripper pose, with room to turn either way."""
        q = np.array(q, dtype=float)
        wound = self._turns & (np.abs(q) > np.pi)
        q[wound] -= 2 * np.pi * np.sign(q[wound])
        return q

    def _transit_unwound(self, scene, snapshot, start, X_pre, frame):
        """Up the first of ``UNWIND_RISES_M`` that clears, each wound continuous joint a whole
        turn back in joint space (``_unwound``: the gripper comes back to the same pose), then
        the straight routes from there (``_line_routes``). A wrist wound toward 2π by a
        set-down leaves no line to the next pre-grasp on its branch, and the way by home may
        pass the elbow by the person's head: the cap's reach after the spray bottle's
        set-down (cleaning sponge, intent, operator seed 4; joint 5 at 5.44 rad) was refused
        every time, the upper arm 0.1 mm into the head's keep-out on the line from home.
        Trajectory and clearance."""
        if np.array_equal(self._unwound(start.q), start.q):
            raise _Refuse("no joint is wound")
        reasons = []
        for rise in UNWIND_RISES_M:
            try:
                segments, clearances, state = self._rise(scene, start, frame, rise)
                if np.array_equal(self._unwound(state.q), state.q):
                    raise _Refuse("no joint is wound after the rise")
                turn, c_turn = self._trajectory(scene, state, [self._unwound(state.q)],
                                                label="transit unwind", transit=True)
                out, c_line = self._line_routes(scene, snapshot, turn.final, X_pre, frame)
                return (JointTrajectory(segments + turn.segments + out.segments),
                        min(*clearances, c_turn, c_line))
            except _Refuse as e:
                reasons.append(f"rising {rise * 100:.0f} cm: {e}")
        raise _Refuse("; ".join(reasons))

    def _rise(self, scene, start, frame, rise):
        """Up ``rise`` along a line of the empty gripper: segments, clearances, final state."""
        if rise <= 0:
            return [], [], start
        X_now = scene.X_WG(start.q)
        X_up = geo.translated(X_now, (0.0, 0.0, rise))
        qs = self._ik_chain(scene, self._pose_goals(
            f"transit {frame} up", GRIPPER, geo.interpolate_poses(X_now, X_up, 0.05)[1:],
            TRANSIT_CLEARANCE_M, tol_m=VIA_TOL_M, tol_rad=VIA_TOL_RAD), start.q)
        up, c = self._trajectory(scene, start, qs, smooth=True, label="transit up",
                                 transit=True)
        return list(up.segments), [c], up.final

    def _transit_via_home(self, scene, snapshot, start, X_pre, frame):
        """Up ``VIA_HOME_RISE_M`` along a line (or not, where that cannot be followed), back to
        the home posture in joint space (the empty gripper; to rest there), then the straight
        routes from there to the pre-grasp (``_line_routes``: directly, or up and over what
        stands on the way): where no line from the arm's posture can be followed
        without a branch jump (a wrist wound up by a screw, an elbow on the other side), the
        home posture starts one that can. The rise first: from low over the table the
        joint-space way home passed 98.7 mm into it. Trajectory and clearance."""
        reasons = []
        for rise in (VIA_HOME_RISE_M, 0.0):
            try:
                return self._via_home(scene, snapshot, start, X_pre, frame, rise)
            except _Refuse as e:
                reasons.append(f"rising {rise * 100:.0f} cm: {e}")
        raise _Refuse("; ".join(reasons))

    def _via_home(self, scene, snapshot, start, X_pre, frame, rise):
        segments, clearances, state = self._rise(scene, start, frame, rise)
        home, c_home = self._joint_space_home(scene, state)
        segments += home.segments
        clearances.append(c_home)
        out, c_line = self._line_routes(scene, snapshot, home.final, X_pre, frame)
        return JointTrajectory(segments + out.segments), min(*clearances, c_line)

    def _joint_space_home(self, scene, state):
        """To the home posture in joint space from ``state``, by the first of ``HOME_STAGES``
        whose path clears: the joints named first go home alone (to rest), then the others.
        Trajectory and clearance."""
        reasons = []
        for first in HOME_STAGES:
            via = np.array(state.q, dtype=float)
            via[list(first)] = self.q_home[list(first)]
            qs = [via, self.q_home] if first else [self.q_home]
            try:
                return self._trajectory(scene, state, qs, label="transit home",
                                        transit=True)
            except _Refuse as e:
                reasons.append(str(e) if not first else
                               f"joints {', '.join(str(j + 1) for j in first)} first: {e}")
        raise _Refuse("; ".join(reasons))

    def _transit_over_heights(self, snapshot, p_from, p_to) -> list:
        """Heights (world z of the grasp frame) of a transit's detour: -inf (12 cm up from
        both ends is the first), then ``TRANSIT_OVER_TOP_M`` above the tallest object whose
        footprint comes within ``TRANSIT_NEAR_M`` of the straight way, where those are higher
        than the 12 cm detour."""
        a, b = np.asarray(p_from[:2], dtype=float), np.asarray(p_to[:2], dtype=float)
        tops = [self.table_z]
        for name, X in snapshot.object_poses_W.items():
            c = X[:2, 3]
            u = np.clip((c - a) @ (b - a) / max((b - a) @ (b - a), 1e-12), 0.0, 1.0)
            if np.linalg.norm(a + u * (b - a) - c) <= geo.footprint_radius_m(name) + \
                    TRANSIT_NEAR_M:
                tops.append(geo.highest_z(name, X))
        low = min(p_from[2], p_to[2]) + TRANSIT_RISE_M
        return [-np.inf] + [max(tops) + m for m in TRANSIT_OVER_TOP_M if max(tops) + m > low]

    # --- move ---------------------------------------------------------------------------------
    def _plan_move(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> Plan:
        held, target = snapshot.held, request.target
        goal_kind = self.affordances.move_goal(held, target)
        if goal_kind is None:
            raise _Refuse(f"move {held} to {target}: not in the affordance table")
        if goal_kind == "above_seat" and self._seated(snapshot, held, target):
            # Moved "to" its container from its seat, a lid would come off it: that is the
            # opening, not a move (and its post-condition would not be what the world shows).
            raise _Refuse(f"move {held} to {target}: it is on its seat already (an open "
                          "takes it off)")
        scene = self.world.posed(snapshot)
        start = self._start_state(snapshot)
        X_WT = snapshot.object_poses_W[target]
        X_WO_now = scene.X_WO(held, snapshot.q)
        ignore_start = self._resting_pairs(snapshot, held)
        ignore_goal = ()
        reasons = []
        spray = self._spray_target(snapshot, held, target) if goal_kind == "aim_at" else None
        for X_goal in self._move_goal_candidates(goal_kind, snapshot, held, target, X_WT,
                                                 X_WO_now):
            # A bottle aimed at its target sprays next: a goal from which no tilt aims the
            # nozzle at it is no goal (at 15 cm the sponge lay below the 60° tilt: the spray
            # missed it by 94 mm and its post-condition failed; cleaning sponge, seed 1).
            if spray is not None and self._spray_aim(*spray, X_goal)[3] > AIM_TOL_M:
                reasons.append(f"no tilt aims the nozzle at {target} from the goal "
                               f"{np.round(X_goal[:2, 3], 3).tolist()}")
                continue
            try:
                stages, clearance, end = self._carry(
                    scene, snapshot, start, X_goal, ignore_start, ignore_goal,
                    goal_tol_rad=AIM_TOL_RAD if goal_kind == "aim_at" else GOAL_TOL_RAD)
            except _Refuse as e:
                reasons.append(str(e))
                continue
            # A spout over a mouth is for pouring: a goal from which the arm cannot tilt the
            # held object through the pour (a joint at its limit) is no goal.
            if goal_kind == "spout_over" and not self._pour_reachable(scene, held, X_goal,
                                                                      end.q):
                reasons.append(f"the pour's tilt cannot be reached from the goal at yaw "
                               f"{np.rad2deg(geo.yaw_rad(X_goal)):.0f} deg")
                continue
            # A loaded spoon goes in to drop what it carries: a goal from which it cannot be
            # rolled either way is no goal (a spoon set down and grasped again went into the
            # mug where no roll could be reached, and its drop was refused 11 times).
            if (goal_kind == "spoon_into" and snapshot.held_load
                    and not self._drop_reachable(scene, held, target, X_goal, end.q)):
                reasons.append(f"the drop's roll cannot be reached from the goal at yaw "
                               f"{np.rad2deg(geo.yaw_rad(X_goal)):.0f} deg")
                continue
            # A lid above its seat goes on next: a goal from which its lowering (and twist)
            # cannot be followed is no goal (the spray bottle's cap carried over the bottle
            # with the elbow at its limit, -2.56 of ±2.57 rad: the insert was refused twice).
            if goal_kind == "above_seat" and not self._seating_reachable(
                    scene, snapshot, held, target, X_goal, end.q):
                reasons.append(f"the seating cannot be followed from the goal at yaw "
                               f"{np.rad2deg(geo.yaw_rad(X_goal)):.0f} deg")
                continue
            post = PostCondition("held_at", held, target, {"X_WO": X_goal})
            return Plan(request, "", held, stages, post, 0, clearance)
        raise _Refuse(f"move {held} to {target} ({goal_kind}): " + "; ".join(reasons[:3]))

    def _resting_pairs(self, snapshot, held):
        """Pairs the held object touches where it rests now (the table, its container)."""
        pairs = [(held, TABLE)]
        fits_on = object_spec(held).fits_on
        if fits_on and fits_on in snapshot.object_poses_W:
            pairs.append((held, fits_on))
        return tuple(pairs)

    def _move_goal_candidates(self, kind, snapshot, held, target, X_WT, X_WO_now):
        yaw_now = geo.yaw_rad(X_WO_now)
        if kind == "spoon_into":
            r, rim = geo.mouth(target)
            p_bowl = geo.frame_in_object("spoon", "bowl")[:3, 3]
            p_goal = (X_WT @ np.array([0.0, 0.0, rim - SPOON_DEPTH_BELOW_RIM_M, 1.0]))[:3]
            # Spoon hanging bowl-down, tilted toward the arm side, turned in 45° steps.
            for dyaw in np.deg2rad([0, 45, -45, 90, -90, 135, -135, 180]):
                R = geo.Rz(yaw_now + dyaw) @ geo.rotation((0, 1, 0), np.pi / 2 - SPOON_TILT_RAD)
                X_goal = geo.X(R)
                X_goal[:3, 3] = p_goal - R @ p_bowl
                yield X_goal
        elif kind == "spout_over":
            point, _ = POUR_POINT[held]
            p_PO = geo.frame_in_object(held, point)[:3, 3]
            _, rim = geo.mouth(target)
            lift = max(0.0, geo.highest_z(target, X_WT) - X_WT[2, 3]) + POUR_ABOVE_RIM_M
            p_goal = (X_WT @ np.array([0.0, 0.0, 0.0, 1.0]))[:3]
            for dyaw in np.deg2rad([0, 45, -45, 90, -90, 135, -135, 180]):
                R = geo.Rz(yaw_now + dyaw)
                X_goal = geo.X(R)
                X_goal[:3, 3] = p_goal + np.array([0, 0, lift]) - R @ p_PO
                X_goal[2, 3] = max(X_goal[2, 3], X_WT[2, 3] + rim + POUR_ABOVE_RIM_M)
                yield X_goal
        elif kind == "above_seat":
            X_seat = X_WT @ geo.frame_in_object(target, "lid_seat")
            for dyaw in np.deg2rad([0, 30, -30, 60, -60, 90, -90]):
                X_goal = geo.translated(X_seat @ geo.X(geo.Rz(0.0)), (0, 0, ABOVE_SEAT_M))
                X_goal[:3, :3] = geo.Rz(yaw_now + dyaw)
                yield X_goal
        elif kind == "aim_at":
            nozzle_B = self._nozzle_in_held(snapshot, held)
            if nozzle_B is None:
                raise _Refuse(f"move {held} to {target}: the bottle has no sprayer on it")
            _, d_B = nozzle_B
            p_T = X_WT[:3, 3]
            # Around the target at a few distances, the bottle turned so that its nozzle faces
            # the target; those needing the least turn of the bottle (of the wrist) first.
            yaw_b = geo.yaw_rad(X_WO_now)
            candidates = []
            for angle in np.deg2rad(np.arange(0, 360, 45)):
                u = np.array([np.cos(angle), np.sin(angle), 0.0])
                psi = np.arctan2(-u[1], -u[0]) - np.arctan2(d_B[1], d_B[0])
                turn = abs(np.angle(np.exp(1j * (psi - yaw_b))))
                for distance in SPRAY_DISTANCES_M:
                    p = p_T + u * distance
                    if self._on_table(p[:2], TABLE_EDGE_MARGIN_M + 0.03):
                        candidates.append((turn, distance, psi, p))
            for _, _, psi, p in sorted(candidates, key=lambda c: (c[0], -c[1]))[:10]:
                X_goal = geo.X(geo.Rz(psi), (p[0], p[1], self.table_z + 0.04))
                yield X_goal
        else:
            raise _Refuse(f"move goal '{kind}' has no planner")

    def _nozzle_in_held(self, snapshot, held):
        """The sprayer's nozzle point and direction in the held bottle's frame, if it is on it."""
        for name, X_WC in snapshot.object_poses_W.items():
            if object_spec(name).fits_on == held and "nozzle" in object_spec(name).regions:
                X_WB = snapshot.object_poses_W.get(held)
                if X_WB is None or not self._seated(snapshot, name, held, X_WB=X_WB):
                    return None
                X_BC = np.linalg.inv(X_WB) @ X_WC
                X_BN = X_BC @ geo.frame_in_object(name, "nozzle")
                return X_BN[:3, 3], X_BN[:3, 2]
        return None

    def _seated(self, snapshot, lid, container, X_WB=None):
        X_WC = snapshot.object_poses_W[container] if X_WB is None else X_WB
        X_seat = X_WC @ geo.frame_in_object(container, "lid_seat")
        X_lid = snapshot.object_poses_W[lid]
        return np.linalg.norm(X_lid[:3, 3] - X_seat[:3, 3]) <= SEATED_TOL_M

    # --- set down -----------------------------------------------------------------------------
    def _plan_set_down(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> Plan:
        held = snapshot.held
        host = object_spec(held).fits_on
        if host in snapshot.object_poses_W and self._seated(snapshot, held, host):
            return self._set_down_from_seat(snapshot, request, held, host)
        gaze = request.gaze_point_W
        if gaze is None or not np.all(np.isfinite(np.asarray(gaze, dtype=float))):
            raise _Refuse("set_down: no gaze point on the table")
        gaze = np.asarray(gaze, dtype=float)[:2]
        if not self._on_table(gaze, 0.0):
            raise _Refuse(f"set_down: the gaze point {np.round(gaze, 3).tolist()} is off the "
                          "table top")
        scene = self.world.posed(snapshot)
        start = self._start_state(snapshot)
        X_WO_now = scene.X_WO(held, snapshot.q)
        reasons = []
        yaw_now = geo.yaw_rad(X_WO_now)
        spots = self._free_spots(snapshot, held, gaze, yaw_now)
        if not spots:
            raise _Refuse("set_down: no free spot on the table within the arm's reach near "
                          f"the gaze point {np.round(gaze, 3).tolist()}")
        # The goal poses first, quickly (damped least squares from each seed, no SNOPT): the
        # nearest spot whose goal is easy to reach and whose way there can be planned; only
        # when none is, the rest again with SNOPT.
        planned = set()
        for quick in (True, False):
            for k, (spot, yaw) in enumerate(spots):
                if k in planned or (not quick and k >= SET_DOWN_SNOPT_CANDIDATES):
                    continue
                X_goal = geo.X(geo.Rz(yaw), (spot[0], spot[1], self.table_z + SET_DOWN_LIFT_M))
                goal = self._pose_goals("goal", held, [X_goal], SET_DOWN_GOAL_CLEARANCE_M,
                                        ((held, TABLE),), tol_m=0.001,
                                        tol_rad=SET_DOWN_TILT_RAD)[0]
                reached = self._ik(scene, goal, start.q, start.q, raise_on_fail=False,
                                   snopt=not quick)
                if not reached.success:
                    if not quick:
                        reasons.append(f"spot {np.round(spot, 3).tolist()}: {reached.reason}")
                    continue
                planned.add(k)
                try:
                    stages, clearance, end = self._carry(
                        scene, snapshot, start, X_goal, self._resting_pairs(snapshot, held),
                        ((held, TABLE),), goal_clearance=SET_DOWN_GOAL_CLEARANCE_M,
                        goal_tol_rad=SET_DOWN_TILT_RAD, q_goal=reached.q)
                    retreat = self._retreat(scene, end, snapshot)
                except _Refuse as e:
                    reasons.append(f"spot {np.round(spot, 3).tolist()}: {e}")
                    continue
                if not self._graspable_at(snapshot, held, scene.X_WO(held, end.q),
                                          retreat.final.q):
                    reasons.append(f"spot {np.round(spot, 3).tolist()}: the {held} could not "
                                   "be grasped again there")
                    continue
                stages.append(Stage("release", "release", None, GRIPPER_STROKE_M,
                                    timeout_s=RELEASE_TIMEOUT_S))
                stages.append(Stage("retreat", "motion", retreat, GRIPPER_STROKE_M))
                post = PostCondition("placed", held, TABLE,
                                     {"spot_W": spot, "table_z": self.table_z})
                return Plan(request, "", held, stages, post, 0, clearance)
        raise _Refuse(f"set_down: none of the {len(spots)} free (spot, turn) candidates near "
                      "the gaze point could be reached: " + "; ".join(reasons[:3]))

    def _set_down_from_seat(self, snapshot, request, held, host) -> Plan:
        """A set-down of a lid held on its container's seat (a cap grasped where it is screwed
        on, by a wrong reach; an insert vetoed on its way down): lifted straight off the seat
        first (the lift's path), then set down from there. Carried off at once, a screwed
        cap's dip tube was dragged through the bottle's neck (closed loop, cleaning sponge:
        joint 7 0.083 rad behind its command, a monitored stop)."""
        scene = self.world.posed(snapshot)
        start = self._start_state(snapshot)
        stages, post, clearance = self._manipulate_open(scene, snapshot, start, held, host,
                                                        twist=0.0, lift=True, label="lift off")
        off = Plan(request, "", held, stages, post, 0, clearance)
        rest = self._plan_set_down(planned_outcome(self.world, snapshot, off), request)
        return Plan(request, "", held, stages + rest.stages, rest.post, 0,
                    min(clearance, rest.min_clearance_m))

    def _on_table(self, p_xy, margin):
        half = np.asarray(TABLE_TOP_SIZE_M[:2]) / 2 - margin
        return bool(np.all(np.abs(np.asarray(p_xy) - self.table_center) <= half))

    def _wrist_in_object(self, snapshot):
        """Joint 7's origin in the held object's frame (fixed while it is held)."""
        X_OG = np.linalg.inv(snapshot.X_GO) if snapshot.X_GO is not None else np.eye(4)
        return (X_OG @ np.append(self.p_G_wrist, 1.0))[:3]

    def _reach_disc(self, snapshot, held):
        """(centre xy, radius) of the table-top disc outside which the held object cannot be
        set down upright: where joint 7's origin (``_wrist_in_object``, turned with the
        object) stays ``SET_DOWN_REACH_MARGIN_M`` inside its reach sphere for some yaw. None
        if nowhere."""
        v = self._wrist_in_object(snapshot)
        dz = self.table_z + SET_DOWN_LIFT_M + v[2] - self.reach_centre_W[2]
        if abs(dz) >= self.set_down_reach_m:
            return None
        radius = np.sqrt(self.set_down_reach_m**2 - dz**2) + np.hypot(v[0], v[1])
        return self.reach_centre_W[:2], float(radius)

    def _within_reach(self, snapshot, grid_xy, yaw):
        """Per spot: whether joint 7's origin, with the object upright at the spot turned to
        ``yaw``, can be ``SET_DOWN_REACH_MARGIN_M`` inside its reach sphere: the goal's
        tolerances (1 mm, SET_DOWN_TILT_RAD) let it be |v| · SET_DOWN_TILT_RAD + 1 mm away."""
        v = geo.Rz(yaw) @ self._wrist_in_object(snapshot)
        p = np.column_stack([grid_xy, np.full(len(grid_xy), self.table_z + SET_DOWN_LIFT_M)])
        slack = np.linalg.norm(v) * SET_DOWN_TILT_RAD + 0.001
        return (np.linalg.norm(p + v - self.reach_centre_W, axis=1)
                <= self.set_down_reach_m + slack)

    def _graspable_at(self, snapshot, held, X_WO, q_seed) -> bool:
        """Whether ``held``, let go at ``X_WO``, could be reached for again: the pre-grasp of
        one of its grasp frames has an IK solution with the hand empty. A set-down turned
        the spray bottle's cap where no pre-grasp orientation could be met (closed loop,
        cleaning sponge, recogniser, seed 0: "orientation of gripper misses its tolerance by
        75 mrad", refused until the run's end, the cap never screwed on). Solved from the
        home posture as well as from ``q_seed`` (where the arm lets it go): a later reach
        starts elsewhere and seeds from there and from home, and the cap let go at the edge of
        the arm's reach (0.82 m from its base), graspable from the release posture only, was
        refused at every later reach (cleaning sponge, intent, operator seed 4)."""
        released = {**snapshot.object_poses_W, held: X_WO}
        empty = self.world.posed(WorldSnapshot(q_seed, released, p_W_head=snapshot.p_W_head))
        for frame in geo.grasp_frame_names(held):
            X_pre = X_WO @ geo.frame_in_object(held, frame) @ geo.X(p=(0.0, 0.0, -PRE_GRASP_M))
            goal = self._pre_grasp_goal(frame, X_pre)
            if (self._ik(empty, goal, q_seed, q_seed, raise_on_fail=False).success
                    and self._ik(empty, goal, self.q_home, self.q_home,
                                 raise_on_fail=False).success):
                return True
        return False

    def _free_spots(self, snapshot, held, gaze_xy, yaw_now):
        """Free (spot (x, y), yaw) on the table within the arm's reach nearest the gaze point,
        nearest first (each spot with every quarter turn of the object that fits there).

        Footprints are the objects' convex hulls seen from above; a spot is free when the
        held object's footprint there lies on the table (with a margin) and keeps
        ``SPOT_MARGIN_M`` from every other standing object's footprint. Spots the arm cannot
        reach for certain (outside ``_reach_disc``) are not candidates: a gaze point beyond
        reach (the ray past a small held cap met the far end of the table) gives the nearest
        spots that can be reached, not 96 IK failures.
        """
        disc = self._reach_disc(snapshot, held)
        if disc is None:
            return []
        c_reach, r_reach = disc
        hull = geo.hull_2d(geo.hull_vertices(held)[:, :2])
        corridors = self._grasp_corridors(snapshot, held)
        others = [geo.hull_2d((geo.hull_vertices(n) @ X[:3, :3].T + X[:3, 3])[:, :2])
                  for n, X in snapshot.object_poses_W.items() if n != held]
        # The grid is laid around the point within reach nearest the gaze point.
        d_gaze = np.asarray(gaze_xy, dtype=float) - c_reach
        centre = c_reach + d_gaze * min(1.0, r_reach / max(np.linalg.norm(d_gaze), 1e-9))
        offsets = np.arange(-0.25, 0.2501, 0.02)
        grid = np.array([(centre[0] + dx, centre[1] + dy) for dx in offsets for dy in offsets])
        grid = grid[np.linalg.norm(grid - c_reach, axis=1) <= r_reach]
        grid = grid[np.argsort(np.linalg.norm(grid - gaze_xy, axis=1), kind="stable")]
        half = np.asarray(TABLE_TOP_SIZE_M[:2]) / 2 - TABLE_EDGE_MARGIN_M
        yaws = yaw_now + np.array([0.0, np.pi / 2, np.pi, -np.pi / 2])
        # fits[g, j]: the footprint turned by yaws[j] at grid[g] lies on the table and keeps
        # the margin from every other footprint (convex outlines seen from above).
        fits = np.ones((len(grid), len(yaws)), dtype=bool)
        for j, yaw in enumerate(yaws):
            F = hull @ geo.Rz(yaw)[:2, :2].T
            corners = np.abs(grid[:, None] + F[None] - self.table_center)  # (G, H, 2)
            fits[:, j] = np.all(corners <= half, axis=(1, 2)) & self._within_reach(
                snapshot, grid, yaw)
            r_F = np.max(np.linalg.norm(F, axis=1))
            for o in others:
                # Only grid points whose bounding circles come within the margin are measured.
                c_o = o.mean(axis=0)
                r_o = np.max(np.linalg.norm(o - c_o, axis=1))
                near = np.flatnonzero(fits[:, j] & (np.linalg.norm(grid - c_o, axis=1)
                                                    < r_F + r_o + SPOT_MARGIN_M))
                # The footprint at p meets o's outline where p is in o ⊖ F (their Minkowski
                # difference): its gap to o is p's distance from that polygon.
                D = geo.hull_2d((o[:, None] - F[None]).reshape(-1, 2))
                fits[near, j] = geo.polygon_distances(grid[near], D) >= SPOT_MARGIN_M
            for ways in corridors.values():
                # Blocked where the footprint comes within CORRIDOR_MARGIN_M of every one of
                # an object's ways in.
                blocked = np.ones(len(grid), dtype=bool)
                for corridor in ways:
                    D = geo.hull_2d((corridor[:, None] - F[None]).reshape(-1, 2))
                    blocked &= geo.polygon_distances(grid, D) < CORRIDOR_MARGIN_M
                fits[:, j] &= ~blocked
        spots, positions = [], []
        for p, row in zip(grid, fits, strict=True):
            # Spread the candidates: a spot 4 cm from one already taken adds little.
            if not row.any() or any(np.linalg.norm(p - q) < SPOT_SPREAD_M for q in positions):
                continue
            spots += [(p, float(yaw)) for yaw, ok in zip(yaws, row, strict=True) if ok]
            positions.append(p)
            if len(positions) >= SET_DOWN_SPOTS:
                break
        return spots

    def _ways_in(self, snapshot, held) -> dict:
        """Per other object, its grasp frames the empty gripper can come in by as things stand
        (``held`` out of the way): the grasp (within ``GRASP_LOOSE_TOL_RAD``, as a reach may
        take it) and one of the reach's pre-grasps solved from the home posture. The spray
        bottle's far side grasp cannot be reached from the arm's side; counted as a way in,
        it let the cap be set down across the near one, and every later reach for the bottle
        was refused (cleaning sponge, recogniser, operator seed 7: "approach grasp 1:
        clearance -5.0 mm", the gripper's coupling on the cap)."""
        head = None if snapshot.p_W_head is None else np.asarray(snapshot.p_W_head, float)
        key = (held, head.tobytes() if head is not None else b"",
               tuple((n, np.asarray(X, float).tobytes())
                     for n, X in sorted(snapshot.object_poses_W.items()) if n != held))
        if key in self._ways_in_cache:  # the same world: a set-down refused and asked again
            return self._ways_in_cache[key]
        poses = {**snapshot.object_poses_W, held: geo.X(p=(0.0, 0.0, -10.0))}
        empty = self.world.posed(WorldSnapshot(self.q_home, poses, p_W_head=head))
        ways = {}
        for name, X_WO in snapshot.object_poses_W.items():
            if name == held:
                continue
            ways[name] = []
            for frame in geo.grasp_frame_names(name):
                X_WF = X_WO @ geo.frame_in_object(name, frame)
                grasp = self._grasp_goal(frame, X_WF, GRASP_LOOSE_TOL_RAD)
                if not self._ik(empty, grasp, self.q_home, self.q_home,
                                raise_on_fail=False).success:
                    continue
                for back in PRE_GRASP_CANDIDATES_M:  # as the reach tries them
                    pre = self._pre_grasp_goal(frame, X_WF @ geo.X(p=(0.0, 0.0, -back)))
                    if self._ik(empty, pre, self.q_home, self.q_home,
                                raise_on_fail=False).success:
                        ways[name].append(frame)
                        break
        if len(self._ways_in_cache) >= 8:
            self._ways_in_cache.clear()
        self._ways_in_cache[key] = ways
        return ways

    def _grasp_corridors(self, snapshot, held) -> dict:
        """Per other object, the outlines seen from above (convex, (K, 2) each) of the ways
        the open gripper comes in to each of its grasp frames it can come in by
        (``_ways_in``; ``GRASP_CORRIDOR_HALF_M``), where they come lower than ``held``
        standing on the table reaches up."""
        top_z = self.table_z + SET_DOWN_LIFT_M + float(np.ptp(geo.hull_vertices(held)[:, 2]))
        back = PRE_GRASP_M + float(np.linalg.norm(self.p_G_wrist))
        hx, hy = GRASP_CORRIDOR_HALF_M
        box_G = np.array([(x, y, z, 1.0) for x in (-hx, hx) for y in (-hy, hy)
                          for z in (-back, GRIPPER_FINGERTIP_BEYOND_PINCH_M)])
        corridors = {}
        for name, frames in self._ways_in(snapshot, held).items():
            X_WO = snapshot.object_poses_W[name]
            ways = []
            for frame in frames:
                box_W = (X_WO @ geo.frame_in_object(name, frame) @ box_G.T).T[:, :3]
                if np.min(box_W[:, 2]) < top_z:
                    ways.append(geo.hull_2d(box_W[:, :2]))
                else:  # a way in above the held object: it cannot be taken by it
                    ways = []
                    break
            if ways:
                corridors[name] = ways
        return corridors

    def _retreat(self, scene, end: JointState, snapshot):
        X_WG = scene.X_WG(end.q)
        X_back = X_WG @ geo.X(p=(0, 0, -PRE_GRASP_M))
        released = {**snapshot.object_poses_W, snapshot.held: scene.X_WO(snapshot.held, end.q)}
        empty = self.world.posed(WorldSnapshot(end.q, released))
        qs = self._ik_chain(empty, self._pose_goals("retreat", GRIPPER,
                                                    geo.interpolate_poses(X_WG, X_back, 0.02),
                                                    CONTACT_CLEARANCE_M), end.q)
        trajectory, _ = self._trajectory(empty, end, qs, smooth=True, label="retreat")
        return trajectory

    # --- manipulate ---------------------------------------------------------------------------
    def _plan_manipulate(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> Plan:
        held, target = snapshot.held, request.target
        rules = self.affordances.subverbs(held, target)
        if not rules:
            raise _Refuse(f"manipulate {target} holding {held}: not in the affordance table")
        subverb = self._choose_subverb(snapshot, request, rules)
        scene = self.world.posed(snapshot)
        self._check_at_target(scene, snapshot, held, target, subverb)
        start = self._start_state(snapshot)
        method = getattr(self, f"_manipulate_{subverb}")
        stages, post, clearance = method(scene, snapshot, start, held, target)
        return Plan(request, subverb, held, stages, post, 0, clearance)

    def move_comes_first(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> bool:
        """Whether ``request``, a manipulation, needs the held object moved to its target first:
        the affordance table has that move, the subverb the state and hint choose is one that
        works only where the move leaves the object (stir, scoop, drop, pour, spray), and the
        object is not there (``_check_at_target``). False for anything else, and where the
        manipulation would be refused for another reason (no subverb left, an empty spoon):
        those are refused as they are."""
        return self._at_target(snapshot, request) is False

    def subverb_now(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> str:
        """The subverb ``request``, a manipulation, would be planned with now (the hint's
        first the held object's state allows: a drop needs a loaded spoon, a scoop an empty
        one, a close the lid off its seat), or '' where it would be refused for that (no act
        left, the state fits none). No IK: the affordance table, the hint and the poses."""
        held = snapshot.held
        if request.verb != "manipulate" or not held:
            return ""
        rules = self.affordances.subverbs(held, request.target)
        if not rules:
            return ""
        try:
            return self._choose_subverb(snapshot, request, rules)
        except _Refuse:
            return ""

    def done_in_place_now(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> bool:
        """Whether ``request``, a manipulation done where a move leaves the held object (as in
        ``move_comes_first``), can be done now: its subverb chosen and the object there."""
        return self._at_target(snapshot, request) is True

    def on_seat_now(self, snapshot: WorldSnapshot, request: PrimitiveRequest) -> bool:
        """Whether ``request``, a manipulation of the container the held lid or cap fits on,
        can be done now where it is: the act it would be planned with (``subverb_now``) is
        one done with the lid on its seat (``held_seated``) and the lid is seated there. The
        cap's screw right after its insert, the lift right after the unscrew."""
        held, target = snapshot.held, request.target
        if (request.verb != "manipulate" or not held or target not in snapshot.object_poses_W
                or object_spec(held).fits_on != target):
            return False
        subverb = self.subverb_now(snapshot, request)
        when = {r.name: r.when for r in self.affordances.subverbs(held, target)}
        return when.get(subverb) == "held_seated" and self._seated(snapshot, held, target)

    def _at_target(self, snapshot, request):
        """For a manipulation done where a move leaves the held object: whether the object is
        there (True / False); None where that does not apply or it would be refused anyway."""
        held, target = snapshot.held, request.target
        if (request.verb != "manipulate" or not held or target not in snapshot.object_poses_W
                or self.affordances.move_goal(held, target) is None
                or not np.all(np.isfinite(snapshot.q))):
            return None
        subverb = self.subverb_now(snapshot, request)
        if subverb not in DONE_IN_PLACE:
            # Refused anyway ('') or a lid's or cap's act, judged by its seat.
            return None
        try:
            self._check_at_target(self.world.posed(snapshot), snapshot, held, target, subverb)
        except _Refuse:
            return False
        return True

    def _check_at_target(self, scene, snapshot, held, target, subverb):
        """A manipulation works where the move left the held object: a spoon's bowl in the
        container's mouth (stir, scoop, drop), a pour point over it (pour), a sprayer within
        spraying range (spray). Elsewhere it is refused, no motion: each act is planned from
        where the object is, so a scoop "in the coffee can" with the spoon in the mug would
        scoop the mug (the recogniser names the next act's target while the move is still
        to come). Lids and caps are judged by their seat (``_choose_subverb``)."""
        X_WH = scene.X_WO(held, snapshot.q)
        X_TW = np.linalg.inv(snapshot.object_poses_W[target])
        if subverb in ("stir", "scoop", "drop", "pour"):
            r, rim = geo.mouth(target)
            if subverb == "pour":
                p_T = (X_TW @ X_WH @ geo.frame_in_object(held, POUR_POINT[held][0]))[:3, 3]
                ok = np.hypot(p_T[0], p_T[1]) <= r + AT_TARGET_TOL_M and p_T[2] >= rim
                where = f"its {POUR_POINT[held][0]} is not over the {target}'s mouth"
            else:
                p_T = (X_TW @ np.append(self._bowl_in(X_WH), 1.0))[:3]
                ok = (np.hypot(p_T[0], p_T[1]) <= r and
                      0.0 <= p_T[2] <= rim + AT_TARGET_TOL_M)
                where = f"its bowl is not in the {target}"
        elif subverb == "spray":
            # Within range and aimable: a bottle stopped beside the sponge (a set-down vetoed
            # on its way down, cleaning sponge, recogniser, seed 0) is within range, but no
            # tilt aims its nozzle at the sponge from there ("misses by 313 mm", refused 13
            # times until the operator gave up); the move to its aim comes first.
            d = snapshot.object_poses_W[target][:2, 3] - X_WH[:2, 3]
            ok = np.hypot(*d) <= max(SPRAY_DISTANCES_M) + AT_TARGET_TOL_M
            where = f"it is not within spraying range of the {target}"
            nozzle = None
            if ok:
                try:
                    nozzle, p_T = self._spray_target(snapshot, held, target)
                except _Refuse:  # no sprayer on it: the spray says so itself
                    pass
            if nozzle is not None:
                miss = self._spray_aim(nozzle, p_T, X_WH)[3]
                ok = miss <= AIM_TOL_M
                where = (f"no tilt aims its nozzle at the {target} from here, the best misses "
                         f"by {miss * 1e3:.0f} mm")
        else:
            return
        if not ok:
            raise _Refuse(f"{subverb} {target}: the {held} is not there ({where}; a move "
                          f"to the {target} comes first)")

    def _choose_subverb(self, snapshot, request, rules):
        names = [r.name for r in rules]
        held, target = snapshot.held, request.target
        seated = (object_spec(held).fits_on == target and
                  self._seated(snapshot, held, target))

        def holds(rule):
            if rule.when in ("loaded", "empty"):
                return (rule.when == "loaded") == bool(snapshot.held_load)
            return (rule.when == "" or (rule.when == "held_seated") == seated)

        # A hint is one subverb, or the recipe's remaining ones for this pair in order
        # ("open,close"): an entry whose effect the world already shows (a lid to open that is
        # off its seat, one to close that is on it) is passed over; the first that is not is
        # the one, and it is refused if the state does not allow it (a drop with an empty
        # spoon waits for a scoop; the stir after it is not done instead).
        hint = subverb_hint_for(request.subverb, target)
        if hint == NO_SUBVERB_LEFT:
            raise _Refuse(f"manipulate {target} holding {held}: the recipe has no manipulation "
                          "of it left")
        hints = [h for h in hint.split(",") if h]
        for k, name in enumerate(hints):
            if name not in names:
                raise _Refuse(f"manipulate {target} holding {held}: subverb '{name}'"
                              f" is not allowed; allowed: {allowed(names)}")
            rule = rules[names.index(name)]
            if holds(rule):
                return rule.name
            achieved = ((name in ("open", "unscrew", "lift") and not seated)
                        or (name in ("close", "screw", "insert") and seated))
            if achieved and k + 1 < len(hints):
                continue
            first = SEATED_FIRST.get(name)
            if (rule.when == "held_seated" and not seated and first in names
                    and holds(rules[names.index(first)])):
                return first
            if rule.when in ("loaded", "empty"):
                state = (f"carries what it scooped from the {snapshot.held_load}"
                         if snapshot.held_load else "empty")
                raise _Refuse(f"{name} {target}: the {held} {state}")
            state = "on" if seated else "off"
            raise _Refuse(f"{name} {target}: the {held} is {state} its seat")
        for rule in rules:
            if holds(rule):
                return rule.name
        raise _Refuse(f"manipulate {target} holding {held}: no subverb fits the state")

    def _held_path(self, scene, start, held, poses, label, smooth=True, ignore=(),
                   min_distance_m=CONTACT_CLEARANCE_M, tol_m=0.002,
                   tol_rad=DEFAULT_ANGLE_TOL_RAD, follow=False, breaks=(),
                   max_step_rad=CHAIN_MAX_STEP_RAD):
        qs = self._ik_chain(scene, self._pose_goals(label, held, poses, min_distance_m, ignore,
                                                    tol_m, tol_rad), start.q,
                            max_step_rad=max_step_rad)
        return self._trajectory(scene, start, qs, smooth=smooth, ignore=ignore, label=label,
                                follow=follow, breaks=breaks)

    def _hold_stage(self, label, state: JointState, seconds: float):
        return self._motion(label, JointTrajectory(
            [_rest_segment(state.q, seconds)]), monitored=True)

    def _bowl_in(self, X_WS):
        return (X_WS @ geo.frame_in_object("spoon", "bowl"))[:3, 3]

    def _manipulate_stir(self, scene, snapshot, start, held, target):
        X_WS = scene.X_WO(held, snapshot.q)
        r, _ = geo.mouth(target)
        radius = min(STIR_RADIUS_M, r - object_spec("spoon").dims_m["bowl_half_width"] - 0.008)
        if radius <= 0.002:
            raise _Refuse(f"stir {target}: the mouth is too narrow for the spoon")
        angles = np.linspace(0.0, 2 * np.pi, STIR_POINTS_PER_CIRCLE + 1)[1:]
        centre_offset = np.array([-radius, 0.0, 0.0])
        circle = [geo.translated(X_WS, centre_offset + radius * np.array([np.cos(a), np.sin(a),
                                                                           0.0]))
                  for a in angles]
        ignore = ((held, target),)
        qs = self._ik_chain(scene, self._pose_goals("stir", held, circle, 0.0, ignore), start.q)
        qs = qs * STIR_CIRCLES
        trajectory, clearance = self._trajectory(scene, start, qs, smooth=True, ignore=ignore,
                                                 label="stir")
        post = PostCondition("spoon_inside", held, target, {"circles": STIR_CIRCLES,
                                                             "radius_m": radius})
        return [self._motion("stir", trajectory, monitored=True)], post, clearance

    def _manipulate_scoop(self, scene, snapshot, start, held, target):
        """Dip the bowl, drag it toward the container's axis, lift it back tilted up and
        SCOOP_RISE_M higher than it began; the deepest dip whose path keeps the gripper clear
        of the rim."""
        X_WS = scene.X_WO(held, snapshot.q)
        axis_W = snapshot.object_poses_W[target][:3, 3]
        toward = axis_W[:2] - self._bowl_in(X_WS)[:2]
        drag_W = np.append(0.01 * toward / max(np.linalg.norm(toward), 1e-9), 0.0)
        tilt_axis = np.cross((0, 0, 1), X_WS[:3, 0])
        if np.linalg.norm(tilt_axis) < 1e-6:
            tilt_axis = np.array([0.0, 1.0, 0.0])
        ignore = ((held, target),)
        reasons = []
        for depth in SCOOP_DEPTHS_M:
            down = geo.translated(X_WS, (0, 0, -depth))
            drag = geo.translated(down, drag_W)
            lifted = geo.translated(drag, (0, 0, depth + SCOOP_RISE_M))
            up = geo.rotate_about(lifted, self._bowl_in(lifted), tilt_axis, np.deg2rad(-15.0))
            poses = [*geo.interpolate_poses(X_WS, down, 0.01), drag,
                     *geo.interpolate_poses(drag, up, 0.01)]
            try:
                trajectory, clearance = self._held_path(scene, start, held, poses, "scoop",
                                                        ignore=ignore, min_distance_m=0.0)
            except _Refuse as e:
                reasons.append(f"{depth * 1e3:.0f} mm dip: {e}")
                continue
            post = PostCondition("spoon_inside", held, target, {"depth_m": depth})
            return [self._motion("scoop", trajectory, monitored=True)], post, clearance
        raise _Refuse("scoop: " + "; ".join(reasons))

    def _drop_rolls(self, X_WS, sign):
        """The drop's poses: the spoon rolled ``sign`` · DROP_ROLL_DEG about its long axis
        in steps and back, the bowl staying where it is."""
        rolls = sign * DROP_ROLL_DEG * np.deg2rad([1 / 3, 2 / 3, 1, 2 / 3, 1 / 3, 0])
        return [geo.rotate_about(X_WS, self._bowl_in(X_WS), X_WS[:3, 0], a) for a in rolls]

    def _drop_reachable(self, scene, held, target, X_WS, q):
        """Whether the drop's full roll, either way round, can be reached from the arm at
        ``q`` holding the spoon at X_WS (IK of the rolled pose only)."""
        for sign in (1.0, -1.0):
            rolled = self._drop_rolls(X_WS, sign)[2]
            goal = self._pose_goals("drop roll", held, [rolled], 0.0, ((held, target),))[0]
            if self._ik(scene, goal, q, q, raise_on_fail=False).success:
                return True
        return False

    def _manipulate_drop(self, scene, snapshot, start, held, target):
        """Roll the spoon about its long axis (either way round, whichever the arm can) and
        back, the bowl staying where it is."""
        X_WS = scene.X_WO(held, snapshot.q)
        ignore = ((held, target),)
        reasons = []
        for sign in (1.0, -1.0):
            poses = self._drop_rolls(X_WS, sign)
            try:
                trajectory, clearance = self._held_path(scene, start, held, poses, "drop",
                                                        ignore=ignore, min_distance_m=0.0)
            except _Refuse as e:
                reasons.append(str(e))
                continue
            post = PostCondition("spoon_inside", held, target,
                                 {"roll_rad": np.deg2rad(DROP_ROLL_DEG)})
            return [self._motion("drop", trajectory, monitored=True)], post, clearance
        raise _Refuse("drop: " + "; ".join(reasons))

    def _pour_tilt(self, held, X_WH):
        """(pivot, axis, angle) of the pour of ``held`` standing at X_WH: about its pour point,
        toward its pour direction."""
        point, d_O = POUR_POINT[held]
        p_P = (X_WH @ geo.frame_in_object(held, point))[:3, 3]
        axis = _tilt_axis(X_WH[:3, :3] @ np.asarray(d_O, dtype=float))
        return p_P, axis, POUR_TILT_RAD[held]

    def _pour_reachable(self, scene, held, X_WH, q):
        """Whether the pour's tilt can be followed from the arm at ``q`` holding ``held`` at
        X_WH (IK of its tilt poses only; the pour itself plans the motion)."""
        pivot, axis, tilt = self._pour_tilt(held, X_WH)
        try:
            self._ik_chain(scene, self._pose_goals("pour tilt", held, _tilt_poses(
                X_WH, pivot, axis, tilt), CONTACT_CLEARANCE_M), q)
        except _Refuse:
            return False
        return True

    def _manipulate_pour(self, scene, snapshot, start, held, target):
        X_WH = scene.X_WO(held, snapshot.q)
        p_P, axis, tilt = self._pour_tilt(held, X_WH)
        stages, clearance = self._tilt_and_return(scene, start, held, X_WH, p_P, axis, tilt,
                                                  "pour", POUR_HOLD_S, monitored_tilt=True)
        post = PostCondition("poured", held, target, {"tilt_rad": tilt,
                                                      "point": POUR_POINT[held][0]})
        return stages, post, clearance

    def _tilt_and_return(self, scene, start, held, X_WH, pivot, axis, tilt, label, hold_s,
                         monitored_tilt=False):
        """Tilt the held object about a world line (10° steps), hold, and tilt it back."""
        out = _tilt_poses(X_WH, pivot, axis, tilt)
        steps = np.linspace(0, tilt, max(2, int(np.ceil(tilt / np.deg2rad(10))) + 1))[1:]
        back = [geo.rotate_about(X_WH, pivot, axis, a) for a in steps[::-1][1:]] + [X_WH]
        trajectory_out, c1 = self._held_path(scene, start, held, out, f"{label} tilt")
        hold = self._hold_stage(f"{label} hold", trajectory_out.final, hold_s)
        trajectory_back, c2 = self._held_path(scene, trajectory_out.final, held, back,
                                              f"{label} return")
        return ([self._motion(f"{label} tilt", trajectory_out, monitored=monitored_tilt), hold,
                 self._motion(f"{label} return", trajectory_back)], min(c1, c2))

    def _spray_target(self, snapshot, held, target):
        """((nozzle point, direction) in the held bottle's frame, the target's point aimed at
        in the world), or a refusal when no sprayer sits on the bottle."""
        nozzle = self._nozzle_in_held(snapshot, held)
        if nozzle is None:
            raise _Refuse(f"spray {target}: the bottle has no sprayer on it")
        return nozzle, snapshot.object_poses_W[target][:3, 3] + (0, 0, 0.01)

    @staticmethod
    def _spray_aim(nozzle, p_T, X_WB):
        """(tilt, pivot, axis, miss): the tilt (0-60° in 2° steps, toward the nozzle's side,
        about the point SPRAY_PIVOT_HEIGHT_M above the bottle's base) that aims the sprayer's nozzle
        (``_spray_target``) nearest p_T with the bottle at X_WB, and how far its line passes
        from p_T (m)."""
        p_N_B, d_N_B = nozzle
        axis = _tilt_axis(X_WB[:3, :3] @ d_N_B)
        pivot = X_WB[:3, 3] + (0, 0, SPRAY_PIVOT_HEIGHT_M)

        def aim_error(angle):
            X = geo.rotate_about(X_WB, pivot, axis, angle)
            p, d = (X @ np.append(p_N_B, 1))[:3], X[:3, :3] @ d_N_B
            w = p_T - p
            return np.linalg.norm(w - (w @ d) * d) if w @ d > 0 else np.inf

        angles = np.deg2rad(np.arange(0, 61, 2.0))
        errors = [aim_error(a) for a in angles]
        k = int(np.argmin(errors))
        return float(angles[k]), pivot, axis, float(errors[k])

    def _manipulate_spray(self, scene, snapshot, start, held, target):
        X_WB = scene.X_WO(held, snapshot.q)
        nozzle, p_T = self._spray_target(snapshot, held, target)
        tilt, pivot, axis, miss = self._spray_aim(nozzle, p_T, X_WB)
        if miss > AIM_TOL_M:
            raise _Refuse(f"spray {target}: no tilt aims the nozzle at it from here (the best, "
                          f"{np.rad2deg(tilt):.0f} deg, misses by {miss * 1e3:.0f} mm; the "
                          f"post-condition allows {AIM_TOL_M * 1e3:.0f})")
        stages, clearance = self._tilt_and_return(scene, start, held, X_WB, pivot, axis, tilt,
                                                  "spray", SPRAY_HOLD_S)
        post = PostCondition("sprayed", held, target, {"nozzle_B": nozzle[0], "dir_B": nozzle[1],
                                                       "target_W": p_T})
        return stages, post, clearance

    def _seated_path(self, scene, start, held, poses, label, ignore, breaks=(),
                     max_step_rad=CHAIN_MAX_STEP_RAD):
        """(trajectory, clearance) of the lid held on or over its container's mouth through
        ``poses``: IK within the seated tolerances (it may touch the container), and the
        joint path through them followed exactly (``JointPath``, at rest at ``breaks``).

        Timed as a chain of ruckig segments through 10° points, the cap's twist on the neck
        left its axis by up to 7 mm between them (the side-grasped cap's twist swings the
        whole arm); with 0.1 mm between its bore and the neck it wedged and turned the
        free-standing bottle with it (11.3° of the scripted cleaning sponge's 40° unscrew,
        6.3° of its screw). Followed, and IK'd every SEATED_TWIST_STEP_RAD on the seat, it
        stays within 0.06 mm of the axis (``docs/studies/seated_twist``).
        """
        return self._held_path(scene, start, held, poses, label, ignore=ignore,
                               min_distance_m=0.0, tol_m=SEATED_IK_TOL_M,
                               tol_rad=SEATED_IK_TOL_RAD, follow=True, breaks=breaks,
                               max_step_rad=max_step_rad)

    @staticmethod
    def _twist_count(angle, step=TWIST_STEP_RAD) -> int:
        """How many poses ``_twist_poses`` gives for ``angle`` at ``step``."""
        return max(1, int(np.ceil(abs(angle) / step)))

    def _twist_poses(self, X_WL, angle, step=TWIST_STEP_RAD):
        n = self._twist_count(angle, step)
        return [geo.rotate_about(X_WL, X_WL[:3, 3], (0, 0, 1), angle * k / n)
                for k in range(1, n + 1)]

    def _seat_pose(self, snapshot, lid, container, X_WL):
        X_seat = snapshot.object_poses_W[container] @ geo.frame_in_object(container, "lid_seat")
        X_goal = X_seat.copy()
        X_goal[:3, :3] = geo.Rz(geo.yaw_rad(X_WL))
        return X_goal

    def _manipulate_open(self, scene, snapshot, start, held, target, twist=TWIST_RAD,
                         lift=True, label="open"):
        """Lift the lid straight off its seat (tight IK tolerances while its skirt or plug is
        still around the container's mouth), then twist it in the air.

        The twist comes after the lift: a lid twisted on its seat is dragged against the mouth
        wherever the IK's tolerance lets it stray sideways (0.2-0.5 mm of clearance).
        """
        X_WL = scene.X_WO(held, snapshot.q)
        ignore = ((held, target),)
        if lift:
            X_up = geo.translated(X_WL, (0, 0, LIFT_OFF_M))
            poses = geo.interpolate_poses(X_WL, X_up, 0.005)
            breaks = [len(poses) - 1]
            poses += self._twist_poses(X_up, twist) if twist else []
        else:  # twisted on the seat: finer points, and no swing between them
            poses, breaks = self._twist_poses(X_WL, twist, SEATED_TWIST_STEP_RAD), []
        trajectory, clearance = self._seated_path(
            scene, start, held, poses, label, ignore, breaks,
            CHAIN_MAX_STEP_RAD if lift else SEATED_TWIST_MAX_STEP_RAD)
        if lift:
            post = PostCondition("lifted_off", held, target, {"lift_m": LIFT_OFF_M * 0.8})
        else:
            post = PostCondition("twisted", held, target, {
                "yaw_rad": twist, "start_yaw_rad": self._relative_yaw(snapshot, held, target),
                "start_world_yaw_rad": float(np.arctan2(X_WL[1, 0], X_WL[0, 0]))})
        return [self._motion(label, trajectory)], post, clearance

    def _relative_yaw(self, snapshot, lid, container):
        X = np.linalg.inv(snapshot.object_poses_W[container]) @ snapshot.object_poses_W[lid]
        return float(np.arctan2(X[1, 0], X[0, 0]))

    def _manipulate_unscrew(self, scene, snapshot, start, held, target):
        return self._manipulate_open(scene, snapshot, start, held, target, twist=UNSCREW_RAD,
                                     lift=False, label="unscrew")

    def _manipulate_lift(self, scene, snapshot, start, held, target):
        return self._manipulate_open(scene, snapshot, start, held, target, twist=0.0,
                                     lift=True, label="lift")

    def _manipulate_close(self, scene, snapshot, start, held, target, twist=TWIST_RAD,
                          release=True, lower=True, label="close"):
        """Twist the lid above its seat, lower it straight on (tight IK tolerances), release
        it where it sits and retreat. ``lower=False`` twists in place (screw)."""
        ignore = ((held, target),)
        # Twisted above the seat and lowered onto it (at rest in between), or, not lowered,
        # twisted on the seat: there at finer points.
        step = TWIST_STEP_RAD if lower else SEATED_TWIST_STEP_RAD
        poses = self._close_poses(snapshot, held, target, scene.X_WO(held, snapshot.q), twist,
                                  lower, step)
        breaks = [self._twist_count(twist, step) - 1] if twist and lower else []
        trajectory, clearance = self._seated_path(
            scene, start, held, poses, label, ignore, breaks,
            CHAIN_MAX_STEP_RAD if lower else SEATED_TWIST_MAX_STEP_RAD)
        stages = [self._motion(label, trajectory)]
        if release:
            stages.append(Stage("release", "release", None, GRIPPER_STROKE_M,
                                timeout_s=RELEASE_TIMEOUT_S))
            stages.append(Stage("retreat", "motion",
                                self._retreat(scene, trajectory.final, snapshot),
                                GRIPPER_STROKE_M))
        post = PostCondition("seated", held, target, {"released": release})
        return stages, post, clearance

    def _close_poses(self, snapshot, held, target, X_WL, twist, lower, step=TWIST_STEP_RAD):
        """The held lid's poses from X_WL: twisted by ``twist`` (a pose every ``step``), then
        (``lower``) lowered straight onto its seat."""
        poses = self._twist_poses(X_WL, twist, step) if twist else []
        if lower:
            X_from = poses[-1] if poses else X_WL
            poses += geo.interpolate_poses(
                X_from, self._seat_pose(snapshot, held, target, X_from), 0.005)
        return poses

    def _seating_poses(self, snapshot, held, target, X_WL):
        """What seating the lid held at X_WL above its container asks of the arm, as poses of
        the lid at the points those primitives are IK'd at: (the close's twist and lowering,
        []) or (the insert's lowering, the screw's twist on the seat, every
        SEATED_TWIST_STEP_RAD), whichever the affordance table does with an unseated lid."""
        names = [r.name for r in self.affordances.subverbs(held, target)
                 if r.when == "held_unseated"]
        if "close" in names:
            return self._close_poses(snapshot, held, target, X_WL, TWIST_RAD, True), []
        poses = self._close_poses(snapshot, held, target, X_WL, 0.0, True)
        if "insert" in names and poses:
            return poses, self._twist_poses(poses[-1], -UNSCREW_RAD, SEATED_TWIST_STEP_RAD)
        return poses, []

    def _seating_reachable(self, scene, snapshot, held, target, X_WL, q):
        """Whether the arm at ``q``, holding the lid at X_WL above its seat, can follow the
        seating (``_seating_poses``: IK of each pose, each seeded by the last, as the close or
        insert will, and the screw's twist within its SEATED_TWIST_MAX_STEP_RAD; the
        manipulation itself plans the motion)."""
        lowering, twist = self._seating_poses(snapshot, held, target, X_WL)
        ignore = ((held, target),)
        try:
            qs = self._ik_chain(scene, self._pose_goals(
                "seating", held, lowering, 0.0, ignore, SEATED_IK_TOL_M, SEATED_IK_TOL_RAD), q)
            if twist:
                self._ik_chain(scene, self._pose_goals(
                    "seated twist", held, twist, 0.0, ignore, SEATED_IK_TOL_M,
                    SEATED_IK_TOL_RAD), qs[-1] if qs else q,
                    max_step_rad=SEATED_TWIST_MAX_STEP_RAD)
        except _Refuse:
            return False
        return True

    def _manipulate_insert(self, scene, snapshot, start, held, target):
        return self._manipulate_close(scene, snapshot, start, held, target, twist=0.0,
                                      release=False, label="insert")

    def _manipulate_screw(self, scene, snapshot, start, held, target):
        return self._manipulate_close(scene, snapshot, start, held, target, twist=-UNSCREW_RAD,
                                      release=True, lower=False, label="screw")


def _tilt_poses(X_WH, pivot, axis, tilt):
    """Poses of X_WH turned about the line (pivot, axis) in 10° steps up to ``tilt``."""
    steps = np.linspace(0, tilt, max(2, int(np.ceil(tilt / np.deg2rad(10))) + 1))[1:]
    return [geo.rotate_about(X_WH, pivot, axis, a) for a in steps]


def path_check_points(trajectory, step_rad: float = PATH_CHECK_STEP_RAD,
                      dt_s: float = PATH_SAMPLE_S, with_times: bool = False):
    """Joint positions (N, 7) along a trajectory where its collisions are checked (and with
    ``with_times`` their times (N,) from its start first): its start,
    its end, and wherever some joint has moved ``step_rad`` since the last check point
    (sampled every ``dt_s``). Spaced by motion, not time: a slow stretch is not checked more
    densely than a fast one, and no stretch less densely than every ``step_rad``
    (``_path_clearance`` halves a stretch its ends' clearances cannot vouch for)."""
    t, q, _, _ = trajectory.sample(dt_s)
    keep, last = [0], q[0]
    for k in range(1, len(q) - 1):
        if np.max(np.abs(q[k + 1] - last)) > step_rad:
            keep.append(k)
            last = q[k]
    keep.append(len(q) - 1)
    return (t[keep], q[keep]) if with_times else q[keep]


def _rest_segment(q, seconds):
    """A ruckig segment that holds ``q`` for ``seconds`` (minimum-duration, no motion)."""
    from ruckig import InputParameter, Ruckig, Trajectory

    otg, inp, out = Ruckig(7), InputParameter(7), Trajectory(7)
    inp.current_position = list(q)
    inp.target_position = list(q)
    inp.current_velocity = inp.current_acceleration = [0.0] * 7
    inp.target_velocity = inp.target_acceleration = [0.0] * 7
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [1.0] * 7, [1.0] * 7, [1.0] * 7
    inp.minimum_duration = seconds
    otg.calculate(inp, out)
    return out


def planned_outcome(world: PlanningWorld, snapshot: WorldSnapshot, plan: Plan) -> WorldSnapshot:
    """The world as the plan leaves it, kinematically: the arm at the end of each motion, the
    held object riding along, a grasp taking the target where it stands, a release leaving
    the object where the plan puts it (on the table, on its seat). For planning a script
    ahead without simulating it (dry runs, the benchmark)."""
    scene = world.scene("")
    q, held, X_GO = snapshot.q, snapshot.held, snapshot.X_GO
    poses = {name: X.copy() for name, X in snapshot.object_poses_W.items()}
    width = snapshot.gripper_width_m
    load, loads = snapshot.held_load, dict(snapshot.loads)
    if plan.request.verb == "manipulate":
        load = plan.request.target if plan.subverb == "scoop" else (
            "" if plan.subverb == "drop" else load)
    riders = {}
    for stage in plan.stages:
        if stage.trajectory is not None:
            q = stage.trajectory.final.q
            if held:
                X_before = poses[held]
                poses[held] = scene.X_WG(q) @ X_GO
                for name, X_HR in riders.items():
                    poses[name] = poses[held] @ X_HR
                if not riders:
                    riders = {name: np.linalg.inv(X_before) @ poses[name]
                              for name in poses if object_spec(name).fits_on == held
                              and np.linalg.norm((X_before @ geo.frame_in_object(
                                  held, "lid_seat"))[:3, 3] - poses[name][:3, 3])
                              <= SEATED_TOL_M}
                    for name, X_HR in riders.items():
                        poses[name] = poses[held] @ X_HR
        elif stage.kind == "close":
            held = stage.grasp_target
            X_GO = np.linalg.inv(scene.X_WG(q)) @ poses[held]
            width = 0.0
            load = loads.pop(held, "")
        elif stage.kind == "release":
            if plan.post.kind == "placed":
                poses[held][2, 3] = plan.post.params["table_z"]
            elif plan.post.kind == "seated":
                X_C = poses[plan.post.target]
                poses[held] = X_C @ geo.frame_in_object(plan.post.target, "lid_seat") @ geo.X(
                    geo.Rz(geo.yaw_rad(np.linalg.inv(X_C) @ poses[held])))
            if held and load:
                loads[held] = load
            held, X_GO, width, load = "", None, GRIPPER_STROKE_M, ""
    return WorldSnapshot(q=np.asarray(q), object_poses_W=poses, held=held, X_GO=X_GO,
                         gripper_width_m=width, held_load=load, loads=loads)


def subverb_hint_for(hint: str, target: str) -> str:
    """The part of a subverb hint that is for ``target``: a hint is one subverb, a list in
    order ("drop,stir"), or one list per target ("mug=drop,stir;coffee_can=scoop", the
    loop's recipe for every target at once: the executor plans the pair that dwelt, which
    need not be the one the recogniser favours when it is planned). A target not named in a
    per-target hint has none ('')."""
    if "=" not in hint:
        return hint
    return per_target_hint(hint).get(target, "")


def per_target_hint(hint: str) -> dict:
    """A per-target subverb hint ("mug=drop,stir;coffee_can=scoop") as {target: subverbs};
    {} for a hint that is not per target."""
    out = {}
    if "=" in hint:
        for entry in hint.split(";"):
            name, _, subverbs = entry.partition("=")
            out.setdefault(name, subverbs)  # the first entry of a target, as it was read
    return out


def held_load(records, held: str) -> str:
    """What the held spoon carries after the executor's ``records`` (PrimitiveRecord-like:
    verb, target, subverb, held, outcome, post_condition_met): the container of its last
    scoop done with its post-condition met, unless a drop with it was done since; '' when
    empty or nothing is held. The simulation moves no contents: a spoon set down and grasped
    again keeps what it scooped (as the operator, whose recipe has no second scoop after a
    spill, takes it to)."""
    if not held:
        return ""
    for r in reversed(tuple(records)):
        if r.outcome != "done" or r.verb != "manipulate" or r.held != held:
            continue
        if r.subverb == "drop":
            return ""
        if r.subverb == "scoop":
            return r.target if r.post_condition_met else ""
    return ""
