"""Importer of Pupil Core (Pupil Player export): ``gaze_positions.csv`` + ``world.intrinsics``.

``gaze_positions.csv`` columns used: ``gaze_timestamp`` (s, Pupil time), ``confidence``
(0–1, kept as is; the report counts samples below 0.6, which Pupil calls unusable) and
``norm_pos_x``/``norm_pos_y`` (normalised, origin BOTTOM-left, y up), converted to pixels with
the origin top-left as Pupil does: u = x · width, v = (1 − y) · height. A sample without a
position is invalid (NaN u, v, confidence 0). Binocular/monocular rows that repeat a time
keep the most confident one (counted). ``base_data`` and the 3D columns are not imported.

``world.intrinsics`` is what Pupil's ``Camera_Model.save`` writes: msgpack (``use_bin_type``)
of ``{"version": 1, "(W, H)": {"camera_matrix", "dist_coefs", "resolution", "cam_type"}}``,
one entry per resolution. Only ``cam_type`` "radial" (OpenCV) is representable in
recording@1; a fisheye calibration needs ``--camera FILE.json``. With several resolutions
in the file, the one to use must be given. The file may sit beside the csv or one or two
folders up (the recording folder, when importing from ``exports/000``).

If ``info.player.json`` is found beside ``world.intrinsics``, the original start time also
gets the system-clock (UTC epoch) value, from its ``start_time_system_s`` and
``start_time_synced_s``.
"""

import ast
import math
from pathlib import Path

import msgpack
import numpy as np

from gaze_autonomy.errors import RecordingError
from gaze_autonomy.recording.importers.assembly import (
    UNKNOWN_TRIAL,
    ImportedGaze,
    TrialInfo,
    csv_number,
    export_file,
    gaze_recording,
    load_camera_file,
    number_array,
    read_json_file,
    read_vendor_csv,
)
from gaze_autonomy.recording.types import CameraIntrinsics, Recording

GAZE_FILE = "gaze_positions.csv"
INTRINSICS_FILE = "world.intrinsics"
INFO_FILE = "info.player.json"
REQUIRED_COLUMNS = ("gaze_timestamp", "confidence", "norm_pos_x", "norm_pos_y")
USABLE_CONFIDENCE = 0.6


def _decode(value):
    """msgpack written without ``use_bin_type`` (old Pupil) gives bytes keys and strings."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, dict):
        return {_decode(k): _decode(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_decode(v) for v in value]
    return value


def read_world_intrinsics(
    path: Path, resolution: tuple[int, int] | None = None
) -> CameraIntrinsics:
    """The scene camera of a Pupil ``world.intrinsics`` file (radial model only)."""
    try:
        data = _decode(msgpack.unpackb(Path(path).read_bytes(), raw=False, strict_map_key=False))
    except (msgpack.UnpackException, ValueError, TypeError) as e:
        raise RecordingError(
            f"{path}: not a msgpack intrinsics file ({e}); must be what Pupil's"
            " Camera_Model.save writes"
        ) from None
    if not isinstance(data, dict):
        raise RecordingError(f"{path}: holds a {type(data).__name__}; must be a map of resolutions")
    entries = {}
    for key, value in data.items():
        if key == "version":
            continue
        try:
            size = tuple(int(v) for v in ast.literal_eval(key))
        except (ValueError, SyntaxError, TypeError):
            raise RecordingError(
                f"{path}: key {key!r} must be a resolution like '(1280, 720)'"
            ) from None
        entries[size] = value
    if not entries:
        raise RecordingError(f"{path}: no intrinsics in the file (only {sorted(data)})")
    sizes = ", ".join(f"{w}x{h}" for w, h in sorted(entries))
    if resolution is None:
        if len(entries) > 1:
            raise RecordingError(
                f"{path}: intrinsics for several resolutions ({sizes}); give the world"
                " video's with --resolution WxH"
            )
        resolution = next(iter(entries))
    if tuple(resolution) not in entries:
        raise RecordingError(
            f"{path}: no intrinsics for {resolution[0]}x{resolution[1]}; the file has {sizes}"
        )
    entry = entries[tuple(resolution)]
    key = f"({resolution[0]}, {resolution[1]})"
    if not isinstance(entry, dict):
        raise RecordingError(
            f"{path}: entry {key} is a {type(entry).__name__}; must be a map with"
            " camera_matrix, dist_coefs"
        )
    for k in ("camera_matrix", "dist_coefs"):
        if k not in entry:
            raise RecordingError(f"{path}: entry {key} has no {k!r} (has {', '.join(entry)})")
    cam_type = entry.get("cam_type", "radial")
    if cam_type != "radial":
        raise RecordingError(
            f"{path}: entry {key} has cam_type {cam_type!r}; recording@1 holds OpenCV radial"
            " distortion only (cam_type 'radial'); pass --camera FILE.json"
        )
    K = number_array(entry["camera_matrix"], path, f"{key}.camera_matrix", "3×3 numbers")
    dist = number_array(entry["dist_coefs"], path, f"{key}.dist_coefs", "5 or 8 numbers").ravel()
    if K.shape != (3, 3) or not np.isfinite(K).all() or not (K[0, 0] > 0 and K[1, 1] > 0):
        raise RecordingError(
            f"{path}: entry {key}: camera_matrix {K.tolist()} must be 3×3 finite numbers"
            " with focal lengths > 0"
        )
    if len(dist) not in (5, 8) or not np.isfinite(dist).all():
        raise RecordingError(
            f"{path}: entry {key}: dist_coefs has {len(dist)} values; must be 5 or 8 finite numbers"
        )
    return CameraIntrinsics(
        width=int(resolution[0]),
        height=int(resolution[1]),
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(K[0, 2]),
        cy=float(K[1, 2]),
        distortion=tuple(float(k) for k in dist),
    )


def read_gaze_positions(path: Path, camera: CameraIntrinsics) -> ImportedGaze:
    """The gaze of ``gaze_positions.csv`` in ``camera``'s pixels (origin top-left)."""
    rows, lines = read_vendor_csv(path, REQUIRED_COLUMNS, "Pupil Player gaze_positions.csv")
    values = np.full((len(rows), 4), np.nan)
    for i, (r, line) in enumerate(zip(rows, lines, strict=True)):
        for k, column in enumerate(REQUIRED_COLUMNS):
            # A sample without a position has blank norm_pos; nothing else may be blank.
            blank = math.nan if column in ("norm_pos_x", "norm_pos_y") else None
            values[i, k] = csv_number(r[column], path, line, column, empty=blank)
    t, confidence, x, y = values.T
    bad_t = np.flatnonzero(~np.isfinite(t))
    if bad_t.size:
        raise RecordingError(
            f"{path} line {lines[bad_t[0]]}: time not finite (column gaze_timestamp;"
            " must be a finite number of seconds)"
        )
    bad_c = np.flatnonzero(~((confidence >= 0) & (confidence <= 1)))
    if bad_c.size:
        raise RecordingError(
            f"{path} line {lines[bad_c[0]]}: confidence {confidence[bad_c[0]]} (column"
            " confidence; must be in [0, 1])"
        )
    no_position = ~(np.isfinite(x) & np.isfinite(y))
    uv = np.stack([x * camera.width, (1.0 - y) * camera.height], axis=1)
    uv[no_position] = np.nan
    return ImportedGaze(
        t_raw=t,
        uv_px=uv,
        confidence=np.where(no_position, 0.0, confidence),
        seconds_per_unit=1.0,
        clock="Pupil time (s, the recording computer's monotonic clock)",
        unit="s",
        invalid_reasons={"no_position": int(no_position.sum())},
        dropped={},
        flagged={
            f"confidence_below_{USABLE_CONFIDENCE}": int(
                (~no_position & (confidence < USABLE_CONFIDENCE)).sum()
            ),
        },
    )


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _find(folder: Path, name: str) -> Path | None:
    """``name`` in ``folder`` or the two folders above (a folder of that name is an error)."""
    for candidate in (folder, folder.parent, folder.parent.parent):
        path = candidate / name
        if path.is_file():
            return path
        if path.exists():
            raise RecordingError(f"{path}: is a folder; must be Pupil's {name} file")
    return None


def import_pupil_core(
    src: Path,
    info: TrialInfo = UNKNOWN_TRIAL,
    camera_file: Path | None = None,
    resolution: tuple[int, int] | None = None,
) -> Recording:
    """A recording@1 (gaze only) from a Pupil Player export folder (or its gaze_positions.csv)."""
    gaze_path = export_file(src, GAZE_FILE, "Pupil Player export")
    folder = gaze_path.parent
    head_T_camera = None
    intrinsics = _find(folder, INTRINSICS_FILE)
    if camera_file is not None:
        camera, head_T_camera, source = load_camera_file(camera_file)
    elif intrinsics is not None:
        camera = read_world_intrinsics(intrinsics, resolution)
        source = f"{intrinsics} ({camera.width}x{camera.height}, radial)"
    else:
        raise RecordingError(
            f"{folder}: no {INTRINSICS_FILE} here or in the two folders above;"
            " pass --camera FILE.json"
        )
    rec = gaze_recording(
        "pupil-core",
        gaze_path,
        read_gaze_positions(gaze_path, camera),
        camera,
        source,
        info,
        head_T_camera,
    )
    player_info = _find(folder, INFO_FILE)
    start = rec.meta.extra["original_start_time"]["gaze"]
    if player_info is not None and start["value"] is not None:
        d = read_json_file(player_info, "Pupil Player's recording info")
        keys = ("start_time_system_s", "start_time_synced_s")
        values = [d.get(k) if isinstance(d, dict) else None for k in keys]
        for key, value in zip(keys, values, strict=True):
            if not (_is_number(value) and math.isfinite(value)):
                raise RecordingError(
                    f"{player_info}: key '{key}' is {value!r}; must be a finite number of"
                    f" seconds (the file needs {', '.join(keys)})"
                )
        system_s = float(values[0]) + start["value"] - float(values[1])
        start["utc_epoch_s"] = system_s
    return rec
