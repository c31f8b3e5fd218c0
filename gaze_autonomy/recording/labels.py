"""The paper's labelling rule: per-hand annotation segments → one label per gaze step.

Each step carries the dominant hand's primitive (verb, target object), else the other
hand's; steps where neither hand acts carry no label (empty strings) and are left out of
training (DESIGN.md, "Label rule").
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.errors import RecordingError, allowed
from gaze_autonomy.recording.types import HANDS, LabelSegment, Recording

# Manipulate subverbs after which the hand lets go: the lid or cap stays on its container.
RELEASING_SUBVERBS = ("close", "screw")


@dataclass
class StepLabels:
    """Per-step labels (N,) as strings; "" where neither hand acts."""

    verb: np.ndarray
    target: np.ndarray
    held: np.ndarray
    subverb: np.ndarray
    hand: np.ndarray

    @property
    def labelled(self) -> np.ndarray:
        """(N,) bool: the steps that carry a label."""
        return self.verb != ""


def _hand_index(segments: list[LabelSegment], t_s: np.ndarray) -> np.ndarray:
    """For each time, the index into ``segments`` (one hand's) covering it, or -1."""
    if not segments:
        return np.full(len(t_s), -1)
    order = np.argsort([s.t_start_s for s in segments], kind="stable")
    starts = np.array([segments[i].t_start_s for i in order])
    ends = np.array([segments[i].t_end_s for i in order])
    k = np.searchsorted(starts, t_s, side="right") - 1
    inside = (k >= 0) & (t_s < ends[np.maximum(k, 0)])
    return np.where(inside, order[np.maximum(k, 0)], -1)


def step_labels(recording: Recording, t_s: np.ndarray) -> StepLabels:
    """Labels at times ``t_s`` (N,) of a recording (its labels.csv and dominant hand).

    A recording without labels gives no label anywhere.
    """
    return label_steps(recording.labels or [], t_s, recording.meta.dominant_hand)


def label_steps(segments: list[LabelSegment], t_s: np.ndarray, dominant_hand: str) -> StepLabels:
    """Labels at times ``t_s`` (N,) from per-hand ``segments`` by the dominant-first rule.

    A segment covers [t_start, t_end). Within one hand, a later segment overlapping an
    earlier one takes over from its start.
    """
    if dominant_hand not in HANDS:
        raise RecordingError(
            f"dominant_hand '{dominant_hand}' is not a hand; allowed: {allowed(HANDS)}"
        )
    t_s = np.asarray(t_s, dtype=float)
    other = HANDS[1 - HANDS.index(dominant_hand)]
    per_hand = {h: [s for s in segments if s.hand == h] for h in HANDS}
    dom = _hand_index(per_hand[dominant_hand], t_s)
    oth = _hand_index(per_hand[other], t_s)
    fields = {
        name: np.full(len(t_s), "", dtype=object)
        for name in ("verb", "target", "held", "subverb", "hand")
    }
    for hand, idx, mask in ((other, oth, (dom < 0) & (oth >= 0)), (dominant_hand, dom, dom >= 0)):
        segs = per_hand[hand]
        for name in ("verb", "target", "held", "subverb"):
            values = np.array([getattr(s, name) for s in segs] + [""], dtype=object)
            fields[name][mask] = values[idx[mask]]
        fields["hand"][mask] = hand
    return StepLabels(**fields)
