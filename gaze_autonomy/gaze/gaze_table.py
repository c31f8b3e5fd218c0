"""The offline path: every gaze sample of a recording → ray, gaze object, GOA and GOAS.

One vectorised pass: head and object poses interpolated at the gaze timestamps (linear +
slerp, invalid across gaps, see :mod:`pose_interpolation`), rays built and validated
(:mod:`rays`), cast against the posed objects and the support plane (:mod:`raycast`), angles
and their causal rates computed (:mod:`angles`). The Drake systems call the same functions
one sample at a time and give the same numbers.

Policy at invalid samples (blink, dropout, low confidence, off-image pixel, missing head or
object pose): ``valid`` False, no gaze object (index -1), NaN ray, hit point, GOA and GOAS;
GOAS restarts after the gap. Nothing raises for a bad sample.
"""

import math
import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import GazeError, allowed
from gaze_autonomy.gaze.angles import (
    DEFAULT_GOAS_MAX_GAP_S,
    DEFAULT_GOAS_WINDOW,
    gaze_object_angles,
    goas_rad_s,
)
from gaze_autonomy.gaze.pose_interpolation import DEFAULT_MAX_POSE_GAP_S, interpolate_poses
from gaze_autonomy.gaze.raycast import NO_TARGET, cast_gaze
from gaze_autonomy.gaze.rays import DEFAULT_MIN_CONFIDENCE, world_gaze_rays
from gaze_autonomy.gaze.targets import GazeTargets, targets_from_recording
from gaze_autonomy.recording.io import POSES_FILE
from gaze_autonomy.recording.types import HEAD_BODY, Recording
from gaze_autonomy.transforms import quat_to_matrix


@dataclass(frozen=True)
class GazeConfig:
    """Settings of the gaze pipeline (the batch and the Drake systems share them)."""

    # Samples with tracker confidence below this are invalid (Pupil Labs: > 0.6 usable).
    min_confidence: float = DEFAULT_MIN_CONFIDENCE
    # Longest span between two pose samples that is interpolated across (s).
    max_pose_gap_s: float = DEFAULT_MAX_POSE_GAP_S
    # Angular tolerance of the gaze-object test, degrees; 0 = the paper's single ray.
    # FACTS.md: ~2° (tracker accuracy) is common in eye-tracking region-of-interest tools.
    cone_half_angle_deg: float = 0.0
    # GOAS: causal Savitzky–Golay window (samples) and the gap that restarts it (s).
    goas_window: int = DEFAULT_GOAS_WINDOW
    goas_max_gap_s: float = DEFAULT_GOAS_MAX_GAP_S

    @property
    def cone_rad(self) -> float:
        return math.radians(self.cone_half_angle_deg)

    def validate(self) -> None:
        """Raises GazeError naming the field and the allowed range."""
        checks = {
            "min_confidence": (0.0 <= self.min_confidence <= 1.0, "in [0, 1]"),
            "max_pose_gap_s": (self.max_pose_gap_s > 0.0, "> 0 (seconds)"),
            "cone_half_angle_deg": (0.0 <= self.cone_half_angle_deg < 45.0, "in [0, 45)"),
            "goas_window": (
                isinstance(self.goas_window, numbers.Integral) and self.goas_window >= 2,
                "an integer >= 2 (samples)",
            ),
            "goas_max_gap_s": (self.goas_max_gap_s > 0.0, "> 0 (seconds)"),
        }
        for key, (ok, expected) in checks.items():
            if not ok:
                raise GazeError(f"gaze config {key} is {getattr(self, key)}; expected {expected}")


@dataclass
class GazeTable:
    """Per-sample gaze quantities of a recording; columns of GOA/GOAS are ``column_names``."""

    column_names: tuple[str, ...]  # the n objects, then the support surface
    t_s: np.ndarray  # (N,)
    valid: np.ndarray  # (N,) bool
    gaze_object: np.ndarray  # (N,) int: -1 none, else a column of GOA/GOAS
    hit_W_m: np.ndarray  # (N, 3) world point of the gaze object hit; NaN if none
    goa_rad: np.ndarray  # (N, n + 1)
    goas_rad_s: np.ndarray  # (N, n + 1)
    ray_origin_W_m: np.ndarray  # (N, 3)
    ray_dir_W: np.ndarray  # (N, 3) unit

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def gaze_object_name(self) -> np.ndarray:
        """(N,) names of the gaze objects, '' where none."""
        names = np.array(("",) + tuple(self.column_names), dtype=object)
        return names[self.gaze_object + 1]


def body_poses_at(
    recording: Recording, body: str, t_s: np.ndarray, max_gap_s: float, where: str = "recording"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p_WB (N, 3), R_WB (N, 3, 3), ok (N,)) of a recorded body at the gaze times.

    ``where`` names the poses file in the error raised when the body has no poses.
    """
    if body not in recording.poses:
        raise GazeError(
            f"{where}: no poses for body '{body}' (the gaze needs the head's and every meta"
            f" object's); bodies with poses: {allowed(recording.poses) or 'none'}"
        )
    p, q, ok = interpolate_poses(recording.poses[body], t_s, max_gap_s)
    return p, quat_to_matrix(q), ok


def recording_object_poses(
    recording: Recording,
    targets: GazeTargets,
    t_s: np.ndarray,
    max_gap_s: float,
    where: str = "recording",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(p_WO (N, K, 3), R_WO (N, K, 3, 3), ok (N,)) of the targets' objects; ok = all known."""
    n, k = len(t_s), targets.n_objects
    p_WO = np.empty((n, k, 3))
    R_WO = np.empty((n, k, 3, 3))
    ok = np.ones(n, dtype=bool)
    for j, name in enumerate(targets.names):
        p_WO[:, j], R_WO[:, j], ok_j = body_poses_at(recording, name, t_s, max_gap_s, where)
        ok &= ok_j
    return p_WO, R_WO, ok


def compute_gaze_table(
    recording: Recording,
    config: GazeConfig = GazeConfig(),
    *,
    base_dir: Path | None = None,
    targets: GazeTargets | None = None,
) -> GazeTable:
    """Gaze rays, gaze objects, GOA and GOAS of every gaze sample of a recording.

    ``base_dir`` (the recording folder) resolves relative mesh paths of the meta; ``targets``
    (built once, e.g. for many recordings of one activity) skips loading the meshes.
    """
    config.validate()
    if targets is None:
        targets = targets_from_recording(recording, base_dir)
    gaze = recording.gaze
    t_s = np.asarray(gaze.t_s, dtype=float)
    n = len(t_s)
    where = str(Path(base_dir) / POSES_FILE) if base_dir is not None else "recording"
    gap = config.max_pose_gap_s
    p_WH, R_WH, head_ok = body_poses_at(recording, HEAD_BODY, t_s, gap, where)
    p_WO, R_WO, objects_ok = recording_object_poses(recording, targets, t_s, gap, where)
    origin, direction, valid = world_gaze_rays(
        gaze.uv_px, gaze.confidence, recording.meta.camera, recording.meta.head_T_camera,
        p_WH, R_WH, config.min_confidence, valid_in=head_ok & objects_ok,
    )
    columns = targets.n_objects + 1
    gaze_object = np.full(n, NO_TARGET)
    hit = np.full((n, 3), np.nan)
    goa = np.full((n, columns), np.nan)
    v = np.flatnonzero(valid)
    if len(v):
        hits = cast_gaze(targets, origin[v], direction[v], p_WO[v], R_WO[v], config.cone_rad)
        gaze_object[v] = hits.index
        hit[v] = hits.p_W_m
        goa[v] = gaze_object_angles(targets, origin[v], direction[v], p_WO[v], R_WO[v])
    goas = goas_rad_s(t_s, goa, valid, config.goas_window, config.goas_max_gap_s)
    return GazeTable(
        column_names=targets.column_names,
        t_s=t_s,
        valid=valid,
        gaze_object=gaze_object,
        hit_W_m=hit,
        goa_rad=goa,
        goas_rad_s=goas,
        ray_origin_W_m=origin,
        ray_dir_W=direction,
    )
