"""The recogniser over a whole recording: per-step probabilities, filtered verb and target.

The batch path of what the :class:`ActionPrimitiveRecogniser` system does online, with the
same functions: pair probabilities of each valid window, their marginals (eqs. 4–5), the
argmax verb and target slot, the mode filter over the previous m steps (eqs. 6–7, on the
slot classes as the paper does), the filtered target's object name through the step's own
order, and a confidence: the smaller of the two marginals at the filtered verb and target.
A step without a valid window, or whose filter has nothing valid to go on, is invalid: its
verb and target are empty and its numbers NaN.
"""

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import RecognitionError
from gaze_autonomy.features.config import VERB_CLASSES
from gaze_autonomy.features.dataset import TrialFeatures, windows
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.recognition.inference import (
    MODE_FILTER_STEPS,
    marginals,
    mode_filter,
    mode_filter_step,
)
from gaze_autonomy.recognition.training import TrainedRecogniser, load_run

DEFAULT_MODEL_NAME = "recogniser"
# The closed loop's: trained with the dominant hand's objects alone (models/recogniser_loop).
LOOP_MODEL_NAME = "recogniser_loop"


def default_model_dir() -> Path:
    """The bundled recogniser: ``models/recogniser`` (``gaze_autonomy/_models`` in a wheel)."""
    from gaze_autonomy.packages import models_dir

    return models_dir() / DEFAULT_MODEL_NAME


def default_loop_model_dir() -> Path:
    """The closed loop's recogniser: ``models/recogniser_loop`` (FeatureConfig hands='dominant')."""
    from gaze_autonomy.packages import models_dir

    return models_dir() / LOOP_MODEL_NAME


@dataclass
class TrialPrediction:
    """Per-step outputs over a trial (T steps); NaN / -1 / '' where invalid."""

    pair_probs: np.ndarray  # (T, C)
    verb_probs: np.ndarray  # (T, V)
    target_probs: np.ndarray  # (T, K)
    verb_raw: np.ndarray  # (T,) argmax verb class before the filter
    target_raw: np.ndarray  # (T,) argmax target class before the filter
    verb: np.ndarray  # (T,) filtered verb class
    target: np.ndarray  # (T,) filtered target class (slot)
    target_name: np.ndarray  # (T,) object name of the filtered target at its step ('table' …)
    confidence: np.ndarray  # (T,)

    @property
    def valid(self) -> np.ndarray:
        return (self.verb >= 0) & (self.target >= 0)


def filtered_outputs(
    verb_probs: np.ndarray, target_probs: np.ndarray, m: int = MODE_FILTER_STEPS
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(raw verb, raw target, filtered verb, filtered target, confidence) of per-step marginals.

    Rows with NaN are invalid steps (raw class -1, not counted by the filter).
    """
    ok = np.isfinite(verb_probs).all(axis=1) & np.isfinite(target_probs).all(axis=1)
    verb_raw = np.where(ok, np.argmax(np.nan_to_num(verb_probs, nan=-1.0), axis=1), -1)
    target_raw = np.where(ok, np.argmax(np.nan_to_num(target_probs, nan=-1.0), axis=1), -1)
    verb = mode_filter(verb_raw, m)
    target = mode_filter(target_raw, m)
    valid = ok & (verb >= 0) & (target >= 0)
    rows = np.arange(len(verb))
    confidence = np.minimum(
        verb_probs[rows, np.maximum(verb, 0)], target_probs[rows, np.maximum(target, 0)]
    )
    return (
        verb_raw,
        target_raw,
        np.where(valid, verb, -1),
        np.where(valid, target, -1),
        np.where(valid, confidence, np.nan),
    )


def filtered_step(
    verb_probs, target_probs, previous_verbs, previous_targets
) -> tuple[int, int, int, int, float]:
    """:func:`filtered_outputs` of one new step on floats and ints: (raw verb, raw target,
    filtered verb, filtered target, confidence) of its marginals (V,), (K,), the raw classes
    of the m steps before it (oldest first) given. The same rules as the last row of
    :func:`filtered_outputs` over those m + 1 steps (tests/test_recognition_inference.py
    holds them equal); the online recogniser keeps the raw classes in its state.
    """
    verb_probs, target_probs = list(map(float, verb_probs)), list(map(float, target_probs))
    ok = all(math.isfinite(p) for p in verb_probs) and all(
        math.isfinite(p) for p in target_probs)
    # np.argmax: the first of equal maxima, as max() gives.
    verb_raw = max(range(len(verb_probs)), key=verb_probs.__getitem__) if ok else -1
    target_raw = max(range(len(target_probs)), key=target_probs.__getitem__) if ok else -1
    verb, target = mode_filter_step(previous_verbs), mode_filter_step(previous_targets)
    if not (ok and verb >= 0 and target >= 0):
        return verb_raw, target_raw, -1, -1, math.nan
    return verb_raw, target_raw, verb, target, min(verb_probs[verb], target_probs[target])


def predict_trial(trained: TrainedRecogniser, trial: TrialFeatures) -> TrialPrediction:
    """The recogniser's per-step outputs over one trial's features."""
    config = trained.feature_config
    T, C = len(trial), len(config.class_names)
    pair = np.full((T, C), np.nan, dtype=np.float32)
    if trial.valid.any():
        ws = windows([trial], config, labelled_only=False)
        pair[ws.step_index] = trained.predict_windows(ws)
    verb_p, target_p = marginals(pair)
    verb_raw, target_raw, verb, target, confidence = filtered_outputs(verb_p, target_p)
    names = np.where(verb >= 0, trial.target_name(np.arange(T), target, config.n_target_slots), "")
    return TrialPrediction(pair, verb_p, target_p, verb_raw, target_raw, verb, target, names,
                           confidence)


def _number(x: float) -> str:
    return "" if not np.isfinite(x) else f"{x:.6g}"


def prediction_csv(trial: TrialFeatures, pred: TrialPrediction, target_names) -> str:
    """One row per gaze sample: t, valid, verb, target, confidence, marginals, labels."""
    has_labels = bool((trial.label_verb != "").any())
    header = ["t", "valid", "verb", "target", "confidence"]
    header += [f"p_verb:{v}" for v in VERB_CLASSES] + [f"p_target:{t}" for t in target_names]
    if has_labels:
        header += ["label_verb", "label_target"]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    verbs = np.array((*VERB_CLASSES, ""), dtype=object)
    for i in range(len(trial)):
        row = [f"{trial.t_s[i]:.6f}", int(pred.valid[i]), verbs[pred.verb[i]],
               pred.target_name[i], _number(pred.confidence[i])]
        row += [_number(v) for v in pred.verb_probs[i]] + [_number(v) for v in pred.target_probs[i]]
        if has_labels:
            row += [trial.label_verb[i], trial.label_target[i]]
        writer.writerow(row)
    return out.getvalue()


def predict_recording(
    recording_dir: Path,
    out_csv: Path,
    model_dir: Path | None = None,
    activity: str | None = None,
) -> tuple[TrialFeatures, TrialPrediction]:
    """Runs a trained recogniser (default: the bundled one) over a recording@1 folder.

    ``activity``: a shipped activity name or activity YAML path whose objects are indexed;
    default the recording's own ``meta.activity``.
    """
    from gaze_autonomy.activity_objects import activity_objects
    from gaze_autonomy.features.dataset import recording_fingerprint, trial_features
    from gaze_autonomy.recording.io import read_recording

    model_dir = Path(model_dir) if model_dir else default_model_dir()
    if not model_dir.is_dir():
        raise RecognitionError(f"no recogniser at {model_dir}; train one with gaze-autonomy "
                               "train, or give --model RUN_DIR")
    trained = load_run(model_dir)
    recording_dir = Path(recording_dir)
    recording = read_recording(recording_dir)
    objects = activity_objects(activity or recording.meta.activity)
    trial = trial_features(recording, objects, trained.feature_config, folder=recording_dir,
                           fingerprint=recording_fingerprint(recording_dir))
    pred = predict_trial(trained, trial)
    write_text_atomic(Path(out_csv),
                      prediction_csv(trial, pred, trained.feature_config.target_names))
    return trial, pred


def summarize_prediction(trial: TrialFeatures, pred: TrialPrediction) -> str:
    """A short summary: valid share and, with labels, the filtered accuracies."""
    lines = [f"{len(trial)} steps, {100 * pred.valid.mean():.1f} % with a prediction "
             f"(hand objects from {trial.hand_source})"]
    k = len(pred.target_probs[0]) if len(trial) else 0
    scored = (trial.label >= 0) & pred.valid
    if scored.any():
        verb_ok = pred.verb[scored] == trial.label[scored] // k
        target_ok = pred.target[scored] == trial.label[scored] % k
        lines.append(f"on {int(scored.sum())} labelled steps: verb accuracy "
                     f"{verb_ok.mean():.3f}, target accuracy {target_ok.mean():.3f} (filtered)")
    return "\n".join(lines)
