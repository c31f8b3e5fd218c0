"""Which recogniser serves the closed loop? (issue 9, "Hand objects in the loop")

In the loop the robot's gripper is the operator's only acting hand: it fills the dominant
hand's object slot, the other hand's stays empty. A model trained on the corpus (both hands
acting) meets an input it never saw whenever the other hand would have held something. The
candidates, each trained on the same eight subjects with the same settings:

- ``both``: the paper's features (HO, GO, GOA, GOAS), both hands (the bundled model's recipe);
- ``dominant``: the same features, trained with the non-dominant hand's slot blanked
  (``train --hands dominant``);
- ``noho``: no hand objects at all (GO, GOA, GOAS);
- ``dominant_cone``: ``dominant`` with a 1.5° gaze cone (``train --gaze-cone-deg 1.5``): where
  the exact ray meets the table or nothing, an object within 1.5° of it is the gaze object
  (the simulated tracker's bias is 1–1.5°, the paper's ETL-500 figure); tested with the same
  cone, as it runs in the loop.

Each is tested on two held-out subjects (s03 right-handed, s10 left-handed), every activity,
with the loop's input (the non-dominant hand's slot empty) and, for reference, with both
hands. Scores: per-step weighted F1 of the mode-filtered verb and target (the paper's), and
the trigger view the executor sees: of the steps where the top pair's probability is at
least the executor's threshold (0.6), the share whose pair is right (precision) and the
share of labelled steps that reach it (coverage).

    python docs/studies/loop_model/study.py --data CORPUS --models DIR \
        --out docs/studies/loop_model/results.json

``DIR`` holds cmp_both, cmp_dominant, cmp_noho, cmp_dominant_cone (trained by the commands in
README.md).
"""

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.evaluation.metrics import class_scores
from gaze_autonomy.features.dataset import load_trials
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.recognition.predict import predict_trial
from gaze_autonomy.recognition.training import load_run

TEST_SUBJECTS = ["s03", "s10"]
THRESHOLD = 0.6  # autonomy/config/executor.yaml
OTHER_THRESHOLDS = (0.5, 0.7, 0.8)


def score(trained, trials) -> dict:
    k = trained.feature_config.n_target_slots + 1
    truth, verb, target, top_p, top_pair = [], [], [], [], []
    for t in trials:
        pred = predict_trial(trained, t)
        truth.append(t.label)
        verb.append(pred.verb)
        target.append(pred.target)
        p = np.nan_to_num(pred.pair_probs, nan=0.0)
        top_p.append(p.max(axis=1))
        top_pair.append(np.where(np.isfinite(pred.pair_probs).all(axis=1), p.argmax(axis=1), -1))
    y, v, g = np.concatenate(truth), np.concatenate(verb), np.concatenate(target)
    p, pair = np.concatenate(top_p), np.concatenate(top_pair)
    scored = y >= 0
    fires = scored & (p >= THRESHOLD)
    return {
        "steps": int(scored.sum()),
        "verb_f1": round(class_scores(y[scored] // k, v[scored], 4).weighted_f1, 4),
        "target_f1": round(class_scores(y[scored] % k, g[scored], k).weighted_f1, 4),
        "trigger_precision": round(float(np.mean(pair[fires] == y[fires])), 4),
        "trigger_coverage": round(float(fires.sum() / scored.sum()), 4),
        # The same at other executor thresholds (the loop's operating point is chosen here).
        "trigger_by_threshold": {
            f"{th:g}": {"precision": round(float(np.mean(pair[f] == y[f])), 4),
                        "coverage": round(float(f.sum() / scored.sum()), 4)}
            for th in OTHER_THRESHOLDS for f in [scored & (p >= th)]},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True)
    ap.add_argument("--models", type=Path, required=True)
    ap.add_argument("--cache", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    results = {"test_subjects": TEST_SUBJECTS, "threshold": THRESHOLD, "models": {}}
    if args.out.is_file():  # a rerun scores only the models not scored yet
        results = json.loads(args.out.read_text())
    for name in ("both", "dominant", "noho", "dominant_cone"):
        run = args.models / f"cmp_{name}"
        if name in results["models"] or not (run / "card.json").is_file():
            continue
        trained = load_run(run)
        entry = {"card_command": json.loads((run / "card.json").read_text())["command"]}
        for hands in ("dominant", "both"):
            # The model's own input (features, gaze cone) with the hands asked for.
            config = dataclasses.replace(trained.feature_config, hands=hands)
            trained_in = trained
            if trained.feature_config.hands != hands:  # same network, other input
                trained_in = _with_input(trained, config)
            per_subject = {}
            for s in TEST_SUBJECTS:
                trials = load_trials(args.data, activity_names(), config, subjects=[s],
                                     cache_dir=args.cache)
                per_subject[s] = score(trained_in, trials)
            trials = load_trials(args.data, activity_names(), config, subjects=TEST_SUBJECTS,
                                 cache_dir=args.cache)
            entry[f"input_{hands}"] = {"all": score(trained_in, trials), **per_subject}
            print(name, hands, entry[f"input_{hands}"]["all"], flush=True)
        results["models"][name] = entry
        write_text_atomic(args.out, json.dumps(results, indent=2) + "\n")
    write_text_atomic(args.out, json.dumps(results, indent=2) + "\n")


def _with_input(trained, config):
    """``trained`` reading windows built with ``config`` (only ``hands`` differs)."""
    return dataclasses.replace(trained, feature_config=config)


if __name__ == "__main__":
    main()
