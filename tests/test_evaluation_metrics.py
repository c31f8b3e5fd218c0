"""Offline metrics on made-up sequences whose answers are worked out by hand in the comments."""

import numpy as np
import pytest

from gaze_autonomy.errors import EvaluationError
from gaze_autonomy.evaluation.metrics import (
    accuracy_by_observation_ratio,
    class_scores,
    confusion_matrix,
    edit_score,
    latency_summary,
    min_observation_ratio,
    movement_onset_arrival,
    one_tailed_wilcoxon,
    primitive_latencies,
    primitive_latency,
    reach_earliness,
    runs,
    segment_counts,
    segment_metrics,
)

NONE = -1


def test_confusion_precision_recall_f1_and_their_averages():
    y_true = np.array([0, 0, 1, 1, 1, 2, NONE])
    y_pred = np.array([0, 1, 1, 1, NONE, 0, 2])
    # The unlabelled last step is not scored; the class-1 step without a prediction is a miss.
    confusion, unpredicted = confusion_matrix(y_true, y_pred, 3)
    np.testing.assert_array_equal(confusion, [[1, 1, 0], [0, 2, 0], [1, 0, 0]])
    np.testing.assert_array_equal(unpredicted, [0, 1, 0])
    s = class_scores(y_true, y_pred, 3)
    np.testing.assert_array_equal(s.support, [2, 3, 1])
    # precision: 1/2, 2/3, and 0 for class 2 (true once, never predicted); recall 1/2, 2/3, 0/1.
    np.testing.assert_allclose(s.precision, [0.5, 2 / 3, 0.0])
    np.testing.assert_allclose(s.recall, [0.5, 2 / 3, 0.0])
    np.testing.assert_allclose(s.f1, [0.5, 2 / 3, 0.0])
    assert s.accuracy == pytest.approx(3 / 6)
    # weighted by support: (0.5·2 + 2/3·3 + 0·1) / 6 = 0.5; macro: (0.5 + 2/3 + 0) / 3.
    assert s.weighted_f1 == pytest.approx(0.5)
    assert s.macro_f1 == pytest.approx((0.5 + 2 / 3) / 3)


def test_a_class_neither_true_nor_predicted_is_left_out_of_the_macro_mean():
    s = class_scores(np.array([0, 0, 1]), np.array([0, 1, 1]), 3)
    assert np.isnan(s.f1[2])
    # F1: class 0 P 1 R 1/2 -> 2/3; class 1 P 1/2 R 1 -> 2/3.
    assert s.macro_f1 == pytest.approx(2 / 3)
    out = s.to_json(("a", "b", "c"))
    assert out["f1"]["c"] is None and out["support"] == {"a": 2, "b": 1, "c": 0}


def test_a_true_class_out_of_range_is_an_error_naming_the_range():
    with pytest.raises(EvaluationError, match=r"-1 or 0\.\.2"):
        confusion_matrix(np.array([3]), np.array([0]), 3)
    with pytest.raises(EvaluationError, match="differ in length"):
        class_scores(np.array([0, 1]), np.array([0]), 2)


def test_runs_split_on_any_key_and_skip_unlabelled_steps():
    starts, ends = runs(np.array([NONE, 0, 0, 1, 1, NONE, 1]))
    np.testing.assert_array_equal(starts, [1, 3, 6])
    np.testing.assert_array_equal(ends, [3, 5, 7])
    # Same verb, other hand: two primitives.
    keys = np.array([[0, 2, 0], [0, 2, 0], [0, 2, 1], [NONE, NONE, NONE]])
    starts, ends = runs(keys)
    np.testing.assert_array_equal(starts, [0, 2])
    np.testing.assert_array_equal(ends, [2, 3])


def test_latency_is_negative_when_the_prediction_was_right_before_the_start():
    truth = np.array([1, 1, NONE, 0, 0, 0, 0, NONE])
    pred = np.array([1, 0, 0, 0, 0, 0, 0, 0])
    # Right at the start (step 3), and already through the gap (2) and the end of the
    # previous primitive of another class (1): right since step 1, 2 steps early.
    assert primitive_latency(truth, pred, 3, 7) == (1.0, -2)


def test_latency_never_reaches_into_an_earlier_primitive_of_the_same_class():
    truth = np.array([0, 0, NONE, 0, 0, 0, 0])
    pred = np.zeros(7, int)
    # Right at step 1 was right for the earlier primitive: this one was right since step 2.
    assert primitive_latency(truth, pred, 3, 7) == (1.0, -1)


def test_an_early_prediction_counts_from_the_previous_primitive_at_most():
    # Primitives 2:4 (class 1), 4:6 (class 2), 6:9 (class 0); the prediction says 0 all along.
    truth = np.array([NONE, NONE, 1, 1, 2, 2, 0, 0, 0])
    pred = np.zeros(9, int)
    lat = primitive_latencies(truth, pred, [2, 4, 6], [4, 6, 9])
    # The last one: right since step 0 unbounded, but bounded by the previous start (4): -2.
    assert lat.latency_steps[2] == -2
    assert primitive_latency(truth, pred, 6, 9) == (1.0, -6)


def test_latency_after_the_start_and_the_75_percent_rule():
    truth = np.array([NONE, 2, 2, 2, 2, NONE, 3, 3, 3, 3, 3])
    pred = np.array([0, 0, 2, 2, 2, 0, 0, 3, 3, 3, 3])
    lat = primitive_latencies(truth, pred, [1, 6], [5, 11])
    np.testing.assert_array_equal(lat.cls, [2, 3])
    # 3 of 4 steps right is exactly 75 %: not more than 75 %, so not scored; 4 of 5 is.
    np.testing.assert_allclose(lat.share_right, [0.75, 0.8])
    np.testing.assert_array_equal(lat.scored, [False, True])
    np.testing.assert_allclose(lat.latency_steps, [1, 1])
    summary = latency_summary(lat, ("a", "b", "c", "d"), dt_s=1 / 60)
    assert summary["per_class"]["c"] == {
        "primitives": 1,
        "scored": 0,
        "mean_ms": None,
        "median_ms": None,
        "sd_ms": None,
    }
    assert summary["per_class"]["d"]["mean_ms"] == pytest.approx(1000 / 60)
    assert summary["all"]["primitives"] == 2 and summary["all"]["scored"] == 1


def test_latency_of_a_primitive_never_predicted_right_is_none():
    assert primitive_latency(np.array([1, 1]), np.array([0, NONE]), 0, 2) == (0.0, None)


def test_one_tailed_wilcoxon_of_six_positive_differences():
    smaller = np.array([10.0, 20, 30, 40, 50, 60])
    larger = smaller + np.array([1, 2, 3, 4, 5, 6])
    # All six signed ranks positive: the exact one-tailed p is 1 / 2^6.
    out = one_tailed_wilcoxon(larger, smaller)
    assert out["n"] == 6 and out["p_one_tailed"] == pytest.approx(1 / 64)
    assert out["median_difference"] == pytest.approx(3.5)
    assert one_tailed_wilcoxon(smaller, smaller)["p_one_tailed"] is None


def test_accuracy_by_observation_ratio_and_its_60_percent_point():
    truth = np.array([0] * 10 + [1] * 10)
    # The first primitive is predicted right from its step 3, the second from its step 6.
    pred = np.array([1, 1, 1] + [0] * 7 + [0] * 6 + [1] * 4)
    ratios = np.array([0.0, 0.2, 0.3, 0.5, 0.6, 1.0])
    acc = accuracy_by_observation_ratio(truth, pred, [0, 10], [10, 20], ratios)
    # Steps observed: 0, 2, 3, 5, 6, 9 into each primitive.
    np.testing.assert_allclose(acc, [0, 0, 0.5, 0.5, 1, 1])
    assert min_observation_ratio(ratios, acc, 0.6) == pytest.approx(0.6)
    assert min_observation_ratio(ratios, acc, 1.1) is None


def test_movement_onset_and_arrival_at_5_percent_of_the_minimum_jerk_peak_speed():
    t = np.arange(0, 2.0, 0.01)
    tau = np.clip((t - 0.5) / 1.0, 0, 1)
    x = 0.3 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)
    p = np.stack([x, np.zeros_like(x), np.zeros_like(x)], 1)
    # Minimum-jerk speed 30 τ²(1-τ)² Δ/T is 5 % of its peak (1.875 Δ/T) at τ(1-τ) = 0.0559,
    # τ = 0.0593: onset 0.559 s, arrival 1.441 s.
    onset, arrival = movement_onset_arrival(t, p, 0.5, 1.5)
    assert onset == pytest.approx(0.559, abs=0.01)
    assert arrival == pytest.approx(1.441, abs=0.01)
    assert movement_onset_arrival(t, np.zeros_like(p), 0.5, 1.5) is None


def test_reach_earliness_before_onset_before_arrival_and_too_late():
    truth = np.array([NONE] * 5 + [2] * 5 + [NONE] * 5 + [1] * 5)
    pred = np.array([0] * 3 + [2] * 7 + [0] * 10)
    # dt 0.1 s. Reach 1: steps 5-9, onset 0.55 s, arrival 1.0 s: the last step before the
    # arrival (9) is right, right since step 3 (0.3 s): before the onset by 250 ms and the
    # arrival by 700 ms. Reach 2: steps 15-19, never right.
    e = reach_earliness(truth, pred, 0.0, 0.1, [(5, 0.55, 1.0, 0), (15, 1.55, 2.0, 5)])
    np.testing.assert_array_equal(e.before_arrival, [True, False])
    np.testing.assert_array_equal(e.before_onset, [True, False])
    s = e.summary()
    assert s["reaches"] == 2 and s["share_before_onset"] == 0.5
    assert s["median_lead_before_arrival_ms"] == pytest.approx(700)
    assert s["median_lead_before_onset_ms"] == pytest.approx(250)


# Segments: true (0, 0:4) (1, 4:8) (2, 10:13); predicted (0, 0:3) (1, 3:9) (2, 10:11) (0, 11:13).
SEG_TRUE = np.array([0, 0, 0, 0, 1, 1, 1, 1, NONE, NONE, 2, 2, 2])
SEG_PRED = np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, NONE, 2, 0, 0])


def test_edit_score_of_one_inserted_segment():
    # Segment labels 0 1 2 0 against 0 1 2: one insertion over max(4, 3) segments.
    assert edit_score(SEG_TRUE, SEG_PRED) == pytest.approx(75.0)
    assert edit_score(SEG_TRUE, SEG_TRUE) == 100.0


def test_segment_f1_at_overlaps():
    # IoUs with the true segment of the same label: 3/4, 4/6, 1/3; the last predicted
    # segment lies apart from the only true 0 segment (negative IoU): a false positive.
    assert segment_counts(SEG_TRUE, SEG_PRED, 0.10) == (3, 1, 0)
    assert segment_counts(SEG_TRUE, SEG_PRED, 0.50) == (2, 2, 1)
    m = segment_metrics([(SEG_TRUE, SEG_PRED)])
    assert m["edit"] == pytest.approx(75.0)
    # F1@10 = F1@25: P 3/4, R 1 -> 85.71; F1@50: P 1/2, R 2/3 -> 57.14.
    assert m["f1@10"] == pytest.approx(600 / 7)
    assert m["f1@25"] == pytest.approx(600 / 7)
    assert m["f1@50"] == pytest.approx(400 / 7)


def test_a_true_segment_is_matched_once():
    # Two predicted pieces of one true segment: the better one hits, the other is a false positive.
    y_true = np.array([0] * 10)
    y_pred = np.array([0] * 6 + [1] + [0] * 3)
    assert segment_counts(y_true, y_pred, 0.1) == (1, 2, 0)
