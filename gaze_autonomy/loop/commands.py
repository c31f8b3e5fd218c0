"""Subcommands of the loop: ``simulate`` (one closed-loop run) and ``diagram`` (every
assembled diagram as Graphviz). Thin: each calls a library function a test also calls;
Meshcat is started here, never in library code.
"""

import argparse
import dataclasses
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

from gaze_autonomy.io_atomic import (
    check_output_dir,
    check_output_file,
    write_bytes_atomic,
    write_text_atomic,
)
from gaze_autonomy.scene.commands import positive_seconds

# The activity of the committed diagrams/ (the loop's structure does not depend on it).
DIAGRAM_ACTIVITY = "powdered_drink"


def simulate(activity, trigger="recogniser", seed=0, max_time_s=None, model_dir=None,
             threshold=None, meshcat=None, progress=None, executor_config=None,
             confirm=False):
    """One closed-loop run (``loop.run.run_loop``) with the executor config at
    ``executor_config`` (default: the shipped one), its threshold optionally changed and,
    ``confirm``, every armed pair waiting for the operator's confirm (``confirm_required``,
    as the batteries' ``executor_confirm.yaml``); returns its LoopOutcome."""
    from gaze_autonomy.autonomy.config import load_executor_config, validate_executor_config
    from gaze_autonomy.loop.run import run_loop

    config = (load_executor_config() if executor_config is None
              else load_executor_config(Path(executor_config)))
    if threshold is not None:
        config = dataclasses.replace(config, threshold=float(threshold))
        validate_executor_config(config, "--threshold")
    if confirm:
        config = dataclasses.replace(config, confirm_required=True)
    return run_loop(activity, trigger, seed, model_dir=model_dir, meshcat=meshcat,
                    max_time_s=max_time_s, progress=progress, executor_config=config)


def summary_lines(outcome) -> list[str]:
    """The one-screen summary ``simulate`` prints."""
    run = outcome.run
    triggers = [e for e in run.events if e.kind == "trigger"]
    correct = [e for e in triggers if e.correct]
    latencies = sorted(e.latency_ms for e in correct if e.latency_ms is not None)
    median = latencies[len(latencies) // 2] if latencies else math.nan
    lines = [
        f"{run.scenario} (trigger {run.trigger}, operator seed {run.seed}): "
        f"{'COMPLETED' if run.completed else 'not completed'}; {run.primitives_done} of "
        f"{run.n_primitives} primitives done with their post-condition, in order",
        f"time {run.time_s:.1f} s simulated, {outcome.sim_time_s:.1f} s run in "
        f"{run.wall_time_s:.0f} s wall ({outcome.realtime_factor:.2f}x real time)",
        f"triggers {len(triggers)} ({len(correct)} the intended pair, {run.wrong_triggers} "
        f"wrong, {run.false_triggers_idle} while idle); median latency from intent onset "
        f"{median:.0f} ms; vetoes {run.count('veto')}; retargets {run.count('retarget')}; "
        f"IK failures {run.count('ik_failure')}; safety violations "
        f"{run.count('safety_violation')}; drops {run.count('drop')}",
    ]
    for e in run.events:
        if e.kind == "primitive":
            met = "met" if e.post_condition_met else "NOT met"
            done = e.outcome == "done"
            lines.append(f"  {e.t_s:7.2f} s  {e.verb} {e.target} {e.detail if done else ''}"
                         f"  {e.outcome} ({met})" + ("" if done else f": {e.detail}"))
    return lines


def _cmd_simulate(args) -> int:
    from gaze_autonomy.viz.meshcat_session import open_meshcat, write_recording
    from gaze_autonomy.viz.overlays import add_caption_to_html, caption_timeline

    if args.out:
        check_output_file(Path(args.out), "--out")
    if args.record:
        check_output_file(Path(args.record), "--record")
    meshcat = open_meshcat(args.meshcat, bool(args.record))
    start = time.perf_counter()

    def progress(t_s, log):
        status = log.status[-1][1] if log.status else "idle"
        print(f"\r  t = {t_s:6.1f} s  wall {time.perf_counter() - start:6.0f} s  {status[:60]:60s}",
              end="", file=sys.stderr, flush=True)

    outcome = simulate(args.scenario, args.trigger, args.seed, args.max_time, args.model,
                       args.threshold, meshcat, progress, args.executor_config, args.confirm)
    print("", file=sys.stderr)
    print("\n".join(summary_lines(outcome)))
    if args.out:
        write_text_atomic(Path(args.out), json.dumps(outcome.run.to_json(), indent=1) + "\n",
                          "--out")
        print(f"run record: {args.out}")
    if args.record:
        intents = [(e.t_s, f"{e.verb} {e.target}") for e in outcome.run.events
                   if e.kind == "intent_onset"]
        captions = caption_timeline(outcome.status, intents)
        write_recording(meshcat, args.record, lambda page: add_caption_to_html(page, captions))
        print(f"recording: {args.record}")
    return 0


def diagram_builders(activity=DIAGRAM_ACTIVITY) -> dict:
    """name -> a function returning the built Diagram, for every diagram the package
    assembles, for ``activity`` (its scenario for the station and the executor)."""
    from gaze_autonomy.autonomy.execute import build_execute_diagram
    from gaze_autonomy.human.activity import load_activity, scenario_file
    from gaze_autonomy.loop.diagram import build_loop_diagram
    from gaze_autonomy.scene.scenario import load_scenario
    from gaze_autonomy.scene.station import build_station

    act = load_activity(activity)  # refused here, before anything is built or written

    def scenario():
        return load_scenario(scenario_file(act))

    return {
        "station": lambda: build_station(scenario())[0],
        "execute": lambda: build_execute_diagram(scenario())[0],
        "loop_recogniser": lambda: build_loop_diagram(act, "recogniser").diagram,
        "loop_intent": lambda: build_loop_diagram(act, "intent").diagram,
    }


def export_diagrams(out_dir: Path, activity=DIAGRAM_ACTIVITY) -> list[Path]:
    """Writes each diagram of ``activity`` as ``NAME.dot`` (and ``NAME.svg`` when Graphviz's
    ``dot`` is installed) into ``out_dir``; returns the files written. The .dot text is
    ``scene.commands.stable_graphviz`` of the diagram (one level deep), so it changes only
    when the diagram does."""
    from gaze_autonomy.scene.commands import stable_graphviz

    builders = diagram_builders(activity)
    out_dir = check_output_dir(Path(out_dir), "--out")
    written = []
    dot_exe = shutil.which("dot")
    for name in builders:
        dot_text = stable_graphviz(builders[name]().GetGraphvizString(max_depth=1))
        path = out_dir / f"{name}.dot"
        write_text_atomic(path, dot_text)
        written.append(path)
        if dot_exe:
            svg = subprocess.run([dot_exe, "-Tsvg"], input=dot_text.encode(),
                                 capture_output=True, check=True).stdout
            write_bytes_atomic(out_dir / f"{name}.svg", svg)
            written.append(out_dir / f"{name}.svg")
    return written


def _cmd_diagram(args) -> int:
    for path in export_diagrams(Path(args.out), args.scenario):
        print(path)
    if not shutil.which("dot"):
        print("graphviz 'dot' not found: wrote .dot only", file=sys.stderr)
    return 0


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (0.0 < value <= 1.0):
        raise argparse.ArgumentTypeError(f"'{text}' is not a probability in (0, 1]")
    return value


def register(subparsers) -> None:
    """Adds ``simulate`` and ``diagram`` to the ``gaze-autonomy`` parser."""
    from gaze_autonomy.loop.records import TRIGGERS

    p = subparsers.add_parser(
        "simulate", help="one closed-loop run: the simulated person's gaze drives the arm")
    p.add_argument("--scenario", required=True,
                   help="activity: shipped name or activity YAML path (it names its scenario)")
    p.add_argument("--seed", type=int, default=0, help="operator seed family (0)")
    p.add_argument("--trigger", choices=TRIGGERS, default="recogniser",
                   help="what drives the executor (recogniser)")
    p.add_argument("--model", metavar="RUN",
                   help="recogniser run folder (default: models/recogniser_loop, trained "
                        "with the dominant hand alone)")
    p.add_argument("--threshold", type=_probability,
                   help="the executor's trigger threshold (executor.yaml's)")
    p.add_argument("--executor-config", metavar="FILE.yaml",
                   help="the executor's config (default: the shipped "
                        "gaze_autonomy/autonomy/config/executor.yaml)")
    p.add_argument("--confirm", action="store_true",
                   help="an armed pair waits for the operator's confirm before the arm moves "
                        "(confirm_required; the batteries' executor_confirm.yaml)")
    p.add_argument("--max-time", type=positive_seconds, default=None,
                   help="simulated seconds before giving up (600)")
    p.add_argument("--meshcat", action="store_true", help="show it live in Drake's Meshcat")
    p.add_argument("--record", metavar="FILE.html", help="write a standalone HTML replay")
    p.add_argument("--out", metavar="F.json", help="write the run record (loop.records.LoopRun)")
    p.set_defaults(func=_cmd_simulate)

    p = subparsers.add_parser(
        "diagram", help="export every assembled diagram (station, execute, closed loop) as "
                        "Graphviz .dot/.svg")
    p.add_argument("--out", default="diagrams", help="output folder (diagrams/)")
    p.add_argument("--scenario", default=DIAGRAM_ACTIVITY,
                   help=f"activity to build them for ({DIAGRAM_ACTIVITY}, as committed)")
    p.set_defaults(func=_cmd_diagram)
