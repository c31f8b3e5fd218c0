"""What each hand holds at each gaze step (the paper's hand object, HO), from a recording.

recording@1 stores no "held" state, so it is derived, the same way for synthetic and imported
recordings:

- From the annotation (``labels.csv``), when the recording has one: during a segment the hand
  holds the segment's ``held`` object (empty during a reach); a reach leaves its target in
  the hand; the object stays there until a ``set_down`` ends, a manipulation with a releasing
  subverb (close, screw: the lid stays on its container) ends, or the hand's next reach
  starts (a reach starts with an empty hand, which covers a release the annotation does not
  mark). Between segments the hand keeps what it had.
- From motion capture, when there are no labels but hand and object poses: a hand holds an
  object over a run of steps in which the object's pose in the hand frame stays put (it moves
  rigidly with the hand) and during which the object moves in the world; of several such
  objects (a lid seated on the pitcher being poured) the one whose surface is nearest the
  hand (its mesh, when given; else its centre of mass). An object held still and never moved
  is not seen as held this way.

Codes are positions in the given object list; -1 is an empty hand (or an object not in it).
"""

import numpy as np

from gaze_autonomy.errors import RecordingError, allowed
from gaze_autonomy.gaze.gaze_table import body_poses_at
from gaze_autonomy.recording.labels import RELEASING_SUBVERBS
from gaze_autonomy.recording.types import HAND_BODIES, HANDS, LabelSegment, Recording

EMPTY = -1
# Motion capture: relative displacement (m) and rotation (rad) of the object in the hand
# frame over POSE_LAG_S below which it moves rigidly with the hand; object displacement over
# the same lag above which it is moving; farthest hand–centre-of-mass distance of a grasp.
POSE_LAG_S = 1.0 / 6.0
RIGID_TOLERANCE_M = 0.005
RIGID_TOLERANCE_RAD = 0.05
MOVING_M = 0.01
MAX_GRASP_DISTANCE_M = 0.3
MAX_POSE_GAP_S = 0.1


def keep_dominant_hand(codes: np.ndarray, dominant_hand: str) -> np.ndarray:
    """``codes`` (T, 2) with the non-dominant hand's column emptied (FeatureConfig.hands)."""
    if dominant_hand not in HANDS:
        raise RecordingError(
            f"dominant_hand {dominant_hand!r} is not a hand; allowed: {allowed(HANDS)}"
        )
    out = np.array(codes, dtype=np.int64, copy=True)
    out[:, 1 - HANDS.index(dominant_hand)] = EMPTY
    return out


def hand_objects_from_labels(
    segments: list[LabelSegment], t_s: np.ndarray, object_names: tuple[str, ...]
) -> np.ndarray:
    """(T, 2) codes of the objects in the left and right hands at times ``t_s`` (module doc)."""
    t_s = np.asarray(t_s, dtype=float)
    code = {name: j for j, name in enumerate(object_names)}
    out = np.full((len(t_s), len(HANDS)), EMPTY, dtype=np.int64)
    for h, hand in enumerate(HANDS):
        segs = sorted((s for s in segments if s.hand == hand), key=lambda s: s.t_start_s)
        times, values = [-np.inf], [EMPTY]
        holding = EMPTY
        for k, s in enumerate(segs):
            if s.held:
                holding = code.get(s.held, EMPTY)
            elif s.verb == "reach":
                holding = EMPTY
            times.append(s.t_start_s)
            values.append(holding)
            if s.verb == "reach":
                holding = code.get(s.target, EMPTY)
            elif s.verb == "set_down" or s.subverb in RELEASING_SUBVERBS:
                holding = EMPTY
            # A later segment overlapping this one takes over from its start.
            if k + 1 == len(segs) or s.t_end_s <= segs[k + 1].t_start_s:
                times.append(s.t_end_s)
                values.append(holding)
        k = np.searchsorted(np.asarray(times), t_s, side="right") - 1
        out[:, h] = np.asarray(values)[k]
    return out


def _runs(mask: np.ndarray) -> np.ndarray:
    """Run labels (T,) of the True stretches of ``mask``: 1, 2, … ; 0 outside."""
    start = mask & ~np.concatenate([[False], mask[:-1]])
    return np.where(mask, np.cumsum(start), 0)


def hand_objects_from_poses(
    recording: Recording,
    t_s: np.ndarray,
    object_names: tuple[str, ...],
    meshes: list | None = None,
) -> np.ndarray:
    """(T, 2) codes of the held objects at times ``t_s`` from hand and object poses (module doc).

    ``meshes``: the objects' trimesh meshes (object frames), to tell which of several objects
    moving with a hand it grips; without them, the nearest centre of mass (meta) decides.
    """
    t_s = np.asarray(t_s, dtype=float)
    n, T = len(object_names), len(t_s)
    com = {o.name: o.center_of_mass for o in recording.meta.objects}
    com_O_m = np.array([com.get(name, (0.0, 0.0, 0.0)) for name in object_names], float)
    p_WO = np.empty((T, n, 3))
    R_WO = np.empty((T, n, 3, 3))
    ok_O = np.empty((T, n), dtype=bool)
    for j, name in enumerate(object_names):
        p_WO[:, j], R_WO[:, j], ok_O[:, j] = body_poses_at(recording, name, t_s, MAX_POSE_GAP_S)
    dt = np.median(np.diff(t_s)) if T > 1 else 1.0
    lag = max(1, int(round(POSE_LAG_S / dt / 2)))
    before = np.maximum(np.arange(T) - lag, 0)
    after = np.minimum(np.arange(T) + lag, T - 1)
    moving = np.linalg.norm(p_WO[after] - p_WO[before], axis=-1) > MOVING_M  # (T, n)
    out = np.full((T, len(HANDS)), EMPTY, dtype=np.int64)
    for h, body in enumerate(HAND_BODIES):
        p_WH, R_WH, ok_H = body_poses_at(recording, body, t_s, MAX_POSE_GAP_S)
        # The object's pose in the hand frame: p_HO = R_WHᵀ (p_WO − p_WH), R_HO = R_WHᵀ R_WO.
        p_HO = np.einsum("tij,tni->tnj", R_WH, p_WO - p_WH[:, None, :])  # (T, n, 3)
        R_HO = np.einsum("tij,tnik->tnjk", R_WH, R_WO)  # (T, n, 3, 3)
        shift = np.linalg.norm(p_HO[after] - p_HO[before], axis=-1)
        cos = (np.einsum("tnij,tnij->tn", R_HO[after], R_HO[before]) - 1.0) / 2.0
        turn = np.arccos(np.clip(cos, -1.0, 1.0))
        ok = ok_O & ok_H[:, None] & ok_O[after] & ok_O[before]
        ok &= (ok_H[after] & ok_H[before])[:, None]
        rigid = ok & (shift < RIGID_TOLERANCE_M) & (turn < RIGID_TOLERANCE_RAD)
        com_W = p_WO + np.einsum("tnij,nj->tni", R_WO, com_O_m)
        distance = np.linalg.norm(com_W - p_WH[:, None, :], axis=-1)
        held = np.zeros((T, n), dtype=bool)
        for j in range(n):
            runs = _runs(rigid[:, j])
            moved = np.bincount(runs, weights=moving[:, j], minlength=runs.max() + 1) > 0
            moved[0] = False
            held[:, j] = moved[runs] & (distance[:, j] < MAX_GRASP_DISTANCE_M)
        several = np.flatnonzero(held.sum(axis=1) > 1)
        if meshes is not None and len(several):
            # Hand position in each candidate's frame, then its distance to that mesh.
            p_OH = np.einsum("tnji,tnj->tni", R_WO[several], p_WH[several, None] - p_WO[several])
            for j in range(n):
                rows = several[held[several, j]]
                if len(rows):
                    k = np.searchsorted(several, rows)
                    _, d, _ = meshes[j].nearest.on_surface(p_OH[k, j])
                    distance[rows, j] = d
        nearest = np.argmin(np.where(held, distance, np.inf), axis=1)
        out[:, h] = np.where(held.any(axis=1), nearest, EMPTY)
    return out


def hand_objects(
    recording: Recording, t_s: np.ndarray, object_names: tuple[str, ...], meshes: list | None = None
) -> tuple[np.ndarray, str]:
    """(T, 2) held-object codes (left, right) and their source: 'labels', 'poses' or 'none'.

    Labels when the recording has them, else motion capture of both hands and every object,
    else every hand empty ('none': the hand-object features then carry nothing).
    """
    if recording.labels:
        return hand_objects_from_labels(recording.labels, t_s, object_names), "labels"
    bodies = set(HAND_BODIES) | set(object_names)
    if bodies <= set(recording.poses):
        return hand_objects_from_poses(recording, t_s, object_names, meshes), "poses"
    return np.full((len(t_s), len(HANDS)), EMPTY, dtype=np.int64), "none"

