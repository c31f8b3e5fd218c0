"""The dwell trigger: a fixation held on one object for ``dwell_s`` triggers the next allowable
primitive on it — the gaze interface common in assistive robots, the battery's baseline.

What is looked at (:func:`looked_at`): the object whose centre is within ``capture_deg`` (4°)
of the gaze ray, the nearest, else the object (or table) the ray hits — each object's area of
interest grown by the tracker's error, as gaze-selection interfaces do; a fixation survives
the gaze leaving for up to ``max_gap_s`` (0.2 s: blinks, flicker) (:func:`advance_dwell`).

What "the next allowable primitive" is comes from what the gripper holds (``grasp.state``) and
the affordance table (``autonomy/config/affordances.yaml``), by :func:`next_primitive`:

- nothing held, a graspable object fixated → ``reach`` it;
- something held, the table fixated → ``set_down``;
- something held, a target the table lists for it → ``move`` there, or ``manipulate`` it when
  the held object is already at that target (:func:`held_at_target`);
- anything else (the held object itself, a target the table does not list) → nothing.

"Already at that target" is decided from the executor's records and the poses: the held
object is at target T when the last primitive the executor finished (outcome ``done``) since
it grasped the object was a move or a manipulation on T, or, when nothing has been done with
it since its reach, when it is a lid or cap sitting on T's ``lid_seat`` (within the planner's
``SEATED_TOL_M``): a lid reached on its container is opened there without a move.

The trigger says verb and target, like the recogniser; the manipulate subverb is left to the
executor's ``subverb`` input, whatever the loop feeds it for every trigger.

:func:`advance_dwell` (pure) holds the fixation logic; :class:`DwellTrigger` moves values
between ports, its discrete state and that function.
"""

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.autonomy.config import AffordanceTable, _load_typed, load_affordances
from gaze_autonomy.autonomy.geometry import frame_in_object, grasp_frame_names
from gaze_autonomy.autonomy.primitives import SEATED_TOL_M
from gaze_autonomy.errors import ConfigError, SceneError, allowed
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.catalogue import object_spec

DEFAULT_DWELL_CONFIG = Path(__file__).resolve().parent / "config" / "dwell.yaml"
TABLE = "table"
TARGET_SLOTS = 4  # the executor's: Object 1..3 and the support surface
DEFAULT_PERIOD_S = 1.0 / 60.0
# After the GazeObjectSensor (1 ms after the reconstructor), so this sample's gaze object.
DEFAULT_OFFSET_S = 2e-3


@dataclass
class DwellConfig:
    """When a fixation triggers (see config/dwell.yaml)."""

    dwell_s: float = 1.0
    hold_s: float = 0.5
    max_gap_s: float = 0.2
    capture_deg: float = 4.0

    def validate(self, source: str = "<config>") -> None:
        for key in ("dwell_s", "hold_s"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"dwell config '{source}': {key} is {getattr(self, key)}; "
                                  "expected > 0")
        for key in ("max_gap_s", "capture_deg"):
            if not getattr(self, key) >= 0:
                raise ConfigError(f"dwell config '{source}': {key} is {getattr(self, key)}; "
                                  "expected >= 0")


def load_dwell_config(path: str | Path = DEFAULT_DWELL_CONFIG) -> DwellConfig:
    """Loads and checks a dwell config (default: loop/config/dwell.yaml)."""
    config = _load_typed(Path(path), DwellConfig, "dwell config")
    config.validate(str(path))
    return config


# --- the pure core ------------------------------------------------------------------------------
@dataclass(frozen=True)
class DwellState:
    """The fixation being timed and the pair fired last.

    ``column``: the object fixated (target column: objects in order, then the table; -1 none);
    ``since_s``: when its dwell began (the gaze's arrival on it, or the last firing on it);
    ``last_on_s``: the last sample on it; ``pending_column`` / ``pending_since_s``: where the
    gaze is while away from it (for at most ``max_gap_s``), and since when;
    ``fired_column`` / ``fired_verb`` (VERBS index): the pair fired last, held on the output
    until ``fired_until_s``.
    """

    column: int = -1
    since_s: float = math.nan
    last_on_s: float = math.nan
    pending_column: int = -1
    pending_since_s: float = math.nan
    fired_column: int = -1
    fired_verb: int = -1
    fired_until_s: float = -math.inf

    def as_vector(self) -> np.ndarray:
        return np.array([self.column, self.since_s, self.last_on_s, self.pending_column,
                         self.pending_since_s, self.fired_column, self.fired_verb,
                         self.fired_until_s], dtype=float)

    @classmethod
    def from_vector(cls, x) -> "DwellState":
        return cls(int(x[0]), float(x[1]), float(x[2]), int(x[3]), float(x[4]), int(x[5]),
                   int(x[6]), float(x[7]))


def looked_at(index: int, goa_rad, valid: bool, n_objects: int, capture_rad: float) -> int:
    """The column a sample looks at: the object whose centre is nearest the ray when within
    ``capture_rad`` of it (a small lid seen past a 1-2° tracker bias hits the table behind it),
    else the object (or table) the ray hits; -1 when invalid or nothing."""
    if not valid:
        return -1
    goa = np.asarray(goa_rad, dtype=float)[:n_objects]
    if capture_rad > 0 and np.isfinite(goa).any():
        j = int(np.nanargmin(goa))
        if goa[j] <= capture_rad:
            return j
    return int(index)


def advance_dwell(state: DwellState, column: int, t_s: float,
                  decide: Callable[[int], str | None], config: DwellConfig) -> DwellState:
    """The state after one gaze sample looking at ``column`` (-1 nothing, an invalid sample;
    see :func:`looked_at`); ``decide(column)`` is the verb allowed on it now, or None.

    A fixation on an object lasts while the gaze stays on it; it may leave (to another
    object, to nothing, in a blink) for up to ``config.max_gap_s`` and come back. Gone for
    longer, the fixation ends, and one on where the gaze is now began when it got there.
    Once a fixation has lasted ``dwell_s`` and ``decide`` allows a verb, that pair fires
    (held for ``hold_s``) and the dwell restarts: a fixation that goes on fires again only
    after another ``dwell_s``.
    """
    eps = 1e-9
    if column >= 0 and column == state.column:
        state = replace(state, last_on_s=t_s, pending_column=-1, pending_since_s=math.nan)
    elif state.column >= 0 and t_s - state.last_on_s <= config.max_gap_s + eps:
        if column != state.pending_column:
            state = replace(state, pending_column=column, pending_since_s=t_s)
    else:
        arrived = (state.pending_since_s if column >= 0 and column == state.pending_column
                   else t_s)
        state = replace(state, column=column, since_s=arrived if column >= 0 else math.nan,
                        last_on_s=t_s if column >= 0 else math.nan, pending_column=-1,
                        pending_since_s=math.nan)
    if column >= 0 and column == state.column and t_s - state.since_s >= config.dwell_s - eps:
        verb = decide(column)
        if verb is not None:
            state = replace(state, since_s=t_s, fired_column=column,
                            fired_verb=VERBS.index(verb), fired_until_s=t_s + config.hold_s)
    return state


def next_primitive(target: str, held: str, affordances: AffordanceTable,
                   at_target: bool) -> str | None:
    """The verb a dwell on ``target`` triggers while the gripper holds ``held`` ('' nothing);
    None when no primitive is allowed on it (see the module docstring)."""
    if target == TABLE:
        return "set_down" if held else None
    if not held:
        return "reach" if grasp_frame_names(target) else None
    if target == held:
        return None
    can_move = affordances.move_goal(held, target) is not None
    can_manipulate = bool(affordances.subverbs(held, target))
    if can_manipulate and (at_target or not can_move):
        return "manipulate"
    return "move" if can_move else None


def held_at_target(held: str, target: str, records: Sequence, seated_on_target: bool) -> bool:
    """Whether ``held`` is already at ``target``: the executor's last finished primitive since
    it grasped ``held`` was a move or manipulation on ``target``; when none was, whether it sits
    on ``target``'s seat (``seated_on_target``). ``records``: the executor's PrimitiveRecords."""
    for record in reversed(records):
        if record.outcome != "done":
            continue
        if record.verb == "reach" and record.target == held:
            break
        if record.held == held and record.verb in ("move", "manipulate"):
            return record.target == target
    return seated_on_target


def seated_on(lid: str, container: str, X_WO: dict) -> bool:
    """Whether ``lid`` fits ``container`` and sits on its ``lid_seat`` (within SEATED_TOL_M)."""
    if object_spec(lid).fits_on != container:
        return False
    p_seat = (X_WO[container] @ frame_in_object(container, "lid_seat"))[:3, 3]
    return bool(np.linalg.norm(X_WO[lid][:3, 3] - p_seat) <= SEATED_TOL_M)


def slot_names(object_names: Sequence[str], target: str | None) -> tuple[str, ...]:
    """The executor's S = 4 target slots: ``target`` (an object) first, then the other objects
    in order, up to three; the table in the last slot."""
    objects = [n for n in object_names if n != target]
    if target is not None and target != TABLE:
        objects.insert(0, target)
    objects = (objects + [""] * (TARGET_SLOTS - 1))[: TARGET_SLOTS - 1]
    return (*objects, TABLE)


class DwellTrigger(LeafSystem):
    """Triggers the next allowable primitive on an object fixated for ``dwell_s``.

    Input ports:
        gaze_object_index (1): the GazeObjectSensor's column of the gaze object (objects in
            ``object_names`` order, then the table), -1 for none.
        goa (n + 1): the sensor's gaze object angles (rad; NaN when invalid): an object whose
            centre is within ``capture_deg`` of the ray is looked at (:func:`looked_at`).
        gaze_valid (1): the sensor's validity of this sample (> 0.5 valid).
        grasp_state (1): the station's ``grasp.state``: the held object's index, or -1.
        body_poses (abstract): the station plant's body poses (for a lid on its seat).
        records (abstract tuple of PrimitiveRecord): the executor's ``records``.
        awaiting_confirm (1, optional): the executor's; while > 0.5 the fired pair is held
            past ``hold_s`` (shown to the operator, it waits for their confirm or veto: held
            0.5 s, it was gone before a confirm could come, and nothing fired in confirm mode).

    Output ports (the executor's inputs of the same names):
        pair_probabilities (16): 1.0 on the fired (verb, slot) while it is held, else 0;
            verb-major (reach, move, set_down, manipulate), slots as ``target_names``.
        target_names (abstract tuple of 4 str): :func:`slot_names` of the fired target.

    State: one discrete group, :class:`DwellState` as a vector, sampled every ``period_s``
    from ``offset_s`` on. A fired pair is output only while it is still the allowable
    primitive on its target (a reach whose object got grasped meanwhile is withdrawn).
    """

    def __init__(self, plant, object_names: Sequence[str],
                 affordances: AffordanceTable | None = None, config: DwellConfig | None = None,
                 period_s: float = DEFAULT_PERIOD_S, offset_s: float = DEFAULT_OFFSET_S):
        super().__init__()
        self._config = config or load_dwell_config()
        self._config.validate()
        self._affordances = affordances or load_affordances()
        self._names = tuple(object_names)
        self._columns = (*self._names, TABLE)
        self._bodies = []
        for name in self._names:
            if not plant.HasBodyNamed(name):
                raise SceneError(f"dwell trigger: the plant has no body '{name}'; objects must "
                                 "be bodies of the station's plant")
            self._bodies.append(int(plant.GetBodyByName(name).index()))
        self._column = self.DeclareVectorInputPort("gaze_object_index", 1)
        self._goa = self.DeclareVectorInputPort("goa", len(self._columns))
        self._valid = self.DeclareVectorInputPort("gaze_valid", 1)
        self._grasp = self.DeclareVectorInputPort("grasp_state", 1)
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._records = self.DeclareAbstractInputPort("records", AbstractValue.Make(()))
        self._awaiting = self.DeclareVectorInputPort("awaiting_confirm", 1)
        self._state = self.DeclareDiscreteState(DwellState().as_vector())
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)
        self.DeclareVectorOutputPort("pair_probabilities", len(VERBS) * TARGET_SLOTS,
                                     self._calc_probabilities,
                                     {self.all_input_ports_ticket(),
                                      self.discrete_state_ticket(self._state),
                                      self.time_ticket()})
        self.DeclareAbstractOutputPort(
            "target_names", lambda: AbstractValue.Make(("",) * TARGET_SLOTS),
            self._calc_target_names, {self.discrete_state_ticket(self._state)})

    @classmethod
    def for_station(cls, handles, affordances=None, config=None, **kwargs) -> "DwellTrigger":
        """The trigger for a built station (its plant and object names)."""
        return cls(handles.plant, handles.object_names, affordances, config, **kwargs)

    def _held(self, context) -> str:
        index = int(round(self._grasp.Eval(context)[0]))
        if index >= len(self._names):
            raise SceneError(f"dwell trigger: grasp_state {index} names no object; objects: "
                             f"{allowed(self._names)}")
        return self._names[index] if index >= 0 else ""

    def _decider(self, context) -> Callable[[int], str | None]:
        held = self._held(context)

        def decide(column: int) -> str | None:
            target = self._columns[column]
            at = False
            if held and target != TABLE and target != held:
                poses = self._poses.Eval(context)
                X_WO = {n: poses[b].GetAsMatrix4() for n, b in zip(self._names, self._bodies,
                                                                    strict=True)}
                at = held_at_target(held, target, self._records.Eval(context),
                                    seated_on(held, target, X_WO))
            return next_primitive(target, held, self._affordances, at)

        return decide

    def _sample(self, context, discrete_state) -> None:
        state = DwellState.from_vector(context.get_discrete_state(self._state).value())
        index = int(round(self._column.Eval(context)[0]))
        if index >= len(self._columns):
            raise SceneError(f"dwell trigger: gaze_object_index {index} is not a column; "
                             f"columns: {allowed(self._columns)}")
        column = looked_at(index, self._goa.Eval(context), self._valid.Eval(context)[0] > 0.5,
                           len(self._names), math.radians(self._config.capture_deg))
        new = advance_dwell(state, column, context.get_time(), self._decider(context),
                            self._config)
        discrete_state.set_value(self._state, new.as_vector())

    def _fired(self, context) -> tuple[int, int] | None:
        """The held (verb index, column), if it is still held and still allowable."""
        state = DwellState.from_vector(context.get_discrete_state(self._state).value())
        awaiting = (self._awaiting.HasValue(context)
                    and self._awaiting.Eval(context)[0] > 0.5)
        if state.fired_column < 0 or (context.get_time() >= state.fired_until_s
                                      and not awaiting):
            return None
        verb = self._decider(context)(state.fired_column)
        if verb is None or VERBS.index(verb) != state.fired_verb:
            return None
        return state.fired_verb, state.fired_column

    def _calc_probabilities(self, context, output) -> None:
        p = np.zeros((len(VERBS), TARGET_SLOTS))
        fired = self._fired(context)
        if fired is not None:
            verb, column = fired
            names = slot_names(self._names, self._columns[column])
            p[verb, names.index(self._columns[column])] = 1.0
        output.SetFromVector(p.ravel())

    def _calc_target_names(self, context, output) -> None:
        state = DwellState.from_vector(context.get_discrete_state(self._state).value())
        target = self._columns[state.fired_column] if state.fired_column >= 0 else None
        output.set_value(slot_names(self._names, target))


def build_dwell_trigger(builder, parts):
    """The loop's ``dwell`` trigger (``loop.diagram.TRIGGER_BUILDERS``): a DwellTrigger fed by
    the gaze sensor and the station; the executor's ``records`` are connected to its
    ``records`` input once the executor is added (``loop.diagram``)."""
    from gaze_autonomy.loop.diagram import TriggerPorts

    trigger = builder.AddNamedSystem("dwell_trigger", DwellTrigger.for_station(parts.handles))
    for name in ("gaze_object_index", "goa", "gaze_valid"):
        builder.Connect(parts.sensor.GetOutputPort(name), trigger.GetInputPort(name))
    builder.Connect(parts.station.GetOutputPort("grasp.state"), trigger.GetInputPort("grasp_state"))
    builder.Connect(parts.station.GetOutputPort("body_poses"), trigger.GetInputPort("body_poses"))
    return TriggerPorts(trigger.GetOutputPort("pair_probabilities"),
                        trigger.GetOutputPort("target_names"), None, trigger)
