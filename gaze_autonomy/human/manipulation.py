"""How each manipulate subverb moves the held object: its start pose and its keyframes.

Every function works on world poses (p (3,), q (4,)) and the catalogue's frames, so any
object with the right frames can be stirred, poured from, or closed. The held object's motion
is described through a frame F fixed on it (the spoon's bowl, a spout, or the object frame
itself) and turned into the hand's motion by F's pose in the hand (grasp) frame.

- open / close: a lid lifts off its container's ``lid_seat`` with a small twist / comes down
  onto it and is pressed home.
- unscrew / screw: three twists of ~120° about the container's axis, with regrip pauses,
  rising / sinking a thread pitch each.
- lift / insert: a cap's dip tube comes straight up out of / down into the bottle.
- stir: the spoon, steep, circles inside the container (``motion.Circles``).
- scoop: the spoon dips in steeply, sweeps and comes out level, bowl up.
- drop: the level spoon over the mug rolls about its long axis, tipping the bowl, and back.
- pour: the container, upright beside the target, tilts about its spout (the pivot stays
  over the target's opening), pours a little steeper, and comes back upright.
- spray: the bottle, nozzle aimed at the target, nods three times (trigger squeezes).
"""

import numpy as np

from gaze_autonomy.human.motion import Circles, Keyframes, Pose
from gaze_autonomy.human.workspace import UP, Workspace, frame_pose, yaw_of, yaw_quat
from gaze_autonomy.transforms import (
    compose,
    invert,
    matrix_to_quat,
    quat_from_axis_angle,
    quat_multiply,
    quat_rotate,
)

# Height of a held object's base above its set-down spot before it is lowered (m).
HOVER_M = 0.04
# Spoon: tilt from vertical while stirring or dipping (rad); clearance of the hand over a
# container's rim (m); height of the bowl above the rim when it arrives or leaves (m).
SPOON_TILT_RAD = np.deg2rad(18.0)
HAND_OVER_RIM_M = 0.02
ABOVE_RIM_M = 0.03
# Lids: height of a lid above its seat as it arrives to close / when it is off (m).
LID_APPROACH_M = 0.08
LID_OFF_M = 0.09
THREAD_PITCH_M = 0.002
TWISTS = 3
TWIST_RAD = np.deg2rad(120.0)
# Pour: tilt at the start of the flow, extra tilt while pouring (rad), by pivot type.
POUR_TILT_RAD = {
    "spout": (np.deg2rad(70.0), np.deg2rad(12.0)),
    "mouth": (np.deg2rad(100.0), np.deg2rad(12.0)),
}
# Spray: distance from the target (m), downward aim (rad), nod per squeeze (rad).
SPRAY_DISTANCE_M = 0.22
SPRAY_AIM_RAD = np.deg2rad(20.0)
SPRAY_NOD_RAD = np.deg2rad(5.0)
SPRAYS = 3


def mul(A: Pose, B: Pose) -> Pose:
    """X_AC = X_AB · X_BC."""
    return compose(*A, *B)


def inv(A: Pose) -> Pose:
    """The inverse transform."""
    return invert(*A)


def raised(X: Pose, dz_m: float) -> Pose:
    """``X`` moved up by ``dz_m`` (world z)."""
    return X[0] + np.array([0.0, 0.0, dz_m]), X[1]


def rotated(
    X: Pose, axis_W: np.ndarray, angle_rad: float, pivot_W: np.ndarray | None = None
) -> Pose:
    """``X`` rotated by ``angle_rad`` about the world axis through ``pivot_W`` (default: X)."""
    pivot = X[0] if pivot_W is None else pivot_W
    dq = quat_from_axis_angle(axis_W / np.linalg.norm(axis_W), np.array(angle_rad))
    return pivot + quat_rotate(dq, X[0] - pivot), quat_multiply(dq, X[1])


def frame_from_xz(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """The quaternion of the frame with x axis ``x`` and z axis ``z`` (z is orthogonalised)."""
    x = x / np.linalg.norm(x)
    z = z - (z @ x) * x
    z = z / np.linalg.norm(z)
    return matrix_to_quat(np.column_stack([x, np.cross(z, x), z]))


def horizontal(v: np.ndarray) -> np.ndarray:
    """The unit horizontal part of ``v`` (x axis if it has none)."""
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def upright(X: Pose) -> Pose:
    """``X`` with its z axis turned up, keeping its heading."""
    return X[0], yaw_quat(yaw_of(X[1]))


def _spec(name):
    from gaze_autonomy.scene.catalogue import object_spec

    return object_spec(name)


def _dip_tube_m(name) -> float:
    """The dip tube of a sprayer head (the catalogue's ``dip_tube_length``; 0 for none)."""
    return float(_spec(name).dims_m.get("dip_tube_length", 0.0))


def seat_pose(lid: str, host: str, X_W_host: Pose, X_W_lid: Pose) -> Pose:
    """Where ``lid`` sits when closed on ``host``, keeping the lid's heading about the axis."""
    X_seat = mul(X_W_host, frame_pose(_spec(host).frames["lid_seat"]))
    return X_seat[0], yaw_quat(yaw_of(X_W_lid[1]))


def _inner_radius(name: str) -> float:
    d = _spec(name).dims_m
    return d["outer_radius"] - d["wall"]


def _rim_z(name: str, X_WO: Pose) -> float:
    return float(X_WO[0][2] + _spec(name).extents_m[2])


def tool_point(name: str) -> np.ndarray:
    """The working point of a tool in its frame: a spoon's bowl, else the frame origin."""
    regions = _spec(name).regions
    return np.array(regions["bowl"].xyz_m) if "bowl" in regions else np.zeros(3)


def pivot_point(name: str) -> tuple[np.ndarray, str]:
    """A container's pour pivot in its frame (the spout, else the mouth) and its kind."""
    spec = _spec(name)
    if "spout" in spec.regions:
        return np.array(spec.regions["spout"].xyz_m), "spout"
    return np.array([0.0, 0.0, spec.extents_m[2]]), "mouth"


def _tool_in_hand(X_OG: Pose, p_OF: np.ndarray) -> Pose:
    """X_FG: the hand's pose in the tool frame F (origin p_OF, axes of the object)."""
    return mul((-p_OF, np.array([1.0, 0.0, 0.0, 0.0])), X_OG)


def _tool_depth_z(target: str, X_W_target: Pose, p_OF: np.ndarray, X_OG: Pose) -> float:
    """The lowest height of the spoon's bowl in ``target`` that keeps the hand above its rim."""
    reach = np.linalg.norm(p_OF - X_OG[0])
    contents_z = float(mul(X_W_target, frame_pose(_spec(target).frames["contents"]))[0][2])
    return max(
        contents_z, _rim_z(target, X_W_target) + HAND_OVER_RIM_M - reach * np.cos(SPOON_TILT_RAD)
    )


def _steep(h: np.ndarray, tilt_rad: float) -> np.ndarray:
    """A spoon pointing down into a container, its handle leaning back along −h."""
    return frame_from_xz(
        -UP * np.cos(tilt_rad) + h * np.sin(tilt_rad), h * np.cos(tilt_rad) + UP * np.sin(tilt_rad)
    )


def _level(h: np.ndarray) -> np.ndarray:
    """A level spoon pointing along h, bowl up."""
    return frame_from_xz(h, UP)


def start_pose(
    subverb: str,
    held: str,
    target: str,
    X_W_held: Pose,
    X_W_target: Pose,
    p_W_hand: np.ndarray,
    ws: Workspace,
    nozzle_yaw_rad: float = 0.0,
) -> Pose:
    """The held object's pose at the start of ``subverb`` on ``target`` (where a move ends).

    ``nozzle_yaw_rad`` is the heading of a sprayer riding on the held bottle relative to the
    bottle (spray aims the sprayer's +x at the target).
    """
    centre = X_W_target[0]
    h = horizontal(centre - p_W_hand)
    if subverb in ("stir", "scoop", "drop"):
        p_OF = tool_point(held)
        c = mul(X_W_target, frame_pose(_spec(target).frames["contents"]))[0]
        p_tip = np.array([c[0], c[1], _rim_z(target, X_W_target) + ABOVE_RIM_M])
        q = _level(h) if subverb == "drop" else _steep(h, SPOON_TILT_RAD)
        return p_tip - quat_rotate(q, p_OF), q
    if subverb == "close":
        return raised(seat_pose(held, target, X_W_target, X_W_held), LID_APPROACH_M)
    if subverb == "insert":
        return raised(seat_pose(held, target, X_W_target, X_W_held), _dip_tube_m(held))
    if subverb == "pour":
        toward = horizontal(centre - X_W_held[0])
        p_OF, _ = pivot_point(held)
        side_O = horizontal(p_OF) if np.linalg.norm(p_OF[:2]) > 1e-6 else np.array([1.0, 0.0, 0.0])
        q = yaw_quat(np.arctan2(toward[1], toward[0]) - np.arctan2(side_O[1], side_O[0]))
        gap = ws.footprint_m[target] * 0.6 + ws.footprint_m[held] * 0.6 + 0.03
        p = np.array([*(centre[:2] - toward[:2] * gap), ws.table_z_m + 0.03])
        return p, q
    if subverb == "spray":
        toward = horizontal(centre - X_W_held[0])
        q = yaw_quat(np.arctan2(toward[1], toward[0]) - nozzle_yaw_rad)
        q = rotated((np.zeros(3), q), np.cross(UP, toward), SPRAY_AIM_RAD)[1]
        p = np.array([*(centre[:2] - toward[:2] * SPRAY_DISTANCE_M), ws.table_z_m + 0.06])
        return p, q
    # open, unscrew, lift: the object is where it is (the hand is already on it).
    return X_W_held


def manipulation(
    subverb: str,
    held: str,
    target: str,
    t0_s: float,
    t1_s: float,
    X_W_held: Pose,
    X_W_target: Pose,
    X_OG: Pose,
    ws: Workspace,
    rng: np.random.Generator,
):
    """The hand's motion for ``subverb``, starting with the held object at ``X_W_held``.

    Returns (segment, releases: bool). Fractions of the duration and angles vary a little
    from one execution to the next.
    """
    T = t1_s - t0_s

    def j(lo, hi):
        """One execution's draw of a fraction or an angle between lo and hi."""
        return float(rng.uniform(lo, hi))

    def keyframes(fractions, poses, p_OF=None, lift=None):
        p_OF = np.zeros(3) if p_OF is None else p_OF
        X_OF = (p_OF, np.array([1.0, 0.0, 0.0, 0.0]))
        F = [mul(X, X_OF) for X in poses]
        return Keyframes(
            times_s=t0_s + T * np.asarray(fractions),
            p=np.array([f[0] for f in F]),
            q=np.array([f[1] for f in F]),
            lift_m=lift,
            X_FB=_tool_in_hand(X_OG, p_OF),
        )

    X0 = X_W_held
    if subverb == "open":
        # The lid comes up and a little toward the person, who then carries it away.
        X1 = rotated(raised(X0, 0.012), UP, np.deg2rad(j(8.0, 20.0)))
        X2 = (raised(X0, LID_OFF_M)[0] - 0.03 * ws.forward, X1[1])
        return keyframes([0.0, j(0.3, 0.4), 1.0], [X0, X1, X2]), False
    if subverb == "close":
        seat = seat_pose(held, target, X_W_target, X0)
        return keyframes([0.0, j(0.5, 0.6), 1.0], [X0, raised(seat, 0.012), seat]), True
    if subverb in ("unscrew", "screw"):
        sign = -1.0 if subverb == "unscrew" else 1.0
        rise = THREAD_PITCH_M * (1.0 if subverb == "unscrew" else -1.0)
        poses, fr = [X0], [0.0]
        turn = T / (TWISTS + 0.4 * (TWISTS - 1))
        t = 0.0
        for k in range(1, TWISTS + 1):
            t += turn
            angle = sign * k * TWIST_RAD * j(0.9, 1.1)
            poses.append(rotated(raised(X0, rise * k), UP, angle))
            fr.append(min(t / T, 1.0))
            if k < TWISTS:
                t += 0.4 * turn
                poses.append(poses[-1])
                fr.append(t / T)
        fr[-1] = 1.0
        if subverb == "screw":
            seat = seat_pose(held, target, X_W_target, X0)
            poses[-1] = (seat[0], poses[-1][1])
        return keyframes(fr, poses), subverb == "screw"
    if subverb == "lift":
        X1 = rotated(
            raised(X0, _dip_tube_m(held) * j(0.9, 1.1)), np.cross(UP, ws.forward),
            np.deg2rad(j(-6, 6))
        )
        return keyframes([0.0, 1.0], [X0, X1]), False
    if subverb == "insert":
        seat = seat_pose(held, target, X_W_target, X0)
        return keyframes([0.0, 1.0], [X0, raised(seat, TWISTS * THREAD_PITCH_M)]), False
    if subverb in ("stir", "scoop"):
        p_OF = tool_point(held)
        tip0 = mul(X0, (p_OF, np.array([1.0, 0.0, 0.0, 0.0])))[0]
        depth_z = _tool_depth_z(target, X_W_target, p_OF, X_OG)
        c = mul(X_W_target, frame_pose(_spec(target).frames["contents"]))[0]
        c_in = np.array([c[0], c[1], depth_z])
        if subverb == "stir":
            radius = max(0.004, 0.5 * _inner_radius(target) - 0.008)
            return Circles(
                t0_s=t0_s,
                t1_s=t1_s,
                p_start=tip0,
                p_center=c_in,
                radius_m=radius,
                turns=max(1.0, round(T * j(1.0, 1.5))),
                phase_rad=j(0, 2 * np.pi),
                q=X0[1],
                X_FB=_tool_in_hand(X_OG, p_OF),
            ), False
        h = quat_rotate(X0[1], np.array([1.0, 0.0, 0.0]))
        h = horizontal(h)
        q1 = _steep(h, np.deg2rad(j(20.0, 30.0)))
        q2 = _steep(h, np.deg2rad(j(50.0, 60.0)))
        q3 = _level(h)
        F = [
            (tip0, X0[1]),
            (c_in, q1),
            (c_in + 0.4 * _inner_radius(target) * h + 0.005 * UP, q2),
            (tip0 + 0.03 * UP, q3),
        ]
        poses = [(f[0] - quat_rotate(f[1], p_OF), f[1]) for f in F]
        return keyframes([0.0, j(0.3, 0.4), j(0.55, 0.65), 1.0], poses, p_OF), False
    if subverb == "drop":
        p_OF = tool_point(held)
        tip = mul(X0, (p_OF, np.array([1.0, 0.0, 0.0, 0.0])))[0]
        axis = quat_rotate(X0[1], np.array([1.0, 0.0, 0.0]))
        roll = np.deg2rad(j(90.0, 120.0))
        X1 = rotated(X0, axis, roll, tip)
        X2 = rotated(X0, axis, roll + np.deg2rad(j(10.0, 20.0)), tip)
        return keyframes([0.0, j(0.35, 0.45), j(0.55, 0.65), 1.0], [X0, X1, X2, X0]), False
    if subverb == "pour":
        p_OF, kind = pivot_point(held)
        pivot0 = mul(X0, (p_OF, np.array([1.0, 0.0, 0.0, 0.0])))[0]
        toward = horizontal(X_W_target[0] - X0[0])
        axis = np.cross(UP, toward)
        tilt, extra = POUR_TILT_RAD[kind]
        tilt *= j(0.9, 1.1)
        c = X_W_target[0]
        spot = np.array(
            [
                *(c[:2] - 0.3 * _inner_radius(target) * toward[:2]),
                _rim_z(target, X_W_target) + 0.035,
            ]
        )
        X1 = rotated(X0, axis, tilt, pivot0)
        X1 = (X1[0] + spot - pivot0, X1[1])
        X2 = rotated(X1, axis, extra * j(0.8, 1.2), spot)
        return keyframes([0.0, j(0.25, 0.35), j(0.65, 0.75), 1.0], [X0, X1, X2, X0]), False
    if subverb == "spray":
        toward = horizontal(X_W_target[0] - X0[0])
        axis = np.cross(UP, toward)
        poses, fr = [X0], [0.0]
        for k in range(SPRAYS):
            poses += [rotated(X0, axis, SPRAY_NOD_RAD * j(0.8, 1.2)), X0]
            fr += [(k + 0.5) / SPRAYS, (k + 1.0) / SPRAYS]
        return keyframes(fr, poses), False
    raise ValueError(f"no motion model for subverb '{subverb}'")
