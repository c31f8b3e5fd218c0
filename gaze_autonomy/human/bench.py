"""Benchmark figures of the simulated person: ``generate_corpus_s``, ``operator_step_us_p50``
and ``operator_step_us_p99``.

``generate_corpus_s`` is the wall time of ``gaze-autonomy generate`` with its defaults
(10 subjects × 3 activities × 4 trials = 120 recording@1 folders with their truth files),
written to a temporary folder. ``--quick`` generates one trial per activity instead and says
so in ``generate_corpus_trials``.

``operator_step_us_p50/_p99``: the SimulatedOperator's own 60 Hz update (its event handler
on its diagram context, with a corpus trial's hands moving the objects), over 20 s of the
powdered drink (``--quick``: 5 s); the simulation between samples is not timed.
"""

import tempfile
import time
from pathlib import Path


def run(figures: dict, quick: bool = False) -> None:
    """Adds ``generate_corpus_s`` (and ``generate_corpus_trials``) and the operator step
    times to ``figures``."""
    _operator_step(figures, 5.0 if quick else 20.0)
    from gaze_autonomy.human.generator import generate_corpus

    subjects, trials = (1, 1) if quick else (10, 4)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        paths = generate_corpus(
            Path(tmp) / "corpus", subjects=subjects, trials=trials, progress=False
        )
        figures["generate_corpus_s"] = time.perf_counter() - start
    figures["generate_corpus_trials"] = len(paths)


def _operator_step(figures: dict, duration_s: float) -> None:
    import numpy as np
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    from gaze_autonomy.human.generator import plan_trial
    from gaze_autonomy.human.operator import SimulatedOperator
    from gaze_autonomy.human.operator_world import PlannedHandsWorld
    from gaze_autonomy.scene.scenario import load_scenario
    from gaze_autonomy.scene.station import build_station

    plan = plan_trial("powdered_drink", 0, 1, 0)
    _, handles = build_station(load_scenario("powdered_drink"))
    builder = DiagramBuilder()
    world = builder.AddSystem(
        PlannedHandsWorld(handles.plant, handles.gripper_grasp_frame, handles.object_names, plan)
    )
    op = builder.AddSystem(SimulatedOperator.for_station(handles, plan.activity))
    builder.Connect(world.GetOutputPort("body_poses"), op.GetInputPort("body_poses"))
    builder.Connect(world.GetOutputPort("grasp_state"), op.GetInputPort("grasp_state"))
    simulator = Simulator(builder.Build())
    ctx = op.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    times = []
    for k in range(1, int(duration_s * 60)):
        simulator.AdvanceTo(k / 60.0)
        scratch = simulator.get_context().Clone()
        state = op.GetMyMutableContextFromRoot(scratch).get_mutable_state()
        op.GetInputPort("body_poses").Eval(ctx)  # the world's poses: not the operator's time
        op.GetInputPort("grasp_state").Eval(ctx)
        start = time.perf_counter()
        op.handle_update(ctx, state)
        times.append(time.perf_counter() - start)
    figures["operator_step_us_p50"] = float(np.percentile(times, 50) * 1e6)
    figures["operator_step_us_p99"] = float(np.percentile(times, 99) * 1e6)
