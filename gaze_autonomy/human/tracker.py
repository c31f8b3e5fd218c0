"""The head-mounted eye tracker: how it turns the true gaze into scene-camera pixels.

The paper's ISCAN ETL-500 reports a gaze point in its scene camera at 60 Hz with ~1.4°
accuracy and 0.1° precision. This model reproduces what makes such data hard:

- Parallax: the tracker is calibrated on targets at ``calibration_depth_m``; it reports the
  camera pixel of the point at that distance along the eye's line of sight, so gaze at
  nearer or farther points is off by roughly baseline × |1/d − 1/d_cal| (the camera sits a
  few centimetres from the eye).
- Calibration bias: a constant per-subject offset of 1–1.5° (accuracy, FACTS.md).
- Slippage: the headset shifts on the head, a slow random walk (Niehorster et al. 2020).
- Precision: white noise; ``precision_deg`` is the RMS sample-to-sample distance, so each
  axis has s.d. precision / 2.
- Data loss: blinks (no pupil; the samples next to a blink carry lower confidence and an
  eyelid artefact pulling the estimate down), short dropouts, and rare glitch samples with
  a large error and low confidence.

Errors are angles about the camera's axes, applied to the ray before projection; the
pixel then goes through the camera's distortion (``gaze.camera.project_points``).
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.human.gaze_model import EyeEvents, interval_mask
from gaze_autonomy.human.subjects import SubjectParams
from gaze_autonomy.recording.types import CameraIntrinsics, PoseXyzQuat

GAZE_RATE_HZ = 60.0
# The scene camera: 640 x 480, ~65° horizontal field of view, mild barrel distortion.
CAMERA = CameraIntrinsics(
    width=640,
    height=480,
    fx=500.0,
    fy=500.0,
    cx=319.5,
    cy=239.5,
    distortion=(-0.21, 0.05, 0.0004, -0.0003, 0.0),
)
# Head frame: origin between the eyes, x forward, y left, z up. The tracked (right) eye, and
# the scene camera on the headband above it, looking 5° below the head's forward axis.
EYE_H_M = np.array([0.0, -0.032, 0.0])
CAMERA_PITCH_RAD = np.deg2rad(5.0)


def _head_T_camera() -> PoseXyzQuat:
    from gaze_autonomy.transforms import matrix_to_quat

    c, s = np.cos(CAMERA_PITCH_RAD), np.sin(CAMERA_PITCH_RAD)
    z_C = np.array([c, 0.0, -s])  # optical axis, in the head frame
    x_C = np.array([0.0, -1.0, 0.0])  # image right = the head's right
    y_C = np.cross(z_C, x_C)  # image down
    q = matrix_to_quat(np.column_stack([x_C, y_C, z_C]))
    return PoseXyzQuat(xyz=(0.025, -0.02, 0.045), quat_wxyz=tuple(float(v) for v in q))


HEAD_T_CAMERA = _head_T_camera()
# Samples either side of a blink with reduced confidence, and the eyelid artefact (deg, down).
BLINK_EDGE_SAMPLES = 2
EYELID_ARTEFACT_DEG = (1.0, 4.0)
# Dropouts: log-normal duration (median s, log sd), bounds (s).
DROPOUT_MEDIAN_S = 0.05
DROPOUT_LOG_SD = 0.6
DROPOUT_BOUNDS_S = (1.0 / GAZE_RATE_HZ, 0.4)
# Glitches: fraction of samples, error s.d. (deg), confidence range.
GLITCH_FRACTION = 0.003
GLITCH_SD_DEG = 4.0
GLITCH_CONFIDENCE = (0.1, 0.5)
VALID_CONFIDENCE = (0.85, 1.0)
EDGE_CONFIDENCE = (0.3, 0.7)


@dataclass
class TrackerErrors:
    """Per-sample tracker output state on the gaze grid.

    ``error_deg`` (N, 2): angles about the camera's y and x axes (image u and v directions)
    added to the ray; ``valid`` (N,): a pixel is reported; ``confidence`` (N,) in [0, 1];
    ``event`` (N,): fixation/saccade are decided later; here "blink", "dropout", "glitch",
    "edge" or "".
    """

    error_deg: np.ndarray
    valid: np.ndarray
    confidence: np.ndarray
    event: np.ndarray
    dropouts_s: np.ndarray


def make_tracker_errors(
    eye: EyeEvents, subject: SubjectParams, rng: np.random.Generator
) -> TrackerErrors:
    """The tracker's errors and losses on the samples of ``eye``."""
    t = eye.t_s
    n = len(t)
    dt = float(t[1] - t[0]) if n > 1 else 1.0 / GAZE_RATE_HZ
    slip = np.cumsum(
        rng.normal(0.0, subject.slippage_deg_per_sqrt_min * np.sqrt(dt / 60.0), (n, 2)), axis=0
    )
    noise = rng.normal(0.0, subject.precision_deg / 2.0, (n, 2))
    error = np.asarray(subject.bias_deg)[None, :] + slip + noise
    T = float(t[-1]) if n else 0.0
    m = rng.poisson(subject.dropout_rate_per_min / 60.0 * T)
    starts = rng.uniform(0.0, T, m)
    lengths = np.clip(
        DROPOUT_MEDIAN_S * np.exp(rng.normal(0.0, DROPOUT_LOG_SD, m)), *DROPOUT_BOUNDS_S
    )
    dropouts = np.stack([starts, starts + lengths], 1) if m else np.zeros((0, 2))
    dropout = interval_mask(t, dropouts)
    blink = eye.blink
    # Samples next to a blink: the lid covers part of the pupil.
    near = np.zeros(n, dtype=bool)
    for k in range(1, BLINK_EDGE_SAMPLES + 1):
        near[:-k] |= blink[k:]
        near[k:] |= blink[:-k]
    edge = near & ~blink & ~dropout
    error[edge, 1] += rng.uniform(*EYELID_ARTEFACT_DEG, edge.sum())
    glitch = (rng.random(n) < GLITCH_FRACTION) & ~blink & ~dropout & ~edge
    error[glitch] += rng.normal(0.0, GLITCH_SD_DEG, (glitch.sum(), 2))
    confidence = rng.uniform(*VALID_CONFIDENCE, n)
    confidence[edge] = rng.uniform(*EDGE_CONFIDENCE, edge.sum())
    confidence[glitch] = rng.uniform(*GLITCH_CONFIDENCE, glitch.sum())
    lost = blink | dropout
    confidence[lost] = 0.0
    event = np.full(n, "", dtype=object)
    event[edge], event[glitch], event[dropout], event[blink] = "edge", "glitch", "dropout", "blink"
    return TrackerErrors(error, ~lost, confidence, event, dropouts)


def tracker_report(
    eye_W: np.ndarray,
    dir_W: np.ndarray,
    p_WH: np.ndarray,
    q_WH: np.ndarray,
    error_deg: np.ndarray,
    valid: np.ndarray,
    confidence: np.ndarray,
    calibration_depth_m: float,
    camera: CameraIntrinsics,
    head_T_camera: PoseXyzQuat,
) -> tuple[np.ndarray, np.ndarray]:
    """What the tracker reports for true gaze rays (N): pixels (N, 2) and confidence (N,).

    The tracker maps the eye's direction to the camera as calibrated at one depth (the
    parallax), turns it by the error angles ``error_deg`` (N, 2), and projects it through the
    lens; samples it lost (``valid`` False), or whose ray points behind the camera, are NaN
    with confidence 0.
    """
    from gaze_autonomy.gaze.camera import project_points, world_points_to_camera

    Q = eye_W + calibration_depth_m * dir_W
    p_C = world_points_to_camera(Q, p_WH, q_WH, head_T_camera)
    ahead = p_C[:, 2] > 0
    z = np.where(ahead, p_C[:, 2], 1.0)
    err = np.deg2rad(error_deg)
    ax = np.arctan(p_C[:, 0] / z) + err[:, 0]
    ay = np.arctan(p_C[:, 1] / z) + err[:, 1]
    uv = project_points(np.stack([np.tan(ax), np.tan(ay), np.ones_like(ax)], 1), camera)
    lost = ~valid | ~ahead | (np.abs(ax) >= np.pi / 2) | (np.abs(ay) >= np.pi / 2)
    uv[lost] = np.nan
    return uv, np.where(lost, 0.0, confidence)
