"""Subcommands of the simulated person: ``generate`` (the synthetic corpus), ``replay``."""

from pathlib import Path


def _cmd_generate(args) -> int:
    import time

    from gaze_autonomy.human.generator import generate_corpus
    from gaze_autonomy.io_atomic import check_output_dir

    check_output_dir(Path(args.out), "--out")
    start = time.perf_counter()
    paths = generate_corpus(
        Path(args.out),
        subjects=args.subjects,
        trials=args.trials,
        activities=args.activities,
        seed=args.seed,
        truth=not args.no_truth,
        processes=args.processes,
    )
    elapsed = time.perf_counter() - start
    print(
        f"wrote {len(paths)} recording@1 folders under {args.out} in {elapsed:.1f} s "
        f"(seed {args.seed}; {'no ' if args.no_truth else ''}truth/ side files)"
    )
    return 0


def _cmd_replay(args) -> int:
    from gaze_autonomy.errors import UsageError
    from gaze_autonomy.human.replay import replay_recording
    from gaze_autonomy.io_atomic import check_output_file, write_text_atomic

    if not (args.meshcat or args.record):
        raise UsageError("nothing to show: give --meshcat (live viewer) and/or --record FILE.html")
    if args.record:
        check_output_file(Path(args.record), "--record")
    from pydrake.geometry import Meshcat

    meshcat = Meshcat()
    summary = replay_recording(Path(args.recording), meshcat, args.start, args.end)
    print(
        f"replayed {summary.duration_s:.1f} s ({summary.frames} frames), "
        f"valid gaze {100 * summary.valid_gaze_fraction:.1f} %, labels: "
        + ", ".join(summary.labels)
    )
    if args.record:
        write_text_atomic(Path(args.record), meshcat.StaticHtml(), "--record")
        print(f"wrote {args.record}")
    if args.meshcat:
        import time

        print(f"meshcat at {meshcat.web_url()} (the animation plays there); Ctrl-C to quit")
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
    return 0


def register(subparsers) -> None:
    """Adds ``generate`` and ``replay`` to the ``gaze-autonomy`` parser."""
    p = subparsers.add_parser(
        "generate", help="write the synthetic corpus: one recording@1 folder per trial"
    )
    p.add_argument("--out", required=True, help="folder to write the trials into")
    p.add_argument("--subjects", type=int, default=10, help="subjects s01.. (1-10, default 10)")
    p.add_argument("--trials", type=int, default=4, help="trials per subject and activity")
    p.add_argument(
        "--activities", default="all", help="'all' or comma-separated activity names (default all)"
    )
    p.add_argument("--seed", type=int, default=0, help="corpus seed (same seed, same bytes)")
    p.add_argument(
        "--processes",
        type=int,
        default=None,
        help="worker processes (default: one per core; any number, same bytes)",
    )
    p.add_argument(
        "--no-truth",
        action="store_true",
        help="leave out the truth/ side files (true gaze rays, fixation plan)",
    )
    p.set_defaults(func=_cmd_generate)

    p = subparsers.add_parser(
        "replay",
        help="watch a recording in meshcat (objects, hands, gaze ray and hit, current label)",
    )
    p.add_argument("recording", help="a recording@1 folder")
    p.add_argument("--meshcat", action="store_true", help="serve it in a live meshcat viewer")
    p.add_argument("--record", metavar="FILE.html", help="write a self-contained HTML replay")
    p.add_argument("--start", type=float, default=0.0, help="from this time (s)")
    p.add_argument("--end", type=float, default=None, help="to this time (s)")
    p.set_defaults(func=_cmd_replay)
