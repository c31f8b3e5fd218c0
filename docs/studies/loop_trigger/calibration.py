"""The loop model's output on held-out corpus subjects, as the network gives it (class-
balanced) and calibrated with the card's class prior.

Held out: s03 (right-handed) and s10 (left-handed), every activity, the loop's input (the
dominant hand's object slot alone, the model's own 1.5° gaze cone). Per labelled step: the
top pair's accuracy, verb and target F1 of the top pair (unfiltered), and the trigger's view
(of the steps whose top pair reaches a threshold, the share that is right; the share of
labelled steps that get there). Also the case the loop meets all the time: a window whose
gaze rests on Object 1 (≥ 90 % of its samples) with nothing held.

    python docs/studies/loop_trigger/calibration.py --data CORPUS [--cache DIR] \
        --out docs/studies/loop_trigger/calibration.json
"""

import argparse
import collections
import json
from pathlib import Path

import numpy as np

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.evaluation.metrics import class_scores
from gaze_autonomy.features.dataset import load_trials
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.recognition.predict import default_loop_model_dir, predict_trial
from gaze_autonomy.recognition.training import calibrate, load_run

TEST_SUBJECTS = ["s03", "s10"]
THRESHOLDS = (0.5, 0.6, 0.7, 0.8)
RESTING_SHARE = 0.9


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    model = args.model or default_loop_model_dir()
    trained = load_run(model)
    prior = trained.require_prior()
    config = trained.feature_config
    k = config.n_target_slots + 1
    w = config.window_steps
    trials = load_trials(args.data, activity_names(), config, subjects=TEST_SUBJECTS,
                         cache_dir=args.cache)
    raw, labels, resting = [], [], []
    for t in trials:
        x_valid = np.flatnonzero(t.valid)
        raw.append(predict_trial(trained, t).pair_probs)
        labels.append(t.label)
        go = t.channels[:, :, 0]
        held = t.channels[:, :, 1:3].max(axis=2)
        mask = np.zeros(len(t), bool)
        for i in x_valid[x_valid >= w]:
            if go[i - w:i, t.slots[i, 0]].mean() >= RESTING_SHARE and held[i - w:i].max() < 0.5:
                mask[i] = True
        resting.append(mask & (t.label >= 0))
    raw, y, resting = np.concatenate(raw), np.concatenate(labels), np.concatenate(resting)
    results = {"model": str(model), "test_subjects": TEST_SUBJECTS,
               "class_prior": [round(float(v), 4) for v in prior]}
    for name, probs in (("balanced", raw), ("calibrated", calibrate(raw, prior))):
        ok = (y >= 0) & np.isfinite(probs).all(axis=1)
        top, p_top, yy = probs[ok].argmax(1), probs[ok].max(1), y[ok]
        entry = {
            "steps": int(ok.sum()),
            "pair_accuracy": round(float(np.mean(top == yy)), 4),
            "verb_f1": round(class_scores(yy // k, top // k, 4).weighted_f1, 4),
            "target_f1": round(class_scores(yy % k, top % k, k).weighted_f1, 4),
            "trigger": {f"{th:g}": {"precision": round(float(np.mean(top[f] == yy[f])), 4),
                                    "coverage": round(float(f.mean()), 4)}
                        for th in THRESHOLDS for f in [p_top >= th]},
        }
        rest = resting[ok]
        entry["resting_on_object_1"] = {
            "steps": int(rest.sum()),
            "labels": dict(collections.Counter(
                "object_1" if v % k == 0 else f"slot_{v % k + 1}" for v in yy[rest])),
            "top_pair_slot": dict(collections.Counter(
                "object_1" if v % k == 0 else f"slot_{v % k + 1}" for v in top[rest])),
            "top_pair_right": round(float(np.mean(top[rest] == yy[rest])), 4),
        }
        results[name] = entry
        print(name, json.dumps(entry), flush=True)
    write_text_atomic(args.out, json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
