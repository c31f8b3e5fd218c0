"""Dry runs of the three scenarios' scripts (``autonomy.execute.dry_run``): each primitive
planned on the world the last plan leaves (``primitives.planned_outcome``, no simulation),
every planning scene built first (as the executor does), CPU time per plan.

For comparing planner settings at equal plans: each setting's plans (durations, IK goals,
clearance) are printed beside the first setting's, with the CPU-time median and total.

    python docs/studies/planning_time/dry_runs.py --step-rad 0.015,0.03 [--repeats 2]

Across commits: ``--rows FILE`` writes the first setting's plans (no CPU times) as
tab-separated rows, one per primitive, for ``diff`` against the same file from another checkout.

Settings run interleaved (a, b, b, a, ...) so a loaded machine's drift falls on both.
"""

import argparse

import numpy as np

from gaze_autonomy.autonomy.bench import SCENARIOS  # the bench's three scripts


def dry_run(step_rad: float):
    """[(scenario, primitive, duration_s, ik_goals, clearance_mm, cpu_ms, spot)] for one
    setting (spot: a set-down's (x, y) on the table, else None)."""
    import gaze_autonomy.autonomy.primitives as P
    from gaze_autonomy.autonomy.commands import scenario_intent
    from gaze_autonomy.autonomy.execute import dry_run as plan_ahead

    P.path_check_points.__defaults__ = (step_rad, P.PATH_SAMPLE_S, False)
    rows = []
    for name in SCENARIOS:
        scenario, steps = scenario_intent(name)
        for dry in plan_ahead(scenario, steps):
            step, plan = dry.step, dry.result
            label = f"{step.verb} {step.target} {step.subverb}".strip()
            if not isinstance(plan, P.Plan):
                rows.append((name, label, float("nan"), 0, float("nan"), dry.cpu_ms, None))
                continue
            duration = sum(s.trajectory.duration for s in plan.stages if s.trajectory)
            spot = plan.post.params.get("spot_W")
            rows.append((name, label, round(duration, 3), plan.ik_goals,
                         round(plan.min_clearance_m * 1e3, 3), dry.cpu_ms,
                         None if spot is None else tuple(round(float(v), 4) for v in spot)))
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step-rad", default="0.015,0.03",
                        help="comma list of path check spacings (PATH_CHECK_STEP_RAD)")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--rows", help="write the first setting's plans here (TSV)")
    args = parser.parse_args()
    settings = [float(s) for s in args.step_rad.split(",")]
    order = []
    for r in range(args.repeats):
        order += settings if r % 2 == 0 else settings[::-1]
    runs = {s: [] for s in settings}
    for s in order:
        runs[s].append(dry_run(s))
    reference = runs[settings[0]][0]
    if args.rows:
        from pathlib import Path

        from gaze_autonomy.io_atomic import write_text_atomic

        write_text_atomic(Path(args.rows), "".join(
            "\t".join(str(v) for v in (*row[:5], row[6])) + "\n" for row in reference), "--rows")
    for s in settings:
        rows = runs[s][0]
        same = [a[:5] == b[:5] for a, b in zip(reference, rows, strict=False)]
        ms = np.array([[row[5] for row in run] for run in runs[s]])
        print(f"step {s:.3f} rad: {len(rows)} plans, {sum(same)} the same as step "
              f"{settings[0]:.3f}; CPU p50 " + " / ".join(f"{np.median(m):.1f}" for m in ms)
              + " ms, total " + " / ".join(f"{m.sum() / 1e3:.1f}" for m in ms) + " s")
        for a, b in zip(reference, rows, strict=False):
            if a[:5] != b[:5]:
                print(f"    {b[0]} {b[1]}: {a[2:5]} -> {b[2:5]} (duration s, goals, clear mm)")


if __name__ == "__main__":
    main()
