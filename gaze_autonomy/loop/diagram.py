"""The closed loop as one Drake diagram: the person's gaze makes the arm do the activity.

```
station ─body_poses, grasp.state─▶ SimulatedOperator ─gaze_pixel, confidence, valid, head_pose─▶
  [tracker faults] ─▶ GazeRayReconstructor ─▶ GazeObjectSensor ─▶ FeatureExtractor (+ the
  gripper's object in the dominant hand) ─▶ ActionPrimitiveRecogniser ─▶ RecogniserToExecutor
  ─pair_probabilities, target_names─▶ PrimitiveExecutor (+ RecipeSubverb, TableGazePoint,
  the operator's buttons) ─▶ station (arm, gripper, grasp); SafetyMonitor watching it all.
```

The trigger — what drives the executor's ``pair_probabilities`` and ``target_names`` — is
chosen by name from :data:`TRIGGER_BUILDERS`: ``recogniser`` (the paper's scheme: the
features, the network and the adapter above), ``intent`` (the operator's intent, one-hot
from its go time on: the upper bound), ``dwell`` (written in ``loop/dwell.py``, looked up
when asked for). A builder is ``build(builder, parts) -> TriggerPorts``. Tracker faults are
inserted between the operator and the reconstructor by :data:`FAULT_BUILDER` when a run has
faults (``loop/faults.py``). The activity (a shipped name or an activity YAML) names its
scenario: nothing here is written per activity.
"""

import importlib
from dataclasses import dataclass, field
from pathlib import Path

from pydrake.systems.framework import DiagramBuilder

from gaze_autonomy.autonomy.config import load_executor_config
from gaze_autonomy.autonomy.execute import add_executor
from gaze_autonomy.autonomy.executor import PrimitiveExecutor
from gaze_autonomy.autonomy.safety import add_safety_monitor, load_safety_config
from gaze_autonomy.errors import ConfigError, allowed
from gaze_autonomy.features.systems import FeatureExtractor
from gaze_autonomy.gaze.systems import GazeObjectSensor, GazeRayReconstructor
from gaze_autonomy.gaze.targets import support_plane_from_scenario, targets_from_catalogue
from gaze_autonomy.human.activity import SUBVERBS, load_activity, scenario_file
from gaze_autonomy.human.operator import GAZE_READOUT_OFFSET_S, SimulatedOperator
from gaze_autonomy.loop import signals
from gaze_autonomy.loop.records import TRIGGERS
from gaze_autonomy.loop.systems import (
    GripperHandObjects,
    IntentTrigger,
    PrimitiveProposal,
    RecipeSubverb,
    RecogniserToExecutor,
    TableGazePoint,
)
from gaze_autonomy.scene.scenario import load_scenario
from gaze_autonomy.scene.station import build_station

GAZE_PORTS = ("gaze_pixel", "gaze_confidence", "gaze_valid", "head_pose")


@dataclass
class TriggerPorts:
    """What a trigger builder hands back: the output ports that drive the executor.

    ``subverb`` None: the recipe's subverb (:class:`RecipeSubverb`) is used."""

    pair_probabilities: object
    target_names: object
    subverb: object | None = None
    system: object | None = None


@dataclass
class LoopParts:
    """The loop's systems, filled in while it is built; ``diagram`` once built."""

    activity: object  # human.activity.Activity
    scenario: object  # scene.scenario.Scenario
    trigger: str
    seed: int
    handles: object  # scene.station.StationHandles
    station: object
    operator: SimulatedOperator
    sensor_columns: tuple = ()  # the gaze sensor's columns: objects, then the table
    rays: GazeRayReconstructor = None
    sensor: GazeObjectSensor = None
    executor: PrimitiveExecutor = None
    monitor: object = None  # autonomy.safety.SafetyMonitor
    gaze_point: TableGazePoint = None
    hand_objects: GripperHandObjects = None
    trigger_ports: TriggerPorts = None
    extractor: FeatureExtractor = None  # recogniser trigger only
    recogniser: object = None  # ActionPrimitiveRecogniser (recogniser trigger, or watching)
    recogniser_adapter: RecogniserToExecutor = None
    model_dir: Path | None = None
    trained: object = None  # recognition.training.TrainedRecogniser (loaded before the gaze)
    faults: tuple = ()
    overlays: object = None
    executor_config: object = None  # autonomy.config.ExecutorConfig
    # Callables ``(root_context) -> iterable of LoopEvent`` run_loop calls after every step
    # (faults acting on the world, e.g. the nudge, add theirs here).
    monitors: list = field(default_factory=list)
    calibrated: bool = True
    diagram: object = None

    @property
    def object_names(self) -> tuple:
        return tuple(self.handles.object_names)

    @property
    def table_column(self) -> int:
        return len(self.handles.object_names)


def _recogniser_trigger(builder, parts: LoopParts) -> TriggerPorts:
    adapter = _add_recogniser(builder, parts)
    return TriggerPorts(adapter.GetOutputPort("pair_probabilities"),
                        adapter.GetOutputPort("target_names"), None, adapter)


def _add_recogniser(builder, parts: LoopParts) -> RecogniserToExecutor:
    """Features + recogniser + the adapter to the executor's slots (returns the adapter)."""
    from gaze_autonomy.recognition.systems import ActionPrimitiveRecogniser

    trained = parts.trained
    extractor = builder.AddNamedSystem("features", FeatureExtractor(
        parts.activity.objects, parts.sensor_columns, trained.feature_config))
    recogniser = builder.AddNamedSystem("recogniser", ActionPrimitiveRecogniser(
        trained, calibrated=parts.calibrated))
    adapter = builder.AddNamedSystem("recogniser_to_executor",
                                     RecogniserToExecutor(trained.class_names))
    for name in ("gaze_object_index", "goa", "goas", "gaze_valid"):
        builder.Connect(parts.sensor.GetOutputPort(name), extractor.GetInputPort(name))
    builder.Connect(parts.hand_objects.GetOutputPort("hand_objects"),
                    extractor.GetInputPort("hand_objects"))
    builder.Connect(extractor.GetOutputPort("window"), recogniser.GetInputPort("window"))
    builder.Connect(extractor.GetOutputPort("object_order"),
                    recogniser.GetInputPort("object_order"))
    builder.Connect(recogniser.GetOutputPort("pair_probabilities"),
                    adapter.GetInputPort("pair_probabilities"))
    builder.Connect(extractor.GetOutputPort("object_order"), adapter.GetInputPort("object_order"))
    parts.extractor, parts.recogniser, parts.recogniser_adapter = extractor, recogniser, adapter
    return adapter


def _intent_trigger(builder, parts: LoopParts) -> TriggerPorts:
    trigger = builder.AddNamedSystem("intent_trigger", IntentTrigger(parts.object_names, SUBVERBS))
    builder.Connect(parts.operator.GetOutputPort("intent"), trigger.GetInputPort("intent"))
    return TriggerPorts(trigger.GetOutputPort("pair_probabilities"),
                        trigger.GetOutputPort("target_names"), trigger.GetOutputPort("subverb"),
                        trigger)


# name -> builder, or "module:function" imported when first asked for.
TRIGGER_BUILDERS = {
    "recogniser": _recogniser_trigger,
    "intent": _intent_trigger,
    "dwell": "gaze_autonomy.loop.dwell:build_dwell_trigger",
}
# ``insert(builder, parts, faults, gaze_ports: dict name -> OutputPort) -> dict`` (the same
# four ports, through the fault systems); may append world monitors to ``parts.monitors``.
FAULT_BUILDER = "gaze_autonomy.loop.faults:insert_tracker_faults"


def _resolve(reference, what: str):
    if callable(reference):
        return reference
    module, _, name = reference.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        raise ConfigError(f"{what}: {reference} is not available in this build") from None


def build_loop_diagram(activity, trigger: str = "recogniser", seed: int = 0,
                       model_dir=None, meshcat=None, *, operator_index: int = 0, run: int = 0,
                       faults=(), operator_config=None, executor_config=None,
                       safety_config=None, overlays: bool = True,
                       watch_recogniser: bool = False, calibrated: bool = True) -> LoopParts:
    """The whole closed loop for ``activity`` (a shipped activity name or YAML path; it
    names its scenario), driven by ``trigger`` (:data:`TRIGGER_BUILDERS`).

    The operator is ``SimulatedOperator.for_station(..., seed, operator_index, run)``: a person
    from the operator seed family, never a corpus subject. ``model_dir``: the recogniser run
    folder (default: ``models/recogniser_loop``, the dominant hand alone). ``meshcat``: the
    station's visualizer and the loop's overlays (``overlays=False`` leaves those out).
    ``watch_recogniser``: with another trigger, run the recogniser too (not driving anything:
    its outputs can be logged beside the trigger's). ``calibrated``: the recogniser's pair
    probabilities under the training class frequencies (the card's ``class_prior``), not the
    class-balanced softmax (``ActionPrimitiveRecogniser``; docs/studies/loop_trigger).
    """
    if trigger not in TRIGGERS:
        raise ConfigError(f"trigger '{trigger}': must be {allowed(TRIGGERS)}")
    act = load_activity(activity) if isinstance(activity, str | Path) else activity
    scenario = load_scenario(scenario_file(act))
    executor_config = executor_config or load_executor_config()
    builder = DiagramBuilder()
    station, handles = build_station(scenario, meshcat=meshcat)
    builder.AddNamedSystem("station", station)
    operator = builder.AddNamedSystem("operator", SimulatedOperator.for_station(
        handles, act, seed, operator_index, run, operator_config))
    parts = LoopParts(act, scenario, trigger, seed, handles, station, operator,
                      model_dir=model_dir, faults=tuple(faults), calibrated=calibrated)
    builder.Connect(station.GetOutputPort("body_poses"), operator.GetInputPort("body_poses"))
    builder.Connect(station.GetOutputPort("grasp.state"), operator.GetInputPort("grasp_state"))

    if trigger == "recogniser" or watch_recogniser:
        # Loaded first: the gaze sensor takes the model's gaze cone (its input's definition).
        from gaze_autonomy.recognition.predict import default_loop_model_dir
        from gaze_autonomy.recognition.training import load_run

        parts.model_dir = Path(model_dir) if model_dir else default_loop_model_dir()
        parts.trained = load_run(parts.model_dir)
    _add_gaze(builder, parts)
    parts.hand_objects = builder.AddNamedSystem("hand_objects", GripperHandObjects(
        handles.object_names, act.objects, operator.setup.subject.dominant_hand))
    builder.Connect(station.GetOutputPort("grasp.state"),
                    parts.hand_objects.GetInputPort("grasp_state"))
    parts.trigger_ports = _resolve(TRIGGER_BUILDERS[trigger], f"trigger '{trigger}'")(
        builder, parts)
    if watch_recogniser and parts.recogniser is None:
        _add_recogniser(builder, parts)
    _add_executor(builder, parts, executor_config, safety_config)
    if meshcat is not None and overlays:
        from gaze_autonomy.viz.overlays import LoopOverlays

        parts.overlays = builder.AddNamedSystem("overlays", LoopOverlays(
            meshcat, parts.object_names, handles.plant))
        _connect_overlays(builder, parts)
    parts.diagram = builder.Build()
    parts.diagram.set_name(f"loop_{act.name}_{trigger}")
    return parts


def _add_gaze(builder, parts: LoopParts) -> None:
    op, handles = parts.operator, parts.handles
    targets = targets_from_catalogue(handles.object_names,
                                     support_plane_from_scenario(parts.scenario))
    parts.sensor_columns = targets.column_names
    parts.rays = builder.AddNamedSystem("gaze_rays", GazeRayReconstructor(
        op.setup.camera, op.setup.head_T_camera, offset_s=GAZE_READOUT_OFFSET_S))
    # The recogniser's gaze object is the one its model was trained with (the card's cone);
    # the other triggers read the exact ray (the dwell trigger has its own capture angle).
    gaze_config = parts.trained.feature_config.gaze_config() if parts.trained else None
    parts.sensor = builder.AddNamedSystem("gaze_sensor", GazeObjectSensor(
        handles.plant, targets, gaze_config))
    gaze = {name: op.GetOutputPort(name) for name in GAZE_PORTS}
    if parts.faults:
        gaze = _resolve(FAULT_BUILDER, "tracker faults")(builder, parts, parts.faults, gaze)
    for name in GAZE_PORTS:
        builder.Connect(gaze[name], parts.rays.GetInputPort(name))
    builder.Connect(parts.station.GetOutputPort("body_poses"),
                    parts.sensor.GetInputPort("body_poses"))
    builder.Connect(parts.rays.GetOutputPort("gaze_ray"), parts.sensor.GetInputPort("gaze_ray"))
    builder.Connect(parts.rays.GetOutputPort("gaze_ray_valid"),
                    parts.sensor.GetInputPort("gaze_ray_valid"))
    parts.gaze_point = builder.AddNamedSystem("table_gaze_point",
                                              TableGazePoint(parts.table_column))
    for name in ("gaze_object_index", "hit_point"):
        builder.Connect(parts.sensor.GetOutputPort(name), parts.gaze_point.GetInputPort(name))


def _add_executor(builder, parts: LoopParts, config, safety_config) -> None:
    station, handles, op = parts.station, parts.handles, parts.operator
    executor = add_executor(builder, station, handles, parts.scenario, config)
    parts.monitor = add_safety_monitor(
        builder, station, handles, executor.GetOutputPort("arm_desired_state"),
        safety_config or load_safety_config(), stop_to=executor.GetInputPort("safety_stop"),
        head_pose_source=op.GetOutputPort("head_pose"))
    ports = parts.trigger_ports
    builder.Connect(ports.pair_probabilities, executor.GetInputPort("pair_probabilities"))
    builder.Connect(ports.target_names, executor.GetInputPort("target_names"))
    if ports.subverb is None:
        recipe = builder.AddNamedSystem("recipe_subverb", RecipeSubverb(
            signals.script_manipulations(op.setup.primitives), handles.object_names))
        builder.Connect(station.GetOutputPort("grasp.state"), recipe.GetInputPort("grasp_state"))
        builder.Connect(executor.GetOutputPort("records"), recipe.GetInputPort("records"))
        builder.Connect(recipe.GetOutputPort("subverb"), executor.GetInputPort("subverb"))
    else:
        builder.Connect(ports.subverb, executor.GetInputPort("subverb"))
    builder.Connect(parts.gaze_point.GetOutputPort("gaze_point"),
                    executor.GetInputPort("gaze_point"))
    builder.Connect(op.GetOutputPort("buttons"), executor.GetInputPort("buttons"))
    # The planner keeps out of the head where the person holds it (the monitor checks there).
    builder.Connect(op.GetOutputPort("head_pose"), executor.GetInputPort("head_pose"))
    if config.confirm_required or config.confirm_after_vetoes > 0:
        proposal = builder.AddNamedSystem("proposal", PrimitiveProposal(handles.object_names))
        builder.Connect(executor.GetOutputPort("current_primitive"),
                        proposal.GetInputPort("current_primitive"))
        builder.Connect(executor.GetOutputPort("awaiting_confirm"),
                        proposal.GetInputPort("awaiting_confirm"))
        builder.Connect(proposal.GetOutputPort("proposal"), op.GetInputPort("proposal"))
        # A trigger that holds its pair while it is shown (the dwell trigger's fired pair).
        if ports.system is not None and ports.system.HasInputPort("awaiting_confirm"):
            builder.Connect(executor.GetOutputPort("awaiting_confirm"),
                            ports.system.GetInputPort("awaiting_confirm"))
    # A trigger that reads the executor's records (the dwell trigger: is the held object at
    # the target already?) gets them here: the executor is added after the trigger.
    system = ports.system
    if system is not None and system.HasInputPort("records"):
        builder.Connect(executor.GetOutputPort("records"), system.GetInputPort("records"))
    parts.executor = executor
    parts.executor_config = config


def _connect_overlays(builder, parts: LoopParts) -> None:
    ov, ports = parts.overlays, parts.trigger_ports
    builder.Connect(parts.rays.GetOutputPort("gaze_ray"), ov.GetInputPort("gaze_ray"))
    builder.Connect(parts.sensor.GetOutputPort("hit_point"), ov.GetInputPort("hit_point"))
    builder.Connect(ports.pair_probabilities, ov.GetInputPort("pair_probabilities"))
    builder.Connect(ports.target_names, ov.GetInputPort("target_names"))
    builder.Connect(parts.station.GetOutputPort("body_poses"), ov.GetInputPort("body_poses"))
    builder.Connect(parts.executor.GetOutputPort("mode"), ov.GetInputPort("mode"))
    builder.Connect(parts.executor.GetOutputPort("current_primitive"),
                    ov.GetInputPort("current_primitive"))
    builder.Connect(parts.operator.GetOutputPort("intent"), ov.GetInputPort("intent"))
