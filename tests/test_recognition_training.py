"""Training end to end on a tiny corpus, and the checkpoint's round trip and refusals."""

import json

import numpy as np
import pytest

from gaze_autonomy.errors import RecognitionError
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.features.dataset import load_trials, windows
from gaze_autonomy.recognition.training import (
    CARD_FILE,
    WEIGHTS_FILE,
    TrainConfig,
    calibrate,
    calibrate_run,
    class_weights,
    load_run,
    save_run,
    train,
)

CONFIG = FeatureConfig()


@pytest.fixture(scope="module")
def run(tiny_corpus, tmp_path_factory):
    ws = windows(load_trials(tiny_corpus, "powdered_drink", CONFIG), CONFIG)
    trained = train(ws, CONFIG, TrainConfig(epochs=1, seed=3), progress=False,
                    activities=("powdered_drink",))
    out = save_run(trained, tmp_path_factory.mktemp("run") / "run", command="test")
    return ws, trained, out


def test_training_masks_unseen_pairs_and_weights_classes(run):
    ws, trained, out = run
    probs = trained.predict_windows(ws.subset(np.arange(len(ws)) < 300))
    assert probs.shape == (300, 16)
    np.testing.assert_allclose(probs.sum(1), 1.0, atol=1e-5)
    unseen = np.bincount(ws.y, minlength=16) == 0
    assert unseen.any()  # e.g. manipulate the support surface
    assert (probs[:, unseen] == 0).all()
    w = class_weights(np.array([0, 0, 0, 1]), 3)
    np.testing.assert_allclose(w, [4 / 6, 4 / 2, 0.0])  # N / (seen · n_c); unseen 0
    assert (out / "loss.png").is_file()
    assert trained.metrics["train_windows_per_s"] > 0 and trained.metrics["train_cpu_s"] > 0


def test_round_trip_gives_the_same_probabilities(run):
    ws, trained, out = run
    loaded = load_run(out, expect_features=CONFIG, expect_activities=["powdered_drink"])
    X = ws.x(np.arange(50))
    np.testing.assert_array_equal(loaded.predict_proba(X), trained.predict_proba(X))
    card = json.loads((out / CARD_FILE).read_text())
    assert card["classes"][0] == "reach:object_1" and card["command"] == "test"
    assert len(card["normalisation"]["mean"]) == 25


def test_refusals_name_what_differs(run, tmp_path):
    _, _, out = run
    with pytest.raises(RecognitionError, match="window_steps 30 vs the model's 75"):
        load_run(out, expect_features=FeatureConfig(window_steps=30))
    with pytest.raises(RecognitionError, match="trained on activities powdered_drink"):
        load_run(out, expect_activities=["instant_coffee"])
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / CARD_FILE).write_text((out / CARD_FILE).read_text())
    data = bytearray((out / WEIGHTS_FILE).read_bytes())
    data[-10] ^= 0xFF
    (broken / WEIGHTS_FILE).write_bytes(bytes(data))
    with pytest.raises(RecognitionError, match="corrupted"):
        load_run(broken)
    card = json.loads((out / CARD_FILE).read_text())
    card["format"] = "keras-h5"
    (broken / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(RecognitionError, match="format is 'keras-h5'"):
        load_run(broken)
    with pytest.raises(RecognitionError, match="no card.json"):
        load_run(tmp_path)
    with pytest.raises(RecognitionError, match="this model takes"):
        load_run(out).predict_proba(np.zeros((2, 75, 20), np.float32))


def test_the_inference_path_is_forward_in_eval_mode(run):
    import torch

    ws, trained, _ = run
    x = torch.from_numpy(ws.x(np.arange(40)))
    model = trained.model.eval()
    with torch.inference_mode():
        logits, _ = model(x)
        np.testing.assert_allclose(model.probabilities(x).numpy(),
                                   torch.softmax(logits, -1).numpy(), atol=1e-7)
    n = model.n_params()
    assert 20_000 < n < 40_000  # LSTM 64 over 25 inputs, 3 × dense 30, 16 outputs


def test_the_card_keeps_the_class_prior_and_calibrated_output_uses_it(run):
    """The class-weighted network's output is balanced; ``calibrated`` multiplies the training
    frequencies back in (docs/studies/loop_trigger)."""
    ws, trained, out = run
    labelled = ws.y[ws.y >= 0]
    np.testing.assert_allclose(trained.class_prior, np.bincount(labelled, minlength=16)
                               / len(labelled))
    np.testing.assert_allclose(calibrate(np.array([[0.5, 0.5], [np.nan, np.nan]]),
                                         np.array([0.75, 0.25])),
                               [[0.75, 0.25], [np.nan, np.nan]])
    X = ws.x(np.arange(40))
    raw = trained.predict_proba(X)
    cal = trained.predict_proba(X, calibrated=True)
    np.testing.assert_allclose(cal, calibrate(raw, trained.class_prior), rtol=1e-6)
    np.testing.assert_allclose(cal.sum(1), 1.0, atol=1e-5)
    assert not np.allclose(cal, raw)
    loaded = load_run(out)
    np.testing.assert_allclose(loaded.class_prior, trained.class_prior, atol=1e-8)


def test_a_card_without_the_prior_refuses_calibrated_output_until_calibrate_adds_it(
        run, tiny_corpus, tmp_path):
    import shutil

    from gaze_autonomy.recognition.systems import ActionPrimitiveRecogniser

    ws, trained, out = run
    old = tmp_path / "old"
    shutil.copytree(out, old)
    card = json.loads((old / CARD_FILE).read_text())
    prior = card.pop("class_prior")
    (old / CARD_FILE).write_text(json.dumps(card))
    loaded = load_run(old)
    assert loaded.class_prior is None
    with pytest.raises(RecognitionError, match="gaze-autonomy calibrate"):
        loaded.predict_proba(ws.x(np.arange(2)), calibrated=True)
    with pytest.raises(RecognitionError, match="no class_prior"):
        ActionPrimitiveRecogniser(loaded, calibrated=True)
    ActionPrimitiveRecogniser(loaded)  # the paper's output needs no prior
    calibrate_run(old, tiny_corpus)
    np.testing.assert_allclose(load_run(old).class_prior, prior, atol=1e-8)
    card["class_prior"] = [2 * p for p in prior]
    (old / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(RecognitionError, match="class_prior is .*summing to 1"):
        load_run(old)
