"""The scripted closed-loop battery: every (scenario, seed, trigger, faults) job through
``run_loop``, each finished run on disk, and ``loop.json``'s figures with Wilson intervals.

Layout of the output folder ``DIR``:

- ``runs/<key>.json``: one finished run (``LoopRun.to_json()`` plus a ``battery`` block with
  the time cap it ran under), written atomically when the run ends; ``samples/<key>.npz`` the
  operator's 60 Hz samples of it (written first: a run file marks both as finished). A run
  whose file is present and valid for its job (same spec, same cap) is not run again, so an
  interrupted battery resumes where it stopped. A run that raised leaves
  ``runs/<key>.error.txt`` (its traceback) and is tried again next time.
- ``loop.json``: the figures (:func:`summarize`), ``report.md`` and its PNGs
  (:mod:`gaze_autonomy.loop.report`).

Success (the issue's): the run ``completed`` (every primitive done with its post-condition
met, nothing dropped, no safety violation) within 3× the intent-driven time of the same
scenario and seed without faults. The intent run of every (scenario, seed) is therefore part
of every battery, whichever triggers are asked for. When that intent run did not complete
there is no bound: the run's success is its completion alone (``time_bound_s`` null). The
intent trigger never looks at the gaze, so it runs with no fault or with the nudge only.

Figures (:func:`figures`), for any set of runs:

- ``success_rate`` (+ ``_ci``, Wilson 95 %) over the runs whose success could be judged;
- ``completion_time_s_median`` over successful runs; ``completion_time_ratio_median``: the
  median of each successful run's time over its intent run's (paired);
- ``false_triggers_per_min_idle``: triggers fired while the operator was idle, per minute of
  scheduled idle (score interval for a Poisson count, Wilson's construction), over the clean
  runs and the ``idle`` condition's (an idle period of 10–30 s before every primitive,
  IDLE_RUN_S of it; those runs measure the Midas touch, not completion, and are not judged);
  ``vetoes_per_min_idle`` (``idle_vetoes``): the operator's vetoes during idle gaze, per
  minute of it, over the same runs: with the confirm, every pair proposed while idle is
  refused and none moves the arm, so this, not the false triggers, is what idle gaze costs;
- ``wrong_triggers``: wrong (verb or object) triggers outside idle, as a fraction of the
  triggers outside idle (the executions the operator meant something for); a trigger whose
  plan the executor refused (a pair not allowable with what is held, no IK) moved nothing and
  is counted apart (``refused_triggers``), here and in the idle count;
- ``trigger_latency_ms_median``: over correct triggers outside idle (intent onset → trigger,
  or the reference each run names in ``latency_reference``);
- ``n_runs``: how many runs the figures are over (top level: ``runs`` is the list of run
  entries, as the issue asks);
- ``vetoes``, ``retargets``, ``ik_failures``, ``safety_violations``: totals over the runs;
- ``primitive_completion``: primitives done with their post-condition met, over all the
  activities' primitives (+ Wilson interval): how far the runs got when they did not finish;
- ``realtime_factor``: simulated over wall seconds, summed.

The top-level figures are the recogniser trigger's clean runs (no fault); ``by_trigger`` the
clean runs of each trigger; ``by_scenario`` each scenario's clean recogniser runs with its own
``by_trigger``; ``by_fault`` each fault condition's runs per trigger, beside the clean ones.
"""

import json
import math
import statistics
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from gaze_autonomy.errors import EvaluationError, UsageError, allowed
from gaze_autonomy.io_atomic import check_output_dir, write_bytes_atomic, write_text_atomic
from gaze_autonomy.loop.records import FAULTS, TRIGGERS, LoopRun
from gaze_autonomy.packages import portable_path

CLEAN = "none"
TIME_BOUND_FACTOR = 3.0
Z_95 = 1.959963984540054
RUNS_DIR, SAMPLES_DIR = "runs", "samples"
LOOP_JSON, REPORT_MD = "loop.json", "report.md"
# The samples logged of the operator (what evaluation.operator_stats reads), when present.
SAMPLE_FIELDS = ("t_s", "uv_px", "confidence", "intent", "truth", "idle", "buttons")
# The targets for the recogniser trigger.
TARGET_SUCCESS, AIM_SUCCESS = 0.90, 0.95
TARGET_TIME_RATIO = 1.3
TARGET_FALSE_PER_MIN = 1.0 / 10.0
TARGET_WRONG = 0.05
TARGET_REALTIME = 2.0
# The idle condition (the Midas-touch test): how long a run lasts, simulated. It measures
# triggers during idle gaze, not completion: its runs are not judged for success.
IDLE = "idle"
IDLE_RUN_S = 180.0


# --- jobs ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """One closed-loop run to do."""

    scenario: str
    seed: int
    trigger: str
    faults: tuple[str, ...] = ()

    @property
    def condition(self) -> str:
        return fault_condition_name(self.faults)

    @property
    def key(self) -> str:
        return f"{self.scenario}__seed{self.seed}__{self.trigger}__{self.condition}"


def fault_condition_name(faults: Sequence[str]) -> str:
    return "+".join(faults) if faults else CLEAN


def parse_scenarios(text: str) -> list[str]:
    """``all`` or a comma list of activities (each names its scenario; the shipped three are
    called like their scenarios): the activities folder's, including ones added as YAML."""
    from gaze_autonomy.activity_objects import activity_names

    known = activity_names()
    names = known if text.strip() == "all" else [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in known]
    if bad or not names:
        raise UsageError(f"--scenarios {text!r}: {bad or 'none given'}; must be 'all' or a comma "
                         f"list of {allowed(known)}")
    return names


def parse_triggers(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in TRIGGERS]
    if bad or not names:
        raise UsageError(f"--triggers {text!r}: {bad or 'none given'}; must be a comma list of "
                         f"{allowed(TRIGGERS)}")
    return names


def parse_fault_conditions(text: str) -> list[tuple[str, ...]]:
    """A comma list of conditions: ``none``, a fault, ``all`` (each fault alone, one condition
    apiece) or faults joined by ``+`` (together in one run)."""
    conditions: list[tuple[str, ...]] = []
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        if item == CLEAN:
            new = [()]
        elif item == "all":
            new = [(f,) for f in FAULTS]
        else:
            parts = tuple(p.strip() for p in item.split("+"))
            bad = [p for p in parts if p not in FAULTS]
            if bad:
                raise UsageError(f"--faults {text!r}: {bad} unknown; each must be 'none', 'all', "
                                 f"or {allowed(FAULTS)} (join with '+' to combine)")
            new = [parts]
        conditions += [c for c in new if c not in conditions]
    if not conditions:
        raise UsageError(f"--faults {text!r}: no condition given; e.g. 'none,all'")
    return conditions


def battery_jobs(scenarios: Sequence[str], seeds: Sequence[int], triggers: Sequence[str],
                 conditions: Sequence[tuple[str, ...]]) -> list[Job]:
    """Every (scenario, seed, trigger, condition) job, the clean intent runs (the time bound)
    always included, the intent trigger with tracker faults left out (it never looks at the
    gaze); in the order scenario, seed, trigger, condition, the clean intent run first."""
    jobs: list[Job] = []
    for scenario in scenarios:
        for seed in seeds:
            wanted = [Job(scenario, seed, "intent")]
            for trigger in triggers:
                for faults in conditions:
                    if trigger == "intent" and any(f != "nudge" for f in faults):
                        continue
                    wanted.append(Job(scenario, seed, trigger, tuple(faults)))
            jobs += [j for k, j in enumerate(wanted) if j not in wanted[:k]]
    return jobs


# --- running ------------------------------------------------------------------------------------
def idle_operator_config():
    """The operator of the ``idle`` condition: an idle period (looking around, resting the eyes
    on an object, talking to someone off the table; 10–30 s) before every primitive."""
    from gaze_autonomy.human.operator_model import OperatorConfig

    return OperatorConfig(idle_probability=1.0)


def run_job_with_loop(job: Job, max_time_s: float | None, model_dir: Path | None = None,
                      executor_config: Path | None = None):
    """The default runner: ``loop.run.run_loop`` for the job (its activity, trigger, operator
    seed, faults, time cap: None is the loop's own; the recogniser's run folder, None: the
    loop's default model); (LoopRun, operator samples). The ``idle`` condition runs the
    :func:`idle_operator_config` operator for at most IDLE_RUN_S. ``executor_config``: an
    executor YAML instead of autonomy/config/executor.yaml."""
    from gaze_autonomy.loop.run import run_loop

    options = {}
    if executor_config is not None:
        from gaze_autonomy.autonomy.config import load_executor_config

        options["executor_config"] = load_executor_config(executor_config)
    if IDLE in job.faults:
        options["operator_config"] = idle_operator_config()
        max_time_s = min(max_time_s or IDLE_RUN_S, IDLE_RUN_S)
    outcome = run_loop(job.scenario, job.trigger, job.seed, faults=job.faults,
                       model_dir=model_dir if job.trigger == "recogniser" else None,
                       max_time_s=max_time_s, **options)
    return outcome.run, outcome.samples


def run_path(out_dir: Path, job: Job) -> Path:
    return Path(out_dir) / RUNS_DIR / f"{job.key}.json"


def _model_of(model_dir: Path | None) -> Path:
    from gaze_autonomy.recognition.predict import default_loop_model_dir

    return Path(model_dir or default_loop_model_dir()).resolve()


def _config_key(executor_config: Path | None) -> str | None:
    """The executor config a run records: its ``packages.portable_path`` (relative to the
    checkout, so a battery made in a worktree is read again from any clone)."""
    return portable_path(executor_config) if executor_config is not None else None


def _recorded(path: str | None) -> str | None:
    """A path as a run recorded it, made comparable: a relative one is already
    ``portable_path``'s (relative to the checkout); an absolute one is made so where it can be
    (older runs recorded absolute paths)."""
    if not path:
        return path
    return path if not Path(path).is_absolute() else portable_path(path)


def load_finished_run(out_dir: Path, job: Job, max_time_s: float | None,
                      model_dir: Path | None = None,
                      executor_config: Path | None = None) -> LoopRun | None:
    """The job's run on disk if it is there, readable, of this job, this time cap, this
    executor config and (a recogniser run that names its model) this model; else None (it is
    to be run)."""
    path = run_path(out_dir, job)
    if not path.is_file():
        return None
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
        run = LoopRun.from_json(d, str(path))
    except (OSError, ValueError, EvaluationError, TypeError, KeyError):
        return None
    spec = (run.scenario, run.seed, run.trigger, tuple(run.faults))
    if spec != (job.scenario, job.seed, job.trigger, job.faults):
        return None
    if d.get("battery", {}).get("max_time_s") != max_time_s:
        return None
    if _recorded(d.get("battery", {}).get("executor_config")) != _config_key(executor_config):
        return None
    if job.trigger == "recogniser" and run.model and _recorded(run.model) != portable_path(
            _model_of(model_dir)):
        return None
    return run


def _save_samples(path: Path, samples) -> None:
    import io

    import numpy as np

    arrays = {k: np.asarray(getattr(samples, k)) for k in SAMPLE_FIELDS
              if getattr(samples, k, None) is not None}
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_bytes_atomic(path, buffer.getvalue())


def execute_job(job: Job, out_dir: Path, max_time_s: float | None,
                runner: Callable = run_job_with_loop,
                executor_config: Path | None = None) -> str:
    """Runs one job and writes its files (samples first, then the run); on an exception
    writes ``runs/<key>.error.txt`` instead. Returns 'done' or 'error'. Runs in a worker."""
    out_dir = Path(out_dir)
    error_path = out_dir / RUNS_DIR / f"{job.key}.error.txt"
    try:
        run, samples = runner(job, max_time_s)
    except Exception:
        write_text_atomic(error_path, f"{job}\n\n{traceback.format_exc()}")
        return "error"
    if samples is not None:
        _save_samples(out_dir / SAMPLES_DIR / f"{job.key}.npz", samples)
    d = run.to_json()
    d["battery"] = {"key": job.key, "max_time_s": max_time_s,
                    "executor_config": _config_key(executor_config),
                    "samples": f"{SAMPLES_DIR}/{job.key}.npz" if samples is not None else None}
    write_text_atomic(run_path(out_dir, job), json.dumps(d, indent=1))
    error_path.unlink(missing_ok=True)
    return "done"


def run_battery(out_dir: Path, jobs: Sequence[Job], processes: int = 1,
                max_time_s: float | None = None, runner: Callable = run_job_with_loop,
                progress: bool = True, corpus_dir: Path | None = None,
                command: str = "", model_dir: Path | None = None,
                executor_config: Path | None = None) -> dict:
    """Runs the jobs not yet on disk (``processes`` at a time, spawned workers), then writes
    ``loop.json`` and the report from every finished run of ``jobs``; returns the summary.
    ``model_dir``: the recogniser trigger's run folder (None: the loop's default);
    ``executor_config``: an executor YAML for every run (None: the shipped one)."""
    import functools

    from tqdm import tqdm

    out_dir = check_output_dir(Path(out_dir), "--out")
    if model_dir is not None:
        runner = functools.partial(runner, model_dir=Path(model_dir))
    if executor_config is not None:
        runner = functools.partial(runner, executor_config=Path(executor_config))
    pending = [j for j in jobs
               if load_finished_run(out_dir, j, max_time_s, model_dir, executor_config) is None]
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(pending), desc="loop-eval",
               unit="run", disable=not progress)
    if processes <= 1:
        for job in pending:
            bar.set_postfix_str(job.key)
            execute_job(job, out_dir, max_time_s, runner, executor_config)
            bar.update()
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(processes, mp_context=context) as pool:
            futures = [pool.submit(execute_job, j, out_dir, max_time_s, runner, executor_config)
                       for j in pending]
            for future in as_completed(futures):
                future.result()
                bar.update()
    bar.close()
    return write_summary(out_dir, jobs, max_time_s, corpus_dir, command, model_dir,
                         executor_config)


def write_summary(out_dir: Path, jobs: Sequence[Job], max_time_s: float | None = None,
                  corpus_dir: Path | None = None, command: str = "",
                  model_dir: Path | None = None, executor_config: Path | None = None) -> dict:
    """``loop.json`` and the report from the finished runs of ``jobs`` on disk."""
    from gaze_autonomy.loop.report import eye_movements, write_report

    out_dir = Path(out_dir)
    runs, missing, errors = [], [], []
    for job in jobs:
        run = load_finished_run(out_dir, job, max_time_s, model_dir, executor_config)
        if run is not None:
            runs.append(run)
        else:
            missing.append(job.key)
            if (out_dir / RUNS_DIR / f"{job.key}.error.txt").is_file():
                errors.append(job.key)
    summary = summarize(runs)
    summary["jobs"] = len(jobs)
    summary["unfinished"] = missing
    summary["errors"] = errors
    summary["max_time_s"] = max_time_s
    summary["command"] = command
    summary["eye_movements"] = eye_movements(out_dir, summary["runs"], corpus_dir)
    write_report(out_dir, summary)
    summary = _jsonable(summary)
    write_text_atomic(out_dir / LOOP_JSON, json.dumps(summary, indent=1, allow_nan=False))
    return summary


def _jsonable(value):
    """Plain JSON values: numpy scalars as Python ones, NaN and infinities as None."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --- aggregation (pure) -------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, z: float = Z_95) -> list[float] | None:
    """Wilson's score interval [lo, hi] for a proportion; None when n = 0."""
    if n <= 0:
        return None
    p = successes / n
    denominator = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denominator
    return [max(0.0, centre - half), min(1.0, centre + half)]


def poisson_score_interval(count: int, exposure: float, z: float = Z_95) -> list[float] | None:
    """Score interval [lo, hi] of a rate count / exposure (Wilson's construction for a
    Poisson count: the rates r with |count − r·exposure| ≤ z·sqrt(r·exposure)); None when
    nothing was exposed."""
    if exposure <= 0:
        return None
    root = z * math.sqrt(count + z * z / 4)
    centre = count + z * z / 2
    return [max(0.0, (centre - root) / exposure), (centre + root) / exposure]


def _median(values) -> float | None:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return float(statistics.median(values)) if values else None


def judge_runs(runs: Sequence[LoopRun]) -> list[dict]:
    """Each run's entry: its JSON with ``success``, ``time_bound_s`` and
    ``time_ratio_to_intent`` (None where its clean intent run is not among ``runs``)."""
    intent = {(r.scenario, r.seed): r for r in runs if r.trigger == "intent" and not r.faults}
    entries = []
    for run in runs:
        bound_run = intent.get((run.scenario, run.seed))
        entry = run.to_json()
        entry["key"] = Job(run.scenario, run.seed, run.trigger, run.faults).key
        entry["condition"] = fault_condition_name(run.faults)
        if bound_run is None or IDLE in run.faults:
            success, bound, ratio = None, None, None
        elif bound_run.completed and math.isfinite(bound_run.time_s) and bound_run.time_s > 0:
            bound = TIME_BOUND_FACTOR * bound_run.time_s
            success = bool(run.completed and run.time_s <= bound)
            ratio = run.time_s / bound_run.time_s if run.completed else None
        else:
            success, bound, ratio = bool(run.completed), None, None
        entry.update(success=success, time_bound_s=bound, time_ratio_to_intent=ratio)
        entries.append(entry)
    return entries


def figures(entries: Sequence[dict]) -> dict:
    """The battery's figures over run entries (:func:`judge_runs`); see the module docstring."""
    judged = [e for e in entries if e["success"] is not None]
    successes = [e for e in judged if e["success"]]
    events = [ev for e in entries for ev in e["events"]]
    fired = [ev for ev in events if ev["kind"] == "trigger"]
    # A trigger whose plan was refused moved nothing: counted apart, not as an execution.
    triggers = [ev for ev in fired if ev.get("outcome") != "refused"]
    meant = [ev for ev in triggers if not ev["during_idle"]]
    wrong = [ev for ev in meant if ev["correct"] is False]
    idle_triggers = len(triggers) - len(meant)
    idle_vetoes = sum(_idle_vetoes(e["events"]) for e in entries)
    idle_min = sum(e["idle_s"] for e in entries) / 60.0
    done = sum(e["primitives_done"] for e in entries)
    total = sum(e["n_primitives"] for e in entries)
    sim = sum(e["time_s"] for e in entries if e["time_s"] is not None)
    wall = sum(e["wall_time_s"] for e in entries if e["wall_time_s"] is not None)
    return {
        "n_runs": len(entries),
        "judged": len(judged),
        "successes": len(successes),
        "success_rate": len(successes) / len(judged) if judged else None,
        "success_rate_ci": wilson_interval(len(successes), len(judged)),
        "completed": sum(1 for e in entries if e["completed"]),
        "completion_time_s_median": _median(e["time_s"] for e in successes),
        "completion_time_ratio_median": _median(e["time_ratio_to_intent"] for e in successes),
        "false_triggers_idle": idle_triggers,
        "idle_min": idle_min,
        "false_triggers_per_min_idle": idle_triggers / idle_min if idle_min > 0 else None,
        "false_triggers_per_min_idle_ci": poisson_score_interval(idle_triggers, idle_min),
        "idle_vetoes": idle_vetoes,
        "vetoes_per_min_idle": idle_vetoes / idle_min if idle_min > 0 else None,
        "executions": len(meant),
        "refused_triggers": len(fired) - len(triggers),
        "wrong_trigger_count": len(wrong),
        "wrong_triggers": len(wrong) / len(meant) if meant else None,
        "wrong_triggers_ci": wilson_interval(len(wrong), len(meant)),
        "trigger_latency_ms_median": _median(
            ev["latency_ms"] for ev in meant if ev["correct"] and ev["latency_ms"] is not None),
        "vetoes": sum(e["vetoes"] for e in entries),
        "retargets": sum(e["retargets"] for e in entries),
        "ik_failures": sum(e["ik_failures"] for e in entries),
        "safety_violations": sum(e["safety_violations"] for e in entries),
        "drops": sum(e["drops"] for e in entries),
        "primitives_done": done,
        "primitives": total,
        "primitive_completion": done / total if total else None,
        "primitive_completion_ci": wilson_interval(done, total),
        "realtime_factor": sim / wall if wall > 0 else None,
    }


def _idle_vetoes(events) -> int:
    """The vetoes among a run's ``events`` that came while the operator was idle (between its
    ``idle_start`` and ``idle_end`` events; runs recorded before vetoes carried
    ``during_idle`` are read the same way)."""
    idle, n = False, 0
    for ev in events:
        if ev["kind"] in ("idle_start", "idle_end"):
            idle = ev["kind"] == "idle_start"
        elif ev["kind"] == "veto" and (idle or ev["during_idle"]):
            n += 1
    return n


def summarize(runs: Sequence[LoopRun]) -> dict:
    """``loop.json``'s content: the runs, the top-level (recogniser, clean) figures,
    ``by_trigger``, ``by_scenario``, ``by_fault`` and ``targets``."""
    entries = judge_runs(runs)
    clean = [e for e in entries if e["condition"] == CLEAN]

    def of(rows, trigger):
        return [e for e in rows if e["trigger"] == trigger]

    present = [t for t in TRIGGERS if of(entries, t)]
    by_trigger = {t: figures(of(clean, t)) for t in present}
    scenarios = sorted({e["scenario"] for e in entries})
    by_scenario = {}
    for s in scenarios:
        rows = [e for e in clean if e["scenario"] == s]
        by_scenario[s] = {**figures(of(rows, "recogniser")),
                          "by_trigger": {t: figures(of(rows, t)) for t in present}}
    conditions = sorted({e["condition"] for e in entries}, key=lambda c: (c != CLEAN, c))
    by_fault = {c: {t: figures(of([e for e in entries if e["condition"] == c], t))
                    for t in present if of([e for e in entries if e["condition"] == c], t)}
                for c in conditions}
    # Midas touch: idle gaze in the clean runs and in the idle condition's, together.
    with_idle = [e for e in entries if e["condition"] in (CLEAN, IDLE)]
    for t in present:
        by_trigger[t].update(_idle_figures(figures(of(with_idle, t))))
    summary = {**figures(of(clean, "recogniser")), "trigger": "recogniser", "runs": entries,
               "by_trigger": by_trigger, "by_scenario": by_scenario, "by_fault": by_fault}
    summary.update(_idle_figures(figures(of(with_idle, "recogniser"))))
    summary["targets"] = judge_targets(summary)
    return summary


def _idle_figures(f: dict) -> dict:
    return {k: f[k] for k in ("false_triggers_idle", "idle_min", "false_triggers_per_min_idle",
                              "false_triggers_per_min_idle_ci", "idle_vetoes",
                              "vetoes_per_min_idle")}


def judge_targets(summary: dict) -> list[dict]:
    """The issue's targets for the recogniser trigger beside the measured figures: each
    {name, target, measured, passed} (passed None: no data yet)."""
    rec = summary["by_trigger"].get("recogniser", {})
    dwell = summary["by_trigger"].get("dwell", {})

    def row(name, target, measured, passed, ci=None, share=False):
        return {"name": name, "target": target, "measured": measured, "ci": ci,
                "share": share, "passed": None if measured is None else bool(passed)}

    success = rec.get("success_rate")
    ratio = rec.get("completion_time_ratio_median")
    time_rec = rec.get("completion_time_s_median")
    time_dwell = dwell.get("completion_time_s_median")
    false_rate = rec.get("false_triggers_per_min_idle")
    wrong = rec.get("wrong_triggers")
    violations = rec.get("safety_violations") if rec.get("n_runs") else None
    realtime = rec.get("realtime_factor")
    return [
        row("success rate", f">= {TARGET_SUCCESS:.0%} (aim {AIM_SUCCESS:.0%})", success,
            success is not None and success >= TARGET_SUCCESS, rec.get("success_rate_ci"), True),
        row("median completion time / intent's (paired)", f"<= {TARGET_TIME_RATIO}", ratio,
            ratio is not None and ratio <= TARGET_TIME_RATIO),
        row("median completion time below the dwell trigger's (s)",
            f"< dwell's ({_fmt(time_dwell)})", time_rec,
            time_rec is not None and time_dwell is not None and time_rec < time_dwell),
        row("safety violations", "0", violations, violations == 0),
        row("false triggers per minute of idle gaze", f"<= {TARGET_FALSE_PER_MIN:.2f}",
            false_rate, false_rate is not None and false_rate <= TARGET_FALSE_PER_MIN,
            rec.get("false_triggers_per_min_idle_ci")),
        row("wrong triggers (share of executions)", f"<= {TARGET_WRONG:.0%}", wrong,
            wrong is not None and wrong <= TARGET_WRONG, rec.get("wrong_triggers_ci"), True),
        row("loop real-time factor in the battery's runs (the bench's loop_realtime_factor "
            "is the issue's figure)", f">= {TARGET_REALTIME}", realtime,
            realtime is not None and realtime >= TARGET_REALTIME),
    ]


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.1f}"


# --- the command's library function -------------------------------------------------------------
def loop_eval(out_dir: Path, scenarios: str = "all", seeds: int = 1, first_seed: int = 0,
              triggers: str = "intent,dwell,recogniser", faults: str = CLEAN,
              processes: int = 1, max_time_s: float | None = None,
              corpus_dir: Path | None = None, run: bool = True, progress: bool = True,
              runner: Callable = run_job_with_loop, model_dir: Path | None = None,
              executor_config: Path | None = None) -> dict:
    """``gaze-autonomy loop-eval``: checks every option before any run, builds the jobs, runs
    those not yet on disk (``run=False``: none) and writes ``loop.json`` and the report."""
    if seeds < 1 or first_seed < 0:
        raise UsageError(f"--seeds {seeds} --first-seed {first_seed}: need --seeds >= 1 and "
                         "--first-seed >= 0")
    if processes < 1:
        raise UsageError(f"--processes {processes}: must be >= 1")
    if max_time_s is not None and not (math.isfinite(max_time_s) and max_time_s > 0):
        raise UsageError(f"--max-time-s {max_time_s}: must be a number > 0")
    if corpus_dir is not None:
        from gaze_autonomy.evaluation.corpus_stats import recording_folders

        recording_folders(Path(corpus_dir))  # refused now, not after hours of runs
    if model_dir is not None:
        from gaze_autonomy.recognition.training import load_run

        load_run(Path(model_dir))  # a bad run folder refused now, not at the first recogniser run
    if executor_config is not None:
        from gaze_autonomy.autonomy.config import load_executor_config

        load_executor_config(Path(executor_config))  # refused now, before any run
    check_output_dir(Path(out_dir), "--out")
    jobs = battery_jobs(parse_scenarios(scenarios), range(first_seed, first_seed + seeds),
                        parse_triggers(triggers), parse_fault_conditions(faults))
    command = (f"gaze-autonomy loop-eval --scenarios {scenarios} --seeds {seeds}"
               + (f" --first-seed {first_seed}" if first_seed else "")
               + f" --triggers {triggers} --faults {faults}"
               + (f" --max-time-s {max_time_s:g}" if max_time_s else "")
               + (f" --model {model_dir}" if model_dir else "")
               + (f" --executor-config {executor_config}" if executor_config else "")
               + (f" --corpus {corpus_dir}" if corpus_dir else "") + f" --out {out_dir}")
    if not run:
        return write_summary(Path(out_dir), jobs, max_time_s, corpus_dir, command, model_dir,
                             executor_config)
    return run_battery(Path(out_dir), jobs, processes, max_time_s, runner, progress,
                       corpus_dir, command, model_dir, executor_config)


def format_summary(summary: dict) -> str:
    """The one-screen summary the command prints."""
    lines = [f"{len(summary['runs'])} of {summary['jobs']} runs finished"
             + (f"; {len(summary['errors'])} raised" if summary["errors"] else "")]
    header = (f"{'trigger':<11} {'runs':>4} {'success':>16} {'primitives':>16} {'time s':>7} "
              f"{'wrong':>7} {'idle/min':>8} {'latency ms':>10} {'safety':>6}")
    lines += [header, "-" * len(header)]
    for trigger, f in summary["by_trigger"].items():
        lines.append(
            f"{trigger:<11} {f['n_runs']:>4} {_share(f, 'success_rate'):>16} "
            f"{_share(f, 'primitive_completion'):>16} {_fmt(f['completion_time_s_median']):>7} "
            f"{_fmt_pct(f['wrong_triggers']):>7} {_fmt(f['false_triggers_per_min_idle']):>8} "
            f"{_fmt(f['trigger_latency_ms_median']):>10} {f['safety_violations']:>6}")
    verdicts = {None: "no data", True: "pass", False: "FAIL"}
    lines.append("targets (recogniser): " + "; ".join(
        f"{t['name'].split(' (')[0]}: {verdicts[t['passed']]}" for t in summary["targets"]))
    return "\n".join(lines)


def _fmt_pct(x) -> str:
    return "—" if x is None else f"{100 * x:.0f}%"


def _share(f: dict, key: str) -> str:
    ci = f.get(key + "_ci")
    return _fmt_pct(f.get(key)) + (f" [{100 * ci[0]:.0f}-{100 * ci[1]:.0f}]" if ci else "")
