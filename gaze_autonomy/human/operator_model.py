"""The simulated operator's behaviour, one 60 Hz step at a time: pure functions over a state.

The person in the closed loop cannot use their hands; the robot acts for them. Each step
(:func:`operator_step`) takes the operator's state and what the person sees
(:class:`~gaze_autonomy.human.world_view.WorldView`) and returns the next state, whose
``out`` holds what the tracker, the head tracker and the buttons report. Nothing is
planned ahead in time: the intent follows the world, the eyes follow the intent.

Intent: the activity's dominant-hand primitives, in order. The next one starts when the
world shows the current one done (its post-condition, :func:`world_view.primitive_done`), or
after ``patience_s``. If the world does not fit the intended primitive (the gripper holds
something else, or lost what the primitive needs), the operator first wants that mended: set
the wrong object down, or fetch the needed one (a *recovery* intent). A robot visibly doing
something else (:func:`world_view.wrong_action`) for ``EVIDENCE_S`` is vetoed after the
operator's recognition reaction time, and the eyes go back to the intended target. Idle
periods (``OperatorConfig.idle_*``) hold no intent: looking around, resting the eyes on an
object, talking to someone beside the table.

Gaze: the corpus's own behaviour (``gaze_model``: the same look choices, fixation durations,
monitoring looks, region weights; ``hands``: the same places to look per primitive, computed
from the world as it is): the first fixation of an intent goes to its target; the person's
own hand would have started ``lead`` (~0.56 s, Land et al. 1999) after the eyes arrived, which
is the intent's ``go_s``. While the robot carries, the looks share the held object (which the
fixated point rides on: pursuit) and where it goes. Saccades follow the main sequence, the
head shares large shifts (``head``), fixational drift, microsaccades, blinks and the tracker's
bias, slippage, noise and losses are the corpus's models, drawn online.

Randomness: step k draws from ``SeedSequence((seed, OPERATOR_RUN_STREAM, operator, run, 1, k))``
alone, so a run is the same whatever else happens in the process, and state is all there is.
"""

import copy
import functools
import math
from dataclasses import dataclass, field

import numpy as np

from gaze_autonomy.errors import ConfigError, allowed
from gaze_autonomy.human.activity import SUBVERBS, Activity, Primitive
from gaze_autonomy.human.gaze_model import (
    BLINK_BOUNDS_S,
    BLINK_LOG_SD,
    GAZE_EVOKED_DEG,
    GAZE_EVOKED_PROBABILITY,
    LEAD_BOUNDS_S,
    MICROSACCADE_LOG_SD,
    MIN_FIXATION_S,
    SACCADE_BASE_S,
    SACCADE_PER_DEG_S,
    _lookahead_looks,
    _lookback_looks,
    _object_looks,
    _pick,
    fixation_duration,
    free_fixation,
    scattered_point,
    table_look_near,
    task_fixation,
)
from gaze_autonomy.human.generator import _slerp_dirs, _turn
from gaze_autonomy.human.hands import (
    Look,
    PlannedPrimitive,
    _table_looks,
    _with_held,
    carry_goal_and_looks,
    manipulation_looks,
    nearest_grasp_frame,
    nearest_looks,
)
from gaze_autonomy.human.head import (
    HEAD_ONSET_DELAY_S,
    HeadPlan,
    gaze_angles,
    head_turn_duration_s,
    head_turn_rad,
    neck_pivot_W,
)
from gaze_autonomy.human.motion import min_jerk
from gaze_autonomy.human.subjects import SubjectParams
from gaze_autonomy.human.tracker import (
    BLINK_EDGE_SAMPLES,
    DROPOUT_BOUNDS_S,
    DROPOUT_LOG_SD,
    DROPOUT_MEDIAN_S,
    EDGE_CONFIDENCE,
    EYE_H_M,
    EYELID_ARTEFACT_DEG,
    GAZE_RATE_HZ,
    GLITCH_CONFIDENCE,
    GLITCH_FRACTION,
    GLITCH_SD_DEG,
    VALID_CONFIDENCE,
)
from gaze_autonomy.human.workspace import Workspace, frame_pose
from gaze_autonomy.human.world_view import (
    Progress,
    WorldView,
    arrived,
    carried_off,
    primitive_done,
    receded_after_veto,
    settled_for_act,
    taken_from_act,
    target_distance_m,
    wrong_action,
)
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.catalogue import object_spec
from gaze_autonomy.transforms import quat_rotate, quat_to_matrix

STEP_S = 1.0 / GAZE_RATE_HZ
# Saccade latency: the eyes move this long after what makes them move (FACTS.md: 180-200 ms).
SACCADE_LATENCY_S = (0.18, 0.20)
# Recognition reaction time (s): a stimulus to answer among others to ignore; Laming (1968),
# as summarised by Kosinski's review of reaction times (2013): 384 ms on average, against
# 220 ms for simple reactions. Per operator: N(0.384, 0.05), within these bounds.
REACTION_MEAN_S = 0.384
REACTION_SD_S = 0.05
REACTION_BOUNDS_S = (0.25, 0.6)
# A wrong action must be seen this long (s) before the reaction starts (not a flicker).
EVIDENCE_S = 0.1
# Buttons stay pressed this long (s); after a veto the operator waits this long before the
# next one (the robot is stopping).
PRESS_S = 0.3
VETO_REFRACTORY_S = 1.5
# Stop: the gripper this close to the operator's eyes (m).
STOP_DISTANCE_M = 0.25
# Idle talk: the other person sits beside the table, their face at this height (m).
TALK_FACE_Z_M = 1.15
TALK_SIDE_M = 0.9
TALK_SCATTER_M = 0.03
# Edges of the idle look-around: the work area in front of the person.
IDLE_OBJECT_LOOK = 0.5
IDLE_KINDS = ("look_around", "rest_on_object", "talk")
# Fixated columns beyond the objects: the table is n; nothing (a point off the table) is -1.
OFF_TABLE = "world"


@dataclass
class OperatorConfig:
    """What the operator does besides the activity (YAML: :func:`load_operator_config`).

    ``patience_s``: after the intent's go time, the operator moves on without seeing the
    post-condition (0: never). ``idle_probability``: chance of an idle period before each
    primitive; ``idle_duration_s``: its [min, max] (uniform); ``idle_kinds``: weights of
    look_around, rest_on_object, talk; ``idle_at_start_s``: an idle period of this length
    before the first primitive (0: none); ``lead_in_s``: [min, max] quiet time before the
    first intent (as the corpus's trials start).
    """

    patience_s: float = 30.0
    idle_probability: float = 0.0
    idle_duration_s: list[float] = field(default_factory=lambda: [10.0, 30.0])
    idle_kinds: dict[str, float] = field(
        default_factory=lambda: {"look_around": 1.0, "rest_on_object": 1.0, "talk": 1.0}
    )
    idle_at_start_s: float = 0.0
    lead_in_s: list[float] = field(default_factory=lambda: [1.0, 2.0])

    def validate(self, source: str = "<OperatorConfig>") -> None:
        def fail(key, message):
            raise ConfigError(f"operator config '{source}': {key} {message}")

        for key in ("patience_s", "idle_at_start_s"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= 0):
                fail(key, f"is {v!r}; allowed: a number >= 0")
        if not 0.0 <= self.idle_probability <= 1.0:
            fail("idle_probability", f"is {self.idle_probability!r}; allowed: 0 .. 1")
        for key in ("idle_duration_s", "lead_in_s"):
            v = list(getattr(self, key))
            if len(v) != 2 or not all(math.isfinite(x) and x >= 0 for x in v) or v[0] > v[1]:
                fail(key, f"is {v!r}; allowed: [min, max] with 0 <= min <= max")
        for kind, w in self.idle_kinds.items():
            if kind not in IDLE_KINDS:
                fail(f"idle_kinds.{kind}", f"is not an idle kind; allowed: {allowed(IDLE_KINDS)}")
            if not (math.isfinite(w) and w >= 0):
                fail(f"idle_kinds.{kind}", f"is {w!r}; allowed: a weight >= 0")
        if sum(self.idle_kinds.values()) <= 0 and (self.idle_probability or self.idle_at_start_s):
            fail("idle_kinds", "has no positive weight, but idle periods are asked for")


def load_operator_config(path) -> OperatorConfig:
    """Reads and validates an operator config YAML (keys of :class:`OperatorConfig`)."""
    import dataclasses
    from pathlib import Path

    import yaml

    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, yaml.YAMLError) as e:
        raise ConfigError(f"operator config '{path}': cannot be read: {e}") from None
    known = {f.name for f in dataclasses.fields(OperatorConfig)}
    if not isinstance(data, dict):
        raise ConfigError(f"operator config '{path}': must be a mapping of {allowed(known)}")
    for key in data:
        if key not in known:
            raise ConfigError(
                f"operator config '{path}': {key} is not a known key; known: {allowed(known)}"
            )
    try:
        config = OperatorConfig(**data)
        config.validate(str(path))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"operator config '{path}': {e}") from None
    return config


@dataclass(frozen=True)
class OperatorTraits:
    """What the loop needs of a person beyond the corpus's subject parameters."""

    reaction_s: float


def draw_traits(rng: np.random.Generator) -> OperatorTraits:
    """The operator's reaction time (see REACTION_MEAN_S)."""
    return OperatorTraits(
        reaction_s=float(np.clip(rng.normal(REACTION_MEAN_S, REACTION_SD_S), *REACTION_BOUNDS_S))
    )


@dataclass(frozen=True)
class OperatorSetup:
    """Everything fixed for one run: the person, the task, the workspace, the seeds."""

    subject: SubjectParams
    traits: OperatorTraits
    activity: Activity
    primitives: tuple[Primitive, ...]  # the dominant hand's, in order
    workspace: Workspace
    names: tuple[str, ...]  # object columns (the station's order); the table is len(names)
    seed_key: tuple[int, ...]  # (seed, OPERATOR_RUN_STREAM, operator index, run)
    config: OperatorConfig
    head0: tuple  # (p_W0, rpy0): the nominal head with the subject's seated offset
    sway: dict  # HeadPlan's sway fields
    camera: object
    head_T_camera: object

    def column(self, body: str) -> int:
        if body in self.names:
            return self.names.index(body)
        return len(self.names) if body == "table" else -1

    @functools.cached_property
    def neck_pivot_W(self) -> np.ndarray:
        """The nominal head's neck pivot in the world (the head plan's, fixed for the run)."""
        return neck_pivot_W(*self.head0)


def step_rng(setup: OperatorSetup, k: int) -> np.random.Generator:
    """The random stream of step ``k`` (the initial state draws from ``(*seed_key, 0)``)."""
    return np.random.default_rng(np.random.SeedSequence((*setup.seed_key, 1, k)))


@dataclass
class Fixation:
    """Where the eyes are (or are going): a point fixed in a body (an object, "table" or
    OFF_TABLE: world frame)."""

    look: Look
    p_local: np.ndarray
    kind: str
    t_on_s: float
    t_off_s: float


@dataclass
class OperatorOutputs:
    """What the operator's ports report (see operator.SimulatedOperator)."""

    uv_px: np.ndarray = field(default_factory=lambda: np.full(2, np.nan))
    confidence: float = 0.0
    valid: bool = False
    p_WH: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q_WH: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    buttons: np.ndarray = field(default_factory=lambda: np.zeros(3))
    intent: np.ndarray = field(default_factory=lambda: np.array([-1.0] * 5 + [np.nan] * 2 + [0.0]))
    idle: bool = False
    done: bool = False
    por_W: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    fixated_column: int = -1
    saccade: bool = False


@dataclass
class OperatorState:
    """The operator's whole state (the Context's abstract state)."""

    k: int = -1  # the last step taken
    phase: str = "lead_in"  # lead_in, intent, idle, done
    phase_until_s: float = 0.0  # end of the lead-in or of an idle period
    idle_kind: str = ""
    idle_object: str = ""
    index: int = 0  # into setup.primitives
    intent_key: tuple = ()  # (index, verb, target, held, recovery): a change is a new onset
    onset_s: float = math.nan
    go_s: float = math.nan
    lead_s: float = 0.0
    progress: Progress = field(default_factory=Progress)
    set_down_xy: np.ndarray | None = None
    done_log: list = field(default_factory=list)  # PlannedPrimitive of primitives seen done
    patience_advances: int = 0
    first_view: WorldView | None = None
    previous_view: WorldView | None = None
    wrong_since_s: float = math.nan
    # What the operator saw wrong, or the proposal it refused: the reason of the veto pending
    # or last pressed (for the loop's events).
    veto_reason: str = ""
    # The nearest the held object came to the intent's target during the intent (m) and the
    # intent it is for (world_view.carried_off).
    nearest_key: tuple = ()
    nearest_m: float = math.nan
    # Where the held object settled for the intended act done in place, and the intent it is
    # for (world_view.taken_from_act): the first point seen, kept for the whole intent.
    settled_key: tuple = ()
    settled_W: np.ndarray | None = None
    # After a veto during that intent (world_view.receded_after_veto): the nearest the held
    # object has come back to the settled point since (m; NaN: none seen yet).
    settled_vetoed: bool = False
    settled_nearest_m: float = math.nan
    veto_at_s: float = math.nan
    veto_until_s: float = -1.0
    veto_quiet_until_s: float = -1.0
    vetoes: int = 0
    stop_at_s: float = math.nan
    stop_until_s: float = -1.0
    proposal_since_s: float = math.nan
    proposal_seen: tuple = ()
    confirm_at_s: float = math.nan
    confirm_until_s: float = -1.0
    # The proposals a pending confirm and a pending "proposal refused" veto answer: each is
    # pressed only if its proposal is still the one shown when the reaction time has passed.
    confirm_for: tuple = ()
    veto_for: tuple = ()
    span_first: bool = True  # the next fixation is the first of a new intent
    fixation: Fixation | None = None
    saccade_from: Fixation | None = None  # the fixation being left while in a saccade
    offset_deg: np.ndarray = field(default_factory=lambda: np.zeros(2))
    blink_until_s: float = -1.0
    blink_end_s: float = -1.0  # the last blink's end (for the lid edge after it)
    next_blink_s: float = math.inf
    dropout_until_s: float = -1.0
    slip_deg: np.ndarray = field(default_factory=lambda: np.zeros(2))
    head_settled_rad: np.ndarray = field(default_factory=lambda: np.zeros(2))
    head_commanded_rad: np.ndarray = field(default_factory=lambda: np.zeros(2))
    head_turns: list = field(default_factory=list)  # (t0, d_yaw, d_pitch, duration)
    out: OperatorOutputs = field(default_factory=OperatorOutputs)

    def __deepcopy__(self, memo):
        """A copy that shares what is never changed in place (views, looks, arrays, logs):
        the step replaces those, and copies the few parts it edits (the fixations, the head
        turns, the outputs). Drake copies abstract state every update; this keeps it cheap."""
        new = copy.copy(self)
        new.out = copy.copy(self.out)
        new.fixation = copy.copy(self.fixation)
        new.saccade_from = copy.copy(self.saccade_from)
        new.head_turns = list(self.head_turns)
        return new


def initial_state(setup: OperatorSetup) -> OperatorState:
    """The operator at t = 0: at rest, first blink scheduled, lead-in (or idle) ahead."""
    rng = np.random.default_rng(np.random.SeedSequence((*setup.seed_key, 0)))
    state = OperatorState()
    cfg = setup.config
    state.phase_until_s = float(rng.uniform(*cfg.lead_in_s))
    if cfg.idle_at_start_s > 0:
        state.phase = "idle"
        state.phase_until_s = cfg.idle_at_start_s
        state.idle_kind, state.idle_object = _draw_idle_kind(setup, rng)
    state.next_blink_s = _next_blink(setup.subject, 0.0, rng)
    p, q = _head_plan(setup, state).pose(np.array([0.0]))
    state.out.p_WH, state.out.q_WH = p[0], q[0]
    return state


def _next_blink(subject: SubjectParams, t_s: float, rng: np.random.Generator) -> float:
    return t_s + float(rng.exponential(60.0 / subject.blink_rate_per_min))


def _draw_idle_kind(setup: OperatorSetup, rng: np.random.Generator) -> tuple[str, str]:
    kinds = [k for k in IDLE_KINDS if setup.config.idle_kinds.get(k, 0.0) > 0]
    w = np.array([setup.config.idle_kinds[k] for k in kinds])
    kind = kinds[int(rng.choice(len(kinds), p=w / w.sum()))]
    obj = setup.names[int(rng.integers(0, len(setup.names)))] if kind == "rest_on_object" else ""
    return kind, obj


# ------------------------------------------------------------------------------ intent
def intended_primitive(setup: OperatorSetup, state: OperatorState, view: WorldView):
    """(primitive, recovery?) the operator wants now, or (None, False) with no intent.

    The activity's next primitive if the world fits it; else the mend it needs first: set
    down what the gripper wrongly holds, or fetch what the primitive needs.
    """
    if state.phase != "intent":
        return None, False
    prim = setup.primitives[state.index]
    held = view.held_name
    needs = "" if prim.verb == "reach" else prim.held
    if held == needs or (prim.verb == "reach" and held == prim.target):
        return prim, False
    if held:
        return Primitive(verb="set_down", target="table", held=held), True
    return Primitive(verb="reach", target=needs), True


def _move_first(prim: Primitive, seen: tuple, view, setup: OperatorSetup) -> bool:
    """Whether the proposal ``seen`` (verb, column) is the move of the held object to the
    target of the manipulation ``prim`` the operator wants, the object not there yet (as the
    operator judges a move done, ``world_view.arrived``): its evident first step. Past its
    patience for "move mug" the operator wanted the pour and refused every "move mug" then
    proposed, which the pour needs first (cleaning sponge, recogniser with the confirm,
    operator seed 5: 64 vetoes, stalled at 5/16). Already there, a move would only take it
    out and back, and is refused."""
    if prim.verb != "manipulate" or seen != (VERBS.index("move"), setup.column(prim.target)):
        return False
    return not arrived(view, prim.held, prim.target, prim)


def _next_of(setup: OperatorSetup, state: OperatorState) -> Primitive | None:
    i = state.index + 1
    return setup.primitives[i] if i < len(setup.primitives) else None


def _begin_intent(setup, state, t_s, rng) -> None:
    """A new intent (or a recovery, or the same after a veto): the eyes go to it."""
    state.onset_s = t_s
    state.go_s = math.nan
    state.lead_s = float(
        np.clip(rng.normal(setup.subject.gaze_lead_s, setup.subject.gaze_lead_sd_s), *LEAD_BOUNDS_S)
    )
    state.progress = Progress()
    state.set_down_xy = None
    _look_soon(state, t_s, rng)


def _look_soon(state: OperatorState, t_s: float, rng: np.random.Generator) -> None:
    """The current fixation ends after a saccade latency: the next one is the intent's first."""
    state.span_first = True
    fix = state.fixation
    if fix is not None and fix.t_off_s > t_s:
        latency = float(rng.uniform(*SACCADE_LATENCY_S))
        fix.t_off_s = min(fix.t_off_s, max(t_s + latency, fix.t_on_s + MIN_FIXATION_S))


def _advance(setup, state, t_s, rng, by_patience: bool) -> None:
    """The current primitive is done (or given up on): log it, then the next, or idle."""
    prim = setup.primitives[state.index]
    label = _label(prim, state.onset_s, t_s)
    state.done_log = [*state.done_log[-3:], PlannedPrimitive(label, "dominant", [])]
    state.patience_advances += int(by_patience)
    state.index += 1
    state.intent_key = ()
    state.onset_s = state.go_s = math.nan
    if state.index >= len(setup.primitives):
        state.phase = "done"
        _look_soon(state, t_s, rng)
        return
    if rng.random() < setup.config.idle_probability:
        state.phase = "idle"
        state.phase_until_s = t_s + float(rng.uniform(*setup.config.idle_duration_s))
        state.idle_kind, state.idle_object = _draw_idle_kind(setup, rng)
        _look_soon(state, t_s, rng)


def _label(prim: Primitive, t_start_s: float, t_end_s: float):
    from gaze_autonomy.recording.types import LabelSegment

    return LabelSegment(
        t_start_s=t_start_s,
        t_end_s=t_end_s,
        hand="",
        verb=prim.verb,
        target=prim.target,
        held=prim.held,
        subverb=prim.subverb,
    )


def _update_intent(setup, state, view, t_s, rng) -> Primitive | None:
    if state.phase in ("lead_in", "idle") and t_s >= state.phase_until_s:
        state.phase = "intent" if state.index < len(setup.primitives) else "done"
        state.intent_key = ()
    if state.phase == "intent":
        # The activity's primitive is judged by its post-condition whatever the operator
        # wants first (a set-down's object is no longer held once it is done).
        done, state.progress = primitive_done(
            setup.primitives[state.index],
            _next_of(setup, state),
            view,
            state.previous_view,
            state.progress,
            setup.workspace.table_z_m,
        )
        patience = setup.config.patience_s
        gave_up = patience > 0 and math.isfinite(state.go_s) and t_s - state.go_s > patience
        if done or gave_up:
            _advance(setup, state, t_s, rng, by_patience=not done)
    prim, recovery = intended_primitive(setup, state, view)
    if prim is None:
        return None
    key = (state.index, prim.verb, prim.target, prim.held, recovery)
    if key != state.intent_key:
        state.intent_key = key
        # A new intent looks at what the interface proposes afresh: the same pair proposed
        # again for the next primitive (a stir, then a scoop in the same pitcher) is confirmed
        # again.
        state.proposal_seen = ()
        _begin_intent(setup, state, t_s, rng)
    return prim


def _update_buttons(setup, state, prim, view, t_s, proposal, rng, eye_W) -> None:
    reaction = setup.traits.reaction_s
    # Veto: a wrong action seen for EVIDENCE_S, answered after the reaction time.
    wrong = wrong_action(prim, view, state.previous_view) if state.previous_view else ""
    d = target_distance_m(prim, view)
    if state.nearest_key != state.intent_key:
        state.nearest_key, state.nearest_m = state.intent_key, math.nan
    if d == d:
        state.nearest_m = d if state.nearest_m != state.nearest_m else min(state.nearest_m, d)
    if not wrong and carried_off(prim, view, state.previous_view, state.nearest_m):
        wrong = f"{prim.held} carried off from {prim.target}"
    if state.settled_key != state.intent_key:
        settled = settled_for_act(prim, view, state.previous_view)
        if settled is not None:
            state.settled_key, state.settled_W = state.intent_key, settled
            state.settled_vetoed, state.settled_nearest_m = False, math.nan
    if not wrong and state.settled_key == state.intent_key:
        if state.settled_vetoed:
            wrong, state.settled_nearest_m = receded_after_veto(
                prim, view, state.previous_view, state.settled_W, state.settled_nearest_m)
        else:
            wrong = taken_from_act(prim, view, state.previous_view, state.settled_W)
    if wrong and t_s >= state.veto_quiet_until_s:
        if math.isnan(state.wrong_since_s):
            state.wrong_since_s = t_s
        if math.isnan(state.veto_at_s) and t_s - state.wrong_since_s >= EVIDENCE_S - 1e-9:
            state.veto_at_s = state.wrong_since_s + EVIDENCE_S + reaction
            state.veto_reason = f"seen: {wrong}"
    elif not wrong:
        state.wrong_since_s = math.nan
    # What the interface proposes: confirmed if it is the intent, vetoed if not.
    if proposal is not None and np.all(np.isfinite(proposal)):
        seen = (int(proposal[0]), int(proposal[1]))
        if seen != state.proposal_seen:
            state.proposal_seen = seen
            state.proposal_since_s = t_s
            wanted = prim is not None and (
                seen == (VERBS.index(prim.verb), setup.column(prim.target))
                or _move_first(prim, seen, view, setup))
            if wanted:
                state.confirm_at_s = t_s + reaction
                state.confirm_for = seen
            elif math.isnan(state.veto_at_s) and t_s >= state.veto_quiet_until_s:
                state.veto_at_s = t_s + reaction
                state.veto_reason = "proposal refused"
                state.veto_for = seen
    else:
        state.proposal_seen = ()
    # A press answers what is shown: a proposal gone (or replaced) before the reaction time
    # has passed is not answered. Pressed anyway, the confirm meant for "manipulate coffee_can"
    # went to the "set down" armed 0.4 s after it, and the veto meant for a "move" removed the
    # "manipulate" shown next (instant coffee, recogniser with confirm, seed 0).
    if state.proposal_seen != state.confirm_for:
        state.confirm_at_s = math.nan
    if state.proposal_seen != state.veto_for and state.veto_reason == "proposal refused":
        state.veto_at_s = math.nan
    if t_s >= state.veto_at_s:
        state.veto_at_s = math.nan
        state.veto_until_s = t_s + PRESS_S
        state.veto_quiet_until_s = t_s + VETO_REFRACTORY_S
        state.vetoes += 1
        state.wrong_since_s = math.nan
        # What was vetoed stopped the held object wherever it was, and the arm's way back to
        # the act may leave where that is (the move back into the pitcher after a vetoed lift
        # out rises first: powdered drink, recogniser, seed 0, vetoed as "lifted out" again;
        # a bottle stopped where it cannot aim is moved to its aim): for the rest of this
        # intent, leaving where it settled is not looked for, only being carried farther
        # from it than it has come back (world_view.receded_after_veto).
        if state.settled_key != state.intent_key:
            state.settled_key, state.settled_W = state.intent_key, None
        state.settled_vetoed, state.settled_nearest_m = True, math.nan
        if prim is not None:
            # The intent is looked at again: the eyes go back to its target.
            state.go_s = math.nan
            _look_soon(state, t_s, rng)
    if t_s >= state.confirm_at_s:
        state.confirm_at_s = math.nan
        state.confirm_until_s = t_s + PRESS_S
    # Stop: the gripper coming at the face.
    if np.linalg.norm(view.p_WG - eye_W) < STOP_DISTANCE_M:
        if math.isnan(state.stop_at_s):
            state.stop_at_s = t_s + reaction
        if t_s >= state.stop_at_s:
            state.stop_until_s = t_s + PRESS_S
    else:
        state.stop_at_s = math.nan


# ------------------------------------------------------------------------------ looks
def _planned(prim: Primitive, t_start_s: float, t_end_s: float, looks) -> PlannedPrimitive:
    return PlannedPrimitive(_label(prim, t_start_s, t_end_s), "dominant", looks)


def primitive_looks(
    setup: OperatorSetup,
    prim: Primitive,
    next_prim: Primitive | None,
    view: WorldView,
    set_down_xy: np.ndarray | None,
) -> list[Look]:
    """The places the eyes go for ``prim`` as the world is now (the corpus's ``hands``
    looks: a reach's grasp site, a move's goal and the held object's working part, a
    set-down's spot, a manipulation's working places)."""
    from gaze_autonomy.human.manipulation import inv, mul

    X_grip = (view.p_WG, view.q_WG)
    if prim.verb == "reach":
        X_WT = view.pose(prim.target)
        frame = prim.frame or nearest_grasp_frame(prim.target, X_WT, view.p_WG)
        return nearest_looks(prim.target, frame_pose(object_spec(prim.target).frames[frame])[0])
    X_held = view.pose(prim.held)
    if prim.verb == "set_down" or prim.target == "table":
        xy = set_down_xy if set_down_xy is not None else X_held[0][:2]
        return _with_held(_table_looks(xy, setup.workspace), prim.held, np.zeros(3), "set_down")
    X_tgt = view.pose(prim.target)
    if prim.verb == "move":
        _, looks = carry_goal_and_looks(
            prim.held, prim.target, next_prim, X_held, X_tgt, view.p_WG, setup.workspace, 0.0
        )
        return looks
    X_OG = mul(inv(X_held), X_grip)
    return manipulation_looks(prim.subverb, prim.held, prim.target, X_held, X_tgt, X_OG)


def _set_down_spot(setup, state, prim, view, rng) -> np.ndarray:
    """Where the operator wants ``prim``'s object set down: a free spot near where it came
    from (the corpus's ``Workspace.free_spot``)."""
    others = {
        n: view.p_WO[i][:2]
        for i, n in enumerate(view.names)
        if n != prim.held and view.p_WO[i][2] < setup.workspace.table_z_m + 0.02
    }
    first = state.first_view or view
    prefer = first.pose(prim.held)[0][:2]
    return setup.workspace.free_spot(prim.held, others, prefer, rng)


def _choose_fixation(setup, state, prim, view, t_s, rng) -> tuple[Look, str, float]:
    """The next fixation: (look, kind, planned duration)."""
    d = fixation_duration(setup.subject, rng)
    last = state.fixation.look if state.fixation is not None else None
    ws = setup.workspace

    def table_beside(body):
        p = view.pose(body)[0] if body in view.names else None
        return table_look_near(ws, body, p, rng)

    if state.phase == "idle":
        return _idle_look(setup, state, view, rng), "idle", d
    upcoming = list(setup.primitives[state.index :] if state.phase != "done" else [])
    if prim is None:
        nxt = upcoming[0] if upcoming else None
        ahead = primitive_looks(setup, nxt, None, view, None) if nxt is not None else None
        fallback = _object_looks(view.names[0])
        look, kind = free_fixation(rng, ahead, fallback, last, table_beside)
        return look, kind, d
    if prim.verb == "set_down" and state.set_down_xy is None:
        state.set_down_xy = _set_down_spot(setup, state, prim, view, rng)
    own = primitive_looks(setup, prim, _next_of(setup, state), view, state.set_down_xy)
    # The task as the corpus's planner would see it: done, current, upcoming primitives.
    later = upcoming[1:3] if upcoming and upcoming[0] == prim else upcoming[:2]
    prims = [
        *state.done_log,
        _planned(prim, state.onset_s, math.inf, own),
        *(_planned(p, math.inf, math.inf, _safe_looks(setup, state, p, view)) for p in later),
    ]
    i = len(state.done_log)
    t_in_act = t_s - state.go_s if math.isfinite(state.go_s) else 0.0
    look, kind, d = task_fixation(
        rng,
        setup.subject,
        own,
        state.span_first,
        False,
        t_in_act,
        last,
        d,
        table=lambda: table_beside(prim.target),
        ahead=lambda: _lookahead_looks(prims, i, t_s, rng),
        back=lambda: _lookback_looks(prims, i, t_s),
        other=lambda: None,  # the operator's hands do nothing
    )
    return look, kind, d


def _safe_looks(setup, state, prim, view) -> list[Look]:
    """An upcoming primitive's looks as far as the world already tells them (a set-down's
    spot is not chosen yet: where its object stood at the start stands in)."""
    if prim.verb == "reach":
        return primitive_looks(setup, prim, None, view, None)
    if prim.verb == "set_down":
        xy = (state.first_view or view).pose(prim.held)[0][:2]
        return primitive_looks(setup, prim, None, view, xy)
    return nearest_looks(prim.target, np.zeros(3))


def _idle_look(setup, state, view, rng) -> Look:
    ws = setup.workspace
    if state.idle_kind == "rest_on_object":
        return _pick(_object_looks(state.idle_object), rng)
    if state.idle_kind == "talk":
        side = 1.0 if setup.subject.dominant_hand == "left" else -1.0
        p = np.array([*ws.edge_xy, TALK_FACE_Z_M]) + side * TALK_SIDE_M * np.array(
            [*ws.left[:2], 0]
        )
        p = p + rng.normal(0.0, TALK_SCATTER_M, 3)
        return Look(OFF_TABLE, p, 1.0, "face")
    if rng.random() < IDLE_OBJECT_LOOK:
        name = view.names[int(rng.integers(0, len(view.names)))]
        return _pick(_object_looks(name), rng)
    return table_look_near(ws, "", None, rng)


# ------------------------------------------------------------------------------ gaze
def _point_W(fix: Fixation, view: WorldView) -> np.ndarray:
    body = fix.look.body
    if body in view.names:
        return view.point(body, fix.p_local)
    return fix.p_local  # the table and points off it are in the world frame


def _head_plan(setup: OperatorSetup, state: OperatorState) -> HeadPlan:
    turns = [(-1e9, *state.head_settled_rad, 1.0), *state.head_turns]
    t0, dy, dp, dur = (np.array(x, dtype=float) for x in zip(*turns, strict=True))
    p0, rpy0 = setup.head0
    return HeadPlan(
        p_W0=p0,
        rpy0_rad=rpy0,
        t_turn_s=t0,
        d_yaw_rad=dy,
        d_pitch_rad=dp,
        turn_s=dur,
        **setup.sway,
        pivot_W=setup.neck_pivot_W,
    )


def _start_saccade(setup, state, prim, view, t_s, rng, eye_W) -> None:
    look, kind, d = _choose_fixation(setup, state, prim, view, t_s, rng)
    new = Fixation(look, scattered_point(look, rng), kind, math.nan, math.nan)
    old = state.fixation
    p_new = _point_W(new, view)
    if old is not None:
        a = _unit(_point_W(old, view) - eye_W)
        amp = float(np.rad2deg(np.arccos(np.clip(a @ _unit(p_new - eye_W), -1.0, 1.0))))
    else:
        amp = 0.0
    new.t_on_s = t_s + SACCADE_BASE_S + SACCADE_PER_DEG_S * amp
    new.t_off_s = new.t_on_s + max(d, MIN_FIXATION_S)
    if state.span_first and kind == "task" and state.phase == "intent":
        # The person's own hand would start `lead` after the eyes arrive (Land et al. 1999).
        state.go_s = new.t_on_s + state.lead_s
    state.span_first = False
    if old is not None:
        old.t_off_s = t_s
    state.saccade_from = old
    state.fixation = new
    # The head takes its share of large shifts (seen from the nominal eye, as in plan_head).
    p0, rpy0 = setup.head0
    q0 = _quat_from_rpy(rpy0)
    eye0 = p0 + quat_rotate(q0, EYE_H_M)
    g = gaze_angles((p_new - eye0)[None, :])[0] - np.array([rpy0[2], rpy0[1]])
    delta = head_turn_rad(g, state.head_commanded_rad, setup.subject)
    if np.any(delta != 0):
        state.head_commanded_rad = state.head_commanded_rad + delta
        size_deg = float(np.rad2deg(np.linalg.norm(delta)))
        state.head_turns.append(
            (
                t_s + HEAD_ONSET_DELAY_S,
                float(delta[0]),
                float(delta[1]),
                float(head_turn_duration_s(size_deg)),
            )
        )
    # Large gaze shifts often come with a blink (Evinger et al. 1994).
    if amp > GAZE_EVOKED_DEG and rng.random() < GAZE_EVOKED_PROBABILITY:
        _blink(setup, state, t_s, rng)


def _quat_from_rpy(rpy):
    from gaze_autonomy.transforms import quat_from_rpy

    return quat_from_rpy(np.asarray(rpy, dtype=float))


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _blink(setup, state, t_s, rng) -> None:
    s = setup.subject
    duration = float(
        np.clip(s.blink_median_s * np.exp(rng.normal(0.0, BLINK_LOG_SD)), *BLINK_BOUNDS_S)
    )
    state.blink_until_s = max(state.blink_until_s, t_s + duration)
    state.blink_end_s = state.blink_until_s


def _settle_head(state: OperatorState, t_s: float) -> None:
    active = []
    for turn in state.head_turns:
        t0, dy, dp, dur = turn
        if t0 + dur <= t_s:
            state.head_settled_rad = state.head_settled_rad + np.array([dy, dp])
        else:
            active.append(turn)
    state.head_turns = active


def head_pose(setup: OperatorSetup, state: OperatorState, t_s: float):
    """X_WH (p, q) at ``t_s``, after folding finished head turns into the settled offset."""
    _settle_head(state, t_s)
    p, q = _head_plan(setup, state).pose(np.array([t_s]))
    return p[0], q[0]


def _gaze_step(setup, state, prim, view, t_s, rng, p_WH, q_WH, eye_W) -> None:
    s = setup.subject
    fix = state.fixation
    if fix is None or t_s >= fix.t_off_s:
        _start_saccade(setup, state, prim, view, t_s, rng, eye_W)
        fix = state.fixation
    in_saccade = t_s < fix.t_on_s and state.saccade_from is not None
    starting = not in_saccade and state.saccade_from is not None
    # Fixational eye movements: drift always, microsaccades within a fixation; they restart
    # with each fixation (gaze_model.make_eye_events).
    drift = rng.normal(0.0, s.drift_deg_per_sqrt_s * math.sqrt(STEP_S), 2)
    jump = rng.random() < s.microsaccade_rate_hz * STEP_S
    size = s.microsaccade_median_deg * math.exp(rng.normal(0.0, MICROSACCADE_LOG_SD))
    angle = rng.uniform(0.0, 2.0 * math.pi)
    if starting:
        state.offset_deg = drift
        state.saccade_from = None
    else:
        state.offset_deg = state.offset_deg + drift
        if jump and not in_saccade:
            state.offset_deg = state.offset_deg + size * np.array(
                [math.cos(angle), math.sin(angle)]
            )
    v1 = _point_W(fix, view) - eye_W
    if in_saccade:
        v0 = _point_W(state.saccade_from, view) - eye_W
        t_start = state.saccade_from.t_off_s
        sv = float(min_jerk(np.array([(t_s - t_start) / max(fix.t_on_s - t_start, 1e-9)]))[0])
        d = _slerp_dirs(_unit(v0)[None], _unit(v1)[None], np.array([sv]))[0]
        r = np.linalg.norm(v0) + (np.linalg.norm(v1) - np.linalg.norm(v0)) * sv
    else:
        sv = 0.0
        d = _unit(v1)
        r = float(np.linalg.norm(v1))
    d = _turn(d[None], (np.deg2rad(state.offset_deg) * (1.0 - sv))[None])[0]
    por = eye_W + r * d
    # Blinks, dropouts, glitches and the tracker's error (tracker.make_tracker_errors).
    if t_s >= state.next_blink_s:
        _blink(setup, state, t_s, rng)
        state.next_blink_s = _next_blink(s, t_s, rng)
    if rng.random() < s.dropout_rate_per_min / 60.0 * STEP_S:
        length = float(
            np.clip(DROPOUT_MEDIAN_S * np.exp(rng.normal(0.0, DROPOUT_LOG_SD)), *DROPOUT_BOUNDS_S)
        )
        state.dropout_until_s = max(state.dropout_until_s, t_s + length)
    state.slip_deg = state.slip_deg + rng.normal(
        0.0, s.slippage_deg_per_sqrt_min * math.sqrt(STEP_S / 60.0), 2
    )
    error = np.asarray(s.bias_deg) + state.slip_deg + rng.normal(0.0, s.precision_deg / 2.0, 2)
    blink = t_s < state.blink_until_s
    dropout = t_s < state.dropout_until_s
    edge_window = BLINK_EDGE_SAMPLES * STEP_S + 1e-9
    edge = (
        not blink
        and not dropout
        and (
            0 <= t_s - state.blink_end_s < edge_window
            or 0 < state.next_blink_s - t_s <= edge_window
        )
    )
    confidence = float(rng.uniform(*VALID_CONFIDENCE))
    if edge:
        error = error + np.array([0.0, rng.uniform(*EYELID_ARTEFACT_DEG)])
        confidence = float(rng.uniform(*EDGE_CONFIDENCE))
    elif not blink and not dropout and rng.random() < GLITCH_FRACTION:
        error = error + rng.normal(0.0, GLITCH_SD_DEG, 2)
        confidence = float(rng.uniform(*GLITCH_CONFIDENCE))
    from gaze_autonomy.human.tracker import tracker_report

    uv, conf = tracker_report(
        eye_W[None],
        d[None],
        p_WH[None],
        q_WH[None],
        error[None],
        np.array([not (blink or dropout)]),
        np.array([confidence]),
        s.calibration_depth_m,
        setup.camera,
        setup.head_T_camera,
    )
    out = state.out
    out.uv_px, out.confidence = uv[0], float(conf[0])
    out.valid = bool(np.all(np.isfinite(uv[0])))
    out.p_WH, out.q_WH = p_WH, q_WH
    out.por_W = por
    out.fixated_column = setup.column(fix.look.body) if not in_saccade else -1
    out.saccade = bool(in_saccade)


# ------------------------------------------------------------------------------ step
def operator_step(
    setup: OperatorSetup,
    state: OperatorState,
    view: WorldView,
    proposal: np.ndarray | None = None,
) -> OperatorState:
    """The operator at the time of ``view``: sees it, updates intent, buttons and gaze;
    returns a new state (``state`` is left as it was). Step k = round(t · 60 Hz) draws
    from its own stream (:func:`step_rng`)."""
    state = copy.deepcopy(state)
    t_s = view.t_s
    state.k = int(round(t_s * GAZE_RATE_HZ))
    rng = step_rng(setup, state.k)
    if state.first_view is None:
        state.first_view = view
    prim = _update_intent(setup, state, view, t_s, rng)
    p_WH, q_WH = head_pose(setup, state, t_s)
    eye_W = p_WH + quat_to_matrix(q_WH) @ EYE_H_M
    _update_buttons(setup, state, prim, view, t_s, proposal, rng, eye_W)
    _gaze_step(setup, state, prim, view, t_s, rng, p_WH, q_WH, eye_W)
    out = state.out
    out.buttons = np.array(
        [
            float(t_s < state.confirm_until_s),
            float(t_s < state.veto_until_s),
            float(t_s < state.stop_until_s),
        ]
    )
    if prim is not None:
        recovery = bool(state.intent_key[-1]) if state.intent_key else False
        out.intent = np.array(
            [
                float(state.index),
                float(VERBS.index(prim.verb)),
                float(setup.column(prim.target)),
                float(setup.column(prim.held)) if prim.held else -1.0,
                float(SUBVERBS.index(prim.subverb)) if prim.subverb else -1.0,
                state.onset_s,
                state.go_s,
                float(recovery),
            ]
        )
    else:
        out.intent = OperatorOutputs().intent
    out.idle = state.phase == "idle"
    out.done = state.phase == "done"
    state.previous_view = view
    return state
