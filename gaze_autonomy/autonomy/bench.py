"""``gaze-autonomy bench`` figures of the primitive executor.

``executor_plan_ms_p50`` / ``_p99``: the wall time of one trigger's planning (every IK goal
and ruckig segment of the primitive, inside the PrimitiveExecutor's own update in the
running execute diagram), over every primitive of the scenarios' scripts. ``ik_success_rate``:
the share of the IK goals posed while planning them that were solved (candidate goals out of
reach, e.g. a pour direction the arm cannot take, count as posed and unsolved).
``execute_success``: per scenario, whether every primitive met its post-condition.
"""

import numpy as np

SCENARIOS = ("powdered_drink", "instant_coffee", "cleaning_sponge")
QUICK_STEPS = 4


def run(figures: dict, quick: bool = False) -> None:
    """Adds ``executor_plan_ms_p50``, ``executor_plan_ms_p99``, ``ik_success_rate``."""
    from gaze_autonomy.autonomy.commands import scenario_intent
    from gaze_autonomy.autonomy.execute import run_intent

    plan_ms, goals, solved, success = [], 0, 0, {}
    for name in SCENARIOS[:1] if quick else SCENARIOS:
        scenario, steps = scenario_intent(name)
        result = run_intent(scenario, steps[:QUICK_STEPS] if quick else steps)
        success[name] = result.success
        for record in result.records:
            plan_ms.append(record.plan_ms)
            if record.plan is not None:
                goals += record.plan.ik_goals
                solved += record.plan.ik_solved
    figures["executor_plan_ms_p50"] = round(float(np.percentile(plan_ms, 50)), 1)
    figures["executor_plan_ms_p99"] = round(float(np.percentile(plan_ms, 99)), 1)
    figures["ik_success_rate"] = round(solved / max(goals, 1), 3)
    figures["execute_success"] = success
