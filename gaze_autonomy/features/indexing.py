"""The paper's object indexing: activity objects ranked by frequency in the gaze object sequence.

At each step t_i the n activity objects are sorted by how often each is the gaze object in
GOS(t_i) = GO(t_{i-w}) ... GO(t_{i-1}) (w = 75 steps, 1.25 s at 60 Hz), most frequent first;
equal frequencies go to the smaller gaze object angle (GOA), the object best aligned with the
gaze. The sorted objects are Object 1 ... Object n. The support surface is not ranked: it keeps
its own slot (paper, "Input Features"; Figure 2: pitcher, pitcher lid, mug, spoon).

Codes: a gaze object is given as an integer, the object's position 0..n-1 in the activity's
object list; any other code (the support surface, nothing hit) is simply not counted. The GOA
that breaks ties is the one of the window's last step t_{i-1} (the newest the recogniser has);
at t_0 the window is empty and t_0's own GOA orders the objects. A NaN GOA sorts last; objects
still tied keep their list order. Everything is vectorised over steps (T) and works on a
single step as well.
"""

import math

import numpy as np

from gaze_autonomy.errors import GazeError

WINDOW_STEPS = 75


def object_order(counts: np.ndarray, goa_rad: np.ndarray) -> np.ndarray:
    """Object positions sorted into Object 1 ... Object n: (..., n) counts, GOA -> (..., n) int.

    ``order[..., k]`` is the list position of Object k+1: the k-th most frequent object, ties
    to the smaller ``goa_rad`` (NaN last), then to the smaller list position.
    """
    counts = np.asarray(counts)
    goa = np.asarray(goa_rad, dtype=float)
    if counts.shape != goa.shape:
        raise GazeError(f"counts {counts.shape} and goa_rad {goa.shape} must have one shape")
    position = np.broadcast_to(np.arange(counts.shape[-1]), counts.shape)
    # np.lexsort sorts by the last key first: frequency (descending), GOA, list position.
    return np.lexsort((position, np.where(np.isnan(goa), np.inf, goa), -counts), axis=-1)


def object_order_floats(counts, goa_rad) -> list[int]:
    """:func:`object_order` of one step on plain numbers (n counts, n GOA): the same keys in
    the same precedence, for the online step (tests/test_features_indexing.py holds the two
    equal)."""
    goa = [math.inf if g != g else g for g in goa_rad]  # NaN last
    return sorted(range(len(counts)), key=lambda j: (-counts[j], goa[j]))


def object_ranks(order: np.ndarray) -> np.ndarray:
    """The inverse of an order: ``ranks[..., j]`` = index k of object j (it is Object k+1)."""
    order = np.asarray(order)
    ranks = np.empty_like(order)
    np.put_along_axis(ranks, order, np.broadcast_to(np.arange(order.shape[-1]), order.shape), -1)
    return ranks


def window_counts(go_code: np.ndarray, n_objects: int, window: int = WINDOW_STEPS) -> np.ndarray:
    """How often each object is the gaze object in GOS(t_i): (T,) codes -> (T, n) counts.

    GOS(t_i) holds steps max(0, i - window) ... i - 1; t_i itself is not in its own window.
    """
    go_code = np.asarray(go_code)
    if go_code.ndim != 1 or window < 1 or n_objects < 0:
        raise GazeError(
            f"go_code must be (T,), window >= 1 and n_objects >= 0; got {go_code.shape}, "
            f"{window}, {n_objects}"
        )
    one_hot = (go_code[:, None] == np.arange(n_objects)[None, :]).astype(np.int64)
    cumulative = np.concatenate([np.zeros((1, n_objects), np.int64), np.cumsum(one_hot, 0)])
    i = np.arange(len(go_code))
    return cumulative[i] - cumulative[np.maximum(i - window, 0)]


def rolling_object_order(
    go_code: np.ndarray, goa_rad: np.ndarray, window: int = WINDOW_STEPS
) -> np.ndarray:
    """Object 1 ... n at every step of a recording: (T,) codes, (T, n) GOA -> (T, n) order."""
    goa_rad = np.asarray(goa_rad, dtype=float)
    if goa_rad.ndim != 2 or len(goa_rad) != len(go_code):
        raise GazeError(f"goa_rad must be (T, n) with T = {len(go_code)}; got {goa_rad.shape}")
    counts = window_counts(go_code, goa_rad.shape[1], window)
    previous = np.maximum(np.arange(len(goa_rad)) - 1, 0)
    return object_order(counts, goa_rad[previous])


def target_classes(target_code: np.ndarray, ranks: np.ndarray, support_code: int) -> np.ndarray:
    """Indexed target classes of per-step targets: k for Object k+1, n for the support surface.

    ``target_code`` (T,) holds list positions 0..n-1 or ``support_code``; ``ranks`` (T, n) as
    from :func:`object_ranks`. Any other code (no target) gives -1.
    """
    target_code = np.asarray(target_code)
    ranks = np.asarray(ranks)
    n = ranks.shape[-1]
    is_object = (target_code >= 0) & (target_code < n)
    safe = np.where(is_object, target_code, 0)
    rank = np.take_along_axis(ranks, safe[:, None], axis=1)[:, 0]
    return np.where(is_object, rank, np.where(target_code == support_code, n, -1))
