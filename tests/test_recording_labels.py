"""The paper's label rule: the dominant hand's primitive, else the other hand's, else none."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from gaze_autonomy.recording.labels import label_steps
from gaze_autonomy.recording.types import LabelSegment


def seg(t0, t1, hand, verb, target, held=""):
    return LabelSegment(t0, t1, hand, verb, target, held)


SEGMENTS = [
    seg(0.0, 1.0, "right", "reach", "spoon"),
    seg(0.5, 1.5, "left", "reach", "mug"),
    seg(1.5, 2.5, "right", "move", "mug", "spoon"),
    seg(2.0, 3.5, "left", "move", "pitcher", "mug"),
]


def test_dominant_first_then_the_other_hand_then_nothing():
    t = np.array([0.25, 0.75, 1.2, 1.5, 2.2, 3.0, 4.0])
    labels = label_steps(SEGMENTS, t, "right")
    assert list(labels.verb) == ["reach", "reach", "reach", "move", "move", "move", ""]
    assert list(labels.target) == ["spoon", "spoon", "mug", "mug", "mug", "pitcher", ""]
    assert list(labels.hand) == ["right", "right", "left", "right", "right", "left", ""]
    assert list(labels.held) == ["", "", "", "spoon", "spoon", "mug", ""]
    assert list(labels.labelled) == [True] * 6 + [False]


def test_a_left_dominant_subject_is_labelled_by_the_left_hand():
    labels = label_steps(SEGMENTS, np.array([0.75, 2.2]), "left")
    assert list(labels.target) == ["mug", "pitcher"]


@given(
    st.lists(
        st.tuples(st.floats(0, 10), st.floats(0.05, 3), st.sampled_from(["left", "right"])),
        max_size=8,
    ),
    st.sampled_from(["left", "right"]),
)
def test_a_step_is_labelled_exactly_when_some_hand_acts(spans, dominant):
    segments = [seg(a, a + d, h, "reach", "mug") for a, d, h in spans]
    t = np.linspace(0.0, 13.0, 300)
    labels = label_steps(segments, t, dominant)
    acting = np.zeros(len(t), dtype=bool)
    dom_acting = np.zeros(len(t), dtype=bool)
    for s in segments:
        inside = (t >= s.t_start_s) & (t < s.t_end_s)
        acting |= inside
        if s.hand == dominant:
            dom_acting |= inside
    # Overlapping segments of one hand: the later takes over, possibly ending earlier, so a
    # step may lose its label only where one hand's segments overlap.
    overlapping = any(
        a.hand == b.hand and a is not b and a.t_start_s <= b.t_start_s < a.t_end_s
        for a in segments
        for b in segments
    )
    if not overlapping:
        assert np.array_equal(labels.labelled, acting)
        assert np.all(labels.hand[dom_acting] == dominant)
    assert not np.any(labels.labelled & ~acting)
