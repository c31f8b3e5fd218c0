"""From pair probabilities to verb and target: the marginals (eqs. 4–5), the mode filter (6–7).

Classes are the verb × target pairs in verb-major order (eq. 3): pair p is verb
``p // n_targets`` and target ``p % n_targets``; with the paper's 4 verbs and targets
{Object 1, 2, 3, support surface} that is 16 pairs, 'reach:object_1' … 'manipulate:support_surface'.
"""

import numpy as np

from gaze_autonomy.errors import RecognitionError
from gaze_autonomy.features.config import VERB_CLASSES, FeatureConfig

MODE_FILTER_STEPS = 12
INVALID = -1


def class_names(config: FeatureConfig | None = None) -> tuple[str, ...]:
    """The pair class names of a feature config (default: the paper's 16): 'reach:object_1', …"""
    return (config or FeatureConfig()).class_names


def verb_names() -> tuple[str, ...]:
    """The verb classes: reach, move, set_down, manipulate."""
    return VERB_CLASSES


def target_names(config: FeatureConfig | None = None) -> tuple[str, ...]:
    """The target classes: object_1 … object_k, support_surface."""
    return (config or FeatureConfig()).target_names


def marginals(
    pair_probs: np.ndarray, n_verbs: int = len(VERB_CLASSES)
) -> tuple[np.ndarray, np.ndarray]:
    """Verb (…, V) and target (…, K) probabilities of pair probabilities (…, V·K) (eqs. 4–5)."""
    p = np.asarray(pair_probs)
    if p.shape[-1] % n_verbs:
        raise RecognitionError(
            f"pair probabilities have {p.shape[-1]} classes; expected a multiple of {n_verbs}"
        )
    grid = p.reshape(*p.shape[:-1], n_verbs, p.shape[-1] // n_verbs)  # (…, V, K)
    return grid.sum(axis=-1), grid.sum(axis=-2)


def mode_filter(pred: np.ndarray, m: int = MODE_FILTER_STEPS) -> np.ndarray:
    """The mode of the m predictions before each step (eqs. 6–7): (T,) ints → (T,) ints.

    ``filtered[i] = mode(pred[i-m] … pred[i-1])``; -1 entries (invalid) are not counted, and a
    step with no valid prediction among them (the first step, a long dropout) gives -1.
    Equal counts go to the class seen most recently. Vectorised over T; the recogniser system
    calls it on its last m predictions.
    """
    pred = np.asarray(pred, dtype=np.int64)
    if pred.ndim != 1 or m < 1:
        raise RecognitionError(
            f"mode_filter needs (T,) predictions and m >= 1; got {pred.shape}, {m}"
        )
    T = len(pred)
    n_classes = int(pred.max()) + 1 if T and pred.max() >= 0 else 1
    one_hot = pred[:, None] == np.arange(n_classes)[None, :]  # (T, C)
    cumulative = np.concatenate([np.zeros((1, n_classes), np.int64), np.cumsum(one_hot, 0)])
    i = np.arange(T)
    counts = cumulative[i] - cumulative[np.maximum(i - m, 0)]  # (T, C) over i-m … i-1
    seen = np.where(one_hot, i[:, None], -1)
    last = np.maximum.accumulate(seen, axis=0)  # last index ≤ i of each class
    last_before = np.concatenate([np.full((1, n_classes), -1), last[:-1]])  # ≤ i-1
    score = np.where(counts > 0, counts * (T + 1) + last_before, -1)
    best = np.argmax(score, axis=1)
    return np.where(counts.max(axis=1) > 0, best, INVALID)


def mode_filter_step(previous) -> int:
    """:func:`mode_filter` of the step after ``previous`` (its m predictions, oldest first):
    the same counting and tie rule on plain ints, for the online step (tests/
    test_recognition_inference.py holds the two equal). On this 2-core machine at load 8,
    warm: ``predict.filtered_outputs`` over m + 1 = 13 steps 81 µs, ``predict.filtered_step``
    (two of these) 10 µs."""
    counts: dict[int, int] = {}
    last: dict[int, int] = {}
    for j, c in enumerate(previous):
        if c >= 0:
            counts[c] = counts.get(c, 0) + 1
            last[c] = j
    if not counts:
        return INVALID
    # The most frequent; of equal counts the one seen last (one class per position: no ties).
    return max(counts, key=lambda c: (counts[c], last[c]))


def split_pairs(pair: np.ndarray, n_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """Verb and target classes of pair classes (-1 stays -1 in both)."""
    pair = np.asarray(pair)
    return np.where(pair >= 0, pair // n_targets, -1), np.where(pair >= 0, pair % n_targets, -1)
