"""The closed loop's adapter systems: thin LeafSystems over :mod:`gaze_autonomy.loop.signals`.

Each moves one part's output into the form the next part reads; none holds state except
``TableGazePoint`` (the last gaze hit on the table, in its discrete state).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.autonomy.primitives import NO_SUBVERB_LEFT
from gaze_autonomy.loop import signals
from gaze_autonomy.recording.types import VERBS

SLOTS = signals.EXECUTOR_SLOTS


def _declare_pair_outputs(system, calc_pair, calc_names, tickets):
    system.DeclareVectorOutputPort("pair_probabilities", len(VERBS) * SLOTS, calc_pair, tickets)
    system.DeclareAbstractOutputPort(
        "target_names", lambda: AbstractValue.Make(("",) * SLOTS), calc_names, tickets)


class RecogniserToExecutor(LeafSystem):
    """The recogniser's pair classes as the executor's verb × slot probabilities.

    Input ports:
        pair_probabilities (C): the ActionPrimitiveRecogniser's (NaN when invalid).
        object_order (abstract tuple[str, ...]): the FeatureExtractor's slot objects
            (Object 1 … n, then the support surface).
    Output ports:
        pair_probabilities (4·S): verb-major over Object 1 … 3 and the support surface.
        target_names (abstract tuple of S str): the objects of those slots, 'table' last.

    ``class_names``: the recogniser card's classes ('reach:object_1', …). No state: direct
    feedthrough.
    """

    def __init__(self, class_names):
        super().__init__()
        self._slots = signals.class_slots(class_names)
        self._pair = self.DeclareVectorInputPort("pair_probabilities", len(class_names))
        self._order = self.DeclareAbstractInputPort("object_order", AbstractValue.Make(tuple()))
        tickets = {self._pair.ticket(), self._order.ticket()}
        _declare_pair_outputs(self, self._calc_pair, self._calc_names, tickets)

    def _convert(self, context):
        return signals.recogniser_to_executor(
            self._pair.Eval(context), self._slots, self._order.Eval(context))

    def _calc_pair(self, context, output):
        output.SetFromVector(self._convert(context)[0])

    def _calc_names(self, context, output):
        output.set_value(self._convert(context)[1])


class IntentTrigger(LeafSystem):
    """The operator's intent as a one-hot pair from its go time on: the ``intent`` trigger.

    Input ports:
        intent (8): the SimulatedOperator's ``intent``.
    Output ports:
        pair_probabilities (4·S), target_names (abstract tuple of S str): as the recogniser
            adapter's; all zero / '' before go_s and without an intent.
        subverb (abstract str): the intent's subverb ('' if none).

    ``object_names``: the station's objects (the intent's target columns; the table after
    them). No state; the outputs depend on the input and the time.
    """

    def __init__(self, object_names, subverbs):
        super().__init__()
        self._names = tuple(object_names)
        self._subverbs = tuple(subverbs)
        self._intent = self.DeclareVectorInputPort("intent", len(signals.INTENT_FIELDS))
        tickets = {self._intent.ticket(), self.time_ticket()}
        _declare_pair_outputs(self, self._calc_pair, self._calc_names, tickets)
        self.DeclareAbstractOutputPort("subverb", lambda: AbstractValue.Make(""),
                                       self._calc_subverb, tickets)

    def _convert(self, context):
        return signals.intent_to_executor(self._intent.Eval(context), context.get_time(),
                                          self._names, self._subverbs)

    def _calc_pair(self, context, output):
        output.SetFromVector(self._convert(context)[0])

    def _calc_names(self, context, output):
        output.set_value(self._convert(context)[1])

    def _calc_subverb(self, context, output):
        output.set_value(self._convert(context)[2])


class RecipeSubverb(LeafSystem):
    """The recipe's subverbs for manipulating each object with the held one.

    Input ports:
        grasp_state (1): the station's held object index (-1 none).
        records (abstract tuple of PrimitiveRecord): the executor's.
    Output ports:
        subverb (abstract str): for every other object T of the station, "T=a,b": the
            recipe's manipulations of T with the held object not done yet, in order
            (:func:`signals.script_subverbs`), or ``NO_SUBVERB_LEFT`` ('none': none left, or
            the pair is not in the recipe; the executor refuses it); ';'-joined. The executor
            reads its planned target's (``primitives.subverb_hint_for``) and takes the first,
            passing over one whose effect the world already shows (a lid to open that a move
            has already taken off its seat). '' when nothing is held. Every target, not
            the one the recogniser favours: the pair the executor plans is the one that
            dwelt, which need not be the favoured one when it is planned.

    ``script``: :func:`signals.script_manipulations` of the activity's dominant primitives;
    ``object_names``: the station's. No state (the executor's records are its memory).
    """

    def __init__(self, script, object_names):
        super().__init__()
        self._script = tuple(script)
        self._names = tuple(object_names)
        self._grasp = self.DeclareVectorInputPort("grasp_state", 1)
        self._records = self.DeclareAbstractInputPort("records", AbstractValue.Make(()))
        self.DeclareAbstractOutputPort("subverb", lambda: AbstractValue.Make(""),
                                       self._calc_subverb)

    def _calc_subverb(self, context, output):
        held_index = int(round(float(self._grasp.Eval(context)[0])))
        held = self._names[held_index] if 0 <= held_index < len(self._names) else ""
        if not held:
            output.set_value("")
            return
        records = self._records.Eval(context)
        hints = []
        for target in self._names:
            if target != held:
                remaining = signals.script_subverbs(self._script, records, held, target)
                hints.append(f"{target}={','.join(remaining) or NO_SUBVERB_LEFT}")
        output.set_value(";".join(hints))


class GripperHandObjects(LeafSystem):
    """The hand-object features of the loop: the gripper's object in the dominant hand.

    Input ports:
        grasp_state (1): the station's held object index (station order, -1 none).
    Output ports:
        hand_objects (2): left, right as positions in the activity's objects (-1 empty).
    """

    def __init__(self, station_names, activity_objects, dominant_hand: str):
        super().__init__()
        self._station = tuple(station_names)
        self._objects = tuple(activity_objects)
        self._dominant = dominant_hand
        self._grasp = self.DeclareVectorInputPort("grasp_state", 1)
        self.DeclareVectorOutputPort("hand_objects", 2, self._calc_hands,
                                     {self._grasp.ticket()})

    def _calc_hands(self, context, output):
        held = int(round(float(self._grasp.Eval(context)[0])))
        output.SetFromVector(signals.hand_objects_from_grasp(
            held, self._station, self._objects, self._dominant))


class TableGazePoint(LeafSystem):
    """Where the person last fixated the table: the executor's set-down ``gaze_point``.

    Input ports:
        gaze_object_index (1), hit_point (3): the GazeObjectSensor's.
    Output ports:
        gaze_point (3): the mean hit of the last run of at least ``min_samples`` consecutive
        samples on the table (a fixation, not a saccade sweeping across it), within
        ``hold_s`` of its last sample; NaN otherwise.

    A person setting something down looks at the spot, then at the object coming down; the
    point is held ``hold_s`` so that a set-down triggered while the eyes are on the held
    object still knows where to go. A single sample on the table (a saccade from one object
    to another crosses it, a glance passes over it) is not a spot. State: discrete
    ``point`` (3), ``t_s`` (1) and the current run on the table (its sum (3) and count (1)),
    sampled every ``period_s`` from ``offset_s`` on (after the sensor).
    """

    def __init__(self, table_column: int, hold_s: float = 3.0, period_s: float = 1.0 / 60.0,
                 offset_s: float = 1.5e-3, min_samples: int = 6):
        super().__init__()
        self._table = int(table_column)
        self._hold_s = float(hold_s)
        self._min = int(min_samples)
        self._index = self.DeclareVectorInputPort("gaze_object_index", 1)
        self._hit = self.DeclareVectorInputPort("hit_point", 3)
        self._point = self.DeclareDiscreteState(np.full(3, np.nan))
        self._t = self.DeclareDiscreteState(np.array([-np.inf]))
        self._run = self.DeclareDiscreteState(np.zeros(4))
        self.DeclareVectorOutputPort(
            "gaze_point", 3, self._calc_point,
            {self.time_ticket(), self.discrete_state_ticket(self._point),
             self.discrete_state_ticket(self._t)})
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)

    def _sample(self, context, discrete_state):
        hit = np.asarray(self._hit.Eval(context))
        on_table = int(self._index.Eval(context)[0]) == self._table and np.isfinite(hit).all()
        run = signals.table_run(context.get_discrete_state(self._run).get_value(), hit,
                                on_table)
        discrete_state.set_value(self._run, run)
        if run[3] >= self._min:
            discrete_state.set_value(self._point, run[:3] / run[3])
            discrete_state.set_value(self._t, [context.get_time()])

    def _calc_point(self, context, output):
        t_hit = context.get_discrete_state(self._t).get_value()[0]
        fresh = context.get_time() - t_hit <= self._hold_s
        point = context.get_discrete_state(self._point).get_value()
        output.SetFromVector(point if fresh else np.full(3, np.nan))


class PrimitiveProposal(LeafSystem):
    """What the interface shows it is about to do and waits for the operator's confirm on
    (confirm mode, or an escalation after vetoes): nothing (NaN) while nothing waits.

    Input ports:
        current_primitive (abstract str): the executor's.
        awaiting_confirm (1): the executor's (> 0.5 while an armed pair waits).
    Output ports:
        proposal (2): [verb index, target column] (:func:`signals.proposal_from_primitive`).
    """

    def __init__(self, object_names):
        super().__init__()
        self._names = tuple(object_names)
        self._text = self.DeclareAbstractInputPort("current_primitive", AbstractValue.Make(""))
        self._awaiting = self.DeclareVectorInputPort("awaiting_confirm", 1)
        self.DeclareVectorOutputPort("proposal", 2, self._calc_proposal,
                                     {self._text.ticket(), self._awaiting.ticket()})

    def _calc_proposal(self, context, output):
        if not self._awaiting.Eval(context)[0] > 0.5:
            output.SetFromVector(np.full(2, np.nan))
            return
        output.SetFromVector(signals.proposal_from_primitive(self._text.Eval(context),
                                                             self._names))
