"""The arm's chain in numpy against the plant: grasp-frame poses and speeds."""

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from gaze_autonomy.autonomy import kinematics
from gaze_autonomy.autonomy.world import PlanningWorld
from gaze_autonomy.scene.arm import GEN3_POSITION_LIMITS_RAD
from gaze_autonomy.scene.scenario import load_scenario


@pytest.fixture(scope="module")
def world():
    return PlanningWorld(load_scenario("powdered_drink"))


def _random_states(n, seed):
    rng = np.random.default_rng(seed)
    limits = np.minimum(GEN3_POSITION_LIMITS_RAD, 2.0)
    return rng.uniform(-limits, limits, (n, 7)), rng.uniform(-0.9, 0.9, (n, 7))


def test_grasp_poses_and_speeds_match_the_plant(world):
    scene = world.posed(world.initial_snapshot())
    q, v = _random_states(20, seed=1)
    X_WG = kinematics.grasp_poses(scene.chain, q)
    speeds = kinematics.grasp_speeds_m_s(scene.chain, q, v)
    plant, ctx, W = scene.plant, scene.plant_context, scene.plant.world_frame()
    arm_v = [plant.GetJointByName(f"joint_{i}", scene.arm_instance).velocity_start()
             for i in range(1, 8)]
    for k in range(len(q)):
        np.testing.assert_allclose(X_WG[k], scene.X_WG(q[k]), atol=1e-12)
        J = plant.CalcJacobianTranslationalVelocity(ctx, JacobianWrtVariable.kV,
                                                    scene.gripper_frame, np.zeros(3), W, W)
        assert speeds[k] == pytest.approx(np.linalg.norm(J[:, arm_v] @ v[k]), abs=1e-12)
