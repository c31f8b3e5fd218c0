"""``gaze-autonomy bench`` figures of the closed loop (meshcat off).

``loop_realtime_factor``: simulated seconds per wall second of the whole loop (station,
operator, gaze systems, features, recogniser, executor, safety monitor) over the first 12 s
of the powdered drink. Since the loop's recogniser output is calibrated (2026-12-17) its first
reach fires in the stretch, so the executor's planning of it is included, as in
``loop_intent_realtime_factor``: the same stretch with the intent trigger (no features or
network; the first reach planned and executed). Before, nothing triggered in the
recogniser's stretch and it timed sensing and simulation alone. Both after the diagram is
built; the build is ``loop_build_s``.
"""

import time

ACTIVITY = "powdered_drink"
STRETCH_S = 12.0
QUICK_STRETCH_S = 3.0


def _timed_run(trigger: str, duration_s: float):
    from gaze_autonomy.loop.diagram import build_loop_diagram
    from gaze_autonomy.scene.station import make_simulator

    start = time.perf_counter()
    parts = build_loop_diagram(ACTIVITY, trigger, seed=0)
    simulator = make_simulator(parts.diagram, parts.handles)
    simulator.Initialize()
    built = time.perf_counter()
    simulator.AdvanceTo(duration_s)
    return built - start, duration_s / (time.perf_counter() - built)


def run(figures: dict, quick: bool = False) -> None:
    """Adds ``loop_realtime_factor``, ``loop_intent_realtime_factor``, ``loop_build_s``."""
    duration = QUICK_STRETCH_S if quick else STRETCH_S
    build_s, rtf = _timed_run("recogniser", duration)
    figures["loop_build_s"] = round(build_s, 2)
    figures["loop_realtime_factor"] = round(rtf, 3)
    figures["loop_intent_realtime_factor"] = round(_timed_run("intent", duration)[1], 3)
