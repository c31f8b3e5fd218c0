"""The executor in the station, driven by a scripted intent: ``gaze-autonomy execute``.

``build_execute_diagram`` wires a ``PrimitiveExecutor`` to the station; its intent inputs
(pair probabilities, target names, subverb, gaze point, buttons) are exported so a script,
or later the recogniser, can drive them. ``run_intent`` plays a list of ``IntentStep``s one
after the other: each step's pair gets probability 1 until the executor reports the
primitive (done, aborted or refused), then nothing for a short gap (the pair falls below
threshold - hysteresis, as a recogniser's would between primitives).

A ``SafetyMonitor`` (autonomy/safety.py) watches the station; its latched stop is the
executor's ``safety_stop`` (the executor aborts with a jerk-limited stop and the run ends),
and its violation counts are the run's ``safety_violations``.
"""

import time
from dataclasses import dataclass, field, fields

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import DiagramBuilder

from gaze_autonomy.autonomy.config import (
    ExecutorConfig,
    load_affordances,
    load_executor_config,
)
from gaze_autonomy.autonomy.executor import TARGET_SLOTS, PrimitiveExecutor
from gaze_autonomy.autonomy.primitives import TABLE, PrimitivePlanner
from gaze_autonomy.autonomy.safety import (
    add_safety_monitor,
    load_safety_config,
    violation_counts_by_label,
)
from gaze_autonomy.autonomy.world import PlanningWorld
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.scenario import Scenario, object_poses
from gaze_autonomy.scene.station import build_station, make_simulator

GAP_S = 0.1
STEP_TIMEOUT_S = 60.0
CHUNK_S = 0.05
# Where the script "looks" to set a lid or cap down: beside its container, nearer the user
# and to their left (the arm's side, -y, is where the mug stands).
LID_SPOT_OFFSET_M = (-0.10, 0.12)


@dataclass(frozen=True)
class IntentStep:
    verb: str
    target: str
    subverb: str = ""


@dataclass
class ExecuteRun:
    scenario: str
    records: list
    steps: int
    sim_time_s: float
    wall_time_s: float
    # Violation onsets by kind (the safety monitor's counts), and the events themselves.
    safety_violations: dict = field(default_factory=dict)
    safety_events: list = field(default_factory=list)
    # Where each object stands at the end (name -> X_WO, 4x4).
    final_object_poses_W: dict = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return (len(self.records) == self.steps and not any(self.safety_violations.values())
                and all(r.outcome == "done" and r.post_condition_met for r in self.records))

    def to_json(self) -> dict:
        return {
            "scenario": self.scenario,
            "success": self.success,
            "safety_violations": self.safety_violations,
            "safety_events": self.safety_events,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "steps": self.steps,
            "final_object_poses_W": {name: np.round(X, 6).tolist()
                                     for name, X in self.final_object_poses_W.items()},
            "primitives": [_finite_or_none({**_record_fields(r), "label": r.label})
                           for r in self.records],
        }


def _record_fields(record) -> dict:
    return {f.name: getattr(record, f.name) for f in fields(record) if f.name != "plan"}


def _finite_or_none(record: dict) -> dict:
    """NaN (no clearance measured, e.g. a refusal) as JSON null."""
    return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in record.items()}


def add_executor(builder, station, handles, scenario: Scenario, config: ExecutorConfig,
                 affordances=None) -> PrimitiveExecutor:
    """A PrimitiveExecutor (its planner on ``scenario``'s planning world, every planning scene
    built here rather than in the first trigger that needs it) added as "executor" and wired
    to the station both ways: poses and arm, gripper and grasp state in; the arm's desired
    state, the gripper and grasp commands out."""
    planner = PrimitivePlanner(PlanningWorld(scenario).build_scenes(),
                               affordances or load_affordances(), config)
    executor = builder.AddNamedSystem("executor", PrimitiveExecutor(planner, handles, config))
    for source, sink in (("body_poses", "body_poses"), ("arm.state", "arm_state"),
                         ("gripper.state", "gripper_state"), ("grasp.state", "grasp_state")):
        builder.Connect(station.GetOutputPort(source), executor.GetInputPort(sink))
    for source, sink in (("arm_desired_state", "arm.desired_state"),
                         ("gripper_command", "gripper.command"),
                         ("grasp_command", "grasp.command")):
        builder.Connect(executor.GetOutputPort(source), station.GetInputPort(sink))
    return executor


def build_execute_diagram(scenario: Scenario, config: ExecutorConfig | None = None,
                          meshcat=None, affordances=None, safety_config=None):
    """Station + executor + safety monitor; returns ``(diagram, station, executor, handles)``."""
    config = config or load_executor_config()
    builder = DiagramBuilder()
    station, handles = build_station(scenario, meshcat=meshcat)
    builder.AddNamedSystem("station", station)
    executor = add_executor(builder, station, handles, scenario, config, affordances)
    monitor = add_safety_monitor(builder, station, handles,
                                 executor.GetOutputPort("arm_desired_state"),
                                 safety_config or load_safety_config())
    builder.Connect(monitor.GetOutputPort("stop"), executor.GetInputPort("safety_stop"))
    builder.ExportOutput(monitor.GetOutputPort("violation_counts"), "safety.violation_counts")
    builder.ExportOutput(monitor.GetOutputPort("events"), "safety.events")
    for name in ("pair_probabilities", "target_names", "subverb", "gaze_point", "buttons"):
        builder.ExportInput(executor.GetInputPort(name), f"intent.{name}")
    for name in ("mode", "current_primitive", "last_refusal", "records"):
        builder.ExportOutput(executor.GetOutputPort(name), f"executor.{name}")
    diagram = builder.Build()
    diagram.set_name(f"execute_{scenario.name}")
    return diagram, station, executor, handles


def set_down_gaze_point(scenario: Scenario, held: str) -> np.ndarray:
    """Where the script looks to set ``held`` down: where it stood at the start (a lid or
    cap: beside its container)."""
    placement = {p.name: p for p in scenario.objects}[held]
    X_WO = object_poses(scenario)
    if placement.seated_on:
        p = X_WO[placement.seated_on][:3, 3].copy()
        p[:2] += LID_SPOT_OFFSET_M
        return p
    return X_WO[held][:3, 3].copy()


def set_intent(diagram, context, step: IntentStep | None, gaze_point=None) -> None:
    """Fixes the intent inputs: ``step``'s pair at probability 1 (None: nothing intended)."""
    p = np.zeros((len(VERBS), TARGET_SLOTS))
    names = ("",) * TARGET_SLOTS
    if step is not None:
        p[VERBS.index(step.verb), 0] = 1.0
        names = (step.target,) + ("",) * (TARGET_SLOTS - 1)
    diagram.GetInputPort("intent.pair_probabilities").FixValue(context, p.ravel())
    diagram.GetInputPort("intent.target_names").FixValue(context, AbstractValue.Make(names))
    diagram.GetInputPort("intent.subverb").FixValue(
        context, AbstractValue.Make(step.subverb if step is not None else ""))
    gaze = np.full(3, np.nan) if gaze_point is None else np.asarray(gaze_point, dtype=float)
    diagram.GetInputPort("intent.gaze_point").FixValue(context, gaze)
    diagram.GetInputPort("intent.buttons").FixValue(context, np.zeros(3))


def run_intent(scenario: Scenario, steps: list[IntentStep], meshcat=None, config=None,
               progress=None, stop_on_failure: bool = True) -> ExecuteRun:
    """Plays ``steps`` through the executor in the station; returns the per-primitive records."""
    diagram, station, executor, handles = build_execute_diagram(scenario, config, meshcat)
    simulator = make_simulator(diagram, handles)
    context = simulator.get_mutable_context()
    set_intent(diagram, context, None)
    simulator.Initialize()
    records_port = diagram.GetOutputPort("executor.records")
    records = []
    start = time.perf_counter()
    held = ""
    for k, step in enumerate(steps):
        gaze = set_down_gaze_point(scenario, held) if step.verb == "set_down" and held else None
        set_intent(diagram, context, step, gaze)
        t_end = context.get_time() + STEP_TIMEOUT_S
        count = len(records)
        while len(records_port.Eval(context)) == count and context.get_time() < t_end:
            simulator.AdvanceTo(context.get_time() + CHUNK_S)
        records = list(records_port.Eval(context))
        set_intent(diagram, context, None)
        simulator.AdvanceTo(context.get_time() + GAP_S)
        records = list(records_port.Eval(context))
        if progress is not None:
            progress(k, step, records[-1] if len(records) > count else None)
        if len(records) == count:
            break
        last = records[-1]
        held = _held_after(step, last, held)
        if stop_on_failure and not (last.outcome == "done" and last.post_condition_met):
            break
    counts = violation_counts_by_label(diagram.GetOutputPort("safety.violation_counts").Eval(
        context))
    events = [e.as_dict() for e in diagram.GetOutputPort("safety.events").Eval(context)]
    plant_context = handles.plant.GetMyContextFromRoot(context)
    final = {name: handles.plant.EvalBodyPoseInWorld(plant_context, body).GetAsMatrix4()
             for name, body in zip(handles.object_names, handles.object_bodies, strict=True)}
    return ExecuteRun(scenario.name, records, len(steps), context.get_time(),
                      time.perf_counter() - start, counts, events, final)


@dataclass
class DryStep:
    """One step of a dry run: the step, the planner's ``Plan`` or ``Refusal``, its CPU time."""

    step: IntentStep
    result: object
    cpu_ms: float


def dry_run(scenario: Scenario, steps: list[IntentStep], config: ExecutorConfig | None = None,
            affordances=None) -> list[DryStep]:
    """Plans ``steps`` ahead without simulating: each on the world the plan before it leaves
    (``primitives.planned_outcome``: kinematic, the held object riding along, a release
    leaving it where the plan puts it), every planning scene built first as the executor
    does, the script's set-down gaze points as in ``run_intent``. Stops after a refusal.
    For comparing planner settings on equal plans and checking every primitive's plan
    cheaply (no dynamics: the simulated runs are ``run_intent``'s)."""
    from gaze_autonomy.autonomy.primitives import Plan, PrimitiveRequest, planned_outcome

    config = load_executor_config() if config is None else config
    world = PlanningWorld(scenario).build_scenes()
    planner = PrimitivePlanner(world, affordances or load_affordances(), config)
    snapshot, held, out = world.initial_snapshot(), "", []
    for step in steps:
        gaze = set_down_gaze_point(scenario, held) if step.verb == "set_down" and held else None
        request = PrimitiveRequest(step.verb, step.target, step.subverb, gaze_point_W=gaze)
        c0 = time.process_time()
        result = planner.plan(snapshot, request)
        out.append(DryStep(step, result, (time.process_time() - c0) * 1e3))
        if not isinstance(result, Plan):
            break
        snapshot = planned_outcome(world, snapshot, result)
        held = snapshot.held
    return out


def _held_after(step: IntentStep, record, held: str) -> str:
    if step.verb == "reach" and record.outcome == "done":
        return step.target
    if step.verb == "set_down" and record.outcome == "done":
        return ""
    if step.verb == "manipulate" and record.subverb in ("close", "screw"):
        return ""
    return held


def activity_steps(primitives) -> list[IntentStep]:
    """Intent steps from an activity's primitives (``human.activity.Primitive`` objects)."""
    steps = []
    for p in primitives:
        target = TABLE if p.verb == "set_down" else p.target
        steps.append(IntentStep(p.verb, target, p.subverb))
    return steps

