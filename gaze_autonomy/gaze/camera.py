"""The scene camera: OpenCV distortion, pixel ↔ ray, and the camera ↔ head ↔ world frames.

Conventions (OpenCV): camera frame C has x right, y down, z forward; pixel (0, 0) is the
centre of the top-left pixel, so the image covers u ∈ [-0.5, width - 0.5],
v ∈ [-0.5, height - 0.5]. Normalised coordinates are (x/z, y/z) of a point in C.

Distortion is OpenCV's rational model, (k1, k2, p1, p2[, k3[, k4, k5, k6]]) with missing
coefficients zero:

    r² = x² + y²,  g = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)
    x_d = x g + 2 p1 x y + p2 (r² + 2 x²)
    y_d = y g + p1 (r² + 2 y²) + 2 p2 x y

The inverse has no closed form; :func:`undistort_normalized` solves it by Newton's method
with the analytic Jacobian, started from one fixed-point step (OpenCV's own iteration, which
alone converges slowly or not at all at the corners of wide-angle lenses), to 1e-10 in
normalised units, i.e. far below 0.01 px. Every function works on one sample or a whole
recording: arrays (N, 2) or (N, 3).
"""

import functools
import math
from collections.abc import Sequence

import numpy as np

from gaze_autonomy.errors import GazeError
from gaze_autonomy.recording import types as recording_types
from gaze_autonomy.recording.types import CameraIntrinsics, PoseXyzQuat
from gaze_autonomy.transforms import compose, invert, quat_rotate, transform_points

# Normalised-coordinate residual at which the inverse is converged (1e-7 px at f = 1000 px).
UNDISTORT_TOLERANCE = 1e-10
# Newton iterations allowed; realistic lenses converge in 2–5 from the fixed-point start. A row
# not converged by then has no inverse (outside the lens model's monotonic region): it becomes
# NaN instead of a wrong ray.
UNDISTORT_MAX_ITERATIONS = 30
_ALLOWED_LENGTHS = (0, 4, 5, 8)


def _distortion_tuple(distortion: Sequence[float] | CameraIntrinsics) -> tuple:
    if isinstance(distortion, CameraIntrinsics):
        distortion = distortion.distortion
    return tuple(map(float, distortion))


@functools.lru_cache(maxsize=64)
def _coefficient_tuple(distortion: tuple) -> tuple:
    """The 8 coefficients as plain floats (cached: the online path calls this per sample)."""
    return tuple(float(c) for c in distortion_coefficients(distortion))


def distortion_coefficients(distortion: Sequence[float] | CameraIntrinsics) -> np.ndarray:
    """The 8 rational-model coefficients (k1, k2, p1, p2, k3, k4, k5, k6), zero-padded."""
    d = np.asarray(_distortion_tuple(distortion))
    if len(d) not in _ALLOWED_LENGTHS or not np.all(np.isfinite(d)):
        raise GazeError(
            f"camera distortion {list(d)} has {len(d)} coefficients; expected OpenCV's "
            "(k1, k2, p1, p2, k3) or (k1, k2, p1, p2, k3, k4, k5, k6), all finite"
        )
    out = np.zeros(8)
    out[: len(d)] = d
    return out


def _check_camera(cam: CameraIntrinsics) -> None:
    if not (cam.width > 0 and cam.height > 0 and cam.fx > 0 and cam.fy > 0):
        raise GazeError(
            f"camera width {cam.width}, height {cam.height}, fx {cam.fx}, fy {cam.fy}: "
            "all must be > 0"
        )
    if not (math.isfinite(cam.cx) and math.isfinite(cam.cy)):
        raise GazeError(f"camera cx {cam.cx}, cy {cam.cy}: both must be finite")


def _as_rows(a: np.ndarray, width: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != width:
        raise GazeError(f"{name} has shape {a.shape}; expected (N, {width})")
    return a


def _distort_xy(x, y, d: tuple):
    """Distorted (x_d, y_d), radial gain g, and the symmetric Jacobian (a, b, c) =
    (∂x_d/∂x, ∂x_d/∂y = ∂y_d/∂x, ∂y_d/∂y); plain arithmetic, so floats and arrays alike."""
    k1, k2, p1, p2, k3, k4, k5, k6 = d
    r2 = x * x + y * y
    num = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1.0 + r2 * (k4 + r2 * (k5 + r2 * k6))
    g = num / den
    dnum = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    dden = k4 + r2 * (2.0 * k5 + 3.0 * k6 * r2)
    dg = (dnum * den - num * dden) / (den * den)  # dg/d(r²)
    xy = x * y
    xd = x * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * x * x)
    yd = y * g + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * xy
    a = g + 2.0 * x * x * dg + 2.0 * p1 * y + 6.0 * p2 * x
    b = 2.0 * xy * dg + 2.0 * p1 * x + 2.0 * p2 * y
    c = g + 2.0 * y * y * dg + 6.0 * p1 * y + 2.0 * p2 * x
    return xd, yd, g, a, b, c


def distort_normalized(
    xy: np.ndarray, distortion: Sequence[float] | CameraIntrinsics
) -> np.ndarray:
    """Distorted normalised coordinates (N, 2) of ideal ones (N, 2) (OpenCV rational model)."""
    xy = _as_rows(xy, 2, "xy")
    d = _coefficient_tuple(_distortion_tuple(distortion))
    xd, yd, *_ = _distort_xy(xy[:, 0], xy[:, 1], d)
    return np.stack([xd, yd], axis=1)


def _newton_start(xd, yd, d):
    """One fixed-point step, x = (x_d - tangential(x_d)) / g(x_d): a good start for barrel
    and pincushion lenses alike, from which Newton converges quadratically."""
    fxd, fyd, g, *_ = _distort_xy(xd, yd, d)
    return (xd - fxd + xd * g) / g, (yd - fyd + yd * g) / g


def _newton_residual_and_step(x, y, xd, yd, d):
    """The residual x_d - f(x) and the Newton step J⁻¹ · residual (floats or arrays)."""
    fx, fy, _g, a, b, c = _distort_xy(x, y, d)
    ex, ey = xd - fx, yd - fy
    det = a * c - b * b
    return ex, ey, (c * ex - b * ey) / det, (a * ey - b * ex) / det


def undistort_normalized(
    xy_d: np.ndarray, distortion: Sequence[float] | CameraIntrinsics
) -> np.ndarray:
    """Ideal normalised coordinates (N, 2) whose distortion is ``xy_d`` (N, 2); NaN if none.

    NaN input rows stay NaN; rows where Newton does not converge (outside the lens model's
    invertible region, e.g. the extreme corners of the Pupil Neon calibration, whose model
    reaches at most 969 px from the principal point) become NaN. Each row iterates until it
    alone has converged, so a row's answer does not depend on the other rows (the one-sample
    path :func:`undistort_point` gives the same numbers).
    """
    xy_d = _as_rows(xy_d, 2, "xy_d")
    d = _coefficient_tuple(_distortion_tuple(distortion))
    xd, yd = xy_d[:, 0], xy_d[:, 1]
    with np.errstate(all="ignore"):
        x, y = _newton_start(xd, yd, d)
        converged = np.zeros(len(xd), dtype=bool)
        for _ in range(UNDISTORT_MAX_ITERATIONS):
            ex, ey, dx, dy = _newton_residual_and_step(x, y, xd, yd, d)
            converged = (np.abs(ex) <= UNDISTORT_TOLERANCE) & (np.abs(ey) <= UNDISTORT_TOLERANCE)
            # NaN rows never converge but must not hold the loop open.
            active = ~converged & np.isfinite(ex) & np.isfinite(ey)
            if not active.any():
                break
            x = np.where(active, x + dx, x)
            y = np.where(active, y + dy, y)
    out = np.stack([x, y], axis=1)
    out[~converged] = np.nan
    return out


def undistort_point(x_d: float, y_d: float, distortion: Sequence[float]) -> tuple[float, float]:
    """One sample of :func:`undistort_normalized` in plain floats (the online path's speed).

    Same arithmetic in the same order, hence the same numbers; (nan, nan) where it fails.
    """
    d = _coefficient_tuple(_distortion_tuple(distortion))
    nan = (float("nan"), float("nan"))
    if not (math.isfinite(x_d) and math.isfinite(y_d)):
        return nan
    try:
        x, y = _newton_start(x_d, y_d, d)
        for _ in range(UNDISTORT_MAX_ITERATIONS):
            ex, ey, dx, dy = _newton_residual_and_step(x, y, x_d, y_d, d)
            if abs(ex) <= UNDISTORT_TOLERANCE and abs(ey) <= UNDISTORT_TOLERANCE:
                return x, y
            if not (math.isfinite(ex) and math.isfinite(ey)):
                return nan
            x, y = x + dx, y + dy
    except (ZeroDivisionError, OverflowError):
        return nan
    return nan


def project_points(p_C: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Pixels (N, 2) of camera-frame points (N, 3), with distortion; NaN where z <= 0."""
    _check_camera(cam)
    p_C = _as_rows(p_C, 3, "p_C")
    z = p_C[:, 2]
    ahead = z > 0.0
    safe_z = np.where(ahead, z, 1.0)
    xy = p_C[:, :2] / safe_z[:, None]
    xy[~ahead] = np.nan
    xd = distort_normalized(xy, cam.distortion)
    return np.stack([cam.fx * xd[:, 0] + cam.cx, cam.fy * xd[:, 1] + cam.cy], axis=1)


def pixels_to_rays(uv_px: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Unit rays (N, 3) in the camera frame through pixels (N, 2); NaN rows for NaN pixels.

    Rows are also NaN where the lens model has no inverse (see :func:`undistort_normalized`).
    """
    uv_px = _as_rows(uv_px, 2, "uv_px")
    if len(uv_px) == 1:
        return np.array([pixel_to_ray_floats(*uv_px[0].tolist(), cam)])
    _check_camera(cam)
    xd = (uv_px[:, 0] - cam.cx) / cam.fx
    yd = (uv_px[:, 1] - cam.cy) / cam.fy
    xy = undistort_normalized(np.stack([xd, yd], axis=1), cam.distortion)
    x, y = xy[:, 0], xy[:, 1]
    norm = np.sqrt(x * x + y * y + 1.0)
    return np.stack([x / norm, y / norm, 1.0 / norm], axis=1)


def pixel_to_ray_floats(u: float, v: float, cam: CameraIntrinsics) -> tuple[float, float, float]:
    """One row of :func:`pixels_to_rays` in plain floats, the same arithmetic in the same
    order: in the reconstructor's update it saves 270–800 µs (the Newton undistortion on
    one-row arrays) of a ~250 µs step (gaze/README.md, "Speed")."""
    _check_camera(cam)
    x, y = undistort_point((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, cam.distortion)
    norm = math.sqrt(x * x + y * y + 1.0)
    return x / norm, y / norm, 1.0 / norm


def pixels_in_image(uv_px: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Whether each pixel (N, 2) lies on the image (False for NaN); shapes checked."""
    return recording_types.pixels_in_image(_as_rows(uv_px, 2, "uv_px"), cam)


def pixel_in_image_floats(u: float, v: float, cam: CameraIntrinsics) -> bool:
    """One row of :func:`pixels_in_image` in plain floats."""
    return -0.5 <= u <= cam.width - 0.5 and -0.5 <= v <= cam.height - 0.5


def camera_pose_in_world(
    p_WH: np.ndarray, q_WH: np.ndarray, head_T_camera: PoseXyzQuat
) -> tuple[np.ndarray, np.ndarray]:
    """X_WC = X_WH · X_HC for head poses (N, 3), (N, 4): the camera's (p_WC, q_WC)."""
    return compose(p_WH, q_WH, np.asarray(head_T_camera.xyz), np.asarray(head_T_camera.quat_wxyz))


def camera_rays_to_world(
    d_C: np.ndarray, p_WH: np.ndarray, q_WH: np.ndarray, head_T_camera: PoseXyzQuat
) -> tuple[np.ndarray, np.ndarray]:
    """World rays (origin p_WC (N, 3), unit direction d_W (N, 3)) of camera-frame rays d_C."""
    p_WC, q_WC = camera_pose_in_world(p_WH, q_WH, head_T_camera)
    return p_WC, quat_rotate(q_WC, d_C)


def world_points_to_camera(
    p_W: np.ndarray, p_WH: np.ndarray, q_WH: np.ndarray, head_T_camera: PoseXyzQuat
) -> np.ndarray:
    """Camera-frame points p_C (N, 3) of world points p_W (N, 3) seen from head poses X_WH."""
    p_WC, q_WC = camera_pose_in_world(p_WH, q_WH, head_T_camera)
    p_CW, q_CW = invert(p_WC, q_WC)
    return transform_points(p_CW, q_CW, p_W)
