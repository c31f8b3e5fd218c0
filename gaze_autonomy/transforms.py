"""Vectorised quaternion and rigid-transform maths on numpy arrays (w-first quaternions).

Pure functions used both offline (whole recordings) and inside Drake systems. Shapes: a
quaternion is (..., 4) as (w, x, y, z); a point or vector is (..., 3); matrices (..., 3, 3).
"""

import numpy as np


def _components(a, n: int) -> tuple:
    """The ``n`` components along the last axis of ``a`` (views): what unpacking
    ``np.moveaxis(a, -1, 0)`` gives, without its axis bookkeeping (tens of microseconds a call,
    most of the time of these functions on the single rows of the online systems)."""
    a = np.asarray(a, dtype=float)
    if a.ndim == 0 or a.shape[-1] != n:
        raise ValueError(f"expected {n} components on the last axis; got shape {a.shape}")
    return tuple(a[..., i] for i in range(n))


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with w >= 0 (one representative of q and -q)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Hamilton product q1 ⊗ q2 (apply q2 first, then q1)."""
    w1, x1, y1, z1 = _components(q1, 4)
    w2, x2, y2, z2 = _components(q2, 4)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """The inverse rotation of unit quaternions."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = _components(q, 4)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (w >= 0) of rotation matrices (..., 3, 3), Shepperd's method."""
    R = np.asarray(R, dtype=float)
    batch = R.shape[:-2]
    m = R.reshape(-1, 3, 3)
    q = np.empty((len(m), 4))
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]], axis=1)
    case = np.where(tr > diag.max(axis=1), 3, diag.argmax(axis=1))
    for c in range(4):
        idx = case == c
        if not idx.any():
            continue
        r = m[idx]
        if c == 3:
            s = 2.0 * np.sqrt(1.0 + tr[idx])
            q[idx] = np.stack(
                [0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                 (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
        else:
            i, j, k = c, (c + 1) % 3, (c + 2) % 3
            s = 2.0 * np.sqrt(1.0 + r[:, i, i] - r[:, j, j] - r[:, k, k])
            v = np.empty((idx.sum(), 4))
            v[:, 0] = (r[:, k, j] - r[:, j, k]) / s
            v[:, 1 + i] = 0.25 * s
            v[:, 1 + j] = (r[:, j, i] + r[:, i, j]) / s
            v[:, 1 + k] = (r[:, k, i] + r[:, i, k]) / s
            q[idx] = v
    return quat_normalize(q).reshape(*batch, 4)


def quat_from_rpy(rpy_rad: np.ndarray) -> np.ndarray:
    """Quaternions of roll-pitch-yaw angles (Drake's RollPitchYaw: R = Rz(y) Ry(p) Rx(r))."""
    r, p, y = _components(np.asarray(rpy_rad, dtype=float) / 2.0, 3)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return quat_normalize(
        np.stack(
            [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ],
            axis=-1,
        )
    )


def quat_from_axis_angle(axis: np.ndarray, angle_rad: np.ndarray) -> np.ndarray:
    """Quaternions rotating by ``angle_rad`` about unit ``axis`` (broadcasting)."""
    axis = np.asarray(axis, dtype=float)
    half = 0.5 * np.asarray(angle_rad, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotates vectors ``v`` (..., 3) by unit quaternions ``q`` (..., 4)."""
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (broadcasting): np.cross's arithmetic (the same bits), without
    its per-call axis bookkeeping, which dominates for the single vectors of the online
    systems."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_angle_rad(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """The rotation angle between unit quaternions, in [0, π]."""
    d = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def slerp(q0: np.ndarray, q1: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation from q0 (tau = 0) to q1 (tau = 1), shortest arc."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    tau = np.asarray(tau, dtype=float)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    near = sin_theta < 1e-9
    safe = np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - tau, np.sin((1.0 - tau) * theta) / safe)
    w1 = np.where(near, tau, np.sin(tau * theta) / safe)
    return quat_normalize(w0 * q0 + w1 * q1)


def transform_points(xyz: np.ndarray, quat_wxyz: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points ``p`` given in frame B expressed in A, where X_AB = (xyz, quat_wxyz)."""
    return np.asarray(xyz, dtype=float) + quat_rotate(quat_wxyz, p)


def compose(xyz_ab, q_ab, xyz_bc, q_bc) -> tuple[np.ndarray, np.ndarray]:
    """X_AC = X_AB · X_BC for (xyz, quat) pairs (broadcasting)."""
    return transform_points(xyz_ab, q_ab, xyz_bc), quat_multiply(q_ab, q_bc)


def invert(xyz_ab, q_ab) -> tuple[np.ndarray, np.ndarray]:
    """X_BA from X_AB for (xyz, quat) pairs."""
    q_ba = quat_conjugate(q_ab)
    return -quat_rotate(q_ba, xyz_ab), q_ba
