"""``gaze-autonomy bench``: the benchmark figures, one JSON object of named numbers.

Each area contributes a ``bench`` module with ``run(figures: dict, quick: bool) -> None`` that
adds its named figures (see DESIGN.md for the names). Benchmarks are never timed tests.
"""

import importlib
import json
import platform
import sys
import time
from pathlib import Path

from gaze_autonomy.io_atomic import check_output_file, write_text_atomic

BENCH_MODULES = (
    "gaze_autonomy.scene.bench",  # sim_realtime_factor
    "gaze_autonomy.gaze.bench",  # gaze_step_us_p50/_p99, gaze_batch_s
    "gaze_autonomy.human.bench",  # generate_corpus_s
    "gaze_autonomy.recognition.bench",  # pipeline/recogniser_step_us, train_windows_per_s, loso
    "gaze_autonomy.autonomy.bench_safety",  # safety_step_us_p50/_p99, _cold_, sim_slowdown
    "gaze_autonomy.autonomy.bench",  # executor_plan_ms_p50/_p99, ik_success_rate
    "gaze_autonomy.loop.bench",  # loop_realtime_factor, loop_intent_realtime_factor
)


def run_benchmarks(only: list[str] | None = None, quick: bool = False) -> dict:
    """Runs every area's benchmarks (or those whose module short name is in ``only``)."""
    figures: dict = {}
    for module_name in BENCH_MODULES:
        short = module_name.split(".")[1]
        if only and short not in only:
            continue
        start = time.perf_counter()
        importlib.import_module(module_name).run(figures, quick=quick)
        print(f"bench {short}: {time.perf_counter() - start:.1f} s", file=sys.stderr)
    figures["machine"] = {"python": platform.python_version(), "platform": platform.platform()}
    return figures


def _cmd_bench(args) -> int:
    if args.out:
        check_output_file(Path(args.out), "--out")
    figures = run_benchmarks(only=args.only, quick=args.quick)
    text = json.dumps(figures, indent=2, sort_keys=True)
    print(text)
    if args.out:
        write_text_atomic(Path(args.out), text + "\n", "--out")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("bench", help="measure the benchmark figures, write them as JSON")
    p.add_argument("--out", help="JSON file to write")
    p.add_argument(
        "--only", nargs="+", choices=[m.split(".")[1] for m in BENCH_MODULES],
        help="run only these areas",
    )
    p.add_argument("--quick", action="store_true", help="fewer repetitions (smoke run)")
    p.set_defaults(func=_cmd_bench)
