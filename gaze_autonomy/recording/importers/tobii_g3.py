"""Importer of Tobii Pro Glasses 3 recordings: ``gazedata.gz`` (gzipped JSON lines).

Each line is ``{"type": "gaze", "timestamp": s, "data": {...}}``; ``timestamp`` is seconds
from the recording start; ``data.gaze2d`` is the gaze in the scene image, normalised with
the origin top-left (u = x · width, v = y · height). ``data: {}`` is a dropout; a ``data``
without ``gaze2d`` (one eye only) is invalid too: NaN u, v and confidence 0, counted apart.
Valid samples get confidence 1 (Tobii gives none). Lines of other types are counted and
skipped. ``gaze3d`` (vergence, unreliable at arm's length) and the per-eye data are not
imported.

Intrinsics: ``--camera FILE.json``, else pinhole defaults for the Tobii Glasses 3 scene
camera: 1920×1080, focal lengths from Tobii's published field of view (95° horizontal, 63°
vertical), principal point at the image centre, no distortion — an approximation of a
wide-angle lens, recorded as such in the report.
"""

import gzip
import json
import math
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import RecordingError
from gaze_autonomy.recording.importers.assembly import (
    UNKNOWN_TRIAL,
    ImportedGaze,
    TrialInfo,
    export_file,
    gaze_recording,
    load_camera_file,
)
from gaze_autonomy.recording.types import CameraIntrinsics, Recording

GAZE_FILE = "gazedata.gz"
SCENE_WIDTH_PX, SCENE_HEIGHT_PX = 1920, 1080
SCENE_FOV_H_DEG, SCENE_FOV_V_DEG = 95.0, 63.0
# gaze2d is normalised to the scene image (0..1); a little outside is gaze off the image,
# far outside is a broken value.
MAX_NORMALISED = 100.0
TOBII_G3_DEFAULT = CameraIntrinsics(
    width=SCENE_WIDTH_PX,
    height=SCENE_HEIGHT_PX,
    fx=(SCENE_WIDTH_PX / 2) / math.tan(math.radians(SCENE_FOV_H_DEG / 2)),
    fy=(SCENE_HEIGHT_PX / 2) / math.tan(math.radians(SCENE_FOV_V_DEG / 2)),
    cx=SCENE_WIDTH_PX / 2,
    cy=SCENE_HEIGHT_PX / 2,
)


def read_tobii_gaze(path: Path, camera: CameraIntrinsics) -> ImportedGaze:
    """The gaze of a ``gazedata.gz`` in ``camera``'s pixels; dropouts kept as NaN rows."""
    t, xy = [], []
    counts = {"dropout_empty_data": 0, "no_gaze2d": 0}
    other_types: dict[str, int] = {}
    try:
        with gzip.open(path, "rt", encoding="utf-8") as f:
            for line_no, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                try:
                    record = json.loads(line)
                except json.JSONDecodeError as e:
                    raise RecordingError(
                        f"{path} line {line_no} column {e.colno}: {e.msg}; each line must be"
                        " one JSON object"
                    ) from None
                kind = record.get("type") if isinstance(record, dict) else None
                if kind != "gaze":
                    other_types[str(kind)] = other_types.get(str(kind), 0) + 1
                    continue
                stamp, data = record.get("timestamp"), record.get("data")
                if (
                    not isinstance(stamp, int | float)
                    or isinstance(stamp, bool)
                    or not math.isfinite(stamp)
                ):
                    raise RecordingError(
                        f"{path} line {line_no}: timestamp {stamp!r}; must be a finite number (s)"
                    )
                if not isinstance(data, dict):
                    raise RecordingError(
                        f"{path} line {line_no}: 'data' is {data!r}; must be an object"
                    )
                t.append(float(stamp))
                g = data.get("gaze2d")
                if not data:
                    counts["dropout_empty_data"] += 1
                    xy.append((math.nan, math.nan))
                elif g is None:
                    counts["no_gaze2d"] += 1
                    xy.append((math.nan, math.nan))
                elif (
                    isinstance(g, list)
                    and len(g) == 2
                    and all(
                        isinstance(v, int | float)
                        and not isinstance(v, bool)
                        and abs(v) <= MAX_NORMALISED
                        for v in g
                    )
                ):
                    xy.append((float(g[0]), float(g[1])))
                else:
                    raise RecordingError(
                        f"{path} line {line_no}: data.gaze2d {g!r}; must be two numbers in"
                        f" [-{MAX_NORMALISED:g}, {MAX_NORMALISED:g}] (image widths, heights)"
                    )
    except (OSError, EOFError) as e:
        raise RecordingError(
            f"{path}: not a readable gzip file ({e}); must be Glasses 3's gzipped JSON lines"
        ) from None
    except UnicodeDecodeError as e:
        raise RecordingError(
            f"{path}: not UTF-8 inside the gzip ({e.reason}); must be UTF-8 JSON lines"
        ) from None
    xy = np.array(xy, dtype=float).reshape(-1, 2)
    invalid = np.isnan(xy).any(axis=1)
    return ImportedGaze(
        t_raw=np.array(t, dtype=float),
        uv_px=xy * np.array([camera.width, camera.height]),
        confidence=np.where(invalid, 0.0, 1.0),
        seconds_per_unit=1.0,
        clock="Tobii Glasses 3 recording clock (s from the recording start)",
        unit="s",
        invalid_reasons=counts,
        dropped={f"lines_of_type_{k}": v for k, v in sorted(other_types.items())},
    )


def import_tobii_g3(
    src: Path, info: TrialInfo = UNKNOWN_TRIAL, camera_file: Path | None = None
) -> Recording:
    """A recording@1 (gaze only) from a Glasses 3 recording folder (or its gazedata.gz)."""
    gaze_path = export_file(src, GAZE_FILE, "Glasses 3 recording")
    head_T_camera = None
    if camera_file is not None:
        camera, head_T_camera, source = load_camera_file(camera_file)
    else:
        camera = TOBII_G3_DEFAULT
        source = (
            "Tobii Glasses 3 scene camera defaults: 1920×1080 pinhole from the published"
            f" {SCENE_FOV_H_DEG:g}°×{SCENE_FOV_V_DEG:g}° field of view, no distortion"
            " (approximate; pass --camera for a calibration)"
        )
    gaze = read_tobii_gaze(gaze_path, camera)
    return gaze_recording("tobii-g3", gaze_path, gaze, camera, source, info, head_T_camera)
