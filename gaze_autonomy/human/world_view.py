"""What the operator sees of the world, and what it makes of it: is a primitive done, is the
robot doing something else?

Pure functions over object and gripper poses (world frame, (p, q) with w-first quaternions),
the held object (the station's ``grasp.state``, or an object moving rigidly with the gripper),
and the previous view (for speeds). The operator does not see the executor's internals; it
judges a primitive by its post-condition as a person would see it:

- reach X: X is held;
- move H to T: H was seen carried, and has arrived, at rest, where the next act on T starts
  (its working part — the spoon's bowl, the pitcher's spout, a lid — over T's opening; a
  sprayer within range, low over the table, its nozzle aimed at T; a spoon's bowl no more than
  SPOON_ARRIVED_ABOVE_TOP_M over T's top), or beside T;
- set down H: H is upright on the table, at rest, and released;
- open / unscrew / lift: the lid or cap is held off its container's seat (lift: dip tube out,
  or off the seat and stopped there);
- close / screw: it sits on the seat, released; insert: it is back on the seat, still held;
- stir / scoop / drop / pour / spray: H worked in T's region (seen moving there, then in it
  for ACT_SEEN_SHARE of the act's nominal time, with the act's own motion: a stir's circling,
  a scoop's dip and lift, a drop's roll and return, a spray's nods (turned away from how it
  came in by SPRAY_SEEN_AWAY_RAD, not a wobble's turning); pour: tilted past
  POUR_SEEN_TILT_RAD and back upright) and then stayed at rest for STILL_S or left.

A wrong primitive is seen as a person sees it: the gripper closing in on an object other than
the intended one, an object other than the intended one grasped, or the held object carried
to (or working at) an object other than the intended target, lowered onto the table when
it should go to a target, taken out of where it settled for the act done in place (a spoon
lifted out of the pitcher instead of the stir, a spray bottle carried off its aim), or (a lid
or cap) lowered back onto its container's seat when it should go to the table.
"""

import functools
import math
from dataclasses import dataclass, replace

import numpy as np

from gaze_autonomy.human.activity import Primitive, grasp_frames
from gaze_autonomy.human.hands import MANIPULATE_DURATION_S, working_point_local
from gaze_autonomy.human.motion import Pose
from gaze_autonomy.human.workspace import frame_pose
from gaze_autonomy.scene.catalogue import DONE_IN_PLACE, SPRAY_PIVOT_HEIGHT_M

# Speeds (m/s, rad/s) under which a body is at rest / above which it moves.
REST_SPEED_M_S = 0.02
REST_ANGULAR_RAD_S = np.deg2rad(8.0)
MOVING_SPEED_M_S = 0.02
# Upright: the object's z axis within this angle of world up; on the table: its base within
# this height of the top.
UPRIGHT_RAD = np.deg2rad(12.0)
ON_TABLE_M = 0.015
# A move has arrived: the working point within the target's radius plus this (m,
# horizontally) and at most this high above its top (m); beside a target: footprints + this.
ARRIVED_RADIUS_M = 0.05
ARRIVED_ABOVE_TOP_M = 0.18
# ... and a pour point this high (m): the executor pours from a container held upright above
# the mug, 3 cm clear of its rim, so a bottle's neck is 24 cm over the top (a person's pour
# starts beside the mug, lower); from 18 cm the operator never saw it arrive, nor the pour.
POUR_ABOVE_TOP_M = 0.30
BESIDE_M = 0.08
TABLE_HOVER_M = 0.08
SEAT_RADIUS_M = 0.03
# Lids and caps: off the seat when this high above it (m); seated when within these (m).
OFF_SEAT_M = 0.04
SEATED_M = 0.006
INSERTED_M = 0.015
LIFTED_M = 0.09
# Manipulations: the share of the corpus's nominal duration the held object must have spent
# in the target's region (once seen moving there) before a rest counts as done; a pour is
# seen when tilted this far.
ACT_SEEN_SHARE = 0.2
# ... and the act's own motion: a stir's circling (the gripper's horizontal path), a scoop's
# dip-and-lift (upward path and turning), a drop's roll, a spray's nods (turning).
STIR_SEEN_M = 0.06
# ... and circling, not a carry or a lowering that drifts sideways: the horizontal heading of
# those path steps turns one way by this much in all (an executor's move paused short of the
# pitcher, carried on 15 cm and lowered the spoon in, and was taken for a stir). Steps with
# less sideways motion than HEADING_STEP_M carry no heading; a turn of more than
# HEADING_MAX_STEP_RAD between steps (jitter going back and forth) is no circling.
STIR_SEEN_TURN_RAD = np.pi
HEADING_STEP_M = 0.002
HEADING_MAX_STEP_RAD = np.pi / 2
# A spoon stirs and scoops with its bowl inside the container: at most this above the rim (m).
SPOON_INSIDE_ABOVE_TOP_M = 0.02
# A spoon carried to a container for a stir, scoop or drop has arrived once its bowl is this
# low over the top (m): a person's move ends with it 3 cm above the rim (human/manipulation.py,
# ABOVE_RIM_M), the executor's goes in below the rim; the executor's carry pauses at least
# 5 cm above everything on the way (CARRY_MARGIN_M) before it descends, which is not there yet
# (seen as arrived, the act that followed was judged from the descent on, and a drop was
# never seen done).
SPOON_ARRIVED_ABOVE_TOP_M = 0.04
# A drop's roll is over when the spoon is back: rolled this far from how it came in, then
# back within DROP_BACK_RAD (a pause at the far end of the roll is not its end).
DROP_BACK_RAD = np.deg2rad(12.0)
PATH_RESOLUTION_M = 0.004
SCOOP_SEEN_UP_M = 0.01
SCOOP_SEEN_TURN_RAD = np.deg2rad(10.0)
TURN_SEEN_RAD = {"drop": np.deg2rad(30.0), "spray": np.deg2rad(8.0)}
# Still: slower than these for STILL_S ends an act (the pauses inside one, where a
# minimum-jerk piece meets the next, are shorter; those between acts longer).
STILL_SPEED_M_S = 0.01
STILL_ANGULAR_RAD_S = np.deg2rad(4.0)
STILL_S = 0.12
POUR_SEEN_TILT_RAD = np.deg2rad(45.0)
# A spray is seen in its nods: the bottle turned this far from how it came in (a person's
# nods are 4-6 degrees, the executor's tilt to aim tens of degrees) as well as TURN_SEEN_RAD
# of turning in all (a heavy bottle's wobble in the gripper adds up turning, never this far).
SPRAY_SEEN_AWAY_RAD = np.deg2rad(3.5)
SPRAY_RANGE_M = 0.4
# A sprayer is aimed at a target when its nozzle's heading (the sprayer's +x) points within
# this angle of it, horizontally.
SPRAY_AIM_RAD = np.deg2rad(30.0)
# The robot heading elsewhere: the gripper within APPROACH_M of another object's grasp frame
# and nearer to it than to the intended one by APPROACH_MARGIN_M, while it moves.
APPROACH_M = 0.10
APPROACH_MARGIN_M = 0.05
# Gripper rigidly holding an object (no grasp.state): within this of the grasp frame (m).
HOLD_RADIUS_M = 0.05
HOLD_DRIFT_M = 0.002


@dataclass(frozen=True)
class WorldView:
    """The world at one instant: object poses (scenario order), the gripper's grasp frame,
    and the held object's index (-1: none). Rotations as quaternions and as matrices (the
    matrices make the per-step geometry cheap); treat the arrays as read-only."""

    t_s: float
    names: tuple[str, ...]
    p_WO: np.ndarray  # (n, 3)
    q_WO: np.ndarray  # (n, 4)
    p_WG: np.ndarray  # (3,)
    q_WG: np.ndarray  # (4,)
    held: int
    R_WO: np.ndarray | None = None  # (n, 3, 3); from q_WO when not given
    R_WG: np.ndarray | None = None  # (3, 3)

    def __post_init__(self):
        from gaze_autonomy.transforms import quat_to_matrix

        if self.R_WO is None:
            object.__setattr__(self, "R_WO", quat_to_matrix(self.q_WO))
        if self.R_WG is None:
            object.__setattr__(self, "R_WG", quat_to_matrix(self.q_WG))

    def index(self, name: str) -> int:
        return self.names.index(name)

    def pose(self, name: str) -> Pose:
        i = self.names.index(name)
        return self.p_WO[i], self.q_WO[i]

    def point(self, name: str, p_local: np.ndarray) -> np.ndarray:
        """Points (..., 3) fixed in object ``name`` (its frame), in the world."""
        i = self.names.index(name)
        return self.p_WO[i] + np.asarray(p_local) @ self.R_WO[i].T

    @property
    def held_name(self) -> str:
        return self.names[self.held] if self.held >= 0 else ""

    def nearest_grasp_distance_m(self, name: str) -> float:
        """The distance from the gripper to ``name``'s nearest grasp point (m).

        Remembered per view: the operator compares each view with the previous one, so every
        distance is asked twice (the view is immutable, its arrays read-only)."""
        memo = self.__dict__.setdefault("_grasp_distance_memo", {})
        if name not in memo:
            memo[name] = float(np.min(np.linalg.norm(
                self.point(name, _grasp_points(name)) - self.p_WG, axis=1)))
        return memo[name]


def infer_held(view: WorldView, previous: WorldView | None) -> int:
    """The object moving rigidly with the gripper (within HOLD_RADIUS_M of its grasp frame,
    its pose in the gripper frame unchanged since ``previous``), or -1."""
    if previous is None or previous.held >= 0 and _still_held(view, previous, previous.held):
        return previous.held if previous is not None else -1
    for i in range(len(view.names)):
        if np.linalg.norm(view.p_WO[i] - view.p_WG) < HOLD_RADIUS_M + _reach_of(view.names[i]):
            if _still_held(view, previous, i) and _speed(view, previous, i) > MOVING_SPEED_M_S:
                return i
    return -1


def _still_held(view: WorldView, previous: WorldView, i: int) -> bool:
    p_now = view.R_WG.T @ (view.p_WO[i] - view.p_WG)
    p_then = previous.R_WG.T @ (previous.p_WO[i] - previous.p_WG)
    return bool(np.linalg.norm(p_now - p_then) < HOLD_DRIFT_M)


def _reach_of(name: str) -> float:
    """How far an object's frame origin can be from its grasp frames (m)."""
    return float(np.max(np.linalg.norm(_grasp_points(name), axis=1)))


@functools.cache
def _grasp_points(name: str) -> np.ndarray:
    """The origins (F, 3) of an object's grasp frames, in its frame."""
    return np.array([_grasp_pose(name, f)[0] for f in grasp_frames(name)])


@functools.cache
def _seat_point(name: str) -> np.ndarray:
    return np.array(_spec(name).frames["lid_seat"].xyz_m, dtype=float)


@functools.cache
def _working_local(name: str, subverb: str) -> np.ndarray:
    return working_point_local(subverb, name)


def _spec(name: str):
    from gaze_autonomy.scene.catalogue import object_spec

    return object_spec(name)


def _grasp_pose(name: str, frame: str) -> Pose:
    return frame_pose(_spec(name).frames[frame])


def _speed(view: WorldView, previous: WorldView | None, i: int) -> float:
    if previous is None or view.t_s <= previous.t_s:
        return 0.0
    return float(np.linalg.norm(view.p_WO[i] - previous.p_WO[i]) / (view.t_s - previous.t_s))


def _angular_speed(view: WorldView, previous: WorldView | None, i: int) -> float:
    from gaze_autonomy.transforms import quat_angle_rad

    if previous is None or view.t_s <= previous.t_s:
        return 0.0
    return float(quat_angle_rad(view.q_WO[i], previous.q_WO[i]) / (view.t_s - previous.t_s))


def gripper_speed(view: WorldView, previous: WorldView | None) -> float:
    """The gripper grasp frame's speed (m/s) since ``previous``."""
    if previous is None or view.t_s <= previous.t_s:
        return 0.0
    return float(np.linalg.norm(view.p_WG - previous.p_WG) / (view.t_s - previous.t_s))


def at_rest(view: WorldView, previous: WorldView | None, name: str) -> bool:
    """Whether object ``name`` neither moves nor turns."""
    i = view.index(name)
    return (
        _speed(view, previous, i) < REST_SPEED_M_S
        and _angular_speed(view, previous, i) < REST_ANGULAR_RAD_S
    )


def tilt_rad(R_WO: np.ndarray) -> float:
    """Angle between an object's z axis and world up (from its rotation matrix)."""
    return float(np.arccos(np.clip(R_WO[2, 2], -1.0, 1.0)))


def radius_m(name: str) -> float:
    """A container's (or object's) horizontal radius about its axis (m)."""
    spec = _spec(name)
    if "outer_radius" in spec.dims_m:
        return float(spec.dims_m["outer_radius"])
    return 0.5 * float(min(spec.extents_m[0], spec.extents_m[1]))


def footprint_m(name: str) -> float:
    """The radius of an object's footprint about its frame origin (m)."""
    spec = _spec(name)
    return 0.5 * float(np.hypot(spec.extents_m[0], spec.extents_m[1]))


def upright_on_table(view: WorldView, name: str, table_z_m: float) -> bool:
    """Whether ``name`` stands upright with its base on the table top."""
    i = view.index(name)
    return (
        abs(float(view.p_WO[i][2]) - table_z_m) < ON_TABLE_M
        and tilt_rad(view.R_WO[i]) < UPRIGHT_RAD
    )


def seat_offset_m(view: WorldView, lid: str, host: str) -> tuple[float, float]:
    """(horizontal, vertical) offset (m) of ``lid``'s frame from ``host``'s ``lid_seat``."""
    d = view.pose(lid)[0] - view.point(host, _seat_point(host))
    return float(np.hypot(d[0], d[1])), float(d[2])


def working_point_W(view: WorldView, held: str, subverb: str) -> np.ndarray:
    """The held object's working point (world) for ``subverb`` (bowl, spout, origin)."""
    return view.point(held, _working_local(held, subverb))


def over_target(view: WorldView, point_W: np.ndarray, target: str, extra_m: float,
                above_m: float = ARRIVED_ABOVE_TOP_M) -> bool:
    """Whether a world point is over (or in) object ``target``: horizontally within its radius
    plus ``extra_m`` of its axis, and no higher than ``above_m`` above its top."""
    p, q = view.pose(target)
    d = point_W - p
    top = float(p[2]) + float(_spec(target).extents_m[2])
    return bool(np.hypot(d[0], d[1]) < radius_m(target) + extra_m and point_W[2] < top + above_m)


def _above_m(subverb: str, arriving: bool) -> float:
    """How high over the target's top the working point of ``subverb`` may be: for the move
    that ends where it starts (``arriving``), or while the act goes on."""
    if subverb == "pour":
        return POUR_ABOVE_TOP_M
    if arriving and subverb in ("stir", "scoop", "drop"):
        return SPOON_ARRIVED_ABOVE_TOP_M
    if not arriving and subverb in ("stir", "scoop"):
        return SPOON_INSIDE_ABOVE_TOP_M
    return ARRIVED_ABOVE_TOP_M


def arrived(view: WorldView, held: str, target: str, next_prim: Primitive | None) -> bool:
    """Whether a move of ``held`` toward ``target`` has got where it goes (position only);
    a move to the table arrives when the object hovers low over it."""
    if target == "table":
        return bool(view.pose(held)[0][2] - _table_z(view, held) < TABLE_HOVER_M)
    subverb = next_prim.subverb if next_prim is not None and next_prim.target == target else ""
    if subverb in ("close", "insert", "screw"):
        horizontal, vertical = seat_offset_m(view, held, target)
        return horizontal < SEAT_RADIUS_M and -0.01 < vertical < ARRIVED_ABOVE_TOP_M
    if subverb == "spray":
        # Within range, aimed, and lowered to spray: a bottle is carried above everything on
        # the way, already within range and aimed, and it wobbles in the gripper; a frame
        # without motion up there is not where the carry ends.
        d = view.pose(held)[0] - view.pose(target)[0]
        low = view.pose(held)[0][2] - _table_z(view, held) < TABLE_HOVER_M
        return bool(np.hypot(d[0], d[1]) < SPRAY_RANGE_M and low and aimed_at(view, held, target))
    if subverb:
        extra = ARRIVED_RADIUS_M + (0.04 if subverb == "pour" else 0.0)
        return over_target(view, working_point_W(view, held, subverb), target, extra,
                           _above_m(subverb, arriving=True))
    d = view.pose(held)[0] - view.pose(target)[0]
    return bool(np.hypot(d[0], d[1]) < footprint_m(target) + footprint_m(held) + BESIDE_M)


def aimed_at(view: WorldView, held: str, target: str) -> bool:
    """Whether the sprayer riding on ``held`` points its nozzle (its +x) at ``target``,
    horizontally within SPRAY_AIM_RAD; True when no sprayer rides on it (nothing to aim)."""
    sprayer = next((n for n in view.names if n != held and _spec(n).fits_on == held
                    and _riding_on(view, n, held)), None)
    if sprayer is None:
        return True
    i = view.index(sprayer)
    heading = view.R_WO[i][:2, 0]
    toward = view.pose(target)[0][:2] - view.p_WO[i][:2]
    norms = np.linalg.norm(heading) * np.linalg.norm(toward)
    if norms < 1e-9:
        return False
    return bool(np.arccos(np.clip(heading @ toward / norms, -1.0, 1.0)) < SPRAY_AIM_RAD)


@dataclass(frozen=True)
class Progress:
    """What the operator has seen of the current primitive so far."""

    worked_s: float = 0.0  # time the held object spent in the target's region, once engaged
    max_tilt_rad: float = 0.0
    engaged: bool = False  # the robot has visibly started on it
    still_s: float = 0.0  # how long the held object has been at rest
    # The act's own motion in the region: the gripper's horizontal and upward path (m),
    # counted in steps of PATH_RESOLUTION_M from an anchor so that jitter adds nothing, and
    # the held object's turning (rad).
    path_horizontal_m: float = 0.0
    path_up_m: float = 0.0
    turn_rad: float = 0.0
    anchor_W: tuple | None = None
    # How much the horizontal heading of the path steps has turned (signed: a circle one way
    # adds up, back and forth cancels), and the last heading.
    heading_turned_rad: float = 0.0
    heading_rad: float = math.nan
    # The held object's rotation when the act began (first seen in the region), how far it
    # has turned from it at most, and now (rad).
    R_start: np.ndarray | None = None
    away_max_rad: float = 0.0
    away_now_rad: float = 0.0


def _in_act_region(view: WorldView, prim: Primitive) -> bool:
    held, target, subverb = prim.held, prim.target, prim.subverb
    if subverb == "spray":
        return arrived(view, held, target, prim)
    if subverb in ("open", "close", "unscrew", "screw", "lift", "insert"):
        horizontal, vertical = seat_offset_m(view, held, target)
        return horizontal < SEAT_RADIUS_M + 0.05 and vertical < 0.2
    extra = ARRIVED_RADIUS_M + (0.04 if subverb == "pour" else 0.0)
    return over_target(view, working_point_W(view, held, subverb), target, extra,
                       _above_m(subverb, arriving=False))


def primitive_done(
    prim: Primitive,
    next_prim: Primitive | None,
    view: WorldView,
    previous: WorldView | None,
    progress: Progress,
    table_z_m: float,
) -> tuple[bool, Progress]:
    """Whether the world shows ``prim`` done, and the progress seen so far (see module doc)."""
    dt = view.t_s - previous.t_s if previous is not None else 0.0
    held = view.held_name
    if prim.verb == "reach":
        return held == prim.target, replace(progress, engaged=progress.engaged or held != "")
    if prim.verb == "move":
        engaged = progress.engaged or (
            held == prim.held and _speed(view, previous, view.index(prim.held)) > MOVING_SPEED_M_S
        )
        # Only a carry seen happening is a move done: an object grasped where it already
        # counts as arrived (a bottle set down within spraying range of the sponge) is not
        # moved yet, and the person waits for the move they want.
        done = (
            engaged
            and held == prim.held
            and arrived(view, prim.held, prim.target, next_prim)
            and at_rest(view, previous, prim.held)
        )
        return done, replace(progress, engaged=engaged)
    if prim.verb == "set_down":
        i = view.index(prim.held)
        engaged = progress.engaged or (
            held == prim.held and _speed(view, previous, i) > MOVING_SPEED_M_S
        )
        done = (
            view.held != i
            and upright_on_table(view, prim.held, table_z_m)
            and at_rest(view, previous, prim.held)
        )
        return done, replace(progress, engaged=engaged)
    return _manipulation_done(prim, view, previous, progress, dt)


def _manipulation_done(prim, view, previous, progress, dt) -> tuple[bool, Progress]:
    subverb, held_name, target = prim.subverb, prim.held, prim.target
    holding = view.held_name == held_name
    i = view.index(held_name)
    if subverb in ("open", "unscrew", "lift", "close", "screw", "insert"):
        _, vertical = seat_offset_m(view, held_name, target)
        horizontal, _ = seat_offset_m(view, held_name, target)
        rest = at_rest(view, previous, held_name)
        if subverb == "open":
            done = holding and (vertical > OFF_SEAT_M or horizontal > radius_m(target))
        elif subverb == "unscrew":
            done = holding and vertical > 0.8 * 3 * 0.002 and rest
        elif subverb == "lift":
            # Up by the dip tube, or off the seat and stopped there (the arm lifts the head
            # LIFT_OFF_M and holds it; a hand drawing the tube out keeps rising to the end).
            done = holding and (vertical > LIFTED_M or (vertical > OFF_SEAT_M and rest))
        elif subverb == "insert":
            done = holding and horizontal < SEAT_RADIUS_M and vertical < INSERTED_M and rest
        else:  # close, screw: seated and let go
            done = (not holding) and horizontal < SEAT_RADIUS_M and vertical < SEATED_M and rest
        moving = _speed(view, previous, i) > MOVING_SPEED_M_S
        return done, replace(progress, engaged=progress.engaged or (holding and moving))
    # stir, scoop, drop, pour, spray: worked in the region, then at rest or gone.
    in_region = holding and _in_act_region(view, prim)
    moving = (
        _speed(view, previous, i) > MOVING_SPEED_M_S
        or _angular_speed(view, previous, i) > REST_ANGULAR_RAD_S
    )
    engaged = progress.engaged or (in_region and moving)
    worked = progress.worked_s + (dt if in_region and engaged else 0.0)
    max_tilt = max(progress.max_tilt_rad, tilt_rad(view.R_WO[i]))
    still_now = (
        _speed(view, previous, i) < STILL_SPEED_M_S
        and _angular_speed(view, previous, i) < STILL_ANGULAR_RAD_S
    )
    still = progress.still_s + dt if still_now else 0.0
    path_h, path_up, turn = progress.path_horizontal_m, progress.path_up_m, progress.turn_rad
    anchor = progress.anchor_W
    heading_turned, heading = progress.heading_turned_rad, progress.heading_rad
    R_start, away_max, away_now = progress.R_start, progress.away_max_rad, progress.away_now_rad
    if in_region and previous is not None:
        if anchor is None:
            anchor = tuple(view.p_WG)
        if R_start is None:
            R_start = view.R_WO[i]
        d = view.p_WG - np.asarray(anchor)
        if np.linalg.norm(d) >= PATH_RESOLUTION_M:
            sideways = float(np.hypot(d[0], d[1]))
            path_h += sideways
            path_up += max(0.0, float(d[2]))
            anchor = tuple(view.p_WG)
            if sideways >= HEADING_STEP_M:
                new_heading = math.atan2(float(d[1]), float(d[0]))
                if math.isfinite(heading):
                    step = math.remainder(new_heading - heading, 2 * math.pi)
                    if abs(step) <= HEADING_MAX_STEP_RAD:
                        heading_turned += step
                heading = new_heading
        turn += _angular_speed(view, previous, i) * dt
        away_now = rotation_angle_rad(R_start, view.R_WO[i])
        away_max = max(away_max, away_now)
    progress = Progress(worked, max_tilt, engaged, still, path_h, path_up, turn, anchor,
                        heading_turned, heading, R_start, away_max, away_now)
    enough = worked >= ACT_SEEN_SHARE * MANIPULATE_DURATION_S[subverb] and _act_seen(
        subverb, progress, tilt_rad(view.R_WO[i])
    )
    # A pause is not an end: the act is over when the object stays still, or has left.
    done = enough and (not in_region or still >= STILL_S)
    return done, progress


def rotation_angle_rad(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """The angle of the rotation from R_a to R_b (rad, in [0, pi])."""
    c = (float(np.trace(np.asarray(R_a).T @ np.asarray(R_b))) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def _act_seen(subverb: str, progress: Progress, tilt_now_rad: float) -> bool:
    """Whether the act's own motion was seen (a spoon lowered into a pot is not a stir)."""
    if subverb == "stir":
        return (progress.path_horizontal_m >= STIR_SEEN_M
                and abs(progress.heading_turned_rad) >= STIR_SEEN_TURN_RAD)
    if subverb == "drop":
        return (progress.away_max_rad >= TURN_SEEN_RAD["drop"]
                and progress.away_now_rad <= DROP_BACK_RAD)
    if subverb == "scoop":
        return progress.path_up_m >= SCOOP_SEEN_UP_M and progress.turn_rad >= SCOOP_SEEN_TURN_RAD
    if subverb == "pour":
        return progress.max_tilt_rad > POUR_SEEN_TILT_RAD and tilt_now_rad < UPRIGHT_RAD
    if subverb == "spray":
        return (progress.turn_rad >= TURN_SEEN_RAD["spray"]
                and progress.away_max_rad >= SPRAY_SEEN_AWAY_RAD)
    return progress.turn_rad >= TURN_SEEN_RAD.get(subverb, 0.0)


# A distance shrinking by more than this between two views counts as an approach (m).
APPROACH_STEP_M = 2e-4
# Closing in on another object is heading for it only when the intended one is approached at
# most this fraction as fast: passing by an object on the way to the intended one closes in
# on both alike (the powdered drink, seed 1: the reach for the pitcher went by the mug 9 cm
# from it, closing in 0.61 mm a step on the mug and 0.60 on the pitcher, and was vetoed).
HEADING_ELSEWHERE_RATIO = 0.5


def wrong_action(prim: Primitive | None, view: WorldView, previous: WorldView | None) -> str:
    """What the robot is visibly doing other than ``prim`` (None: nothing is intended, so
    closing in on any object, or carrying toward one, is wrong), in a few words; "" where
    nothing wrong is seen."""
    if previous is None:
        return ""
    held = view.held_name
    reach_target = prim.target if prim is not None and prim.verb == "reach" else ""
    intended_held = prim.held if prim is not None and prim.verb != "reach" else ""
    if held and held not in (intended_held, reach_target) and previous.held != view.held:
        return f"grasped {held}"
    if not held:
        if reach_target:
            d_target = view.nearest_grasp_distance_m(reach_target)
            toward_target = previous.nearest_grasp_distance_m(reach_target) - d_target
        else:
            d_target, toward_target = np.inf, -np.inf
        for name in view.names:
            if name == reach_target or _riding_on(view, name, reach_target):
                continue
            d = view.nearest_grasp_distance_m(name)
            toward = previous.nearest_grasp_distance_m(name) - d
            # Closing in on it, much faster than on the intended one (passing by on the way to
            # it does not count).
            closing = (toward > APPROACH_STEP_M
                       and toward_target < HEADING_ELSEWHERE_RATIO * toward)
            if closing and d < APPROACH_M and d + APPROACH_MARGIN_M < d_target:
                return (f"closing in on {name} ({d * 1e3:.0f} mm"
                        + (f", {reach_target} {d_target * 1e3:.0f} mm)" if reach_target else ")"))
        return ""
    target = prim.target if prim is not None and prim.verb != "reach" and held == prim.held else ""
    if target == "table":
        target = ""
    other = _carried_to_other(view, previous, held, target)
    if other:
        return f"{held} carried to {other}"
    host = _spec(held).fits_on
    if prim is not None and prim.verb == "set_down" and host in view.names:
        # A lid lowered back onto its container's seat when it should go to the table: a
        # close instead of the set-down (carrying it off over the container, even dipping on
        # the way as a hand's set-down does, is not wrong: only the last INSERTED_M count).
        # The lid itself goes down (not its container up), onto the seat, not past it.
        horizontal, vertical = seat_offset_m(view, held, host)
        lowering = view.pose(held)[0][2] < previous.pose(held)[0][2] - APPROACH_STEP_M
        if horizontal < SEAT_RADIUS_M and -SEATED_M < vertical < INSERTED_M and lowering:
            return f"{held} lowered onto {host}"
    if prim is not None and prim.verb in ("move", "manipulate") and target:
        # Lowered onto the table outside the target's footprint: a set-down instead. No move
        # or manipulation puts the held object on the table (into a container, over it, onto
        # its seat, aimed at it from above), and the arm's set-down puts it at the free spot
        # nearest the gaze, which is on the target: beside it, where "away from it" missed
        # the spoon set down beside the pitcher instead of the stir (make demo, 18 s) and the
        # bottle beside the sponge instead of the spray.
        p = view.pose(held)[0]
        d = p - view.pose(target)[0]
        lowering = p[2] < previous.pose(held)[0][2] - APPROACH_STEP_M
        outside = np.hypot(d[0], d[1]) > footprint_m(target)
        if lowering and outside and p[2] - _table_z(view, held) < ON_TABLE_M + 0.01:
            return f"{held} lowered onto the table"
    return ""


# A spray bottle settles for its spray within this of the sponge (m): the arm's move leaves it
# 15-25 cm off (frame origins; its spray is planned from up to 27 cm); one farther off (the act
# region reaches SPRAY_RANGE_M) is carried nearer first. At 0.25 a bottle the move left 25 cm
# off settled or not by a millimetre (cleaning sponge, recogniser, nudge, seed 0, 2797fc7: the
# set-down instead of the spray ran 19 s, seen only at the table).
SPRAY_SETTLED_RANGE_M = 0.30
# How far a settled spray bottle's tilt pivot (SPRAY_PIVOT_HEIGHT_M above its base on its
# axis: the arm tilts the upright bottle about that point to spray) may drift before it is
# seen taken away from its aim (m).
SPRAY_DRIFT_M = 0.04


def _settle_point_W(view: WorldView, prim: Primitive) -> np.ndarray:
    if prim.subverb == "spray":
        return view.point(prim.held, np.array([0.0, 0.0, SPRAY_PIVOT_HEIGHT_M]))
    return working_point_W(view, prim.held, prim.subverb)


def settled_for_act(prim: Primitive | None, view: WorldView,
                    previous: WorldView | None) -> np.ndarray | None:
    """Where the held object is seen at rest, ready for the intended act done in place (a
    stir's, a scoop's or a drop's bowl in or over the container, a pour's spout over it, a
    spray bottle aimed at the sponge from where the move left it), as the point that does
    not move while the act is done (the working point; a spray's tilt pivot); None where it
    is not (another intent, not held, moving, outside the act's region)."""
    if (prim is None or prim.verb != "manipulate" or prim.subverb not in DONE_IN_PLACE
            or previous is None or view.held_name != prim.held or prim.target not in view.names
            or not at_rest(view, previous, prim.held) or not _in_act_region(view, prim)):
        return None
    if prim.subverb in ("stir", "scoop") and not over_target(
            view, working_point_W(view, prim.held, prim.subverb), prim.target, 0.0,
            _above_m(prim.subverb, arriving=False)):
        # In the region but not over the opening (beside the container's wall, below its
        # rim): the arm lifts it over and in first.
        return None
    if prim.subverb == "spray":
        d = view.pose(prim.held)[0] - view.pose(prim.target)[0]
        if np.hypot(d[0], d[1]) > SPRAY_SETTLED_RANGE_M:
            return None
    return _settle_point_W(view, prim)


def _watching_settled(prim, view, previous, settled_W) -> bool:
    """Whether the held object of an intended manipulation, settled for it at ``settled_W``,
    is in view with its target (what :func:`taken_from_act` and :func:`receded_after_veto`
    look at)."""
    return not (settled_W is None or previous is None or prim is None
                or prim.verb != "manipulate" or view.held_name != prim.held
                or prim.target not in view.names)


def taken_from_act(prim: Primitive | None, view: WorldView, previous: WorldView | None,
                   settled_W: np.ndarray | None) -> str:
    """What the robot is visibly doing instead of the intended act once the held object has
    settled for it (``settled_W``, from :func:`settled_for_act` during this intent): the
    object carried out of the act's region (a spoon lifted out of the pitcher instead of the
    stir, the pitcher carried off from over the mug instead of the pour) or, for a spray, its
    pivot carried SPRAY_DRIFT_M from where it settled (the set-down beside the sponge stays
    within spraying range); "" where nothing of the kind is seen. Seen as it begins, where
    :func:`carried_off` and the table rule see it only far away or at the table."""
    if not _watching_settled(prim, view, previous, settled_W):
        return ""
    i = view.index(prim.held)
    if _speed(view, previous, i) <= MOVING_SPEED_M_S:
        return ""
    point, before = _settle_point_W(view, prim), _settle_point_W(previous, prim)
    away = np.linalg.norm(point - settled_W) - np.linalg.norm(before - settled_W)
    if away <= APPROACH_STEP_M:
        return ""
    if prim.subverb == "spray":
        if np.linalg.norm(point - settled_W) > SPRAY_DRIFT_M:
            return f"{prim.held} carried away from its aim at {prim.target}"
        return ""
    if not _in_act_region(view, prim):
        out = "lifted out of" if prim.subverb in ("stir", "scoop") else "carried away from over"
        return f"{prim.held} {out} {prim.target}"
    return ""


# After a veto of what took the held object from where it settled for the act, carried this
# much farther from that point (horizontally) than the nearest it has been since (m): the way
# back rises first and comes nearer; another set-down goes away.
RECEDE_AFTER_VETO_M = 0.03


def receded_after_veto(prim: Primitive | None, view: WorldView, previous: WorldView | None,
                       settled_W: np.ndarray | None, nearest_m: float) -> tuple[str, float]:
    """After a veto of :func:`taken_from_act`: what the robot is visibly doing instead of
    bringing the held object back to where it settled for the act (``settled_W``): carrying
    it ``RECEDE_AFTER_VETO_M`` farther from that point, horizontally, than the nearest it has
    been since the veto (``nearest_m``, NaN at first), while it moves. Returns the reason
    ("" if none) and the nearest distance now. The way back may rise first (the move back
    into the pitcher, powdered drink, recogniser, seed 0: vetoed as "lifted out" again when
    the leaving was still looked for); a second set-down instead of the drop (powdered drink,
    recogniser, seed 1) was seen only at the table, 14 s after it began."""
    if not _watching_settled(prim, view, previous, settled_W):
        return "", nearest_m
    point = _settle_point_W(view, prim)
    d = float(np.hypot(*(point[:2] - settled_W[:2])))
    nearest = d if nearest_m != nearest_m else min(nearest_m, d)
    moving = _speed(view, previous, view.index(prim.held)) > MOVING_SPEED_M_S
    if moving and d > nearest + RECEDE_AFTER_VETO_M:
        return f"{prim.held} carried farther from {prim.target} again", nearest
    return "", nearest


# Carried this much farther from the intended target than it has been during the intent (m),
# and outside both footprints and BESIDE_M: a person sees the object taken elsewhere.
RECEDE_M = 0.05


def target_distance_m(prim: Primitive | None, view: WorldView) -> float:
    """Horizontal distance (m) from the held object's business point (a spoon's bowl, a
    container's spout) to the axis of the intended move's or manipulation's target, for
    targets the held object goes into or over (those with contents or a lid seat); NaN where
    the intent carries nothing there (a reach, a set-down, another object held, a spray
    aimed at the sponge from a distance)."""
    if prim is None or prim.verb not in ("move", "manipulate") or prim.target == "table":
        return math.nan
    if not {"contents", "lid_seat"} & set(_spec(prim.target).frames):
        return math.nan
    held = view.held_name
    if not held or held != prim.held or prim.target not in view.names:
        return math.nan
    return _axis_distance_m(view, view.point(held, _business_local(held)), prim.target)


def carried_off(prim: Primitive | None, view: WorldView, previous: WorldView | None,
                nearest_m: float) -> bool:
    """Whether the held object is being taken away from the intended target: moving away
    from it, ``RECEDE_M`` farther than the nearest it came during this intent (``nearest_m``,
    the least ``target_distance_m`` seen), and beside neither footprint. A move's straight
    carry only closes in; stirring or scooping stays within the target's footprint; a
    set-down (or a carry to another object) instead of the intended pour takes it off, and is
    seen long before it is lowered onto the table. An object at rest away from the target
    is no action to veto."""
    if previous is None:
        return False
    d, d_before = target_distance_m(prim, view), target_distance_m(prim, previous)
    if not (d == d and d_before == d_before and nearest_m == nearest_m):
        return False
    beside = footprint_m(prim.target) + footprint_m(prim.held) + BESIDE_M
    return bool(d - d_before > APPROACH_STEP_M and d - nearest_m > RECEDE_M and d > beside)


def _table_z(view: WorldView, held: str) -> float:
    """The table height seen as the lowest base of the other objects."""
    return float(min(view.p_WO[i][2] for i in range(len(view.names)) if view.names[i] != held))


def _riding_on(view: WorldView, name: str, host: str) -> bool:
    """Whether ``name`` is a lid or cap sitting on (or near) ``host``'s seat."""
    if not host or _spec(name).fits_on != host:
        return False
    horizontal, vertical = seat_offset_m(view, name, host)
    return horizontal < SEAT_RADIUS_M and abs(vertical) < 0.05


def _axis_distance_m(view: WorldView, point_W: np.ndarray, name: str) -> float:
    d = point_W - view.pose(name)[0]
    return float(np.hypot(d[0], d[1]))


def business_point_local(name: str) -> np.ndarray:
    """Where a held object does its work, in its frame: a spoon's bowl, a container's spout
    or mouth, else (lids, caps, sponges) its frame origin."""
    from gaze_autonomy.human.manipulation import pivot_point, tool_point

    spec = _spec(name)
    if "bowl" in spec.regions:
        return tool_point(name)
    if "contents" in spec.frames:
        return pivot_point(name)[0]
    return np.zeros(3)


def _carried_to_other(view: WorldView, previous: WorldView, held: str, target: str) -> str:
    """The object other than ``target`` (and other than what rides on the held object or on
    the target) over which the held object's business end closes in, faster than on the
    target and not already over it; "" if none."""
    local = _business_local(held)
    point, before = view.point(held, local), previous.point(held, local)
    if target:
        if over_target(view, point, target, ARRIVED_RADIUS_M):
            return ""
        toward_target = _axis_distance_m(previous, before, target) - _axis_distance_m(
            view, point, target
        )
    else:
        toward_target = -np.inf
    for name in view.names:
        if name in (held, target) or _riding_on(view, name, held) or _riding_on(view, name, target):
            continue
        if _spec(held).fits_on == name and not target:
            continue
        if not over_target(view, point, name, 0.0):
            continue
        toward = _axis_distance_m(previous, before, name) - _axis_distance_m(view, point, name)
        # Lifted out of it (the rise outpaces the closing in) is leaving, not going to it.
        rising = point[2] - before[2] > toward
        if (toward > APPROACH_STEP_M and toward_target < HEADING_ELSEWHERE_RATIO * toward
                and not rising):
            return name
        # Lowered into it from above, the target not closed in on: the arm's carry crosses
        # high (above ARRIVED_ABOVE_TOP_M, where nothing is "over") and comes straight down
        # (make demo at 2797fc7: the spoon grasped 14 cm from the mug, lifted 37 cm, carried
        # across at the top and lowered into the mug while the person wanted the pitcher,
        # 15 s, unvetoed: no step closed in horizontally while over the mug).
        if before[2] - point[2] > APPROACH_STEP_M and toward_target <= APPROACH_STEP_M:
            return name
    return ""


@functools.cache
def _business_local(name: str) -> np.ndarray:
    return business_point_local(name)
