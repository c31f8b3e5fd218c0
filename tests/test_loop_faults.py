"""The battery's faults do what they say: dropout bursts of 0.5 s at their rate, gaze noise
raised to 1.5°, a 2° calibration offset, 30 ms latency, the target nudge; none = identity."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator

from gaze_autonomy.errors import ConfigError, SceneError
from gaze_autonomy.gaze.camera import pixels_to_rays
from gaze_autonomy.human.tracker import CAMERA
from gaze_autonomy.loop.faults import (
    FaultConfig,
    TrackerFaults,
    delayed_sample,
    dropout_starts,
    in_dropout,
    load_fault_config,
    nudge_object,
    nudge_offset,
    turn_pixels,
)

PERIOD = 1.0 / 60.0
READ = 0.5e-3  # when the reconstructor reads, after the faults' update at 0.25 ms


def angle_deg(uv_a, uv_b):
    a, b = pixels_to_rays(uv_a, CAMERA), pixels_to_rays(uv_b, CAMERA)
    return np.rad2deg(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


def run_faults(faults, pixels, valid=None, seed=3, config=None):
    """Feeds a 60 Hz stream (pixels (N, 2)) through TrackerFaults as the operator would (inputs
    changing at k / 60), reading the outputs as the reconstructor does; returns (uv, conf,
    valid) per sample."""
    system = TrackerFaults(CAMERA, faults, seed=seed, config=config)
    context = system.CreateDefaultContext()
    system.GetInputPort("head_pose").FixValue(context, AbstractValue.Make(RigidTransform()))
    simulator = Simulator(system, context)
    n = len(pixels)
    valid = np.ones(n) if valid is None else np.asarray(valid, float)
    out = np.zeros((n, 4))
    for k in range(n):
        ctx = simulator.get_mutable_context()
        system.GetInputPort("gaze_pixel").FixValue(ctx, pixels[k])
        system.GetInputPort("gaze_confidence").FixValue(ctx, [0.9 * valid[k]])
        system.GetInputPort("gaze_valid").FixValue(ctx, [valid[k]])
        simulator.AdvanceTo(k * PERIOD + READ)
        ctx = simulator.get_context()
        out[k, :2] = system.GetOutputPort("gaze_pixel").Eval(ctx)
        out[k, 2] = system.GetOutputPort("gaze_confidence").Eval(ctx)[0]
        out[k, 3] = system.GetOutputPort("gaze_valid").Eval(ctx)[0]
    return out


def wander(n, seed=0):
    """A gaze path over the image: slow drifts with jumps (saccades), inside the image."""
    rng = np.random.default_rng(seed)
    uv = np.cumsum(rng.normal(0, 2.0, (n, 2)), axis=0) + [320, 240]
    uv[n // 3:] += [80, -60]
    return np.clip(uv, 40, [600, 440])


def test_no_fault_is_the_identity_bit_for_bit():
    uv = wander(120)
    valid = np.ones(120)
    valid[50:55] = 0
    uv[50:55] = np.nan
    out = run_faults((), uv, valid)
    np.testing.assert_array_equal(out[:, :2], uv)
    np.testing.assert_array_equal(out[:, 3], valid)
    np.testing.assert_array_equal(out[:, 2], 0.9 * valid)
    # The nudge is not the tracker's: it leaves the samples alone too.
    np.testing.assert_array_equal(run_faults(("nudge",), uv, valid)[:, :2], uv)


def test_the_offset_turns_every_ray_by_two_degrees_one_way():
    uv = wander(90)
    out = run_faults(("offset",), uv)
    np.testing.assert_allclose(angle_deg(uv, out[:, :2]), 2.0, atol=1e-6)
    # One direction: in the image, the shift keeps its heading (within the lens's bending).
    shift = out[:, :2] - uv
    heading = np.arctan2(shift[:, 1], shift[:, 0])
    assert np.ptp(np.unwrap(heading)) < np.deg2rad(10)


def test_turn_pixels_turns_by_the_angle_anywhere_in_the_image():
    rng = np.random.default_rng(1)
    uv = rng.uniform([20, 20], [620, 460], (200, 2))
    a = rng.normal(0, 1.0, (200, 2))
    np.testing.assert_allclose(angle_deg(uv, turn_pixels(uv, a, CAMERA)), np.hypot(*a.T),
                               atol=1e-6)
    assert np.all(np.isnan(turn_pixels(np.full((1, 2), np.nan), [[1.0, 0.0]], CAMERA)))


def test_the_noise_raises_the_precision_to_one_and_a_half_degrees():
    n = 1500
    uv = np.tile([[300.0, 250.0]], (n, 1))
    # The operator's own precision (0.1°, RMS sample-to-sample) under the fault's noise.
    own = turn_pixels(uv, np.random.default_rng(5).normal(0, 0.05, (n, 2)), CAMERA)
    out = run_faults(("noise",), own)[:, :2]
    s2s = angle_deg(out[1:], out[:-1])
    assert math.sqrt(np.mean(s2s ** 2)) == pytest.approx(1.5, rel=0.05)
    added = angle_deg(uv, run_faults(("noise",), uv)[:, :2])
    config = load_fault_config()
    # Each axis s.d. = half the RMS sample-to-sample distance of the added noise.
    assert math.sqrt(np.mean(added ** 2) / 2) == pytest.approx(config.added_noise_sd_deg,
                                                               rel=0.05)
    # Seeded: the same seed gives the same noise, another seed other noise.
    again = run_faults(("noise",), own[:60])[:, :2]
    np.testing.assert_array_equal(again, out[:60])
    assert not np.array_equal(run_faults(("noise",), own[:60], seed=4)[:, :2], out[:60])


def test_the_latency_delays_the_samples_by_thirty_milliseconds():
    n = 60
    t = np.arange(n) * PERIOD
    uv = np.stack([200 + 300 * t, 150 + 120 * t], axis=1)  # a ramp: delay = shift / speed
    out = run_faults(("latency",), uv)
    measured_s = (uv[10:, 0] - out[10:, 0]) / 300.0
    np.testing.assert_allclose(measured_s, 0.030, atol=1e-9)
    np.testing.assert_allclose((uv[10:, 1] - out[10:, 1]) / 120.0, 0.030, atol=1e-9)
    # Before 30 ms have passed there is nothing to deliver yet.
    assert out[0, 3] == 0.0 and np.isnan(out[0, 0]) and out[2, 3] == 1.0
    # A loss reaches the output about 30 ms late (the nearer sample across it: 33 ms).
    valid = np.ones(n)
    valid[30:] = 0
    lost = run_faults(("latency",), np.where(valid[:, None] > 0, uv, np.nan), valid)
    first_lost = np.flatnonzero(lost[:, 3] == 0)[np.flatnonzero(lost[:, 3] == 0) > 5][0]
    assert (first_lost - 30) * PERIOD == pytest.approx(0.030, abs=PERIOD / 2)


def test_delayed_sample_interpolates_between_valid_samples_only():
    line = np.array([[0.0, 10, 20, 0.9, 1], [0.1, 20, 40, 0.7, 1], [0.2, np.nan, np.nan, 0, 0]])
    np.testing.assert_allclose(delayed_sample(line, 0.05), [15, 30, 0.8, 1])
    np.testing.assert_array_equal(delayed_sample(line, 0.14), line[1, 1:])  # nearer: valid
    assert delayed_sample(line, 0.17)[3] == 0  # nearer: lost
    assert delayed_sample(line, -0.1)[3] == 0


def test_dropout_bursts_last_half_a_second_and_lose_their_share_of_samples():
    config = load_fault_config()
    starts = dropout_starts(7, config.dropout_rate_per_min, 3600.0)
    # A Poisson process at 6/min: ~360 bursts an hour, gaps exponential with mean 10 s.
    assert len(starts) == pytest.approx(360, rel=0.15)
    assert np.mean(np.diff(starts)) == pytest.approx(10.0, rel=0.15)
    t = np.arange(0, 3600.0, PERIOD)
    lost = in_dropout(t, starts, config.dropout_burst_s)
    expected = 1 - math.exp(-config.dropout_rate_per_min / 60 * config.dropout_burst_s)
    assert lost.mean() == pytest.approx(expected, rel=0.15)  # ~4.9 %
    # Every burst lasts 0.5 s: 30 samples (more only where two overlap).
    edges = np.flatnonzero(np.diff(lost.astype(int)))
    runs = (edges[1::2] - edges[0::2])[: len(edges) // 2]
    assert np.median(runs) == 30 and runs.min() >= 29


def test_the_system_drops_exactly_the_bursts():
    n = 1800
    uv = wander(n)
    out = run_faults(("dropout",), uv, seed=7)
    config = load_fault_config()
    lost = in_dropout(np.arange(n) * PERIOD + 0.25e-3, dropout_starts(7, 6.0, 7200.0),
                      config.dropout_burst_s)
    assert lost.any()
    np.testing.assert_array_equal(out[:, 3] == 0, lost)
    assert np.all(np.isnan(out[lost, 0])) and np.all(out[lost, 2] == 0)
    np.testing.assert_array_equal(out[~lost, :2], uv[~lost])


def test_fault_names_and_config_are_checked(tmp_path):
    with pytest.raises(ConfigError, match="'glare'"):
        TrackerFaults(CAMERA, ("glare",))
    bad = tmp_path / "f.yaml"
    bad.write_text("noise_precision_deg: 0.05\n")
    with pytest.raises(ConfigError, match="noise_precision_deg is 0.05; expected >= "):
        load_fault_config(bad)
    assert load_fault_config() == FaultConfig()


@pytest.fixture(scope="module")
def station():
    from gaze_autonomy.scene.scenario import load_scenario
    from gaze_autonomy.scene.station import build_station

    diagram, handles = build_station(load_scenario("powdered_drink"))
    return diagram, handles


def positions(handles, context):
    plant_context = handles.plant.GetMyContextFromRoot(context)
    return {n: b.EvalPoseInWorld(plant_context).translation().copy()
            for n, b in zip(handles.object_names, handles.object_bodies, strict=True)}


def test_the_nudge_moves_the_object_three_centimetres_with_its_seated_lid(station):
    diagram, handles = station
    context = diagram.CreateDefaultContext()
    before = positions(handles, context)
    d = nudge_offset(2)
    assert np.linalg.norm(d) == pytest.approx(0.03)
    assert nudge_object(handles, context, "spoon", d) == ("spoon",)
    after = positions(handles, context)
    np.testing.assert_allclose(after["spoon"] - before["spoon"], [*d, 0.0], atol=1e-12)
    np.testing.assert_array_equal(after["mug"], before["mug"])
    # The pitcher carries the lid seated on it.
    assert nudge_object(handles, context, "pitcher", d) == ("pitcher", "pitcher_lid")
    moved = positions(handles, context)
    np.testing.assert_allclose(moved["pitcher_lid"] - before["pitcher_lid"], [*d, 0], atol=1e-12)
    with pytest.raises(SceneError, match="'kettle' is not a station object"):
        nudge_object(handles, context, "kettle", d)
