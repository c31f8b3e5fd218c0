"""``gaze-autonomy bench`` figures of the safety monitor: its update's cost in a running station.

``safety_step_us_p50`` / ``_p99``: one SafetyMonitor update (all checks, through Drake's event
dispatch, in the diagram context of a running station) timed after every 10 ms step of the
station tracking the scripted motion at half speed, with its inputs already computed
(``safety_step_cold_us_p50``: the first update after a step, which also computes the plant's
kinematics and SceneGraph's poses the next step reuses). ``safety_sim_slowdown``: time of that run
with the monitor over the same run without it (median of three each, in the same call).
Both are CPU times of this process: on the shared machine they tell the code's own cost
apart from time lost waiting for a core.
"""

import time

import numpy as np

SCENARIO = "instant_coffee"
SPEED = 0.5  # of the scripted demo motion: the tool stays under 130 mm/s
DURATION_S = 6.0


def _run_s(scenario, duration_s: float, with_monitor: bool, step_times_us: dict | None):
    """CPU time of one simulated run; appends the monitor's update times if asked.

    ``step_times_us`` gets two lists: ``cold``, the first update after each step (it also
    computes the plant's kinematics and SceneGraph's poses, which the plant's next step then
    reuses), and ``warm``, the same update again (the monitor's own work).
    """
    from gaze_autonomy.autonomy.safety import build_monitored_scripted_station
    from gaze_autonomy.scene.station import make_simulator

    diagram, handles, monitor = build_monitored_scripted_station(
        scenario, duration_s, SPEED, with_monitor=with_monitor)
    extra = None
    if step_times_us is not None:
        # The update writes here, not into the simulated context (which it leaves alone).
        scratch_context = monitor.CreateDefaultContext()
        scratch = scratch_context.get_mutable_state()

        def extra(root_context):
            context = monitor.GetMyContextFromRoot(root_context)
            for key in ("cold", "warm"):
                start = time.thread_time_ns()
                monitor.CalcForcedUnrestrictedUpdate(context, scratch)
                step_times_us.setdefault(key, []).append((time.thread_time_ns() - start) / 1e3)
    simulator = make_simulator(diagram, handles, extra_monitor=extra)
    simulator.Initialize()
    start = time.process_time()
    simulator.AdvanceTo(duration_s)
    return time.process_time() - start


def run(figures: dict, quick: bool = False) -> None:
    """Adds ``safety_step_us_p50/_p99``, ``safety_step_cold_us_p50`` and ``safety_sim_slowdown``."""
    from gaze_autonomy.scene.scenario import load_scenario

    scenario = load_scenario(SCENARIO)
    duration = 1.0 if quick else DURATION_S
    steps: dict = {}
    _run_s(scenario, duration, True, steps)
    figures["safety_step_us_p50"] = round(float(np.percentile(steps["warm"], 50)), 1)
    figures["safety_step_us_p99"] = round(float(np.percentile(steps["warm"], 99)), 1)
    figures["safety_step_cold_us_p50"] = round(float(np.percentile(steps["cold"], 50)), 1)
    with_monitor, without = [], []
    for _ in range(1 if quick else 3):
        without.append(_run_s(scenario, duration, False, None))
        with_monitor.append(_run_s(scenario, duration, True, None))
    figures["safety_sim_slowdown"] = round(float(np.median(with_monitor) / np.median(without)), 3)
