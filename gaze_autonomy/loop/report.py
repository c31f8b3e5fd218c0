"""The battery's Markdown report: the issue's targets beside the figures, the triggers side by
side, each fault beside the clean runs, plots, and the operator's eye movements beside the
corpus's.

Written by :func:`write_report` into the battery's folder (``report.md`` and its PNGs) from
the summary :func:`gaze_autonomy.loop.battery.summarize` makes; every rate with its Wilson
95 % interval.
"""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.loop.records import TRIGGERS

FIG_SUCCESS = "success_by_trigger.png"
FIG_TIMES = "completion_times.png"
FIG_LATENCY = "trigger_latency.png"
FIG_FAULTS = "faults_beside_clean.png"
CORPUS_CACHE = "corpus_eye_movements.json"
COLOURS = {"intent": "#4c72b0", "dwell": "#dd8452", "recogniser": "#55a868"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")  # files only: no display here
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _ci(ci) -> str:
    return "" if ci is None else f" [{100 * ci[0]:.0f}, {100 * ci[1]:.0f}]"


def _num(x, digits=1) -> str:
    return "—" if x is None else f"{x:.{digits}f}"


def _rate(f: dict, key: str) -> str:
    return f"{_pct(f.get(key))}{_ci(f.get(key + '_ci'))}"


def figures_table(rows: dict) -> list[str]:
    """A Markdown table of figure blocks {label: figures}."""
    lines = ["| | runs | success [95 % CI] | completed | primitives done [CI] | time s (median) | "
             "time / intent | false triggers / idle min [CI] | vetoes / idle min | "
             "wrong triggers [CI] | latency ms | vetoes | retargets | IK failures | "
             "safety violations | sim / wall |",
             "|---" * 16 + "|"]
    for label, f in rows.items():
        false_ci = f.get("false_triggers_per_min_idle_ci")
        false = _num(f.get("false_triggers_per_min_idle"), 2) + (
            f" [{false_ci[0]:.2f}, {false_ci[1]:.2f}]" if false_ci else "")
        lines.append(
            f"| {label} | {f['n_runs']} | {_rate(f, 'success_rate')} | {f['completed']} | "
            f"{_rate(f, 'primitive_completion')} ({f['primitives_done']}/{f['primitives']}) | "
            f"{_num(f.get('completion_time_s_median'))} | "
            f"{_num(f.get('completion_time_ratio_median'), 2)} | {false} "
            f"({f['false_triggers_idle']} in {f['idle_min']:.1f} min) | "
            f"{_num(f.get('vetoes_per_min_idle'), 2)} ({f.get('idle_vetoes', 0)}) | "
            f"{_rate(f, 'wrong_triggers')} ({f['wrong_trigger_count']}/{f['executions']}) | "
            f"{_num(f.get('trigger_latency_ms_median'), 0)} | {f['vetoes']} | {f['retargets']} | "
            f"{f['ik_failures']} | {f['safety_violations']} | "
            f"{_num(f.get('realtime_factor'), 2)} |")
    return lines


def _targets_table(targets: list[dict]) -> list[str]:
    lines = ["| target (recogniser trigger) | wanted | measured | |", "|---|---|---|---|"]
    for t in targets:
        m, ci = t["measured"], t.get("ci")
        if m is None:
            shown = "no data"
        elif t.get("share"):
            shown = _pct(m) + _ci(ci)
        else:
            shown = (f"{m:.3g}" if isinstance(m, float) else str(m)) + (
                f" [{ci[0]:.3g}, {ci[1]:.3g}]" if ci else "")
        verdict = {None: "—", True: "pass", False: "**fail**"}[t["passed"]]
        lines.append(f"| {t['name']} | {t['target']} | {shown} | {verdict} |")
    return lines


# --- plots --------------------------------------------------------------------------------------
def _error_bars(values, cis):
    lo = [max(0.0, v - c[0]) if v is not None and c else 0.0
          for v, c in zip(values, cis, strict=True)]
    hi = [max(0.0, c[1] - v) if v is not None and c else 0.0
          for v, c in zip(values, cis, strict=True)]
    return np.array([lo, hi])


def plot_success(summary: dict, path: Path) -> Path:
    """Success and primitive completion by trigger, overall and per scenario, with CIs."""
    plt = _plt()
    groups = {"all scenarios": summary["by_trigger"]} | {
        s: v["by_trigger"] for s, v in summary["by_scenario"].items()}
    triggers = [t for t in TRIGGERS if t in summary["by_trigger"]]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    width = 0.8 / max(1, len(triggers))
    for ax, key, title in ((axes[0], "success_rate", "runs succeeded"),
                           (axes[1], "primitive_completion", "primitives done (post-condition)")):
        for i, trigger in enumerate(triggers):
            blocks = [groups[g].get(trigger, {}) for g in groups]
            values = [b.get(key) for b in blocks]
            cis = [b.get(key + "_ci") for b in blocks]
            x = np.arange(len(groups)) + (i - (len(triggers) - 1) / 2) * width
            ax.bar(x, [v or 0 for v in values], width, color=COLOURS[trigger], label=trigger,
                   yerr=_error_bars(values, cis), capsize=3)
        ax.set_xticks(np.arange(len(groups)), list(groups), fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{title} (Wilson 95 % CI)", fontsize=8)
    axes[0].set_ylabel("share")
    axes[0].legend(fontsize=7)
    return _save(plt, fig, path)


def plot_times(entries: list[dict], path: Path) -> Path:
    """Each run's time per trigger (filled: completed; open: ended without completing)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.4))
    triggers = [t for t in TRIGGERS if any(e["trigger"] == t for e in entries)]
    for i, trigger in enumerate(triggers):
        rows = [e for e in entries if e["trigger"] == trigger and e["condition"] == "none"]
        for done, marker in ((True, "o"), (False, "x")):
            times = [e["time_s"] for e in rows if bool(e["completed"]) == done and e["time_s"]]
            jitter = np.linspace(-0.15, 0.15, len(times)) if len(times) > 1 else [0.0] * len(times)
            label = f"{trigger} ({'completed' if done else 'not completed'})"
            ax.scatter(np.full(len(times), i) + jitter, times, marker=marker,
                       color=COLOURS[trigger], label=label)
        done_times = [e["time_s"] for e in rows if e["completed"] and e["time_s"]]
        if len(done_times) >= 2:
            ax.boxplot([done_times], positions=[i], widths=0.5, showfliers=False)
    ax.set_xticks(range(len(triggers)), triggers)
    ax.set_ylabel("simulated time of the run (s)")
    ax.set_title("run times, clean runs (x: ended without completing)", fontsize=8)
    ax.legend(fontsize=6)
    return _save(plt, fig, path)


def plot_latency(entries: list[dict], path: Path) -> Path:
    """Histogram of correct triggers' latency (intent onset → trigger) per trigger."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.4))
    for trigger in TRIGGERS:
        ms = [ev["latency_ms"] for e in entries if e["trigger"] == trigger
              and e["condition"] == "none" for ev in e["events"]
              if ev["kind"] == "trigger" and ev["correct"] and not ev["during_idle"]
              and ev["latency_ms"] is not None]
        if ms:
            ax.hist(np.asarray(ms) / 1e3, bins=20, alpha=0.55, color=COLOURS[trigger],
                    label=f"{trigger} (n={len(ms)}, median {np.median(ms) / 1e3:.2f} s)")
    ax.set_xlabel("trigger latency from the intent's onset (s)")
    ax.set_ylabel("triggers")
    ax.legend(fontsize=7)
    return _save(plt, fig, path)


def plot_faults(summary: dict, path: Path) -> Path:
    """Primitive completion and success under each fault condition beside the clean runs."""
    plt = _plt()
    conditions = list(summary["by_fault"])
    triggers = [t for t in TRIGGERS if any(t in v for v in summary["by_fault"].values())]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    width = 0.8 / max(1, len(triggers))
    for ax, key, title in ((axes[0], "success_rate", "runs succeeded"),
                           (axes[1], "primitive_completion", "primitives done")):
        for i, trigger in enumerate(triggers):
            blocks = [summary["by_fault"][c].get(trigger, {}) for c in conditions]
            values = [b.get(key) for b in blocks]
            x = np.arange(len(conditions)) + (i - (len(triggers) - 1) / 2) * width
            ax.bar(x, [v or 0 for v in values], width, color=COLOURS[trigger], label=trigger,
                   yerr=_error_bars(values, [b.get(key + "_ci") for b in blocks]), capsize=3)
        ax.set_xticks(np.arange(len(conditions)), conditions, fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{title}: each fault beside none (Wilson 95 % CI)", fontsize=8)
    axes[0].legend(fontsize=7)
    return _save(plt, fig, path)


# --- eye movements ------------------------------------------------------------------------------
def load_samples(out_dir: Path, entries: list[dict]) -> list:
    """The operator samples of the clean runs that saved them (objects with the arrays)."""
    runs = []
    for e in entries:
        path = Path(out_dir) / "samples" / f"{e['key']}.npz"
        if e["condition"] != "none" or not path.is_file():
            continue
        with np.load(path) as z:
            runs.append(SimpleNamespace(**{k: z[k] for k in z.files}))
    return runs


def corpus_figures(out_dir: Path, corpus_dir: Path) -> dict:
    """The corpus's eye-movement figures, cached in the battery folder per corpus path."""
    from gaze_autonomy.evaluation.operator_stats import corpus_eye_movements

    cache = Path(out_dir) / CORPUS_CACHE
    if cache.is_file():
        d = json.loads(cache.read_text(encoding="utf-8"))
        if d.get("corpus") == str(Path(corpus_dir).resolve()):
            return d["figures"]
    figures = corpus_eye_movements(Path(corpus_dir))
    write_text_atomic(cache, json.dumps({"corpus": str(Path(corpus_dir).resolve()),
                                         "figures": figures}, indent=1, default=float))
    return figures


def eye_movements(out_dir: Path, entries: list[dict], corpus_dir: Path | None) -> dict | None:
    """The operator's eye-movement figures over the clean runs' saved samples, the corpus's
    (when ``corpus_dir`` is given) and the two side by side; None when no run saved samples.
    Kept in ``loop.json`` so the figures outlive the samples."""
    required = ("t_s", "uv_px", "confidence", "intent", "truth")
    runs = [r for r in load_samples(out_dir, entries) if all(hasattr(r, k) for k in required)]
    if not runs:
        return None
    from gaze_autonomy.evaluation.operator_stats import (
        operator_beside_corpus,
        operator_eye_movements,
    )

    operator = operator_eye_movements(runs)
    corpus = corpus_figures(out_dir, corpus_dir) if corpus_dir is not None else None
    return {"runs": len(runs), "corpus_dir": str(corpus_dir) if corpus_dir else None,
            "operator": operator, "corpus": corpus,
            "beside": operator_beside_corpus(operator, corpus or {k: None for k in operator})}


def eye_movement_section(eye: dict | None) -> list:
    lines = ["## The operator's eye movements in the runs beside the corpus's", ""]
    if eye is None:
        return lines + ["No run saved its operator samples yet.", ""]
    if eye["corpus"] is None:
        lines.append("No corpus given (`--corpus DIR`): the operator's figures alone.")
    else:
        lines.append(f"Same I-VT detector as `gaze-autonomy stats`; operator: {eye['runs']} "
                     f"clean runs' 60 Hz samples; corpus: `{eye['corpus_dir']}` "
                     f"({eye['corpus'].get('runs')} recordings).")
    lines += ["", "| figure | operator (loop) | corpus |", "|---|---|---|"]
    for name, v in eye["beside"].items():
        cells = [_num(x, 3) if isinstance(x, float) else ("—" if x is None else str(x))
                 for x in v.values()]
        lines.append(f"| {name} | {cells[0]} | {cells[1]} |")
    lead = eye["operator"]["gaze_lead_s"]
    lines += ["", f"Gaze lead before each intended primitive (go time − first landing after its "
                  f"onset): n = {lead['n']}, median {_num(lead['median'], 3)} s (the corpus's "
                  "modelled lead: 0.56 s on average across subjects, `human/subjects.py`).", ""]
    return lines


# --- the report ---------------------------------------------------------------------------------
def write_report(out_dir: Path, summary: dict) -> Path:
    """``report.md`` and its PNGs in ``out_dir`` from a battery summary (with its
    ``eye_movements``, :func:`eye_movements`); returns its path."""
    out_dir = Path(out_dir)
    entries = summary["runs"]
    lines = ["# Closed-loop battery", ""]
    if summary.get("command"):
        lines += [f"Command: `{summary['command']}`", ""]
    lines += [f"{len(entries)} of {summary.get('jobs', len(entries))} runs finished"
              + (f" (time cap {summary['max_time_s']} s simulated)" if summary.get("max_time_s")
                 else "") + "."]
    if summary.get("unfinished"):
        lines.append(f"Not finished yet: {', '.join(summary['unfinished'])}.")
    if summary.get("errors"):
        lines.append(f"Raised (tracebacks in runs/*.error.txt): {', '.join(summary['errors'])}.")
    lines += ["", "A run succeeds when it completed (every primitive done with its post-condition "
              "met, nothing dropped, no safety violation) within 3x the intent-driven time of "
              "the same scenario and seed. Figures are the clean runs' (no fault) unless a "
              "section says otherwise; [..] are Wilson 95 % intervals (for the false-trigger "
              "rate: the score interval of a Poisson count).", "",
              "## The issue's targets beside the figures", ""]
    lines += _targets_table(summary["targets"]) + [""]
    lines += ["## The three triggers, clean runs", ""]
    lines += figures_table(summary["by_trigger"]) + [""]
    if entries:
        lines += [f"![success]({plot_success(summary, out_dir / FIG_SUCCESS).name})", ""]
        lines += [f"![times]({plot_times(entries, out_dir / FIG_TIMES).name})", ""]
        lines += [f"![latency]({plot_latency(entries, out_dir / FIG_LATENCY).name})", ""]
    lines += ["## By scenario", ""]
    for scenario, block in summary["by_scenario"].items():
        lines += [f"### {scenario}", ""] + figures_table(block["by_trigger"]) + [""]
    lines += ["## Each fault beside the clean runs", ""]
    for condition, block in summary["by_fault"].items():
        lines += [f"### {condition}", ""] + figures_table(block) + [""]
    if len(summary["by_fault"]) > 1:
        lines += [f"![faults]({plot_faults(summary, out_dir / FIG_FAULTS).name})", ""]
    lines += eye_movement_section(summary.get("eye_movements"))
    lines += ["## Runs", "", "| run | completed | success | time s | primitives | triggers "
              "(wrong, idle) | vetoes | safety | wall s |", "|---|---|---|---|---|---|---|---|---|"]
    for e in entries:
        n_trig = sum(1 for ev in e["events"] if ev["kind"] == "trigger")
        lines.append(
            f"| {e['key']} | {e['completed']} | {e['success']} | {_num(e['time_s'])} | "
            f"{e['primitives_done']}/{e['n_primitives']} | {n_trig} ({e['wrong_triggers']}, "
            f"{e['false_triggers_idle']}) | {e['vetoes']} | {e['safety_violations']} | "
            f"{_num(e['wall_time_s'], 0)} |")
    path = out_dir / "report.md"
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path
