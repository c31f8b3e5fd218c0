"""The station's arm controller carries the held object's weight (HeldLoadFeedforward): the
feed-forward is exactly the object's share of gravity on the arm, and nothing when empty."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia

from gaze_autonomy.scene import arm as arm_models
from gaze_autonomy.scene.packages import add_to_package_map
from gaze_autonomy.scene.scenario import load_scenario, pose_matrix
from gaze_autonomy.scene.station import build_station


@pytest.fixture(scope="module")
def station():
    scenario = load_scenario("cleaning_sponge")
    diagram, handles = build_station(scenario)
    return scenario, diagram, handles


def arm_with_point_mass(scenario, mass_kg, p_EeC):
    """The bare arm, and a point mass welded at p_EeC in its end-effector frame."""
    plant = MultibodyPlant(time_step=0.0)
    parser = Parser(plant)
    add_to_package_map(parser.package_map())
    (arm,) = parser.AddModels(url=arm_models.GEN3_SDF_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(arm_models.GEN3_BASE_FRAME, arm),
                     RigidTransform(pose_matrix(scenario.arm_base)))
    if mass_kg:
        # A small solid sphere about p_EeC: gravity sees only its mass and centre.
        M = SpatialInertia.SolidSphereWithMass(mass_kg, 0.01).Shift(-np.asarray(p_EeC))
        body = plant.AddRigidBody("load", arm, M)
        plant.WeldFrames(plant.GetFrameByName(arm_models.GEN3_END_EFFECTOR_FRAME, arm),
                         body.body_frame())
    plant.Finalize()
    return plant


def feedforward(diagram, q, held, X_WO, handles):
    system = diagram.GetSubsystemByName("held_load_feedforward")
    context = system.CreateDefaultContext()
    poses = [RigidTransform()] * handles.plant.num_bodies()
    if held >= 0:
        poses[int(handles.object_bodies[held].index())] = X_WO
    system.GetInputPort("arm_state").FixValue(context, np.concatenate([q, np.zeros(7)]))
    system.GetInputPort("grasp_state").FixValue(context, [float(held)])
    system.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(poses))
    return system.GetOutputPort("torque").Eval(context)


def test_the_held_bottle_weighs_on_the_arm_exactly_as_a_mass_at_its_centre(station):
    scenario, diagram, handles = station
    held = handles.object_names.index("spray_bottle")
    body = handles.object_bodies[held]
    q = np.array([0.3, 0.6, 2.9, -1.9, 0.2, -0.9, 1.4])
    bare = arm_with_point_mass(scenario, 0.0, np.zeros(3))
    ctx = bare.CreateDefaultContext()
    bare.SetPositions(ctx, q)
    X_WEe = bare.GetFrameByName(arm_models.GEN3_END_EFFECTOR_FRAME).CalcPoseInWorld(ctx)
    X_WO = X_WEe @ RigidTransform(RollPitchYaw(0.2, -0.4, 1.0), [0.03, -0.02, 0.12])
    p_EeC = X_WEe.inverse() @ X_WO.multiply(body.default_com())
    loaded = arm_with_point_mass(scenario, body.default_mass(), p_EeC)
    ctx_loaded = loaded.CreateDefaultContext()
    loaded.SetPositions(ctx_loaded, q)
    # What the controller must add: minus the extra generalized force of gravity.
    expected = -(loaded.CalcGravityGeneralizedForces(ctx_loaded)
                 - bare.CalcGravityGeneralizedForces(ctx))
    tau = feedforward(diagram, q, held, X_WO, handles)
    assert np.max(np.abs(expected)) > 1.0  # about 1 kg held out: N·m on the shoulder
    np.testing.assert_allclose(tau, expected, atol=1e-9)


def test_nothing_held_adds_nothing(station):
    _, diagram, handles = station
    q = np.asarray(handles.q_home_rad, dtype=float)
    np.testing.assert_array_equal(feedforward(diagram, q, -1, RigidTransform(), handles),
                                  np.zeros(7))
