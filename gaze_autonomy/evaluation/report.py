"""From fold results to the report: pooled scores, latency, sweeps, Markdown beside the paper.

Scores pool the steps (and primitives) of every finished fold of a condition, as the paper's
confusion matrices pool its leave-one-subject-out folds (their counts sum to the dataset);
the spread over folds is given beside them. Per-step scores (Table 2, Figure 5, 6, 4) use
the network's raw predictions; latency, observation ratio, earliness and segment metrics use
the mode-filtered ones (m = 12), as the paper's latency does. The filter runs over the target
*class* (Object k, eq. 7); a filtered class names the object that is Object k at that step,
and latency, earliness and segments compare object names (an object keeps its name while its
index may change within a primitive).
"""

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaze_autonomy import __version__
from gaze_autonomy.evaluation import metrics as M
from gaze_autonomy.evaluation import paper_results as P
from gaze_autonomy.evaluation.offline import (
    ABLATION_FEATURES,
    ALL_FEATURES,
    NO_GOA_FEATURES,
    VERB_CODES,
    activity_label,
    decode,
    features_tag,
    read_fold,
)
from gaze_autonomy.io_atomic import write_text_atomic

REPORT_SCHEMA = "gaze-autonomy/report@1"
REPORT_JSON = "report.json"
REPORT_MD = "report.md"
MODE_FILTER_STEPS = 12
OBSERVATION_RATIOS = np.round(np.arange(0, 1.0001, 0.01), 2)
VERB_NAMES = tuple(VERB_CODES)


@dataclass
class TrialArrays:
    """A stored test trial decoded, with its filtered predictions."""

    rec: dict
    verb_true: np.ndarray  # (T,) per-step verb class of the scored label (-1 none)
    target_true: np.ndarray  # (T,) target class (Object k / support)
    verb_step: np.ndarray  # (T,) verb of the label rule at every labelled step
    object_true: np.ndarray  # (T,) target object code (index into rec["objects"])
    verb_pred: np.ndarray
    target_pred: np.ndarray
    verb_filtered: np.ndarray
    object_filtered: np.ndarray  # (T,) object code of the filtered target class
    starts: np.ndarray
    ends: np.ndarray


def _mode_filter(pred: np.ndarray, m: int) -> np.ndarray:
    from gaze_autonomy.recognition.inference import mode_filter

    return mode_filter(pred, m) if len(pred) else pred


def decode_trial(rec: dict, m: int = MODE_FILTER_STEPS) -> TrialArrays:
    """Decodes a trial record of a fold result and filters its predictions."""
    order = np.stack([decode(o) for o in rec["order"]]) if rec["order"] else np.zeros((0, 0))
    k = len(order)
    support = len(rec["objects"]) - 1
    target_pred = decode(rec["target_pred"])
    target_f = _mode_filter(target_pred, m)
    steps = np.arange(len(target_f))
    object_f = np.where(
        target_f == k,
        support,
        np.where(
            (target_f >= 0) & (target_f < k),
            order[np.clip(target_f, 0, max(k - 1, 0)), steps] if k else M.NO_CLASS,
            M.NO_CLASS,
        ),
    )
    prims = np.asarray(rec["primitives"], np.int64).reshape(-1, 5)
    verb_pred = decode(rec["verb_pred"])
    return TrialArrays(
        rec=rec,
        verb_true=decode(rec["verb_true"]),
        target_true=decode(rec["target_true"]),
        verb_step=decode(rec["verb_step"]),
        object_true=decode(rec["object_true"]),
        verb_pred=verb_pred,
        target_pred=target_pred,
        verb_filtered=_mode_filter(verb_pred, m),
        object_filtered=object_f,
        starts=prims[:, 0],
        ends=prims[:, 1],
    )


def _pooled_scores(trials: list[TrialArrays], true: str, pred: str, n: int) -> M.ClassScores:
    conf = np.zeros((n, n), np.int64)
    missed = np.zeros(n, np.int64)
    for t in trials:
        c, u = M.confusion_matrix(getattr(t, true), getattr(t, pred), n)
        conf += c
        missed += u
    return M.scores_from_confusion(conf, missed)


def quick_fold_metrics(records: list[dict], target_names) -> dict:
    """Accuracy and weighted F1 of one fold's test trials (for a glance at a fold file)."""
    trials = [decode_trial(r) for r in records]
    verb = _pooled_scores(trials, "verb_true", "verb_pred", len(VERB_NAMES))
    target = _pooled_scores(trials, "target_true", "target_pred", len(target_names))
    return {
        "accuracy": {"verb": verb.accuracy, "target": target.accuracy},
        "f1_weighted": {"verb": verb.weighted_f1, "target": target.weighted_f1},
        "steps_scored": int(verb.support.sum()),
    }


def _latencies(trials, which: str) -> tuple[M.PrimitiveLatencies, list[str], list]:
    """Pooled latencies of verbs or target objects, the class names, and primitive ids."""
    parts, ids = [], []
    for t in trials:
        if which == "verb":
            truth, pred = t.verb_step, t.verb_filtered
        else:
            truth, pred = t.object_true, t.object_filtered
        parts.append(M.primitive_latencies(truth, pred, t.starts, t.ends))
        ids += [(t.rec["folder"], int(s)) for s in t.starts]
    names = (
        list(VERB_NAMES) if which == "verb" else list(trials[0].rec["objects"]) if trials else []
    )
    return M.concat_latencies(parts), names, ids


def _dt(trials) -> float:
    return float(trials[0].rec["dt_s"]) if trials else 1 / 60


def _observation_ratio(trials, which: str) -> dict:
    hits = np.zeros(len(OBSERVATION_RATIOS))
    n = 0
    for t in trials:
        if not len(t.starts):
            continue
        truth, pred = (
            (t.verb_step, t.verb_filtered)
            if which == "verb"
            else (t.object_true, t.object_filtered)
        )
        hits += M.accuracy_by_observation_ratio(
            truth, pred, t.starts, t.ends, OBSERVATION_RATIOS
        ) * len(t.starts)
        n += len(t.starts)
    acc = hits / n if n else np.full(len(OBSERVATION_RATIOS), np.nan)
    return {
        "ratios": OBSERVATION_RATIOS.tolist(),
        "accuracy": [None if np.isnan(a) else float(a) for a in acc],
        "min_ratio_for_60": M.min_observation_ratio(OBSERVATION_RATIOS, acc, 0.6),
        "primitives": n,
    }


def _earliness(trials) -> dict:
    parts = []
    sources = set()
    for t in trials:
        first = dict(zip(t.starts.tolist(), M.previous_starts(t.starts).tolist(), strict=True))
        reaches = [(s, on, arr, first.get(s, 0)) for s, on, arr, _ in t.rec["reaches"]]
        sources |= {src for *_, src in t.rec["reaches"]}
        parts.append(
            M.reach_earliness(
                t.object_true, t.object_filtered, t.rec["t0_s"], t.rec["dt_s"], reaches
            )
        )
    out = M.concat_earliness(parts).summary()
    out["timing_from"] = sorted(sources)
    return out


def _segments(trials) -> dict:
    def masked(truth, pred):
        return truth, np.where(truth >= 0, pred, M.NO_CLASS)

    return {
        "verb": M.segment_metrics([masked(t.verb_step, t.verb_filtered) for t in trials]),
        "target": M.segment_metrics([masked(t.object_true, t.object_filtered) for t in trials]),
    }


def analyse(
    trials: list[TrialArrays], target_names, per_fold: dict | None = None, detail: bool = True
) -> dict:
    """Every score of one condition (the test trials of a set of folds)."""
    verb = _pooled_scores(trials, "verb_true", "verb_pred", len(VERB_NAMES))
    target = _pooled_scores(trials, "target_true", "target_pred", len(target_names))
    out = {
        "trials": len(trials),
        "accuracy": {"verb": verb.accuracy, "target": target.accuracy},
        "verb": verb.to_json(VERB_NAMES),
        "target": target.to_json(tuple(target_names)),
    }
    if per_fold:
        out["per_fold"] = per_fold
    if not detail:
        return out
    verb_f = _pooled_scores(trials, "verb_true", "verb_filtered", len(VERB_NAMES))
    out["filtered_accuracy"] = {"verb": verb_f.accuracy}
    dt = _dt(trials)
    latency = {}
    for which in ("verb", "target"):
        lat, names, _ = _latencies(trials, which)
        latency[which] = M.latency_summary(lat, tuple(names), dt)
    out["latency_ms"] = latency
    out["observation_ratio"] = {w: _observation_ratio(trials, w) for w in ("verb", "target")}
    out["earliness"] = _earliness(trials)
    out["segments"] = _segments(trials)
    return out


def _fold_spread(folds: list[dict], activity: str) -> dict:
    """Mean and s.d. over folds of the folds' own accuracy and weighted F1."""
    values = {
        "accuracy_verb": [],
        "accuracy_target": [],
        "f1_weighted_verb": [],
        "f1_weighted_target": [],
    }
    for f in folds:
        m = f["tests"][activity]["metrics"]
        values["accuracy_verb"].append(m["accuracy"]["verb"])
        values["accuracy_target"].append(m["accuracy"]["target"])
        values["f1_weighted_verb"].append(m["f1_weighted"]["verb"])
        values["f1_weighted_target"].append(m["f1_weighted"]["target"])
    return {
        k: {"mean": float(np.nanmean(v)), "sd": float(np.nanstd(v))} for k, v in values.items() if v
    }


class FoldStore:
    """The fold results under a report folder, indexed by training spec."""

    def __init__(self, report_dir: Path, paths: list[Path] | None = None):
        self.folds = []
        found = paths if paths is not None else sorted((Path(report_dir) / "folds").rglob("*.json"))
        for p in found:
            r = read_fold(p)
            if r is not None:
                self.folds.append(r)

    def select(
        self,
        train_activity: str,
        features,
        window: int,
        test_activity: str,
        subjects: set[str] | None = None,
    ) -> list[dict]:
        tag = features_tag(features)
        out = {}
        for f in self.folds:
            s = f["spec"]
            if (
                s["train_activity"] == train_activity
                and features_tag(s["features"]) == tag
                and s["window_steps"] == window
                and test_activity in f["tests"]
                and (subjects is None or s["test_subject"] in subjects)
            ):
                out[s["test_subject"]] = f  # one per held-out subject
        return [out[k] for k in sorted(out)]


def condition(
    store: FoldStore,
    train: str,
    features,
    window: int,
    test: str,
    detail: bool = True,
    subjects=None,
) -> dict | None:
    folds = store.select(train, features, window, test, subjects)
    if not folds:
        return None
    trials = [decode_trial(r) for f in folds for r in f["tests"][test]["trials"]]
    target_names = folds[0]["target_classes"]
    out = analyse(trials, target_names, _fold_spread(folds, test), detail)
    out["folds"] = [f["spec"]["test_subject"] for f in folds]
    out["fold_s"] = [f["fold_s"] for f in folds]
    return out


def _latency_comparison(store: FoldStore, train: str, window: int) -> dict | None:
    """Figure 8: per class, latencies of the primitives scored with and without GOA/GOAS."""
    with_f = store.select(train, ALL_FEATURES, window, train)
    without_f = store.select(train, NO_GOA_FEATURES, window, train)
    subjects = sorted(
        {f["spec"]["test_subject"] for f in with_f} & {f["spec"]["test_subject"] for f in without_f}
    )
    if not subjects:
        return None
    pick = set(subjects)
    out = {"folds": subjects}
    for which in ("verb", "target"):
        series = {}
        for label, folds in (("with", with_f), ("without", without_f)):
            trials = [
                decode_trial(r)
                for f in folds
                if f["spec"]["test_subject"] in pick
                for r in f["tests"][train]["trials"]
            ]
            lat, names, ids = _latencies(trials, which)
            series[label] = (lat, names, ids)
        lat_w, names, ids_w = series["with"]
        lat_o, _, ids_o = series["without"]
        index_o = {pid: i for i, pid in enumerate(ids_o)}
        dt = _dt([decode_trial(with_f[0]["tests"][train]["trials"][0])])
        per_class = {}
        for k, name in enumerate(names):
            pairs = [
                (i, index_o[pid])
                for i, pid in enumerate(ids_w)
                if pid in index_o
                and lat_w.cls[i] == k
                and lat_w.scored[i]
                and lat_o.scored[index_o[pid]]
            ]
            a = np.array([lat_o.latency_steps[j] for _, j in pairs]) * dt * 1e3
            b = np.array([lat_w.latency_steps[i] for i, _ in pairs]) * dt * 1e3
            test = M.one_tailed_wilcoxon(a, b)
            per_class[name] = {
                "with_ms": b.tolist(),
                "without_ms": a.tolist(),
                # every scored primitive of the class, paired or not (the boxes of the figure)
                "with_scored_ms": (
                    lat_w.latency_steps[(lat_w.cls == k) & lat_w.scored] * dt * 1e3
                ).tolist(),
                "without_scored_ms": (
                    lat_o.latency_steps[(lat_o.cls == k) & lat_o.scored] * dt * 1e3
                ).tolist(),
                **test,
                "mean_with_ms": float(b.mean()) if len(b) else None,
                "mean_without_ms": float(a.mean()) if len(a) else None,
            }
        all_pairs_a = np.concatenate([per_class[n]["without_ms"] for n in names]) if names else []
        all_pairs_b = np.concatenate([per_class[n]["with_ms"] for n in names]) if names else []
        out[which] = {
            "per_class": per_class,
            "all": {
                **M.one_tailed_wilcoxon(all_pairs_a, all_pairs_b),
                "mean_with_ms": float(np.mean(all_pairs_b)) if len(all_pairs_b) else None,
                "mean_without_ms": float(np.mean(all_pairs_a)) if len(all_pairs_a) else None,
            },
            "summary_with": M.latency_summary(lat_w, tuple(names), dt),
            "summary_without": M.latency_summary(lat_o, tuple(names), dt),
        }
    return out


def build_report(
    report_dir: Path,
    train_activities,
    test_activities,
    window: int,
    windows,
    planned: int,
    command: str = "",
    data_dir: str = "",
    paths: list[Path] | None = None,
    sweep_subjects: list[str] | None = None,
    done: int | None = None,
) -> dict:
    """The report dict from the fold results ``paths`` (default: all under ``report_dir``).

    The sweeps (ablation, window) use only the held-out ``sweep_subjects`` (None: all), so
    each point of a sweep pools the same folds. ``done``: how many of the ``planned`` folds
    are finished (None: every fold read); ``folds_in_report`` counts the folds read.
    """
    pick = set(sweep_subjects) if sweep_subjects is not None else None
    store = FoldStore(report_dir, paths)
    head_train = train_activities[0]
    report = {
        "schema": REPORT_SCHEMA,
        "package_version": __version__,
        "generated_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "command": command,
        "data": data_dir,
        "folds_done": len(store.folds) if done is None else done,
        "folds_planned": planned,
        "folds_in_report": len(store.folds),
        "mode_filter_steps": MODE_FILTER_STEPS,
        "headline": {
            "train": head_train,
            "test": head_train,
            "features": list(ALL_FEATURES),
            "window_steps": window,
        },
    }
    head = condition(store, head_train, ALL_FEATURES, window, head_train)
    if head is not None:
        report["accuracy"] = head["accuracy"]
        report["f1"] = {
            w: {
                "per_class": head[w]["f1"],
                "weighted": head[w]["f1_weighted"],
                "macro": head[w]["f1_macro"],
            }
            for w in ("verb", "target")
        }
        report["confusion"] = {
            w: {
                k: head[w][k]
                for k in ("classes", "confusion", "unpredicted", "precision", "recall", "support")
            }
            for w in ("verb", "target")
        }
        report["latency_ms"] = head["latency_ms"]
        report["segments"] = head["segments"]
        report["observation_ratio"] = head["observation_ratio"]
        report["earliness"] = head["earliness"]
        report["headline"]["folds"] = head["folds"]
        report["headline"]["per_fold"] = head["per_fold"]
    table = {}
    for train in train_activities:
        for test in test_activities:
            c = condition(store, train, ALL_FEATURES, window, test, detail=(train == test))
            if c is not None:
                table[f"{activity_label(train)}->{activity_label(test)}"] = c
    report["table2"] = table
    lat = _latency_comparison(store, head_train, window)
    if lat is not None:
        report["latency_comparison"] = lat
    ablation = {}
    for features in ABLATION_FEATURES:
        c = condition(store, head_train, features, window, head_train, False, pick)
        if c is not None:
            ablation[features_tag(features)] = c
    report["ablation"] = ablation
    sweep = {}
    for w in windows:
        c = condition(store, head_train, ALL_FEATURES, w, head_train, False, pick)
        if c is not None:
            sweep[str(w)] = c
    report["window_sweep"] = sweep
    report["fold_timing_s"] = {
        "mean": float(np.mean([f["fold_s"] for f in store.folds])) if store.folds else None,
        "train_windows_per_s_mean": float(
            np.mean([f["train"]["train_windows_per_s"] for f in store.folds])
        )
        if store.folds
        else None,
    }
    return report


def write_report(report: dict, report_dir: Path) -> list[Path]:
    """report.json, report.md and the figures; returns the paths written."""
    from gaze_autonomy.evaluation.figures import write_figures

    report_dir = Path(report_dir)
    figures = write_figures(report, report_dir)
    report = dict(report, figures=[p.name for p in figures])
    write_text_atomic(report_dir / REPORT_JSON, json.dumps(report, indent=1) + "\n")
    write_text_atomic(report_dir / REPORT_MD, markdown(report))
    return [report_dir / REPORT_JSON, report_dir / REPORT_MD, *figures]


# ---------------------------------------------------------------------------------------------
# Markdown


def _pct(x) -> str:
    return "—" if x is None or (isinstance(x, float) and np.isnan(x)) else f"{100 * x:.1f}"


def _num(x, spec=".0f") -> str:
    return "—" if x is None else format(x, spec)


def _paper(x) -> str:
    return "—" if x is None else str(x)


def _table2_md(report) -> list[str]:
    cols = [c for c in P.TABLE_2_COLUMNS]
    lines = [
        "## Table 2: F1 (%) per class, intra- and inter-activity (ours / paper)",
        "",
        "Leave-one-subject-out; each fold's model is trained on the other subjects of the "
        "training activity and tested on the held-out subject's trials. `Average` is the "
        "support-weighted mean (the paper's); `macro` the plain mean. Folds: the number of "
        "held-out subjects finished.",
        "",
    ]
    header = "| | " + " | ".join(f"{a}→{b}" for a, b in cols) + " |"
    lines += [header, "|---" * (len(cols) + 1) + "|"]
    t2 = report.get("table2", {})

    def cell(key, which, cls):
        c = t2.get(f"{key[0]}->{key[1]}")
        paper = P.TABLE_2[key].get(cls if cls not in ("average", "macro") else f"{which}_average")
        if cls == "macro":
            paper = None
        if c is None:
            return f"— / {_paper(paper)}"
        if cls == "average":
            ours = c[which]["f1_weighted"]
        elif cls == "macro":
            ours = c[which]["f1_macro"]
        else:
            ours = c[which]["f1"].get(cls)
        return f"{_pct(ours)} / {_paper(paper)}"

    lines.append("| **verb** |" + " |" * len(cols))
    for cls in (*P.VERBS, "average", "macro"):
        lines.append(f"| {cls} | " + " | ".join(cell(k, "verb", cls) for k in cols) + " |")
    lines.append("| **target** |" + " |" * len(cols))
    for cls in (*P.TARGETS, "average", "macro"):
        lines.append(f"| {cls} | " + " | ".join(cell(k, "target", cls) for k in cols) + " |")
    lines.append(
        "| accuracy verb / target | "
        + " | ".join(
            (
                lambda c: (
                    f"{_pct(c['accuracy']['verb'])} / {_pct(c['accuracy']['target'])}" if c else "—"
                )
            )(t2.get(f"{a}->{b}"))
            for a, b in cols
        )
        + " |"
    )
    lines.append(
        "| folds | "
        + " | ".join(
            str(len(t2[f"{a}->{b}"]["folds"])) if f"{a}->{b}" in t2 else "0" for a, b in cols
        )
        + " |"
    )
    return lines + [""]


def _confusion_md(report) -> list[str]:
    if "confusion" not in report:
        return []
    lines = ["## Figure 5: confusion matrices, Activity 1 → 1 (rows true, columns predicted)", ""]
    for which in ("verb", "target"):
        c = report["confusion"][which]
        names = c["classes"]
        lines += [
            f"**{which}** (precision in the last column's row, recall in the last column)",
            "",
            "| true \\ predicted | " + " | ".join(names) + " | no prediction | recall |",
            "|---" * (len(names) + 3) + "|",
        ]
        for i, n in enumerate(names):
            row = c["confusion"][i]
            lines.append(
                f"| {n} | "
                + " | ".join(str(v) for v in row)
                + f" | {c['unpredicted'][i]} | {_pct(c['recall'][n])} |"
            )
        lines.append(
            "| precision | " + " | ".join(_pct(c["precision"][n]) for n in names) + " | | |"
        )
        lines.append("")
    acc = report["accuracy"]
    f5 = P.FIGURE_5
    lines += [
        "| Figure 5 figure | ours | paper |",
        "|---|---|---|",
        f"| accuracy verb | {_pct(acc['verb'])} | {f5['accuracy']['verb']} |",
        f"| accuracy target | {_pct(acc['target'])} | {f5['accuracy']['target']} |",
    ]
    v, t = report["confusion"]["verb"], report["confusion"]["target"]
    lines += [
        f"| manipulate precision / recall | {_pct(v['precision']['manipulate'])} / "
        f"{_pct(v['recall']['manipulate'])} | 90 / 77 |",
        f"| object_1 precision / recall | {_pct(t['precision']['object_1'])} / "
        f"{_pct(t['recall']['object_1'])} | 86 / 86 |",
    ]
    for which, names in (("verb", v["classes"]), ("target", t["classes"])):
        c = report["confusion"][which]
        total = sum(c["support"].values())
        lines.append(
            f"| {which} proportions | "
            + ", ".join(f"{n} {100 * c['support'][n] / total:.0f}" for n in names)
            + " | "
            + ", ".join(f"{n} {f5['proportion'][n]:.0f}" for n in names)
            + " |"
        )
    lines.append(f"| steps scored | {sum(v['support'].values())} | {f5['steps']} |")
    return lines + [""]


def _classes_where(lc: dict, keep) -> str:
    return ", ".join(
        f"{w} {n}"
        for w in ("verb", "target")
        for n, c in lc[w]["per_class"].items()
        if keep(c["p_one_tailed"])
    )


def _latency_md(report) -> list[str]:
    lines = [
        "## Figure 8: observational latency with and without GOA/GOAS (Activity 1 → 1)",
        "",
        "Latency: from a primitive's first step to the mode-filtered prediction first being "
        "right (negative: right before it starts), over primitives more than 75 % of whose "
        "steps are predicted right. Pairs: primitives scored under both feature sets; "
        "one-tailed Wilcoxon signed-rank, H1: latency without GOA/GOAS is larger.",
        "",
    ]
    lc = report.get("latency_comparison")
    if lc is None:
        return lines + ["(no fold of both feature sets finished yet)", ""]
    lines += [
        f"Folds: {len(lc['folds'])} ({', '.join(lc['folds'])}).",
        "",
        "| class | pairs | mean with (ms) | mean without (ms) | median drop (ms) | p, one-tailed |",
        "|---|---|---|---|---|---|",
    ]
    for which in ("verb", "target"):
        for name, c in lc[which]["per_class"].items():
            lines.append(
                f"| {which} {name} | {c['n']} | {_num(c['mean_with_ms'])} | "
                f"{_num(c['mean_without_ms'])} | {_num(c['median_difference'])} | "
                f"{_num(c['p_one_tailed'], '.3g')} |"
            )
        a = lc[which]["all"]
        lines.append(
            f"| **{which} all** | {a['n']} | {_num(a['mean_with_ms'])} | "
            f"{_num(a['mean_without_ms'])} | {_num(a['median_difference'])} | "
            f"{_num(a['p_one_tailed'], '.3g')} |"
        )
    f8 = P.FIGURE_8
    va, ta = lc["verb"]["all"], lc["target"]["all"]
    lines += [
        "",
        "| Figure 8 figure | ours | paper |",
        "|---|---|---|",
        f"| mean latency, verb (all features) | {_num(va['mean_with_ms'])} ms | "
        f"{f8['mean_latency_ms']['verb']:.0f} ms |",
        f"| mean latency, target | {_num(ta['mean_with_ms'])} ms | "
        f"{f8['mean_latency_ms']['target']:.0f} ms |",
        f"| mean drop with GOA/GOAS, verb | {_num(va['mean_difference'])} ms | "
        f"{f8['mean_drop_ms']['verb']:.0f} ms |",
        f"| mean drop with GOA/GOAS, target | {_num(ta['mean_difference'])} ms | "
        f"{f8['mean_drop_ms']['target']:.0f} ms |",
        f"| primitives in the test | {va['n']} (verb), {ta['n']} (target) | {f8['primitives']} |",
        "| classes not significant at 0.05 | "
        + (_classes_where(lc, lambda p: p is not None and p >= 0.05) or "none")
        + " | target pitcher lid |",
        "| classes without a test (< 2 pairs, or no difference) | "
        + (_classes_where(lc, lambda p: p is None) or "none")
        + " | — |",
        "",
    ]
    return lines


def _per_class_latency_md(report) -> list[str]:
    lat = report.get("latency_ms")
    if not lat:
        return []
    lines = [
        "### Latency per class, all features (ms)",
        "",
        "| class | primitives | scored (> 75 % right) | mean | median | s.d. |",
        "|---|---|---|---|---|---|",
    ]
    for which in ("verb", "target"):
        for name, s in (*lat[which]["per_class"].items(), ("all", lat[which]["all"])):
            lines.append(
                f"| {which} {name} | {s['primitives']} | {s['scored']} | "
                f"{_num(s['mean_ms'])} | {_num(s['median_ms'])} | {_num(s['sd_ms'])} |"
            )
    return lines + [""]


def _ablation_md(report) -> list[str]:
    ab = report.get("ablation", {})
    lines = ["## Figure 6: feature ablation, Activity 1 → 1, F1 (%)", ""]
    if not ab:
        return lines + ["(no ablation fold finished yet)", ""]
    names = (*P.VERBS, *P.TARGETS)
    lines += [
        "| features | folds | " + " | ".join(names) + " | verb avg (paper) | target avg (paper) |",
        "|---" * (len(names) + 4) + "|",
    ]
    for tag, c in ab.items():
        paper = P.FIGURE_6.get(tag, {})
        f1 = {**c["verb"]["f1"], **c["target"]["f1"]}
        cells = [f"{_pct(f1.get(n))}" + (f" ({paper[n]})" if n in paper else "") for n in names]
        lines.append(
            f"| {tag} | {len(c['folds'])} | "
            + " | ".join(cells)
            + f" | {_pct(c['verb']['f1_weighted'])} ({_paper(paper.get('verb_average'))})"
            f" | {_pct(c['target']['f1_weighted'])} ({_paper(paper.get('target_average'))}) |"
        )
    return lines + [""]


def _window_md(report) -> list[str]:
    sw = report.get("window_sweep", {})
    lines = ["## Figure 4: window size, Activity 1 → 1, weighted F1 (%)", ""]
    if not sw:
        return lines + ["(no window-sweep fold finished yet)", ""]
    lines += [
        "| window (steps) | s | folds | verb | target | object_3 |",
        "|---|---|---|---|---|---|",
    ]
    for w, c in sorted(sw.items(), key=lambda kv: int(kv[0])):
        lines.append(
            f"| {w} | {int(w) / 60:.2f} | {len(c['folds'])} | "
            f"{_pct(c['verb']['f1_weighted'])} | {_pct(c['target']['f1_weighted'])} | "
            f"{_pct(c['target']['f1'].get('object_3'))} |"
        )
    lines += [
        "",
        "Paper (text on Figure 4): verb F1 barely changes past 0.5 s (30 steps); "
        "Object 3's F1 rises from ~30 % to 80 % up to 1.8 s; w = 1.25 s (75) chosen.",
        "",
    ]
    return lines


def _beyond_md(report) -> list[str]:
    if "segments" not in report:
        return []
    s, o, e = report["segments"], report["observation_ratio"], report["earliness"]
    p = P.OBSERVATION_RATIO
    lines = [
        "## Beyond the paper (Activity 1 → 1, all features, mode-filtered)",
        "",
        "Segment metrics (Lea et al. 2017; MS-TCN's evaluation): unlabelled steps are "
        "background; the target as the object's name.",
        "",
        "| | edit | F1@10 | F1@25 | F1@50 |",
        "|---|---|---|---|---|",
    ]
    for which in ("verb", "target"):
        m = s[which]
        lines.append(
            f"| {which} | {_num(m['edit'], '.1f')} | {_num(m['f1@10'], '.1f')} | "
            f"{_num(m['f1@25'], '.1f')} | {_num(m['f1@50'], '.1f')} |"
        )
    lines += [
        "",
        "Observation ratio (Ryoo 2011): the least share of a primitive observed "
        "for 60 % of primitives to be predicted right at that point.",
        "",
        "| | ours | paper |",
        "|---|---|---|",
        f"| verb | {_pct(o['verb']['min_ratio_for_60'])} % | {p['verb']:.0f} % |",
        f"| target | {_pct(o['target']['min_ratio_for_60'])} % | {p['target']:.0f} % |",
        "",
        "Earliness of reaches: the target counts as recognised from the start of the run of "
        "right filtered predictions that lasts to the hand's arrival; hand movement onset "
        "and arrival at 5 % of the reach's peak hand speed "
        f"(from {', '.join(e['timing_from']) or '—'}).",
        "",
        "| | ours | later work |",
        "|---|---|---|",
        f"| reaches | {e['reaches']} | |",
        f"| recognised before the hand starts moving | {_pct(e['share_before_onset'])} % | — |",
        f"| recognised before the hand arrives | {_pct(e['share_before_arrival'])} % | "
        f"{P.EARLINESS['share_before_arrival']:.0f} % |",
        f"| median lead before arrival | {_num(e['median_lead_before_arrival_ms'])} ms | — |",
        f"| median lead before onset | {_num(e['median_lead_before_onset_ms'])} ms | — |",
        "",
    ]
    return lines


def markdown(report: dict) -> str:
    """The report as Markdown: every table with the paper's figure beside ours."""
    lines = [
        "# Offline evaluation: the paper's protocol on this data",
        "",
        f"Generated {report['generated_utc']} by gaze_autonomy {report['package_version']}"
        f" from `{report['data'] or 'the data'}`; {report['folds_done']} of "
        f"{report['folds_planned']} planned folds finished"
        + (f"; the report draws on all {report['folds_in_report']} finished folds of the "
           "protocol in this folder." if report.get("folds_in_report", report["folds_done"])
           != report["folds_done"] else "."),
        "",
    ]
    if report.get("command"):
        lines += [
            "Regenerate (finished folds are reused, missing ones run):",
            "",
            f"```\n{report['command']}\n```",
            "",
        ]
    if "accuracy" in report:
        lines += [
            f"Activity 1 → 1 ({len(report['headline']['folds'])} folds): accuracy verb "
            f"{_pct(report['accuracy']['verb'])} %, target "
            f"{_pct(report['accuracy']['target'])} % (paper 77 %, 83 %).",
            "",
        ]
    lines += _table2_md(report) + _confusion_md(report) + _latency_md(report)
    lines += _per_class_latency_md(report) + _ablation_md(report) + _window_md(report)
    lines += _beyond_md(report)
    if report.get("figures"):
        lines += ["## Figures", ""] + [f"![{f}]({f})" for f in report["figures"]] + [""]
    timing = report.get("fold_timing_s", {})
    if timing.get("mean"):
        lines += [
            f"Mean fold time {timing['mean']:.0f} s; training "
            f"{timing['train_windows_per_s_mean']:.0f} windows/s per fold process.",
            "",
        ]
    return "\n".join(lines)
