"""Every primitive of every scenario's script planned ahead (``execute.dry_run``: each on the
world the plan before it leaves, no simulation): planned, within the joint limits and the
tool-speed bound. The simulated runs check one activity (test_autonomy_execute.py); this
checks the plans of all three."""

import pytest

from gaze_autonomy.autonomy.commands import scenario_intent
from gaze_autonomy.autonomy.config import load_executor_config
from gaze_autonomy.autonomy.execute import dry_run
from gaze_autonomy.autonomy.primitives import Plan, executor_limits
from gaze_autonomy.autonomy.trajectory import check_limits
from gaze_autonomy.autonomy.world import PlanningWorld

CONFIG = load_executor_config()
LIMITS = executor_limits(CONFIG)


@pytest.mark.parametrize("name", ["powdered_drink", "instant_coffee", "cleaning_sponge"])
def test_every_primitive_of_the_script_plans_within_the_limits(name):
    scenario, steps = scenario_intent(name)
    planned = dry_run(scenario, steps, CONFIG)
    assert [d.step for d in planned] == steps
    world = PlanningWorld(scenario)
    for dry in planned:
        assert isinstance(dry.result, Plan), (dry.step, dry.result.reason)
        scene = world.scene(dry.result.held)
        for stage in dry.result.stages:
            if stage.trajectory is None:
                continue
            label = (dry.step, stage.label)
            assert check_limits(stage.trajectory, LIMITS) == [], label
            _, q, v, _ = stage.trajectory.sample(0.02)
            assert scene.tool_speed_m_s(q, v).max() <= CONFIG.max_tool_speed_m_s + 1e-6, label
