"""Importer of motion capture (C3D, read with ezc3d): rigid-body poses fitted to marker clusters.

Each body is named with the glob(s) of its markers (``box=boite:*``; several globs separated
by commas). Its reference layout is the markers in the first frame where all of them are
present; the body frame sits at their centroid with the lab axes of that frame (so the pose
at the reference frame is the centroid with the identity rotation). In every frame with at
least 3 markers present, the pose is the least-squares rigid fit (Kabsch/Umeyama without
scale) of the reference layout onto the present markers; frames with fewer than 3 markers,
or with the present ones (nearly) collinear, are dropped and counted. The RMS fit residual
(all fitted marker samples) and the worst frame's are reported, in mm.

Positions are converted to metres from ``POINT:UNITS`` (mm, cm or m); the world frame is the
c3d lab frame as recorded (z up for the usual Vicon/Qualisys set-ups: check it). Times are
frame / ``POINT:RATE`` from the first frame in the file; the file's first frame number is
kept as the original start. Analog channels are not imported (counted in the report).

A body's frame is its marker centroid, not the object model's frame (centre of its base):
a body that is a scene object gets ``center_of_mass`` (0, 0, 0) and the mesh given for it.
"""

import fnmatch
import math
import struct
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import RecordingError, allowed
from gaze_autonomy.recording.importers.assembly import (
    DEFAULT_SUPPORT_SURFACE,
    NO_CAMERA,
    UNKNOWN_TRIAL,
    TrialInfo,
)
from gaze_autonomy.recording.summary import stream_stats
from gaze_autonomy.recording.types import (
    HAND_BODIES,
    HEAD_BODY,
    BodyTrajectory,
    GazeSamples,
    Meta,
    ObjectEntry,
    PoseXyzQuat,
    Recording,
)
from gaze_autonomy.transforms import matrix_to_quat

UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
MIN_MARKERS = 3
MIN_RATE_HZ = 1e-3
# Ratio of the 2nd to the 1st principal spread of the present markers below which the
# rotation about their line is undetermined.
COLLINEAR_RATIO = 1e-6


@dataclass
class RigidFit:
    """Per-frame least-squares rigid poses of one marker cluster (NaN where not fitted)."""

    R: np.ndarray  # (F, 3, 3) rotation of the body in the world
    p_m: np.ndarray  # (F, 3) body origin in the world
    fitted: np.ndarray  # (F,) bool
    few_markers: np.ndarray  # (F,) bool: fewer than MIN_MARKERS present
    collinear: np.ndarray  # (F,) bool: enough markers but collinear
    frame_rms_m: np.ndarray  # (F,) RMS residual of the fitted frames
    rms_m: float  # RMS residual over every fitted marker sample


def fit_rigid_poses(reference_m: np.ndarray, markers_m: np.ndarray) -> RigidFit:
    """Kabsch fit of ``reference_m`` (N, 3, body frame) onto ``markers_m`` (F, N, 3; NaN: missing).

    Vectorised over frames: weighted centroids and cross-covariance of the present markers,
    one batched SVD, the reflection case corrected.
    """
    present = np.isfinite(markers_m).all(axis=2)  # (F, N)
    w = present.astype(float)
    n = w.sum(axis=1)  # (F,)
    safe_n = np.maximum(n, 1.0)[:, None]
    P = np.where(present[..., None], markers_m, 0.0)
    c_p = (w[..., None] * P).sum(axis=1) / safe_n  # (F, 3)
    c_l = (w @ reference_m) / safe_n  # (F, 3)
    Lc = (reference_m[None] - c_l[:, None]) * w[..., None]
    Pc = P - c_p[:, None]
    H = np.einsum("fni,fnj->fij", Lc, Pc)  # (F, 3, 3)
    spread = np.linalg.eigvalsh(np.einsum("fni,fnj->fij", Lc, Lc))  # ascending
    collinear = (n >= MIN_MARKERS) & (spread[:, 1] <= COLLINEAR_RATIO * spread[:, 2])
    few = n < MIN_MARKERS
    fitted = ~few & ~collinear
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)
    d = np.sign(np.linalg.det(V @ Ut))
    D = np.tile(np.eye(3), (len(H), 1, 1))
    D[:, 2, 2] = np.where(d == 0, 1.0, d)
    R = V @ D @ Ut
    p = c_p - np.einsum("fij,fj->fi", R, c_l)
    residual = np.einsum("fij,nj->fni", R, reference_m) + p[:, None] - P  # (F, N, 3)
    sq = (residual**2).sum(axis=2) * w  # (F, N)
    frame_rms = np.sqrt(sq.sum(axis=1) / safe_n[:, 0])
    total = w[fitted].sum()
    rms = float(np.sqrt(sq[fitted].sum() / total)) if total else float("nan")
    R[~fitted], p[~fitted], frame_rms[~fitted] = np.nan, np.nan, np.nan
    return RigidFit(R, p, fitted, few, collinear, frame_rms, rms)


@dataclass
class MocapPoses:
    """The bodies of one c3d file, times from 0 s, with the report of the fit."""

    poses: dict[str, BodyTrajectory]
    rate_hz: float
    start: dict  # original start: value, unit, clock, source
    report: dict


def parse_body_specs(specs: list[str]) -> dict[str, list[str]]:
    """``["box=boite:*", "head=glasses:*,cap:*"]`` → ``{"box": ["boite:*"], ...}``."""
    bodies: dict[str, list[str]] = {}
    for spec in specs:
        name, sep, globs = spec.partition("=")
        name = name.strip()
        patterns = [g.strip() for g in globs.split(",") if g.strip()]
        if not sep or not name or not patterns:
            raise RecordingError(f"--body {spec!r}: must be NAME=MARKER_GLOB[,MARKER_GLOB...]")
        if name in bodies:
            raise RecordingError(f"--body {spec!r}: body {name!r} given twice")
        bodies[name] = patterns
    return bodies


C3D_BLOCK = 512
C3D_MAGIC = 0x50
# Processor byte -> byte order of the header's words: Intel, DEC (little-endian), MIPS (big).
PROCESSORS = {84: "<", 85: "<", 86: ">"}


def check_c3d_layout(path: Path) -> None:
    """Checks that ``path`` is as long as its C3D header says, before ezc3d reads it.

    ezc3d loops forever on some files cut short inside the parameter section, so the
    header's own sizes are checked first: the parameter blocks, the data start and the
    frames × (4 words per point + the analog samples) × word size.
    """
    size = path.stat().st_size
    with open(path, "rb") as f:
        header = f.read(C3D_BLOCK)
        if len(header) < C3D_BLOCK or header[1] != C3D_MAGIC or header[0] < 2:
            raise RecordingError(
                f"{path}: no C3D header (a C3D file must start with a {C3D_BLOCK}-byte header"
                f" whose second byte is {C3D_MAGIC})"
            )
        start = (header[0] - 1) * C3D_BLOCK
        f.seek(start)
        parameters = f.read(4)
    if len(parameters) < 4 or parameters[3] not in PROCESSORS:
        raise RecordingError(
            f"{path}: truncated or damaged: no parameter section at byte {start}; must be a"
            " whole C3D file"
        )
    end = start + parameters[2] * C3D_BLOCK
    order = PROCESSORS[parameters[3]]
    points, analog, first, last = struct.unpack(order + "HHHH", header[2:10])
    (data_block,) = struct.unpack(order + "H", header[16:18])
    # A negative point scale means float samples (4 bytes), else integers (2). Only its sign
    # is needed: the sign bit's byte in Intel, DEC and MIPS floats.
    sign_byte = {84: 15, 85: 13, 86: 12}[parameters[3]]
    word = 4 if header[sign_byte] & 0x80 else 2
    frames = max(last - first + 1, 0)
    needed = max(end, (data_block - 1) * C3D_BLOCK + frames * (4 * points + analog) * word)
    if size < needed:
        raise RecordingError(
            f"{path}: truncated: {size} bytes, but its header describes {needed} (parameters,"
            f" {frames} frames of {points} points); must be a whole C3D file"
        )


def _point_parameter(params: dict, key: str, path: Path):
    try:
        return params["POINT"][key]["value"]
    except KeyError:
        raise RecordingError(f"{path}: no POINT:{key} parameter; a C3D file must have it") from None


def read_c3d_poses(src: Path, bodies: dict[str, list[str]]) -> MocapPoses:
    """Fits every body of ``bodies`` (name → marker globs) in the c3d file ``src``."""
    import ezc3d  # imported here: the reader is only needed for this format

    src = Path(src)
    if not src.is_file():
        raise RecordingError(f"{src}: not found (give the .c3d file)")
    if not bodies:
        raise RecordingError(f"{src}: no --body NAME=MARKER_GLOB given; nothing to import")
    check_c3d_layout(src)
    try:
        c3d = ezc3d.c3d(str(src))
    except (RuntimeError, OSError, ValueError, IndexError) as e:
        reason = str(e).split(":")[0].strip() or type(e).__name__
        raise RecordingError(
            f"{src}: not a readable c3d file ({reason}); must be a C3D motion-capture file"
        ) from None
    params = c3d["parameters"]
    labels = [str(s) for s in _point_parameter(params, "LABELS", src)]
    rates = np.asarray(_point_parameter(params, "RATE", src), dtype=float).ravel()
    rate_hz = float(rates[0]) if rates.size else math.nan
    if not (math.isfinite(rate_hz) and rate_hz >= MIN_RATE_HZ):
        raise RecordingError(
            f"{src}: POINT:RATE is {rate_hz!r}; must be a finite frame rate >= {MIN_RATE_HZ:g} Hz"
        )
    units = [str(u) for u in _point_parameter(params, "UNITS", src)]
    unit = units[0].strip().lower() if units else ""
    if unit not in UNIT_TO_M:
        raise RecordingError(f"{src}: POINT:UNITS {unit!r}; allowed: {allowed(UNIT_TO_M)}")
    points_m = np.moveaxis(c3d["data"]["points"][:3], 0, 2) * UNIT_TO_M[unit]  # (N, F, 3)
    n_frames = points_m.shape[1]
    first_frame = int(c3d["header"]["points"]["first_frame"])

    owner: dict[str, str] = {}
    poses, body_reports = {}, {}
    t_s = np.arange(n_frames) / rate_hz
    for name, patterns in bodies.items():
        idx = [
            i for i, lab in enumerate(labels) if any(fnmatch.fnmatchcase(lab, g) for g in patterns)
        ]
        if len(idx) < MIN_MARKERS:
            raise RecordingError(
                f"{src}: body {name!r} ({', '.join(patterns)}) matches {len(idx)} markers;"
                f" needs at least {MIN_MARKERS}. Markers: {', '.join(labels[:12])}"
                + (" ..." if len(labels) > 12 else "")
            )
        for i in idx:
            if labels[i] in owner:
                raise RecordingError(
                    f"{src}: marker {labels[i]!r} matches bodies {owner[labels[i]]!r} and {name!r}"
                )
            owner[labels[i]] = name
        markers = np.swapaxes(points_m[idx], 0, 1)  # (F, n, 3)
        complete = np.flatnonzero(np.isfinite(markers).all(axis=(1, 2)))
        if not complete.size:
            raise RecordingError(
                f"{src}: body {name!r}: no frame has all its {len(idx)} markers, so it has no"
                " reference layout; narrow the marker glob"
            )
        ref_frame = int(complete[0])
        reference = markers[ref_frame] - markers[ref_frame].mean(axis=0)
        fit = fit_rigid_poses(reference, markers)
        poses[name] = BodyTrajectory(
            t_s=t_s[fit.fitted],
            xyz_m=fit.p_m[fit.fitted],
            quat_wxyz=matrix_to_quat(fit.R[fit.fitted]),
        )
        body_reports[name] = {
            "markers": [labels[i] for i in idx],
            "reference_frame": ref_frame,
            "frames_fitted": int(fit.fitted.sum()),
            "frames_dropped_fewer_than_3_markers": int(fit.few_markers.sum()),
            "frames_dropped_collinear_markers": int(fit.collinear.sum()),
            "marker_samples_missing": int((~np.isfinite(markers).all(axis=2)).sum()),
            "rms_residual_mm": 1e3 * fit.rms_m,
            "max_frame_rms_residual_mm": float(1e3 * np.nanmax(fit.frame_rms_m))
            if fit.fitted.any()
            else None,
        }
    analog = c3d["data"]["analogs"]
    report = {
        "source": str(src),
        "frames": n_frames,
        "rate_hz": rate_hz,
        "units": unit,
        "markers_in_file": len(labels),
        "markers_not_in_any_body": len(labels) - len(owner),
        "analog_channels_not_imported": int(analog.shape[1]) if analog.size else 0,
        "frame": "the c3d lab frame as recorded, metres",
        "bodies": body_reports,
        "duration_s": stream_stats(t_s)["duration_s"],
    }
    start = {
        "value": first_frame / rate_hz,
        "unit": "s",
        "clock": f"c3d frame number / POINT:RATE (first frame {first_frame})",
        "source": "c3d",
    }
    return MocapPoses(poses, rate_hz, start, report)


def _object_entries(
    names: list[str], meta: Meta | None, meshes: dict[str, str]
) -> list[ObjectEntry]:
    """Meta objects for the bodies that are neither head nor hands (existing ones kept)."""
    existing = list(meta.objects) if meta is not None else []
    known = {o.name for o in existing}
    for name in names:
        if name in (HEAD_BODY, *HAND_BODIES) or name in known:
            continue
        if name not in meshes:
            raise RecordingError(
                f"body {name!r} is neither head, left_hand, right_hand nor an object of the"
                f" recording; give its mesh with --mesh {name}=FILE_OR_URI"
            )
        existing.append(ObjectEntry(name=name, mesh=meshes[name], center_of_mass=(0.0, 0.0, 0.0)))
        known.add(name)
    unused = sorted(set(meshes) - set(names))
    if unused:
        raise RecordingError(f"--mesh {unused[0]!r}: no --body of that name")
    return existing


def add_mocap(
    rec: Recording | None,
    mocap: MocapPoses,
    meshes: dict[str, str],
    time_offset_s: float = 0.0,
    info: TrialInfo = UNKNOWN_TRIAL,
) -> Recording:
    """``rec`` with the mocap poses merged in (times + ``time_offset_s``), or a poses-only one."""
    poses = {
        name: replace(traj, t_s=traj.t_s + time_offset_s) for name, traj in mocap.poses.items()
    }
    report = {**mocap.report, "time_offset_s": time_offset_s}
    start = {**mocap.start, "time_offset_s": time_offset_s}
    if rec is None:
        meta = Meta(
            subject=info.subject,
            activity=info.activity,
            trial=info.trial,
            dominant_hand=info.dominant_hand,
            gaze_rate_hz=0.0,
            pose_rate_hz=mocap.rate_hz,
            camera=NO_CAMERA,
            head_T_camera=PoseXyzQuat(),
            objects=_object_entries(list(poses), None, meshes),
            support_surface=DEFAULT_SUPPORT_SURFACE,
            extra={
                "import_report": {"c3d": report},
                "original_start_time": {"poses": start},
                "camera_placeholder": "no eye tracker imported: the camera is unused",
            },
        )
        empty = GazeSamples(np.zeros(0), np.zeros((0, 2)), np.zeros(0))
        return Recording(meta, empty, poses, None)
    clash = sorted(set(poses) & set(rec.poses))
    if clash:
        raise RecordingError(
            f"the recording already holds poses of {clash[0]!r}; name the body differently"
        )
    extra = dict(rec.meta.extra)
    extra["import_report"] = {**extra.get("import_report", {}), "c3d": report}
    extra["original_start_time"] = {**extra.get("original_start_time", {}), "poses": start}
    meta = replace(
        rec.meta,
        pose_rate_hz=mocap.rate_hz,
        objects=_object_entries(list(poses), rec.meta, meshes),
        extra=extra,
    )
    return Recording(meta, rec.gaze, {**rec.poses, **poses}, rec.labels)
