"""One closed-loop run: simulate until the operator sees the activity done, log what happened.

``run_loop`` builds the loop (:func:`gaze_autonomy.loop.diagram.build_loop_diagram`), runs it
until the operator's ``activity_done`` or a time cap, and returns a
:class:`gaze_autonomy.loop.records.LoopRun` (the battery's record) with the operator's 60 Hz
samples beside it. Logging is a Simulator monitor (``EventLog.observe``, after every step): it
reads output ports and never changes the diagram's state.

Events (``LoopEvent.kind``):
- ``intent_onset``: the operator's intent key changed to a primitive (time: its onset_s);
- ``trigger``: the executor went to planning a pair (time: that executor update); ``correct``
  when the pair is the operator's current intent (verb and target), ``latency_ms`` from that
  intent's onset, ``during_idle`` when the operator was in an idle period, ``outcome``
  'refused' when its plan was refused (no motion: not an execution in the figures);
- ``retarget``: a trigger while a reach was executing (the executor replans toward the new
  target; also logged as a ``trigger``);
- ``primitive``: a new executor record (done / aborted / refused, its post-condition);
- ``ik_failure``: a refusal after the planner had tried IK (``ik_attempts`` > 0); refusals of
  pairs the planner rejects before any IK (nothing held, not in the affordance table, ...) are
  ``primitive`` events only;
- ``veto``: the operator's veto count rose; ``safety_violation``: the monitor logged an onset;
- ``drop``: the gripper let go of an object the executor still commanded it to hold;
- ``idle_start`` / ``idle_end``: the operator's idle flag changed.

A run ends when the operator sees the activity done, at the time cap, or
LATCHED_STOP_GRACE_S after a safety violation: the monitor's stop latches until a reset and
the loop has none, so the arm would not move again (the run has failed).

A run is ``completed`` when the operator saw the activity done, the executor's records hold
every primitive of the activity's dominant sequence, in order, done with its post-condition
met (:func:`matched_primitives`), nothing was dropped and no safety violation occurred.
"""

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import EventStatus

from gaze_autonomy.autonomy.modes import Mode
from gaze_autonomy.loop.diagram import build_loop_diagram
from gaze_autonomy.loop.records import LoopEvent, LoopRun
from gaze_autonomy.loop.signals import TABLE
from gaze_autonomy.packages import portable_path
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.station import make_simulator

# After the operator sees the activity done, the executor may still be finishing the last
# primitive (the operator sees a lid closed before the gripper has opened and withdrawn): the
# run goes on until the executor is no longer planning or executing, at most this long.
FINISH_GRACE_S = 20.0
# The cap when none is given: generous against the intent-driven times (the executor's
# motions run at 0.22 m/s at the tool; powdered_drink's 21 primitives took 170 s scripted).
DEFAULT_MAX_TIME_S = 600.0
CHUNK_S = 1.0
# A run ends this long (simulated s) after a safety violation latched the monitored stop.
LATCHED_STOP_GRACE_S = 5.0


@dataclass
class OperatorSamples:
    """The operator's outputs just after each of its 60 Hz updates (the battery's eye-movement
    statistics read ``t_s``, ``uv_px``, ``confidence``, ``intent``, ``truth``)."""

    t_s: np.ndarray
    uv_px: np.ndarray
    confidence: np.ndarray
    intent: np.ndarray
    truth: np.ndarray
    idle: np.ndarray
    buttons: np.ndarray
    column_names: tuple = ()


@dataclass
class LoopOutcome:
    run: LoopRun
    samples: OperatorSamples
    sim_time_s: float
    records: tuple = ()  # the executor's PrimitiveRecords
    # (t_s, text) whenever the shown status (mode, primitive) changed: the recording's caption.
    status: list = field(default_factory=list)

    def __iter__(self):
        """``run, samples = run_loop(...)``, as the battery unpacks it."""
        return iter((self.run, self.samples))

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.run.wall_time_s if self.run.wall_time_s > 0 else math.nan


def matched_primitives(primitives, records) -> int:
    """How many of the activity's ``primitives`` (in order) the executor's ``records`` hold
    done with their post-condition met, each matched after the previous one: the verb and
    target, and for a manipulation its subverb (a scoop of the coffee can is not its opening)."""
    done = [(r.verb, r.target, r.subverb if r.verb == "manipulate" else "")
            for r in records if r.outcome == "done" and r.post_condition_met]
    k = 0
    for n, p in enumerate(primitives):
        want = (p.verb, TABLE if p.verb == "set_down" else p.target,
                (p.subverb or "") if p.verb == "manipulate" else "")
        while k < len(done) and done[k] != want:
            k += 1
        if k == len(done):
            return n
        k += 1
    return len(primitives)


class EventLog:
    """The run's observer: called with the root context after every simulator step."""

    def __init__(self, parts, started_wall_s: float, until=None):
        self.parts = parts
        self.events: list[LoopEvent] = []
        self.status: list = []
        self._rows = {k: [] for k in ("t_s", "uv_px", "confidence", "intent", "truth", "idle",
                                      "buttons")}
        self._op = parts.operator
        self._ex = parts.executor
        self._period_s = parts.executor_config.period_s
        self._last_k = -1
        self._intent_key = None
        self._intent = np.full(8, np.nan)
        self._idle = False
        self._vetoes = 0
        self._mode = Mode.IDLE
        self._primitive = ""
        self._n_records = 0
        self._n_safety = 0
        self._first_violation_s = math.inf
        self._held = -1
        # The executor's and the safety monitor's state values last read: a step that did not
        # update them (most steps: 60 Hz gaze events in between) has nothing new to log.
        self._ex_state = None
        self._monitor_state = None
        # Ports kept as handles: observe runs after every simulator step.
        self._ex_ports = {name: self._ex.GetOutputPort(name) for name in
                          ("mode", "current_primitive", "records", "grasp_command")}
        self._safety_events = parts.monitor.GetOutputPort("events")
        self._grasp_state = parts.station.GetOutputPort("grasp.state")
        self.done = False
        self.done_s = math.nan
        self._started = started_wall_s
        self._extra = list(parts.monitors)
        self._until = until
        self.stopped = ""

    def observe(self, root):
        t = root.get_time()
        self._observe_operator(root)
        self._observe_executor(root, t)
        self._observe_world(root, t)
        for monitor in self._extra:
            self.events.extend(monitor(root))
        if self.done and (self._mode not in (Mode.PLANNING, Mode.EXECUTING)
                          or t > self.done_s + FINISH_GRACE_S):
            self.stopped = "the operator saw the activity done"
        elif self._n_safety and t >= self._first_violation_s + LATCHED_STOP_GRACE_S:
            # The monitored stop latches until a reset, and the loop has none: the arm will
            # not move again, and the run has failed (a safety violation).
            self.stopped = "a safety violation latched the monitored stop"
        elif self._until is not None and self._until(self):
            self.stopped = "the caller's condition held"
        if self.stopped:
            return EventStatus.ReachedTermination(None, self.stopped)
        return None

    # --- the operator -------------------------------------------------------------------------
    def _observe_operator(self, root):
        ctx = self._op.GetMyContextFromRoot(root)
        state = self._op.state(ctx)
        if state.k == self._last_k:
            return
        self._last_k = state.k
        t_k = state.k / 60.0
        out = state.out
        intent = np.asarray(out.intent, dtype=float)
        row = self._rows
        row["t_s"].append(t_k)
        row["uv_px"].append(np.asarray(out.uv_px, dtype=float))
        row["confidence"].append(float(out.confidence))
        row["intent"].append(intent)
        row["truth"].append([*out.por_W, out.fixated_column, float(out.saccade)])
        row["idle"].append(float(out.idle))
        row["buttons"].append(np.asarray(out.buttons, dtype=float))
        key = tuple(state.intent_key)
        if key != self._intent_key and intent[0] >= 0:
            verb, target = self._pair_of(intent)
            self.events.append(LoopEvent(float(intent[5]), "intent_onset", verb, target,
                                         detail=f"primitive {int(intent[0])}"
                                         + (" (recovery)" if intent[7] > 0.5 else "")))
        self._intent_key = key
        self._intent = intent
        if bool(out.idle) != self._idle:
            self._idle = bool(out.idle)
            self.events.append(LoopEvent(t_k, "idle_start" if self._idle else "idle_end"))
        if state.vetoes > self._vetoes:
            self._vetoes = state.vetoes
            self.events.append(LoopEvent(t_k, "veto", *self._pair_of(intent),
                                         detail=f"executing: {self._primitive}; "
                                         f"{state.veto_reason}", during_idle=self._idle))
        if bool(out.done) and not self.done:
            self.done, self.done_s = True, t_k

    def _pair_of(self, intent):
        if not (intent[0] >= 0):
            return "", ""
        column = int(intent[2])
        names = self.parts.object_names
        return VERBS[int(intent[1])], (names[column] if column < len(names) else TABLE)

    # --- the executor -------------------------------------------------------------------------
    def _observe_executor(self, root, t):
        ctx = self._ex.GetMyContextFromRoot(root)
        state = self._ex.state(ctx)
        if state is self._ex_state:
            return
        self._ex_state = state
        mode = Mode(int(self._ex_ports["mode"].Eval(ctx)[0]))
        text = self._ex_ports["current_primitive"].Eval(ctx)
        t_update = math.floor(t / self._period_s + 1e-6) * self._period_s
        if (mode == Mode.PLANNING and self._mode == Mode.EXECUTING
                and text.split(" (")[0] == self._primitive.split(" (")[0]):
            words = text.split()
            self.events.append(LoopEvent(t_update, "replan", words[0], words[1],
                                         detail=state.modes.reason))
        elif mode == Mode.PLANNING and (self._mode != Mode.PLANNING or text != self._primitive):
            self._log_trigger(t_update, text, retarget=self._mode == Mode.EXECUTING)
        if (mode, text) != (self._mode, self._primitive):
            self.status.append((t_update, f"{mode.name.lower()}: {text}" if text
                                else mode.name.lower()))
        self._mode, self._primitive = mode, text
        records = self._ex_ports["records"].Eval(ctx)
        for r in records[self._n_records:]:
            if r.outcome == "refused":
                self._mark_trigger_refused(r.verb, r.target)
            self.events.append(LoopEvent(r.t_end_s, "primitive", r.verb, r.target,
                                         outcome=r.outcome,
                                         post_condition_met=bool(r.post_condition_met),
                                         detail=r.subverb if r.outcome == "done" else r.detail))
            if r.outcome == "refused" and r.ik_attempts > 0:
                self.events.append(LoopEvent(r.t_end_s, "ik_failure", r.verb, r.target,
                                             detail=r.detail))
        self._n_records = len(records)

    def _mark_trigger_refused(self, verb: str, target: str) -> None:
        """The last trigger of (verb, target), if its plan was refused: outcome 'refused' (no
        motion: not counted among the executions in the wrong-trigger figures)."""
        for k in range(len(self.events) - 1, -1, -1):
            e = self.events[k]
            if e.kind == "trigger":
                if (e.verb, e.target) == (verb, target) and not e.outcome:
                    self.events[k] = dataclasses.replace(e, outcome="refused")
                return

    def _log_trigger(self, t, text, retarget: bool):
        words = text.split()
        verb, target = (words[0], words[1]) if len(words) >= 2 else ("", "")
        want = self._pair_of(self._intent)
        has_intent = self._intent[0] >= 0
        latency = float((t - self._intent[5]) * 1e3) if has_intent else None
        self.events.append(LoopEvent(
            t, "trigger", verb, target, correct=bool(has_intent and (verb, target) == want),
            latency_ms=latency, during_idle=self._idle,
            detail=f"intent: {want[0]} {want[1]}" if has_intent else "no intent"))
        if retarget:
            self.events.append(LoopEvent(t, "retarget", verb, target))

    # --- the world ------------------------------------------------------------------------------
    def _observe_world(self, root, t):
        monitor = self.parts.monitor
        monitor_ctx = monitor.GetMyContextFromRoot(root)
        monitor_state = monitor.monitor_state(monitor_ctx)
        if monitor_state is not self._monitor_state:
            self._monitor_state = monitor_state
            events = self._safety_events.Eval(monitor_ctx)
            for v in events[self._n_safety:]:
                d = v.as_dict()
                self.events.append(LoopEvent(
                    float(d.get("t_s", t)), "safety_violation",
                    detail=f"{d.get('kind', '')}: {d.get('detail', '')}"))
            if events and not self._n_safety:
                self._first_violation_s = float(events[0].as_dict().get("t_s", t))
            self._n_safety = len(events)
        station_ctx = self.parts.station.GetMyContextFromRoot(root)
        held = int(round(self._grasp_state.Eval(station_ctx)[0]))
        if held == self._held:
            return
        commanded = int(round(self._ex_ports["grasp_command"].Eval(
            self._ex.GetMyContextFromRoot(root))[0]))
        if self._held >= 0 and commanded == self._held:
            self.events.append(LoopEvent(t, "drop", target=self.parts.object_names[self._held],
                                         detail="the grasp let go while commanded to hold"))
        self._held = held

    def samples(self) -> OperatorSamples:
        r = self._rows
        n = len(r["t_s"])
        return OperatorSamples(
            t_s=np.asarray(r["t_s"], dtype=float),
            uv_px=np.asarray(r["uv_px"], dtype=float).reshape(n, 2),
            confidence=np.asarray(r["confidence"], dtype=float),
            intent=np.asarray(r["intent"], dtype=float).reshape(n, 8),
            truth=np.asarray(r["truth"], dtype=float).reshape(n, 5),
            idle=np.asarray(r["idle"], dtype=float),
            buttons=np.asarray(r["buttons"], dtype=float).reshape(n, 3),
            column_names=(*self.parts.object_names, TABLE),
        )


def run_loop(activity, trigger: str = "recogniser", seed: int = 0, faults=(), model_dir=None,
             meshcat=None, max_time_s: float | None = None, *, operator_index: int = 0,
             run: int = 0, progress=None, until=None, **build_options) -> LoopOutcome:
    """Simulates one closed-loop run of ``activity`` (see the module docstring).

    ``max_time_s``: the simulated-time cap (default :data:`DEFAULT_MAX_TIME_S`);
    ``progress(t_s, log)``: called about once per simulated second; ``until(log) -> bool``
    (an :class:`EventLog`) ends the run early after the step where it holds (e.g. right
    after the first trigger, before its plan is computed); ``build_options`` go to
    :func:`build_loop_diagram` (operator_config, executor_config, safety_config, overlays).
    With ``meshcat``, the run is paced at real time only if the caller sets the simulator so;
    recordings are the caller's (StartRecording before, StaticHtml after).
    """
    max_time_s = DEFAULT_MAX_TIME_S if max_time_s is None else float(max_time_s)
    start = time.perf_counter()
    parts = build_loop_diagram(activity, trigger, seed, model_dir, meshcat,
                               operator_index=operator_index, run=run, faults=faults,
                               **build_options)
    log = EventLog(parts, start, until)
    simulator = make_simulator(parts.diagram, parts.handles, extra_monitor=log.observe)
    simulator.Initialize()
    context = simulator.get_mutable_context()
    while context.get_time() < max_time_s and not log.stopped:
        simulator.AdvanceTo(min(max_time_s, context.get_time() + CHUNK_S))
        if progress is not None:
            progress(context.get_time(), log)
    wall = time.perf_counter() - start
    records = tuple(parts.executor.GetOutputPort("records").Eval(
        parts.executor.GetMyContextFromRoot(context)))
    primitives = parts.operator.setup.primitives
    samples = log.samples()
    loop_run = LoopRun(
        scenario=parts.activity.name, seed=seed, trigger=trigger, faults=tuple(faults),
        n_primitives=len(primitives), primitives_done=matched_primitives(primitives, records),
        time_s=log.done_s if log.done else context.get_time(),
        idle_s=float(samples.idle.sum() / 60.0), wall_time_s=wall,
        model=portable_path(parts.model_dir) if trigger == "recogniser" else "",
        latency_reference="onset", events=sorted(log.events, key=lambda e: e.t_s),
    )
    loop_run.completed = bool(log.done and loop_run.primitives_done == loop_run.n_primitives
                              and loop_run.count("drop") == 0
                              and loop_run.count("safety_violation") == 0)
    return LoopOutcome(loop_run, samples, context.get_time(), records, log.status)
