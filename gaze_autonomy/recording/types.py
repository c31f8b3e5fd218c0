"""In-memory form of a ``gaze-autonomy/recording@1`` folder (see DESIGN.md, "Recording format").

Arrays are numpy, time in seconds from the recording's start, world frame z up in metres,
quaternions w-first. Missing gaze (blinks, dropouts) is NaN in ``uv_px``; nothing is dropped.
"""

from dataclasses import dataclass, field

import numpy as np

SCHEMA = "gaze-autonomy/recording@1"
HANDS = ("left", "right")
VERBS = ("reach", "move", "set_down", "manipulate")
HAND_BODIES = ("left_hand", "right_hand")
HEAD_BODY = "head"


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole + OpenCV distortion of the scene camera (pixels; origin top-left, v down).

    ``distortion`` is OpenCV's (k1, k2, p1, p2, k3) or (k1, k2, p1, p2, k3, k4, k5, k6).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)


def pixels_in_image(uv_px: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Whether each pixel (..., 2) lies on ``cam``'s image (False for NaN).

    Pixel centres sit at integers, so the image spans [-0.5, width - 0.5] × [-0.5, height - 0.5].
    """
    uv_px = np.asarray(uv_px, dtype=float)
    return ((uv_px >= -0.5) & (uv_px <= (cam.width - 0.5, cam.height - 0.5))).all(axis=-1)


@dataclass(frozen=True)
class PoseXyzQuat:
    """A rigid transform as a translation (m) and a unit quaternion (w, x, y, z)."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quat_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class ObjectEntry:
    """An object of the recording: its mesh (object frame) and centre of mass (object frame, m)."""

    name: str
    mesh: str  # path relative to the recording folder, absolute, or package://gaze_autonomy/...
    center_of_mass: tuple[float, float, float]


@dataclass(frozen=True)
class SupportSurface:
    """The support surface (table): a plane at world z = ``height`` (m), or a mesh."""

    name: str = "table"
    height: float | None = None
    mesh: str | None = None


@dataclass
class Meta:
    """``meta.json``. ``extra`` keeps any further keys (importer counts, original start time)."""

    subject: str
    activity: str
    trial: int
    dominant_hand: str  # "left" | "right"
    gaze_rate_hz: float
    pose_rate_hz: float
    camera: CameraIntrinsics
    head_T_camera: PoseXyzQuat
    objects: list[ObjectEntry]
    support_surface: SupportSurface
    schema: str = SCHEMA
    extra: dict = field(default_factory=dict)


@dataclass
class GazeSamples:
    """``gaze.csv``: N samples. ``uv_px`` is NaN where the tracker gave no gaze."""

    t_s: np.ndarray  # (N,)
    uv_px: np.ndarray  # (N, 2)
    confidence: np.ndarray  # (N,) in [0, 1]

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass
class BodyTrajectory:
    """One body's rows of ``poses.csv``: M timestamped poses of the body in the world."""

    t_s: np.ndarray  # (M,) strictly increasing
    xyz_m: np.ndarray  # (M, 3)
    quat_wxyz: np.ndarray  # (M, 4) unit

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True)
class LabelSegment:
    """One row of ``labels.csv``: one hand's action primitive over [t_start_s, t_end_s)."""

    t_start_s: float
    t_end_s: float
    hand: str  # "left" | "right"
    verb: str  # one of VERBS
    target: str  # object name, the support surface's name, or ""
    held: str = ""  # object name or ""
    subverb: str = ""  # for manipulate: open, close, stir, scoop, pour, ...


@dataclass
class Recording:
    """A whole recording@1 folder in memory."""

    meta: Meta
    gaze: GazeSamples
    poses: dict[str, BodyTrajectory]  # body name -> trajectory ("head", hands, objects)
    labels: list[LabelSegment] | None = None
