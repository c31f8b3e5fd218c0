"""The ``gaze-autonomy`` command line: one subcommand per user job, each a thin layer.

Each area keeps its subcommands in a ``commands`` module with ``register(subparsers)``, which
adds parsers whose ``func(args) -> int`` calls a library function (one a test also calls).
Heavy imports (pydrake, torch) happen inside those functions, so ``--help`` is fast.

Exit status: 0 done; 2 the input was refused (an unknown option, or a file the package
rejects: one line naming the file, the line and field where there is one, and what is
allowed); 1 a bug (an exception the package did not foresee: one line saying so, naming the
command and the file its traceback was written to; ``--debug`` prints the traceback).
"""

import argparse
import datetime
import importlib
import os
import re
import sys
import tempfile
import traceback
from pathlib import Path

from gaze_autonomy import __version__
from gaze_autonomy.errors import GazeAutonomyError

COMMAND_MODULES = (
    "gaze_autonomy.scene.commands",  # view, models
    "gaze_autonomy.loop.commands",  # simulate, diagram
    "gaze_autonomy.recording.commands",  # import
    "gaze_autonomy.gaze.commands",  # gaze
    "gaze_autonomy.human.commands",  # generate, replay
    "gaze_autonomy.evaluation.commands",  # stats, evaluate
    "gaze_autonomy.autonomy.commands",  # execute
    "gaze_autonomy.recognition.commands",  # train, predict, calibrate
    "gaze_autonomy.loop.battery_commands",  # loop-eval
    "gaze_autonomy.bench",  # bench
)


class _Parser(argparse.ArgumentParser):
    """argparse whose refusals are one line (exit status 2), like the package's own errors."""

    def error(self, message: str):
        kind = re.search(r"invalid (int|float) value", message)
        if kind:
            message += "; must be an integer" if kind[1] == "int" else "; must be a number"
        self.exit(EXIT_REFUSED, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="gaze-autonomy",
        description="Gaze-driven shared autonomy with a Drake-simulated assistive arm.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module_name in COMMAND_MODULES:
        importlib.import_module(module_name).register(subparsers)
    for sub in subparsers.choices.values():
        # Also after the subcommand; SUPPRESS keeps a top-level --debug from being reset.
        sub.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                         help=DEBUG_HELP)
    return parser


DEBUG_HELP = "on an internal error, print the traceback instead of writing it to a file"
EXIT_BUG = 1
EXIT_REFUSED = 2


def crash_dir() -> Path:
    """Where tracebacks of unexpected errors go: $GAZE_AUTONOMY_LOG_DIR or <tmp>/gaze-autonomy."""
    return Path(os.environ.get("GAZE_AUTONOMY_LOG_DIR")
                or Path(tempfile.gettempdir()) / "gaze-autonomy")


def write_crash_report(command: str, argv: list[str], text: str) -> Path:
    """Writes a traceback (with the command line) atomically under :func:`crash_dir`."""
    from gaze_autonomy.io_atomic import write_text_atomic

    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    path = crash_dir() / f"crash-{command}-{stamp}-{os.getpid()}.txt"
    write_text_atomic(path, f"gaze-autonomy {' '.join(argv)}\n\n{text}")
    return path


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, or a refused option (already printed)
        return e.code if isinstance(e.code, int) else EXIT_REFUSED
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_REFUSED
    try:
        return int(args.func(args) or 0)
    except GazeAutonomyError as e:
        print(f"gaze-autonomy {args.command}: error: {e}", file=sys.stderr)
        return EXIT_REFUSED
    except Exception as e:
        if args.debug:
            traceback.print_exc()
        else:
            what = f"{type(e).__name__}: {e}".splitlines()[0]
            try:
                report = write_crash_report(args.command, argv, traceback.format_exc())
                where = f"traceback in {report}"
            except Exception:
                where = "the traceback could not be written: run again with --debug"
            print(
                f"gaze-autonomy {args.command}: internal error (a bug, please report it): "
                f"{what}; {where}",
                file=sys.stderr,
            )
        return EXIT_BUG


if __name__ == "__main__":
    sys.exit(main())
