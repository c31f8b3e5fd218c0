"""The synthetic corpus: one simulated trial → a recording@1 folder (plus its truth).

A trial's whole behaviour is planned first (:class:`TrialPlan`): the workspace reset, the
hands' primitives, the fixations, the head, the eye and tracker noise. The plan is then
sampled: vectorised over whole-trial time arrays for the corpus (``trial_recording``), or one
instant at a time for the closed loop (``TrialPlan.sample``: the simulated operator's gaze
pixel and head pose, optionally against the objects' actual poses).

What the recording holds is what a lab would have: scene-camera pixels (the tracker's view
of the true gaze, see ``tracker.py``), head, hand and object poses at 100 Hz, gaze at 60 Hz,
and annotation segments. The true rays go to a ``truth/`` side folder that recording readers
ignore (``read_truth`` reads it back for tests and corpus statistics).

Seeds: a trial's randomness comes from ``SeedSequence((seed, TRIAL_STREAM, subject index,
crc32(activity name), trial))``, split into independent streams per model, so a trial is the
same bytes whichever subset of the corpus is generated, and in whichever process.
"""

import csv
import functools
import io
import json
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.human.activity import Activity, load_activity, scenario_file
from gaze_autonomy.human.gaze_model import (
    EyeEvents,
    FixationPlan,
    fixation_points,
    make_eye_events,
    plan_fixations,
    time_saccades,
)
from gaze_autonomy.human.hands import HandPlan, plan_hands
from gaze_autonomy.human.head import HeadPlan, plan_head
from gaze_autonomy.human.motion import min_jerk
from gaze_autonomy.human.subjects import SubjectParams, make_subject
from gaze_autonomy.human.tracker import (
    CAMERA,
    EYE_H_M,
    GAZE_RATE_HZ,
    HEAD_T_CAMERA,
    TrackerErrors,
    make_tracker_errors,
    tracker_report,
)
from gaze_autonomy.human.workspace import Workspace, make_workspace
from gaze_autonomy.recording.types import (
    BodyTrajectory,
    CameraIntrinsics,
    GazeSamples,
    Meta,
    ObjectEntry,
    PoseXyzQuat,
    Recording,
    SupportSurface,
)
from gaze_autonomy.transforms import cross, quat_rotate

POSE_RATE_HZ = 100.0
TRIAL_STREAM = 2
TRUTH_DIR = "truth"
TRUTH_GAZE_FILE = "gaze_truth.csv"
TRUTH_FIXATIONS_FILE = "fixations.csv"
# The subject's true parameters (calibration bias, gaze lead, precision, blink rate...): a lab
# never has them, so they are truth, not meta.
TRUTH_SUBJECT_FILE = "subject.json"
GENERATOR_NAME = "gaze_autonomy.human"
# 2: the subject's parameters moved from meta.json's extra.generator to truth/subject.json.
GENERATOR_VERSION = 2


def trial_seed_sequence(
    seed: int, subject_index: int, activity: str, trial: int
) -> np.random.SeedSequence:
    """The seed sequence of one trial, from (corpus seed, subject, activity, trial) alone."""
    return np.random.SeedSequence(
        (seed, TRIAL_STREAM, subject_index, zlib.crc32(activity.encode("utf-8")), trial)
    )


@dataclass
class GazeTruth:
    """The simulated true gaze at N times (world frame) and what the eyes were doing.

    ``eye_W`` the tracked eye, ``dir_W`` the unit gaze direction, ``por_W`` the point of
    regard (on the fixated body, drift included), ``fixation`` the index into the trial's
    FixationPlan (the one being left during a saccade), ``saccade`` whether in flight.
    """

    t_s: np.ndarray
    eye_W: np.ndarray
    dir_W: np.ndarray
    por_W: np.ndarray
    fixation: np.ndarray
    saccade: np.ndarray
    p_WH: np.ndarray
    q_WH: np.ndarray


@dataclass
class OperatorSample:
    """What the tracker and the head-pose tracker report at N times."""

    t_s: np.ndarray
    uv_px: np.ndarray  # (N, 2), NaN when the tracker reports nothing
    confidence: np.ndarray  # (N,)
    p_WH: np.ndarray  # (N, 3) head position
    q_WH: np.ndarray  # (N, 4) head orientation


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def _slerp_dirs(a: np.ndarray, b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Unit vectors along the great circle from a to b (N, 3) at fractions s (N,)."""
    dot = np.clip(np.sum(a * b, axis=1), -1.0, 1.0)
    theta = np.arccos(dot)
    small = theta < 1e-6
    sin = np.where(small, 1.0, np.sin(theta))
    wa = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / sin)
    wb = np.where(small, s, np.sin(s * theta) / sin)
    return _unit(wa[:, None] * a + wb[:, None] * b)


def _turn(d: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """Directions d (N, 3) turned by two small angles (N, 2) about axes across them."""
    e1 = cross(d, np.array([0.0, 0.0, 1.0]))
    e1 = _unit(np.where(np.linalg.norm(e1, axis=1, keepdims=True) < 1e-9, [1.0, 0.0, 0.0], e1))
    e2 = cross(e1, d)
    return _unit(d + angles_rad[:, :1] * e1 + angles_rad[:, 1:] * e2)


@dataclass
class TrialPlan:
    """One simulated trial, planned; sample it offline (arrays) or online (one instant)."""

    subject: SubjectParams
    subject_index: int
    activity: Activity
    trial: int
    seed: int
    workspace: Workspace
    hands: HandPlan
    fixations: FixationPlan
    saccade_amplitude_deg: np.ndarray
    head: HeadPlan
    eye: EyeEvents
    tracker: TrackerErrors
    camera: CameraIntrinsics = CAMERA
    head_T_camera: PoseXyzQuat = HEAD_T_CAMERA

    @property
    def t_end_s(self) -> float:
        return self.hands.t_end_s

    def gaze_times(self) -> np.ndarray:
        """The tracker's sample times (s), 60 Hz from 0."""
        return self.eye.t_s

    def pose_times(self) -> np.ndarray:
        """The motion-capture sample times (s), 100 Hz from 0."""
        return np.arange(int(np.floor(self.t_end_s * POSE_RATE_HZ)) + 1) / POSE_RATE_HZ

    def _grid_index(self, t_s: np.ndarray) -> np.ndarray:
        n = len(self.eye.t_s)
        return np.clip(np.rint(t_s * GAZE_RATE_HZ).astype(int), 0, n - 1)

    def true_gaze(self, t_s, object_poses: dict | None = None) -> GazeTruth:
        """The true gaze at times ``t_s``; ``object_poses`` overrides planned object poses."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        fix = self.fixations
        K = len(fix)
        f = np.clip(np.searchsorted(fix.t_on_s, t, side="right") - 1, 0, K - 1)
        nxt = np.minimum(f + 1, K - 1)
        sacc = (t >= fix.t_off_s[f]) & (f < K - 1)
        span = np.where(sacc, fix.t_on_s[nxt] - fix.t_off_s[f], 1.0)
        s = np.where(sacc, min_jerk((t - fix.t_off_s[f]) / span), 0.0)
        p_WH, q_WH = self.head.pose(t)
        eye = p_WH + quat_rotate(q_WH, np.broadcast_to(EYE_H_M, (len(t), 3)))
        v0 = fixation_points(self.hands, fix, t, f, object_poses) - eye
        v1 = fixation_points(self.hands, fix, t, nxt, object_poses) - eye
        r0, r1 = np.linalg.norm(v0, axis=1), np.linalg.norm(v1, axis=1)
        d = _slerp_dirs(v0 / r0[:, None], v1 / r1[:, None], s)
        offset = np.deg2rad(self.eye.fixational_deg[self._grid_index(t)]) * (1.0 - s)[:, None]
        d = _turn(d, offset)
        por = eye + (r0 + (r1 - r0) * s)[:, None] * d
        return GazeTruth(t, eye, d, por, f, sacc, p_WH, q_WH)

    def sample(self, t_s, object_poses: dict | None = None) -> OperatorSample:
        """The tracker's report (pixels, confidence) and the head pose at times ``t_s``."""
        truth = self.true_gaze(t_s, object_poses)
        k = self._grid_index(truth.t_s)
        uv, conf = tracker_report(
            truth.eye_W,
            truth.dir_W,
            truth.p_WH,
            truth.q_WH,
            self.tracker.error_deg[k],
            self.tracker.valid[k],
            self.tracker.confidence[k],
            self.subject.calibration_depth_m,
            self.camera,
            self.head_T_camera,
        )
        return OperatorSample(truth.t_s, uv, conf, truth.p_WH, truth.q_WH)

    def ideal_pixels(self, truth: GazeTruth) -> np.ndarray:
        """Pixels of the true points of regard (no tracker error, no parallax; NaN behind)."""
        from gaze_autonomy.gaze.camera import project_points, world_points_to_camera

        return project_points(
            world_points_to_camera(truth.por_W, truth.p_WH, truth.q_WH, self.head_T_camera),
            self.camera,
        )


@functools.cache
def _activity(name_or_path: str) -> Activity:
    return load_activity(name_or_path)


def plan_trial(
    activity: str | Activity, subject_index: int, trial: int, seed: int = 0
) -> TrialPlan:
    """Plans trial ``trial`` (1-based) of subject ``subject_index`` (0-based) doing ``activity``."""
    act = _activity(activity) if isinstance(activity, str) else activity
    subject = make_subject(seed, subject_index)
    streams = [
        np.random.default_rng(s)
        for s in trial_seed_sequence(seed, subject_index, act.name, trial).spawn(6)
    ]
    ws = make_workspace(act, streams[0])
    hands = plan_hands(act, ws, subject, streams[1])
    fix = plan_fixations(hands, subject, streams[2])
    eye0 = ws.X_WH0[0] + quat_rotate(ws.X_WH0[1], EYE_H_M)
    amp = time_saccades(hands, fix, eye0)
    k = np.arange(len(fix))
    targets = fixation_points(hands, fix, fix.t_on_s, k)
    onsets = np.concatenate([[0.0], fix.t_off_s[:-1]])
    head = plan_head(ws.X_WH0, EYE_H_M, targets, onsets, subject, streams[3])
    t_gaze = np.arange(int(np.floor(hands.t_end_s * GAZE_RATE_HZ)) + 1) / GAZE_RATE_HZ
    eye = make_eye_events(t_gaze, fix, amp, subject, streams[4])
    tracker = make_tracker_errors(eye, subject, streams[5])
    return TrialPlan(
        subject, subject_index, act, trial, seed, ws, hands, fix, amp, head, eye, tracker
    )


def trial_name(plan: TrialPlan) -> str:
    """The folder name of a trial: ``s01_powdered_drink_t1``."""
    return f"{plan.subject.subject}_{plan.activity.name}_t{plan.trial}"


def trial_recording(plan: TrialPlan) -> Recording:
    """The recording@1 a lab would have of this trial."""
    from gaze_autonomy.scene.catalogue import (
        SUPPORT_SURFACE_NAME,
        center_of_mass_m,
        object_mesh_uri,
    )

    ws = plan.workspace
    t_gaze = plan.gaze_times()
    out = plan.sample(t_gaze)
    t_pose = plan.pose_times()
    poses = {}
    p, q = plan.head.pose(t_pose)
    poses["head"] = BodyTrajectory(t_pose, p, q)
    for hand in ("left", "right"):
        p, q = plan.hands.body_pose(hand, t_pose)
        poses[f"{hand}_hand"] = BodyTrajectory(t_pose, p, q)
    for name in ws.objects:
        p, q = plan.hands.body_pose(name, t_pose)
        poses[name] = BodyTrajectory(t_pose, p, q)
    meta = Meta(
        subject=plan.subject.subject,
        activity=plan.activity.name,
        trial=plan.trial,
        dominant_hand=plan.subject.dominant_hand,
        gaze_rate_hz=GAZE_RATE_HZ,
        pose_rate_hz=POSE_RATE_HZ,
        camera=plan.camera,
        head_T_camera=plan.head_T_camera,
        objects=[
            ObjectEntry(n, object_mesh_uri(n), tuple(float(v) for v in center_of_mass_m(n)))
            for n in ws.objects
        ],
        support_surface=SupportSurface(name=SUPPORT_SURFACE_NAME, height=ws.table_z_m),
        extra={
            "generator": {
                "name": GENERATOR_NAME,
                "version": GENERATOR_VERSION,
                "seed": plan.seed,
                "scenario": ws.scenario_name,
                "roles": plan.hands.roles,
            }
        },
    )
    return Recording(
        meta=meta,
        gaze=GazeSamples(t_gaze, out.uv_px, out.confidence),
        poses=poses,
        labels=plan.hands.labels(),
    )


def _csv(header: list[str], columns: list) -> bytes:
    buf = io.StringIO(newline="")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(zip(*columns, strict=True))
    return buf.getvalue().encode("utf-8")


def _fmt(values, digits: int = 6) -> list[str]:
    return ["" if v != v else f"{v:.{digits}f}" for v in np.asarray(values, dtype=float).tolist()]


def truth_files(plan: TrialPlan) -> dict[str, bytes]:
    """The truth side files (relative path -> bytes): per-sample true gaze, fixation plan,
    blink and dropout events, the subject's true parameters."""
    t = plan.gaze_times()
    truth = plan.true_gaze(t)
    uv = plan.ideal_pixels(truth)
    fix = plan.fixations
    event = np.where(truth.saccade, "saccade", "fixation").astype(object)
    lost = plan.tracker.event != ""
    event[lost] = plan.tracker.event[lost]
    cols = [_fmt(t, 4)]
    for arr in (truth.eye_W, truth.dir_W, truth.por_W):
        cols += [_fmt(arr[:, i], 6) for i in range(3)]
    cols += [
        _fmt(uv[:, 0], 3),
        _fmt(uv[:, 1], 3),
        list(fix.body[truth.fixation]),
        list(fix.kind[truth.fixation]),
        truth.fixation.tolist(),
        list(event),
    ]
    gaze = _csv(
        [
            "t",
            "eye_x",
            "eye_y",
            "eye_z",
            "dir_x",
            "dir_y",
            "dir_z",
            "por_x",
            "por_y",
            "por_z",
            "u_ideal",
            "v_ideal",
            "body",
            "kind",
            "fixation",
            "event",
        ],
        cols,
    )
    fixations = _csv(
        ["t_on", "t_off", "body", "kind", "primitive", "amplitude_deg", "p_x", "p_y", "p_z"],
        [
            _fmt(fix.t_on_s, 4),
            _fmt(fix.t_off_s, 4),
            list(fix.body),
            list(fix.kind),
            fix.primitive.tolist(),
            _fmt(plan.saccade_amplitude_deg, 3),
        ]
        + [_fmt(fix.p_local[:, i], 5) for i in range(3)],
    )
    blinks = json.dumps(
        {
            "blinks_s": plan.eye.blinks_s.round(4).tolist(),
            "dropouts_s": plan.tracker.dropouts_s.round(4).tolist(),
            "microsaccades": plan.eye.microsaccades,
        },
        sort_keys=True,
    )
    return {
        f"{TRUTH_DIR}/{TRUTH_GAZE_FILE}": gaze,
        f"{TRUTH_DIR}/{TRUTH_FIXATIONS_FILE}": fixations,
        f"{TRUTH_DIR}/events.json": (blinks + "\n").encode("utf-8"),
        f"{TRUTH_DIR}/{TRUTH_SUBJECT_FILE}": (
            json.dumps(plan.subject.to_json(), indent=2, sort_keys=True) + "\n"
        ).encode("utf-8"),
    }


def write_trial(plan: TrialPlan, folder: Path, truth: bool = True) -> Path:
    """Writes the trial's recording@1 folder (and its ``truth/``) atomically."""
    from gaze_autonomy.io_atomic import atomic_directory
    from gaze_autonomy.recording.io import recording_files

    folder = Path(folder)
    files = recording_files(trial_recording(plan), folder)
    if truth:
        files.update(truth_files(plan))
    with atomic_directory(folder) as tmp:
        if truth:
            (tmp / TRUTH_DIR).mkdir()
        for name, data in files.items():
            (tmp / name).write_bytes(data)
    return folder


@dataclass
class TruthTable:
    """``truth/gaze_truth.csv`` read back: columns as arrays."""

    columns: dict[str, np.ndarray]

    def __getitem__(self, key: str) -> np.ndarray:
        return self.columns[key]


def read_truth(folder: Path, which: str = TRUTH_GAZE_FILE) -> TruthTable:
    """Reads a truth side file of a generated recording (numbers as floats, NaN if empty)."""
    text = (Path(folder) / TRUTH_DIR / which).read_text(encoding="utf-8")
    rows = list(csv.reader(io.StringIO(text)))
    header, body = rows[0], rows[1:]
    cols = {}
    for j, name in enumerate(header):
        values = [r[j] for r in body]
        try:
            cols[name] = np.array([float(v) if v else np.nan for v in values])
        except ValueError:
            cols[name] = np.array(values, dtype=object)
    return TruthTable(cols)


def resolve_activities(spec: str | list[str]) -> list[str]:
    """Activity names from "all", a comma-separated string, or a list."""
    from gaze_autonomy.errors import ActivityError, allowed

    names = spec.split(",") if isinstance(spec, str) else list(spec)
    if names == ["all"]:
        return activity_names()
    known = activity_names()
    for n in names:
        if n not in known and not Path(n).is_file():
            raise ActivityError(f"activity '{n}' is not shipped; shipped: {allowed(known)}, or all")
    return names


def _job(args) -> str:
    activity, subject_index, trial, seed, out_dir, truth = args
    plan = plan_trial(activity, subject_index, trial, seed)
    return str(write_trial(plan, Path(out_dir) / trial_name(plan), truth=truth))


def generate_corpus(
    out_dir: Path,
    subjects: int = 10,
    trials: int = 4,
    activities: str | list[str] = "all",
    seed: int = 0,
    truth: bool = True,
    processes: int | None = None,
    progress: bool = True,
) -> list[Path]:
    """Writes subjects × activities × trials recording@1 folders under ``out_dir``.

    Trials are independent (their own seeds), so ``processes`` > 1 writes the same bytes.
    """
    import multiprocessing
    import os

    from tqdm import tqdm

    from gaze_autonomy.errors import ConfigError
    from gaze_autonomy.scene.scenario import load_scenario

    if not 1 <= subjects <= 10:
        raise ConfigError(f"--subjects is {subjects}; allowed: 1..10 (the paper's ten subjects)")
    if trials < 1:
        raise ConfigError(f"--trials is {trials}; allowed: 1 or more")
    if processes is not None and processes < 1:
        raise ConfigError(
            f"--processes is {processes}; allowed: 1 or more (leave it out for one per core)"
        )
    if seed < 0:
        raise ConfigError(f"--seed is {seed}; allowed: 0 or more")
    names = resolve_activities(activities)
    for name in names:  # a bad activity or scenario file fails here, before any trial
        load_scenario(scenario_file(load_activity(name)))
    jobs = [
        (a, s, k, seed, str(out_dir), truth)
        for s in range(subjects)
        for a in names
        for k in range(1, trials + 1)
    ]
    processes = processes or min(len(jobs), os.cpu_count() or 1)
    paths = []
    # The bar is closed (its line ended) even when a trial fails, so an error gets its own line.
    with tqdm(total=len(jobs), desc="generate", unit="trial", disable=not progress) as bar:
        if processes > 1:
            with multiprocessing.get_context("fork").Pool(processes) as pool:
                for path in pool.imap_unordered(_job, jobs):
                    paths.append(Path(path))
                    bar.update()
        else:
            for job in jobs:
                paths.append(Path(_job(job)))
                bar.update()
    return sorted(paths)
