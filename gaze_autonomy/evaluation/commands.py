"""Subcommands of the evaluation area: ``stats`` (corpus statistics beside real recordings),
``operator-stats`` (the closed-loop operator's eye movements beside the corpus's) and
``evaluate`` (the paper's offline protocol)."""

import json
import math
import shlex
from pathlib import Path

from gaze_autonomy.packages import source_root

DEFAULT_SHARED_DIR = source_root().parent / "shared" / "data"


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
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise ConfigError(f"--duration is {duration_s}; allowed: a finite number of seconds > 0")
    if corpus_dir is not None:  # before the operators run, not after
        from gaze_autonomy.evaluation.corpus_stats import recording_folders

        recording_folders(Path(corpus_dir))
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
    p.add_argument(
        "--real",
        default=str(DEFAULT_SHARED_DIR),
        help="folder of real recordings (default: ../shared/data of the checkout)",
    )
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

    e = subparsers.add_parser(
        "evaluate",
        help="the paper's offline evaluation: leave-one-subject-out folds, Table 2, Figures 4-8",
        description="Leave-one-subject-out evaluation of the recogniser on the recording@1 "
        "folders under DATA: Table 2 (intra- and inter-activity), Figure 5 (confusions), "
        "Figure 6 (feature ablation), Figure 8 (latency with and without GOA/GOAS, Wilcoxon), "
        "Figure 4 (window sweep), and segment metrics, observation ratio and earliness. Each "
        "fold is written to REPORT/folds/ as it finishes; a rerun skips finished folds.",
    )
    e.add_argument("--data", required=True, help="folder of recording@1 trials")
    e.add_argument("--out", required=True, help="report folder (report.json, report.md, PNGs)")
    e.add_argument(
        "--protocol",
        default="table2,latency",
        help="comma list of table2, latency, ablation, window, or 'all' (default table2,latency)",
    )
    e.add_argument(
        "--train-activity",
        default=None,
        help="training activities, comma list of names or the paper's numbers 1-3 "
        "(default: 1,2 for Table 2; the first one for the sweeps)",
    )
    e.add_argument(
        "--test-activity",
        default=None,
        help="test activities (default: 1,2,3 with the paper's training activities, "
        "else the training ones)",
    )
    e.add_argument(
        "--folds",
        type=int,
        default=10,
        help="held-out subjects for Table 2 and latency (default 10: all)",
    )
    e.add_argument(
        "--sweep-folds",
        type=int,
        default=None,
        help="held-out subjects for the ablation and window sweeps (default --folds)",
    )
    e.add_argument("--epochs", type=int, default=20, help="training epochs (default 20)")
    e.add_argument("--features", default="all", help="'all' or e.g. HO,GOA,GOAS (default all)")
    e.add_argument("--window", type=int, default=75, help="window length in steps (default 75)")
    e.add_argument(
        "--windows", default=None, help="window sweep lengths, comma list (default 5,10,...,120)"
    )
    e.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    e.add_argument(
        "--processes",
        type=int,
        default=2,
        help="worker processes, one torch thread each (default 2)",
    )
    e.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run folds as Ray tasks: a cluster address, 'auto', or 'local'",
    )
    e.add_argument("--cache", default=None, help="feature cache folder (default REPORT/.cache)")
    e.add_argument(
        "--report-only",
        action="store_true",
        help="rebuild the report from finished folds without running any",
    )
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    e.set_defaults(func=_cmd_evaluate)


def run_evaluate(args) -> dict:
    """``gaze-autonomy evaluate`` on parsed arguments: runs the missing folds, writes the report."""
    from gaze_autonomy.evaluation.offline import (
        PROTOCOLS,
        WINDOW_SWEEP,
        ProtocolConfig,
        evaluate,
    )
    from gaze_autonomy.features.config import parse_features

    protocols = (
        PROTOCOLS
        if args.protocol == "all"
        else tuple(p.strip() for p in args.protocol.split(",") if p.strip())
    )
    config = ProtocolConfig(
        protocols=protocols,
        train_activities=tuple(args.train_activity.split(",")) if args.train_activity else None,
        test_activities=tuple(args.test_activity.split(",")) if args.test_activity else None,
        folds=args.folds,
        sweep_folds=args.sweep_folds,
        features=parse_features(args.features),
        window_steps=args.window,
        windows=tuple(int(w) for w in args.windows.split(",")) if args.windows else WINDOW_SWEEP,
        epochs=args.epochs,
        seed=args.seed,
    )
    command = "gaze-autonomy evaluate " + shlex.join(_evaluate_argv(args))
    return evaluate(
        Path(args.data),
        Path(args.out),
        config,
        processes=args.processes,
        ray_address=args.ray,
        cache_dir=Path(args.cache) if args.cache else None,
        run=not args.report_only,
        progress=not args.quiet,
        command=command,
    )


def _evaluate_argv(args) -> list[str]:
    """The options that decide the results, as a command line (for the report to quote)."""
    argv = ["--data", str(args.data), "--out", str(args.out), "--protocol", args.protocol]
    for flag, value in (
        ("--train-activity", args.train_activity),
        ("--test-activity", args.test_activity),
        ("--folds", args.folds),
        ("--sweep-folds", args.sweep_folds),
        ("--epochs", args.epochs),
        ("--features", args.features),
        ("--window", args.window),
        ("--windows", args.windows),
        ("--seed", args.seed),
    ):
        if value is not None:
            argv += [flag, str(value)]
    return argv


def _cmd_evaluate(args) -> int:
    report = run_evaluate(args)
    acc = report.get("accuracy")
    print(
        f"{report['folds_done']} of {report['folds_planned']} folds done; report in "
        f"{Path(args.out) / 'report.md'}"
    )
    if acc:
        print(
            f"Activity 1 -> 1: accuracy verb {100 * acc['verb']:.1f} %, target "
            f"{100 * acc['target']:.1f} % (paper 77 %, 83 %)"
        )
    for key, c in report.get("table2", {}).items():
        print(
            f"  {key}: weighted F1 verb {100 * c['verb']['f1_weighted']:.1f} %, target "
            f"{100 * c['target']['f1_weighted']:.1f} % ({len(c['folds'])} folds)"
        )
    return 0
