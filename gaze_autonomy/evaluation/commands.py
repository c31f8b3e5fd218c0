"""Subcommands of the evaluation area: ``stats`` (corpus statistics beside real recordings),
``operator-stats`` (the closed-loop operator's eye movements beside the corpus's)."""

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


def run_operator_stats(
    out: Path,
    activities: str = "all",
    operators: int = 3,
    seed: int = 0,
    corpus_dir: Path | None = None,
    corpus_seed: int = 0,
    progress: bool = True,
    duration_s: float | None = None,
):
    """Operator runs (each watching a corpus trial's hands) and their eye movements beside a
    corpus's (``corpus_dir``; default: a fresh one of the same subjects and activities).
    Writes ``out`` (JSON); returns (result dict, table text)."""
    import tempfile

    from gaze_autonomy.errors import ConfigError
    from gaze_autonomy.evaluation.operator_stats import (
        corpus_eye_movements,
        format_comparison,
        operator_beside_corpus,
        operator_eye_movements,
        operator_runs,
    )
    from gaze_autonomy.io_atomic import check_output_file, write_text_atomic

    check_output_file(Path(out), "--out")
    if operators < 1:
        raise ConfigError(f"--operators is {operators}; allowed: 1 or more")
    runs = operator_runs(activities, operators, seed, corpus_seed, progress, duration_s)
    operator = operator_eye_movements(runs)
    if corpus_dir is None:
        from gaze_autonomy.human.generator import generate_corpus

        with tempfile.TemporaryDirectory() as tmp:
            generate_corpus(
                Path(tmp), subjects=min(operators, 10), trials=1, activities=activities,
                seed=corpus_seed, progress=progress,
            )
            corpus = corpus_eye_movements(Path(tmp))
    else:
        corpus = corpus_eye_movements(Path(corpus_dir))
    table = operator_beside_corpus(operator, corpus)
    result = {
        "schema": "gaze-autonomy/operator-stats@1",
        "operator_seed": seed,
        "operators": operators,
        "corpus": str(corpus_dir) if corpus_dir else f"generated, seed {corpus_seed}",
        "compared": table,
        "operator_eye_movements": operator,
        "corpus_eye_movements": corpus,
    }
    write_text_atomic(Path(out), json.dumps(result, indent=2, default=float) + "\n")
    return result, format_comparison(table)


def _cmd_operator_stats(args) -> int:
    corpus = Path(args.corpus) if args.corpus else None
    _, table = run_operator_stats(
        Path(args.out), args.activities, args.operators, args.seed, corpus, args.corpus_seed,
        duration_s=args.duration,
    )
    print(table)
    print(f"\nwrote {args.out}")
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

    p = subparsers.add_parser(
        "operator-stats",
        help="the closed-loop operator's eye movements beside the corpus's",
        description="Runs simulated operators (a seed family the corpus never used), each "
        "watching a corpus trial's hands do the activity, and sets their fixations, saccades "
        "and blinks (the I-VT detector of `stats`) beside the corpus's. Writes JSON.",
    )
    p.add_argument("--activities", default="all", help="comma-separated names, or all")
    p.add_argument("--operators", type=int, default=3, help="operators per activity (default 3)")
    p.add_argument("--seed", type=int, default=0, help="operator seed family (default 0)")
    p.add_argument("--corpus", default=None,
                   help="corpus folder to compare with (default: generate a small one)")
    p.add_argument("--corpus-seed", type=int, default=0, help="seed of the watched trials")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds of each run (default: the whole watched trial)")
    p.add_argument("--out", default="operator_stats.json", help="JSON file to write")
    p.set_defaults(func=_cmd_operator_stats)
