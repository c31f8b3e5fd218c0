"""Verb and target marginals (eqs. 4–5) and the mode filter (eqs. 6–7)."""

from collections import Counter

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.recognition.inference import (
    INVALID,
    marginals,
    mode_filter,
    mode_filter_step,
    split_pairs,
)
from gaze_autonomy.recognition.predict import filtered_outputs, filtered_step


def test_class_names_are_verb_major_pairs():
    names = FeatureConfig().class_names
    assert len(names) == 16
    assert names[:5] == ("reach:object_1", "reach:object_2", "reach:object_3",
                         "reach:support_surface", "move:object_1")
    assert names[-1] == "manipulate:support_surface"


def test_marginals_sum_pairs_over_the_other_element():
    p = np.zeros(16)
    p[1] = 0.5  # reach, Object 2
    p[5] = 0.3  # move, Object 2
    p[11] = 0.2  # set down, support surface
    verb, target = marginals(p)
    np.testing.assert_allclose(verb, [0.5, 0.3, 0.2, 0.0])
    np.testing.assert_allclose(target, [0.0, 0.8, 0.0, 0.2])
    # Argmax of the pairs (reach) is not the argmax of the target marginal's verb: eq. 4.
    np.testing.assert_array_equal(split_pairs(np.array([1, 11, -1]), 4)[1], [1, 3, -1])


def test_mode_filter_takes_the_m_steps_before_each_step():
    pred = np.array([0, 0, 1, 1, 1, 2, 2, 2, 2, 0])
    out = mode_filter(pred, m=3)
    # step 0: nothing before → invalid; step 3: (0, 0, 1) → 0; step 4: (0, 1, 1) → 1; …
    np.testing.assert_array_equal(out, [INVALID, 0, 0, 0, 1, 1, 1, 2, 2, 2])


def test_mode_filter_ignores_invalid_and_breaks_ties_to_the_latest():
    pred = np.array([2, -1, -1, 1, -1])
    np.testing.assert_array_equal(mode_filter(pred, m=2), [INVALID, 2, 2, INVALID, 1])
    np.testing.assert_array_equal(mode_filter(np.array([0, 1, 5]), m=2), [INVALID, 0, 1])


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(-1, 5), min_size=1, max_size=80), st.integers(1, 15))
def test_mode_filter_matches_a_step_by_step_count(pred, m):
    out = mode_filter(np.array(pred), m)
    for i in range(len(pred)):
        window = [p for p in pred[max(0, i - m):i] if p >= 0]
        if not window:
            assert out[i] == INVALID
            continue
        counts = Counter(window)
        best = max(counts.values())
        tied = {c for c, k in counts.items() if k == best}
        latest = next(p for p in reversed(window) if p in tied)
        assert out[i] == latest


@settings(max_examples=80, deadline=None)
@given(st.lists(st.integers(-1, 5), min_size=1, max_size=40), st.integers(1, 15))
def test_the_one_step_mode_filter_is_the_vectorised_one(pred, m):
    out = mode_filter(np.array(pred), m)
    for i in range(len(pred)):
        assert mode_filter_step(pred[max(0, i - m):i]) == out[i]


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6), st.floats(0.0, 0.5))
def test_the_one_step_filter_is_the_last_row_of_filtered_outputs(seed, m, p_invalid):
    rng = np.random.default_rng(seed)
    # Probabilities on a coarse grid (equal maxima in a row, equal counts in the filter)
    # and invalid (NaN) rows.
    verb = rng.integers(0, 3, size=(m + 1, 4)) / 4.0
    target = rng.integers(0, 3, size=(m + 1, 4)) / 4.0
    nan = rng.random(m + 1) < p_invalid
    verb[nan] = np.nan
    target[nan & (rng.random(m + 1) < 0.5)] = np.nan
    verb_raw, target_raw, verb_f, target_f, confidence = filtered_outputs(verb, target, m)
    got = filtered_step(verb[-1], target[-1], verb_raw[:-1].tolist(), target_raw[:-1].tolist())
    assert got[:4] == (verb_raw[-1], target_raw[-1], verb_f[-1], target_f[-1])
    np.testing.assert_array_equal(got[4], confidence[-1])
