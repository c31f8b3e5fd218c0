"""World gaze rays from tracker samples: pixel → camera ray → world, and which samples count.

A sample is valid when its pixel is finite and on the image, its confidence is at least the
threshold (Pupil Labs' convention: > 0.6 is usable), the lens model can invert it, the head
pose is known, and the caller's own flag (e.g. no blink) allows it. Invalid samples get NaN
rays. The ray starts at the scene camera's centre: head-mounted trackers report gaze as a
scene-camera pixel, so the camera is where the gaze ray emanates ("the eye" of the GOA).
"""

import functools
import math

import numpy as np

from gaze_autonomy.gaze import vec3
from gaze_autonomy.gaze.camera import (
    pixel_in_image_floats,
    pixel_to_ray_floats,
    pixels_in_image,
    pixels_to_rays,
)
from gaze_autonomy.recording.types import CameraIntrinsics, PoseXyzQuat
from gaze_autonomy.transforms import quat_to_matrix

DEFAULT_MIN_CONFIDENCE = 0.6


@functools.lru_cache(maxsize=16)
def _camera_in_head(head_T_camera: PoseXyzQuat) -> tuple[np.ndarray, np.ndarray]:
    """(R_HC, p_HC), converted once per camera mounting (the online path runs at 60 Hz)."""
    R_HC = quat_to_matrix(np.asarray(head_T_camera.quat_wxyz, dtype=float))
    p_HC = np.asarray(head_T_camera.xyz, dtype=float)
    R_HC.flags.writeable = False
    p_HC.flags.writeable = False
    return R_HC, p_HC


@functools.lru_cache(maxsize=16)
def _camera_in_head_floats(head_T_camera: PoseXyzQuat) -> tuple[list, tuple]:
    """:func:`_camera_in_head` as a nested list and a float triple."""
    R_HC, p_HC = _camera_in_head(head_T_camera)
    return R_HC.tolist(), tuple(p_HC.tolist())


def world_gaze_rays(
    uv_px: np.ndarray,
    confidence: np.ndarray,
    cam: CameraIntrinsics,
    head_T_camera: PoseXyzQuat,
    p_WH: np.ndarray,
    R_WH: np.ndarray,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    valid_in: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(origin p_WC (N, 3), unit direction d_W (N, 3), valid (N,)) of N gaze samples.

    ``p_WH`` (N, 3), ``R_WH`` (N, 3, 3): the head poses at the samples' times (NaN = unknown).
    One sample (the online step) takes :func:`_one_world_gaze_ray`, the same arithmetic on
    floats.
    """
    uv_px = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    confidence = np.asarray(confidence, dtype=float).reshape(-1)
    valid_in = None if valid_in is None else np.asarray(valid_in, dtype=bool).reshape(-1)
    if len(uv_px) == 1:
        return _one_world_gaze_ray(
            uv_px, confidence, cam, head_T_camera, p_WH, R_WH, min_confidence, valid_in
        )
    R_HC, p_HC = _camera_in_head(head_T_camera)
    d_H = vec3.rotate(R_HC, pixels_to_rays(uv_px, cam))
    d_W = vec3.rotate(R_WH, d_H)
    p_WC = p_WH + vec3.rotate(R_WH, p_HC)
    valid = (
        pixels_in_image(uv_px, cam)
        & (confidence >= min_confidence)
        & np.isfinite(d_W + p_WC).all(axis=1)
    )
    if valid_in is not None:
        valid &= valid_in
    keep = valid[:, None]
    return np.where(keep, p_WC, np.nan), np.where(keep, d_W, np.nan), valid


def _one_world_gaze_ray(uv_px, confidence, cam, head_T_camera, p_WH, R_WH, min_confidence,
                        valid_in):
    """:func:`world_gaze_rays` of one sample on floats (:func:`world_gaze_ray_floats`)."""
    u, v = uv_px[0].tolist()
    p_WC, d_W, valid = world_gaze_ray_floats(
        u, v, float(confidence[0]), cam, head_T_camera, p_WH.reshape(3).tolist(),
        R_WH.reshape(3, 3).tolist(), min_confidence, valid_in is None or bool(valid_in[0]))
    return np.array([p_WC]), np.array([d_W]), np.array([valid])


def world_gaze_ray_floats(u: float, v: float, confidence: float, cam: CameraIntrinsics,
                          head_T_camera: PoseXyzQuat, p_WH: list, R_WH: list,
                          min_confidence: float = DEFAULT_MIN_CONFIDENCE, valid_in: bool = True):
    """:func:`world_gaze_rays` of one sample on plain floats: (p_WC, d_W, valid), NaN triples
    when invalid, from the pixel, the confidence, the head position (3 floats) and rotation
    (nested 3 × 3 list). Operation for operation the batch's, so the same numbers
    (tests/test_gaze_geometry.py checks it bit for bit)."""
    R_HC, p_HC = _camera_in_head_floats(head_T_camera)
    d_H = vec3.rotate_floats(R_HC, pixel_to_ray_floats(u, v, cam))
    d_W = vec3.rotate_floats(R_WH, d_H)
    r = vec3.rotate_floats(R_WH, p_HC)
    p_WC = (p_WH[0] + r[0], p_WH[1] + r[1], p_WH[2] + r[2])
    valid = (
        pixel_in_image_floats(u, v, cam)
        and confidence >= min_confidence
        and vec3.all_finite((d_W[0] + p_WC[0], d_W[1] + p_WC[1], d_W[2] + p_WC[2]))
        and valid_in
    )
    if not valid:
        return (math.nan,) * 3, (math.nan,) * 3, False
    return p_WC, d_W, True
