"""Subcommands of the evaluation area: ``stats`` (corpus statistics beside real recordings)."""

import json
from pathlib import Path

DEFAULT_SHARED_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def run_stats(corpus_dir: Path, out: Path, shared_dir: Path | None, progress: bool = True):
    """Computes the statistics, writes ``out`` (JSON) and the histogram PNG beside it.

    Returns (stats, table text, figure path).
    """
    from gaze_autonomy.errors import UsageError
    from gaze_autonomy.evaluation.corpus_stats import (
        format_stats_table,
        statistics,
        without_histograms,
        write_histograms,
    )
    from gaze_autonomy.io_atomic import check_output_file, write_text_atomic

    out = Path(out)
    if out.suffix.lower() == ".png":
        raise UsageError(f"--out {out}: the histograms go to {out.name}; give a .json name")
    check_output_file(out, "--out")
    check_output_file(out.with_suffix(".png"), "--out (its .png beside it)")
    stats = statistics(Path(corpus_dir), shared_dir, progress=progress)
    # The figure first: if it fails, no JSON claims a finished run.
    figure = write_histograms(stats, out.with_suffix(".png"))
    write_text_atomic(out, json.dumps(without_histograms(stats), indent=2) + "\n", "--out")
    return stats, format_stats_table(stats), figure


def _cmd_stats(args) -> int:
    shared = None if args.no_real else Path(args.real)
    _, table, figure = run_stats(Path(args.dir), Path(args.out), shared)
    print(table)
    print(f"\nwrote {args.out} and {figure}")
    return 0


def register(subparsers) -> None:
    """Adds this area's subcommands to the ``gaze-autonomy`` parser."""
    p = subparsers.add_parser(
        "stats",
        help="eye-movement and label statistics of a corpus beside real recordings",
        description="Fixations, saccades, blinks, gaze lead and class proportions of the "
        "recording@1 folders under DIR, beside the real recordings, the paper's Activity 1 "
        "and the literature. Writes JSON and a histogram PNG beside it.",
    )
    p.add_argument("dir", metavar="DIR", help="a corpus folder (or one recording folder)")
    p.add_argument("--out", default="stats.json", help="JSON file to write (default stats.json)")
    p.add_argument("--real", default=str(DEFAULT_SHARED_DIR),
                   help="folder of real recordings (default: ../shared/data of the checkout)")
    p.add_argument("--no-real", action="store_true", help="leave the real recordings out")
    p.set_defaults(func=_cmd_stats)
