"""A folder of recording@1 trials → per-trial features and labels → training windows.

``load_trials`` reads every trial of the asked activities (and subjects), computes its gaze
table (:func:`compute_gaze_table`), its hand objects (:mod:`hand_objects`), the per-step
channels and object slots (:mod:`windows`) and the paper's labels: the label rule of
:mod:`gaze_autonomy.recording.labels` gives each step a (verb, target); the target becomes its
class in that step's order (Object k, or the support surface); a step whose target is an
object ranked past ``n_target_slots`` (the paper's Object 4), that has no label, or whose
window is not valid carries class -1. ``windows`` lays the trials end to end and indexes the
windows; the (N, w, F) arrays are gathered batch by batch (:meth:`WindowSet.x`).

Per-trial results are cached (``cache_dir``) under a key of the recording's files, the
activity's objects, the feature and gaze configs and the package version; writes are atomic.
"""

import hashlib
import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaze_autonomy import __version__
from gaze_autonomy.activity_objects import ActivityObjects, activity_objects
from gaze_autonomy.errors import RecordingError, allowed
from gaze_autonomy.features.config import VERB_CLASSES, FeatureConfig
from gaze_autonomy.features.hand_objects import hand_objects, keep_dominant_hand
from gaze_autonomy.features.indexing import object_ranks, rolling_object_order, target_classes
from gaze_autonomy.features.windows import (
    gather_windows,
    slot_columns,
    step_channels,
    window_valid,
)
from gaze_autonomy.gaze.gaze_table import GazeConfig, GazeTable, compute_gaze_table
from gaze_autonomy.gaze.targets import targets_from_recording
from gaze_autonomy.io_atomic import write_bytes_atomic
from gaze_autonomy.recording.fingerprint import recording_fingerprint
from gaze_autonomy.recording.io import META_FILE, read_recording
from gaze_autonomy.recording.labels import step_labels
from gaze_autonomy.recording.types import Recording

CACHE_FORMAT = 1


@dataclass
class TrialFeatures:
    """One trial's per-step features and labels (T gaze samples)."""

    subject: str
    activity: str
    trial: int
    folder: str
    objects: tuple[str, ...]  # the activity's objects, channel columns 0..n-1
    support: str  # the support surface's name (channel column n)
    t_s: np.ndarray  # (T,)
    valid: np.ndarray  # (T,) bool: t_i has a whole window with enough valid samples
    sample_valid: np.ndarray  # (T,) bool: the gaze sample itself is valid
    channels: np.ndarray  # (T, n + 2, 5) float32 (windows module)
    slots: np.ndarray  # (T, S) int: channel column of each slot at t_i
    order: np.ndarray  # (T, S) str: object name of each slot at t_i ('' absent, support last)
    label: np.ndarray  # (T,) int pair class, -1 where none
    label_verb: np.ndarray  # (T,) str, '' where no hand acts
    label_target: np.ndarray  # (T,) str object or support name, '' where none
    hand_source: str  # 'labels', 'poses' or 'none'
    fingerprint: str

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def steps(self) -> np.ndarray:
        """(T, S, 5) each step's own channels in its own slot order (for looking at)."""
        return np.take_along_axis(self.channels, self.slots[:, :, None], axis=1)

    def target_name(self, step: np.ndarray, target_class: np.ndarray, n_target_slots: int):
        """Object names of target classes at steps: Object k → ``order``, support → its name."""
        step = np.asarray(step)
        target_class = np.asarray(target_class)
        support = target_class == n_target_slots
        k = np.clip(target_class, 0, self.order.shape[1] - 1)
        names = self.order[step, k]
        return np.where(support, self.support, np.where(target_class < 0, "", names))


def _activity_columns(table: GazeTable, objects: tuple[str, ...], support: str, where: str):
    missing = [n for n in (*objects, support) if n not in table.column_names]
    if missing:
        raise RecordingError(
            f"{where}: the recording has no object {allowed(missing)} of its activity; "
            f"its objects: {allowed(table.column_names)}"
        )
    return np.array([table.column_names.index(n) for n in (*objects, support)])


def trial_features(
    recording: Recording,
    activity: ActivityObjects,
    config: FeatureConfig | None = None,
    gaze_config: GazeConfig | None = None,
    folder: Path | None = None,
    fingerprint: str = "",
) -> TrialFeatures:
    """Features and labels of one recording of ``activity`` (module docstring)."""
    config = config or FeatureConfig()
    gaze_config = config.gaze_config(gaze_config)
    where = str(folder) if folder else f"recording {recording.meta.subject}"
    targets = targets_from_recording(recording, folder)
    table = compute_gaze_table(recording, gaze_config, base_dir=folder, targets=targets)
    objects = activity.objects
    support = recording.meta.support_surface.name
    n = len(objects)
    cols = _activity_columns(table, objects, support, where)
    # Gaze-table column → activity code (0..n-1 objects, n the support), -1 for the rest.
    to_code = np.full(len(table.column_names) + 1, -1)
    to_code[cols] = np.arange(n + 1)
    go_code = to_code[table.gaze_object]  # index -1 (none) reads the last entry: -1
    goa = table.goa_rad[:, cols]
    goas = table.goas_rad_s[:, cols]
    meshes = [targets.meshes[targets.names.index(name)] for name in objects]
    hands, hand_source = hand_objects(recording, table.t_s, objects, meshes)
    if config.hands == "dominant":
        hands = keep_dominant_hand(hands, recording.meta.dominant_hand)
    channels = step_channels(go_code, goa, goas, hands)
    order = rolling_object_order(go_code, goa[:, :n], config.window_steps)
    slots = slot_columns(order, config.n_feature_objects)
    names = np.array([*objects, support, ""], dtype=object)
    valid = window_valid(table.valid, config)
    labels = step_labels(recording, table.t_s)
    label = pair_labels(labels.verb, labels.target, order, objects, support, config)
    return TrialFeatures(
        subject=recording.meta.subject,
        activity=recording.meta.activity,
        trial=recording.meta.trial,
        folder=str(folder or ""),
        objects=tuple(objects),
        support=support,
        t_s=table.t_s,
        valid=valid,
        sample_valid=table.valid,
        channels=channels,
        slots=slots,
        order=names[slots].astype(str),
        label=np.where(valid, label, -1),
        label_verb=labels.verb.astype(str),
        label_target=labels.target.astype(str),
        hand_source=hand_source,
        fingerprint=fingerprint,
    )


def pair_labels(
    verb: np.ndarray,
    target: np.ndarray,
    order: np.ndarray,
    objects: tuple[str, ...],
    support: str,
    config: FeatureConfig,
) -> np.ndarray:
    """(T,) pair classes verb × target slot of per-step label strings; -1 where none.

    ``order`` (T, n) is each step's object order; the target's slot is its rank there.
    """
    n = len(objects)
    code_of = {name: j for j, name in enumerate(objects)} | {support: n}
    target_code = np.array([code_of.get(t, -1) for t in target], dtype=np.int64)
    rank = target_classes(target_code, object_ranks(order), support_code=n)
    k = config.n_target_slots
    target_class = np.where(rank == n, k, np.where((rank >= 0) & (rank < k), rank, -1))
    verb_of = {v: i for i, v in enumerate(VERB_CLASSES)}
    verb_class = np.array([verb_of.get(v, -1) for v in verb], dtype=np.int64)
    ok = (verb_class >= 0) & (target_class >= 0)
    return np.where(ok, verb_class * (k + 1) + target_class, -1)


def _cache_key(fingerprint: str, activity: ActivityObjects, config, gaze_config) -> str:
    blob = json.dumps(
        [CACHE_FORMAT, __version__, fingerprint, activity.name, list(activity.objects),
         config.to_json(), repr(gaze_config)],
        sort_keys=True,
    )
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


_ARRAYS = ("t_s", "valid", "sample_valid", "channels", "slots", "order", "label",
           "label_verb", "label_target")
_SCALARS = ("subject", "activity", "trial", "folder", "support", "hand_source", "fingerprint")


def _save(path: Path, tf: TrialFeatures) -> None:
    buf = io.BytesIO()
    meta = {k: getattr(tf, k) for k in _SCALARS} | {"objects": list(tf.objects)}
    arrays = {k: getattr(tf, k) for k in _ARRAYS}
    for k in ("order", "label_verb", "label_target"):
        arrays[k] = arrays[k].astype("U")
    np.savez(buf, meta=np.array(json.dumps(meta)), **arrays)
    write_bytes_atomic(path, buf.getvalue())


def _load(path: Path) -> TrialFeatures | None:
    try:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            arrays = {k: z[k] for k in _ARRAYS}
    except (OSError, ValueError, KeyError):
        return None  # an unreadable cache entry is recomputed
    return TrialFeatures(objects=tuple(meta.pop("objects")), **meta, **arrays)


def trial_folders(data_dir: Path) -> list[Path]:
    """The recording@1 folders directly under ``data_dir`` (or ``data_dir`` itself), sorted."""
    data_dir = Path(data_dir)
    if (data_dir / META_FILE).is_file():
        return [data_dir]
    if not data_dir.is_dir():
        raise RecordingError(f"{data_dir}: not a folder; must be a folder of recording@1 trials")
    return sorted(p for p in data_dir.iterdir() if (p / META_FILE).is_file())


def _meta_of(folder: Path) -> dict:
    return json.loads((folder / META_FILE).read_text(encoding="utf-8"))


def load_trials(
    data_dir: Path,
    activities: str | list[str],
    feature_config: FeatureConfig | None = None,
    subjects: list[str] | None = None,
    gaze_config: GazeConfig | None = None,
    cache_dir: Path | None = None,
    progress: bool = False,
) -> list[TrialFeatures]:
    """Features of every trial under ``data_dir`` whose activity (and subject) is asked.

    ``activities``: names of shipped activities or paths to activity YAML files, as a list or
    comma-separated; a trial belongs to an activity when its meta's ``activity`` is that
    activity's ``name``. ``subjects``: meta subject ids (None: all). Sorted by subject,
    activity, trial. Raises RecordingError when nothing matches.
    """
    from tqdm import tqdm

    feature_config = feature_config or FeatureConfig()
    gaze_config = feature_config.gaze_config(gaze_config)
    specs = activities.split(",") if isinstance(activities, str) else list(activities)
    by_name = {a.name: a for a in (activity_objects(s) for s in specs)}
    folders = trial_folders(data_dir)
    chosen = []
    for folder in folders:
        meta = _meta_of(folder)
        wanted = subjects is None or meta.get("subject") in subjects
        if meta.get("activity") in by_name and wanted:
            chosen.append((folder, by_name[meta["activity"]]))
    if not chosen:
        raise RecordingError(
            f"{data_dir}: no trial of activity {allowed(by_name)}"
            + (f" and subject {allowed(subjects)}" if subjects is not None else "")
            + f" among {len(folders)} recording folders; it must hold at least one"
        )
    out = []
    for folder, activity in tqdm(chosen, desc="features", unit="trial", disable=not progress):
        fingerprint = recording_fingerprint(folder)
        cached = None
        if cache_dir is not None:
            key = _cache_key(fingerprint, activity, feature_config, gaze_config)
            cache_path = Path(cache_dir) / f"{folder.name}-{key}.npz"
            cached = _load(cache_path) if cache_path.is_file() else None
        if cached is None:
            cached = trial_features(
                read_recording(folder), activity, feature_config, gaze_config, folder, fingerprint
            )
            if cache_dir is not None:
                _save(cache_path, cached)
        out.append(cached)
    return sorted(out, key=lambda t: (t.subject, t.activity, t.trial))


def data_fingerprint(trials: list[TrialFeatures]) -> str:
    """sha256 over the trials' recording fingerprints (order-independent), hex."""
    return hashlib.sha256("".join(sorted(t.fingerprint for t in trials)).encode()).hexdigest()


@dataclass
class WindowSet:
    """Windows of several trials laid end to end; the (N, w, F) arrays gathered on demand."""

    config: FeatureConfig
    channels: np.ndarray  # (ΣT, n + 2, 5) float32
    slots: np.ndarray  # (ΣT, S)
    ends: np.ndarray  # (N,) global index of each window's step t_i
    y: np.ndarray  # (N,) pair class, -1 where none
    trial_index: np.ndarray  # (N,) index into the trials list
    step_index: np.ndarray  # (N,) t_i within its trial
    fingerprint: str = ""
    _x: np.ndarray | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.ends)

    @property
    def n_features(self) -> int:
        return self.config.n_features

    def x(self, index: np.ndarray | slice | None = None) -> np.ndarray:
        """(len(index), w, F) float32 windows of the given window indices (all: None)."""
        ends = self.ends if index is None else self.ends[index]
        return gather_windows(self.channels, self.slots, ends, self.config)

    @property
    def X(self) -> np.ndarray:
        """(N, w, F) float32, all windows at once (N · w · F · 4 bytes: mind large sets)."""
        if self._x is None:
            self._x = self.x()
        return self._x

    def subset(self, mask: np.ndarray) -> "WindowSet":
        """The windows where ``mask`` (N,) holds, sharing the per-step arrays."""
        return WindowSet(
            self.config, self.channels, self.slots, self.ends[mask], self.y[mask],
            self.trial_index[mask], self.step_index[mask], self.fingerprint,
        )


def windows(
    trials: list[TrialFeatures],
    feature_config: FeatureConfig | None = None,
    labelled_only: bool = True,
) -> WindowSet:
    """The windows of ``trials``: every labelled valid step (or, ``labelled_only`` False,
    every valid step, y -1 where unlabelled)."""
    feature_config = feature_config or FeatureConfig()
    if not trials:
        raise RecordingError("no trials to make windows of")
    # Activities with different object counts share one layout: N objects, support, absent.
    n_max = max(len(t.objects) for t in trials)
    offsets = np.cumsum([0] + [len(t) for t in trials])
    laid = [_common_layout(t.channels, t.slots, len(t.objects), n_max) for t in trials]
    keep = [(t.label >= 0) if labelled_only else t.valid for t in trials]
    step_index = np.concatenate([np.flatnonzero(k) for k in keep])
    trial_index = np.concatenate([np.full(int(k.sum()), i) for i, k in enumerate(keep)])
    return WindowSet(
        config=feature_config,
        channels=np.concatenate([c for c, _ in laid]),
        slots=np.concatenate([s for _, s in laid]),
        ends=offsets[trial_index] + step_index,
        y=np.concatenate([t.label[k] for t, k in zip(trials, keep, strict=True)]),
        trial_index=trial_index,
        step_index=step_index,
        fingerprint=data_fingerprint(trials),
    )


def _common_layout(channels: np.ndarray, slots: np.ndarray, n: int, n_max: int):
    """Channels (T, n + 2, 5) and slots of an n-object trial in the n_max-object layout."""
    if n == n_max:
        return channels, slots
    T = len(channels)
    out = np.empty((T, n_max + 2, channels.shape[2]), dtype=channels.dtype)
    out[:, :n] = channels[:, :n]
    out[:, n:n_max] = channels[:, n + 1 : n + 2]  # unused object columns read as absent
    out[:, n_max:] = channels[:, n:]
    return out, np.where(slots >= n, slots + (n_max - n), slots)
