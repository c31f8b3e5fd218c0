"""Drake gaze systems: each in isolation (FixValue / Eval), and the pair stepped over a
recording giving the batch table's numbers."""

import math

import numpy as np
import pytest
import trimesh
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from gaze_autonomy.errors import GazeError
from gaze_autonomy.features.playback import RecordingPlayback
from gaze_autonomy.gaze.gaze_table import GazeConfig, compute_gaze_table
from gaze_autonomy.gaze.synthetic import HEAD_T_CAMERA, NEON_LIKE_CAMERA, synthetic_gaze_recording
from gaze_autonomy.gaze.systems import GazeObjectSensor, GazeRayReconstructor
from gaze_autonomy.gaze.targets import GazeTargets, SupportPlane, targets_from_recording
from gaze_autonomy.recording.types import ObjectEntry

TABLE_Z = 0.75
PERIOD = 1.0 / 60.0


def box_mesh():
    mesh = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    mesh.apply_translation((0.0, 0.0, 0.05))
    return mesh


def ball_mesh():
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    mesh.apply_translation((0.0, 0.0, 0.05))
    return mesh


def make_plant() -> MultibodyPlant:
    """A plant whose only bodies are the free-floating box and ball (poses come from tests)."""
    plant = MultibodyPlant(0.0)
    for name in ("box", "ball"):
        plant.AddRigidBody(name, SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    return plant


def make_targets() -> GazeTargets:
    return GazeTargets(
        ("box", "ball"), [box_mesh(), ball_mesh()], [(0, 0, 0.05), (0, 0, 0.05)],
        SupportPlane(height_m=TABLE_Z),
    )


def body_poses_value(plant, X_by_name: dict):
    value = plant.get_body_poses_output_port().Allocate()
    poses = [RigidTransform() for _ in range(plant.num_bodies())]
    for name, X in X_by_name.items():
        poses[int(plant.GetBodyByName(name).index())] = X
    value.set_value(poses)
    return value


def update(system, context) -> None:
    """Applies the system's periodic discrete update once."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


def test_reconstructor_ray_through_the_principal_point():
    rec = GazeRayReconstructor(NEON_LIKE_CAMERA, HEAD_T_CAMERA)
    ctx = rec.CreateDefaultContext()
    assert rec.GetOutputPort("gaze_ray_valid").Eval(ctx)[0] == 0.0  # nothing sampled yet
    cam = NEON_LIKE_CAMERA
    rec.GetInputPort("gaze_pixel").FixValue(ctx, [cam.cx, cam.cy])  # confidence unconnected
    X_WH = RigidTransform([0.1, 0.2, 1.2])
    rec.GetInputPort("head_pose").FixValue(ctx, AbstractValue.Make(X_WH))
    update(rec, ctx)
    ray = rec.GetOutputPort("gaze_ray").Eval(ctx)
    # The optical axis: the camera's z, which HEAD_T_CAMERA pitches 15° below the head's x.
    np.testing.assert_allclose(ray[:3], [0.18, 0.2, 1.23], atol=1e-12)
    pitch = math.radians(15.0)
    np.testing.assert_allclose(ray[3:], [math.cos(pitch), 0.0, -math.sin(pitch)], atol=1e-12)
    assert rec.GetOutputPort("gaze_ray_valid").Eval(ctx)[0] == 1.0


@pytest.mark.parametrize(
    "pixel, confidence, valid_in",
    [([np.nan, np.nan], 0.9, None), ([800, 600], 0.5, None), ([800, 600], 0.9, 0.0),
     ([-5, 600], 0.9, None)],
    ids=["blink", "low_confidence", "tracker_flag", "off_image"],
)
def test_reconstructor_invalid_samples(pixel, confidence, valid_in):
    rec = GazeRayReconstructor(NEON_LIKE_CAMERA, HEAD_T_CAMERA)
    ctx = rec.CreateDefaultContext()
    rec.GetInputPort("gaze_pixel").FixValue(ctx, pixel)
    rec.GetInputPort("gaze_confidence").FixValue(ctx, [confidence])
    rec.GetInputPort("head_pose").FixValue(ctx, AbstractValue.Make(RigidTransform()))
    if valid_in is not None:
        rec.GetInputPort("gaze_valid").FixValue(ctx, [valid_in])
    update(rec, ctx)
    assert rec.GetOutputPort("gaze_ray_valid").Eval(ctx)[0] == 0.0
    assert np.isnan(rec.GetOutputPort("gaze_ray").Eval(ctx)).all()


def test_sensor_gaze_object_goa_and_goas():
    plant = make_plant()
    sensor = GazeObjectSensor(plant, make_targets())
    ctx = sensor.CreateDefaultContext()
    poses = {
        "box": RigidTransform([1.0, 0.0, TABLE_Z]),
        "ball": RigidTransform([1.0, 0.3, TABLE_Z]),
    }
    sensor.GetInputPort("body_poses").FixValue(ctx, body_poses_value(plant, poses))
    eye = np.array([0.0, 0.0, TABLE_Z + 0.05])
    sensor.GetInputPort("gaze_ray").FixValue(ctx, np.concatenate([eye, [1.0, 0.0, 0.0]]))
    sensor.GetInputPort("gaze_ray_valid").FixValue(ctx, [1.0])
    ctx.SetTime(1e-3)
    update(sensor, ctx)
    out = {p: sensor.GetOutputPort(p).Eval(ctx) for p in (
        "gaze_object", "gaze_object_index", "goa", "goas", "hit_point", "gaze_valid")}
    assert out["gaze_object"].tolist() == [1.0, 0.0, 0.0]
    assert out["gaze_object_index"].tolist() == [0.0]
    np.testing.assert_allclose(out["goa"], [0.0, math.atan2(0.3, 1.0), np.pi / 2], atol=1e-7)
    assert out["goas"].tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(out["hit_point"], [0.95, 0.0, TABLE_Z + 0.05], atol=1e-12)
    # The ball moves toward the line of sight: its GOA falls, the box's stays.
    poses["ball"] = RigidTransform([1.0, 0.2, TABLE_Z])
    sensor.GetInputPort("body_poses").FixValue(ctx, body_poses_value(plant, poses))
    ctx.SetTime(1e-3 + PERIOD)
    update(sensor, ctx)
    goas = sensor.GetOutputPort("goas").Eval(ctx)
    expected = (math.atan2(0.2, 1.0) - math.atan2(0.3, 1.0)) / PERIOD
    np.testing.assert_allclose(goas, [0.0, expected, 0.0], atol=1e-6)
    # An invalid ray: no gaze object, NaN angles.
    sensor.GetInputPort("gaze_ray_valid").FixValue(ctx, [0.0])
    update(sensor, ctx)
    assert sensor.GetOutputPort("gaze_object_index").Eval(ctx)[0] == -1
    assert not sensor.GetOutputPort("gaze_object").Eval(ctx).any()
    assert np.isnan(sensor.GetOutputPort("goa").Eval(ctx)).all()
    assert np.isnan(sensor.GetOutputPort("goas").Eval(ctx)).all()


def test_sensor_needs_a_body_per_object():
    plant = MultibodyPlant(0.0)
    plant.AddRigidBody("box", SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    with pytest.raises(GazeError, match="no body 'ball' to pose; bodies: box, world"):
        GazeObjectSensor(plant, make_targets())


@pytest.mark.parametrize("cone_deg", [0.0, 2.0], ids=["single_ray", "cone"])
def test_systems_stepped_over_a_recording_reproduce_the_batch(tmp_path, cone_deg):
    box_mesh().export(tmp_path / "box.obj")
    ball_mesh().export(tmp_path / "ball.obj")
    objects = [
        ObjectEntry("box", "box.obj", (0, 0, 0.05)),
        ObjectEntry("ball", "ball.obj", (0, 0, 0.05)),
    ]
    recording = synthetic_gaze_recording(
        objects, np.array([[0.0, 0.1], [0.1, -0.2]]), duration_s=2.5, seed=4
    )
    config = GazeConfig(cone_half_angle_deg=cone_deg)
    targets = targets_from_recording(recording, tmp_path)
    batch = compute_gaze_table(recording, config, targets=targets)
    assert 0.8 < batch.valid.mean() < 1.0 and len(set(batch.gaze_object[batch.valid])) == 3
    if cone_deg:  # the tolerance must change some answers, or this case tests nothing new
        single = compute_gaze_table(recording, GazeConfig(), targets=targets)
        assert (single.gaze_object != batch.gaze_object).any()

    plant = make_plant()
    builder = DiagramBuilder()
    no_hands = np.full((len(recording.gaze), 2), -1)
    replay = builder.AddSystem(
        RecordingPlayback(recording, plant, targets.names, no_hands, config.max_pose_gap_s))
    rec = builder.AddSystem(
        GazeRayReconstructor(recording.meta.camera, recording.meta.head_T_camera, config))
    sensor = builder.AddSystem(GazeObjectSensor(plant, targets, config))
    for name in ("gaze_pixel", "gaze_confidence", "gaze_valid", "head_pose"):
        builder.Connect(replay.GetOutputPort(name), rec.GetInputPort(name))
    builder.Connect(rec.GetOutputPort("gaze_ray"), sensor.GetInputPort("gaze_ray"))
    builder.Connect(rec.GetOutputPort("gaze_ray_valid"), sensor.GetInputPort("gaze_ray_valid"))
    builder.Connect(replay.GetOutputPort("body_poses"), sensor.GetInputPort("body_poses"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    sensor_ctx = sensor.GetMyContextFromRoot(simulator.get_mutable_context())
    rec_ctx = rec.GetMyContextFromRoot(simulator.get_mutable_context())
    n = len(batch)
    got = {key: [] for key in ("valid", "index", "goa", "goas", "hit", "ray")}
    for k in range(n):
        # Midway between sample k's sensor update (t_k + 1 ms) and the next sample.
        simulator.AdvanceTo(k * PERIOD + PERIOD / 2)
        got["valid"].append(sensor.GetOutputPort("gaze_valid").Eval(sensor_ctx)[0])
        got["index"].append(sensor.GetOutputPort("gaze_object_index").Eval(sensor_ctx)[0])
        got["goa"].append(sensor.GetOutputPort("goa").Eval(sensor_ctx).copy())
        got["goas"].append(sensor.GetOutputPort("goas").Eval(sensor_ctx).copy())
        got["hit"].append(sensor.GetOutputPort("hit_point").Eval(sensor_ctx).copy())
        got["ray"].append(rec.GetOutputPort("gaze_ray").Eval(rec_ctx).copy())
    np.testing.assert_array_equal(np.array(got["valid"]) > 0.5, batch.valid)
    np.testing.assert_array_equal(np.array(got["index"]).astype(int), batch.gaze_object)
    ray = np.array(got["ray"])
    np.testing.assert_allclose(ray[:, :3], batch.ray_origin_W_m, atol=1e-12)
    np.testing.assert_allclose(ray[:, 3:], batch.ray_dir_W, atol=1e-12)
    np.testing.assert_allclose(np.array(got["hit"]), batch.hit_W_m, atol=1e-9)
    np.testing.assert_allclose(np.array(got["goa"]), batch.goa_rad, atol=1e-12)
    np.testing.assert_allclose(np.array(got["goas"]), batch.goas_rad_s, atol=1e-9)


def test_sensor_reads_a_plants_body_poses_port():
    builder = DiagramBuilder()
    plant = builder.AddSystem(make_plant())
    sensor = builder.AddSystem(GazeObjectSensor(plant, make_targets()))
    builder.Connect(plant.get_body_poses_output_port(), sensor.GetInputPort("body_poses"))
    builder.ExportInput(sensor.GetInputPort("gaze_ray"), "gaze_ray")
    builder.ExportInput(sensor.GetInputPort("gaze_ray_valid"), "gaze_ray_valid")
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    plant_ctx = plant.GetMyMutableContextFromRoot(ctx)
    for name, x in (("box", 2.0), ("ball", 1.0)):
        X_WB = RigidTransform([x, 0.0, TABLE_Z])
        plant.SetFreeBodyPose(plant_ctx, plant.GetBodyByName(name), X_WB)
    diagram.GetInputPort("gaze_ray").FixValue(ctx, [0.0, 0.0, TABLE_Z + 0.05, 1.0, 0.0, 0.0])
    diagram.GetInputPort("gaze_ray_valid").FixValue(ctx, [1.0])
    sensor_ctx = sensor.GetMyMutableContextFromRoot(ctx)
    update(sensor, sensor_ctx)
    # The ball now stands in front of the box.
    assert sensor.GetOutputPort("gaze_object_index").Eval(sensor_ctx)[0] == 1
