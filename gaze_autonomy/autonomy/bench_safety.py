"""``gaze-autonomy bench`` figures of the safety monitor: its update's cost in a running station.

``safety_step_us_p50`` / ``_p99``: one SafetyMonitor update (all checks, through Drake's event
dispatch, in the diagram context of a running station) timed after every 10 ms step of the
station tracking the scripted motion at half speed. ``safety_sim_slowdown``: wall time of that
run with the monitor over the same run without it, measured in the same call.
"""

import time

import numpy as np

SCENARIO = "instant_coffee"
SPEED = 0.5  # of the scripted demo motion: the tool stays under 130 mm/s
DURATION_S = 6.0


def _run_s(scenario, duration_s: float, with_monitor: bool, step_times_us: list | None):
    """Wall time of one simulated run; appends the monitor's update times if asked."""
    from gaze_autonomy.autonomy.safety import build_monitored_scripted_station
    from gaze_autonomy.scene.station import make_simulator

    diagram, handles, monitor = build_monitored_scripted_station(
        scenario, duration_s, SPEED, with_monitor=with_monitor)
    extra = None
    if step_times_us is not None:
        # The update writes here, not into the simulated context (which it leaves alone).
        scratch = monitor.CreateDefaultContext().get_mutable_state()

        def extra(root_context):
            context = monitor.GetMyContextFromRoot(root_context)
            start = time.perf_counter_ns()
            monitor.CalcForcedUnrestrictedUpdate(context, scratch)
            step_times_us.append((time.perf_counter_ns() - start) / 1000.0)
    simulator = make_simulator(diagram, handles, extra_monitor=extra)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(duration_s)
    return time.perf_counter() - start


def run(figures: dict, quick: bool = False) -> None:
    """Adds ``safety_step_us_p50``, ``safety_step_us_p99`` and ``safety_sim_slowdown``."""
    from gaze_autonomy.scene.scenario import load_scenario

    scenario = load_scenario(SCENARIO)
    duration = 1.0 if quick else DURATION_S
    steps: list = []
    _run_s(scenario, duration, True, steps)
    figures["safety_step_us_p50"] = round(float(np.percentile(steps, 50)), 1)
    figures["safety_step_us_p99"] = round(float(np.percentile(steps, 99)), 1)
    with_monitor, without = [], []
    for _ in range(1 if quick else 3):
        without.append(_run_s(scenario, duration, False, None))
        with_monitor.append(_run_s(scenario, duration, True, None))
    figures["safety_sim_slowdown"] = round(float(np.median(with_monitor) / np.median(without)), 3)
