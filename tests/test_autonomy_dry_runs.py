"""Every primitive of every scenario's script planned ahead (``execute.dry_run``: each on the
world the plan before it leaves, no simulation): planned, within the joint limits and the
tool-speed bound, and every lid or cap on its container's mouth kept on its line. The
simulated runs check one activity (test_autonomy_execute.py); this checks the plans of all
three."""

import numpy as np
import pytest

from gaze_autonomy.autonomy.commands import scenario_intent
from gaze_autonomy.autonomy.config import load_executor_config
from gaze_autonomy.autonomy.execute import dry_run
from gaze_autonomy.autonomy.primitives import Plan, executor_limits, planned_outcome
from gaze_autonomy.autonomy.trajectory import check_limits
from gaze_autonomy.autonomy.world import PlanningWorld

CONFIG = load_executor_config()
LIMITS = executor_limits(CONFIG)
# The spray bottle's cap has 0.1 mm between its bore and the neck.
ON_LINE_M = 1e-4
ON_LINE_RAD = np.deg2rad(0.05)
SEATED = ("unscrew", "screw", "lift", "insert", "open", "close")


@pytest.fixture(scope="module", params=["powdered_drink", "instant_coffee", "cleaning_sponge"])
def planned(request):
    scenario, steps = scenario_intent(request.param)
    return scenario, steps, dry_run(scenario, steps, CONFIG)


def test_every_primitive_of_the_script_plans_within_the_limits(planned):
    scenario, steps, planned = planned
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


def test_a_lid_on_its_mouth_keeps_to_its_line_and_axis_at_every_instant(planned):
    """Lifted off, lowered on, or twisted on its seat, the held lid's centre stays on the line
    between its path's ends and its axis upright: between IK points too, where a chain of
    ruckig segments had let the twisted cap stray 7 mm and turn the bottle."""
    scenario, _, planned = planned
    world = PlanningWorld(scenario).build_scenes()
    snapshot = world.initial_snapshot()
    checked = 0
    for dry in planned:
        plan = dry.result
        if dry.step.verb == "manipulate" and plan.subverb in SEATED:
            scene = world.scene(plan.held)
            scene.set_snapshot(snapshot)
            _, q, _, _ = plan.stages[0].trajectory.sample(0.005)
            X = np.array([scene.X_WO(plan.held, qk) for qk in q])
            p0, line = X[0, :3, 3], X[-1, :3, 3] - X[0, :3, 3]
            w = X[:, :3, 3] - p0
            if np.linalg.norm(line) > 1e-6:
                u = line / np.linalg.norm(line)
                w = w - np.outer(w @ u, u)
            off = np.linalg.norm(w, axis=1)
            tilt = np.arccos(np.clip(X[:, :3, 2] @ X[0, :3, 2], -1.0, 1.0))
            assert off.max() <= ON_LINE_M, (dry.step, off.max())
            assert tilt.max() <= ON_LINE_RAD, (dry.step, np.rad2deg(tilt.max()))
            checked += 1
        snapshot = planned_outcome(world, snapshot, plan)
    assert checked >= 2
