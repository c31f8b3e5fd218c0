"""Where the eyes go: fixations planned from the hands' primitives, then eye movements.

Planning (per trial, a Python loop over primitives and fixations, never over samples):

1. Eye–hand coordination (Land, Mennie & Rusted 1999; Johansson et al. 2001): the eyes go to
   a primitive's target ``gaze_lead_s`` (~0.56 s) before the hand starts and leave
   ``gaze_leave_s`` (~0.61 s) before it ends, for the next target. The dominant hand's
   primitives own the gaze; the other hand's take what is left, and get a short glance with
   some probability when they start while the dominant hand works. Time owned by no
   primitive is free: look-ahead to the next target, a look at the table, or staying put.
2. Within an owned span, fixations of log-normal duration land on the task regions of the
   target and of the held object (handle, rim, inside, spout, contents, the set-down spot on
   the table; catalogue regions), nearest the action weighted most, never on the hands.
   Some fixations monitor elsewhere (Land et al. 1999; Land & Hayhoe 2001): a look at the
   table near the target, a look-ahead to the next object the task needs (Pelz & Canosa
   2001; Mennie et al. 2007), a look back at the object just left, a look at what the other
   hand holds or works on.
3. Saccades between fixations follow the main sequence: duration 21 ms + 2.2 ms/deg, with a
   minimum-jerk profile (peak velocity ≈ 1.875 × mean).

Sampling (vectorised over the 60 Hz samples): the true gaze ray from the tracked eye to the
fixated point (which moves with its object: pursuit comes free), plus fixational drift (a
random walk) and microsaccades (Poisson, 0.1–1°); blinks (Poisson, plus some with large
saccades), tracker dropouts and rare glitches. What the tracker reports is then distorted
as a real head-mounted tracker distorts it: the eye–camera parallax away from the
calibration depth, the subject's calibration bias (1–1.5°), headset slippage (a slow random
walk) and precision noise (0.1° RMS sample to sample), projected through the scene camera.
"""

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gaze_autonomy.human.hands import HandPlan, Look, PlannedPrimitive, nearest_looks
from gaze_autonomy.human.subjects import SubjectParams
from gaze_autonomy.human.workspace import Workspace

# Main sequence (FACTS.md): saccade duration = a + b · amplitude.
SACCADE_BASE_S = 0.021
SACCADE_PER_DEG_S = 0.0022
# Shortest fixation kept between two saccades (s), and the bounds of planned durations.
MIN_FIXATION_S = 0.06
FIXATION_BOUNDS_S = (0.08, 2.0)
# Eye–hand lead and leave bounds (s), and the shortest dwell on a target (s).
LEAD_BOUNDS_S = (0.05, 1.3)
LEAVE_BOUNDS_S = (0.1, 1.3)
MIN_DWELL_S = 0.35
# A glance at the other hand's target (s), and look-ahead fixations (median s, log sd).
GLANCE_S = (0.25, 0.5)
LOOKAHEAD_MEDIAN_S = 0.22
# A look back goes to an object left this recently (s).
LOOKBACK_S = 2.5
# Free time: chance of a look-ahead to the next target, of a table look (else stay).
FREE_LOOKAHEAD = 0.45
FREE_TABLE = 0.3
# Once an act has run this long (s) it needs no more guidance and the eyes wander more:
# look-aheads and table looks become WANDER_FACTOR times as likely (Land & Hayhoe 2001:
# gaze moves on to the next target as soon as the current one no longer needs it).
SETTLED_AFTER_S = 1.2
WANDER_FACTOR = 1.5
# Small refixations within a region: scatter of the fixated point about the region (m).
REGION_SCATTER_M = 0.006
# Time painting resolution (s).
PAINT_DT_S = 0.005


@dataclass
class FixationPlan:
    """The planned fixations of a trial, in time order.

    Fixation k holds from ``t_on_s[k]`` to ``t_off_s[k]``; the saccade to k + 1 fills
    [t_off_s[k], t_on_s[k + 1]). The fixated point is ``p_local[k]`` in body ``body[k]``'s
    frame (an object, or "table" = the world frame).
    """

    t_on_s: np.ndarray
    t_off_s: np.ndarray
    body: np.ndarray  # (K,) str
    p_local: np.ndarray  # (K, 3)
    kind: np.ndarray  # (K,) str: task, glance, lookahead, table, free
    primitive: np.ndarray  # (K,) int: owning primitive (index in HandPlan.primitives) or -1

    def __len__(self) -> int:
        return len(self.t_on_s)


def _paint_owners(plan: HandPlan, subject: SubjectParams, rng: np.random.Generator):
    """Runs of (t0, t1, primitive index or -1, kind) covering the trial."""
    n = int(np.ceil(plan.t_end_s / PAINT_DT_S)) + 1
    owner = np.full(n, -1)
    kind = np.zeros(n, dtype=int)  # 0 free, 1 task, 2 glance
    spans = []
    for prim in plan.primitives:
        lab = prim.label
        lead = np.clip(rng.normal(subject.gaze_lead_s, subject.gaze_lead_sd_s), *LEAD_BOUNDS_S)
        leave = np.clip(rng.normal(subject.gaze_leave_s, subject.gaze_leave_sd_s), *LEAVE_BOUNDS_S)
        a = max(0.0, lab.t_start_s - lead)
        b = max(lab.t_end_s - leave, a + MIN_DWELL_S)
        spans.append((a, b))

    def cells(a, b):
        return slice(int(a / PAINT_DT_S), min(n, int(np.ceil(b / PAINT_DT_S))))

    def paint(i, a, b, k, where=None):
        c = cells(a, b)
        keep = np.ones(c.stop - c.start, dtype=bool) if where is None else ~where[c]
        owner[c] = np.where(keep, i, owner[c])
        kind[c] = np.where(keep, k, kind[c])

    dominant = [i for i, p in enumerate(plan.primitives) if p.label.hand == subject.dominant_hand]
    others = [i for i, p in enumerate(plan.primitives) if p.label.hand != subject.dominant_hand]
    for i in others:
        paint(i, *spans[i], 1)
    busy = np.zeros(n, dtype=bool)  # the dominant hand's primitives own the gaze
    guiding = np.zeros(n, dtype=bool)  # ... and from arrival to the hand's start it is theirs
    for i in dominant:
        paint(i, *spans[i], 1)
        busy[cells(*spans[i])] = True
        guiding[cells(spans[i][0], plan.primitives[i].label.t_start_s)] = True
    for i in others:
        c = min(n - 1, int(spans[i][0] / PAINT_DT_S))
        if busy[c] and rng.random() < subject.other_hand_glance_probability:
            # Both hands starting together (two reaches): the eyes guide the dominant hand
            # first and visit the other hand's target once that hand is under way (Riek et
            # al. 2003: in bimanual aiming gaze goes to one target, then to the other).
            while c < n - 1 and guiding[c]:
                c += 1
            a = c * PAINT_DT_S
            if a < spans[i][1]:
                paint(i, a, a + rng.uniform(*GLANCE_S), 2, where=guiding)
    change = np.flatnonzero((np.diff(owner) != 0) | (np.diff(kind) != 0)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]])
    names = ("free", "task", "glance")
    return [
        (s * PAINT_DT_S, min(e * PAINT_DT_S, plan.t_end_s), int(owner[s]), names[kind[s]])
        for s, e in zip(starts, ends, strict=True)
        if s * PAINT_DT_S < plan.t_end_s
    ]


def _pick(looks: list[Look], rng: np.random.Generator, avoid: str = "") -> Look:
    w = np.array([lk.weight for lk in looks], dtype=float)
    names = [f"{lk.body}/{lk.region}" for lk in looks]
    if avoid in names and len(looks) > 1 and rng.random() < 0.6:
        w[names.index(avoid)] = 0.0
    return looks[int(rng.choice(len(looks), p=w / w.sum()))]


def _table_look_near(plan: HandPlan, body: str, t_s: float, rng: np.random.Generator) -> Look:
    """A point on the table beside an object (or anywhere in the work area)."""
    ws = plan.workspace
    p = plan.body_pose(body, np.array([t_s]))[0][0] if body in ws.objects else None
    return table_look_near(ws, body, p, rng)


def table_look_near(
    ws: Workspace, body: str, p_W_body: np.ndarray | None, rng: np.random.Generator
) -> Look:
    """A point on the table beside object ``body`` (at ``p_W_body``), or anywhere in the work
    area when ``body`` is not one of the workspace's objects."""
    if body in ws.objects:
        p = p_W_body
        r = ws.footprint_m[body] + rng.uniform(0.01, 0.08)
        a = rng.uniform(0.0, 2.0 * np.pi)
        xy = p[:2] + r * np.array([np.cos(a), np.sin(a)])
    else:
        xy = (
            ws.edge_xy
            + rng.uniform(0.1, 0.5) * ws.forward[:2]
            + rng.uniform(-0.4, 0.4) * ws.left[:2]
        )
    return Look("table", np.array([*xy, ws.table_z_m]), 1.0, "table")


def _involved(prim: PlannedPrimitive) -> set[str]:
    """The objects a primitive acts on or with (its target and the object in the hand)."""
    return {prim.label.target, prim.label.held} - {"", "table"}


def _object_looks(name: str) -> list[Look]:
    """Looks at an object as a whole: its regions nearest its centre of mass."""
    from gaze_autonomy.scene.catalogue import center_of_mass_m

    return nearest_looks(name, center_of_mass_m(name))


def _lookahead_looks(
    prims: list[PlannedPrimitive], i: int, t_s: float, rng: np.random.Generator
) -> list[Look] | None:
    """Looks at one of the next two objects the task will need that primitive i does not
    involve (locating, Land et al. 1999; look-aheads, Pelz & Canosa 2001), at the places the
    primitive that first needs it will look (the grasp site of a reach)."""
    own = _involved(prims[i])
    upcoming: list[tuple[str, PlannedPrimitive]] = []
    for p in prims:
        if p.label.t_start_s <= t_s:
            continue
        # A set-down's spot is located too (the free place on the table it will go to).
        spot = {"table"} if p.label.verb == "set_down" else set()
        for name in sorted((_involved(p) | spot) - own - {u for u, _ in upcoming}):
            upcoming.append((name, p))
        if len(upcoming) >= 2:
            break
    if not upcoming:
        return None
    name, p = upcoming[int(rng.integers(0, len(upcoming)))]
    looks = [lk for lk in p.looks if lk.body == name]
    if looks or name != "table":
        return looks or _object_looks(name)
    # A set-down whose spot is not chosen yet (the operator's later primitives, planned only as
    # far as the world tells): no place on the table to locate, so no look-ahead this time.
    return None


def _lookback_looks(prims: list[PlannedPrimitive], i: int, t_s: float) -> list[Look] | None:
    """Looks at the object the last finished primitive left (the lid just set down), if
    primitive i does not involve it and it finished within LOOKBACK_S."""
    own = _involved(prims[i])
    done = [p for p in prims if t_s - LOOKBACK_S < p.label.t_end_s <= t_s and _involved(p) - own]
    if not done:
        return None
    last = max(done, key=lambda p: p.label.t_end_s)
    left = _involved(last) - own
    return _object_looks(last.label.held if last.label.held in left else min(left))


def _other_hand_looks(plan: HandPlan, i: int, t_s: float) -> list[Look] | None:
    """Looks at what the other hand holds (steadying the pitcher, holding the mug) or works
    on, if primitive i does not involve it."""
    prim = plan.primitives[i]
    own = _involved(prim)
    other = "left" if prim.label.hand == "right" else "right"
    for name, track in plan.objects.items():
        if track.parent_at(t_s).parent == other:
            return None if name in own else _object_looks(name)
    for p in plan.primitives:
        if p.label.hand == other and p.label.t_start_s <= t_s < p.label.t_end_s:
            new = _involved(p) - own
            return [lk for lk in p.looks if lk.body in new] or None
    return None


def fixation_duration(subject: SubjectParams, rng: np.random.Generator) -> float:
    """One fixation's planned duration (s): the subject's log-normal, within bounds."""
    return float(
        np.clip(
            subject.fixation_median_s * np.exp(rng.normal(0.0, subject.fixation_log_sd)),
            *FIXATION_BOUNDS_S,
        )
    )


def scattered_point(look: Look, rng: np.random.Generator) -> np.ndarray:
    """The point a fixation lands on for ``look``: its region with a small scatter (none on
    the table, whose looks are already spread)."""
    scatter = rng.normal(0.0, REGION_SCATTER_M, 3) if look.body != "table" else np.zeros(3)
    return look.p_local + scatter


def free_fixation(
    rng: np.random.Generator,
    ahead: list[Look] | None,
    fallback: list[Look],
    last: Look | None,
    table: Callable[[str], Look],
) -> tuple[Look, str]:
    """A fixation in time no primitive owns: a look-ahead to the next target's looks
    (``ahead``; ``fallback`` when there is none and nothing was fixated yet), a table look
    beside the last fixated body (``table(body)``), or staying on the last look."""
    r = rng.random()
    if (r < FREE_LOOKAHEAD and ahead is not None) or last is None:
        return _pick(ahead if ahead is not None else fallback, rng), "lookahead"
    if r < FREE_LOOKAHEAD + FREE_TABLE:
        return table(last.body), "table"
    return last, "free"


def task_fixation(
    rng: np.random.Generator,
    subject: SubjectParams,
    own: list[Look],
    first: bool,
    glance: bool,
    t_in_act_s: float,
    last: Look | None,
    d_s: float,
    table: Callable[[], Look],
    ahead: Callable[[], list[Look] | None],
    back: Callable[[], list[Look] | None],
    other: Callable[[], list[Look] | None],
) -> tuple[Look, str, float]:
    """A fixation in a primitive's span: ``(look, kind, duration)``.

    The span's first fixation (and a glance) goes to the primitive's own looks; later ones
    are, with the subject's chances in this order, a table look beside the target
    (``table()``), a look-ahead (``ahead()``), a look back (``back()``), a look at the other
    hand's object (``other()``), else another of its own looks (avoiding the last region).
    The callables are asked only when their chance comes up (they may draw from ``rng``);
    one returning None falls through to the own looks. ``t_in_act_s`` is the time since the
    primitive started (after SETTLED_AFTER_S the eyes wander more); ``d_s`` the planned
    duration, shortened for look-aheads and look-backs.
    """
    r = rng.random()
    if t_in_act_s > SETTLED_AFTER_S:
        r /= WANDER_FACTOR
    avoid = f"{last.body}/{last.region}" if last is not None else ""
    # Cumulative chances of the looks away from the primitive's own places.
    p_table = subject.table_look_probability
    p_ahead = p_table + subject.lookahead_probability
    p_back = p_ahead + subject.lookback_probability
    p_other = p_back + subject.other_hand_look_probability
    if first or glance:
        return _pick(own, rng), "glance" if glance else "task", d_s
    if r < p_table:
        return table(), "table", d_s
    if r < p_ahead and (looks := ahead()):
        d_s = min(d_s, LOOKAHEAD_MEDIAN_S * float(np.exp(rng.normal(0.0, 0.3))))
        return _pick(looks, rng), "lookahead", d_s
    if p_ahead <= r < p_back and (looks := back()):
        d_s = min(d_s, LOOKAHEAD_MEDIAN_S * float(np.exp(rng.normal(0.0, 0.3))))
        return _pick(looks, rng), "lookback", d_s
    if p_back <= r < p_other and (looks := other()):
        return _pick(looks, rng), "other_hand", d_s
    return _pick(own, rng, avoid), "task", d_s


def plan_fixations(
    plan: HandPlan, subject: SubjectParams, rng: np.random.Generator
) -> FixationPlan:
    """The trial's fixation sequence (onsets only; see :func:`time_saccades` for offsets)."""
    runs = _paint_owners(plan, subject, rng)
    prims = plan.primitives
    t_on, body, p_local, kind, owner = [], [], [], [], []
    last = None  # the last Look fixated

    def add(t, look, k, i):
        nonlocal last
        t_on.append(t)
        body.append(look.body)
        p_local.append(scattered_point(look, rng))
        kind.append(k)
        owner.append(i)
        last = look

    def upcoming(t, skip):
        later = [p for p in prims if p.label.t_start_s > t]
        return later[min(skip, len(later) - 1)] if later else None

    for t0, t1, i, k in runs:
        t = t0
        first = True
        while t < t1 - MIN_FIXATION_S or (first and t < t1):
            d = fixation_duration(subject, rng)
            if t + d > t1 - MIN_FIXATION_S:
                d = t1 - t
            if k == "free":
                nxt = upcoming(t, 0)
                look, fk = free_fixation(
                    rng,
                    nxt.looks if nxt is not None else None,
                    prims[0].looks,
                    last,
                    lambda body_name, t=t: _table_look_near(plan, body_name, t, rng),
                )
                add(t, look, fk, -1)
            else:
                prim = prims[i]
                look, fk, d = task_fixation(
                    rng,
                    subject,
                    prim.looks,
                    first,
                    k == "glance",
                    t - prim.label.t_start_s,
                    last,
                    d,
                    table=lambda t=t, prim=prim: _table_look_near(plan, prim.label.target, t, rng),
                    ahead=lambda t=t, i=i: _lookahead_looks(prims, i, t, rng),
                    back=lambda t=t, i=i: _lookback_looks(prims, i, t),
                    other=lambda t=t, i=i: _other_hand_looks(plan, i, t),
                )
                add(t, look, fk, i)
            first = False
            t += d
    n = len(t_on)
    return FixationPlan(
        t_on_s=np.array(t_on),
        t_off_s=np.full(n, np.nan),
        body=np.array(body, dtype=object),
        p_local=np.array(p_local),
        kind=np.array(kind, dtype=object),
        primitive=np.array(owner, dtype=int),
    )


def fixation_points(
    plan: HandPlan,
    fix: FixationPlan,
    t_s: np.ndarray,
    index: np.ndarray,
    object_poses: dict | None = None,
) -> np.ndarray:
    """World points (N, 3) of fixations ``index`` (N,) at times ``t_s`` (N,).

    ``object_poses`` (name -> (p, q)) replaces the planned pose of those objects (the closed
    loop, where the robot moves them).
    """
    from gaze_autonomy.transforms import transform_points

    out = np.empty((len(t_s), 3))
    bodies = fix.body[index]
    for b in np.unique(bodies):
        rows = bodies == b
        if object_poses is not None and b in object_poses:
            p, q = (np.asarray(x, dtype=float) for x in object_poses[b])
            p = np.broadcast_to(p, (rows.sum(), 3))
            q = np.broadcast_to(q, (rows.sum(), 4))
        else:
            p, q = plan.body_pose(b, t_s[rows])
        out[rows] = transform_points(p, q, fix.p_local[index[rows]])
    return out


def time_saccades(plan: HandPlan, fix: FixationPlan, eye_W: np.ndarray) -> np.ndarray:
    """Sets ``fix.t_off_s`` from main-sequence saccade durations; returns amplitudes (deg).

    ``eye_W`` (3,) is the eye position the amplitudes are measured from. Amplitude k is the
    saccade that lands on fixation k (0 for the first).
    """
    k = np.arange(len(fix))
    p = fixation_points(plan, fix, fix.t_on_s, k)
    d = p - eye_W
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    amp = np.zeros(len(fix))
    amp[1:] = np.rad2deg(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1.0, 1.0)))
    dur = SACCADE_BASE_S + SACCADE_PER_DEG_S * amp
    t_on = fix.t_on_s.copy()
    t_off = np.empty(len(fix))
    for j in range(len(fix) - 1):
        # A fixation always lasts a little: a saccade that would start too early waits.
        t_off[j] = max(t_on[j + 1] - dur[j + 1], t_on[j] + MIN_FIXATION_S)
        t_on[j + 1] = max(t_on[j + 1], t_off[j] + dur[j + 1])
    t_off[-1] = max(plan.t_end_s, t_on[-1]) + 1.0
    fix.t_on_s, fix.t_off_s = t_on, t_off
    return amp


@dataclass
class EyeEvents:
    """Per-sample eye behaviour on the tracker's time grid, beside the planned fixations.

    ``fixational_deg`` (N, 2) is the drift + microsaccade offset accumulated since the current
    fixation began (two angles about axes across the line of sight); ``blink`` (N,) marks
    closed eyes; ``blinks_s`` (B, 2) the blink intervals; ``microsaccades`` their count.
    """

    t_s: np.ndarray
    fixational_deg: np.ndarray
    blink: np.ndarray
    blinks_s: np.ndarray
    microsaccades: int


# Blinks (FACTS.md): log-normal duration spread; the chance that a saccade larger than
# GAZE_EVOKED_DEG comes with a blink (Evinger et al. 1994: large gaze shifts often do).
BLINK_LOG_SD = 0.35
BLINK_BOUNDS_S = (0.07, 0.4)
GAZE_EVOKED_DEG = 20.0
GAZE_EVOKED_PROBABILITY = 0.15
MICROSACCADE_LOG_SD = 0.4


def segment_cumsum(x: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Cumulative sums of rows of ``x`` restarting (at the row itself) where ``start`` is True."""
    c = np.cumsum(x, axis=0)
    idx = np.maximum.accumulate(np.where(start, np.arange(len(x)), 0))
    base = np.where((idx > 0)[:, None], c[np.maximum(idx - 1, 0)], 0.0)
    return c - base


def make_eye_events(
    t_s: np.ndarray,
    fix: FixationPlan,
    amp_deg: np.ndarray,
    subject: SubjectParams,
    rng: np.random.Generator,
) -> EyeEvents:
    """Fixational eye movements and blinks on the sample times ``t_s`` (uniform grid)."""
    n = len(t_s)
    dt = float(t_s[1] - t_s[0]) if n > 1 else 1.0 / 60.0
    f = np.clip(np.searchsorted(fix.t_on_s, t_s, side="right") - 1, 0, len(fix) - 1)
    in_fixation = t_s < fix.t_off_s[f]
    start = np.concatenate([[True], f[1:] != f[:-1]])
    drift = rng.normal(0.0, subject.drift_deg_per_sqrt_s * np.sqrt(dt), (n, 2))
    events = (rng.random(n) < subject.microsaccade_rate_hz * dt) & in_fixation & ~start
    size = subject.microsaccade_median_deg * np.exp(rng.normal(0.0, MICROSACCADE_LOG_SD, n))
    angle = rng.uniform(0.0, 2.0 * np.pi, n)
    jumps = np.where(
        events[:, None], size[:, None] * np.stack([np.cos(angle), np.sin(angle)], 1), 0.0
    )
    offsets = segment_cumsum(drift + jumps, start)
    # Spontaneous blinks (Poisson) and blinks riding on large saccades.
    T = float(t_s[-1]) if n else 0.0
    m = rng.poisson(subject.blink_rate_per_min / 60.0 * T)
    onsets = list(rng.uniform(0.0, T, m))
    big = np.flatnonzero(amp_deg > GAZE_EVOKED_DEG)
    onsets += [float(fix.t_off_s[k - 1]) for k in big if rng.random() < GAZE_EVOKED_PROBABILITY]
    onsets = np.sort(np.array(onsets))
    durations = np.clip(
        subject.blink_median_s * np.exp(rng.normal(0.0, BLINK_LOG_SD, len(onsets))), *BLINK_BOUNDS_S
    )
    blinks = np.stack([onsets, onsets + durations], axis=1) if len(onsets) else np.zeros((0, 2))
    return EyeEvents(t_s, offsets, interval_mask(t_s, blinks), blinks, int(events.sum()))


def interval_mask(t_s: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """Whether each time lies in one of the [start, end) ``intervals`` (M, 2)."""
    mask = np.zeros(len(t_s), dtype=bool)
    for a, b in intervals:
        mask[np.searchsorted(t_s, a) : np.searchsorted(t_s, b)] = True
    return mask
