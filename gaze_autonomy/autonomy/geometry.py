"""Object geometry the planner and the post-conditions share: frames, mouths, hulls, poses.

Poses are 4×4 homogeneous matrices named by frames (``X_WO``: object in world). Frames come
from the catalogue (``frames``: grasp, contents, lid_seat; ``regions``: spout, bowl, nozzle...).
"""

import functools

import numpy as np

from gaze_autonomy.errors import SceneError, allowed
from gaze_autonomy.scene.catalogue import object_mesh, object_spec
from gaze_autonomy.transforms import matrix_to_quat, quat_from_rpy, quat_to_matrix, slerp


def X(R=None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


def rotation(axis, angle_rad: float) -> np.ndarray:
    """Rotation matrix about a unit ``axis`` by ``angle_rad`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1 - np.cos(angle_rad)) * K @ K


def rotate_about(X_WA: np.ndarray, p_W, axis_W, angle_rad: float) -> np.ndarray:
    """``X_WA`` turned by ``angle_rad`` about the world line through ``p_W`` along ``axis_W``."""
    R = rotation(axis_W, angle_rad)
    p = np.asarray(p_W, dtype=float)
    out = X_WA.copy()
    out[:3, :3] = R @ X_WA[:3, :3]
    out[:3, 3] = R @ (X_WA[:3, 3] - p) + p
    return out


def translated(X_WA: np.ndarray, d_W) -> np.ndarray:
    out = X_WA.copy()
    out[:3, 3] = out[:3, 3] + np.asarray(d_W, dtype=float)
    return out


# Grasps the planner may also take turned half a turn about the object's vertical axis, where
# its body is the same so turned: the spray bottle's rounded-rectangle body pinched across its
# depth from the other face. With its one catalogue grasp, a bottle turned by the arm's moves
# (or knocked) could face that grasp away from the arm, and every reach was refused ("pre-grasp:
# point 0 misses its tolerance by 127 mm"; cleaning sponge, recogniser, seed 0). The planner's
# alone: the simulated person's hands keep the catalogue's frames (a frame added there would
# change the corpus).
HALF_TURN_GRASPS = {"spray_bottle": ("grasp",)}
HALF_TURN_SUFFIX = "_half_turn"


def frame_in_object(name: str, frame: str) -> np.ndarray:
    """X_OF of a catalogue frame or region of object ``name`` (or of a grasp of
    ``HALF_TURN_GRASPS`` turned half a turn about the object's z axis: ``<grasp>_half_turn``)."""
    base = frame.removesuffix(HALF_TURN_SUFFIX)
    if base != frame and base in HALF_TURN_GRASPS.get(name, ()):
        return X(Rz(np.pi)) @ frame_in_object(name, base)
    spec = object_spec(name)
    f = spec.frames.get(frame) or spec.regions.get(frame)
    if f is None:
        raise SceneError(f"object '{name}' has no frame or region '{frame}'; it has "
                         f"{allowed([*spec.frames, *spec.regions])}")
    return X(quat_to_matrix(quat_from_rpy(np.asarray(f.rpy_rad))), f.xyz_m)


def grasp_frame_names(name: str) -> list[str]:
    """The object's grasp frames, the primary ``grasp`` first (then the others, and the
    half-turned ones of ``HALF_TURN_GRASPS``)."""
    frames = [f for f in object_spec(name).frames if f.startswith("grasp")]
    turned = [f + HALF_TURN_SUFFIX for f in HALF_TURN_GRASPS.get(name, ()) if f in frames]
    return sorted(frames, key=lambda f: (f != "grasp", f)) + turned


def mouth(name: str) -> tuple[float, float]:
    """(inner radius, rim height) of a container's opening, in its object frame (m)."""
    d = object_spec(name).dims_m
    if "neck_radius" in d:
        return d["neck_radius"] - d["neck_wall"], d["neck_top_z"]
    if "outer_radius" in d and "wall" in d:
        return d["outer_radius"] - d["wall"], d["height"]
    raise SceneError(f"object '{name}' is not an open container")


@functools.cache
def hull_vertices(name: str) -> np.ndarray:
    """Convex-hull vertices (N, 3) of the object's mesh in its frame."""
    return np.asarray(object_mesh(name).convex_hull.vertices, dtype=float)


def hull_2d(points_xy) -> np.ndarray:
    """Vertices (K, 2) of the convex hull of planar points (N, 2): an outline seen from above."""
    from scipy.spatial import ConvexHull

    points_xy = np.asarray(points_xy, dtype=float)
    return points_xy[ConvexHull(points_xy).vertices]


def polygon_distances(points_xy, polygon_xy) -> np.ndarray:
    """Distances (N,) from points (N, 2) to a convex polygon (K, 2, counter-clockwise, as
    ``hull_2d`` gives it); 0 inside."""
    p = np.asarray(points_xy, dtype=float)[:, None]  # (N, 1, 2)
    a = np.asarray(polygon_xy, dtype=float)[None]  # (1, K, 2)
    e = np.roll(a, -1, axis=1) - a
    w = p - a
    t = np.clip(np.sum(w * e, axis=2) / np.sum(e * e, axis=2), 0.0, 1.0)
    d = np.min(np.linalg.norm(w - t[..., None] * e, axis=2), axis=1)
    inside = np.all(e[..., 0] * w[..., 1] - e[..., 1] * w[..., 0] >= 0.0, axis=1)
    return np.where(inside, 0.0, d)


def lowest_z(name: str, X_WO: np.ndarray) -> float:
    return float(np.min(hull_vertices(name) @ X_WO[:3, :3].T[:, 2] + X_WO[2, 3]))


def highest_z(name: str, X_WO: np.ndarray) -> float:
    return float(np.max(hull_vertices(name) @ X_WO[:3, :3].T[:, 2] + X_WO[2, 3]))


@functools.cache
def footprint_radius_m(name: str) -> float:
    """Radius of the object's footprint about its z axis (the farthest hull point)."""
    v = hull_vertices(name)
    return float(np.max(np.hypot(v[:, 0], v[:, 1])))


def tilt_rad(X_WO: np.ndarray) -> float:
    """Angle between the object's z axis and world up."""
    return float(np.arccos(np.clip(X_WO[2, 2], -1.0, 1.0)))


def yaw_rad(X_WO: np.ndarray) -> float:
    """Heading of the object's x axis projected on the table (its y axis if x is vertical)."""
    x = X_WO[:3, 0]
    if np.hypot(x[0], x[1]) < 0.3:
        y = X_WO[:3, 1]
        return float(np.arctan2(y[1], y[0]) - np.pi / 2)
    return float(np.arctan2(x[1], x[0]))


def Rz(angle_rad: float) -> np.ndarray:
    return rotation((0.0, 0.0, 1.0), angle_rad)


def angle_between(R_a: np.ndarray, R_b: np.ndarray) -> float:
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def interpolate_poses(X_a: np.ndarray, X_b: np.ndarray, step_m: float = 0.02,
                      step_rad: float = np.deg2rad(10.0)) -> list[np.ndarray]:
    """Poses from X_a (excluded) to X_b (included), at most ``step_m``/``step_rad`` apart."""
    distance = np.linalg.norm(X_b[:3, 3] - X_a[:3, 3])
    angle = angle_between(X_a[:3, :3], X_b[:3, :3])
    n = max(1, int(np.ceil(max(distance / step_m, angle / step_rad))))
    q_a, q_b = matrix_to_quat(X_a[:3, :3]), matrix_to_quat(X_b[:3, :3])
    poses = []
    for k in range(1, n + 1):
        tau = k / n
        R = quat_to_matrix(slerp(q_a, q_b, np.array(tau)))
        poses.append(X(R, (1 - tau) * X_a[:3, 3] + tau * X_b[:3, 3]))
    return poses
