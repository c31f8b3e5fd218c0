"""Subcommands of the autonomy area: ``execute``.

``gaze-autonomy execute --scenario NAME`` runs the activity of the scenario from its script
(the dominant hand's verb-target sequence, no recogniser) through the PrimitiveExecutor in the
station, prints a per-primitive table and exits 3 (not 1, a bug) when any post-condition is
not met.
Meshcat is started here, in the CLI layer, never in library code.
"""

import json
import math
import sys
from pathlib import Path

from gaze_autonomy.io_atomic import write_text_atomic

RECORDING_FPS = 30.0


def scenario_intent(scenario_name: str):
    """(scenario, intent steps): the scenario and its activity's dominant-hand primitives."""
    from gaze_autonomy.activity_objects import activity_names
    from gaze_autonomy.autonomy.execute import activity_steps
    from gaze_autonomy.human.activity import load_activity
    from gaze_autonomy.scene.scenario import load_scenario

    scenario = load_scenario(scenario_name)
    activity_name = scenario.activity or scenario.name
    if activity_name not in activity_names():
        from gaze_autonomy.errors import ConfigError, allowed

        raise ConfigError(f"scenario '{scenario_name}' names activity '{activity_name}', which "
                          f"has no script; activities: {allowed(activity_names())}")
    activity = load_activity(activity_name)
    return scenario, activity_steps(activity.primitives("dominant"))


def format_table(run) -> str:
    """The per-primitive table of an ExecuteRun."""
    header = (f"{'#':>2}  {'primitive':<34} {'outcome':<8} {'post':<5} {'plan s':>6} "
              f"{'exec s':>6} {'IK':>4} {'clear mm':>8} {'plan ms':>7}")
    lines = [header, "-" * len(header)]
    for k, r in enumerate(run.records):
        clearance = "" if math.isnan(r.min_clearance_m) else f"{r.min_clearance_m * 1e3:.1f}"
        lines.append(
            f"{k:>2}  {r.label:<34} {r.outcome:<8} {('yes' if r.post_condition_met else 'NO'):<5}"
            f" {r.planned_s:>6.2f} {r.executed_s:>6.2f} {r.ik_attempts:>4} {clearance:>8} "
            f"{r.plan_ms:>7.0f}")
        if not r.post_condition_met:
            lines.append(f"    {r.detail}")
    violations = {k: n for k, n in run.safety_violations.items() if n}
    lines.append(f"{len(run.records)} of {run.steps} primitives run; success: {run.success}; "
                 f"simulated {run.sim_time_s:.1f} s in {run.wall_time_s:.1f} s; "
                 f"safety violations: {violations or 'none'}")
    for event in run.safety_events:
        lines.append(f"    safety: {event}")
    return "\n".join(lines)


# Exit status of a run that finished but did not do the activity: 1 means a bug, 2 bad input.
POST_CONDITION_NOT_MET = 3


def _cmd_execute(args) -> int:
    from gaze_autonomy.autonomy.execute import run_intent
    from gaze_autonomy.io_atomic import check_output_file

    # Outputs are checked before the run, which takes minutes, not after it.
    for option, path in (("--out", args.out), ("--record", args.record)):
        if path:
            check_output_file(Path(path), option)
    scenario, steps = scenario_intent(args.scenario)
    meshcat = None
    if args.meshcat or args.record:
        from pydrake.geometry import Meshcat, MeshcatParams

        from gaze_autonomy.viz.camera import set_workspace_camera

        meshcat = Meshcat(MeshcatParams(host="localhost"))
        set_workspace_camera(meshcat)
        if args.meshcat:
            print(f"meshcat: {meshcat.web_url()}", file=sys.stderr)
        if args.record:
            meshcat.StartRecording(frames_per_second=RECORDING_FPS,
                                   set_visualizations_while_recording=args.meshcat)

    def progress(k, step, record):
        status = "no result" if record is None else (
            f"{record.outcome}, post-condition {'met' if record.post_condition_met else 'NOT met'}")
        print(f"[{k + 1}/{len(steps)}] {step.verb} {step.target} {step.subverb}: {status}",
              file=sys.stderr, flush=True)

    run = run_intent(scenario, steps, meshcat=meshcat, progress=progress)
    print(format_table(run))
    if args.record:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        write_text_atomic(Path(args.record), meshcat.StaticHtml())
        print(f"recording: {args.record}")
    if args.out:
        write_text_atomic(Path(args.out), json.dumps(run.to_json(), indent=2) + "\n")
    return 0 if run.success else POST_CONDITION_NOT_MET


def register(subparsers) -> None:
    """Adds this area's subcommands to the ``gaze-autonomy`` parser."""
    p = subparsers.add_parser(
        "execute", help="the arm does a scenario's activity from its script (no recogniser)")
    p.add_argument("--scenario", required=True, help="scenario name or YAML path")
    p.add_argument("--meshcat", action="store_true", help="show it live in Meshcat")
    p.add_argument("--record", help="write a standalone Meshcat HTML replay here")
    p.add_argument("--out", help="write the per-primitive results as JSON here")
    p.set_defaults(func=_cmd_execute)
