"""Benchmark figures of the gaze area.

Workload: the powdered-drink activity's catalogue objects laid out as in its shipped scenario
(the lid seated on the pitcher), the table as a bounded plane, and a 60 s synthetic recording
(:mod:`gaze_autonomy.gaze.synthetic`: 60 Hz gaze, 100 Hz poses, one object moving).

- ``gaze_step_us_p50`` / ``gaze_step_us_p99``: one 60 Hz online step as the Drake systems do
  it — pixel → world ray, ray cast against the objects and the table, GOA, GOAS update — on
  poses already at hand (the plant's), per sample of the recording; microseconds, over all
  samples of ``STEP_BLOCKS`` passes through the recording (after one warm-up pass).
- ``gaze_step_us_p50_best_block``: the smallest of the passes' medians: on a shared machine
  the other processes inflate whole stretches of time, and the quietest pass shows what the
  code costs (the pooled p50 shows what it cost this time).
- ``gaze_batch_s``: :func:`compute_gaze_table` over the whole 60 s recording (targets built
  beforehand, as for a corpus), seconds; median of 3 runs (1 when quick).
"""

import time

import numpy as np

from gaze_autonomy.gaze.angles import gaze_object_angles, goas_history_init, goas_update
from gaze_autonomy.gaze.gaze_table import (
    GazeConfig,
    body_poses_at,
    compute_gaze_table,
    recording_object_poses,
)
from gaze_autonomy.gaze.raycast import cast_gaze
from gaze_autonomy.gaze.rays import world_gaze_rays
from gaze_autonomy.gaze.synthetic import synthetic_gaze_recording
from gaze_autonomy.gaze.targets import (
    support_plane_from_scenario,
    targets_from_catalogue,
)
from gaze_autonomy.recording.types import ObjectEntry

ACTIVITY = "powdered_drink"
# Passes through the 60 s recording (3600 steps each) timed for the step figures.
STEP_BLOCKS = 8


def bench_workload(duration_s: float):
    """(recording, targets) of the benchmark activity."""
    from gaze_autonomy.scene import catalogue
    from gaze_autonomy.scene.scenario import load_scenario, object_poses

    scenario = load_scenario(ACTIVITY)
    X_WO = object_poses(scenario)  # lids resolved onto their seats
    positions = np.array([X_WO[p.name][:3, 3] for p in scenario.objects])
    # Level placements: the yaw of each object's x axis.
    yaws = np.array([np.arctan2(X_WO[p.name][1, 0], X_WO[p.name][0, 0]) for p in scenario.objects])
    names = [p.name for p in scenario.objects]
    objects = [
        ObjectEntry(n, catalogue.object_mesh_uri(n), tuple(catalogue.center_of_mass_m(n)))
        for n in names
    ]
    recording = synthetic_gaze_recording(
        objects, positions, yaw_rad=yaws, duration_s=duration_s,
        table_height_m=float(scenario.table.xyz[2]), activity=ACTIVITY, seed=0,
    )
    return recording, targets_from_catalogue(names, support_plane_from_scenario(scenario))


def _step_times_us(recording, targets, config: GazeConfig, n_steps: int) -> np.ndarray:
    t_s = recording.gaze.t_s[:n_steps]
    p_WH, R_WH, head_ok = body_poses_at(recording, "head", t_s, config.max_pose_gap_s)
    p_WO, R_WO, objects_ok = recording_object_poses(recording, targets, t_s, config.max_pose_gap_s)
    meta, gaze = recording.meta, recording.gaze
    history = goas_history_init(len(targets.column_names), config.goas_window)
    times = np.empty(len(t_s))
    pose_ok = head_ok & objects_ok
    for i in range(len(t_s)):
        one = slice(i, i + 1)
        start = time.perf_counter_ns()
        origin, direction, valid = world_gaze_rays(
            gaze.uv_px[one], gaze.confidence[one], meta.camera, meta.head_T_camera,
            p_WH[one], R_WH[one], config.min_confidence, valid_in=pose_ok[one],
        )
        goa = np.full(len(targets.column_names), np.nan)
        if valid[0]:
            cast_gaze(targets, origin, direction, p_WO[one], R_WO[one], config.cone_rad)
            goa = gaze_object_angles(targets, origin, direction, p_WO[one], R_WO[one])[0]
        history = goas_update(*history[:3], t_s[i], goa, bool(valid[0]), config.goas_max_gap_s)
        times[i] = (time.perf_counter_ns() - start) / 1000.0
    return times


def run(figures: dict, quick: bool = False) -> None:
    """Adds the step figures (with ``gaze_step_us_p50_best_block``) and ``gaze_batch_s``."""
    config = GazeConfig()
    recording, targets = bench_workload(duration_s=60.0)
    n_steps = 600 if quick else len(recording.gaze)
    _step_times_us(recording, targets, config, n_steps)  # warm-up: caches, branch predictors
    blocks = [
        _step_times_us(recording, targets, config, n_steps)
        for _ in range(1 if quick else STEP_BLOCKS)
    ]
    steps = np.concatenate(blocks)
    figures["gaze_step_us_p50"] = round(float(np.percentile(steps, 50)), 1)
    figures["gaze_step_us_p99"] = round(float(np.percentile(steps, 99)), 1)
    figures["gaze_step_us_p50_best_block"] = round(float(min(map(np.median, blocks))), 1)
    runs = []
    for _ in range(1 if quick else 3):
        start = time.perf_counter()
        compute_gaze_table(recording, config, targets=targets)
        runs.append(time.perf_counter() - start)
    figures["gaze_batch_s"] = round(float(np.median(runs)), 4)
