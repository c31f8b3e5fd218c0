"""Watching a recording in meshcat: objects, hands, head, the gaze ray and the current label.

Works on any recording@1 (synthetic or imported). The objects are their meshes (the meta's
mesh URIs, catalogue colours), the hands simple boxes at their recorded poses, the head a
sphere; the gaze ray is rebuilt from the pixels exactly as the pipeline does
(:func:`gaze_autonomy.gaze.gaze_table.compute_gaze_table`) and drawn to its first hit, with a
marker on the hit; the label of the step (the paper's rule, :mod:`labels`) is a text board
floating over the table. Everything is animated into a meshcat recording (no physics), which
plays in the browser and exports to a self-contained HTML file. The meshcat instance is
passed in; this module never starts one.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import RecordingError
from gaze_autonomy.recording.io import GAZE_FILE, read_recording
from gaze_autonomy.recording.labels import step_labels
from gaze_autonomy.viz.camera import set_workspace_camera

FRAMES_PER_SECOND = 30.0
HAND_BOX_M = (0.09, 0.08, 0.03)
HAND_RGBA = (0.93, 0.76, 0.62, 1.0)
HEAD_RADIUS_M = 0.09
RAY_RADIUS_M = 0.0025
RAY_RGBA = (1.0, 0.1, 0.1, 0.9)
HIT_RADIUS_M = 0.008
BOARD_SIZE_M = (0.36, 0.06)  # label board width, height
TABLE_SIZE_M = (1.2, 0.8, 0.03)
VERB_TEXT = {"reach": "reach", "move": "move", "set_down": "set down", "manipulate": "manipulate"}


@dataclass
class ReplaySummary:
    """What a replay showed: frames, duration, the distinct labels, the valid-gaze share."""

    frames: int
    duration_s: float
    labels: list[str]
    valid_gaze_fraction: float


def _label_board(folder: Path, key: str, text: str) -> Path:
    """A textured quad (OBJ + MTL + PNG in ``folder``) showing ``text``; returns the OBJ."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w, h = BOARD_SIZE_M
    png = folder / f"{key}.png"
    fig = plt.figure(figsize=(6.0, 1.0), dpi=80)
    fig.text(0.5, 0.5, text, ha="center", va="center", fontsize=26, family="sans-serif")
    fig.savefig(png, facecolor="white")
    plt.close(fig)
    (folder / f"{key}.mtl").write_text(f"newmtl board\nKa 1 1 1\nKd 1 1 1\nmap_Kd {png.name}\n")
    obj = folder / f"{key}.obj"
    obj.write_text(
        f"mtllib {key}.mtl\n"
        f"v {-w / 2} 0 0\nv {w / 2} 0 0\nv {w / 2} 0 {h}\nv {-w / 2} 0 {h}\n"
        "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 -1 0\nusemtl board\n"
        "f 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n"
    )
    return obj


def _label_text(verb: str, target: str) -> str:
    return f"{VERB_TEXT.get(verb, verb)} {target.replace('_', ' ')}" if verb else "(idle)"


def _colour(name: str):
    from gaze_autonomy.errors import ModelError
    from gaze_autonomy.scene.catalogue import object_spec

    try:
        return object_spec(name).color_rgba
    except ModelError:
        return (0.7, 0.7, 0.7, 1.0)


def replay_frame_times(
    t_gaze_s: np.ndarray, t_start_s: float, t_end_s: float | None, where: str
) -> np.ndarray:
    """The animation's frame times from ``t_start_s`` to ``t_end_s`` (default: the last gaze
    sample); RecordingError if that span is empty or outside the recording."""
    last = float(t_gaze_s[-1])
    end = last if t_end_s is None else min(float(t_end_s), last)
    for name, value in (("--start", t_start_s), ("--end", t_end_s)):
        if value is not None and not (np.isfinite(value) and value >= 0.0):
            raise RecordingError(f"{where}: {name} {value}; must be a finite time >= 0 s")
    if not t_start_s < end:
        raise RecordingError(
            f"{where}: nothing to replay from --start {t_start_s:g} s to"
            f" {'--end ' if t_end_s is not None else ''}{end:g} s; --start must be before"
            f" --end and the gaze's end (it runs from {float(t_gaze_s[0]):g} s to {last:g} s)"
        )
    return np.arange(t_start_s, end, 1.0 / FRAMES_PER_SECOND)


def replay_recording(
    path: Path, meshcat, t_start_s: float = 0.0, t_end_s: float | None = None
) -> ReplaySummary:
    """Animates a recording@1 folder into ``meshcat``'s recording (then published).

    ``meshcat`` is a ``pydrake.geometry.Meshcat``; export the result with ``StaticHtml()``.
    """
    import tempfile

    from pydrake.geometry import Box, Cylinder, Mesh, Rgba, Sphere
    from pydrake.math import RigidTransform, RotationMatrix

    from gaze_autonomy.gaze.gaze_table import compute_gaze_table
    from gaze_autonomy.recording.types import HAND_BODIES, HEAD_BODY
    from gaze_autonomy.scene.packages import resolve_uri
    from gaze_autonomy.transforms import quat_to_matrix

    folder = Path(path)
    rec = read_recording(folder)
    t_gaze = rec.gaze.t_s
    if not len(t_gaze):
        raise RecordingError(
            f"{folder / GAZE_FILE}: no gaze samples; replay shows a recording with gaze"
            " (a motion-capture-only import has none: import the eye tracker into it)"
        )
    frames_t = replay_frame_times(t_gaze, t_start_s, t_end_s, str(folder / GAZE_FILE))
    table = compute_gaze_table(rec, base_dir=folder)
    labels = step_labels(rec, rec.gaze.t_s)

    def pose_at(body: str, t: np.ndarray):
        traj = rec.poses[body]
        k = np.clip(np.searchsorted(traj.t_s, t), 0, len(traj.t_s) - 1)
        return traj.xyz_m[k], quat_to_matrix(traj.quat_wxyz[k])

    def rt(p, R=None) -> RigidTransform:
        if R is None:
            return RigidTransform(np.asarray(p, dtype=float))
        return RigidTransform(
            RotationMatrix(np.asarray(R, dtype=float)), np.asarray(p, dtype=float)
        )

    root = "/replay"
    meshcat.Delete(root)
    set_workspace_camera(meshcat)
    names = [o.name for o in rec.meta.objects]
    for o in rec.meta.objects:
        mesh = resolve_uri(o.mesh, folder)
        meshcat.SetObject(f"{root}/objects/{o.name}", Mesh(str(mesh)), Rgba(*_colour(o.name)))
    # The table: a slab under the objects' starting positions (recordings carry only its height).
    z_table = rec.meta.support_surface.height or 0.0
    start_xy = np.array([rec.poses[n].xyz_m[0, :2] for n in names if n in rec.poses])
    centre = np.array([*start_xy.mean(axis=0), z_table - TABLE_SIZE_M[2] / 2])
    meshcat.SetObject(f"{root}/table", Box(*TABLE_SIZE_M), Rgba(0.55, 0.42, 0.3, 1.0))
    meshcat.SetTransform(f"{root}/table", rt(centre))
    for hand in HAND_BODIES:
        meshcat.SetObject(f"{root}/{hand}", Box(*HAND_BOX_M), Rgba(*HAND_RGBA))
    meshcat.SetObject(f"{root}/head", Sphere(HEAD_RADIUS_M), Rgba(0.9, 0.8, 0.7, 0.5))
    meshcat.SetObject(f"{root}/ray", Cylinder(RAY_RADIUS_M, 1.0), Rgba(*RAY_RGBA))
    meshcat.SetObject(f"{root}/hit", Sphere(HIT_RADIUS_M), Rgba(1.0, 0.9, 0.0, 1.0))
    # Label boards: one per distinct label, shown while it holds.
    keys = sorted({(v, t) for v, t in zip(labels.verb, labels.target, strict=True)})
    board_at = centre + np.array([0.0, 0.0, 0.35]) + np.array([0.0, 0.0, TABLE_SIZE_M[2] / 2])
    toward_head = rec.poses[HEAD_BODY].xyz_m[0] - board_at
    yaw = np.arctan2(toward_head[1], toward_head[0]) - np.pi / 2
    R_board = RotationMatrix.MakeZRotation(yaw + np.pi)
    board_paths = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i, key in enumerate(keys):
            obj = _label_board(Path(tmp), f"label{i}", _label_text(*key))
            board_paths[key] = f"{root}/labels/{i}"
            meshcat.SetObject(board_paths[key], Mesh(str(obj)), Rgba(1, 1, 1, 1))
            meshcat.SetTransform(board_paths[key], RigidTransform(R_board, board_at))
    meshcat.StartRecording(
        frames_per_second=FRAMES_PER_SECOND, set_visualizations_while_recording=False
    )
    k_gaze = np.clip(np.searchsorted(t_gaze, frames_t), 0, len(t_gaze) - 1)
    poses = {b: pose_at(b, frames_t) for b in (*names, *HAND_BODIES, HEAD_BODY) if b in rec.poses}
    shown = None
    for f, t in enumerate(frames_t):
        tr = float(t - t_start_s)
        for body, (p, R) in poses.items():
            path_b = f"{root}/objects/{body}" if body in names else f"{root}/{body}"
            meshcat.SetTransform(path_b, rt(p[f], R[f]), tr)
        k = k_gaze[f]
        ok = bool(table.valid[k])
        if ok:
            origin, d = table.ray_origin_W_m[k], table.ray_dir_W[k]
            hit = table.hit_W_m[k]
            length = float(np.linalg.norm(hit - origin)) if np.all(np.isfinite(hit)) else 1.0
            z = d / np.linalg.norm(d)
            x = np.cross(z, [0.0, 0.0, 1.0])
            x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
            R_ray = np.column_stack([x, np.cross(z, x), z])
            meshcat.SetTransform(f"{root}/ray", rt(origin + 0.5 * length * z, R_ray), tr)
            meshcat.SetProperty(f"{root}/ray/<object>", "scale", [1.0, 1.0, length], tr)
            if np.all(np.isfinite(hit)):
                meshcat.SetTransform(f"{root}/hit", rt(hit), tr)
        meshcat.SetProperty(f"{root}/ray", "visible", ok, tr)
        meshcat.SetProperty(
            f"{root}/hit", "visible", ok and bool(np.all(np.isfinite(table.hit_W_m[k]))), tr
        )
        key = (labels.verb[k], labels.target[k])
        if key != shown:
            for other, p_board in board_paths.items():
                meshcat.SetProperty(p_board, "visible", other == key, tr)
            shown = key
    meshcat.StopRecording()
    meshcat.PublishRecording()
    return ReplaySummary(
        frames=len(frames_t),
        duration_s=float(len(frames_t) / FRAMES_PER_SECOND),
        labels=[_label_text(*k) for k in keys],
        valid_gaze_fraction=float(np.mean(table.valid)),
    )
