"""The paper's object indexing: frequency in the last 75 gaze objects, ties to the smaller GOA."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaze_autonomy.errors import GazeError
from gaze_autonomy.features.indexing import (
    WINDOW_STEPS,
    object_order,
    object_order_floats,
    object_ranks,
    rolling_object_order,
    target_classes,
    window_counts,
)

ACTIVITY_1 = ("pitcher", "pitcher_lid", "mug", "spoon")
TABLE = len(ACTIVITY_1)  # support-surface code
NOTHING = -1


@pytest.mark.parametrize(
    "object_list", [ACTIVITY_1, ("spoon", "mug", "pitcher", "pitcher_lid")],
    ids=["table_1_order", "shuffled"],
)
def test_figure_2_example_pitcher_lid_mug_spoon(object_list):
    # A 75-step GOS of Activity 1 in which the pitcher is looked at most, then its lid, the
    # mug and the spoon; the table and misses are frequent but never ranked (Figure 2). The
    # indices come from the frequencies, not from the order the activity lists its objects.
    code = {name: object_list.index(name) for name in ACTIVITY_1}
    gos = np.array(
        [code["pitcher"]] * 25 + [TABLE] * 10 + [code["pitcher_lid"]] * 18 + [NOTHING] * 5
        + [code["mug"]] * 9 + [TABLE] * 4 + [code["spoon"]] * 4
    )
    assert len(gos) == WINDOW_STEPS
    go_code = np.concatenate([gos, [code["mug"]]])  # t_i itself is not in its own window
    # GOA favours the spoon, then the mug: frequency must win over it.
    goa = {"pitcher": 0.9, "pitcher_lid": 0.5, "mug": 0.2, "spoon": 0.1}
    goa_rad = np.tile([goa[name] for name in object_list], (len(go_code), 1))
    order = rolling_object_order(go_code, goa_rad)[-1]
    assert [object_list[j] for j in order] == ["pitcher", "pitcher_lid", "mug", "spoon"]
    counts = {"pitcher": 25, "pitcher_lid": 18, "mug": 9, "spoon": 4}
    np.testing.assert_array_equal(
        window_counts(go_code, 4)[-1], [counts[name] for name in object_list]
    )


def test_ties_go_to_the_smaller_gaze_object_angle():
    counts = np.array([5, 7, 5, 0])
    order = object_order(counts, np.array([0.30, 0.9, 0.10, 0.05]))
    np.testing.assert_array_equal(order, [1, 2, 0, 3])  # mug (GOA 0.10) before pitcher
    # Unseen objects are ordered by GOA alone; NaN last; full ties keep the list order.
    np.testing.assert_array_equal(
        object_order(np.zeros(4, int), np.array([np.nan, 0.2, 0.2, 0.1])), [3, 1, 2, 0]
    )


def test_the_tie_break_uses_the_window_s_last_step():
    go_code = np.array([0, 1, 3, 3])
    goa_rad = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0],
                        [0.1, 0.0, 0.5, 0.3], [0.0, 0.5, 0.1, 0.2]])
    order = rolling_object_order(go_code, goa_rad, window=2)
    # At t_3 the window is t_1, t_2 (objects 1 and 3 once each). t_2's GOA puts 1 before 3
    # and 0 before 2; t_3's own GOA (not yet seen by the recogniser) would say 3, 1, 0, 2.
    np.testing.assert_array_equal(order[3], [1, 3, 0, 2])


def test_ranks_invert_the_order_and_index_targets():
    order = np.array([[2, 0, 3, 1], [0, 1, 2, 3]])
    ranks = object_ranks(order)
    np.testing.assert_array_equal(np.take_along_axis(ranks, order, 1), [[0, 1, 2, 3]] * 2)
    classes = target_classes(np.array([0, TABLE]), ranks, support_code=TABLE)
    np.testing.assert_array_equal(classes, [1, 4])  # pitcher is Object 2; table its own slot
    np.testing.assert_array_equal(target_classes(np.array([NOTHING, 7]), ranks, TABLE), [-1, -1])


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.integers(-1, 4), min_size=1, max_size=120),
    st.integers(1, 80),
    st.integers(0, 2**32 - 1),
)
def test_rolling_order_matches_a_step_by_step_count(codes, window, seed):
    go_code = np.array(codes)
    goa_rad = np.random.default_rng(seed).choice([0.1, 0.2, 0.3], size=(len(codes), 4))
    order = rolling_object_order(go_code, goa_rad, window=window)
    for i in range(len(codes)):
        gos = go_code[max(0, i - window):i]
        counts = [int(np.sum(gos == j)) for j in range(4)]
        goa = goa_rad[max(i - 1, 0)]
        expected = sorted(range(4), key=lambda j: (-counts[j], goa[j], j))
        np.testing.assert_array_equal(order[i], expected)


def test_shape_errors_name_the_arrays():
    with pytest.raises(GazeError, match="goa_rad"):
        rolling_object_order(np.zeros(3, int), np.zeros((2, 4)))
    with pytest.raises(GazeError, match="counts"):
        object_order(np.zeros(4), np.zeros(3))


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 6), st.integers(0, 2**32 - 1))
def test_the_one_step_order_is_the_vectorised_one(n, seed):
    rng = np.random.default_rng(seed)
    # Few distinct counts and angles (ties on both), NaN and -0.0 among the angles.
    counts = rng.integers(0, 3, size=n)
    goa = rng.choice([0.1, 0.2, 0.0, -0.0, np.nan, np.inf], size=n)
    assert object_order_floats(counts.tolist(), goa.tolist()) == object_order(counts, goa).tolist()
