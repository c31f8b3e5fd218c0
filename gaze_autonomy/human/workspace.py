"""One trial's workspace as the person meets it: the scenario's layout, reset by hand.

The activity names its scenario (``scene.scenario``): table, object poses, the nominal head
pose. Between trials the experimenter resets the set-up to its marks, never exactly: each
object resting on the table is displaced by a few millimetres and a few degrees of yaw (a
lid or cap sitting on its container moves with it). The person sits at the table edge
nearest the head; their hands rest on the table in front of them.
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.human.activity import Activity, scenario_file
from gaze_autonomy.human.motion import Pose
from gaze_autonomy.transforms import (
    compose,
    invert,
    matrix_to_quat,
    quat_from_axis_angle,
    quat_from_rpy,
    quat_multiply,
    quat_rotate,
)

# Reset error of the set-up between trials (s.d.): position (m, per axis) and yaw (rad).
RESET_SD_M = 0.008
RESET_YAW_SD_RAD = np.deg2rad(4.0)
# Hand rest: forward of the table edge, either side of the body's midline, above the top (m).
REST_FORWARD_M = 0.10
REST_LATERAL_M = 0.17
REST_HEIGHT_M = 0.035
# Where the person sets things down: forward of the table edge (m), lateral half-width (m).
WORK_FORWARD_M = (0.10, 0.50)
WORK_LATERAL_M = 0.45
# Free space kept around a set-down object beyond both footprints (m).
SET_DOWN_CLEARANCE_M = 0.03
UP = np.array([0.0, 0.0, 1.0])


def frame_pose(frame) -> Pose:
    """The pose (p, q) of a catalogue FrameSpec in its object's frame."""
    return np.array(frame.xyz_m, dtype=float), quat_from_rpy(np.array(frame.rpy_rad, dtype=float))


def yaw_quat(yaw_rad: float) -> np.ndarray:
    """The rotation about world z by ``yaw_rad``."""
    return quat_from_axis_angle(UP, np.array(yaw_rad))


def yaw_of(q: np.ndarray) -> float:
    """The heading (rad) of a frame's x axis projected on the horizontal plane."""
    x = quat_rotate(q, np.array([1.0, 0.0, 0.0]))
    return float(np.arctan2(x[1], x[0]))


@dataclass
class Workspace:
    """The table, the objects' starting poses this trial, the head and the hands at rest."""

    activity: Activity
    objects: tuple[str, ...]
    X_WO0: dict[str, Pose]  # starting object poses (this trial's reset)
    table_z_m: float
    X_WT: Pose  # table frame (centre of the top)
    table_half_m: tuple[float, float]
    X_WH0: Pose  # nominal head pose (scenario)
    forward: np.ndarray  # the person's horizontal forward unit vector
    left: np.ndarray  # the person's horizontal left unit vector
    edge_xy: np.ndarray  # the table edge point in front of the person
    rest: dict[str, Pose]  # "left" / "right": hand (grasp-frame) pose at rest
    footprint_m: dict[str, float]  # radius of each object's footprint about its frame origin
    riding: dict[str, str]  # lid or cap -> the container it starts on
    scenario_name: str

    def on_table(self, xy: np.ndarray, margin_m: float) -> np.ndarray:
        """Whether world points (..., 2) lie on the table top, ``margin_m`` in from its edges."""
        xy = np.asarray(xy, dtype=float)
        p = np.concatenate([xy, np.full((*xy.shape[:-1], 1), self.table_z_m)], axis=-1)
        p_T = quat_rotate(invert(*self.X_WT)[1], p - self.X_WT[0])
        return (np.abs(p_T[..., 0]) <= self.table_half_m[0] - margin_m) & (
            np.abs(p_T[..., 1]) <= self.table_half_m[1] - margin_m
        )

    def free_spot(
        self,
        name: str,
        others_xy: dict[str, np.ndarray],
        prefer_xy: np.ndarray,
        rng: np.random.Generator,
    ) -> np.ndarray:
        """A free (x, y) on the table for object ``name``, near ``prefer_xy`` where possible.

        Candidates are drawn over the work area in front of the person; a spot is free when
        its footprint keeps ``SET_DOWN_CLEARANCE_M`` from every other object's footprint and
        the table edges. Among free ones the nearest to ``prefer_xy`` (people put things back
        roughly where they took them from), with some scatter, wins.
        """
        r = self.footprint_m[name]
        fwd = rng.uniform(*WORK_FORWARD_M, size=96)
        lat = rng.uniform(-WORK_LATERAL_M, WORK_LATERAL_M, size=96)
        cand = self.edge_xy + fwd[:, None] * self.forward[:2] + lat[:, None] * self.left[:2]
        ok = self.on_table(cand, r + 0.02)
        for other, xy in others_xy.items():
            gap = np.linalg.norm(cand - xy, axis=1) - r - self.footprint_m[other]
            ok &= gap >= SET_DOWN_CLEARANCE_M
        if not ok.any():
            return np.asarray(prefer_xy, dtype=float)
        cost = np.linalg.norm(cand - prefer_xy, axis=1) + rng.uniform(0.0, 0.05, size=len(cand))
        cost[~ok] = np.inf
        return cand[int(np.argmin(cost))]


def _footprint_radius(name: str) -> float:
    from gaze_autonomy.scene.catalogue import object_mesh

    v = np.asarray(object_mesh(name).vertices)
    return float(np.max(np.linalg.norm(v[:, :2], axis=1)))


def make_workspace(activity: Activity, rng: np.random.Generator) -> Workspace:
    """This trial's workspace: the activity's scenario, reset with small random errors."""
    from gaze_autonomy.errors import ActivityError
    from gaze_autonomy.scene.catalogue import TABLE_TOP_SIZE_M
    from gaze_autonomy.scene.scenario import load_scenario, object_poses

    scenario = load_scenario(scenario_file(activity))
    placed = {o.name: o for o in scenario.objects}
    missing = [n for n in activity.objects if n not in placed]
    if missing:
        raise ActivityError(
            f"activity '{activity.source}': objects '{missing[0]}' is not placed by scenario "
            f"'{scenario.name}'; the scenario places: {', '.join(sorted(placed))}"
        )

    def pose_of(cfg) -> Pose:
        return np.array(cfg.xyz, dtype=float), quat_from_rpy(np.deg2rad(np.array(cfg.rpy_deg)))

    X_WT = pose_of(scenario.table)
    table_z = float(X_WT[0][2])
    nominal = {
        n: (X[:3, 3].copy(), matrix_to_quat(X[:3, :3])) for n, X in object_poses(scenario).items()
    }
    # Lids and caps seated on their container keep that relation through the reset.
    riders = {n: placed[n].seated_on for n in activity.objects if placed[n].seated_on}
    X_WO0: dict[str, Pose] = {}
    for name in activity.objects:
        if name in riders:
            continue
        p, q = nominal[name]
        dp = np.array([*rng.normal(0.0, RESET_SD_M, size=2), 0.0])
        X_WO0[name] = (p + dp, quat_multiply(yaw_quat(rng.normal(0.0, RESET_YAW_SD_RAD)), q))
    for name, host in riders.items():
        X_HL = compose(*invert(*nominal[host]), *nominal[name])
        X_WO0[name] = compose(*X_WO0[host], *X_HL)

    X_WH0 = pose_of(scenario.head)
    forward = quat_rotate(X_WH0[1], np.array([1.0, 0.0, 0.0]))
    forward = np.array([forward[0], forward[1], 0.0]) / np.hypot(forward[0], forward[1])
    left = np.cross(UP, forward)
    half = (TABLE_TOP_SIZE_M[0] / 2, TABLE_TOP_SIZE_M[1] / 2)
    # The edge point in front of the person: the head's position clamped onto the table top.
    q_TW = invert(*X_WT)[1]
    head_T = quat_rotate(q_TW, X_WH0[0] - X_WT[0])
    edge_T = np.array(
        [np.clip(head_T[0], -half[0], half[0]), np.clip(head_T[1], -half[1], half[1]), 0]
    )
    edge_xy = (X_WT[0] + quat_rotate(X_WT[1], edge_T))[:2]
    # Palm down: the grasp frame's approach axis (z) points at the table, fingers close along
    # the person's left-right axis.
    R_rest = np.column_stack([np.cross(left, -UP), left, -UP])
    q_rest = matrix_to_quat(R_rest)
    rest = {}
    for hand, side in (("left", 1.0), ("right", -1.0)):
        p = np.array([*edge_xy, table_z + REST_HEIGHT_M])
        p = p + REST_FORWARD_M * forward + side * REST_LATERAL_M * left
        rest[hand] = (p, q_rest)
    return Workspace(
        activity=activity,
        objects=tuple(activity.objects),
        X_WO0=X_WO0,
        table_z_m=table_z,
        X_WT=X_WT,
        table_half_m=half,
        X_WH0=X_WH0,
        forward=forward,
        left=left,
        edge_xy=edge_xy,
        rest=rest,
        footprint_m={n: _footprint_radius(n) for n in activity.objects},
        riding=riders,
        scenario_name=scenario.name,
    )
