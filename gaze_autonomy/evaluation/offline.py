"""The paper's offline protocol: leave-one-subject-out folds, each an independent, resumable job.

A fold trains the recogniser (R1's :func:`gaze_autonomy.recognition.training.train`, the very
path that trains the bundled model) on every trial of one activity except one subject's, and
predicts every step of that subject's trials of the test activities. Its result — the per-step
truth and raw predictions of each test trial, the primitives and reach timings, and a few fold
metrics — is written atomically to ``REPORT/folds/<train activity>/<features>-w<window>/
<subject>-<key>.json``; the key hashes the fold's training spec (activity, held-out subject,
features, window, training config) and the fingerprint of its training data. A fold is done
when that file exists and every test activity asked for is in it with the fingerprint of the
held-out subject's current trials: a rerun skips it, so an interrupted sweep resumes.

Protocols (the paper's; ``plan_folds``):

- ``table2``: trained on Activity 1 and on Activity 2 (all features, w = 75); each fold model
  is tested on the held-out subject's trials of Activities 1, 2 and 3, which gives the intra
  (1→1, 2→2) and inter-activity (1→2, 1→3, 2→1, 2→3) columns of Table 2 from ten models
  per training activity, never testing on a subject seen in training.
- ``latency``: the Activity-1 folds without GOA/GOAS (HO + GO) beside the all-feature ones
  (Figure 8).
- ``ablation``: Activity 1 with HO, GO, GOA+GOAS, HO+GO, HO+GOA+GOAS and all (Figure 6).
- ``window``: Activity 1, all features, w = 5 … 120 steps in fives (Figure 4).

Folds that several protocols share (Activity 1, all features, w = 75) run once. The paper
numbers its activities 1 (make a powdered drink), 2 (make instant coffee), 3 (prepare a
cleaning sponge): ``PAPER_ACTIVITIES``.

Folds run in worker processes (spawned; one torch thread each) or, with ``ray_address``, as Ray
tasks (``ray.init(address=...)``; "auto" joins a running cluster, "local" starts one here). The
driver writes each result as it arrives, so a crash loses only the folds in flight.
"""

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from gaze_autonomy import __version__
from gaze_autonomy.errors import EvaluationError, allowed
from gaze_autonomy.evaluation.metrics import NO_CLASS, movement_onset_arrival, runs
from gaze_autonomy.io_atomic import write_text_atomic
from gaze_autonomy.recording.fingerprint import content_fingerprint

FOLD_SCHEMA = "gaze-autonomy/fold@1"
PAPER_ACTIVITIES = {1: "powdered_drink", 2: "instant_coffee", 3: "cleaning_sponge"}
ALL_FEATURES = ("HO", "GO", "GOA", "GOAS")
# Figure 6's six feature sets, in the paper's legend order.
ABLATION_FEATURES = (
    ("HO",),
    ("GO",),
    ("GOA", "GOAS"),
    ("HO", "GO"),
    ("HO", "GOA", "GOAS"),
    ALL_FEATURES,
)
# Figure 8 compares these with all features.
NO_GOA_FEATURES = ("HO", "GO")
# Figure 4: five steps (83 ms) to 2 s in steps of five.
WINDOW_SWEEP = tuple(range(5, 121, 5))
PAPER_WINDOW = 75
PROTOCOLS = ("table2", "latency", "ablation", "window")
HAND_CODES = {"left": 0, "right": 1}
VERB_CODES = {"reach": 0, "move": 1, "set_down": 2, "manipulate": 3}
REACH = VERB_CODES["reach"]
# Per-step sequences are stored one character a step: 0-9, a-z, '-' for none.
_DIGITS = "0123456789abcdefghijklmnopqrstuvwxyz"


def encode(codes: np.ndarray) -> str:
    """(T,) ints in -1..35 as one character a step ('-' for -1)."""
    codes = np.asarray(codes, dtype=np.int64)
    if codes.size and (codes.min() < -1 or codes.max() >= len(_DIGITS)):
        raise EvaluationError(
            f"codes must be in -1..{len(_DIGITS) - 1}; got {codes.min()}..{codes.max()}"
        )
    table = np.array(list(_DIGITS + "-"))
    return "".join(table[np.where(codes < 0, len(_DIGITS), codes)])


def decode(text: str) -> np.ndarray:
    """The inverse of :func:`encode`."""
    lookup = np.full(128, -2, np.int64)
    lookup[[ord(c) for c in _DIGITS]] = np.arange(len(_DIGITS))
    lookup[ord("-")] = -1
    codes = lookup[np.frombuffer(text.encode("ascii"), np.uint8)] if text else np.zeros(0, np.int64)
    if np.any(codes < -1):
        raise EvaluationError(f"not an encoded sequence: {text[:40]!r}")
    return codes


def features_tag(features) -> str:
    """'HO+GO+GOA+GOAS' style name of a feature set (canonical order)."""
    return "+".join(f for f in ALL_FEATURES if f in features)


def activity_name(spec: str | int) -> str:
    """An activity's name from the paper's number (1-3), a shipped name or a YAML path."""
    from gaze_autonomy.activity_objects import activity_objects

    text = str(spec).strip()
    if text.isdigit():
        if int(text) not in PAPER_ACTIVITIES:
            raise EvaluationError(
                f"activity number {text}: the paper's are {allowed(PAPER_ACTIVITIES)} "
                f"({', '.join(f'{k} = {v}' for k, v in PAPER_ACTIVITIES.items())})"
            )
        text = PAPER_ACTIVITIES[int(text)]
    return activity_objects(text).name


def activity_label(name: str) -> str:
    """'1' for the paper's Activity 1 etc., else the name."""
    for number, n in PAPER_ACTIVITIES.items():
        if n == name:
            return str(number)
    return name


@dataclass(frozen=True)
class FoldSpec:
    """One leave-one-subject-out fold: what to train on, whom to leave out, what to test."""

    train_activity: str
    test_subject: str
    features: tuple[str, ...] = ALL_FEATURES
    window_steps: int = PAPER_WINDOW
    test_activities: tuple[str, ...] = ()
    epochs: int = 20
    seed: int = 0

    def training_key(self) -> dict:
        """What the trained model depends on (not the test activities)."""
        d = asdict(self)
        d.pop("test_activities")
        d["features"] = features_tag(self.features)
        return d

    def configs(self):
        """The (FeatureConfig, TrainConfig) this fold trains with."""
        from gaze_autonomy.features.config import FeatureConfig
        from gaze_autonomy.recognition.training import TrainConfig

        return (
            FeatureConfig(features=self.features, window_steps=self.window_steps),
            TrainConfig(epochs=self.epochs, seed=self.seed, threads=1),
        )

    def folder(self) -> str:
        return f"{self.train_activity}/{features_tag(self.features)}-w{self.window_steps}"


@dataclass
class TrialInfo:
    """A recording folder's subject, activity and fingerprint (from its files)."""

    folder: Path
    subject: str
    activity: str
    fingerprint: str


def scan_data(data_dir: Path) -> list[TrialInfo]:
    """Every recording@1 folder under ``data_dir`` with its subject, activity and fingerprint."""
    from gaze_autonomy.features.dataset import trial_folders

    out = []
    for folder in trial_folders(Path(data_dir)):
        meta = json.loads((folder / "meta.json").read_text(encoding="utf-8"))
        out.append(
            TrialInfo(
                folder,
                str(meta.get("subject")),
                str(meta.get("activity")),
                content_fingerprint(folder, meta),
            )
        )
    return out


def _fingerprint(parts) -> str:
    return hashlib.sha256("".join(sorted(parts)).encode()).hexdigest()


def train_fingerprint(data: list[TrialInfo], spec: FoldSpec) -> str:
    """Fingerprint of a fold's training trials: its activity, every other subject."""
    return _fingerprint(
        t.fingerprint
        for t in data
        if t.activity == spec.train_activity and t.subject != spec.test_subject
    )


def test_fingerprint(data: list[TrialInfo], activity: str, subject: str) -> str:
    """Fingerprint of the held-out subject's trials of one test activity."""
    return _fingerprint(
        t.fingerprint for t in data if t.activity == activity and t.subject == subject
    )


def fold_key(spec: FoldSpec, data: list[TrialInfo]) -> str:
    """Hash of the fold's training spec, its full feature and training configs, its data."""
    feature_config, train_config = spec.configs()
    blob = json.dumps(
        [
            spec.training_key(),
            feature_config.to_json(),
            asdict(train_config),
            train_fingerprint(data, spec),
        ],
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def fold_path(report_dir: Path, spec: FoldSpec, data: list[TrialInfo]) -> Path:
    """Where a fold's result lives under the report folder."""
    return (
        Path(report_dir)
        / "folds"
        / spec.folder()
        / f"{spec.test_subject}-{fold_key(spec, data)}.json"
    )


def read_fold(path: Path) -> dict | None:
    """A fold result, or None if the file is absent or not a fold result."""
    try:
        result = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    return result if isinstance(result, dict) and result.get("schema") == FOLD_SCHEMA else None


def fold_done(result: dict | None, spec: FoldSpec, data: list[TrialInfo]) -> bool:
    """True when ``result`` holds every test activity of ``spec`` on the current data."""
    if result is None:
        return False
    tests = result.get("tests", {})
    return all(
        a in tests
        and tests[a].get("data_fingerprint") == test_fingerprint(data, a, spec.test_subject)
        for a in spec.test_activities
    )


def choose_subjects(subjects: list[str], folds: int) -> list[str]:
    """``folds`` held-out subjects spread evenly over the sorted ``subjects`` (all: every one)."""
    subjects = sorted(subjects)
    if folds < 1:
        raise EvaluationError(f"folds is {folds}; expected at least 1")
    if folds >= len(subjects):
        return subjects
    return [subjects[int(i * len(subjects) / folds)] for i in range(folds)]


@dataclass
class ProtocolConfig:
    """What to evaluate: protocols, activities, folds, features, window, training length."""

    protocols: tuple[str, ...] = ("table2", "latency")
    # None: the paper's (Table 2: Activities 1 and 2 trained, 1-3 tested; sweeps: Activity 1).
    train_activities: tuple[str, ...] | None = None
    test_activities: tuple[str, ...] | None = None
    folds: int = 10
    sweep_folds: int | None = None  # folds of the ablation and window sweeps (None: ``folds``)
    features: tuple[str, ...] = ALL_FEATURES
    window_steps: int = PAPER_WINDOW
    windows: tuple[int, ...] = WINDOW_SWEEP
    epochs: int = 20
    seed: int = 0

    def validate(self) -> None:
        unknown = [p for p in self.protocols if p not in PROTOCOLS]
        if unknown or not self.protocols:
            raise EvaluationError(
                f"protocols {list(self.protocols)}: expected some of {allowed(PROTOCOLS)}"
            )
        if self.epochs < 1 or self.folds < 1 or (self.sweep_folds or 1) < 1:
            raise EvaluationError("epochs, folds and sweep_folds must be at least 1")
        if self.window_steps < 1 or any(w < 1 for w in self.windows):
            raise EvaluationError("window lengths must be at least 1 step")


def _resolved(cfg: ProtocolConfig) -> tuple[tuple[str, ...], tuple[str, ...]]:
    if cfg.train_activities:
        train = tuple(activity_name(a) for a in cfg.train_activities)
    else:
        train = (PAPER_ACTIVITIES[1], PAPER_ACTIVITIES[2])
    if cfg.test_activities:
        test = tuple(activity_name(a) for a in cfg.test_activities)
    else:
        test = tuple(PAPER_ACTIVITIES.values()) if not cfg.train_activities else train
    return train, test


def plan_folds(
    cfg: ProtocolConfig, data: list[TrialInfo], where: str = "the data"
) -> list[tuple[str, FoldSpec]]:
    """(protocol, fold) pairs in running order; a fold shared by protocols appears once.

    Each condition runs its held-out subjects in turn, so that what finishes first is whole.
    ``where`` (the data folder) opens the error when an asked activity has no trial.
    """
    cfg.validate()
    train_acts, test_acts = _resolved(cfg)
    present = {t.activity for t in data}
    for a in (*train_acts, *test_acts):
        if a not in present:
            raise EvaluationError(
                f"{where}: no trial of activity '{a}'; it holds "
                f"{allowed(present) or 'no trials'}"
            )
    sweep_train = train_acts[0]
    sweep_test = (sweep_train,)
    wanted: list[tuple[str, FoldSpec]] = []

    def add(protocol, activity, tests, features, window, folds):
        subjects = sorted({t.subject for t in data if t.activity == activity})
        if len(subjects) < 2:
            raise EvaluationError(
                f"activity '{activity}' has trials of {len(subjects)} subject(s); "
                "leave-one-subject-out needs at least two"
            )
        for subject in choose_subjects(subjects, folds):
            wanted.append(
                (
                    protocol,
                    FoldSpec(
                        activity,
                        subject,
                        tuple(features),
                        window,
                        tuple(tests),
                        cfg.epochs,
                        cfg.seed,
                    ),
                )
            )

    sweep_folds = cfg.sweep_folds or cfg.folds
    # Running order: Table 2's first training activity, then latency's other feature set
    # (so Figure 8 is whole next), then Table 2's other training activities, then the sweeps.
    steps = [
        ("table2", train_acts[:1]),
        ("latency", ()),
        ("table2", train_acts[1:]),
        ("ablation", ()),
        ("window", ()),
    ]
    for protocol, acts in steps:
        if protocol not in cfg.protocols:
            continue
        if protocol == "table2":
            for a in acts:
                add(protocol, a, test_acts, cfg.features, cfg.window_steps, cfg.folds)
        elif protocol == "latency":
            for features in (cfg.features, NO_GOA_FEATURES):
                add(protocol, sweep_train, sweep_test, features, cfg.window_steps, cfg.folds)
        elif protocol == "ablation":
            for features in ABLATION_FEATURES:
                add(protocol, sweep_train, sweep_test, features, cfg.window_steps, sweep_folds)
        else:
            for window in cfg.windows:
                add(protocol, sweep_train, sweep_test, cfg.features, window, sweep_folds)
    # Merge folds that train the same model: one job tests on the union of their activities.
    merged: dict[tuple, FoldSpec] = {}
    first_protocol: dict[tuple, str] = {}
    for protocol, spec in wanted:
        k = json.dumps(spec.training_key(), sort_keys=True)
        if k in merged:
            tests = merged[k].test_activities
            merged[k] = replace(
                merged[k],
                test_activities=tests + tuple(a for a in spec.test_activities if a not in tests),
            )
        else:
            merged[k], first_protocol[k] = spec, protocol
    return [(first_protocol[k], s) for k, s in merged.items()]


# ---------------------------------------------------------------------------------------------
# One fold (runs in a worker)


def _reach_timings(recording, hand_of_step, starts, verb, t_s) -> list[list]:
    """[start step, onset s, arrival s, source] of each reach primitive (module metrics)."""
    out = []
    for s in starts[verb[starts] == REACH]:
        hand = hand_of_step[s]
        t = float(t_s[s])
        segment = next(
            (
                g
                for g in recording.labels or []
                if g.hand == hand
                and g.verb == "reach"
                and g.t_start_s <= t + 1e-9
                and t < g.t_end_s
            ),
            None,
        )
        if segment is None:
            continue
        body = recording.poses.get(f"{hand}_hand")
        timing = None
        if body is not None and len(body):
            timing = movement_onset_arrival(
                body.t_s, body.xyz_m, segment.t_start_s, segment.t_end_s
            )
        if timing is None:
            out.append([int(s), segment.t_start_s, segment.t_end_s, "labels"])
        else:
            out.append([int(s), timing[0], timing[1], "poses"])
    return out


def trial_record(trained, tf, recording) -> dict:
    """The per-step truth and raw predictions of one test trial, its primitives and reaches."""
    from gaze_autonomy.features.dataset import windows
    from gaze_autonomy.recognition.inference import marginals, split_pairs
    from gaze_autonomy.recording.labels import step_labels

    cfg = trained.feature_config
    k = cfg.n_target_slots
    T = len(tf)
    verb_pred = np.full(T, NO_CLASS, np.int64)
    target_pred = np.full(T, NO_CLASS, np.int64)
    if tf.valid.any():
        ws = windows([tf], cfg, labelled_only=False)
        verb_p, target_p = marginals(trained.predict_windows(ws))
        verb_pred[ws.step_index] = verb_p.argmax(1)
        target_pred[ws.step_index] = target_p.argmax(1)
    verb_true, target_true = split_pairs(tf.label, k + 1)
    names = (*tf.objects, tf.support)
    code_of = {n: i for i, n in enumerate(names)}
    object_true = np.array([code_of.get(n, NO_CLASS) for n in tf.label_target], np.int64)
    labels = step_labels(recording, tf.t_s)
    verb_step = np.array([VERB_CODES.get(v, NO_CLASS) for v in labels.verb], np.int64)
    hand_step = np.array([HAND_CODES.get(h, NO_CLASS) for h in labels.hand], np.int64)
    starts, ends = runs(np.stack([verb_step, object_true, hand_step], 1))
    order = [
        np.array([code_of.get(n, NO_CLASS) for n in tf.order[:, j]], np.int64) for j in range(k)
    ]
    dt = 1.0 / recording.meta.gaze_rate_hz
    hand_names = np.array(["", *HAND_CODES])[hand_step + 1]
    return {
        "folder": Path(tf.folder).name,
        "subject": tf.subject,
        "activity": tf.activity,
        "trial": tf.trial,
        "t0_s": float(tf.t_s[0]) if T else 0.0,
        "dt_s": dt,
        "steps": T,
        "objects": list(names),
        "verb_true": encode(verb_true),
        "target_true": encode(target_true),
        "verb_step": encode(verb_step),
        "object_true": encode(object_true),
        "verb_pred": encode(verb_pred),
        "target_pred": encode(target_pred),
        "order": [encode(o) for o in order],
        "primitives": [
            [int(s), int(e), int(hand_step[s]), int(verb_step[s]), int(object_true[s])]
            for s, e in zip(starts, ends, strict=True)
        ],
        "reaches": _reach_timings(recording, hand_names, starts, verb_step, tf.t_s),
    }


def run_fold(
    spec: FoldSpec, data_dir: str, cache_dir: str | None, test_fingerprints: dict[str, str]
) -> dict:
    """Trains one fold's model and predicts its held-out subject's trials: the result dict.

    Everything a report needs is in the result; nothing is written here (the driver writes).
    """
    import torch

    from gaze_autonomy.evaluation.report import quick_fold_metrics
    from gaze_autonomy.features.dataset import load_trials, windows
    from gaze_autonomy.recognition.training import train
    from gaze_autonomy.recording.io import read_recording

    torch.set_num_threads(1)
    start = time.perf_counter()
    feature_config, train_config = spec.configs()
    trials = load_trials(
        Path(data_dir),
        [spec.train_activity],
        feature_config,
        cache_dir=Path(cache_dir) if cache_dir else None,
    )
    train_trials = [t for t in trials if t.subject != spec.test_subject]
    if not train_trials or len(train_trials) == len(trials):
        raise EvaluationError(
            f"fold {spec.test_subject} of {spec.train_activity}: needs trials of the held-out "
            f"subject and of others; subjects: {allowed({t.subject for t in trials})}"
        )
    train_windows = windows(train_trials, feature_config)
    t_train = time.perf_counter()
    trained = train(
        train_windows,
        feature_config,
        train_config,
        progress=False,
        activities=(spec.train_activity,),
    )
    train_s = time.perf_counter() - t_train
    tests = {}
    for activity in spec.test_activities:
        test_trials = load_trials(
            Path(data_dir),
            [activity],
            feature_config,
            subjects=[spec.test_subject],
            cache_dir=Path(cache_dir) if cache_dir else None,
        )
        records = [trial_record(trained, tf, read_recording(Path(tf.folder))) for tf in test_trials]
        tests[activity] = {
            "data_fingerprint": test_fingerprints[activity],
            "metrics": quick_fold_metrics(records, feature_config.target_names),
            "trials": records,
        }
    return {
        "schema": FOLD_SCHEMA,
        "package_version": __version__,
        "spec": asdict(spec),
        "feature_config": feature_config.to_json(),
        "train_config": asdict(train_config),
        "train": {
            "subjects": sorted({t.subject for t in train_trials}),
            "trials": len(train_trials),
            "windows": int(trained.n_windows),
            "train_s": train_s,
            "train_windows_per_s": trained.metrics.get("train_windows_per_s"),
            "metrics": {k: v for k, v in trained.metrics.items() if k.startswith("train_acc")},
        },
        "verb_classes": list(VERB_CODES),
        "target_classes": list(feature_config.target_names),
        "fold_s": time.perf_counter() - start,
        "tests": tests,
    }


def _worker_init() -> None:
    """Each worker: one torch thread (two single-threaded processes beat one with two)."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass


def _run_fold_job(args) -> dict:
    return run_fold(*args)


@dataclass
class FoldRun:
    """What :func:`run_folds` did: folds found done, folds run, and their result paths."""

    skipped: list[Path] = field(default_factory=list)
    ran: list[Path] = field(default_factory=list)


def run_folds(
    specs: list[FoldSpec],
    data_dir: Path,
    report_dir: Path,
    data: list[TrialInfo],
    processes: int = 2,
    ray_address: str | None = None,
    cache_dir: Path | None = None,
    progress: bool = True,
    on_result: Callable[[Path, dict], None] | None = None,
) -> FoldRun:
    """Runs the folds not yet done (in order), writing each result as it arrives."""
    from tqdm import tqdm

    done = FoldRun()
    todo = []
    for spec in specs:
        path = fold_path(report_dir, spec, data)
        old = read_fold(path)
        if fold_done(old, spec, data):
            done.skipped.append(path)
            continue
        if old is not None:  # a stored fold lacking a test activity: test on all again
            spec = replace(
                spec,
                test_activities=tuple(
                    dict.fromkeys(
                        (*old.get("spec", {}).get("test_activities", ()), *spec.test_activities)
                    )
                ),
            )
        fps = {a: test_fingerprint(data, a, spec.test_subject) for a in spec.test_activities}
        todo.append((spec, path, (spec, str(data_dir), str(cache_dir) if cache_dir else None, fps)))
    bar = tqdm(
        total=len(specs), initial=len(done.skipped), desc="folds", unit="fold", disable=not progress
    )

    def finish(path, result):
        write_text_atomic(path, json.dumps(result, separators=(",", ":")) + "\n")
        done.ran.append(path)
        bar.update(1)
        bar.set_postfix_str(
            f"{result['spec']['train_activity']} "
            f"{features_tag(result['spec']['features'])} "
            f"w{result['spec']['window_steps']} {result['spec']['test_subject']} "
            f"{result['fold_s']:.0f}s"
        )
        if on_result is not None:
            on_result(path, result)

    try:
        if not todo:
            return done
        if ray_address:
            _run_on_ray(todo, ray_address, finish)
        elif processes <= 1:
            for _, path, args in todo:
                finish(path, _run_fold_job(args))
        else:
            _run_in_processes(todo, processes, finish)
    finally:
        bar.close()
    return done


def _run_in_processes(todo, processes: int, finish) -> None:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=processes, mp_context=context, initializer=_worker_init
    ) as pool:
        futures = {pool.submit(_run_fold_job, args): path for _, path, args in todo}
        for future in as_completed(futures):
            finish(futures[future], future.result())


def _run_on_ray(todo, address: str, finish) -> None:
    try:
        import ray
    except ImportError:
        raise EvaluationError(
            "--ray needs the 'ray' package: pip install 'gaze_autonomy[cluster]'"
        ) from None
    started = False
    if not ray.is_initialized():
        ray.init(
            address=None if address == "local" else address,
            include_dashboard=False,
            log_to_driver=False,
        )
        started = True
    try:
        remote = ray.remote(num_cpus=1)(_ray_fold)
        pending = {remote.remote(args): path for _, path, args in todo}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                finish(pending.pop(ref), ray.get(ref))
    finally:
        if started:
            ray.shutdown()


def _ray_fold(args) -> dict:
    _worker_init()
    return run_fold(*args)


# ---------------------------------------------------------------------------------------------
# The whole evaluation


def evaluate(
    data_dir: Path,
    report_dir: Path,
    config: ProtocolConfig | None = None,
    processes: int = 2,
    ray_address: str | None = None,
    cache_dir: Path | None = None,
    run: bool = True,
    progress: bool = True,
    command: str = "",
    report_every_s: float = 300.0,
) -> dict:
    """Runs the folds still missing (``run``) and writes the report; returns the report dict.

    The report holds every finished fold of the whole protocol (every protocol, with these
    folds, activities, features and windows), not only of the protocols run: a sweep run
    alone into the results folder left Table 2 and Figure 8 with its two held-out subjects'
    folds of ten. While folds run, the report is rewritten when a fold finishes at least
    ``report_every_s`` after the last rewrite (drawing the figures takes seconds), and always
    at the end.
    """
    from gaze_autonomy.evaluation.report import build_report, write_report

    config = config or ProtocolConfig()
    data_dir, report_dir = Path(data_dir), Path(report_dir)
    data = scan_data(data_dir)
    if not data:
        raise EvaluationError(f"{data_dir}: no recording@1 folders")
    plan = [spec for _, spec in plan_folds(config, data, where=str(data_dir))]
    # The whole protocol's fold files (a fold's file depends on its training alone, so the
    # run's are among them), and the run's own.
    whole = [fold_path(report_dir, spec, data)
             for _, spec in plan_folds(replace(config, protocols=PROTOCOLS), data)]
    ran = {fold_path(report_dir, spec, data) for spec in plan}
    train, test = _resolved(config)

    last_written = [time.monotonic()]

    def rebuild_now_and_then(*_):
        if time.monotonic() - last_written[0] >= report_every_s:
            rebuild()

    def rebuild():
        last_written[0] = time.monotonic()
        paths = [p for p in whole if p.is_file()]
        report = build_report(
            report_dir,
            train,
            test,
            config.window_steps,
            config.windows,
            len(plan),
            command,
            str(data_dir),
            paths=paths,
            sweep_subjects=choose_subjects(
                sorted({t.subject for t in data if t.activity == train[0]}),
                config.sweep_folds or config.folds,
            ),
            done=sum(p in ran for p in paths),
        )
        write_report(report, report_dir)
        return report

    if run:
        run_folds(
            plan,
            data_dir,
            report_dir,
            data,
            processes,
            ray_address,
            cache_dir if cache_dir is not None else report_dir / ".cache",
            progress,
            on_result=rebuild_now_and_then,
        )
    return rebuild()
