"""Reader, writer and validator of ``gaze-autonomy/recording@1`` folders (DESIGN.md).

Numbers: every float is written with Python's ``repr``, the shortest decimal string that reads
back to the same float64, so write → read is exact and one recording always gives the same
bytes. Missing gaze (NaN u, v) is written as empty fields; the reader takes empty or ``nan``.
Row order: gaze by time; poses by time, then body (head, left_hand, right_hand, then the
objects in meta order); labels as given. ``meta.json`` keys come in the DESIGN.md order, then
the unknown keys kept in ``Meta.extra`` (sorted, recursively, so the bytes are deterministic).
Lines end with ``\\n``; files are UTF-8.

The reader loads every row or raises :class:`RecordingError` naming the file, the line
(the header is line 1) and the column; the writer applies the same checks before writing.
"""

import csv
import gc
import io
import json
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import ModelError, RecordingError, allowed
from gaze_autonomy.io_atomic import atomic_directory
from gaze_autonomy.packages import resolve_uri
from gaze_autonomy.recording.types import (
    HAND_BODIES,
    HANDS,
    HEAD_BODY,
    SCHEMA,
    VERBS,
    BodyTrajectory,
    CameraIntrinsics,
    GazeSamples,
    LabelSegment,
    Meta,
    ObjectEntry,
    PoseXyzQuat,
    Recording,
    SupportSurface,
)

META_FILE = "meta.json"
GAZE_FILE = "gaze.csv"
POSES_FILE = "poses.csv"
LABELS_FILE = "labels.csv"
GAZE_HEADER = ("t", "u", "v", "confidence")
POSES_HEADER = ("t", "body", "x", "y", "z", "qw", "qx", "qy", "qz")
LABELS_HEADER = ("t_start", "t_end", "hand", "verb", "target", "held", "subverb")
QUAT_NORM_TOLERANCE = 1e-3
DISTORTION_LENGTHS = (5, 8)

_META_KEYS = (
    "schema",
    "subject",
    "activity",
    "trial",
    "dominant_hand",
    "gaze_rate_hz",
    "pose_rate_hz",
    "camera",
    "objects",
    "support_surface",
)
_CAMERA_KEYS = ("width", "height", "fx", "fy", "cx", "cy", "distortion", "head_T_camera")
_POSE_KEYS = ("xyz", "quat_wxyz")
_OBJECT_KEYS = ("name", "mesh", "center_of_mass")


# ---------------------------------------------------------------------------------- meta.json


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


class _MetaReader:
    """Checks one parsed ``meta.json`` object key by key; errors name the file and the key."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, message: str) -> RecordingError:
        return RecordingError(f"{self.where}: {message}")

    def keys(self, d, key_path: str, required: tuple, optional: tuple = ()) -> None:
        if not isinstance(d, dict):
            raise self.fail(f"{key_path} must be an object with keys {allowed(required)}")
        for k in required:
            if k not in d:
                raise self.fail(f"missing key '{key_path}.{k}' (required: {allowed(required)})")
        unknown = set(d) - set(required) - set(optional)
        if unknown:
            raise self.fail(
                f"unknown key '{key_path}.{sorted(unknown)[0]}'"
                f" (allowed: {allowed(required + optional)})"
            )

    def string(self, value, key: str, nonempty: bool = False) -> str:
        if not isinstance(value, str) or (nonempty and not value):
            kind = "a non-empty string" if nonempty else "a string"
            raise self.fail(f"key '{key}' is {value!r}; must be {kind}")
        return value

    def number(self, value, key: str, minimum: float | None = None, strict: bool = False) -> float:
        ok = _is_number(value) and math.isfinite(value)
        if ok and minimum is not None:
            ok = value > minimum if strict else value >= minimum
        if not ok:
            bound = "" if minimum is None else f" {'>' if strict else '>='} {minimum:g}"
            raise self.fail(f"key '{key}' is {value!r}; must be a finite number{bound}")
        return float(value)

    def integer(self, value, key: str, minimum: int | None = None) -> int:
        if (
            not isinstance(value, int)
            or isinstance(value, bool)
            or (minimum is not None and value < minimum)
        ):
            bound = "" if minimum is None else f" >= {minimum}"
            raise self.fail(f"key '{key}' is {value!r}; must be an integer{bound}")
        return value

    def vector(self, value, key: str, lengths: tuple[int, ...]) -> tuple[float, ...]:
        counts = " or ".join(str(n) for n in lengths)
        if not isinstance(value, list):
            raise self.fail(f"key '{key}' is {value!r}; must be a list of {counts} numbers")
        if len(value) not in lengths:
            raise self.fail(
                f"key '{key}' has {len(value)} values; must be a list of {counts} numbers"
            )
        for i, x in enumerate(value):
            self.number(x, f"{key}[{i}]")
        return tuple(float(x) for x in value)

    def pose(self, d, key: str) -> PoseXyzQuat:
        self.keys(d, key, _POSE_KEYS)
        xyz = self.vector(d["xyz"], f"{key}.xyz", (3,))
        quat = self.vector(d["quat_wxyz"], f"{key}.quat_wxyz", (4,))
        norm = math.sqrt(sum(q * q for q in quat))
        if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
            raise self.fail(
                f"key '{key}.quat_wxyz' has norm {norm:.6g}; must be 1 ± {QUAT_NORM_TOLERANCE:g}"
            )
        return PoseXyzQuat(xyz=xyz, quat_wxyz=quat)


def _camera(r: _MetaReader, c, key: str, require_head: bool):
    r.keys(
        c,
        key,
        _CAMERA_KEYS[:-1] + (("head_T_camera",) if require_head else ()),
        () if require_head else ("head_T_camera",),
    )
    camera = CameraIntrinsics(
        width=r.integer(c["width"], f"{key}.width", 1),
        height=r.integer(c["height"], f"{key}.height", 1),
        fx=r.number(c["fx"], f"{key}.fx", 0.0, strict=True),
        fy=r.number(c["fy"], f"{key}.fy", 0.0, strict=True),
        cx=r.number(c["cx"], f"{key}.cx"),
        cy=r.number(c["cy"], f"{key}.cy"),
        distortion=r.vector(c["distortion"], f"{key}.distortion", DISTORTION_LENGTHS),
    )
    head = r.pose(c["head_T_camera"], f"{key}.head_T_camera") if "head_T_camera" in c else None
    return camera, head


def camera_from_json(d, where: str) -> tuple[CameraIntrinsics, PoseXyzQuat | None]:
    """A camera given on its own (``--camera FILE.json``): meta.json's ``camera`` object.

    Keys ``width, height, fx, fy, cx, cy, distortion`` and optionally ``head_T_camera``.
    """
    return _camera(_MetaReader(where), d, "camera", require_head=False)


def meta_from_json(d, where: str = META_FILE) -> Meta:
    """Checks a parsed ``meta.json`` object and builds its :class:`Meta` (unknown keys → extra)."""
    r = _MetaReader(where)
    if not isinstance(d, dict):
        raise r.fail("must hold a JSON object")
    if d.get("schema") != SCHEMA:
        raise r.fail(f"key 'schema' is {d.get('schema')!r}; must be {SCHEMA!r}")
    for k in _META_KEYS:
        if k not in d:
            raise r.fail(f"missing key '{k}' (required: {allowed(_META_KEYS)})")
    dominant_hand = d["dominant_hand"]
    if dominant_hand not in HANDS:
        raise r.fail(f"key 'dominant_hand' is {dominant_hand!r}; allowed: {allowed(HANDS)}")

    camera, head_T_camera = _camera(r, d["camera"], "camera", require_head=True)

    s = d["support_surface"]
    r.keys(s, "support_surface", ("name",), ("height", "mesh"))
    if "height" not in s and "mesh" not in s:
        raise r.fail("key 'support_surface' needs 'height' (m) or 'mesh'")
    surface = SupportSurface(
        name=r.string(s["name"], "support_surface.name", nonempty=True),
        height=r.number(s["height"], "support_surface.height") if "height" in s else None,
        mesh=r.string(s["mesh"], "support_surface.mesh", nonempty=True) if "mesh" in s else None,
    )

    if not isinstance(d["objects"], list):
        raise r.fail("key 'objects' must be a list")
    reserved = (HEAD_BODY, *HAND_BODIES, surface.name)
    objects: list[ObjectEntry] = []
    for i, o in enumerate(d["objects"]):
        key = f"objects[{i}]"
        r.keys(o, key, _OBJECT_KEYS)
        name = r.string(o["name"], f"{key}.name", nonempty=True)
        if name in reserved or name in (e.name for e in objects):
            raise r.fail(
                f"key '{key}.name' is {name!r}: already used (reserved: {allowed(reserved)};"
                f" earlier objects: {allowed(e.name for e in objects)})"
            )
        objects.append(
            ObjectEntry(
                name=name,
                mesh=r.string(o["mesh"], f"{key}.mesh", nonempty=True),
                center_of_mass=r.vector(o["center_of_mass"], f"{key}.center_of_mass", (3,)),
            )
        )

    return Meta(
        subject=r.string(d["subject"], "subject"),
        activity=r.string(d["activity"], "activity"),
        trial=r.integer(d["trial"], "trial"),
        dominant_hand=dominant_hand,
        gaze_rate_hz=r.number(d["gaze_rate_hz"], "gaze_rate_hz", 0.0),
        pose_rate_hz=r.number(d["pose_rate_hz"], "pose_rate_hz", 0.0),
        camera=camera,
        head_T_camera=head_T_camera,
        objects=objects,
        support_surface=surface,
        schema=SCHEMA,
        extra={k: v for k, v in d.items() if k not in _META_KEYS},
    )


def _jsonable(value, key: str):
    """``value`` as plain JSON data (numpy scalars/arrays converted, dicts key-sorted)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(value[k], f"{key}.{k}") for k in sorted(value, key=str)}
    if isinstance(value, list | tuple | np.ndarray):
        items = value.tolist() if isinstance(value, np.ndarray) else value
        return [_jsonable(v, f"{key}[{i}]") for i, v in enumerate(items)]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        raise RecordingError(
            f"{META_FILE}: key '{key}' is {value}; JSON allows finite numbers only"
        )
    if value is None or isinstance(value, str | bool | int | float):
        return value
    raise RecordingError(
        f"{META_FILE}: key '{key}' holds a {type(value).__name__}; JSON allows"
        " dict, list, str, int, float, bool, None"
    )


def meta_to_json(meta: Meta) -> dict:
    """The ``meta.json`` object of ``meta`` (DESIGN.md key order, then ``extra`` sorted)."""
    cam = meta.camera
    surface: dict = {"name": meta.support_surface.name}
    if meta.support_surface.height is not None:
        surface["height"] = float(meta.support_surface.height)
    if meta.support_surface.mesh is not None:
        surface["mesh"] = meta.support_surface.mesh
    d = {
        "schema": meta.schema,
        "subject": meta.subject,
        "activity": meta.activity,
        "trial": meta.trial,
        "dominant_hand": meta.dominant_hand,
        "gaze_rate_hz": float(meta.gaze_rate_hz),
        "pose_rate_hz": float(meta.pose_rate_hz),
        "camera": {
            "width": cam.width,
            "height": cam.height,
            "fx": float(cam.fx),
            "fy": float(cam.fy),
            "cx": float(cam.cx),
            "cy": float(cam.cy),
            "distortion": [float(k) for k in cam.distortion],
            "head_T_camera": {
                "xyz": [float(x) for x in meta.head_T_camera.xyz],
                "quat_wxyz": [float(q) for q in meta.head_T_camera.quat_wxyz],
            },
        },
        "objects": [
            {
                "name": o.name,
                "mesh": o.mesh,
                "center_of_mass": [float(x) for x in o.center_of_mass],
            }
            for o in meta.objects
        ],
        "support_surface": surface,
    }
    clash = set(meta.extra) & set(_META_KEYS)
    if clash:
        raise RecordingError(
            f"{META_FILE}: Meta.extra holds the schema key '{sorted(clash)[0]}';"
            " set it on Meta instead"
        )
    d.update(_jsonable(meta.extra, "extra"))
    return d


def _meta_bytes(meta: Meta, where: str) -> bytes:
    d = meta_to_json(meta)
    # The same checks as the reader, so nothing unreadable is ever written.
    meta_from_json(json.loads(json.dumps(d)), where)
    return (json.dumps(d, indent=2, ensure_ascii=False, allow_nan=False) + "\n").encode("utf-8")


# ------------------------------------------------------------------------------ csv parsing


@contextmanager
def _no_cyclic_gc() -> Iterator[None]:
    """Pauses the cyclic garbage collector while a table's cells are made or parsed.

    A table keeps ~10 string objects per row alive; the collector would rescan them over
    and over (about half the time of a long recording) and find no garbage.
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


class _Table:
    """The rows of one CSV file as columns of strings, with the file name for errors."""

    def __init__(self, where: str, text: str, header: tuple[str, ...]):
        self.where = where
        with _no_cyclic_gc():
            reader = csv.reader(io.StringIO(text, newline=""))
            try:
                rows = list(reader)
            except csv.Error as e:
                raise RecordingError(
                    f"{where} line {reader.line_num}: not CSV ({e}); must be CSV text"
                ) from None
            if not rows or tuple(rows[0]) != header:
                got = ",".join(rows[0]) if rows else "(empty file)"
                raise RecordingError(
                    f"{where} line 1: header is {got!r}; must be {','.join(header)!r}"
                )
            width = len(header)
            bad = next((i for i, row in enumerate(rows) if len(row) != width), None)
            if bad is not None:
                raise RecordingError(
                    f"{where} line {bad + 1}: {len(rows[bad])} fields; must be {width}"
                    f" ({','.join(header)})"
                )
            self.n = len(rows) - 1
            columns = list(zip(*rows, strict=True))
            self.columns = {name: col[1:] for name, col in zip(header, columns, strict=True)}

    def floats(self, name: str, empty_is_nan: bool = False) -> np.ndarray:
        """Column ``name`` as float64; errors name the first line that is not a number."""
        col = self.columns[name]
        if empty_is_nan:
            col = [s if s.strip() else "nan" for s in col]
        try:
            return np.fromiter(map(float, col), dtype=np.float64, count=self.n)
        except ValueError:
            for i, s in enumerate(col):
                try:
                    float(s)
                except ValueError:
                    raise RecordingError(
                        f"{self.where} line {i + 2}: {s!r} is not a number (column {name};"
                        " must be a decimal number)"
                    ) from None
            raise


def _first_row(mask: np.ndarray) -> int | None:
    """The first row where ``mask`` holds, or None (rows run in line order)."""
    return int(np.argmax(mask)) if np.any(mask) else None


def _require_finite(where: str, name: str, values: np.ndarray, lines: np.ndarray) -> None:
    bad = ~np.isfinite(values)
    if bad.ndim > 1:
        bad = bad.any(axis=1)
    i = _first_row(bad)
    if i is not None:
        raise RecordingError(
            f"{where} line {lines[i]}: {values[i].tolist()} is not finite (column {name};"
            " must be a finite number)"
        )


def _require_increasing(where: str, name: str, t: np.ndarray, lines: np.ndarray, what: str):
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        i = int(bad[0]) + 1
        raise RecordingError(
            f"{where} line {int(lines[i])}: time {float(t[i])!r} is not after {float(t[i - 1])!r}"
            f" (column {name}; times must increase{what})"
        )


# ------------------------------------------------------------------------- the three streams


def _check_gaze(where: str, g: GazeSamples, lines: np.ndarray) -> None:
    n = len(g.t_s)
    if g.uv_px.shape != (n, 2) or g.confidence.shape != (n,):
        raise RecordingError(
            f"{where}: t_s {g.t_s.shape}, uv_px {g.uv_px.shape}, confidence"
            f" {g.confidence.shape}; must be (N,), (N, 2), (N,)"
        )
    _require_finite(where, "t", g.t_s, lines)
    _require_increasing(where, "t", g.t_s, lines, "")
    nan_u, nan_v = np.isnan(g.uv_px[:, 0]), np.isnan(g.uv_px[:, 1])
    i = _first_row(nan_u != nan_v)
    if i is not None:
        raise RecordingError(
            f"{where} line {lines[i]}: only one of u, v is missing (columns u,v; must be"
            " both or neither)"
        )
    i = _first_row(np.isinf(g.uv_px).any(axis=1))
    if i is not None:
        raise RecordingError(
            f"{where} line {lines[i]}: infinite pixel (columns u,v; must be finite, or empty"
            " for no gaze)"
        )
    c = g.confidence
    i = _first_row(~((c >= 0.0) & (c <= 1.0)))
    if i is not None:
        raise RecordingError(
            f"{where} line {lines[i]}: confidence {float(c[i])!r}"
            " (column confidence; must be in [0, 1])"
        )


def _check_poses(
    where: str,
    t: np.ndarray,
    body: np.ndarray,
    xyz: np.ndarray,
    quat: np.ndarray,
    lines: np.ndarray,
    bodies: tuple[str, ...],
) -> None:
    unknown = ~np.isin(body, np.array(bodies, dtype=object))
    i = _first_row(unknown)
    if i is not None:
        raise RecordingError(
            f"{where} line {lines[i]}: unknown body {body[i]!r}"
            f" (column body; known: {allowed(bodies)})"
        )
    _require_finite(where, "t", t, lines)
    _require_finite(where, "x..z", xyz, lines)
    _require_finite(where, "qw..qz", quat, lines)
    norm = np.linalg.norm(quat, axis=1)
    i = _first_row(np.abs(norm - 1.0) > QUAT_NORM_TOLERANCE)
    if i is not None:
        raise RecordingError(
            f"{where} line {lines[i]}: quaternion norm {norm[i]:.6g}"
            f" (column qw..qz; must be 1 ± {QUAT_NORM_TOLERANCE:g})"
        )
    for name in bodies:
        rows = np.flatnonzero(body == name)
        if rows.size > 1:
            _require_increasing(where, "t", t[rows], lines[rows], f" per body; body {name}")


def _check_labels(where: str, labels: list[LabelSegment], lines: np.ndarray, meta: Meta) -> None:
    objects = [o.name for o in meta.objects]
    places = ("", meta.support_surface.name, *objects)
    for seg, line in zip(labels, lines, strict=True):
        for name, value in (("t_start", seg.t_start_s), ("t_end", seg.t_end_s)):
            if not (_is_number(value) and math.isfinite(value)):
                raise RecordingError(
                    f"{where} line {line}: {value!r} is not finite (column {name};"
                    " must be a finite number)"
                )
        if not seg.t_end_s > seg.t_start_s:
            raise RecordingError(
                f"{where} line {line}: t_end {seg.t_end_s!r} is not after t_start"
                f" {seg.t_start_s!r} (columns t_start,t_end; a segment must end after it starts)"
            )
        if seg.hand not in HANDS:
            raise RecordingError(
                f"{where} line {line}: hand {seg.hand!r} (column hand; allowed: {allowed(HANDS)})"
            )
        if seg.verb not in VERBS:
            raise RecordingError(
                f"{where} line {line}: verb {seg.verb!r} (column verb; allowed: {allowed(VERBS)})"
            )
        for column, value in (("target", seg.target), ("held", seg.held)):
            if value not in places:
                raise RecordingError(
                    f"{where} line {line}: {column} {value!r} is neither a meta object, the support"
                    f" surface nor empty (column {column}; allowed: {allowed(places[1:])} or empty)"
                )
        if not isinstance(seg.subverb, str):
            raise RecordingError(f"{where} line {line}: subverb {seg.subverb!r} must be a string")


def known_bodies(meta: Meta) -> tuple[str, ...]:
    """The body names ``poses.csv`` may use, in the writer's order: head, hands, objects."""
    return (HEAD_BODY, *HAND_BODIES, *(o.name for o in meta.objects))


# --------------------------------------------------------------------------------- reading


def read_text_file(path: Path, what: str = "a recording@1 folder holds it") -> str:
    """A UTF-8 text file's contents; RecordingError naming the file if it is missing, a folder,
    unreadable or not UTF-8 (``what`` says what the file should be)."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(f"{path}: missing ({what})") from None
    except IsADirectoryError:
        raise RecordingError(f"{path}: is a folder; must be a file ({what})") from None
    except UnicodeDecodeError as e:
        raise RecordingError(
            f"{path}: not UTF-8 text (byte {e.start}: {e.reason}); must be UTF-8"
        ) from None
    except OSError as e:
        raise RecordingError(f"{path}: cannot read ({e.strerror}); must be readable") from None



def _read_meta(folder: Path) -> Meta:
    where = str(folder / META_FILE)
    try:
        d = json.loads(read_text_file(folder / META_FILE))
    except json.JSONDecodeError as e:
        raise RecordingError(
            f"{where} line {e.lineno} column {e.colno}: {e.msg}; must be a JSON object"
        ) from None
    return meta_from_json(d, where)


def _read_gaze(folder: Path) -> GazeSamples:
    where = str(folder / GAZE_FILE)
    table = _Table(where, read_text_file(folder / GAZE_FILE), GAZE_HEADER)
    g = GazeSamples(
        t_s=table.floats("t"),
        uv_px=np.stack(
            [table.floats("u", empty_is_nan=True), table.floats("v", empty_is_nan=True)], axis=1
        ),
        confidence=table.floats("confidence"),
    )
    _check_gaze(where, g, np.arange(table.n) + 2)
    return g


def _read_poses(folder: Path, meta: Meta) -> dict[str, BodyTrajectory]:
    where = str(folder / POSES_FILE)
    table = _Table(where, read_text_file(folder / POSES_FILE), POSES_HEADER)
    t = table.floats("t")
    body = np.array(table.columns["body"], dtype=object).reshape(table.n)
    xyz = np.stack([table.floats(c) for c in ("x", "y", "z")], axis=1)
    quat = np.stack([table.floats(c) for c in ("qw", "qx", "qy", "qz")], axis=1)
    lines = np.arange(table.n) + 2
    bodies = known_bodies(meta)
    _check_poses(where, t, body, xyz, quat, lines, bodies)
    poses = {}
    for name in bodies:
        rows = np.flatnonzero(body == name)
        if rows.size:
            poses[name] = BodyTrajectory(t_s=t[rows], xyz_m=xyz[rows], quat_wxyz=quat[rows])
    return poses


def _read_labels(folder: Path, meta: Meta) -> list[LabelSegment] | None:
    path = folder / LABELS_FILE
    if not path.exists():
        return None
    where = str(path)
    table = _Table(where, read_text_file(path), LABELS_HEADER)
    t_start, t_end = table.floats("t_start"), table.floats("t_end")
    c = table.columns
    labels = [
        LabelSegment(
            t_start_s=float(t_start[i]),
            t_end_s=float(t_end[i]),
            hand=c["hand"][i],
            verb=c["verb"][i],
            target=c["target"][i],
            held=c["held"][i],
            subverb=c["subverb"][i],
        )
        for i in range(table.n)
    ]
    _check_labels(where, labels, np.arange(table.n) + 2, meta)
    return labels


def read_recording(path: Path) -> Recording:
    """Loads a recording@1 folder, checking every row; raises RecordingError on any fault."""
    folder = Path(path)
    if not folder.is_dir():
        raise RecordingError(
            f"{folder}: not a folder; a recording@1 must be a folder holding {META_FILE},"
            f" {GAZE_FILE}, {POSES_FILE} (and {LABELS_FILE})"
        )
    meta = _read_meta(folder)
    return Recording(
        meta=meta,
        gaze=_read_gaze(folder),
        poses=_read_poses(folder, meta),
        labels=_read_labels(folder, meta),
    )


def validate_recording(path: Path) -> Recording:
    """Checks a folder against recording@1 (every file, row and reference) and returns it.

    Beyond :func:`read_recording`, it checks that every mesh (relative to the folder,
    absolute, or ``package://gaze_autonomy/...``) names an existing file.
    """
    rec = read_recording(path)
    folder = Path(path)
    meshes = [(f"objects[{i}].mesh", o.mesh) for i, o in enumerate(rec.meta.objects)]
    if rec.meta.support_surface.mesh is not None:
        meshes.append(("support_surface.mesh", rec.meta.support_surface.mesh))
    for key, mesh in meshes:
        try:
            resolve_uri(mesh, folder)
        except ModelError as e:
            raise RecordingError(
                f"{folder / META_FILE}: key '{key}': {e}; must name a mesh file (relative to"
                " the folder, absolute, or package://gaze_autonomy/...)"
            ) from None
    return rec


# --------------------------------------------------------------------------------- writing


def _format(values: np.ndarray) -> list[str]:
    """Shortest round-trip decimal strings; NaN as an empty field."""
    values = np.asarray(values, dtype=np.float64)
    cells = list(map(repr, values.tolist()))
    for i in np.flatnonzero(np.isnan(values)).tolist():
        cells[i] = ""
    return cells


def _csv_bytes(header: tuple[str, ...], columns: list[list[str]]) -> bytes:
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(header)
    writer.writerows(zip(*columns, strict=True))
    return out.getvalue().encode("utf-8")


def _gaze_bytes(g: GazeSamples, where: str) -> bytes:
    g = GazeSamples(
        t_s=np.asarray(g.t_s, dtype=np.float64),
        uv_px=np.asarray(g.uv_px, dtype=np.float64),
        confidence=np.asarray(g.confidence, dtype=np.float64),
    )
    _check_gaze(where, g, np.arange(len(g.t_s)) + 2)
    return _csv_bytes(
        GAZE_HEADER,
        [_format(g.t_s), _format(g.uv_px[:, 0]), _format(g.uv_px[:, 1]), _format(g.confidence)],
    )


def _poses_bytes(poses: dict[str, BodyTrajectory], meta: Meta, where: str) -> bytes:
    bodies = known_bodies(meta)
    unknown = sorted(set(poses) - set(bodies))
    if unknown:
        raise RecordingError(f"{where}: unknown body {unknown[0]!r} (known: {allowed(bodies)})")
    names = [b for b in bodies if b in poses]
    for name in names:
        traj = poses[name]
        m = len(traj.t_s)
        if np.shape(traj.xyz_m) != (m, 3) or np.shape(traj.quat_wxyz) != (m, 4):
            raise RecordingError(
                f"{where}: body {name}: t_s ({m},), xyz_m {np.shape(traj.xyz_m)}, quat_wxyz"
                f" {np.shape(traj.quat_wxyz)}; must be (M,), (M, 3), (M, 4)"
            )
    if names:
        t = np.concatenate([np.asarray(poses[b].t_s, dtype=np.float64) for b in names])
        rank = np.concatenate([np.full(len(poses[b].t_s), i) for i, b in enumerate(names)])
        body = np.concatenate([np.full(len(poses[b].t_s), b, dtype=object) for b in names])
        xyz = np.concatenate([np.asarray(poses[b].xyz_m, dtype=np.float64) for b in names])
        quat = np.concatenate([np.asarray(poses[b].quat_wxyz, dtype=np.float64) for b in names])
    else:
        t, rank = np.zeros(0), np.zeros(0, dtype=int)
        body, xyz, quat = np.zeros(0, dtype=object), np.zeros((0, 3)), np.zeros((0, 4))
    order = np.lexsort((rank, t))  # by time, ties by body order; stable within a body
    t, body, xyz, quat = t[order], body[order], xyz[order], quat[order]
    _check_poses(where, t, body, xyz, quat, np.arange(len(t)) + 2, bodies)
    return _csv_bytes(
        POSES_HEADER,
        [_format(t), list(body)]
        + [_format(xyz[:, k]) for k in range(3)]
        + [_format(quat[:, k]) for k in range(4)],
    )


def _labels_bytes(labels: list[LabelSegment], meta: Meta, where: str) -> bytes:
    _check_labels(where, labels, np.arange(len(labels)) + 2, meta)
    return _csv_bytes(
        LABELS_HEADER,
        [
            _format([s.t_start_s for s in labels]),
            _format([s.t_end_s for s in labels]),
            [s.hand for s in labels],
            [s.verb for s in labels],
            [s.target for s in labels],
            [s.held for s in labels],
            [s.subverb for s in labels],
        ],
    )


def recording_files(rec: Recording, path: Path) -> dict[str, bytes]:
    """The bytes of each file of ``rec`` as written to folder ``path`` (checked first)."""
    folder = Path(path)
    files = {META_FILE: _meta_bytes(rec.meta, str(folder / META_FILE))}
    with _no_cyclic_gc():
        files[GAZE_FILE] = _gaze_bytes(rec.gaze, str(folder / GAZE_FILE))
        files[POSES_FILE] = _poses_bytes(rec.poses, rec.meta, str(folder / POSES_FILE))
        if rec.labels is not None:
            files[LABELS_FILE] = _labels_bytes(rec.labels, rec.meta, str(folder / LABELS_FILE))
    return files


def write_recording(rec: Recording, path: Path) -> Path:
    """Writes ``rec`` as a recording@1 folder at ``path``, atomically (replacing any old one).

    Every check of the reader runs first, so a recording that is written can be read back;
    nothing is written when one fails. Files other than the recording's own (e.g. meshes
    next to an old folder) are not carried over.
    """
    folder = Path(path)
    files = recording_files(rec, folder)
    with atomic_directory(folder) as tmp:
        for name, data in files.items():
            (tmp / name).write_bytes(data)
    return folder
