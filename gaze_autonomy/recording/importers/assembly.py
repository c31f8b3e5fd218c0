"""Turning a vendor's streams into a recording@1: meta defaults, time origin, the import report.

What every importer shares:

- Times start at 0 s (the stream's first sample); the original start is kept in
  ``meta.extra["original_start_time"][stream]`` as ``{"value", "unit", "clock", "source"}``.
- Samples are sorted by time; rows that repeat a time are dropped (the highest confidence
  kept) and counted; nothing else is dropped: blinks and dropouts stay as rows with NaN u, v
  and confidence 0.
- ``meta.extra["import_report"][format]`` holds the counts (rows read, invalid and why, rows
  dropped and why, samples outside the image, rates, gaps) and where the camera came from.
- Eye trackers know no world: their recordings have no poses, no objects and the default
  support surface (``table`` at z = 0.75 m, the shipped scenarios' table); ``head_T_camera``
  is the identity until a lab measures it. Motion capture poses are merged in by the
  ``c3d`` importer.
"""

import csv
import io
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import RecordingError, allowed
from gaze_autonomy.recording.io import camera_from_json, read_text_file
from gaze_autonomy.recording.summary import stream_stats
from gaze_autonomy.recording.types import (
    HANDS,
    CameraIntrinsics,
    GazeSamples,
    Meta,
    PoseXyzQuat,
    Recording,
    SupportSurface,
    pixels_in_image,
)

# Longest span of one imported recording (a week): beyond it a time is wrong, and float64
# seconds would lose the sample spacing.
MAX_SPAN_S = 7 * 24 * 3600.0
DEFAULT_SUPPORT_SURFACE = SupportSurface(name="table", height=0.75)
# With no eye tracker there is no scene camera; this one only fills meta.json's required
# field (recorded as such in the report) until an eye-tracker import replaces it.
NO_CAMERA = CameraIntrinsics(width=1920, height=1080, fx=1000.0, fy=1000.0, cx=960.0, cy=540.0)


@dataclass(frozen=True)
class TrialInfo:
    """What a vendor file does not say about the trial (given on the command line)."""

    subject: str = "unknown"
    activity: str = ""
    trial: int = 0
    dominant_hand: str = "right"

    def __post_init__(self):
        if self.dominant_hand not in HANDS:
            raise RecordingError(
                f"dominant hand {self.dominant_hand!r}; allowed: {allowed(HANDS)}"
            )


UNKNOWN_TRIAL = TrialInfo()


@dataclass
class ImportedGaze:
    """One eye tracker's gaze stream, in the vendor's clock, before assembly."""

    t_raw: np.ndarray  # (N,) vendor times, any unit (converted by ``seconds_per_unit``)
    uv_px: np.ndarray  # (N, 2) NaN where invalid
    confidence: np.ndarray  # (N,)
    seconds_per_unit: float
    clock: str  # what the vendor's time means, e.g. "UTC epoch (Pupil Cloud)"
    unit: str  # "ns", "s"
    invalid_reasons: dict[str, int]  # reason -> samples marked invalid (may overlap)
    dropped: dict[str, int]  # reason -> rows not imported
    flagged: dict[str, int] = field(default_factory=dict)  # kept as is, worth knowing


def read_vendor_csv(
    path: Path, required: tuple[str, ...], kind: str
) -> tuple[list[dict[str, str]], list[int]]:
    """The rows of a vendor's CSV file as dicts by column name, and each row's line number.

    Raises RecordingError naming the file and line when a ``required`` column is missing or
    a row's field count is not the header's (``kind`` names the file in the message).
    """
    path = Path(path)
    reader = csv.DictReader(io.StringIO(read_text_file(path, kind), newline=""))
    try:
        columns = reader.fieldnames or []
    except csv.Error as e:
        raise RecordingError(
            f"{path} line {reader.line_num}: not CSV ({e}); must be CSV text"
        ) from None
    missing = [c for c in required if c not in columns]
    if missing:
        raise RecordingError(
            f"{path} line 1: missing column {missing[0]!r} (a {kind} has"
            f" {', '.join(required)}); found {', '.join(columns) or 'no header'}"
        )
    rows, lines = [], []
    for row in _csv_rows(reader, path):
        # DictReader keeps extra fields under the key None and fills missing ones with None.
        if None in row or None in row.values():
            extra = row.pop(None, [])
            fields = sum(v is not None for v in row.values()) + len(extra)
            raise RecordingError(
                f"{path} line {reader.line_num}: {fields} fields; must be {len(columns)}, as"
                f" in the header"
            )
        rows.append(row)
        lines.append(reader.line_num)
    return rows, lines


def _csv_rows(reader: csv.DictReader, path: Path):
    """The reader's rows; a malformed line (e.g. a NUL byte) is a RecordingError naming it."""
    while True:
        try:
            yield next(reader)
        except StopIteration:
            return
        except csv.Error as e:
            raise RecordingError(
            f"{path} line {reader.line_num}: not CSV ({e}); must be CSV text"
        ) from None


def csv_number(text: str, path: Path, line: int, column: str, empty: float | None = None):
    """A CSV field as a float, ``empty`` for a blank one if given; otherwise RecordingError
    naming the file, the line and the column."""
    if empty is not None and not text.strip():
        return empty
    try:
        return float(text)
    except ValueError:
        raise RecordingError(
            f"{path} line {line}: {text!r} is not a number (column {column}; must be a number)"
        ) from None


def _numbers(value) -> bool:
    if isinstance(value, list | tuple):
        return all(_numbers(v) for v in value)
    return isinstance(value, int | float) and not isinstance(value, bool)


def number_array(value, path: Path, key: str, expected: str) -> np.ndarray:
    """A (nested) list of numbers from a vendor's JSON or msgpack as a float64 array.

    RecordingError naming the file and the key, and ``expected``, for text, booleans, nulls or
    ragged rows.
    """
    if _numbers(value):
        try:
            return np.array(value, dtype=float)
        except ValueError:
            pass  # ragged rows
    text = repr(value)
    text = text if len(text) <= 60 else text[:57] + "..."
    raise RecordingError(f"{path}: key '{key}' is {text}; must be {expected}")


def export_file(src: Path, name: str, export: str) -> Path:
    """The vendor file ``name`` of an ``export``: ``src`` itself if it is a file, else in it."""
    src = Path(src)
    path = src if src.is_file() else src / name
    if not path.is_file():
        raise RecordingError(f"{path}: not found (a {export} holds {name})")
    return path


def load_camera_file(path: Path) -> tuple[CameraIntrinsics, PoseXyzQuat | None, str]:
    """A ``--camera FILE.json`` (meta.json's camera object, head_T_camera optional):
    (camera, head_T_camera or None, where the camera came from, for the report)."""
    path = Path(path)
    d = read_json_file(path, "the --camera file must be a JSON object like meta.json's camera")
    return (*camera_from_json(d, str(path)), f"--camera {path}")


def read_json_file(path: Path, what: str):
    """A UTF-8 JSON file parsed; RecordingError naming the file (and line) if it is not one."""
    try:
        return json.loads(read_text_file(path, what))
    except json.JSONDecodeError as e:
        raise RecordingError(
            f"{path} line {e.lineno} column {e.colno}: {e.msg}; must be JSON ({what})"
        ) from None


def sort_and_drop_repeats(t_raw: np.ndarray, confidence: np.ndarray) -> tuple[np.ndarray, dict]:
    """Row order by time; a repeated time keeps its most confident row. Returns (index, counts)."""
    t_raw = np.asarray(t_raw)
    order = np.lexsort((-np.asarray(confidence, dtype=float), t_raw))
    t_sorted = t_raw[order]
    keep = np.ones(len(order), dtype=bool)
    keep[1:] = t_sorted[1:] != t_sorted[:-1]
    counts = {
        "out_of_order_rows_reordered": int(np.sum(np.diff(t_raw) < 0)),
        "repeated_time_rows_dropped": int((~keep).sum()),
    }
    return order[keep], counts


def gaze_recording(
    fmt: str,
    src: Path,
    gaze: ImportedGaze,
    camera: CameraIntrinsics,
    camera_source: str,
    info: TrialInfo,
    head_T_camera: PoseXyzQuat | None = None,
) -> Recording:
    """A recording@1 with ``gaze`` only (times from 0 s), its meta and its import report."""
    index, order_counts = sort_and_drop_repeats(gaze.t_raw, gaze.confidence)
    t_raw = gaze.t_raw[index]
    uv = np.asarray(gaze.uv_px, dtype=float)[index]
    confidence = np.asarray(gaze.confidence, dtype=float)[index]
    if len(t_raw):
        start = t_raw[0]
        # Integer clocks (ns) are subtracted exactly before the conversion to seconds.
        t_s = (t_raw - start).astype(float) * gaze.seconds_per_unit
        start_value = start.item()
    else:
        t_s, start_value = np.zeros(0), None
    span = float(t_s[-1]) if len(t_s) else 0.0
    if not span <= MAX_SPAN_S:
        raise RecordingError(
            f"{src}: times run from {t_raw[0]!r} to {t_raw[-1]!r} {gaze.unit}, {span:.3g} s;"
            f" one recording must span at most {MAX_SPAN_S:g} s (a time is wrong)"
        )
    valid = ~np.isnan(uv[:, 0])
    # The gaze pipeline's own test (pixel centres at integers), so the count is what it drops.
    outside = valid & ~pixels_in_image(uv, camera)
    stats = stream_stats(t_s)
    report = {
        "source": str(src),
        "rows_read": int(len(gaze.t_raw)),
        "samples": int(len(t_s)),
        "invalid_samples": int((~valid).sum()),
        "invalid_fraction": float((~valid).mean()) if len(t_s) else 0.0,
        "invalid_reasons": dict(gaze.invalid_reasons),
        "rows_dropped": {
            **gaze.dropped,
            "repeated_time": order_counts["repeated_time_rows_dropped"],
        },
        "flagged": dict(gaze.flagged),
        "out_of_order_rows_reordered": order_counts["out_of_order_rows_reordered"],
        "outside_image_samples": int(outside.sum()),
        "camera": camera_source,
        **{
            k: stats[k]
            for k in ("duration_s", "nominal_rate_hz", "mean_rate_hz", "gaps", "longest_gap_s")
        },
    }
    meta = Meta(
        subject=info.subject,
        activity=info.activity,
        trial=info.trial,
        dominant_hand=info.dominant_hand,
        gaze_rate_hz=round(stats["nominal_rate_hz"], 3),
        pose_rate_hz=0.0,
        camera=camera,
        head_T_camera=head_T_camera or PoseXyzQuat(),
        objects=[],
        support_surface=DEFAULT_SUPPORT_SURFACE,
        extra={
            "import_report": {fmt: report},
            "original_start_time": {
                "gaze": {
                    "value": start_value,
                    "unit": gaze.unit,
                    "clock": gaze.clock,
                    "source": fmt,
                }
            },
        },
    )
    return Recording(meta, GazeSamples(t_s, uv, confidence), poses={}, labels=None)


def merge_gaze(existing: Recording, new: Recording, fmt: str, folder: Path) -> Recording:
    """``existing`` (poses only, e.g. a c3d import) with the gaze, camera and report of ``new``."""
    if len(existing.gaze):
        raise RecordingError(
            f"{folder}: already holds {len(existing.gaze)} gaze samples; import into another"
            " folder, or pass --overwrite to replace the recording"
        )
    extra = dict(existing.meta.extra)
    extra["import_report"] = {
        **extra.get("import_report", {}),
        fmt: new.meta.extra["import_report"][fmt],
    }
    extra["original_start_time"] = {
        **extra.get("original_start_time", {}),
        "gaze": new.meta.extra["original_start_time"]["gaze"],
    }
    extra.pop("camera_placeholder", None)
    meta = replace(
        existing.meta,
        gaze_rate_hz=new.meta.gaze_rate_hz,
        camera=new.meta.camera,
        head_T_camera=new.meta.head_T_camera,
        extra=extra,
    )
    return Recording(meta, new.gaze, existing.poses, existing.labels)
