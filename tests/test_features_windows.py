"""Input windows: per-step channels, object slots and windows rebuilt in t_i's order."""

import numpy as np
import pytest

from gaze_autonomy.errors import ConfigError
from gaze_autonomy.features.config import CHANNELS, FeatureConfig, parse_features
from gaze_autonomy.features.indexing import rolling_object_order
from gaze_autonomy.features.windows import (
    GOA_UNKNOWN_RAD,
    fill_step,
    gather_windows,
    slot_columns,
    slot_columns_floats,
    step_channels,
    window_from_rows,
    window_valid,
)

A, B, TABLE, NONE = 0, 1, 2, -1  # two activity objects, then the support surface
GO = np.array([A, TABLE, B, B, NONE, A])
GOA = np.array([
    [0.1, 0.5, 0.9],
    [0.2, 0.6, 0.1],
    [0.3, 0.2, 0.8],
    [0.4, 0.1, 0.7],
    [np.nan, np.nan, np.nan],  # a blink
    [0.05, 0.4, 0.6],
])
GOAS = np.array([
    [np.nan, np.nan, np.nan],  # the rate needs two samples
    [1.0, 1.0, -8.0],
    [1.0, -4.0, 7.0],
    [1.0, -1.0, -1.0],
    [np.nan, np.nan, np.nan],
    [np.nan, np.nan, np.nan],  # restarts after the gap
])
HANDS = np.array([[NONE, NONE], [NONE, NONE], [A, NONE], [A, NONE], [A, NONE], [A, B]])


def test_channels_hold_one_hots_and_fill_invalid_samples():
    c = step_channels(GO, GOA, GOAS, HANDS)
    assert c.shape == (6, 4, 5) and c.dtype == np.float32  # A, B, table, absent × 5 channels
    np.testing.assert_array_equal(c[1, :, 0], [0, 0, 1, 0])  # GO: the table
    np.testing.assert_array_equal(c[4, :, 0], [0, 0, 0, 0])  # blink: nothing looked at
    np.testing.assert_array_equal(c[5, :, 1], [1, 0, 0, 0])  # left hand holds A
    np.testing.assert_array_equal(c[5, :, 2], [0, 1, 0, 0])  # right hand holds B
    np.testing.assert_allclose(c[4, :, 3], [0.4, 0.1, 0.7, np.pi], rtol=1e-6)  # GOA held
    np.testing.assert_array_equal(c[4, :, 4], [0, 0, 0, 0])  # GOAS 0 when unknown
    np.testing.assert_array_equal(c[:, 3, :3], 0)  # the absent column is never anything
    assert (c[:, 3, 3] == np.float32(GOA_UNKNOWN_RAD)).all()


# The batch's nan_to_num turns ±inf into ±max float64, which overflows float32 (to ±inf).
@pytest.mark.filterwarnings("ignore:overflow encountered in cast:RuntimeWarning")
def test_one_step_at_a_time_gives_the_batch_channels():
    rng = np.random.default_rng(0)
    T, n = 200, 3
    go = rng.integers(-1, n + 2, size=T)  # -1 none, n the table, n + 1 beyond every column
    goa = rng.uniform(0, 3, size=(T, n + 1))
    goa[rng.random((T, n + 1)) < 0.2] = np.nan
    goas = rng.normal(0, 2, size=(T, n + 1))
    goas[rng.random((T, n + 1)) < 0.2] = np.nan
    goas[7, 0], goas[9, 1] = np.inf, -np.inf
    hands = rng.integers(-1, n, size=(T, 2))
    batch = step_channels(go, goa, goas, hands)
    previous = np.full(n + 1, GOA_UNKNOWN_RAD)
    for t in range(T):
        row = fill_step(int(go[t]), goa[t], goas[t], (int(hands[t, 0]), int(hands[t, 1])),
                        previous)
        np.testing.assert_array_equal(row, batch[t])
        assert row.dtype == np.float32
        previous = row[: n + 1, 3].astype(float)


@pytest.mark.parametrize("n", [1, 3, 4, 6])
def test_one_step_slots_are_the_vectorised_ones(n):
    order = np.random.default_rng(n).permutation(n)
    for k in (1, 4, 5):
        assert slot_columns_floats(order.tolist(), k) == slot_columns(order, k).tolist()


def test_window_is_rebuilt_in_the_order_of_its_own_step():
    # At t_5 the window is t_2, t_3, t_4 (w = 3): B twice, A never → Object 1 = B, 2 = A.
    config = FeatureConfig(window_steps=3, n_feature_objects=2, n_target_slots=1)
    c = step_channels(GO, GOA, GOAS, HANDS)
    order = rolling_object_order(GO, GOA[:, :2], 3)
    np.testing.assert_array_equal(order[5], [B, A])
    slots = slot_columns(order, 2)
    np.testing.assert_array_equal(slots[5], [B, A, TABLE])
    x = gather_windows(c, slots, np.array([5]), config)[0]
    # Columns: GO (B, A, table), LHO (B, A, table), RHO (…), GOA (…), GOAS (…).
    expected = np.array([
        # GO      LHO      RHO      GOA              GOAS
        [1, 0, 0, 0, 1, 0, 0, 0, 0, 0.2, 0.3, 0.8, -4.0, 1.0, 7.0],  # t_2: looks at B
        [1, 0, 0, 0, 1, 0, 0, 0, 0, 0.1, 0.4, 0.7, -1.0, 1.0, -1.0],  # t_3: B
        [0, 0, 0, 0, 1, 0, 0, 0, 0, 0.1, 0.4, 0.7, 0.0, 0.0, 0.0],  # t_4: blink
    ], dtype=np.float32)
    np.testing.assert_allclose(x, expected, rtol=1e-6)


def test_slots_past_the_activity_s_objects_are_absent_and_subsets_drop_blocks():
    config = FeatureConfig(
        features=("GO", "GOA"), window_steps=3, n_feature_objects=3, n_target_slots=2
    )
    assert config.channels == ("GO", "GOA") and config.n_features == 8
    c = step_channels(GO, GOA, GOAS, HANDS)
    order = rolling_object_order(GO, GOA[:, :2], 3)
    slots = slot_columns(order, 3)
    np.testing.assert_array_equal(slots[5], [B, A, 3, TABLE])  # 3: the absent column
    x = gather_windows(c, slots, np.array([5]), config)[0]
    np.testing.assert_array_equal(x[0, :4], [1, 0, 0, 0])  # GO of t_2 over B, A, absent, table
    np.testing.assert_allclose(x[0, 4:], [0.2, 0.3, np.pi, 0.8], rtol=1e-6)


def test_figure_2_window_ranks_the_pitcher_first():
    # The Figure 2 GOS (tests/test_features_indexing.py): pitcher 25, lid 18, mug 9, spoon 4.
    pitcher, lid, mug, spoon, table = 0, 1, 2, 3, 4
    gos = np.array([pitcher] * 25 + [table] * 10 + [lid] * 18 + [NONE] * 5 + [mug] * 9
                   + [table] * 4 + [spoon] * 4)
    go = np.concatenate([[table] * 5, gos, [mug]])  # 5 earlier steps, the window, t_i
    T = len(go)
    goa = np.tile([0.9, 0.5, 0.2, 0.1, 0.3], (T, 1))
    c = step_channels(go, goa, np.zeros((T, 5)), np.full((T, 2), NONE))
    config = FeatureConfig()
    slots = slot_columns(rolling_object_order(go, goa[:, :4], 75), 4)
    np.testing.assert_array_equal(slots[-1], [pitcher, lid, mug, spoon, table])
    x = gather_windows(c, slots, np.array([T - 1]), config)[0]
    assert x.shape == (75, 25)
    np.testing.assert_array_equal(x[:, 0], gos == pitcher)  # GO: Object 1 column
    np.testing.assert_array_equal(x[:, 4], gos == table)  # GO: support-surface column
    np.testing.assert_allclose(x[0, 15:20], [0.9, 0.5, 0.2, 0.1, 0.3], rtol=1e-6)  # GOA


@pytest.mark.parametrize("features", [("HO", "GO", "GOA", "GOAS"), ("GO", "GOA")])
def test_window_gather_is_each_row_s_columns_and_channels(features):
    config = FeatureConfig(features=features, window_steps=4, n_feature_objects=3,
                           n_target_slots=2)
    rng = np.random.default_rng(0)
    channels = rng.normal(size=(20, 5, len(CHANNELS))).astype(np.float32)  # n = 3 objects
    rows = rng.integers(0, 20, size=(6, 4))
    cols = rng.integers(0, 5, size=(6, 4))
    x = window_from_rows(channels, rows, cols, config)
    assert x.shape == (6, 4, config.n_features) and x.dtype == np.float32
    for k in range(6):
        for j in range(4):
            expected = [channels[rows[k, j], col, CHANNELS.index(c)]
                        for c in config.channels for col in cols[k]]
            np.testing.assert_array_equal(x[k, j], expected)
    with pytest.raises(IndexError):
        window_from_rows(channels, rows, np.where(cols == 4, 5, cols), config)
    with pytest.raises(IndexError):
        window_from_rows(channels, rows - 20, cols, config)


def test_a_window_needs_w_earlier_steps_and_enough_valid_samples():
    config = FeatureConfig(window_steps=4, min_valid_fraction=0.5)
    valid = np.array([1, 1, 0, 0, 1, 0, 0, 0, 1], dtype=bool)
    # t_4: window t_0..t_3 has 2 valid of 4; t_7: t_3..t_6 has 1; t_8: t_4..t_7 has 1.
    np.testing.assert_array_equal(
        window_valid(valid, config), [0, 0, 0, 0, 1, 1, 0, 0, 0]
    )


def test_feature_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="features"):
        FeatureConfig(features=("HO", "EYE"))
    with pytest.raises(ConfigError, match="n_target_slots"):
        FeatureConfig(n_feature_objects=2, n_target_slots=3)
    with pytest.raises(ConfigError, match="window_steps"):
        FeatureConfig(window_steps=0)
    assert parse_features("goa+goas,HO") == ("HO", "GOA", "GOAS")
    assert FeatureConfig.from_json(FeatureConfig().to_json()) == FeatureConfig()
    partial = FeatureConfig().to_json()
    del partial["window_steps"]
    with pytest.raises(ConfigError, match="card feature_config: expected exactly the keys"):
        FeatureConfig.from_json(partial, "card feature_config")
    with pytest.raises(ConfigError, match="--features"):
        parse_features("HOGO")
