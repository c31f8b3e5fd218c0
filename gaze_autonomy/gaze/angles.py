"""Gaze object angle (GOA) and its rate (GOAS), per object and for the support surface.

GOA of an object (paper, Fig. 3): the angle between the gaze ray and the eye→centre-of-mass
vector, both from the ray's origin (the scene camera, where the gaze ray starts). In [0, π].

GOA of the support surface (our definition; the paper gives none for a plane): the angle
between the gaze ray and the eye→nearest-point-of-the-plane vector, i.e. straight down from
an eye above the table. It is π/2 minus the ray's depression below the horizon: < π/2 exactly
when the ray heads toward the table plane, small when looking down near one's own edge of the
table, π/2 at the horizon, > π/2 looking up. Unlike an angle to the table's centre it needs
only the plane (recordings may give just a height), it never saturates (an angular distance
to the table top would be 0 for every gaze on the table), and its rate is the vertical gaze
speed, which is what picking up (look down) and lifting (look up) change.

GOAS: d(GOA)/dt by a causal first-order Savitzky–Golay filter: the slope of the least-squares
line through the last ``window`` samples of the current valid run (default 5, 83 ms at
60 Hz), evaluated with the samples' real timestamps. Only past samples are used, so the
online system and the batch agree. For a signal of constant slope it is exact; otherwise it
estimates the derivative (window - 1)/2 samples back (33 ms at 60 Hz). The tracker's 0.1°
white noise gives GOAS noise of 0.1° · √(12 / (W (W² − 1))) · rate ≈ 1.9 °/s at W = 5, 60 Hz,
against 8.5 °/s for a raw difference.

Gaps: at an invalid sample GOA and GOAS are NaN (there is no ray), and the GOAS run restarts:
the first valid sample after a gap (or after two valid samples more than ``max_gap_s`` apart)
has GOAS 0 (no past to differentiate), the next ones use only the samples of the new run.
"""

import math
import numbers

import numpy as np

from gaze_autonomy.errors import GazeError
from gaze_autonomy.gaze import vec3
from gaze_autonomy.gaze.targets import GazeTargets

DEFAULT_GOAS_WINDOW = 5
# Two valid gaze samples further apart than this start a new GOAS run (3 samples at 60 Hz).
DEFAULT_GOAS_MAX_GAP_S = 0.05


def centers_of_mass_in_world(targets: GazeTargets, p_WO: np.ndarray, R_WO: np.ndarray):
    """World centres of mass (N, K, 3) of objects posed at p_WO (N, K, 3), R_WO (N, K, 3, 3)."""
    return p_WO + vec3.rotate(R_WO, targets.com_O_m)


def gaze_object_angles(
    targets: GazeTargets,
    origin_W: np.ndarray,
    dir_W: np.ndarray,
    p_WO: np.ndarray,
    R_WO: np.ndarray,
) -> np.ndarray:
    """GOA (N, n + 1) in radians: the n objects, then the support surface (module docstring).

    ``dir_W`` must be unit (it is, from the ray builders). One ray (the online step) takes
    :func:`_one_ray_angles`, the same arithmetic on floats.
    """
    if len(origin_W) == 1:
        return _one_ray_angles(targets, origin_W, dir_W, p_WO, R_WO)
    v = centers_of_mass_in_world(targets, p_WO, R_WO) - origin_W[:, None, :]  # (N, K, 3)
    d = dir_W[:, None, :]
    # The angle as atan2(|d × v|, d · v) with |d × v| = √(|v|² − (d·v)²) for |d| = 1: no
    # cross product (3x faster on one sample); its rounding, ~1e-16 / angle (1e-10 rad at a
    # microradian), is irrelevant against the tracker's 1.7e-3 rad.
    dv = vec3.dot(v, d)
    y = np.empty((len(origin_W), targets.n_objects + 1))
    x = np.empty_like(y)
    y[:, :-1] = np.sqrt(np.maximum(vec3.dot(v, v) - dv * dv, 0.0))
    x[:, :-1] = dv
    # Against straight down (up for an eye below the plane): atan2(|d_xy|, ∓d_z).
    y[:, -1] = np.sqrt(dir_W[:, 0] * dir_W[:, 0] + dir_W[:, 1] * dir_W[:, 1])
    x[:, -1] = np.where(origin_W[:, 2] >= targets.support.height_m, -dir_W[:, 2], dir_W[:, 2])
    return np.arctan2(y, x)


def _one_ray_angles(targets: GazeTargets, origin_W, dir_W, p_WO, R_WO) -> np.ndarray:
    """:func:`gaze_object_angles` of one ray, (1, n + 1): :func:`one_ray_angles_floats`."""
    return one_ray_angles_floats(targets, origin_W[0].tolist(), dir_W[0].tolist(),
                                 p_WO[0].tolist(), R_WO[0].tolist())[None]


def one_ray_angles_floats(targets: GazeTargets, origin_W, dir_W, p_WO, R_WO) -> np.ndarray:
    """:func:`gaze_object_angles` of one ray, (n + 1,), from plain floats (origin, unit
    direction: 3 each; K object positions, lists of 3, and rotations, nested 3 × 3 lists),
    operation for operation (the final arctan2 on the same numpy call, whose SIMD kernel
    differs from ``math.atan2`` in the last bit), so the same numbers
    (tests/test_gaze_geometry.py checks it bit for bit). In the sensor's update it saves
    11–93 % of the step (gaze/README.md, "Speed")."""
    ox, oy, oz = origin_W
    d = dx, dy, dz = dir_W
    y, x = [], []
    for p, R, com in zip(p_WO, R_WO, targets.com_O_floats, strict=True):
        c = vec3.rotate_floats(R, com)
        v = (p[0] + c[0] - ox, p[1] + c[1] - oy, p[2] + c[2] - oz)
        dv = vec3.dot_floats(v, d)
        y.append(math.sqrt(max(vec3.dot_floats(v, v) - dv * dv, 0.0)))
        x.append(dv)
    y.append(math.sqrt(dx * dx + dy * dy))
    x.append(-dz if oz >= targets.support.height_m else dz)
    return np.arctan2(y, x)


def _window_slope(tau_s: np.ndarray, goa: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Least-squares slopes (M, C) of goa (M, W, C) over times tau_s (M, W) where mask (M, W).

    Written as weights on the samples, slope = Σ_j w_j g_j with w_j = m_j (τ_j − τ̄) / S;
    0 where fewer than two distinct times are in the window. The sums run over j in order,
    as in the one-window twin :func:`_window_slope_floats`.
    """
    count = np.maximum(mask.sum(axis=1), 1)
    tau_mean = _sum_in_order(np.where(mask, tau_s, 0.0)) / count
    dtau = np.where(mask, tau_s - tau_mean[:, None], 0.0)
    den = _sum_in_order(dtau * dtau)[:, None]
    w = np.where(den > 0.0, dtau / np.where(den > 0.0, den, 1.0), 0.0)
    return _sum_in_order(w[:, :, None] * np.where(mask[:, :, None], goa, 0.0))


def _sum_in_order(x: np.ndarray) -> np.ndarray:
    """Σ_j x[:, j] as ((x_0 + x_1) + x_2) + …"""
    total = x[:, 0]
    for j in range(1, x.shape[1]):
        total = total + x[:, j]
    return total


def _window_slope_floats(tau_s: list, goa: list, mask: list) -> list:
    """:func:`_window_slope` of one window on floats (W times, W rows of C GOA, W flags),
    operation for operation. In the sensor's update it saves 7–84 % of the step against
    :func:`_window_slope` on one window (gaze/README.md, "Speed")."""
    count = max(sum(mask), 1)
    tau = [t if m else 0.0 for t, m in zip(tau_s, mask, strict=True)]
    tau_mean = _sum_floats_in_order(tau) / count
    dtau = [t - tau_mean if m else 0.0 for t, m in zip(tau_s, mask, strict=True)]
    den = _sum_floats_in_order([x * x for x in dtau])
    w = [x / den if den > 0.0 else 0.0 for x in dtau]
    terms = [
        [wj * (g if m else 0.0) for g in row] for wj, row, m in zip(w, goa, mask, strict=True)
    ]
    return [_sum_floats_in_order(column) for column in zip(*terms, strict=True)]


def _sum_floats_in_order(xs: list) -> float:
    """:func:`_sum_in_order` of floats."""
    total = xs[0]
    for x in xs[1:]:
        total = total + x
    return total


def _check_window(window: int, max_gap_s: float) -> None:
    if not isinstance(window, numbers.Integral) or window < 2:
        raise GazeError(f"GOAS window is {window}; expected an integer >= 2 (samples)")
    if not max_gap_s > 0:
        raise GazeError(f"GOAS max_gap_s is {max_gap_s}; expected > 0 (seconds)")


def goas_rad_s(
    t_s: np.ndarray,
    goa_rad: np.ndarray,
    valid: np.ndarray,
    window: int = DEFAULT_GOAS_WINDOW,
    max_gap_s: float = DEFAULT_GOAS_MAX_GAP_S,
) -> np.ndarray:
    """GOAS (N, C) in rad/s of a whole recording's GOA (N, C), causally (module docstring)."""
    _check_window(window, max_gap_s)
    t_s = np.asarray(t_s, dtype=float)
    valid = np.asarray(valid, dtype=bool)
    n = len(t_s)
    index = np.arange(n)
    previous_ok = np.zeros(n, dtype=bool)
    previous_ok[1:] = valid[:-1] & (np.diff(t_s) <= max_gap_s)
    run_start = np.maximum.accumulate(np.where(valid & ~previous_ok, index, 0))
    lag = np.arange(window - 1, -1, -1)  # oldest … newest
    idx = index[:, None] - lag[None, :]
    mask = (idx >= run_start[:, None]) & valid[:, None]
    idx = np.maximum(idx, 0)
    slope = _window_slope(t_s[idx] - t_s[:, None], goa_rad[idx], mask)
    return np.where(valid[:, None], slope, np.nan)


def goas_history_init(n_columns: int, window: int = DEFAULT_GOAS_WINDOW):
    """Empty online GOAS history: (times (W,), GOA (W, C), count 0)."""
    return np.zeros(window), np.zeros((window, n_columns)), 0


def goas_update(
    history_t_s: np.ndarray,
    history_goa: np.ndarray,
    count: int,
    t_s: float,
    goa_rad: np.ndarray,
    valid: bool,
    max_gap_s: float = DEFAULT_GOAS_MAX_GAP_S,
):
    """One online GOAS step: (new times, new GOA history, new count, goas (C,)).

    The history holds the last W samples of the current run, newest last; the numbers equal
    :func:`goas_rad_s` on the same samples (bit for bit: :func:`_window_slope_floats`).
    """
    window = len(history_t_s)
    _check_window(window, max_gap_s)
    if not valid:
        return history_t_s, history_goa, 0, np.full(history_goa.shape[1], np.nan)
    t_s = float(t_s)
    new_t = history_t_s.tolist()[1:] + [t_s]
    new_goa = history_goa.tolist()[1:] + [np.asarray(goa_rad, dtype=float).tolist()]
    if count > 0 and t_s - new_t[-2] > max_gap_s:
        count = 0
    count = min(count + 1, window)
    mask = [j >= window - count for j in range(window)]
    slope = _window_slope_floats([t - t_s for t in new_t], new_goa, mask)
    return np.array(new_t), np.array(new_goa), count, np.array(slope)
