"""Benchmark figures of the gaze area.

Workload: the powdered-drink activity's catalogue objects laid out as in its shipped scenario
(the lid seated on the pitcher), the table as a bounded plane, and a 60 s synthetic recording
(:mod:`gaze_autonomy.gaze.synthetic`: 60 Hz gaze, 100 Hz poses, one object moving).

- ``gaze_step_us_p50`` / ``gaze_step_us_p99``: one 60 Hz online step of the Drake systems
  themselves — the ``GazeRayReconstructor``'s and then the ``GazeObjectSensor``'s periodic
  discrete update, each evaluated in its diagram context and written to its state (pixel →
  world ray; ray cast against the objects at the plant's ``body_poses`` and the table, GOA,
  GOAS) — per sample of the recording; microseconds, over all samples of ``STEP_BLOCKS``
  passes through the recording (after one warm-up pass).
- ``gaze_step_us_p50_best_block``: the smallest of the passes' medians: on a shared machine
  the other processes inflate whole stretches of time, and the quietest pass shows what the
  code costs (the pooled p50 shows what it cost this time).
- ``gaze_batch_s``: :func:`compute_gaze_table` over the whole 60 s recording (targets built
  beforehand, as for a corpus), seconds; median of 3 runs (1 when quick).
"""

import time

import numpy as np

from gaze_autonomy.gaze.gaze_table import (
    GazeConfig,
    body_poses_at,
    compute_gaze_table,
    recording_object_poses,
)
from gaze_autonomy.gaze.synthetic import synthetic_gaze_recording
from gaze_autonomy.gaze.systems import DEFAULT_SENSOR_OFFSET_S
from gaze_autonomy.gaze.targets import (
    support_plane_from_scenario,
    targets_from_catalogue,
)
from gaze_autonomy.recording.types import ObjectEntry

ACTIVITY = "powdered_drink"
# Passes through the 60 s recording (3600 steps each) timed for the step figures.
STEP_BLOCKS = 8


def bench_workload(duration_s: float):
    """(recording, targets) of the benchmark activity."""
    from gaze_autonomy.scene import catalogue
    from gaze_autonomy.scene.scenario import load_scenario, object_poses

    scenario = load_scenario(ACTIVITY)
    X_WO = object_poses(scenario)  # lids resolved onto their seats
    positions = np.array([X_WO[p.name][:3, 3] for p in scenario.objects])
    # Level placements: the yaw of each object's x axis.
    yaws = np.array([np.arctan2(X_WO[p.name][1, 0], X_WO[p.name][0, 0]) for p in scenario.objects])
    names = [p.name for p in scenario.objects]
    objects = [
        ObjectEntry(n, catalogue.object_mesh_uri(n), tuple(catalogue.center_of_mass_m(n)))
        for n in names
    ]
    recording = synthetic_gaze_recording(
        objects, positions, yaw_rad=yaws, duration_s=duration_s,
        table_height_m=float(scenario.table.xyz[2]), activity=ACTIVITY, seed=0,
    )
    return recording, targets_from_catalogue(names, support_plane_from_scenario(scenario))


def _gaze_diagram(recording, targets, config: GazeConfig):
    """The two gaze systems in a diagram with a plant whose free bodies are the objects.

    The reconstructor's inputs are exported (fixed per step); the sensor reads the plant's
    ``body_poses`` output, as in the station.
    """
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import SpatialInertia
    from pydrake.systems.framework import DiagramBuilder

    from gaze_autonomy.gaze.systems import GazeObjectSensor, GazeRayReconstructor

    builder = DiagramBuilder()
    plant = builder.AddSystem(MultibodyPlant(0.0))
    for name in targets.names:
        plant.AddRigidBody(name, SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    meta = recording.meta
    rec = builder.AddSystem(GazeRayReconstructor(meta.camera, meta.head_T_camera, config))
    sensor = builder.AddSystem(GazeObjectSensor(plant, targets, config))
    for name in ("gaze_pixel", "gaze_confidence", "gaze_valid", "head_pose"):
        builder.ExportInput(rec.GetInputPort(name), name)
    builder.Connect(rec.GetOutputPort("gaze_ray"), sensor.GetInputPort("gaze_ray"))
    builder.Connect(rec.GetOutputPort("gaze_ray_valid"), sensor.GetInputPort("gaze_ray_valid"))
    builder.Connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))
    return builder.Build(), plant, rec, sensor


def _step_times_us(recording, targets, config: GazeConfig, n_steps: int) -> np.ndarray:
    """Microseconds of each step's two update events (reconstructor, then sensor), applied.

    Per sample, untimed: the plant's object poses, the tracker's pixel, confidence and head
    pose are set and the plant's ``body_poses`` evaluated (the station computes them for
    everyone anyway). Timed: each system's periodic discrete update evaluated in its diagram
    context and written to its state, as the simulator does at the sample time.
    """
    from pydrake.math import RigidTransform, RotationMatrix

    diagram, plant, rec, sensor = _gaze_diagram(recording, targets, config)
    context = diagram.CreateDefaultContext()
    plant_ctx = plant.GetMyMutableContextFromRoot(context)
    rec_ctx = rec.GetMyMutableContextFromRoot(context)
    sensor_ctx = sensor.GetMyMutableContextFromRoot(context)
    t_s = recording.gaze.t_s[:n_steps]
    p_WH, R_WH, head_ok = body_poses_at(recording, "head", t_s, config.max_pose_gap_s)
    p_WO, R_WO, objects_ok = recording_object_poses(recording, targets, t_s, config.max_pose_gap_s)
    bodies = [plant.GetBodyByName(name) for name in targets.names]
    ports = {name: diagram.GetInputPort(name) for name in
             ("gaze_pixel", "gaze_confidence", "gaze_valid", "head_pose")}
    gaze = recording.gaze
    times = np.empty(len(t_s))
    for i in range(len(t_s)):
        ok = bool(head_ok[i] and objects_ok[i])
        for j, body in enumerate(bodies):
            if ok:
                X = RigidTransform(RotationMatrix(R_WO[i, j]), p_WO[i, j])
                plant.SetFreeBodyPose(plant_ctx, body, X)
        ports["gaze_pixel"].FixValue(context, gaze.uv_px[i])
        ports["gaze_confidence"].FixValue(context, [gaze.confidence[i]])
        ports["gaze_valid"].FixValue(context, [float(ok)])
        X_WH = RigidTransform(RotationMatrix(R_WH[i]), p_WH[i]) if ok else RigidTransform()
        ports["head_pose"].FixValue(context, X_WH)
        plant.get_body_poses_output_port().Eval(plant_ctx)
        context.SetTime(t_s[i] + DEFAULT_SENSOR_OFFSET_S)
        start = time.perf_counter_ns()
        rec_ctx.SetDiscreteState(rec.EvalUniquePeriodicDiscreteUpdate(rec_ctx))
        sensor_ctx.SetDiscreteState(sensor.EvalUniquePeriodicDiscreteUpdate(sensor_ctx))
        times[i] = (time.perf_counter_ns() - start) / 1000.0
    return times


def run(figures: dict, quick: bool = False) -> None:
    """Adds the step figures (with ``gaze_step_us_p50_best_block``) and ``gaze_batch_s``."""
    config = GazeConfig()
    recording, targets = bench_workload(duration_s=60.0)
    n_steps = 600 if quick else len(recording.gaze)
    _step_times_us(recording, targets, config, n_steps)  # warm-up: caches, branch predictors
    blocks = [
        _step_times_us(recording, targets, config, n_steps)
        for _ in range(1 if quick else STEP_BLOCKS)
    ]
    steps = np.concatenate(blocks)
    figures["gaze_step_us_p50"] = round(float(np.percentile(steps, 50)), 1)
    figures["gaze_step_us_p99"] = round(float(np.percentile(steps, 99)), 1)
    figures["gaze_step_us_p50_best_block"] = round(float(min(map(np.median, blocks))), 1)
    runs = []
    for _ in range(1 if quick else 3):
        start = time.perf_counter()
        compute_gaze_table(recording, config, targets=targets)
        runs.append(time.perf_counter() - start)
    figures["gaze_batch_s"] = round(float(np.median(runs)), 4)
