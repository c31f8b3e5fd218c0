"""The hands: an activity script turned into timed, minimum-jerk hand and object motion.

The planner walks the activity step by step (a barrier between steps, see ``activity.py``).
Per action it maps the roles onto the physical hands (the subject's dominant hand leads,
unless the roles swap, which happens more often the less lateralised the subject is). Each
primitive becomes one or more segments of the hand's track:

- reach: minimum-jerk from where the hand is to the target's grasp frame, arcing up and
  coming in along the grasp's approach axis; the object then moves with the hand.
- move: the held object, carried on a minimum-jerk arc, to where the next manipulation
  starts (the spoon's bowl over the mug, the pitcher beside it...), or next to the target.
- set_down: the object carried to a free spot on the table (``Workspace.free_spot``),
  lowered, released; the hand lifts off.
- manipulate: the subverb's motion (``manipulation.py``); close and screw leave the lid on
  its container, which then carries it.

Durations: reach/move/set-down take a + b·distance seconds (Fitts-like, fitted so the
paper's ~1.2 s average primitive comes out), manipulations a per-subverb nominal time; all
times the subject's speed factor and a log-normal per-execution factor. An idle empty hand
returns to its rest pose; the trial starts and ends with both hands at rest. Every primitive
also yields the places the eyes will look at for it (``Look``), used by ``gaze_model``.
"""

from dataclasses import dataclass, field

import numpy as np

from gaze_autonomy.human.activity import ROLES, Activity, Primitive, grasp_frames
from gaze_autonomy.human.manipulation import (
    HOVER_M,
    horizontal,
    inv,
    manipulation,
    mul,
    pivot_point,
    raised,
    start_pose,
    tool_point,
    upright,
)
from gaze_autonomy.human.motion import Hold, Keyframes, ObjectTrack, Pose, Track
from gaze_autonomy.human.subjects import SubjectParams
from gaze_autonomy.human.workspace import UP, Workspace, frame_pose, yaw_of
from gaze_autonomy.recording.types import HANDS, LabelSegment
from gaze_autonomy.transforms import quat_rotate

# Duration = a + b · distance (s, s/m) before the subject's factors.
DISTANCE_DURATION_S = {
    "reach": (0.45, 1.1),
    "move": (0.55, 1.2),
    "set_down": (0.75, 1.1),
    "retract": (0.40, 0.9),
}
MANIPULATE_DURATION_S = {
    "open": 1.3,
    "close": 1.4,
    "stir": 3.2,
    "scoop": 2.0,
    "drop": 1.1,
    "pour": 3.4,
    "screw": 2.4,
    "unscrew": 2.4,
    "lift": 0.9,
    "insert": 1.1,
    "spray": 2.2,
}
# A set-down: the object is carried to above its spot by this fraction of the primitive,
# reaches the table at the next, then the hand opens and lifts off.
SET_DOWN_HOVER = 0.62
SET_DOWN_CONTACT = 0.85
# Peak hand speed of natural reaches and carries stays below this (m/s); a minimum-jerk
# piece covering D in T peaks at 1.875 D / T.
PEAK_SPEED_M_S = 1.0
# An empty hand idle for longer than this (s) goes back to rest.
RETRACT_MIN_GAP_S = 1.3
# Quiet time before the first primitive and after the last one (s).
LEAD_IN_S = (1.0, 2.0)
LEAD_OUT_S = (0.8, 1.5)
# Weights of a primitive's looks, nearest region first.
REGION_WEIGHTS = (0.5, 0.25, 0.15, 0.1)
# Share of a primitive's looks that go to the held object rather than the target. The eyes
# guide the approach of one object to another by supervising both (Land, Mennie & Rusted
# 1999: kettle and lid; Land & Hayhoe 2001: "guiding ... the relative movements of two or
# three objects"), so a carried object gets a little more than half the looks of its move
# (less when set down, where the spot needs them); while manipulating, the moving part is the
# act (the lid coming off, the spoon working, the spout and its stream) and gets about two
# thirds (chosen values in those bounds, fitted to the paper's Activity 1 target classes).
HELD_LOOK_SHARE = {
    "move": 0.6,
    "set_down": 0.4,
    "open": 0.65,
    "close": 0.65,
    "unscrew": 0.65,
    "screw": 0.65,
    "lift": 0.65,
    "insert": 0.65,
    "stir": 0.7,
    "scoop": 0.7,
    "drop": 0.7,
    "pour": 0.7,
    "spray": 0.5,
}
# Manipulations whose target is a container and whose state the eyes check: the liquid
# being stirred or scooped, the level rising while pouring (Land et al. 1999: checking the
# water level). The container's contents become one of its places to look at.
CONTENTS_SUBVERBS = ("stir", "scoop", "drop", "pour")
IDENTITY_Q = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass
class Look:
    """A place the eyes may fixate for a primitive: a point fixed in a body (or the table).

    ``body`` is an object name or "table" (then ``p_local`` is in the world frame).
    """

    body: str
    p_local: np.ndarray
    weight: float
    region: str


@dataclass
class PlannedPrimitive:
    """One executed primitive: its annotation, the role that did it, where the eyes go."""

    label: LabelSegment
    role: str
    looks: list[Look]
    grasp_frame: str = ""  # for a reach: the target's frame the hand went to


@dataclass
class HandPlan:
    """A trial's hand and object motion, and its annotated primitives in start order."""

    workspace: Workspace
    hands: dict[str, Track]  # "left", "right": grasp-frame poses
    objects: dict[str, ObjectTrack]
    primitives: list[PlannedPrimitive]
    t_end_s: float
    roles: list[dict[str, str]] = field(default_factory=list)  # per action: role -> hand

    def parent_pose(self, name: str, t_s: np.ndarray) -> Pose:
        """Poses of a hand or an object at times ``t_s``."""
        if name in self.hands:
            return self.hands[name].pose(t_s)
        return self.objects[name].pose(t_s, self.parent_pose)

    def body_pose(self, body: str, t_s: np.ndarray) -> Pose:
        """Poses of a hand ("left"/"right"), an object, or the table (identity: world)."""
        t_s = np.atleast_1d(np.asarray(t_s, dtype=float))
        if body == "table":
            return np.zeros((len(t_s), 3)), np.tile(IDENTITY_Q, (len(t_s), 1))
        return self.parent_pose(body, t_s)

    def labels(self) -> list[LabelSegment]:
        """The per-hand annotation segments, in start order."""
        return [p.label for p in self.primitives]


def _spec(name):
    from gaze_autonomy.scene.catalogue import object_spec

    return object_spec(name)


def _regions(name: str) -> dict[str, np.ndarray]:
    return {k: np.array(f.xyz_m, dtype=float) for k, f in _spec(name).regions.items()}


def nearest_looks(
    name: str, p_ref_local: np.ndarray, weight: float = 1.0, contents: bool = False
) -> list[Look]:
    """Looks at ``name``'s fixation regions, the nearest to ``p_ref_local`` weighted most
    (with ``contents``, a container's ``contents`` frame comes first: what is checked)."""
    regions = _regions(name)
    order = sorted(regions, key=lambda k: float(np.linalg.norm(regions[k] - p_ref_local)))
    frames = _spec(name).frames
    if contents and "contents" in frames:
        regions["contents"] = np.array(frames["contents"].xyz_m, dtype=float)
        order.insert(0, "contents")
    w = np.array(REGION_WEIGHTS[: len(order)])
    w = weight * w / w.sum()
    return [Look(name, regions[k], float(wk), k) for k, wk in zip(order, w, strict=False)]


class _Planner:
    """Builds a HandPlan step by step (one instance per trial)."""

    def __init__(self, ws: Workspace, subject: SubjectParams, rng: np.random.Generator):
        self.ws, self.subject, self.rng = ws, subject, rng
        t0 = float(rng.uniform(*LEAD_IN_S))
        self.hands = {h: Track([Hold(0.0, t0, *ws.rest[h])]) for h in HANDS}
        self.objects = {}
        for name in ws.objects:
            track = ObjectTrack()
            X = ws.X_WO0[name]
            host = ws.riding.get(name)
            if host:
                track.attach(0.0, host, mul(inv(ws.X_WO0[host]), X))
            else:
                track.attach(0.0, "", X)
            self.objects[name] = track
        self.held = {h: "" for h in HANDS}
        self.grasp = {h: None for h in HANDS}
        self.last_verb = {h: "" for h in HANDS}
        self.primitives: list[PlannedPrimitive] = []
        self.t = t0
        self.roles: list[dict[str, str]] = []

    # ---------------------------------------------------------------- state queries
    def parent_pose(self, name: str, t_s) -> Pose:
        if name in self.hands:
            return self.hands[name].pose(t_s)
        return self.objects[name].pose(t_s, self.parent_pose)

    def pose_at(self, name: str, t_s: float) -> Pose:
        p, q = self.parent_pose(name, np.array([t_s]))
        return p[0], q[0]

    def _duration(
        self, key: str, distance_m: float, prim: Primitive | None, moving_fraction: float = 1.0
    ) -> float:
        if prim is not None and prim.duration_s > 0:
            nominal = prim.duration_s
        elif key in DISTANCE_DURATION_S:
            a, b = DISTANCE_DURATION_S[key]
            nominal = a + b * distance_m
        else:
            nominal = MANIPULATE_DURATION_S[key]
        s = self.subject
        T = nominal * s.duration_scale * np.exp(self.rng.normal(0.0, s.duration_log_sd))
        return float(max(T, 1.875 * distance_m / (PEAK_SPEED_M_S * moving_fraction)))

    def _resting_xy(self, exclude: set[str], t_s: float) -> dict[str, np.ndarray]:
        """(x, y) of the objects on the table (not carried, not riding) at ``t_s``."""
        out = {}
        for name, track in self.objects.items():
            a = track.parent_at(t_s)
            if name in exclude or a.parent in HANDS or a.parent in exclude:
                continue
            if a.parent:
                continue
            out[name] = self.pose_at(name, t_s)[0][:2]
        return out

    # ---------------------------------------------------------------- hand bookkeeping
    def _advance(self, hand: str, t_s: float) -> None:
        """Brings the hand's track to ``t_s``: back to rest if empty and idle long, else hold."""
        track = self.hands[hand]
        gap = t_s - track.t_end_s
        p_end, _ = track.segments[-1].end_pose()
        p_rest, q_rest = self.ws.rest[hand]
        distance = float(np.linalg.norm(p_rest - p_end))
        if not self.held[hand] and gap > RETRACT_MIN_GAP_S and distance > 0.03:
            T = self._duration("retract", distance, None)
            t0 = track.t_end_s + float(self.rng.uniform(0.05, 0.25))
            if t0 + T + 0.2 < t_s:
                track.hold_until(t0)
                p0, q0 = track.segments[-1].end_pose()
                track.append(
                    Keyframes([t0, t0 + T], [p0, p_rest], [q0, q_rest], lift_m=np.array([0.03]))
                )
        track.hold_until(t_s)

    def release(self, hand: str, t_s: float) -> None:
        """The hand lets go of what it holds (which stays where it is)."""
        name = self.held[hand]
        self.hands[hand].hold_until(t_s)
        self.objects[name].attach(t_s, "", self.pose_at(name, t_s))
        self.held[hand] = ""
        self.grasp[hand] = None

    # ---------------------------------------------------------------- primitives
    def primitive(
        self,
        role: str,
        hand: str,
        prim: Primitive,
        t_s: float,
        next_prim: Primitive | None,
        not_before_s: float | None,
    ) -> float:
        """Plans one primitive starting at ``t_s``; returns its end time."""
        self._advance(hand, t_s)
        track = self.hands[hand]
        p_h, q_h = track.segments[-1].end_pose()
        verb = prim.verb
        grasp_frame = ""
        if verb == "reach":
            X_WT = self.pose_at(prim.target, t_s)
            frame = prim.frame or nearest_grasp_frame(prim.target, X_WT, p_h)
            X_OG = frame_pose(_spec(prim.target).frames[frame])
            goal = mul(X_WT, X_OG)
            D = float(np.linalg.norm(goal[0] - p_h))
            T = self._duration("reach", D, prim)
            z_G = quat_rotate(goal[1], UP)
            track.append(
                Keyframes(
                    [t_s, t_s + T],
                    [p_h, goal[0]],
                    [q_h, goal[1]],
                    lift_m=np.array([0.03 + 0.1 * D * self.rng.uniform(0.6, 1.4)]),
                    approach_m=-self.rng.uniform(0.03, 0.07) * z_G[None, :],
                )
            )
            t_end = t_s + T
            self.objects[prim.target].attach(t_end, hand, inv(X_OG))
            self.held[hand], self.grasp[hand] = prim.target, X_OG
            looks = nearest_looks(prim.target, X_OG[0])
            grasp_frame = frame
        elif verb == "move":
            t_end, looks = self._move(hand, prim, t_s, next_prim, not_before_s)
        elif verb == "set_down":
            t_end, looks = self._set_down(hand, prim, t_s)
        else:
            t_end, looks = self._manipulate(hand, prim, t_s)
        self.last_verb[hand] = verb
        label = LabelSegment(
            t_start_s=float(t_s),
            t_end_s=float(t_end),
            hand=hand,
            verb=verb,
            target=prim.target,
            held=prim.held,
            subverb=prim.subverb,
        )
        self.primitives.append(PlannedPrimitive(label, role, looks, grasp_frame))
        return t_end

    def _nozzle_yaw(self, held: str, t_s: float) -> float:
        for name, track in self.objects.items():
            a = track.parent_at(t_s)
            if a.parent == held and _spec(name).fits_on == held:
                return yaw_of(a.X_PO[1])
        return 0.0

    def _move(self, hand, prim, t_s, next_prim, not_before_s):
        held, target = prim.held, prim.target
        X_OG = self.grasp[hand]
        X_held = self.pose_at(held, t_s)
        p_hand = self.pose_at(hand, t_s)[0]
        # A target carried by the other hand is aimed at where it will be when that hand stops.
        t_target = max(t_s, not_before_s or t_s)
        if target != "table":
            X_tgt = self.pose_at(target, t_target)
        if target == "table":
            xy = self._spot(held, t_s, prefer_current=False)
            goal = raised((np.array([*xy, self.ws.table_z_m]), upright(X_held)[1]), HOVER_M)
            looks = _table_looks(xy, self.ws)
        else:
            goal, looks = carry_goal_and_looks(
                held, target, next_prim, X_held, X_tgt, p_hand, self.ws, self._nozzle_yaw(held, t_s)
            )
        D = float(np.linalg.norm(goal[0] - X_held[0]))
        T = self._duration("move", D, prim)
        t_end = max(t_s + T, (not_before_s or 0.0) + 0.05)
        lift = min(0.12, 0.04 + 0.15 * D) * self.rng.uniform(0.7, 1.3)
        self.hands[hand].append(
            Keyframes(
                [t_s, t_end],
                [X_held[0], goal[0]],
                [X_held[1], goal[1]],
                lift_m=np.array([lift]),
                X_FB=X_OG,
            )
        )
        return t_end, looks

    def _spot(self, name: str, t_s: float, prefer_current: bool) -> np.ndarray:
        riders = {n for n, tr in self.objects.items() if tr.parent_at(t_s).parent == name}
        others = self._resting_xy({name} | riders, t_s)
        prefer = self.pose_at(name, t_s)[0][:2] if prefer_current else self.ws.X_WO0[name][0][:2]
        return self.ws.free_spot(name, others, prefer, self.rng)

    def _set_down(self, hand, prim, t_s):
        held = prim.held
        X_OG = self.grasp[hand]
        X_held = self.pose_at(held, t_s)
        xy = self._spot(held, t_s, prefer_current=self.last_verb[hand] == "move")
        goal = (np.array([*xy, self.ws.table_z_m]), upright(X_held)[1])
        hover = raised(goal, HOVER_M)
        D = float(np.linalg.norm(goal[0] - X_held[0]))
        T = self._duration("set_down", D, prim, SET_DOWN_HOVER)
        t_contact = t_s + SET_DOWN_CONTACT * T
        t_mid = t_s + SET_DOWN_HOVER * T
        lift = min(0.10, 0.02 + 0.12 * D) * self.rng.uniform(0.7, 1.3)
        track = self.hands[hand]
        track.append(
            Keyframes(
                [t_s, t_mid, t_contact],
                [X_held[0], hover[0], goal[0]],
                [X_held[1], hover[1], goal[1]],
                lift_m=np.array([lift, 0.0]),
                X_FB=X_OG,
            )
        )
        self.objects[held].attach(t_contact, "", goal)
        p_g, q_g = track.segments[-1].end_pose()
        z_G = quat_rotate(q_g, UP)
        off = p_g - 0.04 * z_G + 0.02 * UP
        track.append(Keyframes([t_contact, t_s + T], [p_g, off], [q_g, q_g]))
        self.held[hand], self.grasp[hand] = "", None
        return t_s + T, _with_held(_table_looks(xy, self.ws), held, np.zeros(3), "set_down")

    def _manipulate(self, hand, prim, t_s):
        held, target = prim.held, prim.target
        X_OG = self.grasp[hand]
        X_held = self.pose_at(held, t_s)
        X_tgt = self.pose_at(target, t_s)
        T = self._duration(prim.subverb, 0.0, prim)
        segment, releases = manipulation(
            prim.subverb, held, target, t_s, t_s + T, X_held, X_tgt, X_OG, self.ws, self.rng
        )
        self.hands[hand].append(segment)
        t_end = t_s + T
        X_end = mul(segment.end_pose(), inv(X_OG))
        X_mid = self.pose_at(hand, t_s + 0.5 * T)
        looks = manipulation_looks(prim.subverb, held, target, mul(X_mid, inv(X_OG)), X_tgt, X_OG)
        if releases:
            self.objects[held].attach(t_end, target, mul(inv(X_tgt), X_end))
            self.held[hand], self.grasp[hand] = "", None
        return t_end, looks

    def finish(self) -> float:
        """Both hands back at rest; returns the trial's end time."""
        t = max(tr.t_end_s for tr in self.hands.values())
        t_end = t + RETRACT_MIN_GAP_S + float(self.rng.uniform(*LEAD_OUT_S))
        for hand in HANDS:
            self._advance(hand, t_end)
        return t_end


def working_point_local(subverb: str, held: str) -> np.ndarray:
    """The held object's working point (its frame) for ``subverb``."""
    if subverb in ("stir", "scoop", "drop"):
        return tool_point(held)
    if subverb == "pour":
        return pivot_point(held)[0]
    return np.zeros(3)


def _working_point(subverb: str, held: str, X_W_held: Pose) -> np.ndarray:
    """The held object's working point in the world when it is at ``X_W_held``."""
    return mul(X_W_held, (working_point_local(subverb, held), IDENTITY_Q))[0]


def nearest_grasp_frame(name: str, X_WO: Pose, p_hand: np.ndarray) -> str:
    """The grasp frame of object ``name`` (at ``X_WO``) nearest the hand at ``p_hand``."""
    frames = grasp_frames(name)
    d = [np.linalg.norm(mul(X_WO, frame_pose(_spec(name).frames[f]))[0] - p_hand) for f in frames]
    return frames[int(np.argmin(d))]


def carry_goal_and_looks(
    held: str,
    target: str,
    next_prim: Primitive | None,
    X_held: Pose,
    X_tgt: Pose,
    p_hand: np.ndarray,
    ws: Workspace,
    nozzle_yaw_rad: float,
) -> tuple[Pose, list[Look]]:
    """Where a move carries ``held`` toward object ``target``, and the looks that guide it.

    Before a manipulation of the target the goal is where it starts (the spoon's bowl over
    the mug, the pitcher beside it...), else next to the target; the looks share the
    target's places nearest the goal and the held object's working part (HELD_LOOK_SHARE).
    """
    if next_prim is not None and next_prim.verb == "manipulate" and next_prim.target == target:
        goal = start_pose(
            next_prim.subverb, held, target, X_held, X_tgt, p_hand, ws, nozzle_yaw_rad
        )
        p_work = _working_point(next_prim.subverb, held, goal)
        looks = _with_held(
            nearest_looks(target, mul(inv(X_tgt), (p_work, IDENTITY_Q))[0]),
            held,
            working_point_local(next_prim.subverb, held),
            "move",
        )
        return goal, looks
    toward = horizontal(X_tgt[0] - X_held[0])
    gap = ws.footprint_m[target] + ws.footprint_m[held] + 0.02
    p = np.array([*(X_tgt[0][:2] - gap * toward[:2]), ws.table_z_m + 0.03])
    goal = (p, upright(X_held)[1])
    looks = _with_held(
        nearest_looks(target, mul(inv(X_tgt), (p, IDENTITY_Q))[0]), held, np.zeros(3), "move"
    )
    return goal, looks


def manipulation_looks(
    subverb: str, held: str, target: str, X_W_held: Pose, X_tgt: Pose, X_OG: Pose
) -> list[Look]:
    """The looks of manipulating ``target`` with ``held`` (at ``X_W_held``, gripped at X_OG).

    The target's places nearest the held object's working point (a container's contents
    first where it is checked) and the held object's own; a spoon working inside a
    container shows only its handle above the rim: the eyes look at that, or into the
    container, never at the hidden bowl.
    """
    p_work = _working_point(subverb, held, X_W_held)
    inside = subverb in ("stir", "scoop")
    return _with_held(
        nearest_looks(
            target,
            mul(inv(X_tgt), (p_work, IDENTITY_Q))[0],
            contents=subverb in CONTENTS_SUBVERBS,
        ),
        held,
        X_OG[0] if inside else working_point_local(subverb, held),
        subverb,
        hidden=_inside_regions(held, X_W_held, target, X_tgt) if inside else (),
    )


def _with_held(
    target_looks: list[Look],
    held: str,
    p_ref_local: np.ndarray,
    key: str,
    hidden: tuple[str, ...] | set[str] = (),
) -> list[Look]:
    """The target's looks and the held object's (but its ``hidden`` regions), shared as
    HELD_LOOK_SHARE[key] says; a held object with nothing in sight leaves all to the target."""
    held_looks = [lk for lk in nearest_looks(held, p_ref_local) if lk.region not in hidden]
    share = HELD_LOOK_SHARE[key] if held_looks else 0.0
    total = sum(lk.weight for lk in target_looks)
    scaled = [
        Look(lk.body, lk.p_local, lk.weight * (1.0 - share) / total, lk.region)
        for lk in target_looks
    ]
    held_total = sum(lk.weight for lk in held_looks)
    return scaled + [
        Look(lk.body, lk.p_local, lk.weight * share / held_total, lk.region) for lk in held_looks
    ]


def _inside_regions(held: str, X_W_held: Pose, container: str, X_W_container: Pose) -> set[str]:
    """The regions of ``held`` (at pose ``X_W_held``) that lie inside ``container``: below
    its rim and within its footprint, hidden by its wall."""
    spec = _spec(container)
    radius = 0.5 * min(spec.extents_m[0], spec.extents_m[1])
    out = set()
    for name, p in _regions(held).items():
        p_C = mul(inv(X_W_container), mul(X_W_held, (p, IDENTITY_Q)))[0]
        if p_C[2] < spec.extents_m[2] and np.hypot(p_C[0], p_C[1]) < radius:
            out.add(name)
    return out


def _table_looks(xy: np.ndarray, ws: Workspace) -> list[Look]:
    """Looks at a set-down spot: its centre, and its near side (toward the person)."""
    c = np.array([*xy, ws.table_z_m])
    return [Look("table", c, 0.55, "spot"), Look("table", c - 0.04 * ws.forward, 0.2, "spot_near")]


def plan_hands(
    activity: Activity, ws: Workspace, subject: SubjectParams, rng: np.random.Generator
) -> HandPlan:
    """Plans a whole trial of ``activity`` by ``subject`` in workspace ``ws``."""
    planner = _Planner(ws, subject, rng)
    steps_by_role = {role: [] for role in ROLES}
    for action in activity.actions:
        for step in action.steps:
            for role in ROLES:
                if getattr(step, role) is not None:
                    steps_by_role[role].append(getattr(step, role))
    cursor = {role: 0 for role in ROLES}
    dominant = subject.dominant_hand
    other = HANDS[1 - HANDS.index(dominant)]
    role_hand = {"dominant": dominant, "other": other}
    for action in activity.actions:
        if not any(planner.held.values()):
            swap = rng.random() < subject.role_swap_probability
            role_hand = {
                "dominant": other if swap else dominant,
                "other": dominant if swap else other,
            }
        planner.roles.append(dict(role_hand))
        for step in action.steps:
            t = planner.t
            for role in step.release:
                planner.release(role_hand[role], t)
            prims = [(r, getattr(step, r)) for r in ROLES if getattr(step, r) is not None]
            # A hand aiming at what the other hand carries goes after it (and waits for it).
            if len(prims) == 2 and prims[1][1].held and prims[1][1].held == prims[0][1].target:
                prims.reverse()
            ends = []
            for k, (role, prim) in enumerate(prims):
                cursor[role] += 1
                nxt = (
                    steps_by_role[role][cursor[role]]
                    if cursor[role] < len(steps_by_role[role])
                    else None
                )
                start = t if k == 0 else t + max(0.0, float(rng.normal(0.08, 0.1)))
                wait = ends[0] if k == 1 and prim.target == prims[0][1].held else None
                ends.append(planner.primitive(role, role_hand[role], prim, start, nxt, wait))
            pause = subject.pause_median_s * float(np.exp(rng.normal(0.0, 0.5)))
            planner.t = max(ends, default=t) + pause
    t_end = planner.finish()
    prims = sorted(planner.primitives, key=lambda p: p.label.t_start_s)
    return HandPlan(ws, planner.hands, planner.objects, prims, t_end, planner.roles)
