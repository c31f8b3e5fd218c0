"""Importers of real recordings into recording@1: one module per vendor format.

:func:`import_recording` is what ``gaze-autonomy import FORMAT SRC --out DIR`` calls. An
eye-tracker import writes a new recording (or fills the gaze of a poses-only one); a ``c3d``
import merges its poses into the recording already in DIR, or writes a poses-only one.
"""

import math
from pathlib import Path

from gaze_autonomy.errors import RecordingError, allowed
from gaze_autonomy.recording.importers.assembly import UNKNOWN_TRIAL, TrialInfo, merge_gaze
from gaze_autonomy.recording.io import META_FILE, read_recording, write_recording
from gaze_autonomy.recording.types import Recording

EYE_TRACKER_FORMATS = ("pupil-cloud", "pupil-core", "tobii-g3")
FORMATS = (*EYE_TRACKER_FORMATS, "c3d")


def _eye_tracker(fmt: str, src: Path, info: TrialInfo, camera_file, resolution) -> Recording:
    if fmt == "pupil-cloud":
        from gaze_autonomy.recording.importers.pupil_cloud import import_pupil_cloud

        return import_pupil_cloud(src, info, camera_file, resolution)
    if fmt == "pupil-core":
        from gaze_autonomy.recording.importers.pupil_core import import_pupil_core

        return import_pupil_core(src, info, camera_file, resolution)
    from gaze_autonomy.recording.importers.tobii_g3 import import_tobii_g3

    if resolution is not None:
        raise RecordingError("tobii-g3: --resolution does not apply; pass --camera FILE.json")
    return import_tobii_g3(src, info, camera_file)


def import_recording(
    fmt: str,
    src: Path,
    out: Path,
    info: TrialInfo = UNKNOWN_TRIAL,
    camera_file: Path | None = None,
    resolution: tuple[int, int] | None = None,
    bodies: dict[str, list[str]] | None = None,
    meshes: dict[str, str] | None = None,
    time_offset_s: float = 0.0,
    overwrite: bool = False,
) -> Recording:
    """Imports ``src`` (format ``fmt``) into the recording folder ``out`` and returns it.

    ``out`` is written atomically. If it already holds a recording: a c3d import adds its
    poses; an eye-tracker import fills its gaze if it has none; otherwise an error, unless
    ``overwrite`` (the old recording is then replaced). A merge keeps the existing
    recording's subject, activity, trial and dominant hand (``info`` is not applied).
    """
    if fmt not in FORMATS:
        raise RecordingError(f"unknown import format {fmt!r}; allowed: {allowed(FORMATS)}")
    out = Path(out)
    existing = None
    if (out / META_FILE).is_file() and not overwrite:
        existing = read_recording(out)
    elif out.exists() and not (out / META_FILE).is_file() and (
        not out.is_dir() or any(out.iterdir())
    ):
        raise RecordingError(f"{out}: exists and is not a recording folder; choose another --out")
    if not math.isfinite(time_offset_s):
        raise RecordingError(f"--time-offset {time_offset_s}; must be a finite number of seconds")
    if fmt == "c3d":
        from gaze_autonomy.recording.importers.c3d import add_mocap, read_c3d_poses

        if camera_file is not None or resolution is not None:
            raise RecordingError("c3d: --camera/--resolution apply to eye-tracker formats only")
        mocap = read_c3d_poses(src, bodies or {})
        rec = add_mocap(existing, mocap, meshes or {}, time_offset_s, info)
    else:
        if bodies or meshes or time_offset_s:
            raise RecordingError(f"{fmt}: --body/--mesh/--time-offset apply to c3d only")
        rec = _eye_tracker(fmt, Path(src), info, camera_file, resolution)
        if existing is not None:
            rec = merge_gaze(existing, rec, fmt, out)
    write_recording(rec, out)
    return rec


def format_import_report(rec: Recording, fmt: str) -> str:
    """The one-screen summary of what ``fmt``'s import read, marked invalid and dropped."""
    report = rec.meta.extra["import_report"][fmt]
    lines = [f"{fmt} import of {report['source']}"]

    def add(prefix: str, value, depth: int) -> None:
        if isinstance(value, dict) and not value:
            lines.append("  " * depth + f"{prefix}: none")
        elif isinstance(value, dict):
            if prefix:
                lines.append("  " * depth + f"{prefix}:")
            for k, v in value.items():
                add(k, v, depth + (1 if prefix else 0))
        elif isinstance(value, float):
            lines.append("  " * depth + f"{prefix}: {value:.6g}")
        elif isinstance(value, list):
            lines.append("  " * depth + f"{prefix}: {', '.join(map(str, value))}")
        else:
            lines.append("  " * depth + f"{prefix}: {value}")

    add("", {k: v for k, v in report.items() if k != "source"}, 1)
    return "\n".join(lines)
