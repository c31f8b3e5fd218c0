"""The closed-loop operator's eye movements beside the corpus's, from the same detector.

The recogniser learned from the corpus's people; the operator in the loop must move its eyes
as they do. :func:`operator_eye_movements` runs the I-VT detector of ``gaze-autonomy stats``
(:mod:`eye_movements`, ``HEAD_MOUNTED_IVT``, on the scene-camera pixels) over operator runs
and pools the figures with :func:`corpus_stats.event_summary`, exactly as the corpus's are;
:func:`operator_beside_corpus` puts both side by side. The operator runs here watch corpus
trials' hands do the activity (``human.operator_world``), so the world moves at a person's
pace; in the closed loop the same function takes the loop's runs.
"""

from pathlib import Path

import numpy as np

from gaze_autonomy.evaluation.corpus_stats import event_summary, recording_folders
from gaze_autonomy.evaluation.eye_movements import (
    HEAD_MOUNTED_IVT,
    IVTConfig,
    detect_eye_movements_px,
)

# The figures set side by side (keys of event_summary).
COMPARED = (
    ("valid_fraction", None),
    ("fixation_duration_s", "mean"),
    ("fixation_duration_s", "median"),
    ("saccade_amplitude_deg", "median"),
    ("saccade_peak_velocity_deg_s", "median"),
    ("fixations_per_s", None),
    ("blink_rate_per_min", None),
)


def operator_eye_movements(runs, camera=None, config: IVTConfig = HEAD_MOUNTED_IVT) -> dict:
    """Pooled eye-movement figures of operator runs (``human.operator_world.OperatorRun``:
    ``t_s``, ``uv_px``, ``confidence``), plus the modelled gaze lead (go time minus the
    first landing on the intent's target after its onset)."""
    from gaze_autonomy.human.tracker import CAMERA

    camera = camera or CAMERA
    events = [
        detect_eye_movements_px(r.t_s, r.uv_px, camera, r.confidence > 0, config) for r in runs
    ]
    summary = event_summary(events, config)
    summary["gaze_lead_s"] = _lead_summary([lead for r in runs for lead in intent_leads_s(r)])
    summary["runs"] = len(runs)
    return summary


def intent_leads_s(run) -> list[float]:
    """For each intent: its go time minus the moment the eyes landed on its first look (the
    end of the first saccade after its onset): the lead the operator gives the action."""
    leads = []
    onset = run.intent[:, 5]
    saccade = run.truth[:, 4] > 0
    starts = np.flatnonzero(np.isfinite(onset) & (np.diff(onset, prepend=np.nan) != 0))
    for k in starts:
        flight = np.flatnonzero(saccade[k:])
        if not len(flight):
            continue
        landed = np.flatnonzero(~saccade[k + flight[0] :])
        end = min(k + 90, len(run.t_s) - 1)
        same = run.intent[k : end + 1, 5] == onset[k]
        go = run.intent[k : end + 1, 6][same]
        go = go[np.isfinite(go)]
        if not len(landed) or not len(go):
            continue
        leads.append(float(go[-1] - run.t_s[k + flight[0] + landed[0]]))
    return leads


def _lead_summary(leads: list[float]) -> dict:
    x = np.array(leads)
    if not len(x):
        return {"n": 0, "mean": None, "median": None}
    return {"n": int(len(x)), "mean": float(x.mean()), "median": float(np.median(x))}


def corpus_eye_movements(corpus_dir: Path, config: IVTConfig = HEAD_MOUNTED_IVT) -> dict:
    """The same pooled figures over a corpus's recordings (what ``gaze-autonomy stats``
    reports under ``eye_movements``)."""
    from gaze_autonomy.recording.io import read_recording

    events = []
    for folder in recording_folders(corpus_dir):
        rec = read_recording(folder)
        events.append(
            detect_eye_movements_px(
                rec.gaze.t_s, rec.gaze.uv_px, rec.meta.camera, rec.gaze.confidence > 0, config
            )
        )
    summary = event_summary(events, config)
    summary["runs"] = len(events)
    return summary


def operator_runs(
    activities,
    operators: int,
    seed: int = 0,
    corpus_seed: int = 0,
    progress: bool = True,
    duration_s: float | None = None,
) -> list:
    """One run per (activity, operator): operator i (seed family ``seed``) watches corpus
    subject i's first trial (``corpus_seed``) of the activity (``duration_s``: the first
    seconds only; default the whole trial)."""
    from tqdm import tqdm

    from gaze_autonomy.human.generator import plan_trial, resolve_activities
    from gaze_autonomy.human.operator_world import run_operator_on_plan

    jobs = [(a, i) for a in resolve_activities(activities) for i in range(operators)]
    runs = []
    for activity, i in tqdm(jobs, desc="operator", unit="run", disable=not progress):
        plan = plan_trial(activity, i % 10, 1, corpus_seed)
        runs.append(run_operator_on_plan(plan, seed, i, duration_s=duration_s))
    return runs


def operator_beside_corpus(operator: dict, corpus: dict) -> dict:
    """The compared figures: {name: {"operator": x, "corpus": y}}."""
    out = {}
    for key, sub in COMPARED:
        name = f"{key}_{sub}" if sub else key
        a, b = operator.get(key), corpus.get(key)
        out[name] = {
            "operator": a[sub] if sub and a else a,
            "corpus": b[sub] if sub and b else b,
        }
    out["gaze_lead_s_mean"] = {"operator": operator["gaze_lead_s"]["mean"], "corpus": None}
    return out


def format_comparison(table: dict) -> str:
    """A two-column text table of :func:`operator_beside_corpus`."""
    lines = [f"{'figure':<36} {'operator':>10} {'corpus':>10}"]
    for name, v in table.items():
        cells = [f"{x:10.3f}" if isinstance(x, float) else f"{'—':>10}" for x in v.values()]
        lines.append(f"{name:<36} " + " ".join(cells))
    return "\n".join(lines)
