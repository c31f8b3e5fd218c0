"""The ``gaze-autonomy`` command line: one subcommand per user job, each a thin layer.

Each area keeps its subcommands in a ``commands`` module with ``register(subparsers)``, which
adds parsers whose ``func(args) -> int`` calls a library function (one a test also calls).
Heavy imports (pydrake, torch) happen inside those functions, so ``--help`` is fast.
"""

import argparse
import importlib
import sys

from gaze_autonomy import __version__
from gaze_autonomy.errors import GazeAutonomyError

COMMAND_MODULES = (
    "gaze_autonomy.scene.commands",  # view, models
    "gaze_autonomy.recording.commands",  # import
    "gaze_autonomy.gaze.commands",  # gaze
    "gaze_autonomy.human.commands",  # generate, replay
    "gaze_autonomy.evaluation.commands",  # stats
    "gaze_autonomy.autonomy.commands",  # execute
    "gaze_autonomy.bench",  # bench
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaze-autonomy",
        description="Gaze-driven shared autonomy with a Drake-simulated assistive arm.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except GazeAutonomyError as e:
        print(f"gaze-autonomy {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
