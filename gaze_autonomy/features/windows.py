"""The recogniser's input windows: per-step channels, indexed object slots, gathered windows.

At step t_i the input is the window of per-step vectors of t_{i-w} … t_{i-1} (paper,
Figure 2B), every row of it in t_i's object order: Object 1 … n ranked by frequency in
GOS(t_i), ties to the smaller GOA (:mod:`indexing`), then the support surface. A row changes
with the window it is in, so windows are gathered from two per-step arrays, never stored:

- ``channels`` (T, n + 2, 5): per step, for the n activity objects in the activity's order,
  the support surface (column n) and an "absent" column (n + 1, for the slots of an activity
  with fewer objects than the config's n), the values GO one-hot, left-hand and right-hand
  object one-hots, GOA (rad), GOAS (rad/s);
- ``slots`` (T, n_feature_objects + 1): per step, the column of each slot.

Invalid samples (blink, dropout): GO is all zero (nothing is looked at), GOA keeps its last
valid value (π before the first: aligned with nothing), GOAS is 0. The Drake system
(:mod:`gaze_autonomy.features.systems`) fills one step at a time with :func:`fill_step`, the
batch path all steps at once with :func:`step_channels`; they give the same numbers.
"""

import numpy as np

from gaze_autonomy.errors import GazeError
from gaze_autonomy.features.config import CHANNELS, FeatureConfig

GOA_UNKNOWN_RAD = np.pi
N_CHANNELS = len(CHANNELS)


def step_channels(
    go_code: np.ndarray,
    goa_rad: np.ndarray,
    goas_rad_s: np.ndarray,
    hand_codes: np.ndarray,
) -> np.ndarray:
    """(T, n + 2, 5) float32 channels of a recording (module docstring).

    ``go_code`` (T,): gaze object as 0..n-1 (activity objects), n (support surface), or -1;
    ``goa_rad``, ``goas_rad_s`` (T, n + 1): columns the objects then the support, NaN where
    invalid; ``hand_codes`` (T, 2): left and right hand objects 0..n-1 or -1.
    """
    go_code = np.asarray(go_code)
    goa_rad = np.asarray(goa_rad, dtype=float)
    T, columns = goa_rad.shape
    if go_code.shape != (T,) or np.shape(goas_rad_s) != (T, columns) or np.shape(
        hand_codes
    ) != (T, 2):
        raise GazeError(
            f"go_code {go_code.shape}, goa {goa_rad.shape}, goas {np.shape(goas_rad_s)}, "
            f"hands {np.shape(hand_codes)}: expected (T,), (T, n+1), (T, n+1), (T, 2)"
        )
    col = np.arange(columns + 1)
    out = np.zeros((T, columns + 1, N_CHANNELS), dtype=np.float32)
    out[:, :, 0] = go_code[:, None] == col
    out[:, :, 1] = hand_codes[:, :1] == col
    out[:, :, 2] = hand_codes[:, 1:] == col
    # GOA: the last finite value (forward fill along time), π before the first.
    finite = np.isfinite(goa_rad)
    last = np.maximum.accumulate(np.where(finite, np.arange(T)[:, None], -1), axis=0)
    filled = np.take_along_axis(goa_rad, np.maximum(last, 0), axis=0)
    out[:, :columns, 3] = np.where(last >= 0, filled, GOA_UNKNOWN_RAD)
    out[:, columns, 3] = GOA_UNKNOWN_RAD
    out[:, :columns, 4] = np.nan_to_num(np.asarray(goas_rad_s, dtype=float), nan=0.0)
    return out


def fill_step(
    go_code: int,
    goa_rad: np.ndarray,
    goas_rad_s: np.ndarray,
    hand_codes: tuple[int, int],
    previous_goa_rad: np.ndarray,
) -> np.ndarray:
    """One step's (n + 2, 5) channels; ``previous_goa_rad`` (n + 1) the last step's filled GOA.

    ``go_code`` and ``hand_codes`` are ints (a code outside 0..n + 1 sets no column).
    """
    goa_rad = np.asarray(goa_rad, dtype=float)
    goas_rad_s = np.asarray(goas_rad_s, dtype=float)
    columns = len(goa_rad)
    out = np.zeros((columns + 1, N_CHANNELS), dtype=np.float32)
    for channel, code in enumerate((go_code, hand_codes[0], hand_codes[1])):
        if 0 <= code <= columns:
            out[code, channel] = 1.0
    out[:columns, 3] = np.where(np.isfinite(goa_rad), goa_rad, previous_goa_rad)
    out[columns, 3] = GOA_UNKNOWN_RAD
    # step_channels' nan_to_num in float32: NaN → 0 (±inf, ±max float64 there, are ±inf here).
    out[:columns, 4] = np.where(np.isnan(goas_rad_s), 0.0, goas_rad_s)
    return out


def slot_columns(order: np.ndarray, n_feature_objects: int) -> np.ndarray:
    """(…, n_feature_objects + 1) channel columns of Object 1 … k then the support surface.

    ``order`` (…, n) from :func:`indexing.rolling_object_order`; slots past n take the
    absent column n + 1, objects past k are left out.
    """
    order = np.asarray(order)
    n = order.shape[-1]
    lead = order.shape[:-1]
    kept = order[..., :n_feature_objects]
    pad = np.full((*lead, max(0, n_feature_objects - n)), n + 1, dtype=order.dtype)
    support = np.full((*lead, 1), n, dtype=order.dtype)
    return np.concatenate([kept, pad, support], axis=-1)


def slot_columns_floats(order: list, n_feature_objects: int) -> list:
    """:func:`slot_columns` of one step's order (a list of n ints), as a list."""
    n = len(order)
    return order[:n_feature_objects] + [n + 1] * max(0, n_feature_objects - n) + [n]


def gather_windows(
    channels: np.ndarray, slots: np.ndarray, ends: np.ndarray, config: FeatureConfig
) -> np.ndarray:
    """(N, w, F) float32 windows ending before steps ``ends`` (N,), each in its end's order.

    ``channels`` (T, n + 2, 5) and ``slots`` (T, S) of one recording (or several laid end to
    end, with every ``ends`` at least w steps into its own recording).
    """
    w = config.window_steps
    ends = np.asarray(ends, dtype=np.int64)
    rows = ends[:, None] - w + np.arange(w)[None, :]  # (N, w): t_{i-w} … t_{i-1}
    return window_from_rows(channels, rows, slots[ends], config)


def window_from_rows(
    channels: np.ndarray, rows: np.ndarray, cols: np.ndarray, config: FeatureConfig
) -> np.ndarray:
    """(N, w, F) float32: rows ``rows`` (N, w) of ``channels``, columns ``cols`` (N, S) each.

    The batch path passes a whole recording's channels; the FeatureExtractor its buffer of
    the last w steps (rows 0 … w-1) and the current slots.
    """
    # One flat take: element (row, col, channel) of the C-ordered channels is at
    # (row · (n + 2) + col) · 5 + channel, the row part (N, w, 1) plus the column-and-channel
    # part (N, 1, C · S), feature-major (all GO one-hots, then LHO, …). The values of a
    # 4-index fancy index, ~4× faster for 128 training windows (1.5 → 0.35 ms of thread
    # time); the same ~22 µs for the online path's one window.
    channels = np.ascontiguousarray(channels)
    _, n_columns, n_channels = channels.shape
    chan = np.array([CHANNELS.index(c) for c in config.channels])
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    # A flat index would not fail on a row or column out of range, only read another one.
    if rows.size and (rows.min() < 0 or rows.max() >= len(channels)
                      or cols.min() < 0 or cols.max() >= n_columns):
        raise IndexError(f"window rows {rows.min()}…{rows.max()} or columns "
                         f"{cols.min()}…{cols.max()} outside channels {channels.shape[:2]}")
    col_chan = cols[:, None, :] * n_channels + chan[None, :, None]
    flat = (rows * (n_columns * n_channels))[:, :, None] + col_chan.reshape(len(rows), 1, -1)
    return channels.reshape(-1).take(flat)


def window_valid(valid: np.ndarray, config: FeatureConfig) -> np.ndarray:
    """(T,) whether step t_i has a whole window of which enough samples are valid."""
    valid = np.asarray(valid, dtype=bool)
    w = config.window_steps
    count = np.concatenate([[0], np.cumsum(valid)])
    i = np.arange(len(valid))
    in_window = count[i] - count[np.maximum(i - w, 0)]
    return (i >= w) & (in_window >= config.min_valid_fraction * w)
