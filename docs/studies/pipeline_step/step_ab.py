"""The recognition pipeline's 60 Hz step (``Simulator.AdvanceTo`` over one gaze sample) timed
alone, and timed as ``gaze-autonomy bench`` timed it before 2026-12-25: each step followed by
a second evaluation of the recogniser's and the FeatureExtractor's updates and a plain torch
call of the network (the bench's per-system and baseline figures). Runs alternate (alone,
interleaved, interleaved, alone) over the bench's 60 s recording, bundled model.

    python docs/studies/pipeline_step/step_ab.py
"""

import time

import numpy as np
import torch
from pydrake.systems.analysis import Simulator

from gaze_autonomy.activity_objects import activity_objects
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.gaze.bench import ACTIVITY, bench_workload
from gaze_autonomy.recognition.bench import _trained
from gaze_autonomy.recognition.pipeline import build_pipeline

WARM = 60  # the first second's steps with a window are left out, as the bench does


def timed_steps(pipe, trained, n, interleaved):
    """(wall p50, wall p99, CPU p50, CPU p99) µs of the steps that ran the network."""
    simulator = Simulator(pipe.diagram)
    root = simulator.get_mutable_context()
    rec_ctx = pipe.recogniser.GetMyContextFromRoot(root)
    ex_ctx = pipe.extractor.GetMyContextFromRoot(root)
    window_port = pipe.extractor.GetOutputPort("window")
    shape = (1, trained.feature_config.window_steps, trained.feature_config.n_features)
    model = trained.model.eval()
    wall, cpu = [], []
    for k in range(n):
        c0, t0 = time.thread_time_ns(), time.perf_counter_ns()
        simulator.AdvanceTo(k * pipe.period_s + pipe.period_s / 2)
        c1, t1 = time.thread_time_ns(), time.perf_counter_ns()
        window = window_port.Eval(ex_ctx)
        if interleaved:
            pipe.recogniser.EvalUniquePeriodicDiscreteUpdate(rec_ctx)
            pipe.extractor.EvalUniquePeriodicDiscreteUpdate(ex_ctx)
            window = window_port.Eval(ex_ctx)
            if np.isfinite(window).all():
                x = torch.from_numpy(window.astype(np.float32).reshape(shape))
                with torch.inference_mode():
                    torch.softmax(model(x)[0], dim=-1)
        if np.isfinite(window).all():
            wall.append((t1 - t0) / 1e3)
            cpu.append((c1 - c0) / 1e3)
    wall, cpu = np.array(wall[WARM:]), np.array(cpu[WARM:])
    return tuple(float(np.percentile(v, p)) for v in (wall, cpu) for p in (50, 99))


def main():
    recording, _ = bench_workload(duration_s=60.0)
    trained, _ = _trained(FeatureConfig())
    pipe = build_pipeline(recording, None, trained, activity_objects(ACTIVITY))
    n = len(recording.gaze.t_s) - 1
    for interleaved in (False, True, True, False):
        w50, w99, c50, c99 = timed_steps(pipe, trained, n, interleaved)
        print(f"{'interleaved' if interleaved else 'alone':11s}  wall p50 {w50:.0f} p99 {w99:.0f}"
              f"  cpu p50 {c50:.0f} p99 {c99:.0f}", flush=True)


if __name__ == "__main__":
    main()
