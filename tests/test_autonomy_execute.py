"""Whole activities in the simulated station: every post-condition met, no safety violation,
every planned trajectory within the joint limits and the tool-speed bound (slow: minutes)."""

import json

import numpy as np
import pytest

from gaze_autonomy.autonomy.commands import format_table, scenario_intent
from gaze_autonomy.autonomy.config import load_executor_config
from gaze_autonomy.autonomy.execute import run_intent
from gaze_autonomy.autonomy.primitives import executor_limits
from gaze_autonomy.autonomy.trajectory import check_limits
from gaze_autonomy.autonomy.world import PlanningWorld
from gaze_autonomy.scene.scenario import object_poses

pytestmark = pytest.mark.slow
# One whole activity (17 primitives: reach, move, set down, open, scoop, drop, stir, close);
# `gaze-autonomy execute` runs the other two (see autonomy/README.md for their results).
SCENARIOS = ("instant_coffee",)
LIMITS = executor_limits(load_executor_config())


@pytest.fixture(scope="module", params=SCENARIOS)
def run(request):
    scenario, steps = scenario_intent(request.param)
    return scenario, steps, run_intent(scenario, steps)


def test_every_primitive_is_done_with_its_post_condition_met(run):
    scenario, steps, result = run
    print(format_table(result))
    assert len(result.records) == len(steps)
    assert [(r.verb, r.target) for r in result.records] == [(s.verb, s.target) for s in steps]
    for record in result.records:
        assert record.outcome == "done", record
        assert record.post_condition_met, (record.label, record.detail)
    assert not any(result.safety_violations.values()), result.safety_events
    assert result.success


def test_every_trajectory_is_within_the_limits_and_the_tool_speed_bound(run):
    scenario, _, result = run
    world = PlanningWorld(scenario)
    for record in result.records:
        plan = record.plan
        scene = world.scene(plan.held)
        for stage in plan.stages:
            if stage.trajectory is None:
                continue
            assert check_limits(stage.trajectory, LIMITS) == [], (record.label, stage.label)
            _, q, v, _ = stage.trajectory.sample(0.02)
            assert scene.tool_speed_m_s(q, v).max() <= 0.25, (record.label, stage.label)


def test_the_json_report_has_success_violations_and_primitives(run):
    scenario, steps, result = run
    report = json.loads(json.dumps(result.to_json()))
    assert report["success"] is True
    assert set(report["safety_violations"]) >= {"tool_speed", "head_clearance"}
    assert len(report["primitives"]) == len(steps)
    assert all(p["post_condition_met"] for p in report["primitives"])
    assert set(report["final_object_poses_W"]) == {p.name for p in scenario.objects}


def _yaw_deg(X):
    return float(np.rad2deg(np.arctan2(X[1][0], X[0][0])))


def test_unscrewing_the_cap_leaves_the_free_standing_bottle_where_it_stood():
    """The cap twisted on the bottle's neck (0.1 mm between bore and neck) by a path that
    keeps it on its axis: the bottle, standing free on the table, neither turns nor slides.
    Timed through 10° vias the same unscrew turned it 11.3°."""
    scenario, steps = scenario_intent("cleaning_sponge")
    assert [(s.verb, s.subverb) for s in steps[:2]] == [("reach", ""), ("manipulate", "unscrew")]
    result = run_intent(scenario, steps[:2])
    assert [r.outcome for r in result.records] == ["done", "done"]
    assert result.records[1].post_condition_met
    X0 = object_poses(scenario)["spray_bottle"]
    X1 = result.final_object_poses_W["spray_bottle"]
    assert abs(_yaw_deg(X1) - _yaw_deg(X0)) < 0.5
    assert np.linalg.norm(X1[:3, 3] - X0[:3, 3]) < 1e-3
