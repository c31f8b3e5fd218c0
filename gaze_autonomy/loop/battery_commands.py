"""``gaze-autonomy loop-eval``: the scripted closed-loop battery (a thin layer over
:func:`gaze_autonomy.loop.battery.loop_eval`)."""

from pathlib import Path

TRIGGERS_DEFAULT = "intent,dwell,recogniser"


def _cmd_loop_eval(args) -> int:
    from gaze_autonomy.loop.battery import format_summary, loop_eval

    summary = loop_eval(
        args.out, scenarios=args.scenarios, seeds=args.seeds, first_seed=args.first_seed,
        triggers=args.triggers, faults=args.faults, processes=args.processes,
        max_time_s=args.max_time_s, corpus_dir=args.corpus, run=not args.report_only,
        progress=not args.quiet, model_dir=args.model, executor_config=args.executor_config)
    print(format_summary(summary))
    print(f"wrote {Path(args.out) / 'loop.json'} and {Path(args.out) / 'report.md'}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "loop-eval",
        help="the scripted closed-loop battery: scenarios x seeds x triggers x faults",
        description="Runs every (scenario, seed, trigger, fault condition) through the closed "
        "loop, each finished run saved as DIR/runs/<key>.json (an interrupted battery resumes: "
        "runs already there are not run again), then writes DIR/loop.json and DIR/report.md.")
    p.add_argument("--scenarios", default="all", help="'all' or a comma list (default all)")
    p.add_argument("--seeds", type=int, default=1, help="how many operator seeds (default 1)")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--triggers", default=TRIGGERS_DEFAULT,
                   help=f"comma list of intent, dwell, recogniser (default {TRIGGERS_DEFAULT})")
    p.add_argument("--faults", default="none",
                   help="comma list of conditions: none, all (each alone), a fault "
                   "(dropout, noise, offset, latency, nudge), idle (an idle period before "
                   "every primitive, 180 s: the Midas-touch test) or conditions joined by '+' "
                   "(default none)")
    p.add_argument("--out", required=True, type=Path, help="the battery's folder")
    p.add_argument("--processes", type=int, default=1, help="runs at a time (default 1)")
    p.add_argument("--max-time-s", type=float, default=None,
                   help="cap on each run's simulated time (default: the loop's own)")
    p.add_argument("--model", type=Path, default=None,
                   help="the recogniser trigger's run folder (default: the loop's own, "
                   "models/recogniser_loop)")
    p.add_argument("--executor-config", type=Path, default=None,
                   help="an executor YAML (threshold, dwell, confirm, ...) for every run "
                   "(default: autonomy/config/executor.yaml); a run made with another config "
                   "is run again")
    p.add_argument("--corpus", type=Path, default=None,
                   help="a corpus folder: its eye movements go beside the operator's")
    p.add_argument("--report-only", action="store_true",
                   help="run nothing: loop.json and the report from the runs already there")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_loop_eval)
