"""Do the one-sample float copies pay? The gaze systems timed with each copy swapped for its
batch function: ``python -m gaze_autonomy.gaze.copies_bench [STEPS] [--cpu]``.

The online step computes one sample with float copies of the batch functions' arithmetic
(``rays.world_gaze_ray_floats`` with ``camera.pixel_to_ray_floats``,
``raycast.cast_one_ray_floats``, ``angles.one_ray_angles_floats``,
``angles._window_slope_floats``; the systems call the first three directly, the batch
functions' one-row paths call them too). Here each copy in turn is replaced, for the length
of one timing, by a call of its batch function on the sample doubled (two rows: the batch
path), and :func:`gaze_autonomy.gaze.bench._step_times_us` times the systems' updates. Rounds are
interleaved; the p50 of each variant is printed, best and median of the rounds. ``--cpu``
times thread CPU instead of wall time (steadier on a shared machine). A measurement tool,
not imported by the package.
"""

import sys
import time

import numpy as np

from gaze_autonomy.gaze import angles, bench, camera, raycast, rays
from gaze_autonomy.gaze.gaze_table import GazeConfig

ROUNDS = 3


def _two(a):
    a = np.asarray(a)
    return np.concatenate([a, a], axis=0)


def _batch_rays(u, v, conf, cam, head_T_camera, p, R, min_confidence, valid_in):
    o, d, ok = rays.world_gaze_rays(
        np.array([[u, v], [u, v]]), np.array([conf, conf]), cam, head_T_camera,
        np.array([p, p]), np.array([R, R]), min_confidence, np.array([valid_in, valid_in]),
    )
    return tuple(o[0].tolist()), tuple(d[0].tolist()), bool(ok[0])


def _batch_cast(targets, o, d, p, R):
    hits = raycast.cast_rays(targets, _two([o]), _two([d]), _two([p]), _two([R]))
    return int(hits.index[0]), float(hits.distance_m[0]), tuple(hits.p_W_m[0].tolist())


def _batch_angles(targets, o, d, p, R):
    return angles.gaze_object_angles(targets, _two([o]), _two([d]), _two([p]), _two([R]))[0]


def _batch_slope(tau, goa, mask):
    return angles._window_slope(np.array([tau]), np.array([goa]), np.array([mask]))[0].tolist()


def _batch_pixel(u, v, cam):
    return tuple(camera.pixels_to_rays(np.array([[u, v], [u, v]]), cam)[0].tolist())


# name -> (module, attribute, its batch stand-in)
COPIES = {
    "rays": (rays, "world_gaze_ray_floats", _batch_rays),
    "pixel": (rays, "pixel_to_ray_floats", _batch_pixel),
    "cast": (raycast, "cast_one_ray_floats", _batch_cast),
    "angles": (angles, "one_ray_angles_floats", _batch_angles),
    "slope": (angles, "_window_slope_floats", _batch_slope),
}
VARIANTS = {
    "all copies": [],
    "batch rays": ["rays"],
    "batch pixel (in the rays copy)": ["pixel"],
    "batch cast": ["cast"],
    "batch angles": ["angles"],
    "batch slope": ["slope"],
    "batch angles + slope": ["angles", "slope"],
    "no copies": ["rays", "cast", "angles", "slope"],
}


def measure(steps: int = 1200, cpu: bool = False) -> dict[str, list[float]]:
    """p50 (µs) of the systems' step per variant, one value per round."""
    originals = {k: getattr(m, a) for k, (m, a, _) in COPIES.items()}
    clock = bench.time
    if cpu:
        bench.time = type("ThreadClock", (), {"perf_counter_ns": staticmethod(time.thread_time_ns)})
    config = GazeConfig()
    recording, targets = bench.bench_workload(60.0)
    p50 = {k: [] for k in VARIANTS}
    try:
        bench._step_times_us(recording, targets, config, steps)  # warm-up
        for _ in range(ROUNDS):
            for name, swapped in VARIANTS.items():
                for k, (module, attribute, stand_in) in COPIES.items():
                    setattr(module, attribute, stand_in if k in swapped else originals[k])
                times = bench._step_times_us(recording, targets, config, steps)
                p50[name].append(float(np.percentile(times, 50)))
    finally:
        for k, (module, attribute, _) in COPIES.items():
            setattr(module, attribute, originals[k])
        bench.time = clock
    return p50


def main(argv: list[str]) -> None:
    steps = int(next((a for a in argv if a.isdigit()), 1200))
    for name, values in measure(steps, cpu="--cpu" in argv).items():
        print(f"{name:32} p50 best {min(values):7.1f} µs  median {np.median(values):7.1f} µs")


if __name__ == "__main__":
    main(sys.argv[1:])
