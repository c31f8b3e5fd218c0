"""Real eye-tracker recordings in one common form, for the eye-movement statistics.

Each loader returns a :class:`GazeStream`: times (s from the first sample), unit gaze rays in
the tracker's frame, a validity flag per sample, and the vendor's own events where the file
has them (to check our detector against). Sources and their conversions:

- Pupil Cloud export (Pupil Invisible/Neon ``gaze.csv``): read by the recording importer
  (:func:`~gaze_autonomy.recording.importers.pupil_cloud.import_pupil_cloud`, blinks and
  unworn samples invalid); scene-camera pixels -> rays through its intrinsics
  (``scene_camera.json`` or the importer's Pupil Invisible defaults). The vendor's
  ``azimuth``/``elevation`` columns are kept as a cross-check of that conversion; its
  fixation ids and ``blinks.csv`` are the vendor events.
- Tobii Pro Glasses 3 ``gazedata.gz``: read by the recording importer (``gaze2d`` -> pixels
  of the default 1920x1080 scene camera from Tobii's 95x63 deg field of view, no distortion)
  -> rays. No vendor events in the file.
- Pupil Neon native recording: ``gaze ps1.raw`` (float32 x, y scene px) with ``gaze ps1.time``
  (int64 ns), ``worn ps1.raw`` (uint8), ``blinks ps1.raw`` and ``fixations ps1.raw`` (layouts
  from the recording's ``*.dtype`` files: fixations have event_type 1, saccades 0), and the
  scene intrinsics from ``calibration.bin`` (pupil-labs/pl-neon-recording's layout: version
  u1, serial 6 bytes, scene camera matrix 3x3 f8, 8 distortion f8, little-endian). No
  importer reads this format, so it is parsed here. Neon estimates gaze with the eyes shut,
  so samples inside the vendor's blinks, or not worn, are invalid.
- EyeLink ASC (screen-based, head on a chin rest): samples in screen pixels, converted to
  degrees with the tracker's own resolution (``RES`` px/deg on each trial's ``END`` line);
  files without it fall back to the screen geometry (``DISPLAY_COORDS``/``GAZE_COORDS`` width,
  a 40 cm wide screen at 57 cm, where 1 cm is ~1 deg). Degrees become rays by azimuth and
  elevation. ``EFIX``/``ESACC``/``EBLINK`` are the vendor events. Trials are separated by
  time gaps, which the detector treats as segment breaks.

Head-mounted streams are in the scene-camera (head) frame, as a lab would analyse them.
"""

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import RecordingError
from gaze_autonomy.evaluation.eye_movements import (
    FIXATION,
    INVALID,
    SACCADE,
    UNCLASSIFIED,
    rays_from_angles_deg,
)
from gaze_autonomy.gaze.camera import pixels_to_rays
from gaze_autonomy.recording.types import CameraIntrinsics, Recording

NEON_SCENE_SIZE_PX = (1600, 1200)
# Event bounds within a microsecond of a sample time count as that sample's (float ms -> s).
_SAMPLE_TIME_EPS_S = 1e-6
NEON_CALIBRATION_DTYPE = np.dtype(
    [
        ("version", "u1"),
        ("serial", "S6"),
        ("scene_camera_matrix", "<f8", (3, 3)),
        ("scene_distortion_coefficients", "<f8", (8,)),
    ]
)
NEON_BLINK_DTYPE = np.dtype(
    [("event_type", "<i4"), ("start_timestamp_ns", "<i8"), ("end_timestamp_ns", "<i8")]
)
NEON_FIXATION_DTYPE = np.dtype(
    [("event_type", "<i4"), ("start_timestamp_ns", "<i8"), ("end_timestamp_ns", "<i8")]
    + [
        (name, "<f4")
        for name in (
            "start_gaze_x",
            "start_gaze_y",
            "end_gaze_x",
            "end_gaze_y",
            "mean_gaze_x",
            "mean_gaze_y",
            "amplitude_pixels",
            "amplitude_angle_deg",
            "mean_velocity",
            "max_velocity",
        )
    ]
)
NEON_FIXATION, NEON_SACCADE = 1, 0
EYELINK_DEFAULT_DISTANCE_CM = 57.0
EYELINK_DEFAULT_SCREEN_WIDTH_CM = 40.0
EYELINK_EYES = ("left", "right")


def _no_intervals() -> np.ndarray:
    return np.zeros((0, 2))


@dataclass
class VendorEvents:
    """The tracker software's own events as [start, end) intervals in the stream's seconds."""

    source: str
    fixations_s: np.ndarray = field(default_factory=_no_intervals)  # (K, 2)
    saccades_s: np.ndarray = field(default_factory=_no_intervals)  # (K, 2)
    saccade_amplitude_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,)
    blinks_s: np.ndarray = field(default_factory=_no_intervals)  # (K, 2)


@dataclass
class GazeStream:
    """One real recording's gaze in the detector's form, with where each number came from."""

    name: str  # short key, e.g. "pupil_cloud_export"
    tracker: str  # device and export, for the table
    t_s: np.ndarray  # (N,) from the first sample
    ray_C: np.ndarray  # (N, 3) unit rays in the tracker frame; NaN rows invalid
    valid: np.ndarray  # (N,) bool
    frame: str  # what the ray frame is (scene camera = head; screen for EyeLink)
    conversion: str  # how vendor numbers became rays
    head_mounted: bool
    vendor: VendorEvents | None = None
    # Per-sample (azimuth, elevation) deg from the vendor, where it gives them (cross-check).
    vendor_angles_deg: np.ndarray | None = None


def _pixel_rays(
    uv_px: np.ndarray, cam: CameraIntrinsics, valid: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(unit rays (N, 3), valid (N,)): the rays of the ``valid`` pixels that have one (NaN
    pixels and those the lens model cannot invert do not), NaN rows elsewhere."""
    ray = pixels_to_rays(uv_px, cam)
    valid = valid & np.isfinite(ray).all(axis=1)
    ray[~valid] = np.nan
    return ray, valid


def _rays_of(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    return _pixel_rays(rec.gaze.uv_px, rec.meta.camera, rec.gaze.confidence > 0)


def _camera_text(cam: CameraIntrinsics) -> str:
    return (
        f"{cam.width}x{cam.height} px, fx {cam.fx:.1f}, fy {cam.fy:.1f}, "
        f"{sum(1 for d in cam.distortion if d)} distortion coefficients"
    )


def load_pupil_cloud_export(folder: Path) -> GazeStream:
    """A Pupil Cloud export folder (``gaze.csv``, optional ``blinks.csv``) as a GazeStream."""
    from gaze_autonomy.recording.importers.assembly import read_vendor_csv
    from gaze_autonomy.recording.importers.pupil_cloud import import_pupil_cloud

    folder = Path(folder)
    rec = import_pupil_cloud(folder)
    ray, valid = _rays_of(rec)
    path = folder / "gaze.csv"
    rows, _lines = read_vendor_csv(path, ("timestamp [ns]",), "Pupil Cloud gaze.csv")
    # The importer sorts by time; the export is already in time order (checked here).
    t_ns = np.array([int(r["timestamp [ns]"]) for r in rows], dtype=np.int64)
    if len(t_ns) != len(rec.gaze) or np.any(np.diff(t_ns) <= 0):
        raise RecordingError(f"{path}: timestamps not strictly increasing; cannot align columns")
    angles = None
    if rows and "azimuth [deg]" in rows[0]:
        angles = np.array(
            [[_float(r["azimuth [deg]"]), _float(r["elevation [deg]"])] for r in rows]
        )
    vendor = VendorEvents(source="Pupil Cloud fixation ids (gaze.csv) and blinks.csv")
    if rows and "fixation id" in rows[0]:
        ids = np.array([int(r["fixation id"]) if r["fixation id"].strip() else -1 for r in rows])
        vendor.fixations_s = _id_spans_s(ids, rec.gaze.t_s)
    blinks = folder / "blinks.csv"
    if blinks.is_file():
        b, _lines = read_vendor_csv(
            blinks, ("start timestamp [ns]", "end timestamp [ns]"), "Pupil Cloud blinks.csv"
        )
        ns = np.array(
            [[int(r["start timestamp [ns]"]), int(r["end timestamp [ns]"])] for r in b],
            dtype=np.int64,
        ).reshape(-1, 2)
        vendor.blinks_s = (ns - t_ns[0]) / 1e9
    return GazeStream(
        name="pupil_cloud_export",
        tracker="Pupil Invisible (Pupil Cloud export)",
        t_s=rec.gaze.t_s,
        ray_C=ray,
        valid=valid,
        frame="scene camera (head)",
        conversion="pixels -> rays, " + rec.meta.extra["import_report"]["pupil-cloud"]["camera"],
        head_mounted=True,
        vendor=vendor,
        vendor_angles_deg=angles,
    )


def _float(text: str) -> float:
    return float(text) if text.strip() else math.nan


def _id_spans_s(ids: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """[first sample, one sample past the last) of each labelled id (-1 = none), (K, 2)."""
    dt = float(np.median(np.diff(t_s))) if len(t_s) > 1 else 0.0
    labelled = np.unique(ids[ids >= 0])
    first = np.array([t_s[np.flatnonzero(ids == k)[0]] for k in labelled])
    last = np.array([t_s[np.flatnonzero(ids == k)[-1]] for k in labelled])
    return np.stack([first, last + dt], axis=1).reshape(-1, 2)


def load_tobii_glasses3(folder: Path) -> GazeStream:
    """A Tobii Pro Glasses 3 recording folder (``gazedata.gz``) as a GazeStream."""
    from gaze_autonomy.recording.importers.tobii_g3 import import_tobii_g3

    rec = import_tobii_g3(Path(folder))
    ray, valid = _rays_of(rec)
    return GazeStream(
        name="tobii_glasses3",
        tracker="Tobii Pro Glasses 3",
        t_s=rec.gaze.t_s,
        ray_C=ray,
        valid=valid,
        frame="scene camera (head)",
        conversion="gaze2d -> pixels -> rays, "
        + rec.meta.extra["import_report"]["tobii-g3"]["camera"],
        head_mounted=True,
        vendor=None,
    )


def neon_scene_camera(path: Path) -> CameraIntrinsics:
    """The scene-camera intrinsics in a Neon ``calibration.bin``."""
    raw = Path(path).read_bytes()
    if len(raw) < NEON_CALIBRATION_DTYPE.itemsize:
        raise RecordingError(
            f"{path}: {len(raw)} bytes; a Neon calibration.bin holds at least "
            f"{NEON_CALIBRATION_DTYPE.itemsize} (version, serial, scene matrix, distortion)"
        )
    c = np.frombuffer(raw[: NEON_CALIBRATION_DTYPE.itemsize], NEON_CALIBRATION_DTYPE)[0]
    K = c["scene_camera_matrix"]
    if not np.isfinite(K).all() or not 100 < K[0, 0] < 10_000 or K[2, 2] != 1.0:
        raise RecordingError(f"{path}: scene_camera_matrix {K.tolist()} is not a camera matrix")
    return CameraIntrinsics(
        width=NEON_SCENE_SIZE_PX[0],
        height=NEON_SCENE_SIZE_PX[1],
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=tuple(float(d) for d in c["scene_distortion_coefficients"]),
    )


def _neon_file(folder: Path, name: str) -> Path:
    path = folder / name
    if not path.is_file():
        raise RecordingError(f"{path}: not found (a Neon native recording holds '{name}')")
    return path


def _in_intervals(t_ns: np.ndarray, start_ns: np.ndarray, end_ns: np.ndarray) -> np.ndarray:
    """Whether each time lies in any [start, end)."""
    inside = np.zeros(len(t_ns), bool)
    for s, e in zip(start_ns, end_ns, strict=True):
        inside |= (t_ns >= s) & (t_ns < e)
    return inside


def _ns_intervals_s(events: np.ndarray, t0_ns: int) -> np.ndarray:
    start = (events["start_timestamp_ns"] - t0_ns) / 1e9
    return np.stack([start, (events["end_timestamp_ns"] - t0_ns) / 1e9], axis=1).reshape(-1, 2)


def load_neon_native(folder: Path) -> GazeStream:
    """A Pupil Neon native recording folder as a GazeStream (see the module doc for files)."""
    folder = Path(folder)
    xy = np.fromfile(_neon_file(folder, "gaze ps1.raw"), "<f4").reshape(-1, 2).astype(float)
    t_ns = np.fromfile(_neon_file(folder, "gaze ps1.time"), "<i8")
    if len(t_ns) != len(xy):
        raise RecordingError(
            f"{folder}: 'gaze ps1.raw' has {len(xy)} samples but 'gaze ps1.time' {len(t_ns)}"
        )
    cam = neon_scene_camera(_neon_file(folder, "calibration.bin"))
    worn_path = folder / "worn ps1.raw"
    worn = np.fromfile(worn_path, "u1") > 0 if worn_path.is_file() else np.ones(len(t_ns), bool)
    if len(worn) != len(t_ns):
        raise RecordingError(f"{worn_path}: {len(worn)} samples, gaze has {len(t_ns)}")
    vendor = VendorEvents(source="Neon Companion fixations ps1.raw and blinks ps1.raw")
    in_blink = np.zeros(len(t_ns), bool)
    t0_ns = t_ns[0] if len(t_ns) else 0
    blinks_path = folder / "blinks ps1.raw"
    if blinks_path.is_file():
        b = np.fromfile(blinks_path, NEON_BLINK_DTYPE)
        in_blink = _in_intervals(t_ns, b["start_timestamp_ns"], b["end_timestamp_ns"])
        vendor.blinks_s = _ns_intervals_s(b, t0_ns)
    fixations_path = folder / "fixations ps1.raw"
    if fixations_path.is_file():
        f = np.fromfile(fixations_path, NEON_FIXATION_DTYPE)
        vendor.fixations_s = _ns_intervals_s(f[f["event_type"] == NEON_FIXATION], t0_ns)
        saccades = f[f["event_type"] == NEON_SACCADE]
        vendor.saccades_s = _ns_intervals_s(saccades, t0_ns)
        vendor.saccade_amplitude_deg = saccades["amplitude_angle_deg"].astype(float)
    ray, valid = _pixel_rays(xy, cam, worn & ~in_blink)
    return GazeStream(
        name="pupil_neon_native",
        tracker="Pupil Neon (native recording)",
        t_s=(t_ns - t_ns[0]) / 1e9 if len(t_ns) else np.zeros(0),
        ray_C=ray,
        valid=valid,
        frame="scene camera (head)",
        conversion=f"pixels -> rays, calibration.bin scene camera ({_camera_text(cam)})",
        head_mounted=True,
        vendor=vendor,
    )


_EYELINK_SAMPLE = re.compile(r"^\d")


def load_eyelink_asc(
    path: Path,
    eye: str | None = None,
    distance_cm: float = EYELINK_DEFAULT_DISTANCE_CM,
    screen_width_cm: float = EYELINK_DEFAULT_SCREEN_WIDTH_CM,
) -> GazeStream:
    """An EyeLink ASC file (samples and events) as a GazeStream in screen degrees.

    ``eye`` picks one eye of a binocular file (default: the only eye recorded, else left).
    ``distance_cm``/``screen_width_cm`` are used only where the file gives no ``RES``.
    """
    path = Path(path)
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    eyes_recorded: list[str] = []
    for line in lines:
        if line.startswith("START"):
            eyes_recorded = [e for e in EYELINK_EYES if e.upper() in line.upper().split()]
            break
    if not eyes_recorded:
        raise RecordingError(f"{path}: no 'START ... LEFT/RIGHT' line; not an EyeLink ASC file")
    if eye is None:
        eye = eyes_recorded[0]
    if eye not in eyes_recorded:
        raise RecordingError(
            f"{path}: eye {eye!r} was not recorded; recorded: {', '.join(eyes_recorded)}"
        )
    column = 1 + 3 * (eyes_recorded.index(eye) if len(eyes_recorded) == 2 else 0)
    code = eye[0].upper()

    t_ms, x_px, y_px, trial, sample_line = [], [], [], [], []
    res_by_trial: list[tuple[float, float] | None] = []
    screen_px = None
    fixations, saccades, sacc_amp, blinks = [], [], [], []
    n_trial = -1
    for number, line in enumerate(lines, start=1):
        if _EYELINK_SAMPLE.match(line):
            fields = line.split()
            try:
                t_ms.append(int(fields[0]))
                x_px.append(float(fields[column]) if fields[column] != "." else math.nan)
                y_px.append(float(fields[column + 1]) if fields[column + 1] != "." else math.nan)
            except (ValueError, IndexError):
                raise RecordingError(
                    f"{path} line {number}: sample {line.strip()!r} has no number in column "
                    f"{column + 1} or {column + 2} ({eye} eye x, y)"
                ) from None
            trial.append(n_trial)
            sample_line.append(number)
            continue
        fields = line.split()
        if not fields:
            continue
        key = fields[0]
        if key == "START":
            n_trial += 1
            res_by_trial.append(None)
        elif key == "END" and "RES" in fields and n_trial >= 0:
            k = fields.index("RES")
            res_by_trial[n_trial] = (float(fields[k + 1]), float(fields[k + 2]))
        elif key == "MSG" and len(fields) >= 7 and fields[2] in ("DISPLAY_COORDS", "GAZE_COORDS"):
            screen_px = float(fields[5]) - float(fields[3])
        elif key in ("EFIX", "ESACC", "EBLINK") and len(fields) > 4 and fields[1] == code:
            # Start time and duration (EyeLink counts both end samples: end - start + 1 sample).
            interval = (int(fields[2]), int(fields[2]) + int(fields[4]))
            if key == "EFIX":
                fixations.append(interval)
            elif key == "ESACC":
                saccades.append(interval)
                sacc_amp.append(_float(fields[9]) if len(fields) > 9 else math.nan)
            else:
                blinks.append(interval)
    if not t_ms:
        raise RecordingError(f"{path}: no sample lines")
    t_ms_a = np.array(t_ms)
    if np.any(np.diff(t_ms_a) <= 0):
        bad = int(np.flatnonzero(np.diff(t_ms_a) <= 0)[0]) + 1
        raise RecordingError(
            f"{path} line {sample_line[bad]}: sample time {t_ms[bad]} ms is not after the"
            f" previous sample's {t_ms[bad - 1]} ms"
        )
    x, y, trial_a = np.array(x_px), np.array(y_px), np.array(trial)
    fallback = None
    if screen_px is not None:
        width_deg = 2 * math.degrees(math.atan(screen_width_cm / 2 / distance_cm))
        fallback = screen_px / width_deg
    res = np.full((len(x), 2), np.nan)
    for k, r in enumerate(res_by_trial):
        res[trial_a == k] = r if r is not None else (fallback, fallback)
    missing_res = ~np.isfinite(res).all(axis=1)
    if missing_res.any():
        raise RecordingError(
            f"{path}: no RES on the END lines and no DISPLAY_COORDS/GAZE_COORDS message; cannot "
            "convert pixels to degrees"
        )
    used_res = all(r is not None for r in res_by_trial)
    centre = np.nanmedian(x), np.nanmedian(y)
    ray = rays_from_angles_deg((x - centre[0]) / res[:, 0], -(y - centre[1]) / res[:, 1])
    valid = np.isfinite(ray).all(axis=1)
    conversion = (
        "screen px -> deg with the tracker's RES (px/deg) of each trial's END line"
        if used_res
        else f"screen px -> deg from {screen_px:.0f} px over {screen_width_cm:g} cm at "
        f"{distance_cm:g} cm (file has no RES)"
    )
    return GazeStream(
        name=f"eyelink_{path.stem}",
        tracker=f"EyeLink ({eye} eye, {len(res_by_trial)} trials)",
        t_s=(t_ms_a - t_ms_a[0]) / 1e3,
        ray_C=ray,
        valid=valid,
        frame="screen degrees (head on a chin rest)",
        conversion=conversion,
        head_mounted=False,
        vendor=VendorEvents(
            source="EyeLink parser events (EFIX, ESACC, EBLINK)",
            fixations_s=_ms_intervals_s(fixations, t_ms_a[0]),
            saccades_s=_ms_intervals_s(saccades, t_ms_a[0]),
            saccade_amplitude_deg=np.array(sacc_amp),
            blinks_s=_ms_intervals_s(blinks, t_ms_a[0]),
        ),
    )


def _ms_intervals_s(intervals: list[tuple[int, int]], t0_ms: int) -> np.ndarray:
    return (np.array(intervals, dtype=float).reshape(-1, 2) - t0_ms) / 1e3


def vendor_sample_classes(vendor: VendorEvents, t_s: np.ndarray) -> np.ndarray:
    """Per-sample classes (eye_movements' FIXATION, SACCADE, INVALID for blinks, else
    UNCLASSIFIED) from the vendor's event intervals, to compare with the detector's."""
    classes = np.full(len(t_s), UNCLASSIFIED, np.int8)
    for intervals, cls in (
        (vendor.fixations_s, FIXATION),
        (vendor.saccades_s, SACCADE),
        (vendor.blinks_s, INVALID),
    ):
        start = np.searchsorted(t_s, intervals[:, 0] - _SAMPLE_TIME_EPS_S)
        end = np.searchsorted(t_s, intervals[:, 1] - _SAMPLE_TIME_EPS_S)
        for a, b in zip(start, end, strict=True):
            classes[a:b] = cls
    return classes


def load_shared_streams(shared_dir: Path) -> list[GazeStream]:
    """Every eye-tracker recording of the shared real-data folder that is present."""
    shared_dir = Path(shared_dir)
    streams = []
    if (shared_dir / "pupil_cloud_export" / "gaze.csv").is_file():
        streams.append(load_pupil_cloud_export(shared_dir / "pupil_cloud_export"))
    if (shared_dir / "tobii_glasses3" / "gazedata.gz").is_file():
        streams.append(load_tobii_glasses3(shared_dir / "tobii_glasses3"))
    if (shared_dir / "pupil_neon_native" / "gaze ps1.raw").is_file():
        streams.append(load_neon_native(shared_dir / "pupil_neon_native"))
    eyelink = shared_dir / "eyelink"
    for asc in sorted(eyelink.glob("*")) if eyelink.is_dir() else []:
        if asc.suffix in (".asc", ".txt"):
            streams.append(load_eyelink_asc(asc))
    return streams
