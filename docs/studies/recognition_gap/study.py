"""How hard does the synthetic corpus make the paper's task, and why? (issue 7's pre-check)

Runs the pieces of the study written up in README.md beside this file; each piece's result
is one JSON file under ``--out`` written atomically, and a rerun skips pieces already done.

    STUDY=docs/studies/recognition_gap
    python $STUDY/study.py --data CORPUS --out $STUDY/results
    python docs/studies/recognition_gap/study.py --data CORPUS --out ... --only diagnostics
    python docs/studies/recognition_gap/study.py --data CORPUS_LIT --literature-corpus

Pieces:
- ``diagnostics``: where the labelled target is the gaze object; where the person's own
  intended fixations go during each verb (from ``truth/``); how often a look at each object
  registers as that object (the hit test); a lookup rule on (hand objects, gaze object).
- ``train_*``: the paper's network on Activity 1 (powdered drink), trained on some subjects and
  tested on others, under one change each (seed, held-out pair, a perfect tracker, a 1° cone).
"""

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

from gaze_autonomy.evaluation.metrics import class_scores
from gaze_autonomy.features.config import VERB_CLASSES, FeatureConfig
from gaze_autonomy.features.dataset import load_trials, windows
from gaze_autonomy.gaze.gaze_table import GazeConfig
from gaze_autonomy.human.generator import read_truth
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.recognition.inference import marginals, mode_filter, split_pairs
from gaze_autonomy.recognition.training import TrainConfig, train
from gaze_autonomy.recording.io import read_recording
from gaze_autonomy.recording.labels import step_labels

ACTIVITY = "powdered_drink"
SUBJECTS = [f"s{i:02d}" for i in range(1, 11)]
CONFIG = FeatureConfig()
N_TARGETS = CONFIG.n_target_slots + 1
# Screening runs train on every third labelled window: neighbouring windows (1/60 s apart,
# 75 steps long) are near copies, and the full set costs ~30 min a run on a busy 2-core machine.
STRIDE = 3


def _save(out: Path, name: str, result: dict) -> None:
    write_text_atomic(out / f"{name}.json", json.dumps(result, indent=2, sort_keys=True) + "\n")
    print(f"{name}: {json.dumps(result, sort_keys=True)[:400]}", file=sys.stderr)


def _trials(data: Path, cache: Path, gaze_config: GazeConfig | None = None, subjects=None):
    return load_trials(data, ACTIVITY, CONFIG, subjects=subjects, gaze_config=gaze_config,
                       cache_dir=cache, progress=True)


# ---------------------------------------------------------------- diagnostics (no training)


def _shares(values: np.ndarray) -> dict:
    names, counts = np.unique(values, return_counts=True)
    return {str(n): round(float(c) / len(values), 4) for n, c in zip(names, counts, strict=True)}


def _go_names(tf) -> np.ndarray:
    """(T,) the gaze object's name at each step ('' none), from the channels' GO one-hot."""
    names = np.array([*tf.objects, tf.support, ""], dtype=object)
    go = tf.channels[:, :, 0]
    return np.where(go.any(axis=1), names[go.argmax(axis=1)], "").astype(str)


def _hand_names(tf) -> np.ndarray:
    """(T, 2) what the left and right hands hold at each step ('' nothing)."""
    names = np.array([*tf.objects, tf.support, ""], dtype=object)
    hands = tf.channels[:, :, 1:3]  # (T, n + 2, 2)
    return np.where(hands.any(axis=1), names[hands.argmax(axis=1)], "").astype(str)


def diagnostics(data: Path, cache: Path) -> dict:
    trials = _trials(data, cache)
    cone = _trials(data, cache, GazeConfig(cone_half_angle_deg=1.0))
    result: dict = {"trials": len(trials)}
    # 1. The labelled target is the gaze object (the newest row of the window, t_{i-1}).
    rows = {"all": [], **{v: [] for v in VERB_CLASSES}}
    rows_cone = {"all": []}
    for tf, tc in zip(trials, cone, strict=True):
        lab = tf.label_verb != ""
        go_prev = np.concatenate([[""], _go_names(tf)[:-1]])
        go_prev_c = np.concatenate([[""], _go_names(tc)[:-1]])
        hit = (go_prev == tf.label_target)[lab]
        rows["all"].append(hit)
        rows_cone["all"].append((go_prev_c == tf.label_target)[lab])
        for v in VERB_CLASSES:
            rows[v].append((go_prev == tf.label_target)[lab & (tf.label_verb == v)])
    result["target_is_gaze_object"] = {k: round(float(np.concatenate(v).mean()), 4)
                                       for k, v in rows.items()}
    cone_hits = np.concatenate(rows_cone["all"])
    result["target_is_gaze_object_cone_1deg"] = round(float(cone_hits.mean()), 4)
    # 2. The person's intended fixations (truth) per verb: held object, target, other, table.
    by_verb = {v: [] for v in VERB_CLASSES}
    # 3. The hit test: a sample whose intended fixation is on object X, what does the ray hit?
    hit_by_body: dict = {}
    for tf, tc in zip(trials, cone, strict=True):
        truth = read_truth(Path(tf.folder))
        body = np.asarray(truth["body"]).astype(str)
        fixating = np.asarray(truth["event"]).astype(str) == "fixation"
        if len(body) != len(tf):
            raise RuntimeError(f"{tf.folder}: truth has {len(body)} rows, gaze {len(tf)}")
        labels = step_labels(read_recording(Path(tf.folder)), tf.t_s)
        held = labels.held.astype(str)
        hands = _hand_names(tf)
        other_hand = np.where(labels.hand == "left", hands[:, 1], hands[:, 0])
        for v in VERB_CLASSES:
            m = (tf.label_verb == v) & fixating
            b = body[m]
            cls = np.select(
                [b == tf.label_target[m], (b == held[m]) & (held[m] != ""),
                 (b == other_hand[m]) & (other_hand[m] != ""), b == tf.support],
                ["target", "held", "other_hand_object", "table"], "other")
            by_verb[v].append(cls)
        go, go_c = _go_names(tf), _go_names(tc)
        ok = fixating & tf.sample_valid
        for name in (*tf.objects, tf.support):
            m = ok & (body == name)
            if not m.any():
                continue
            d = hit_by_body.setdefault(name, {"n": 0, "self": 0, "table": 0, "other": 0,
                                              "nothing": 0, "self_cone_1deg": 0})
            d["n"] += int(m.sum())
            d["self"] += int((go[m] == name).sum())
            d["self_cone_1deg"] += int((go_c[m] == name).sum())
            d["table"] += int(((go[m] == tf.support) & (name != tf.support)).sum())
            d["nothing"] += int((go[m] == "").sum())
            d["other"] += int(((go[m] != name) & (go[m] != tf.support) & (go[m] != "")).sum())
    result["intended_fixation_by_verb"] = {v: _shares(np.concatenate(c)) for v, c in by_verb.items()
                                           if sum(len(x) for x in c)}
    result["hit_test"] = {
        name: {k: (round(val / d["n"], 4) if k != "n" else val) for k, val in d.items()}
        for name, d in hit_by_body.items()
    }
    # 4. A lookup rule: (left-hand, right-hand object slots, gaze-object slot at t_{i-1}) →
    #    the most frequent pair in the training subjects.
    result["lookup_rule"] = {
        split: _lookup_rule(trials, train_s, test_s)
        for split, (train_s, test_s) in SPLITS.items()
    }
    # The same with the hands as (dominant, other) rather than (left, right): s09 and s10
    # are the corpus's two left-dominant subjects (the paper's two neutral handers).
    result["lookup_rule_dominant_hand_first"] = {
        split: _lookup_rule(trials, train_s, test_s, dominant_first=True)
        for split, (train_s, test_s) in SPLITS.items()
    }
    result["dominant_hand"] = {tf.subject: _dominant_hand(tf) for tf in trials}
    return result


SPLITS = {
    "test_s09_s10": (SUBJECTS[:8], SUBJECTS[8:]),
    "test_s07_s08": (SUBJECTS[:6] + SUBJECTS[8:], SUBJECTS[6:8]),
}


def _dominant_hand(tf) -> str:
    return json.loads((Path(tf.folder) / "meta.json").read_text())["dominant_hand"]


def _lookup_keys(tf, dominant_first: bool = False) -> np.ndarray:
    """(T,) key per step: the slot (in t_i's order) of LHO, RHO and GO at t_{i-1}
    (``dominant_first``: the dominant hand's object, then the other hand's)."""
    steps = tf.steps  # (T, S, 5) in each step's own order
    prev = np.concatenate([steps[:1] * 0, steps[:-1]])  # t_{i-1}'s channels, its own order
    # Use t_i's order for the t_{i-1} row: slot of the column.
    cols_prev = np.concatenate([tf.channels[:1] * 0, tf.channels[:-1]])  # (T, n+2, 5)
    rows = np.take_along_axis(cols_prev, tf.slots[:, :, None], axis=1)  # (T, S, 5) in t_i order
    del prev

    def slot(ch):
        any_ = rows[:, :, ch].any(axis=1)
        return np.where(any_, rows[:, :, ch].argmax(axis=1), -1)

    first, second = (2, 1) if dominant_first and _dominant_hand(tf) == "left" else (1, 2)
    return slot(first) * 100 + slot(second) * 10 + slot(0) + 1000


def _lookup_rule(trials, train_s, test_s, dominant_first: bool = False) -> dict:
    table: dict = {}
    for tf in trials:
        if tf.subject in train_s:
            k, y = _lookup_keys(tf, dominant_first), tf.label
            for key, lab in zip(k[y >= 0], y[y >= 0], strict=True):
                table.setdefault(int(key), np.zeros(4 * N_TARGETS, int))[lab] += 1
    fallback = int(np.argmax(sum(table.values())))
    truth, pred = [], []
    for tf in trials:
        if tf.subject in test_s:
            k, y = _lookup_keys(tf, dominant_first), tf.label
            m = y >= 0
            pred.append([int(np.argmax(table[int(x)])) if int(x) in table else fallback
                         for x in k[m]])
            truth.append(y[m])
    return _pair_scores(np.concatenate(truth), np.concatenate(pred))


def _pair_scores(y: np.ndarray, pred: np.ndarray) -> dict:
    yv, yt = split_pairs(y, N_TARGETS)
    pv, pt = split_pairs(pred, N_TARGETS)
    return {
        "verb_f1_weighted": round(class_scores(yv, pv, 4).weighted_f1, 4),
        "target_f1_weighted": round(class_scores(yt, pt, N_TARGETS).weighted_f1, 4),
        "verb_accuracy": round(float((yv == pv).mean()), 4),
        "target_accuracy": round(float((yt == pt).mean()), 4),
        "n": int(len(y)),
    }


# ---------------------------------------------------------------- training runs


def ideal_tracker_corpus(data: Path, out: Path) -> Path:
    """A copy of the corpus whose gaze pixels are the true ones (no bias, noise or drift).

    Blinks and dropouts stay where they were (the same samples are empty)."""
    if out.exists():
        return out
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    for folder in sorted(p for p in data.iterdir() if (p / "meta.json").exists()):
        if ACTIVITY not in folder.name:
            continue
        shutil.copytree(folder, tmp / folder.name)
        truth = read_truth(folder)
        lines = (folder / "gaze.csv").read_text().splitlines()
        new = [lines[0]]
        for line, u, v in zip(lines[1:], truth["u_ideal"], truth["v_ideal"], strict=True):
            t, u0, _, conf = line.split(",")
            new.append(line if u0 in ("", "nan") else f"{t},{float(u)!r},{float(v)!r},{conf}")
        (tmp / folder.name / "gaze.csv").write_text("\n".join(new) + "\n")
    tmp.rename(out)
    return out


# Held-object look shares that follow the transport and container literature rather than the
# paper's class proportions (Johansson et al. 2001: the eyes go to the landing site, not the
# object in hand; Land et al. 1999, Land & Hayhoe 2001: on the liquid stirred or poured into;
# lids split between lid and container). The shipped corpus keeps hands.HELD_LOOK_SHARE.
LITERATURE_HELD_LOOK_SHARE = {
    "move": 0.15, "set_down": 0.1, "open": 0.35, "close": 0.35, "unscrew": 0.35,
    "screw": 0.35, "lift": 0.35, "insert": 0.2, "stir": 0.2, "scoop": 0.2, "drop": 0.2,
    "pour": 0.15, "spray": 0.15,
}


def literature_shares_corpus(out: Path) -> Path:
    """The default corpus (seed 0, every activity and subject) with LITERATURE_HELD_LOOK_SHARE.

    Generated in one process, since the override is a change of the module's table."""
    from gaze_autonomy.human import hands
    from gaze_autonomy.human.generator import generate_corpus

    if out.exists():
        return out
    saved = dict(hands.HELD_LOOK_SHARE)
    hands.HELD_LOOK_SHARE.update(LITERATURE_HELD_LOOK_SHARE)
    try:
        generate_corpus(out, seed=0, processes=1)
    finally:
        hands.HELD_LOOK_SHARE.clear()
        hands.HELD_LOOK_SHARE.update(saved)
    return out


def train_run(data: Path, cache: Path, split: str, seed: int = 0, epochs: int = 20,
              gaze_config: GazeConfig | None = None, stride: int = STRIDE) -> dict:
    """Trains on ``split``'s training subjects (every ``stride``-th labelled window) and
    scores every labelled step of its test subjects, raw and after the mode filter."""
    train_s, test_s = SPLITS[split]
    trials = _trials(data, cache, gaze_config)
    tr = [t for t in trials if t.subject in train_s]
    te = [t for t in trials if t.subject in test_s]
    ws = windows(tr, CONFIG)
    ws = ws.subset(np.arange(len(ws)) % stride == 0)
    model = train(ws, CONFIG, TrainConfig(epochs=epochs, seed=seed),
                  progress=True, activities=(ACTIVITY,))
    truth, raw, filt = [], [], []
    for tf in te:
        test_ws = windows([tf], CONFIG, labelled_only=False)
        probs = model.predict_windows(test_ws)
        pv, pt = (m.argmax(axis=1) for m in marginals(probs))
        pair = np.full(len(tf), -1)
        pair[test_ws.step_index] = pv * N_TARGETS + pt
        lab = tf.label >= 0
        truth.append(tf.label[lab])
        raw.append(pair[lab])
        fv, ft = (mode_filter(p) for p in split_pairs(pair, N_TARGETS))
        filt.append(np.where((fv >= 0) & (ft >= 0), fv * N_TARGETS + ft, -1)[lab])
    y = np.concatenate(truth)
    return {
        "split": split, "seed": seed, "epochs": epochs, "train_stride": stride,
        "train_windows": len(ws),
        "gaze_config": (gaze_config or GazeConfig()).__dict__,
        "train": {k: (round(v, 4) if isinstance(v, float) else v)
                  for k, v in model.metrics.items()},
        "raw": _pair_scores(y, np.concatenate(raw)),
        "filtered": _pair_scores(y, np.concatenate(filt)),
        "loss": [round(x, 4) for x in model.history["loss"]],
    }


CORPUS_NAMES = {"results": "shipped", "results_v2": "literature shares"}


def summary(results: list[Path]) -> str:
    """A Markdown table of every training run found under ``results`` (weighted F1, test
    subjects' labelled steps), beside the lookup rule of the same corpus."""
    lines = ["| corpus | run | test | epochs | train windows | verb F1 raw / filtered | "
             "target F1 raw / filtered | train acc. verb / target |",
             "|---|---|---|---|---|---|---|---|"]
    for folder in results:
        corpus = CORPUS_NAMES.get(folder.name, folder.name)
        diag = folder / "diagnostics.json"
        if diag.exists():
            d = json.loads(diag.read_text())
            for split, sc in d["lookup_rule"].items():
                lines.append(f"| {corpus} | lookup rule | {split[5:]} | — | — | "
                             f"{sc['verb_f1_weighted']:.2f} | {sc['target_f1_weighted']:.2f} | — |")
        for f in sorted(folder.glob("train_*.json")):
            r = json.loads(f.read_text())
            tr = r["train"]
            lines.append(
                f"| {corpus} | {f.stem[6:]} | {r['split'][5:]} | {r['epochs']} | "
                f"{r['train_windows']} | {r['raw']['verb_f1_weighted']:.2f} / "
                f"{r['filtered']['verb_f1_weighted']:.2f} | {r['raw']['target_f1_weighted']:.2f} / "
                f"{r['filtered']['target_f1_weighted']:.2f} | {tr['train_accuracy_verb']:.2f} / "
                f"{tr['train_accuracy_target']:.2f} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, required=True,
                   help="the corpus (with --literature-corpus: where to generate it)")
    p.add_argument("--out", type=Path, help="the results folder of this corpus")
    p.add_argument("--only", nargs="*")
    p.add_argument("--literature-corpus", action="store_true",
                   help="generate the corpus with LITERATURE_HELD_LOOK_SHARE at --data, then stop")
    args = p.parse_args()
    if args.literature_corpus:
        literature_shares_corpus(args.data)
        return 0
    if args.out is None:
        p.error("--out is required")
    args.out.mkdir(parents=True, exist_ok=True)
    cache = args.out.parent / ".cache"
    ideal = args.out.parent / f".ideal_{args.data.name}"
    pieces = {
        "diagnostics": lambda: diagnostics(args.data, cache),
        "train_baseline": lambda: train_run(args.data, cache, "test_s09_s10"),
        "train_heldout_s07_s08": lambda: train_run(args.data, cache, "test_s07_s08"),
        "train_seed1": lambda: train_run(args.data, cache, "test_s09_s10", seed=1),
        # As many Adam steps as the paper's protocol (every window, 20 epochs) on a third of them.
        "train_baseline_60_epochs": lambda: train_run(args.data, cache, "test_s09_s10", epochs=60),
        "train_ideal_tracker": lambda: train_run(ideal_tracker_corpus(args.data, ideal),
                                                 cache, "test_s09_s10"),
        "train_cone_1deg": lambda: train_run(args.data, cache, "test_s09_s10",
                                             gaze_config=GazeConfig(cone_half_angle_deg=1.0)),
    }
    for name, run in pieces.items():
        if args.only and name not in args.only:
            continue
        if (args.out / f"{name}.json").exists():
            print(f"{name}: done already", file=sys.stderr)
            continue
        _save(args.out, name, run())
    results = sorted(
        p for p in args.out.parent.iterdir() if p.is_dir() and p.name.startswith("results")
    )
    write_text_atomic(args.out.parent / "summary.md", summary(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
