"""Importer of Pupil Cloud exports (Pupil Invisible, Neon): ``gaze.csv``, ``scene_camera.json``.

``gaze.csv`` columns used: ``timestamp [ns]`` (UTC epoch), ``gaze x [px]``, ``gaze y [px]``
(scene camera, origin top-left), ``worn`` (1 worn, 0 not; below 0.5 counts as not worn) and
``blink id`` (set during a blink). A sample in a blink, not worn, or without x/y is invalid:
NaN u, v and confidence 0. Valid samples get confidence 1 (Pupil Cloud gives none).
``azimuth``/``elevation`` and the fixation ids are not imported.

Intrinsics: ``scene_camera.json`` (``camera_matrix`` 3×3 and ``distortion_coefficients`` or
``dist_coefs``, 8 OpenCV coefficients) when present, else the Pupil Invisible defaults that
Pupil Player uses (``PI world v1`` at 1088×1080 in pupil-labs/pupil ``camera_models.py``);
``--camera FILE.json`` overrides both. The file has no image size: the device whose image
centre is nearest the principal point is assumed (Invisible 1088×1080, Neon 1600×1200)
unless a resolution is given. The report says which source was used.
"""

import math
from pathlib import Path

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

GAZE_FILE = "gaze.csv"
CAMERA_FILE = "scene_camera.json"
REQUIRED_COLUMNS = ("timestamp [ns]", "gaze x [px]", "gaze y [px]", "worn", "blink id")
DEVICE_RESOLUTIONS = {"Pupil Invisible": (1088, 1080), "Neon": (1600, 1200)}
# pupil-labs/pupil, pupil_src/shared_modules/camera_models.py, default_intrinsics["PI world v1"].
PUPIL_INVISIBLE_DEFAULT = CameraIntrinsics(
    width=1088,
    height=1080,
    fx=766.2927454396544,
    fy=766.3976103393867,
    cx=543.6272327745995,
    cy=566.0580149497666,
    distortion=(
        -0.12390715699556255,
        0.09983010007937897,
        0.0013846287331131738,
        -0.00036539454816030264,
        0.020072404577046853,
        0.2052173022520547,
        0.009921380887245364,
        0.06631870205961587,
    ),
)


def _scene_camera(path: Path, resolution: tuple[int, int] | None) -> tuple[CameraIntrinsics, str]:
    d = read_json_file(path, "Pupil Cloud scene camera intrinsics")
    keys = "'camera_matrix' and 'distortion_coefficients' (or 'dist_coefs')"
    if not isinstance(d, dict):
        raise RecordingError(
            f"{path}: holds a JSON {type(d).__name__}; must be an object with {keys}"
        )
    key = next((k for k in ("distortion_coefficients", "dist_coefs") if k in d), None)
    if "camera_matrix" not in d or key is None:
        raise RecordingError(f"{path}: needs keys {keys}; has {', '.join(sorted(d)) or 'none'}")
    K = number_array(d["camera_matrix"], path, "camera_matrix", "a 3×3 list of numbers")
    dist = number_array(d[key], path, key, "5 or 8 numbers").ravel()
    if K.shape != (3, 3) or not np.isfinite(K).all():
        raise RecordingError(
            f"{path}: key 'camera_matrix' has shape {K.shape}; must be 3×3 finite numbers"
        )
    if len(dist) not in (5, 8) or not np.isfinite(dist).all():
        raise RecordingError(
            f"{path}: key '{key}' has {len(dist)} values; must be 5 or 8 finite numbers"
        )
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise RecordingError(
            f"{path}: key 'camera_matrix' has focal lengths {K[0, 0]!r}, {K[1, 1]!r}; must be > 0"
        )
    cx, cy = K[0, 2], K[1, 2]
    if resolution is None:
        device, resolution = min(
            DEVICE_RESOLUTIONS.items(),
            key=lambda item: np.hypot(cx - item[1][0] / 2, cy - item[1][1] / 2),
        )
        size = f"image size {resolution[0]}×{resolution[1]} assumed ({device})"
    else:
        size = f"image size {resolution[0]}×{resolution[1]} given"
    camera = CameraIntrinsics(
        width=int(resolution[0]),
        height=int(resolution[1]),
        fx=float(K[0, 0]),
        fy=float(K[1, 1]),
        cx=float(cx),
        cy=float(cy),
        distortion=tuple(float(k) for k in dist),
    )
    return camera, f"{path.name}; {size}"


def read_pupil_cloud_gaze(path: Path) -> ImportedGaze:
    """The gaze of a Pupil Cloud ``gaze.csv`` (one recording), blinks and unworn marked invalid."""
    rows, lines = read_vendor_csv(path, REQUIRED_COLUMNS, "Pupil Cloud gaze.csv")
    for column in ("recording id", "section id"):
        ids = {r[column] for r in rows} if rows and column in rows[0] else set()
        if len(ids) > 1:
            raise RecordingError(
                f"{path}: holds {len(ids)} different '{column}' values; import one recording"
                " (one section) per folder"
            )
    n = len(rows)
    t_ns = np.zeros(n, dtype=np.int64)
    xy = np.full((n, 2), np.nan)
    worn = np.ones(n)
    blink = np.zeros(n, dtype=bool)
    for i, (r, line) in enumerate(zip(rows, lines, strict=True)):
        try:
            t_ns[i] = int(r["timestamp [ns]"])
        except (ValueError, OverflowError):
            raise RecordingError(
                f"{path} line {line}: {r['timestamp [ns]']!r} is not an integer"
                " (column timestamp [ns]; must be an integer of nanoseconds within int64)"
            ) from None
        for k, column in enumerate(("gaze x [px]", "gaze y [px]")):
            xy[i, k] = csv_number(r[column], path, line, column, empty=math.nan)
        worn[i] = csv_number(r["worn"], path, line, "worn", empty=1.0)
        blink[i] = bool(r["blink id"].strip())
    no_xy = ~np.isfinite(xy).all(axis=1)
    not_worn = worn < 0.5
    invalid = blink | not_worn | no_xy
    xy[invalid] = np.nan
    return ImportedGaze(
        t_raw=t_ns,
        uv_px=xy,
        confidence=np.where(invalid, 0.0, 1.0),
        seconds_per_unit=1e-9,
        clock="UTC epoch (Pupil Cloud 'timestamp [ns]')",
        unit="ns",
        invalid_reasons={
            "blink": int(blink.sum()),
            "not_worn": int(not_worn.sum()),
            "no_gaze_xy": int(no_xy.sum()),
        },
        dropped={},
    )


def import_pupil_cloud(
    src: Path,
    info: TrialInfo = UNKNOWN_TRIAL,
    camera_file: Path | None = None,
    resolution: tuple[int, int] | None = None,
) -> Recording:
    """A recording@1 (gaze only) from a Pupil Cloud export folder (or its ``gaze.csv``)."""
    gaze_path = export_file(src, GAZE_FILE, "Pupil Cloud export")
    folder = gaze_path.parent
    head_T_camera = None
    if camera_file is not None:
        camera, head_T_camera, source = load_camera_file(camera_file)
    elif (folder / CAMERA_FILE).exists():
        camera, source = _scene_camera(folder / CAMERA_FILE, resolution)
    elif resolution not in (None, (PUPIL_INVISIBLE_DEFAULT.width, PUPIL_INVISIBLE_DEFAULT.height)):
        raise RecordingError(
            f"{folder}: no {CAMERA_FILE}, and defaults exist only for the Pupil Invisible scene"
            f" camera (1088×1080), not {resolution[0]}×{resolution[1]}; pass --camera FILE.json"
        )
    else:
        camera = PUPIL_INVISIBLE_DEFAULT
        source = (
            f"no {CAMERA_FILE}: Pupil Invisible scene camera defaults (pupil-labs/pupil"
            " camera_models.py 'PI world v1', 1088×1080, 8 distortion coefficients)"
        )
    gaze = read_pupil_cloud_gaze(gaze_path)
    return gaze_recording("pupil-cloud", gaze_path, gaze, camera, source, info, head_T_camera)
