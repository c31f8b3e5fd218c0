"""The bundled recogniser (models/recogniser): it loads, matches the paper's features and all
shipped activities, and is what predict uses without --model."""

import json

import numpy as np

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.recognition.predict import default_model_dir, predict_recording
from gaze_autonomy.recognition.training import load_run


def test_the_bundled_model_is_the_paper_s_network_on_every_activity():
    trained = load_run(default_model_dir(), expect_features=FeatureConfig(),
                       expect_activities=activity_names())
    assert trained.n_windows > 150_000  # every labelled window (the paper's protocol)
    assert trained.require_prior().shape == (16,)  # it can run calibrated
    assert trained.history["loss"][-1] < trained.history["loss"][0]
    command = json.loads((default_model_dir() / "card.json").read_text())["command"]
    assert "--activities all" in command and "--epochs 20" in command
    assert "--stride" not in command  # every window
    assert (default_model_dir() / "README.md").is_file()


def test_predict_uses_the_bundled_model_by_default(tiny_corpus, tmp_path):
    trial_dir = sorted(tiny_corpus.iterdir())[0]
    trial, pred = predict_recording(trial_dir, tmp_path / "p.csv")
    scored = (trial.label >= 0) & pred.valid
    # Seed 0 makes this trial the same bytes as the default corpus's, which the model was
    # trained on: this checks that predict runs that model, not how well it generalises.
    assert np.mean(pred.verb[scored] == trial.label[scored] // 4) > 0.4
    assert np.mean(pred.target[scored] == trial.label[scored] % 4) > 0.4


def test_the_loop_model_reads_the_dominant_hand_alone_on_every_activity():
    """The closed loop's model sees what the loop gives it: the gripper as the only hand, and
    the gaze object with the 1.5 deg cone the loop's gaze sensor then uses."""
    from gaze_autonomy.recognition.predict import default_loop_model_dir

    trained = load_run(default_loop_model_dir(),
                       expect_features=FeatureConfig(hands="dominant", gaze_cone_deg=1.5),
                       expect_activities=activity_names())
    assert trained.feature_config.hands == "dominant"
    assert trained.feature_config.gaze_config().cone_half_angle_deg == 1.5
    assert trained.history["loss"][-1] < trained.history["loss"][0]
    assert "--hands dominant" in (default_loop_model_dir() / "card.json").read_text()
