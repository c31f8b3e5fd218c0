"""Subcommands of the scene area: ``view`` and ``models``.

Each is a thin layer over a library function (``station.simulate_scripted``,
``object_models.write_object_models``). ``export_station_diagram`` and ``stable_graphviz``
serve ``gaze-autonomy diagram`` (in ``loop/commands.py``, which exports every diagram).
Meshcat is started here, in the CLI layer, never in library code.
"""

import argparse
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

from gaze_autonomy.io_atomic import (
    check_output_dir,
    check_output_file,
    write_bytes_atomic,
    write_text_atomic,
)

# Drake names a system's Graphviz nodes and clusters after its process-wide system id
# ("digraph _350", "cluster350diagram", "s350in", "s2:y0"): the ids move whenever anything
# else creates a System first.
_SYSTEM_ID = re.compile(
    r"(?<![\w])(_|clusters?|s)(\d+)(?=diagram\b|subsystems\b|in\b|out\b|[\s:;\[{]|$)", re.M
)


def stable_graphviz(dot_text: str) -> str:
    """The Graphviz text with its systems numbered in the order drawn and each run of edge
    lines sorted.

    Drake numbers systems by creation across the process and lists a diagram's connections
    in hash order, both of which vary between runs; renumbered and sorted, the exported
    files change only when the diagram does.
    """
    # The diagram's own id, then its subsystems' in the order their nodes are drawn.
    drawn = re.findall(r"^(?:digraph _|s)(\d+) [{\[]", dot_text, flags=re.M)
    number = {old: str(k) for k, old in enumerate(dict.fromkeys(drawn))}
    dot_text = _SYSTEM_ID.sub(lambda m: m[1] + number.get(m[2], m[2]), dot_text)
    lines, out, run = dot_text.splitlines(), [], []
    for line in lines + [""]:
        if " -> " in line:
            run.append(line)
            continue
        out.extend(sorted(run))
        run = []
        out.append(line)
    return "\n".join(out[:-1]) + ("\n" if dot_text.endswith("\n") else "")


def export_station_diagram(scenario_name: str, out_dir: Path) -> list[Path]:
    """Writes the station diagram as Graphviz ``station.dot`` (and ``station.svg`` if ``dot``
    is installed) into ``out_dir``; returns the files written."""
    from gaze_autonomy.scene.scenario import load_scenario
    from gaze_autonomy.scene.station import build_station

    out_dir = check_output_dir(Path(out_dir), "--out")
    diagram, _ = build_station(load_scenario(scenario_name))
    dot_text = stable_graphviz(diagram.GetGraphvizString(max_depth=1))
    dot_path = out_dir / "station.dot"
    write_text_atomic(dot_path, dot_text)
    written = [dot_path]
    dot_exe = shutil.which("dot")
    if dot_exe:
        svg = subprocess.run(
            [dot_exe, "-Tsvg"], input=dot_text.encode(), capture_output=True, check=True
        ).stdout
        write_bytes_atomic(out_dir / "station.svg", svg)
        written.append(out_dir / "station.svg")
    return written


def _cmd_view(args) -> int:

    from gaze_autonomy.scene.scenario import load_scenario
    from gaze_autonomy.scene.station import simulate_scripted
    from gaze_autonomy.viz.meshcat_session import open_meshcat, write_recording

    scenario = load_scenario(args.scenario)
    if args.record:
        check_output_file(Path(args.record), "--record")
    meshcat = open_meshcat(args.meshcat, bool(args.record), wait_for_browser=True)
    run = simulate_scripted(
        scenario,
        args.duration,
        meshcat=meshcat,
        show_contacts=args.contacts,
        realtime_rate=1.0 if args.meshcat else 0.0,
        progress=True,
    )
    print(
        f"{run.scenario}: simulated {run.sim_time_s:.1f} s in {run.wall_time_s:.1f} s "
        f"({run.realtime_factor:.1f}x real time); max joint tracking error "
        f"{run.max_joint_error_rad * 1e3:.1f} mrad"
    )
    if args.record:
        write_recording(meshcat, args.record)
        print(f"recording: {args.record}")
    if args.meshcat and sys.stdin.isatty():
        input("meshcat stays up until you press Enter ... ")
    return 0


def _cmd_models(args) -> int:
    from gaze_autonomy.scene.object_models import write_object_models

    write_object_models(check=args.check)
    print("object models are up to date" if args.check else "object models written")
    return 0


def positive_seconds(text: str) -> float:
    """An argparse type: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite duration in seconds > 0")
    return value


def register(subparsers) -> None:
    """Adds this area's subcommands to the ``gaze-autonomy`` parser."""
    p = subparsers.add_parser(
        "view", help="simulate a scenario with the arm swinging about home; meshcat or HTML"
    )
    p.add_argument("--scenario", required=True, help="shipped scenario name or YAML path")
    p.add_argument("--meshcat", action="store_true", help="show it live in Drake's Meshcat")
    p.add_argument("--record", metavar="FILE.html", help="write a standalone HTML replay")
    p.add_argument(
        "--duration", type=positive_seconds, default=10.0, help="simulated seconds > 0 (10)"
    )
    p.add_argument("--contacts", action="store_true", help="also draw contact forces")
    p.set_defaults(func=_cmd_view)

    p = subparsers.add_parser("models", help="regenerate the object meshes and SDFs")
    p.add_argument(
        "--check", action="store_true", help="only check the committed files are up to date"
    )
    p.set_defaults(func=_cmd_models)
