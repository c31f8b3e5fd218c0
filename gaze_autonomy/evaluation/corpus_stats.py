"""Statistics of a recording corpus beside real recordings, the paper and the literature.

What ``gaze-autonomy stats DIR`` prints and writes. For every recording@1 folder under DIR:

- eye movements from the I-VT detector run on the gaze PIXELS (through the scene camera's
  lens model to rays, :mod:`eye_movements`), the way a lab would: fixation durations, saccade
  amplitudes and peak velocities (binned against the main sequence), blink rate, invalid
  fraction; the same detector and preset on the real recordings of ``/work/shared/data``;
- gaze lead before reach onset: for each ``reach`` segment of labels.csv, onset minus the start
  of the first fixation on the reach target among those that overlap the span from
  ``GAZE_LEAD_WINDOW_S`` before the onset to the reach's end (a fixation starting during the
  reach gives a negative lead; reaches with none are counted apart). A fixation's object is
  the most frequent gaze object (ray cast by
  :func:`gaze_autonomy.gaze.gaze_table.compute_gaze_table`) among its samples. Land, Mennie &
  Rusted (1999) report 0.56 s;
- labelled steps and class proportions per activity: each gaze step gets the dominant hand's
  primitive, else the other hand's, idle steps left out (the paper's label rule); the target
  becomes Object 1..n by the paper's frequency indexing over the last 75 gaze objects
  (:mod:`gaze_autonomy.features.indexing`), or the support surface. The paper's Activity 1
  (make a powdered drink, 77,774 steps) has verbs 15 % reach, 17 % move, 13 % set down, 55 %
  manipulate, targets 44 % Object 1, 34 % Object 2, 9 % Object 3, 13 % support surface.

Which detector preset: head-mounted streams (the synthetic corpus, Pupil, Tobii) use
``HEAD_MOUNTED_IVT``; the screen-based EyeLink recording uses ``SCREEN_IVT`` and is shown
with its own parser's events as a check of the detector.
"""

import math
from collections import Counter
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gaze_autonomy.errors import GazeAutonomyError, RecordingError
from gaze_autonomy.evaluation.eye_movements import (
    HEAD_MOUNTED_IVT,
    SCREEN_IVT,
    EyeMovementEvents,
    IVTConfig,
    detect_eye_movements,
    detect_eye_movements_px,
)
from gaze_autonomy.evaluation.real_data import (
    FIXATION,
    SACCADE,
    GazeStream,
    load_shared_streams,
    vendor_sample_classes,
)
from gaze_autonomy.features.indexing import (
    WINDOW_STEPS,
    object_ranks,
    rolling_object_order,
    target_classes,
)
from gaze_autonomy.recording.io import META_FILE, read_recording
from gaze_autonomy.recording.types import VERBS, Recording

STATS_SCHEMA = "gaze-autonomy/stats@1"
GAZE_LEAD_WINDOW_S = 2.0
SUPPORT_CLASS = "support surface"
# The paper's target classes; an activity with 4 objects can also have "Object 4" targets,
# reported beside them.
PAPER_TARGET_CLASSES = ("Object 1", "Object 2", "Object 3", SUPPORT_CLASS)
# Amplitude bins (deg) of the main-sequence comparison.
MAIN_SEQUENCE_BINS_DEG = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0)

PAPER_ACTIVITY_1 = {
    "activity": "powdered_drink",
    "steps": 77774,
    "verbs": {"reach": 0.15, "move": 0.17, "set_down": 0.13, "manipulate": 0.55},
    "targets": {"Object 1": 0.44, "Object 2": 0.34, "Object 3": 0.09, SUPPORT_CLASS: 0.13},
    "source": "the seed paper, Results (intra-activity recognition), Activity 1",
}
LITERATURE = {
    "fixation_duration_mean_s": {"value": 0.47, "source": "Land, Mennie & Rusted 1999 (tasks)"},
    "gaze_lead_s": {"value": 0.56, "source": "Land, Mennie & Rusted 1999"},
    "blink_rate_per_min": {"range": [10.0, 20.0], "source": "~10/min lab, 15-20/min general"},
    "valid_fraction": {"range": [0.971, 0.987], "source": "MacInnes et al. 2018"},
    "saccade_peak_velocity_deg_s": {
        "model": "600 * (1 - exp(-A / 6 deg))",
        "source": "main sequence (FACTS.md)",
    },
    "saccade_duration_s": {"model": "0.0022 * A + 0.021", "source": "main sequence (FACTS.md)"},
}


def main_sequence_peak_velocity_deg_s(amplitude_deg):
    """The literature's main sequence: Vp = 600 deg/s (1 - exp(-A / 6 deg))."""
    return 600.0 * (1.0 - np.exp(-np.asarray(amplitude_deg, dtype=float) / 6.0))


def _distribution(x: np.ndarray) -> dict:
    """n, mean, median, 10th and 90th percentiles of the finite values (None if none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return {"n": 0, "mean": None, "median": None, "p10": None, "p90": None}
    p10, median, p90 = np.percentile(x, [10, 50, 90])
    return {
        "n": int(len(x)),
        "mean": float(x.mean()),
        "median": float(median),
        "p10": float(p10),
        "p90": float(p90),
    }


def event_summary(events: list[EyeMovementEvents], config: IVTConfig) -> dict:
    """Pooled eye-movement figures of several streams' detector results."""
    fixations = _concat([e.fixations["duration_s"] for e in events])
    amplitude = _concat([e.saccades["amplitude_deg"] for e in events])
    peak = _concat([e.saccades["peak_velocity_deg_s"] for e in events])
    duration = _concat([e.saccades["duration_s"] for e in events])
    recorded_s = float(sum(e.duration_s for e in events))
    n_samples = sum(len(e.sample_class) for e in events)
    valid = sum(e.valid_fraction * len(e.sample_class) for e in events)
    n_blinks = int(sum(len(e.blinks) for e in events))
    bins = []
    for lo, hi in zip(MAIN_SEQUENCE_BINS_DEG[:-1], MAIN_SEQUENCE_BINS_DEG[1:], strict=True):
        m = (amplitude >= lo) & (amplitude < hi)
        centre = math.sqrt(lo * hi)
        bins.append(
            {
                "amplitude_deg": [lo, hi],
                "n": int(m.sum()),
                "peak_velocity_median_deg_s": float(np.median(peak[m])) if m.any() else None,
                "literature_peak_velocity_deg_s": float(main_sequence_peak_velocity_deg_s(centre)),
                "duration_median_s": float(np.median(duration[m])) if m.any() else None,
                "literature_duration_s": 0.0022 * centre + 0.021,
            }
        )
    return {
        "detector": {"velocity_threshold_deg_s": config.velocity_threshold_deg_s},
        "recorded_s": recorded_s,
        "samples": int(n_samples),
        "rate_hz": float(np.median([e.rate_hz for e in events])) if events else None,
        "valid_fraction": float(valid / n_samples) if n_samples else None,
        "invalid_fraction": float(1 - valid / n_samples) if n_samples else None,
        "fixations": int(len(fixations)),
        "fixation_duration_s": _distribution(fixations),
        "fixations_per_s": len(fixations) / recorded_s if recorded_s else None,
        "saccades": int(len(amplitude)),  # also those whose amplitude is unmeasurable (NaN)
        "saccade_amplitude_deg": _distribution(amplitude),
        "saccade_peak_velocity_deg_s": _distribution(peak),
        "main_sequence": bins,
        "blinks": n_blinks,
        "blink_rate_per_min": 60.0 * n_blinks / recorded_s if recorded_s else None,
        "dropouts": int(sum(e.n_dropouts for e in events)),
        "losses": int(sum(e.n_losses for e in events)),
    }


def recording_folders(corpus_dir: Path) -> list[Path]:
    """The recording@1 folders of a corpus (DIR itself if it is one), in name order."""
    corpus_dir = Path(corpus_dir)
    if (corpus_dir / META_FILE).is_file():
        return [corpus_dir]
    if not corpus_dir.is_dir():
        raise RecordingError(
            f"{corpus_dir}: not a folder; must be a corpus folder or one recording@1 folder"
        )
    folders = sorted(p.parent for p in corpus_dir.rglob(META_FILE))
    if not folders:
        raise RecordingError(f"{corpus_dir}: holds no recording@1 folder (no {META_FILE} found)")
    return folders


def fixation_objects(events: EyeMovementEvents, gaze_object: np.ndarray, n_columns: int):
    """Each fixation's gaze object: the most frequent valid code among its samples (-1 none)."""
    fixations = events.fixations
    if len(fixations) == 0:
        return np.zeros(0, int)
    lengths = fixations["end"] - fixations["start"]
    first_of_run = np.repeat(np.cumsum(lengths) - lengths, lengths)
    samples = np.repeat(fixations["start"], lengths) + np.arange(lengths.sum()) - first_of_run
    owner = np.full(len(gaze_object), -1)
    owner[samples] = np.repeat(np.arange(len(fixations)), lengths)
    hit = (owner >= 0) & (gaze_object >= 0)
    counts = np.zeros((len(fixations), n_columns), int)
    np.add.at(counts, (owner[hit], gaze_object[hit]), 1)
    return np.where(counts.max(axis=1) > 0, counts.argmax(axis=1), -1)


def gaze_leads_s(
    rec: Recording, events: EyeMovementEvents, fixation_object: np.ndarray, columns: tuple
) -> tuple[list[float], int]:
    """Gaze lead (s) of each reach with a fixation on its target, and the count without one."""
    leads, missing = [], 0
    t_start, t_end = events.fixations["t_start_s"], events.fixations["t_end_s"]
    for seg in rec.labels or []:
        if seg.verb != "reach" or seg.target not in columns:
            continue
        target = columns.index(seg.target)
        candidates = np.flatnonzero(
            (fixation_object == target)
            & (t_end > seg.t_start_s - GAZE_LEAD_WINDOW_S)
            & (t_start < seg.t_end_s)
        )
        if len(candidates):
            leads.append(float(seg.t_start_s - t_start[candidates[0]]))
        else:
            missing += 1
    return leads, missing


def step_classes(rec: Recording, gaze_object: np.ndarray, goa_rad: np.ndarray, columns: tuple):
    """Per-gaze-step verb names and indexed target class names of the labelled steps."""
    from gaze_autonomy.recording.labels import step_labels

    labels = step_labels(rec, rec.gaze.t_s)
    n = len(columns) - 1
    labelled = labels.labelled
    order = rolling_object_order(gaze_object, goa_rad[:, :n], WINDOW_STEPS)
    code = np.array([columns.index(t) if t in columns else -1 for t in labels.target])
    classes = target_classes(code, object_ranks(order), support_code=n)
    names = np.array([f"Object {k + 1}" for k in range(n)] + [SUPPORT_CLASS, "none"])
    return labels.verb[labelled], names[classes[labelled]]


def _proportions(values, keys) -> dict:
    counts = Counter(values)
    total = sum(counts.values())
    out = {k: counts.get(k, 0) / total if total else 0.0 for k in keys}
    out.update({k: v / total for k, v in counts.items() if k not in keys})
    return out


def corpus_statistics(
    corpus_dir: Path, config: IVTConfig = HEAD_MOUNTED_IVT, progress: bool = True
) -> dict:
    """Eye movements, gaze lead and class proportions of every recording under ``corpus_dir``."""
    from gaze_autonomy.gaze.gaze_table import compute_gaze_table

    folders = recording_folders(corpus_dir)
    events, leads, fixation_durations, saccade_amplitudes = [], [], [], []
    missing_leads, skipped = 0, []
    verbs: dict[str, list] = {}
    targets: dict[str, list] = {}
    steps: Counter = Counter()
    # Closed (its line ended) even when a recording fails, so an error gets its own line.
    with tqdm(folders, desc="stats", unit="rec", disable=not progress) as bar:
        for folder in bar:
            rec = read_recording(folder)
            ev = detect_eye_movements_px(
                rec.gaze.t_s, rec.gaze.uv_px, rec.meta.camera, rec.gaze.confidence > 0, config
            )
            events.append(ev)
            fixation_durations.append(ev.fixations["duration_s"])
            saccade_amplitudes.append(ev.saccades["amplitude_deg"])
            activity = rec.meta.activity or "(none)"
            steps[activity] += len(rec.gaze)
            if not rec.labels:
                continue
            try:
                table = compute_gaze_table(rec, base_dir=folder)
            except GazeAutonomyError as e:
                skipped.append(f"{folder.name}: {e}")
                continue
            columns = tuple(table.column_names)
            fix_obj = fixation_objects(ev, table.gaze_object, len(columns))
            lead, missing = gaze_leads_s(rec, ev, fix_obj, columns)
            leads += lead
            missing_leads += missing
            verb, target = step_classes(rec, table.gaze_object, table.goa_rad, columns)
            verbs.setdefault(activity, []).extend(verb.tolist())
            targets.setdefault(activity, []).extend(target.tolist())

    activities = {}
    for activity in sorted(steps):
        v, t = verbs.get(activity, []), targets.get(activity, [])
        activities[activity] = {
            "steps": int(steps[activity]),
            "labelled_steps": len(v),
            "verbs": _proportions(v, VERBS) if v else None,
            "targets": _proportions(t, PAPER_TARGET_CLASSES) if t else None,
        }
    return {
        "corpus": str(corpus_dir),
        "recordings": len(folders),
        "eye_movements": event_summary(events, config),
        "gaze_lead_s": {
            **_distribution(np.array(leads)),
            "reaches_without_fixation": missing_leads,
            "window_s": GAZE_LEAD_WINDOW_S,
        },
        "activities": activities,
        "skipped_gaze_objects": skipped,
        "_histograms": {
            "fixation_duration_s": _concat(fixation_durations),
            "saccade_amplitude_deg": _concat(saccade_amplitudes),
            "gaze_lead_s": np.array(leads),
        },
    }


def _concat(arrays) -> np.ndarray:
    return np.concatenate(arrays) if arrays else np.zeros(0)


def _vendor_summary(stream: GazeStream, ev: EyeMovementEvents) -> dict | None:
    v = stream.vendor
    if v is None:
        return None
    theirs = vendor_sample_classes(v, stream.t_s)
    ours = ev.sample_class
    both = np.isin(theirs, [FIXATION, SACCADE]) & np.isin(ours, [FIXATION, SACCADE])
    has_both_kinds = len(v.fixations_s) and len(v.saccades_s)
    return {
        "source": v.source,
        "fixations": len(v.fixations_s),
        "fixation_duration_s": _distribution(v.fixations_s[:, 1] - v.fixations_s[:, 0]),
        "saccades": len(v.saccades_s),
        "saccade_amplitude_deg": _distribution(v.saccade_amplitude_deg),
        "blinks": len(v.blinks_s),
        "sample_agreement": float(np.mean(theirs[both] == ours[both]))
        if has_both_kinds and both.any()
        else None,
    }


def real_data_statistics(shared_dir: Path) -> dict:
    """The same figures for each real recording in ``shared_dir``, with vendor events."""
    out = {}
    for stream in load_shared_streams(shared_dir):
        config = HEAD_MOUNTED_IVT if stream.head_mounted else SCREEN_IVT
        ev = detect_eye_movements(stream.t_s, stream.ray_C, stream.valid, config)
        out[stream.name] = {
            "tracker": stream.tracker,
            "frame": stream.frame,
            "conversion": stream.conversion,
            "head_mounted": stream.head_mounted,
            "eye_movements": event_summary([ev], config),
            "vendor": _vendor_summary(stream, ev),
            "_histograms": {
                "fixation_duration_s": ev.fixations["duration_s"],
                "saccade_amplitude_deg": ev.saccades["amplitude_deg"],
            },
        }
    return out


def statistics(corpus_dir: Path, shared_dir: Path | None, progress: bool = True) -> dict:
    """The whole ``stats`` result: corpus, real recordings (if any), paper and literature."""
    real = real_data_statistics(shared_dir) if shared_dir and Path(shared_dir).is_dir() else {}
    return {
        "schema": STATS_SCHEMA,
        "detector": {"head_mounted": asdict(HEAD_MOUNTED_IVT), "screen": asdict(SCREEN_IVT)},
        "synthetic": corpus_statistics(corpus_dir, HEAD_MOUNTED_IVT, progress),
        "real": real,
        "paper_activity_1": PAPER_ACTIVITY_1,
        "literature": LITERATURE,
    }


def without_histograms(stats: dict) -> dict:
    """The JSON-able part of :func:`statistics` (per-event arrays dropped)."""
    if isinstance(stats, dict):
        return {k: without_histograms(v) for k, v in stats.items() if k != "_histograms"}
    if isinstance(stats, list):
        return [without_histograms(v) for v in stats]
    return stats


def _fmt(x, spec: str, scale: float = 1.0) -> str:
    if x is None:
        return "-"
    return format(x * scale if scale != 1.0 else x, spec)


def format_stats_table(stats: dict) -> str:
    """A one-screen table: synthetic corpus beside each real recording and the literature."""
    columns = [("synthetic", stats["synthetic"]["eye_movements"], None)]
    short = {
        "pupil_cloud_export": "PupilCloud",
        "tobii_glasses3": "TobiiG3",
        "pupil_neon_native": "Neon",
        "eyelink_example_eyelink_events": "EyeLink",
    }
    for name, r in stats["real"].items():
        if name in short:
            columns.append((short[name], r["eye_movements"], r["vendor"]))

    def row(label, get, spec, scale=1.0, literature=""):
        cells = [_fmt(get(em), spec, scale) for _, em, _ in columns]
        return f"{label:<26}" + "".join(f"{c:>11}" for c in cells) + f"  {literature}"

    lines = [f"{'':<26}" + "".join(f"{c[0]:>11}" for c in columns) + "  literature"]
    lines.append(
        row("detector threshold deg/s", lambda e: e["detector"]["velocity_threshold_deg_s"], ".0f")
    )
    lines.append(row("rate Hz", lambda e: e["rate_hz"], ".0f"))
    lines.append(row("recorded s", lambda e: e["recorded_s"], ".1f"))
    lines.append(
        row(
            "valid samples %",
            lambda e: e["valid_fraction"],
            ".1f",
            100,
            "97.1-98.7 (MacInnes 2018)",
        )
    )
    lines.append(row("fixations", lambda e: e["fixations"], "d"))
    lines.append(
        row(
            "fixation mean s",
            lambda e: e["fixation_duration_s"]["mean"],
            ".3f",
            literature="~0.47 in tasks (Land 1999)",
        )
    )
    lines.append(row("fixation median s", lambda e: e["fixation_duration_s"]["median"], ".3f"))
    lines.append(row("saccades", lambda e: e["saccades"], "d"))
    lines.append(
        row("saccade amp. median deg", lambda e: e["saccade_amplitude_deg"]["median"], ".2f")
    )
    for b in range(len(MAIN_SEQUENCE_BINS_DEG) - 1):
        lo, hi = MAIN_SEQUENCE_BINS_DEG[b], MAIN_SEQUENCE_BINS_DEG[b + 1]
        lit = columns[0][1]["main_sequence"][b]["literature_peak_velocity_deg_s"]
        lines.append(
            row(
                f"peak vel. {lo:g}-{hi:g} deg, deg/s",
                lambda e, b=b: e["main_sequence"][b]["peak_velocity_median_deg_s"],
                ".0f",
                literature=f"{lit:.0f} (main sequence)",
            )
        )
    lines.append(row("blinks / min", lambda e: e["blink_rate_per_min"], ".1f", literature="10-20"))
    vendor_cells = ["" if v is None else f"{v['fixations']}/{v['saccades']}" for _, _, v in columns]
    lines.append(f"{'vendor fixations/saccades':<26}" + "".join(f"{c:>11}" for c in vendor_cells))
    agree = [
        "" if v is None or v["sample_agreement"] is None else f"{100 * v['sample_agreement']:.1f}%"
        for _, _, v in columns
    ]
    lines.append(f"{'agreement with vendor':<26}" + "".join(f"{c:>11}" for c in agree))
    if not stats["real"]:
        lines.append("(no real recordings: pass --real DIR, the shared real-data folder)")
    lead = stats["synthetic"]["gaze_lead_s"]
    lines.append("")
    lines.append(
        f"gaze lead before reach onset: mean {_fmt(lead['mean'], '.2f')} s, median "
        f"{_fmt(lead['median'], '.2f')} s over {lead['n']} reaches "
        f"({lead['reaches_without_fixation']} without a target fixation); Land 1999: 0.56 s"
    )
    paper = stats["paper_activity_1"]
    lines.append("")
    lines.append(
        f"{'activity':<16}{'steps':>8}{'labelled':>9}  verbs reach/move/set_down/"
        "manipulate %  |  targets Obj1/Obj2/Obj3/support %"
    )
    for name, a in stats["synthetic"]["activities"].items():
        lines.append(
            _proportion_line(name, a["steps"], a["labelled_steps"], a["verbs"], a["targets"])
        )
    lines.append(
        _proportion_line(
            "paper Act. 1", paper["steps"], paper["steps"], paper["verbs"], paper["targets"]
        )
    )
    return "\n".join(lines)


def _proportion_line(name, steps, labelled, verbs, targets) -> str:
    def pct(d, keys):
        return "/".join("-" if d is None else f"{100 * d.get(k, 0.0):.0f}" for k in keys)

    return (
        f"{name:<16}{steps:>8}{labelled:>9}  {pct(verbs, VERBS):<33}|  "
        f"{pct(targets, PAPER_TARGET_CLASSES)}"
    )


def write_histograms(stats: dict, path: Path) -> Path:
    """Fixation-duration and saccade-amplitude histograms, synthetic vs real, as a PNG."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gaze_autonomy.io_atomic import write_bytes_atomic

    sources = [("synthetic", stats["synthetic"]["_histograms"])]
    sources += [
        (r["tracker"], r["_histograms"])
        for r in stats["real"].values()
        if len(r["_histograms"]["fixation_duration_s"]) >= 10
    ]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    panels = (
        ("fixation_duration_s", "fixation duration (s; last bin >= 1.45)", np.linspace(0, 1.5, 31)),
        (
            "saccade_amplitude_deg",
            "saccade amplitude (deg; last bin >= 29)",
            np.linspace(0, 30, 31),
        ),
    )
    axes[0].axvline(0.47, color="k", linestyle=":", label="mean in tasks, Land 1999")
    for ax, (key, label, bins) in zip(axes, panels, strict=True):
        for i, (name, h) in enumerate(sources):
            x = np.asarray(h[key], dtype=float)
            x = x[np.isfinite(x)]
            if len(x):
                ax.hist(
                    np.clip(x, bins[0], bins[-1]),
                    bins=bins,
                    density=True,
                    histtype="step",
                    linewidth=2.5 if i == 0 else 1.2,
                    label=f"{name} (n={len(x)})",
                )
        ax.set_xlabel(label)
        ax.set_ylabel("density")
        ax.legend(fontsize=7)
    fig.suptitle("I-VT events: synthetic corpus vs real recordings")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(Path(path), buffer.getvalue())
    return Path(path)
