"""Offline scores of a recogniser: the paper's per-step scores and latency, and a few beyond it.

Everything here is pure numpy over class sequences, one per recording, at the gaze rate:
integer arrays (T,) where ``-1`` (``NO_CLASS``) means "no class" — an unlabelled step in the
truth (neither hand acts), no prediction in a prediction (a window too invalid to predict).
A step with a truth but no prediction counts as wrong everywhere.

- Per-step scores (the paper's eqs. 8-11, Table 2, Figure 5): confusion matrix (rows true,
  columns predicted), precision, recall, F1 per class, their support-weighted average (the
  paper's "Average" rows of Table 2) and the plain (macro) mean, overall accuracy.
- Primitives: maximal runs of steps carrying one primitive of the label rule, i.e. the same
  (hand, verb, target object). :func:`runs` finds them in per-step keys.
- Observational latency (the paper's definition after Ellis et al. 2013): the time from a
  primitive's start to the filtered prediction first being right; only primitives more than
  75 % of whose steps are predicted right are scored. "First right" may come before the start
  (a negative latency): if the prediction is already right at the start, the latency goes
  back to where that run of right predictions began, but never into an earlier primitive of
  the same class (there the prediction was right for that one, not early for this one) and
  never past the start of the primitive just before (a prediction that never changes would
  otherwise look early by whole primitives).
- Observation ratio (Ryoo 2011, as the paper uses it): accuracy of the prediction made when a
  share r of each primitive has been observed, and the least r giving 60 % accuracy.
- Earliness of reaches: whether the target is recognised (the filtered prediction right and
  staying right up to the arrival) before the hand starts moving and before it arrives, and
  the lead by which it is. Movement onset and arrival come from the hand's poses
  (:func:`movement_onset_arrival`, the 5 %-of-peak-speed rule of motor control).
- Segment metrics of the action-segmentation literature (Lea et al. 2017, "Temporal
  convolutional networks for action segmentation and detection"; Farha & Gall 2019, MS-TCN,
  whose ``eval.py`` these follow): the segmental edit score and F1@{10, 25, 50}. Unlabelled
  steps are background: they form no segment in either sequence.
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.errors import EvaluationError

NO_CLASS = -1
LATENCY_RULE_SHARE = 0.75
SEGMENT_OVERLAPS = (0.10, 0.25, 0.50)
# Movement onset/arrival: the hand's speed crosses this share of the movement's peak speed.
ONSET_SPEED_SHARE = 0.05


def _classes(y, name: str) -> np.ndarray:
    y = np.asarray(y)
    if y.ndim != 1 or not np.issubdtype(y.dtype, np.integer):
        raise EvaluationError(f"{name} must be a 1-D integer array; got {y.dtype} {y.shape}")
    return y


def _pair(y_true, y_pred) -> tuple[np.ndarray, np.ndarray]:
    y_true, y_pred = _classes(y_true, "y_true"), _classes(y_pred, "y_pred")
    if y_true.shape != y_pred.shape:
        raise EvaluationError(f"y_true {y_true.shape} and y_pred {y_pred.shape} differ in length")
    return y_true, y_pred


# ---------------------------------------------------------------------------------------------
# Per-step scores


@dataclass
class ClassScores:
    """Per-step scores of one output (verb or target) over ``n`` classes.

    ``confusion[i, j]``: steps of true class i predicted j; ``unpredicted[i]``: steps of class i
    with no prediction (wrong, in no column). Per-class arrays are (n,); a class that is
    neither true nor predicted anywhere has NaN precision, recall and F1 and is left out of
    the macro mean.
    """

    confusion: np.ndarray
    unpredicted: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    f1: np.ndarray
    support: np.ndarray
    accuracy: float
    weighted_f1: float
    macro_f1: float

    def to_json(self, names: tuple[str, ...]) -> dict:
        """A JSON object keyed by the class ``names``."""
        if len(names) != len(self.support):
            raise EvaluationError(f"{len(names)} names for {len(self.support)} classes")

        def per_class(a):
            return {n: _json_float(v) for n, v in zip(names, a, strict=True)}

        return {
            "classes": list(names),
            "accuracy": _json_float(self.accuracy),
            "f1": per_class(self.f1),
            "f1_weighted": _json_float(self.weighted_f1),
            "f1_macro": _json_float(self.macro_f1),
            "precision": per_class(self.precision),
            "recall": per_class(self.recall),
            "support": {n: int(s) for n, s in zip(names, self.support, strict=True)},
            "confusion": self.confusion.tolist(),
            "unpredicted": self.unpredicted.tolist(),
        }


def _json_float(x) -> float | None:
    x = float(x)
    return None if np.isnan(x) else x


def confusion_matrix(y_true, y_pred, n_classes: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, n) counts, rows true and columns predicted, and (n,) true steps left unpredicted.

    Steps without a true class are left out; a true class outside 0..n-1 is an error, a
    prediction outside it is "no prediction".
    """
    y_true, y_pred = _pair(y_true, y_pred)
    scored = y_true != NO_CLASS
    if np.any((y_true[scored] < 0) | (y_true[scored] >= n_classes)):
        raise EvaluationError(f"true classes must be -1 or 0..{n_classes - 1}")
    t, p = y_true[scored], y_pred[scored]
    predicted = (p >= 0) & (p < n_classes)
    confusion = np.zeros((n_classes, n_classes), np.int64)
    np.add.at(confusion, (t[predicted], p[predicted]), 1)
    unpredicted = np.bincount(t[~predicted], minlength=n_classes).astype(np.int64)
    return confusion, unpredicted


def scores_from_confusion(confusion: np.ndarray, unpredicted: np.ndarray | None = None):
    """:class:`ClassScores` of a confusion matrix (summed over folds or trials, say)."""
    confusion = np.asarray(confusion, dtype=np.int64)
    n = confusion.shape[0]
    if confusion.shape != (n, n):
        raise EvaluationError(f"confusion must be square; got {confusion.shape}")
    unpredicted = np.zeros(n, np.int64) if unpredicted is None else np.asarray(unpredicted)
    tp = np.diag(confusion).astype(float)
    support = confusion.sum(1) + unpredicted
    predicted = confusion.sum(0)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = np.where(predicted > 0, tp / predicted, np.where(support > 0, 0.0, np.nan))
        recall = np.where(support > 0, tp / support, np.nan)
        denominator = precision + recall
        f1 = np.where(denominator > 0, 2 * precision * recall / denominator, 0.0)
    absent = (support == 0) & (predicted == 0)
    precision[absent] = recall[absent] = f1[absent] = np.nan
    f1[(support == 0) & (predicted > 0)] = 0.0
    total = int(support.sum())
    accuracy = tp.sum() / total if total else np.nan
    weighted = float(np.nansum(f1 * support) / total) if total else np.nan
    macro = float(np.nanmean(f1)) if np.any(~np.isnan(f1)) else np.nan
    return ClassScores(
        confusion=confusion,
        unpredicted=unpredicted.astype(np.int64),
        precision=precision,
        recall=recall,
        f1=f1,
        support=support.astype(np.int64),
        accuracy=float(accuracy),
        weighted_f1=weighted,
        macro_f1=macro,
    )


def class_scores(y_true, y_pred, n_classes: int) -> ClassScores:
    """Accuracy, per-class precision / recall / F1, weighted and macro F1 of one output."""
    return scores_from_confusion(*confusion_matrix(y_true, y_pred, n_classes))


# ---------------------------------------------------------------------------------------------
# Primitives and the latency rule


def runs(keys) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the maximal runs of equal rows in ``keys``.

    ``keys`` is (T,) or (T, K) integers; rows whose first column is ``NO_CLASS`` belong to no
    run. For primitives pass (verb, target object, hand) per step.
    """
    keys = np.asarray(keys)
    if keys.ndim == 1:
        keys = keys[:, None]
    if keys.ndim != 2:
        raise EvaluationError(f"keys must be (T,) or (T, K); got {keys.shape}")
    inside = keys[:, 0] != NO_CLASS
    change = np.ones(len(keys), bool)
    change[1:] = np.any(keys[1:] != keys[:-1], axis=1)
    starts = np.flatnonzero(inside & change)
    boundary = np.append(change[1:], True)
    ends = np.flatnonzero(inside & boundary) + 1
    return starts, ends


def _right_since(
    pred: np.ndarray, truth: np.ndarray, cls: int, step: int, start: int, earliest: int = 0
) -> int:
    """First step of the run of ``pred == cls`` that ends at ``step``, not before ``earliest``.

    The run may reach before ``start`` (the primitive's first step) only through steps that
    do not belong to an earlier primitive of the same class.
    """
    k = step
    while k > earliest and pred[k - 1] == cls and not (k - 1 < start and truth[k - 1] == cls):
        k -= 1
    return k


def primitive_latency(
    truth, pred, start: int, end: int, earliest: int = 0
) -> tuple[float, int | None]:
    """(share of steps right, latency in steps or None) of the primitive ``start:end``.

    ``truth`` and ``pred`` are the whole recording's (T,) true and filtered classes; the
    primitive's class is ``truth[start]``; ``earliest`` the first step an early prediction
    may count from (the previous primitive's start). The latency is None when the
    prediction is never right within the primitive.
    """
    truth, pred = _pair(truth, pred)
    if not 0 <= start < end <= len(truth):
        raise EvaluationError(f"primitive {start}:{end} is not inside a sequence of {len(truth)}")
    cls = truth[start]
    right = pred[start:end] == cls
    share = float(right.mean())
    if not right.any():
        return share, None
    if right[0]:
        return share, _right_since(pred, truth, cls, start, start, earliest) - start
    return share, int(np.argmax(right))


@dataclass
class PrimitiveLatencies:
    """Latency of each primitive of a set of recordings, and which pass the 75 % rule."""

    cls: np.ndarray  # (P,) the primitive's class
    share_right: np.ndarray  # (P,) share of its steps predicted right
    latency_steps: np.ndarray  # (P,) float, NaN where never right
    duration_steps: np.ndarray  # (P,)

    @property
    def scored(self) -> np.ndarray:
        """(P,) bool: more than 75 % of the steps right (the paper's rule)."""
        return self.share_right > LATENCY_RULE_SHARE


def previous_starts(starts) -> np.ndarray:
    """(P,) for each primitive (sorted by start) the start of the one before it (0 first)."""
    starts = np.asarray(starts, np.int64)
    return np.concatenate([[0], starts[:-1]]) if len(starts) else starts


def primitive_latencies(truth, pred, starts, ends) -> PrimitiveLatencies:
    """Latencies of all the primitives ``starts[i]:ends[i]`` of one recording, in time order."""
    truth, pred = _pair(truth, pred)
    share, latency = [], []
    for s, e, first in zip(
        np.asarray(starts), np.asarray(ends), previous_starts(starts), strict=True
    ):
        r, lat = primitive_latency(truth, pred, int(s), int(e), int(first))
        share.append(r)
        latency.append(np.nan if lat is None else float(lat))
    starts = np.asarray(starts, np.int64)
    return PrimitiveLatencies(
        cls=truth[starts] if len(starts) else np.zeros(0, np.int64),
        share_right=np.asarray(share, float),
        latency_steps=np.asarray(latency, float),
        duration_steps=np.asarray(ends, np.int64) - starts,
    )


def concat_latencies(parts: list[PrimitiveLatencies]) -> PrimitiveLatencies:
    """The primitives of several recordings as one set."""
    return PrimitiveLatencies(
        *(
            np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0)
            for f in ("cls", "share_right", "latency_steps", "duration_steps")
        )
    )


def latency_summary(lat: PrimitiveLatencies, names: tuple[str, ...], dt_s: float) -> dict:
    """Per class and pooled: primitives, how many pass the rule, mean / median / s.d. in ms."""

    def summary(mask):
        ms = lat.latency_steps[mask & lat.scored] * dt_s * 1e3
        out = {"primitives": int(mask.sum()), "scored": int(len(ms))}
        for key, f in (("mean_ms", np.mean), ("median_ms", np.median), ("sd_ms", np.std)):
            out[key] = float(f(ms)) if len(ms) else None
        return out

    per_class = {n: summary(lat.cls == k) for k, n in enumerate(names)}
    return {"per_class": per_class, "all": summary(np.ones(len(lat.cls), bool))}


def one_tailed_wilcoxon(larger, smaller) -> dict:
    """Wilcoxon signed-rank test that ``larger`` (paired) exceeds ``smaller``: n, p, medians.

    p is None with fewer than two pairs or when every difference is zero.
    """
    from scipy.stats import wilcoxon

    a, b = np.asarray(larger, float), np.asarray(smaller, float)
    if a.shape != b.shape:
        raise EvaluationError(f"paired samples differ in length: {a.shape} and {b.shape}")
    ok = ~(np.isnan(a) | np.isnan(b))
    a, b = a[ok], b[ok]
    out = {
        "n": int(len(a)),
        "median_difference": float(np.median(a - b)) if len(a) else None,
        "mean_difference": float(np.mean(a - b)) if len(a) else None,
        "p_one_tailed": None,
    }
    if len(a) >= 2 and np.any(a != b):
        out["p_one_tailed"] = float(wilcoxon(a, b, alternative="greater").pvalue)
    return out


# ---------------------------------------------------------------------------------------------
# Observation ratio and earliness


def accuracy_by_observation_ratio(truth, pred, starts, ends, ratios) -> np.ndarray:
    """(R,) share of primitives whose prediction is right after a share r of each is observed.

    The prediction after observing r of a primitive of D steps is the one at step
    start + floor(r D) (the last step for r = 1).
    """
    truth, pred = _pair(truth, pred)
    starts, ends = np.asarray(starts, np.int64), np.asarray(ends, np.int64)
    if len(starts) == 0:
        return np.full(len(np.asarray(ratios)), np.nan)
    r = np.asarray(ratios, float)[:, None]
    steps = np.minimum(starts + np.floor(r * (ends - starts)).astype(np.int64), ends - 1)
    return (pred[steps] == truth[starts][None, :]).mean(1)


def min_observation_ratio(ratios, accuracy, level: float = 0.6) -> float | None:
    """The least observation ratio whose accuracy reaches ``level`` (None if none does)."""
    reached = np.flatnonzero(np.asarray(accuracy) >= level)
    return float(np.asarray(ratios)[reached[0]]) if len(reached) else None


def movement_onset_arrival(t_s, p_m, t_start_s: float, t_end_s: float, pre_s: float = 0.5):
    """(onset, arrival) times of a hand movement from its positions, or None without poses.

    The speed is taken over ``[t_start - pre_s, t_end]`` (the annotation's span, with a
    margin for an annotator who marks the start late); the onset is the last time before the
    peak speed that the speed is below ``ONSET_SPEED_SHARE`` of the peak, the arrival the
    first time after the peak it falls below that share again (the annotation's end if it
    never does). ``t_s`` (N,), ``p_m`` (N, 3), sorted in time.
    """
    t_s, p_m = np.asarray(t_s, float), np.asarray(p_m, float)
    inside = (t_s >= t_start_s - pre_s) & (t_s <= t_end_s)
    t, p = t_s[inside], p_m[inside]
    if len(t) < 3:
        return None
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    t_mid = 0.5 * (t[1:] + t[:-1])
    peak = int(np.argmax(speed))
    if not speed[peak] > 0:
        return None
    slow = speed < ONSET_SPEED_SHARE * speed[peak]
    before = np.flatnonzero(slow[:peak])
    after = np.flatnonzero(slow[peak:])
    onset = float(t_mid[before[-1]]) if len(before) else float(t[0])
    arrival = float(t_mid[peak + after[0]]) if len(after) else float(t_end_s)
    return onset, arrival


@dataclass
class ReachEarliness:
    """Per reach: when its target was recognised for good, relative to the hand's movement."""

    recognised_s: np.ndarray  # (R,) time the right prediction began that lasts to arrival; NaN
    onset_s: np.ndarray  # (R,)
    arrival_s: np.ndarray  # (R,)

    @property
    def before_arrival(self) -> np.ndarray:
        return ~np.isnan(self.recognised_s)

    @property
    def before_onset(self) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            return self.before_arrival & (self.recognised_s <= self.onset_s)

    def summary(self) -> dict:
        """Shares of reaches recognised before onset / arrival and the median leads (ms)."""
        n = len(self.onset_s)
        ok = self.before_arrival
        lead_arrival = (self.arrival_s - self.recognised_s)[ok] * 1e3
        lead_onset = (self.onset_s - self.recognised_s)[ok] * 1e3
        return {
            "reaches": n,
            "share_before_onset": float(self.before_onset.mean()) if n else None,
            "share_before_arrival": float(ok.mean()) if n else None,
            "median_lead_before_arrival_ms": float(np.median(lead_arrival)) if ok.any() else None,
            "median_lead_before_onset_ms": float(np.median(lead_onset)) if ok.any() else None,
        }


def reach_earliness(truth, pred, t0_s: float, dt_s: float, reaches) -> ReachEarliness:
    """Earliness of ``reaches``: rows (start step, onset s, arrival s, earliest step).

    The target counts as recognised before arrival when the prediction at the last step
    before the arrival is right; it was recognised at the start of that run of right
    predictions (found as for the latency: never reaching into an earlier primitive of the
    same target, nor before the earliest step, the previous primitive's start). A
    prediction at step k is made at t0 + k dt.
    """
    truth, pred = _pair(truth, pred)
    recognised, onset, arrival = [], [], []
    for start, t_on, t_arr, earliest in reaches:
        start = int(start)
        cls = truth[start]
        # The last step made before the arrival (a tolerance for times on the step grid).
        last = min(int(np.ceil((t_arr - t0_s) / dt_s - 1e-9)) - 1, len(pred) - 1)
        if last >= 0 and pred[last] == cls:
            since = _right_since(pred, truth, cls, last, start, int(earliest))
            recognised.append(t0_s + dt_s * since)
        else:
            recognised.append(np.nan)
        onset.append(t_on)
        arrival.append(t_arr)
    return ReachEarliness(
        np.asarray(recognised, float), np.asarray(onset, float), np.asarray(arrival, float)
    )


def concat_earliness(parts: list[ReachEarliness]) -> ReachEarliness:
    """The reaches of several recordings as one set."""
    return ReachEarliness(
        *(
            np.concatenate([getattr(p, f) for p in parts]) if parts else np.zeros(0)
            for f in ("recognised_s", "onset_s", "arrival_s")
        )
    )


# ---------------------------------------------------------------------------------------------
# Segment metrics (Lea et al. 2017; MS-TCN's eval.py)


def _segments(y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    starts, ends = runs(y)
    return y[starts], starts, ends


def _levenshtein(a: np.ndarray, b: np.ndarray) -> int:
    row = np.arange(len(b) + 1)
    for i, x in enumerate(a, start=1):
        previous, row = row, np.empty_like(row)
        row[0] = i
        for j, y in enumerate(b, start=1):
            row[j] = min(previous[j] + 1, row[j - 1] + 1, previous[j - 1] + (x != y))
    return int(row[-1])


def edit_score(y_true, y_pred) -> float:
    """Segmental edit score, 0-100: 100 (1 - Levenshtein(segments) / max(segment counts))."""
    y_true, y_pred = _pair(y_true, y_pred)
    a, b = _segments(y_pred)[0], _segments(y_true)[0]
    longest = max(len(a), len(b))
    return 100.0 if longest == 0 else 100.0 * (1.0 - _levenshtein(a, b) / longest)


def segment_counts(y_true, y_pred, overlap: float) -> tuple[int, int, int]:
    """(true positives, false positives, false negatives) of segments at IoU ``overlap``.

    Each predicted segment is matched to the true segment of its label with the highest
    IoU; it is a hit if that IoU reaches ``overlap`` and the true segment is not yet taken.
    """
    y_true, y_pred = _pair(y_true, y_pred)
    p_label, p_start, p_end = _segments(y_pred)
    t_label, t_start, t_end = _segments(y_true)
    taken = np.zeros(len(t_label), bool)
    tp = fp = 0
    for label, s, e in zip(p_label, p_start, p_end, strict=True):
        intersection = np.minimum(e, t_end) - np.maximum(s, t_start)
        union = np.maximum(e, t_end) - np.minimum(s, t_start)
        iou = np.where(t_label == label, intersection / union, 0.0)
        best = int(np.argmax(iou)) if len(iou) else -1
        if best >= 0 and iou[best] >= overlap and not taken[best]:
            tp += 1
            taken[best] = True
        else:
            fp += 1
    return tp, fp, int(len(t_label) - taken.sum())


def f1_from_counts(tp: int, fp: int, fn: int) -> float:
    """F1 (0-100) of summed segment counts."""
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    return 0.0 if precision + recall == 0 else 200.0 * precision * recall / (precision + recall)


def segment_metrics(sequences: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    """Edit score (mean over recordings) and F1@{10,25,50} (counts summed) of (true, pred) pairs.

    As MS-TCN scores a test set: edit averaged per video, segment counts pooled.
    """
    if not sequences:
        return {"edit": None, **{f"f1@{int(o * 100)}": None for o in SEGMENT_OVERLAPS}}
    out = {"edit": float(np.mean([edit_score(t, p) for t, p in sequences]))}
    for overlap in SEGMENT_OVERLAPS:
        counts = np.sum([segment_counts(t, p, overlap) for t, p in sequences], axis=0)
        out[f"f1@{int(overlap * 100)}"] = f1_from_counts(*(int(c) for c in counts))
    return out
