"""The online pipeline (gaze → features → recogniser Drake systems) stepped over a recording
gives the batch path's windows, orders, probabilities and filtered outputs."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from gaze_autonomy.activity_objects import activity_objects
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.features.dataset import trial_features, windows
from gaze_autonomy.recognition.pipeline import build_pipeline
from gaze_autonomy.recognition.predict import predict_trial
from gaze_autonomy.recognition.systems import INVALID_NAME, ActionPrimitiveRecogniser
from gaze_autonomy.recognition.training import TrainConfig, train
from gaze_autonomy.recording.io import read_recording

CONFIG = FeatureConfig(window_steps=30)  # a shorter window: more steps to compare per second
ACTIVITY = activity_objects("powdered_drink")


@pytest.fixture(scope="module")
def setup(tiny_corpus):
    folder = sorted(tiny_corpus.iterdir())[0]
    recording = read_recording(folder)
    trial = trial_features(recording, ACTIVITY, CONFIG, folder=folder)
    trained = train(windows([trial], CONFIG), CONFIG, TrainConfig(epochs=1), progress=False)
    return folder, recording, trial, trained


def test_the_diagram_stepped_over_a_recording_gives_the_batch_outputs(setup):
    folder, recording, trial, trained = setup
    pred = predict_trial(trained, trial)
    batch = windows([trial], CONFIG, labelled_only=False)
    row_of = {s: i for i, s in enumerate(batch.step_index)}
    pipe = build_pipeline(recording, folder, trained, ACTIVITY)
    simulator = Simulator(pipe.diagram)
    root = simulator.get_mutable_context()
    ex = pipe.extractor.GetMyContextFromRoot(root)
    rc = pipe.recogniser.GetMyContextFromRoot(root)
    n = min(len(trial) - 1, 300)  # 5 s: blinks, several primitives, the first w invalid steps
    got = {k: [] for k in ("window", "order", "pair", "verb", "target", "name", "conf")}
    for k in range(n):
        # After sample k's updates (t_k + 3 ms): the prediction for step k + 1.
        simulator.AdvanceTo(k * pipe.period_s + pipe.period_s / 2)
        got["window"].append(pipe.extractor.GetOutputPort("window").Eval(ex).copy())
        got["order"].append(pipe.extractor.GetOutputPort("object_order").Eval(ex))
        out = pipe.recogniser
        got["pair"].append(out.GetOutputPort("pair_probabilities").Eval(rc).copy())
        got["verb"].append(int(out.GetOutputPort("verb").Eval(rc)[0]))
        got["target"].append(int(out.GetOutputPort("target").Eval(rc)[0]))
        got["name"].append(out.GetOutputPort("target_object").Eval(rc))
        got["conf"].append(out.GetOutputPort("confidence").Eval(rc)[0])
    steps = np.arange(1, n + 1)
    window = np.array(got["window"])
    valid = np.isfinite(window).all(axis=1)
    np.testing.assert_array_equal(valid, trial.valid[steps])
    assert valid.sum() > 200 and (~valid).sum() >= CONFIG.window_steps - 1
    expected = batch.x(np.array([row_of[s] for s in steps[valid]]))
    np.testing.assert_array_equal(window[valid], expected.reshape(int(valid.sum()), -1))
    assert [tuple(o) for o in got["order"]] == [tuple(o) for o in trial.order[steps]]
    pair = np.array(got["pair"])
    assert np.isnan(pair[~valid]).all()
    assert np.abs(pair[valid] - pred.pair_probs[steps][valid]).max() <= 1e-5
    np.testing.assert_array_equal(got["verb"], pred.verb[steps])
    np.testing.assert_array_equal(got["target"], pred.target[steps])
    names = np.where(pred.verb[steps] >= 0, pred.target_name[steps], INVALID_NAME)
    np.testing.assert_array_equal(got["name"], names)
    np.testing.assert_allclose(got["conf"], pred.confidence[steps], atol=1e-5)
    assert len(set(pred.target_name[steps])) >= 3  # objects change slots and targets


def test_a_window_with_nan_gives_invalid_never_a_guess(setup):
    _, _, _, trained = setup
    recogniser = ActionPrimitiveRecogniser(trained)
    simulator = Simulator(recogniser)
    context = simulator.get_mutable_context()
    order = ("pitcher", "pitcher_lid", "mug", "spoon", "table")
    recogniser.GetInputPort("object_order").FixValue(context, AbstractValue.Make(order))
    window = np.zeros(CONFIG.window_steps * CONFIG.n_features)
    recogniser.GetInputPort("window").FixValue(context, window)
    simulator.AdvanceTo(3.5 / 60)  # updates at 3 ms, 1/60 + 3 ms, 2/60 + 3 ms, 3/60 + 3 ms
    name = recogniser.GetOutputPort("target_object").Eval(context)
    assert name in order and recogniser.GetOutputPort("verb").Eval(context)[0] >= 0
    window[7] = np.nan
    recogniser.GetInputPort("window").FixValue(context, window)
    simulator.AdvanceTo(4.5 / 60)
    assert recogniser.GetOutputPort("verb_name").Eval(context) == INVALID_NAME
    assert recogniser.GetOutputPort("target_object").Eval(context) == INVALID_NAME
    assert recogniser.GetOutputPort("verb").Eval(context)[0] == -1
    assert np.isnan(recogniser.GetOutputPort("confidence").Eval(context)[0])
    assert np.isnan(recogniser.GetOutputPort("pair_probabilities").Eval(context)).all()
    assert np.isnan(recogniser.GetOutputPort("verb_probabilities").Eval(context)).all()


def test_the_one_window_network_call_is_the_models_inference_bit_for_bit(setup):
    """WindowProbabilities(window) is Recogniser.probabilities of that window alone (the
    online step's call; a batch of several gives other last bits)."""
    import copy

    import torch

    from gaze_autonomy.recognition.model import WindowProbabilities

    _, _, trial, trained = setup
    x = windows([trial], CONFIG, labelled_only=False).x(np.arange(0, 400, 7))
    all_seen = copy.deepcopy(trained.model)
    all_seen.class_mask.fill_(True)
    models = (trained.model.eval(), all_seen.eval())
    assert not bool(models[0].class_mask.all())  # the tiny corpus leaves pairs unseen
    for model in models:
        one = WindowProbabilities(model)
        for k in range(len(x)):
            with torch.inference_mode():
                expected = model.probabilities(torch.from_numpy(x[k : k + 1])).numpy()[0]
            np.testing.assert_array_equal(one(x[k]), expected)
            np.testing.assert_array_equal(one(x[k].ravel()), expected)
