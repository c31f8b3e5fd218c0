"""The PrimitiveExecutor LeafSystem: recognised verb-target pairs in, arm and gripper commands out.

A thin wrapper: the mode machine is ``modes.advance`` (pure), the planning is
``primitives.PrimitivePlanner`` (pure but for its cached planning scenes), the stage logic is
``advance_stage`` below (pure), the post-conditions are ``postconditions`` (pure). The
system's only state is one abstract ``ExecutorState`` value in its Context, replaced (never
mutated) by a periodic unrestricted update every ``config.period_s``.
"""

import functools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.autonomy import postconditions
from gaze_autonomy.autonomy.config import ExecutorConfig
from gaze_autonomy.autonomy.modes import (
    WAITING,
    Mode,
    ModeInputs,
    ModeState,
    advance,
    needs_confirm,
)
from gaze_autonomy.autonomy.primitives import (
    NO_SUBVERB_LEFT,
    TABLE,
    Plan,
    PrimitivePlanner,
    PrimitiveRequest,
    held_load,
    per_target_hint,
)
from gaze_autonomy.autonomy.trajectory import JointState, JointTrajectory, plan_stop
from gaze_autonomy.autonomy.world import WorldSnapshot
from gaze_autonomy.errors import SceneError
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.arm import GRIPPER_STROKE_M
from gaze_autonomy.scene.scenario import head_sphere_centre_W

# A motion stage ends once the arm is within this of the trajectory's end (or after the wait).
SETTLE_TOL_RAD = 0.002
SETTLE_MAX_S = 0.5
RELEASED_WIDTH_M = 0.07
TARGET_SLOTS = 4


@dataclass(frozen=True)
class PrimitiveRecord:
    """One primitive the executor planned (or refused) and what came of it."""

    verb: str
    target: str
    subverb: str
    held: str
    outcome: str  # "done" | "aborted" | "refused"
    post_condition_met: bool
    detail: str
    planned_s: float = 0.0
    executed_s: float = 0.0
    ik_attempts: int = 0
    min_clearance_m: float = float("nan")
    plan_ms: float = 0.0
    t_start_s: float = 0.0
    t_end_s: float = 0.0
    # The plan that ran (None for a refusal): for inspection, not for JSON.
    plan: object = field(default=None, compare=False, repr=False)

    @property
    def label(self) -> str:
        sub = f" ({self.subverb})" if self.subverb else ""
        return f"{self.verb} {self.target}{sub}"


@dataclass(frozen=True)
class ExecutorState:
    modes: ModeState = field(default_factory=ModeState)
    plan: Plan | None = None
    stage: int = 0
    stage_start_s: float = 0.0
    trajectory: JointTrajectory | None = None
    hold_q: np.ndarray = field(default_factory=lambda: np.zeros(7))
    gripper_width_m: float = GRIPPER_STROKE_M
    grasp_target: int = -1
    monitor: tuple = ()
    primitive_start_s: float = 0.0
    records: tuple = ()
    last_refusal: str = ""
    # The active reach target's pose (4×4) when it was planned: moved by more than
    # TARGET_MOVED_M / TARGET_MOVED_RAD since, the reach is replanned in its transit.
    X_WT_planned: np.ndarray | None = None

    def __deepcopy__(self, memo):
        # Immutable by convention (every update makes a new one with ``replace``), so a cloned
        # Context may share it; ruckig's trajectories inside cannot be copied anyway.
        return self


@dataclass(frozen=True)
class StageInputs:
    t_s: float
    q: np.ndarray
    held_index: int
    gripper_width_m: float


# A reach's target moved this far (m, rad) since its plan is replanned (in its transit): the
# grasp tolerates less (a 3 cm nudge, the battery's fault, puts the fingers beside a handle).
TARGET_MOVED_M = 0.01
TARGET_MOVED_RAD = np.deg2rad(10.0)


def target_moved(state: ExecutorState, X_WO: dict) -> bool:
    """Whether the active reach's target has moved since it was planned."""
    X_then = state.X_WT_planned
    if X_then is None or state.plan is None:
        return False
    X_now = X_WO.get(state.plan.request.target)
    if X_now is None:
        return False
    if np.linalg.norm(X_now[:3, 3] - X_then[:3, 3]) > TARGET_MOVED_M:
        return True
    c = (np.trace(X_then[:3, :3].T @ X_now[:3, :3]) - 1.0) / 2.0
    return bool(np.arccos(np.clip(c, -1.0, 1.0)) > TARGET_MOVED_RAD)


def commanded(state: ExecutorState, t_s: float) -> JointState:
    """The commanded joint state at ``t_s``: the trajectory's, or at rest where it holds."""
    if state.trajectory is not None:
        return state.trajectory.value(t_s)
    return JointState.at_rest(state.hold_q)


def start_stage(state: ExecutorState, k: int, t_s: float, object_index) -> ExecutorState:
    """State with stage ``k`` of the active plan begun at ``t_s``."""
    stage = state.plan.stages[k]
    trajectory = stage.trajectory.shifted(t_s) if stage.trajectory is not None else None
    hold_q = commanded(state, t_s).q if trajectory is None else state.hold_q
    grasp = object_index(stage.grasp_target) if stage.grasp_target else (
        -1 if stage.kind == "release" else state.grasp_target)
    return replace(state, stage=k, stage_start_s=t_s, trajectory=trajectory, hold_q=hold_q,
                   gripper_width_m=stage.gripper_width_m, grasp_target=grasp)


def advance_stage(state: ExecutorState, inputs: StageInputs, object_index):
    """(state, status, reason): the running stage's progress; status running/finished/failed."""
    plan = state.plan
    stage = plan.stages[state.stage]
    t = inputs.t_s
    elapsed = t - state.stage_start_s
    done = False
    if stage.kind == "motion":
        end = state.trajectory.end_s
        error = float(np.max(np.abs(inputs.q - state.trajectory.final.q)))
        done = t >= end and (error <= SETTLE_TOL_RAD or t >= end + SETTLE_MAX_S)
    elif stage.kind == "close":
        if inputs.held_index == object_index(stage.grasp_target):
            done = True
        elif elapsed > stage.timeout_s:
            return state, "failed", f"the grasp of '{stage.grasp_target}' did not take hold"
    elif stage.kind == "release":
        done = inputs.gripper_width_m >= RELEASED_WIDTH_M or elapsed > stage.timeout_s
    if not done:
        return state, "running", ""
    if state.stage + 1 < len(plan.stages):
        return start_stage(state, state.stage + 1, t, object_index), "running", ""
    return state, "finished", ""


def pair_probabilities_by_name(p, target_names) -> dict:
    """{(verb, target): P} from verb-major probabilities ``p`` (4·S) over S slots, the first
    of them named by ``target_names`` ('' an empty slot: left out); a non-finite P counts as
    0, and a target in two slots gets the larger."""
    p = np.asarray(p, dtype=float).reshape(len(VERBS), -1)
    rows = np.where(np.isfinite(p), p, 0.0).tolist()
    out = {}
    for verb, row in zip(VERBS, rows, strict=True):
        for target, value in zip(target_names, row, strict=False):  # names may be fewer
            if target:
                key = (verb, target)
                out[key] = max(out.get(key, 0.0), value)
    return out


def _shift(probabilities: dict, key, to) -> None:
    """Moves ``key``'s probability onto ``to``'s (a non-finite one counted as 0), in place."""
    p_to = probabilities.get(to, 0.0)
    probabilities[to] = (p_to if math.isfinite(p_to) else 0.0) + probabilities[key]
    probabilities[key] = 0.0


class PrimitiveExecutor(LeafSystem):
    """Carries out the recognised primitive: plans it, runs it, checks its post-condition.

    Input ports:
      - ``pair_probabilities`` (4·S): P(verb, target slot), verb-major in the order
        reach, move, set_down, manipulate; S = ``target_slots`` (default 4: Object 1-3 and
        the support surface).
      - ``target_names`` (abstract tuple of S str): the object in each slot ('table' for the
        support surface, '' for an empty slot).
      - ``subverb`` (abstract str): a manipulate subverb hint ('' none: the affordance
        table's first that fits), or several in order, comma-joined (the recipe's remaining
        ones: ``PrimitivePlanner._choose_subverb``).
      - ``gaze_point`` (3): the gaze ray's hit on the table (world, m); NaN when none.
      - ``body_poses`` (abstract): the station plant's body poses.
      - ``arm_state`` (14), ``gripper_state`` (2), ``grasp_state`` (1): the station's.
      - ``buttons`` (3): confirm, veto, stop (pressed > 0.5).
      - ``safety_stop`` (1, optional): a safety monitor's latched stop (> 0.5 acts as the stop
        button, held); unconnected means no monitor.
      - ``head_pose`` (abstract RigidTransform X_WH, optional): the person's head frame now
        (the eye tracker's head pose; the simulated operator's ``head_pose``): plans keep out
        of the head sphere where it is (``scenario.head_sphere_centre_W``); unconnected, where
        the scenario has it.
    Output ports:
      - ``arm_desired_state`` (14), ``gripper_command`` (1), ``grasp_command`` (1): to the
        station (or through a safety monitor).
      - ``mode`` (1): the ``Mode`` value; ``awaiting_confirm`` (1): 1 while an armed pair
        waits for the operator's confirm (confirm mode, or an escalation after vetoes);
        ``current_primitive`` (abstract str: the armed pair while armed, then the one
        planned or executed);
        ``last_refusal`` (abstract str); ``records`` (abstract tuple of PrimitiveRecord).
    """

    def __init__(self, planner: PrimitivePlanner, handles, config: ExecutorConfig,
                 target_slots: int = TARGET_SLOTS, q_initial=None):
        super().__init__()
        self._planner = planner
        self._config = config
        self._slots = int(target_slots)
        self._object_names = tuple(handles.object_names)
        self._object_bodies = [int(b.index()) for b in handles.object_bodies]
        frame = handles.gripper_grasp_frame
        self._gripper_body = int(frame.body().index())
        self._X_BG = frame.GetFixedPoseInBodyFrame().GetAsMatrix4()
        q0 = handles.q_home_rad if q_initial is None else np.asarray(q_initial, dtype=float)
        plant = handles.plant

        self._probabilities = self.DeclareVectorInputPort(
            "pair_probabilities", len(VERBS) * self._slots)
        self._targets = self.DeclareAbstractInputPort(
            "target_names", AbstractValue.Make(("",) * self._slots))
        self._subverb = self.DeclareAbstractInputPort("subverb", AbstractValue.Make(""))
        self._gaze = self.DeclareVectorInputPort("gaze_point", 3)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._arm = self.DeclareVectorInputPort("arm_state", 14)
        self._gripper = self.DeclareVectorInputPort("gripper_state", 2)
        self._grasp = self.DeclareVectorInputPort("grasp_state", 1)
        self._buttons = self.DeclareVectorInputPort("buttons", 3)
        self._safety_stop = self.DeclareVectorInputPort("safety_stop", 1)
        self._head_pose = self.DeclareAbstractInputPort(
            "head_pose", AbstractValue.Make(RigidTransform()))

        self._state_index = self.DeclareAbstractState(
            AbstractValue.Make(ExecutorState(hold_q=q0)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(config.period_s, 0.0, self._update)

        self.DeclareVectorOutputPort("arm_desired_state", 14, self._calc_arm,
                                     {self.time_ticket(), self.abstract_state_ticket(
                                         self._state_index)})
        self.DeclareVectorOutputPort("gripper_command", 1, self._calc_gripper,
                                     {self.abstract_state_ticket(self._state_index)})
        self.DeclareVectorOutputPort("grasp_command", 1, self._calc_grasp,
                                     {self.abstract_state_ticket(self._state_index)})
        self.DeclareVectorOutputPort("mode", 1, self._calc_mode,
                                     {self.abstract_state_ticket(self._state_index)})
        self.DeclareVectorOutputPort("awaiting_confirm", 1, self._calc_awaiting,
                                     {self.time_ticket(), self.abstract_state_ticket(
                                         self._state_index)})
        self.DeclareAbstractOutputPort("current_primitive", lambda: AbstractValue.Make(""),
                                       self._calc_primitive,
                                       {self.abstract_state_ticket(self._state_index)})
        self.DeclareAbstractOutputPort("last_refusal", lambda: AbstractValue.Make(""),
                                       self._calc_refusal,
                                       {self.abstract_state_ticket(self._state_index)})
        self.DeclareAbstractOutputPort("records", lambda: AbstractValue.Make(()),
                                       self._calc_records,
                                       {self.abstract_state_ticket(self._state_index)})

    # --- helpers ------------------------------------------------------------------------------
    def _object_index(self, name: str) -> int:
        if name not in self._object_names:
            raise SceneError(f"'{name}' is not a station object; objects: {self._object_names}")
        return self._object_names.index(name)

    def _observe(self, context):
        poses = self._poses.Eval(context)
        X_WO = {n: poses[b].GetAsMatrix4() for n, b in zip(self._object_names,
                                                            self._object_bodies, strict=True)}
        held_index = int(round(self._grasp.Eval(context)[0]))
        held = self._object_names[held_index] if held_index >= 0 else ""
        X_WG = poses[self._gripper_body].GetAsMatrix4() @ self._X_BG
        return X_WO, held, held_index, X_WG

    def _probability_dict(self, context) -> dict:
        return pair_probabilities_by_name(self._probabilities.Eval(context),
                                          self._targets.Eval(context))

    def _waiting(self, context, modes, held: str) -> frozenset:
        """The armed pair if it cannot be planned yet: a set-down of the held object while the
        gaze point on the table is NaN (the eyes have not reached the table yet; refused, the
        pair would be spent and the set-down lost until its probability fell and rose
        again). With nothing held it is refused at once."""
        if (modes.mode == Mode.ARMED and held and modes.candidate == ("set_down", TABLE)
                and not np.all(np.isfinite(np.asarray(self._gaze.Eval(context), dtype=float)))):
            return frozenset({modes.candidate})
        return frozenset()

    def _manipulation_left(self, context, snapshot, probabilities: dict, held: str) -> dict:
        """With ``manipulation_left``: the probability of a manipulation the recipe has none
        of left for the held object (a per-target subverb hint, ``RecipeSubverb``'s, saying
        ``NO_SUBVERB_LEFT`` there or not naming the target) counts for the held object's one
        manipulation left, where exactly one target has one; the refused pair's is 0. The
        recogniser names the act but not always its target (the spray bottle by the sponge,
        "manipulate mug" after the pour), and the planner would refuse that pair each time.
        With ``left_by_state`` as well, where several targets have one left, a target whose
        next act the held object's state rules out now (``PrimitivePlanner.subverb_now``:
        the loaded spoon's scoop in the pitcher, the drop into the mug next) counts as having
        none left; judged only while a manipulation is near the threshold."""
        if not self._config.manipulation_left or not held:
            return probabilities
        hint = self._subverb.Eval(context)
        hints = per_target_hint(hint)
        left = [name for name, subverbs in hints.items()
                if subverbs and subverbs != NO_SUBVERB_LEFT]
        none_now = set()
        low = self._config.threshold - self._config.hysteresis
        if (len(left) > 1 and self._config.left_by_state
                and any(k[0] == "manipulate" and math.isfinite(p) and p >= low
                        for k, p in probabilities.items())):
            none_now = {name for name in left if not self._planner.subverb_now(
                snapshot(), PrimitiveRequest("manipulate", name, hint))}
            left = [name for name in left if name not in none_now]
        if len(left) != 1:
            return probabilities
        to = ("manipulate", left[0])
        out = dict(probabilities)
        for key, p in probabilities.items():
            if (key[0] == "manipulate" and key != to and math.isfinite(p) and p > 0.0
                    and (hints.get(key[1], "") in ("", NO_SUBVERB_LEFT)
                         or key[1] in none_now)):
                _shift(out, key, to)
        return out

    def _moves_first(self, context, snapshot, probabilities: dict, held: str) -> dict:
        """With ``move_before_manipulate``: the probability of a manipulation of a target the
        held object is not at yet (``PrimitivePlanner.move_comes_first``) counts for the move
        there, its precondition, and the manipulation's is 0. The recogniser sees no arm
        motion, only the eyes on the target and the spoon in the hand, which in the corpus is
        the act on the target; the move is then what dwells, fires, is shown for a confirm and
        is recorded, and the manipulation, never spent, fires once the object is there.
        With ``manipulate_when_there``, the other way: the probability of a move to where
        the held object already is for its next act there (``done_in_place_now``) counts for
        the act (the recogniser's "move pitcher" with the spoon in it, its stir done and its
        scoop next: the move lifted the spoon out and was vetoed; make demo). Judged only for
        pairs near the threshold (each judgement poses the scene)."""
        first, there = self._config.move_before_manipulate, self._config.manipulate_when_there
        if not (first or there) or not held:
            return probabilities
        low = self._config.threshold - self._config.hysteresis
        asked = [k for k, p in probabilities.items()
                 if ((first and k[0] == "manipulate") or (there and k[0] == "move"))
                 and math.isfinite(p) and p >= low]
        if not asked:
            return probabilities
        subverb = self._subverb.Eval(context)
        out = dict(probabilities)
        for key in asked:
            act = PrimitiveRequest("manipulate", key[1], subverb)
            if key[0] == "manipulate" and self._planner.move_comes_first(snapshot(), act):
                to = ("move", key[1])
            elif key[0] == "move" and self._planner.done_in_place_now(snapshot(), act):
                to = ("manipulate", key[1])
            else:
                continue
            _shift(out, key, to)
        return out

    def _renewed(self, context, state: ExecutorState, snapshot, probabilities: dict,
                 held: str) -> frozenset:
        """With ``renew_in_place``: the spent pair of the manipulation last done, when the
        recipe's next act on its target (the subverb hint's first there) is another one, done
        where the held object already is (``PrimitivePlanner.done_in_place_now``; a lid's or
        cap's on its seat, ``on_seat_now``): the mug's stir after the second drop, the
        pitcher's scoop after its stir, the cap's screw after its insert. The recogniser says
        "manipulate mug" throughout, so the pair never fell below the band and stayed spent
        (the screw: "manipulate spray_bottle" at 0.5-1.0 for 30 s after the insert, until the
        operator gave it up; cleaning sponge, recogniser, operator seed 7).
        The same act again (a drop, then another drop that needs a scoop first) stays spent.
        Judged only while the pair is spent, waiting and at or above the threshold."""
        modes = state.modes
        if not self._config.renew_in_place or not held or modes.mode not in WAITING:
            return frozenset()
        last = next((r for r in reversed(state.records) if r.outcome == "done"), None)
        if last is None or last.verb != "manipulate" or last.held != held:
            return frozenset()
        key = ("manipulate", last.target)
        if key not in modes.spent or not probabilities.get(key, 0.0) >= self._config.threshold:
            return frozenset()
        hint = self._subverb.Eval(context)
        left = per_target_hint(hint).get(last.target, "")
        next_act = left.split(",")[0]
        if next_act in ("", NO_SUBVERB_LEFT, last.subverb):
            return frozenset()
        request = PrimitiveRequest("manipulate", last.target, hint)
        if not (self._planner.done_in_place_now(snapshot(), request)
                or self._planner.on_seat_now(snapshot(), request)):
            return frozenset()
        return frozenset({key})

    def _disallowed(self, probabilities: dict, held: str) -> frozenset:
        """The pairs the gripper's content and the affordance table rule out now."""
        if not self._config.allowable_only:
            return frozenset()
        return self._planner.affordances.disallowed(probabilities, held, TABLE)

    def _snapshot(self, context, state: ExecutorState, t: float) -> WorldSnapshot:
        """The world as the planner sees it now."""
        X_WO, held, _, X_WG = self._observe(context)
        cmd = commanded(state, t)
        X_GO = np.linalg.inv(X_WG) @ X_WO[held] if held else None
        p_W_head = None
        if self._head_pose.HasValue(context):
            p_W_head = head_sphere_centre_W(self._planner.world.scenario,
                                            self._head_pose.Eval(context).GetAsMatrix4())
        return WorldSnapshot(q=cmd.q, v=cmd.v, a=cmd.a, object_poses_W=X_WO, held=held,
                             X_GO=X_GO, gripper_width_m=float(self._gripper.Eval(context)[0]),
                             held_load=held_load(state.records, held), p_W_head=p_W_head)

    def _record(self, state: ExecutorState, outcome, met, detail, t) -> PrimitiveRecord:
        plan = state.plan
        return PrimitiveRecord(
            verb=plan.request.verb, target=plan.request.target, subverb=plan.subverb,
            held=plan.held, outcome=outcome, post_condition_met=met, detail=detail,
            planned_s=plan.planned_s, executed_s=t - state.primitive_start_s,
            ik_attempts=plan.ik_attempts, min_clearance_m=plan.min_clearance_m,
            plan_ms=plan.plan_ms, t_start_s=state.primitive_start_s, t_end_s=t, plan=plan,
        )

    # --- the update ---------------------------------------------------------------------------
    def _update(self, context, discrete_or_state):
        state: ExecutorState = context.get_abstract_state(self._state_index).get_value()
        new = self._next_state(context, state)
        discrete_or_state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _next_state(self, context, state: ExecutorState) -> ExecutorState:
        t = context.get_time()
        buttons = np.asarray(self._buttons.Eval(context)) > 0.5
        safety_stop = (self._safety_stop.HasValue(context)
                       and self._safety_stop.Eval(context)[0] > 0.5)
        X_WO, held, held_index, _ = self._observe(context)
        # The world as the planner sees it, built once an update and only if asked for (the
        # probability rules below, the planner, the renewal): from the inputs and the state
        # the update started from (what the update adds to it, a refusal's record, changes
        # neither the commanded arm nor the held load).
        snapshot = functools.cache(lambda start=state: self._snapshot(context, start, t))
        probabilities = self._moves_first(
            context, snapshot, self._manipulation_left(
                context, snapshot, self._probability_dict(context), held), held)
        q = np.asarray(self._arm.Eval(context)[:7])
        modes = state.modes
        plan_ok, plan_reason, plan = None, "", None
        if modes.mode == Mode.PLANNING:
            verb, target = modes.active
            gaze = tuple(self._gaze.Eval(context))
            request = PrimitiveRequest(verb, target, self._subverb.Eval(context), gaze)
            result = self._planner.plan(snapshot(), request)
            plan_ok = isinstance(result, Plan)
            plan = result if plan_ok else None
            plan_reason = "" if plan_ok else result.reason
            if not plan_ok:
                record = PrimitiveRecord(verb, target, request.subverb, held, "refused", False,
                                         result.reason, ik_attempts=result.ik_attempts,
                                         plan_ms=result.plan_ms, t_start_s=t, t_end_s=t)
                state = replace(state, records=state.records + (record,),
                                last_refusal=result.reason)
        execution, execution_reason, retargetable, moved = "running", "", False, False
        if modes.mode == Mode.EXECUTING and state.plan is not None:
            moved = target_moved(state, X_WO)
            monitor = dict(state.monitor)
            if state.plan.stages[state.stage].monitored:
                postconditions.monitor(state.plan.post,
                                       postconditions.Observation(X_WO, held), monitor)
            state = replace(state, monitor=tuple(monitor.items()))
            state, execution, execution_reason = advance_stage(
                state, StageInputs(t, q, held_index, float(self._gripper.Eval(context)[0])),
                self._object_index)
            retargetable = state.plan.stages[state.stage].retargetable
        new_modes = advance(modes, ModeInputs(
            t_s=t, probabilities=probabilities, confirm=bool(buttons[0]), veto=bool(buttons[1]),
            stop=bool(buttons[2] or safety_stop), plan_ok=plan_ok, plan_reason=plan_reason,
            execution=execution, execution_reason=execution_reason, retargetable=retargetable,
            target_moved=moved, disallowed=self._disallowed(probabilities, held),
            waiting=self._waiting(context, modes, held),
            renewed=self._renewed(context, state, snapshot, probabilities, held),
        ), self._config)
        state = replace(state, modes=new_modes)

        if modes.mode == Mode.PLANNING and new_modes.mode == Mode.EXECUTING:
            X_WT = X_WO.get(plan.request.target) if plan.request.verb == "reach" else None
            state = replace(state, plan=plan, monitor=(), primitive_start_s=t,
                            X_WT_planned=X_WT)
            state = start_stage(state, 0, t, self._object_index)
        elif modes.mode == Mode.EXECUTING and new_modes.mode == Mode.DONE:
            met, detail = postconditions.check(state.plan.post,
                                               postconditions.Observation(X_WO, held),
                                               dict(state.monitor))
            state = replace(state, records=state.records + (
                self._record(state, "done", met, detail, t),))
        elif new_modes.mode == Mode.ABORTED and modes.mode in (Mode.EXECUTING, Mode.PLANNING):
            reason = new_modes.reason
            if state.plan is not None and modes.mode == Mode.EXECUTING:
                # Stopped in or after the release, the primitive's work is behind it (a
                # set-down's object released upright on the table): judged by its
                # post-condition, not counted as aborted when that is met (the operator, seeing
                # the object set down, moves on and may veto the rest as not heading for the
                # next object).
                released = any(stage.kind == "release"
                               for stage in state.plan.stages[:state.stage + 1])
                met, detail = (postconditions.check(
                    state.plan.post, postconditions.Observation(X_WO, held),
                    dict(state.monitor)) if released else (False, ""))
                record = (self._record(state, "done", True,
                                       f"{detail}; stopped after the release: {reason}", t)
                          if met else self._record(state, "aborted", False, reason, t))
                state = replace(state, records=state.records + (record,))
            # A jerk-limited stop from where the command is now; the gripper keeps what it
            # holds (an aborted primitive never lets go in the air).
            stop = plan_stop(commanded(state, t), self._planner.limits).shifted(t)
            state = replace(state, trajectory=stop, hold_q=stop.final.q)
        elif modes.mode == Mode.EXECUTING and new_modes.mode == Mode.PLANNING:
            pass  # retarget: keep moving; the next update plans from the commanded state
        return state

    # --- outputs ------------------------------------------------------------------------------
    def state(self, context) -> ExecutorState:
        """The executor's state in its ``context`` (for logs and tests; do not modify). A new
        value after every update: an unchanged one means no update since it was read."""
        return self._state(context)

    def _state(self, context) -> ExecutorState:
        return context.get_abstract_state(self._state_index).get_value()

    def _calc_arm(self, context, output):
        cmd = commanded(self._state(context), context.get_time())
        output.SetFromVector(np.concatenate([cmd.q, cmd.v]))

    def _calc_gripper(self, context, output):
        output.SetFromVector([self._state(context).gripper_width_m])

    def _calc_grasp(self, context, output):
        output.SetFromVector([float(self._state(context).grasp_target)])

    def _calc_mode(self, context, output):
        output.SetFromVector([float(self._state(context).modes.mode.value)])

    def _calc_awaiting(self, context, output):
        modes = self._state(context).modes
        waiting = modes.mode == Mode.ARMED and needs_confirm(modes, context.get_time(),
                                                            self._config)
        output.SetFromVector([float(waiting)])

    def _calc_primitive(self, context, output):
        state = self._state(context)
        # Armed: the pair about to be planned (what confirm mode shows the operator).
        active = (state.modes.candidate if state.modes.mode == Mode.ARMED
                  else state.modes.active)
        text = "" if active is None else f"{active[0]} {active[1]}"
        if state.plan is not None and state.plan.subverb and state.modes.mode == Mode.EXECUTING:
            text += f" ({state.plan.subverb})"
        output.set_value(text)

    def _calc_refusal(self, context, output):
        output.set_value(self._state(context).last_refusal)

    def _calc_records(self, context, output):
        output.set_value(self._state(context).records)


