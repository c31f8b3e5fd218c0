"""The battery's aggregation on synthetic runs (no simulation): success against the intent
bound, the figures and their Wilson intervals, the targets, the files, resume."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from gaze_autonomy import cli
from gaze_autonomy.errors import ConfigError, UsageError
from gaze_autonomy.loop.battery import (
    Job,
    battery_jobs,
    figures,
    judge_runs,
    loop_eval,
    parse_fault_conditions,
    poisson_score_interval,
    summarize,
    wilson_interval,
)
from gaze_autonomy.loop.records import LoopEvent, LoopRun


def run(scenario="powdered_drink", seed=0, trigger="recogniser", faults=(), completed=True,
        time_s=100.0, events=(), idle_s=60.0, done=21, n=21):
    return LoopRun(scenario, seed, trigger, faults, completed=completed, time_s=time_s,
                   n_primitives=n, primitives_done=done, idle_s=idle_s, wall_time_s=4 * time_s,
                   events=list(events))


def trig(t, correct=True, idle=False, latency=500.0):
    return LoopEvent(t, "trigger", "reach", "spoon", correct=correct, during_idle=idle,
                     latency_ms=latency)


def test_wilson_intervals_match_the_known_values():
    assert wilson_interval(0, 10) == pytest.approx([0.0, 0.2775], abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx([0.2366, 0.7634], abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx([0.7225, 1.0], abs=1e-4)
    assert wilson_interval(0, 0) is None
    # Poisson score interval: 0 events in 10 min -> [0, z^2 / 10].
    assert poisson_score_interval(0, 10.0) == pytest.approx([0.0, 1.96 ** 2 / 10], rel=1e-3)
    lo, hi = poisson_score_interval(4, 2.0)
    assert lo < 2.0 < hi
    assert poisson_score_interval(3, 0.0) is None


def by_key(entries):
    return {(e["trigger"], e["seed"], e["condition"]): e for e in entries}


def test_success_needs_completion_within_three_times_the_intent_run():
    runs = [
        run(trigger="intent", time_s=100.0),
        run(trigger="recogniser", time_s=250.0),
        run(trigger="dwell", time_s=301.0),
        run(trigger="recogniser", faults=("noise",), completed=False, time_s=500.0),
        run(seed=1, trigger="recogniser"),  # no intent run of seed 1: cannot be judged
        run(seed=2, trigger="intent", completed=False, time_s=400.0),
        run(seed=2, trigger="recogniser", time_s=380.0),  # no bound: completion alone
    ]
    e = by_key(judge_runs(runs))
    assert e[("intent", 0, "none")]["success"] is True
    assert e[("recogniser", 0, "none")]["success"] is True
    assert e[("recogniser", 0, "none")]["time_ratio_to_intent"] == pytest.approx(2.5)
    assert e[("dwell", 0, "none")]["success"] is False  # 301 s > 3 x 100 s
    assert e[("recogniser", 0, "noise")]["success"] is False
    assert e[("recogniser", 1, "none")]["success"] is None
    assert e[("recogniser", 2, "none")]["success"] is True
    assert e[("recogniser", 2, "none")]["time_bound_s"] is None
    assert e[("intent", 2, "none")]["success"] is False


def test_figures_count_wrong_triggers_among_the_meant_ones_and_idle_ones_per_minute():
    runs = [
        run(trigger="intent"),
        run(events=[trig(1.0, latency=400.0), trig(2.0, latency=600.0),
                    trig(3.0, correct=False, latency=50.0), trig(4.0, correct=False, idle=True),
                    LoopEvent(5.0, "veto"), LoopEvent(5.2, "idle_start"),
                    LoopEvent(5.5, "veto", during_idle=True), LoopEvent(5.6, "veto"),
                    LoopEvent(5.8, "idle_end"),
                    LoopEvent(6.0, "safety_violation", detail="head"),
                    LoopEvent(7.0, "ik_failure"), LoopEvent(8.0, "retarget")],
            idle_s=120.0, done=18, time_s=150.0),
    ]
    f = figures([e for e in judge_runs(runs) if e["trigger"] == "recogniser"])
    assert f["executions"] == 3 and f["wrong_trigger_count"] == 1
    assert f["wrong_triggers"] == pytest.approx(1 / 3)
    assert f["wrong_triggers_ci"] == pytest.approx(wilson_interval(1, 3))
    assert f["false_triggers_idle"] == 1 and f["idle_min"] == pytest.approx(2.0)
    assert f["false_triggers_per_min_idle"] == pytest.approx(0.5)
    # The operator's vetoes during idle gaze, per idle minute (what idle costs with a confirm).
    # (read from the idle period's events too: a run recorded before vetoes said so).
    assert f["idle_vetoes"] == 2 and f["vetoes_per_min_idle"] == pytest.approx(1.0)
    assert f["trigger_latency_ms_median"] == pytest.approx(500.0)  # correct ones only
    assert (f["vetoes"], f["safety_violations"], f["ik_failures"], f["retargets"]) == (3, 1, 1, 1)
    assert f["primitive_completion"] == pytest.approx(18 / 21)
    assert f["realtime_factor"] == pytest.approx(0.25)
    # The run has a safety violation event but says completed: the battery trusts
    # LoopRun.completed (the runner's judgement) and reports the violation beside it.
    assert f["success_rate"] == 1.0 and f["completion_time_s_median"] == 150.0


def test_the_summary_puts_the_recogniser_on_top_and_each_trigger_scenario_and_fault_below():
    runs = []
    for scenario in ("powdered_drink", "instant_coffee"):
        for seed in range(3):
            runs.append(run(scenario, seed, "intent", time_s=100.0, events=[trig(1, latency=10)]))
            runs.append(run(scenario, seed, "recogniser", time_s=120.0 + seed,
                            events=[trig(1, latency=700)]))
            runs.append(run(scenario, seed, "dwell", time_s=160.0, completed=seed != 0,
                            events=[trig(1, latency=1300), trig(9, idle=True)]))
            runs.append(run(scenario, seed, "recogniser", ("dropout",), completed=seed == 1))
    summary = summarize(runs)
    assert summary["trigger"] == "recogniser" and summary["n_runs"] == 6
    # 'runs' in loop.json is the list of run entries, every trigger and fault.
    assert len(summary["runs"]) == 24
    assert summary["success_rate"] == 1.0
    assert summary["by_trigger"]["dwell"]["success_rate"] == pytest.approx(4 / 6)
    assert summary["by_trigger"]["dwell"]["false_triggers_idle"] == 6
    assert summary["by_scenario"]["instant_coffee"]["by_trigger"]["intent"]["n_runs"] == 3
    assert summary["by_fault"]["dropout"]["recogniser"]["success_rate"] == pytest.approx(2 / 6)
    assert list(summary["by_fault"]) == ["none", "dropout"]
    targets = {t["name"].split(" (")[0]: t for t in summary["targets"]}
    assert targets["success rate"]["passed"] is True
    assert targets["median completion time / intent's"]["measured"] == pytest.approx(1.21)
    assert targets["median completion time / intent's"]["passed"] is True
    assert targets["median completion time below the dwell trigger's"]["passed"] is True
    assert targets["safety violations"]["passed"] is True
    assert targets["false triggers per minute of idle gaze"]["passed"] is True  # 0 in 6 min
    json.dumps(summary, allow_nan=False)  # loop.json is strict JSON


def test_targets_fail_and_no_data_are_told_apart():
    summary = summarize([run(trigger="intent"), run(completed=False, events=[
        trig(1, correct=False), trig(2, idle=True)])])
    targets = {t["name"].split(" (")[0]: t["passed"] for t in summary["targets"]}
    assert targets["success rate"] is False
    assert targets["wrong triggers"] is False
    assert targets["median completion time / intent's"] is None  # no successful run
    assert summarize([])["targets"][0]["passed"] is None


def test_fault_conditions_and_jobs():
    assert parse_fault_conditions("none,all") == [(), ("dropout",), ("noise",), ("offset",),
                                                  ("latency",), ("nudge",), ("idle",)]
    assert parse_fault_conditions("noise+offset, none") == [("noise", "offset"), ()]
    with pytest.raises(UsageError, match="'glare'"):
        parse_fault_conditions("glare")
    jobs = battery_jobs(["powdered_drink"], [0, 1], ["dwell"], [(), ("noise",), ("nudge",)])
    keys = [j.key for j in jobs]
    # The clean intent run (the time bound) comes with every (scenario, seed).
    assert keys[:4] == [f"powdered_drink__seed0__{k}" for k in (
        "intent__none", "dwell__none", "dwell__noise", "dwell__nudge")]
    assert len(jobs) == 8
    intent = battery_jobs(["powdered_drink"], [0], ["intent"], [(), ("noise",), ("nudge",)])
    # The intent trigger never looks at the gaze: tracker faults are left out, the nudge not.
    assert [j.condition for j in intent] == ["none", "nudge"]


class FakeLoop:
    """A runner standing in for run_loop: a finished run from the job, samples optional."""

    def __init__(self, fail_on=()):
        self.calls = []
        self.fail_on = set(fail_on)

    def __call__(self, job: Job, max_time_s):
        self.calls.append(job.key)
        if job.key in self.fail_on:
            raise RuntimeError("the loop fell over")
        t = np.arange(0, 4, 1 / 60)
        samples = type("S", (), {
            "t_s": t, "uv_px": np.c_[320 + 30 * np.sin(t), 240 + 0 * t],
            "confidence": np.full(len(t), 0.9), "intent": np.full((len(t), 8), -1.0),
            "truth": np.zeros((len(t), 5))})()
        speed = {"intent": 1.0, "dwell": 2.0, "recogniser": 1.2}[job.trigger]
        return run(job.scenario, job.seed, job.trigger, job.faults, time_s=100 * speed,
                   events=[trig(1.0, latency=300 * speed)]), samples


def test_loop_eval_writes_each_run_resumes_and_reports(tmp_path):
    out = tmp_path / "battery"
    fake = FakeLoop(fail_on={"powdered_drink__seed1__dwell__none"})
    summary = loop_eval(out, scenarios="powdered_drink", seeds=2, triggers="dwell,recogniser",
                        faults="none,offset", runner=fake, progress=False)
    assert len(fake.calls) == 2 * (1 + 2 * 2)
    assert summary["errors"] == ["powdered_drink__seed1__dwell__none"]
    assert (out / "runs" / "powdered_drink__seed1__dwell__none.error.txt").is_file()
    assert len(list((out / "runs").glob("*.json"))) == 9
    assert len(list((out / "samples").glob("*.npz"))) == 9
    loop = json.loads((out / "loop.json").read_text())
    for key in ("runs", "success_rate", "completion_time_s_median", "false_triggers_per_min_idle",
                "wrong_triggers", "trigger_latency_ms_median", "vetoes", "retargets",
                "ik_failures", "safety_violations", "by_trigger", "by_scenario", "targets"):
        assert key in loop
    assert loop["success_rate"] == 1.0 and loop["trigger_latency_ms_median"] == 360.0
    report = (out / "report.md").read_text()
    assert "The issue's targets beside the figures" in report and "| pass |" in report
    for png in ("success_by_trigger.png", "completion_times.png", "trigger_latency.png",
                "faults_beside_clean.png"):
        assert (out / png).stat().st_size > 1000
    # Resume: the finished runs are not run again; the one that raised is tried again, and
    # so is one whose file was damaged.
    (out / "runs" / "powdered_drink__seed0__recogniser__none.json").write_text("{")
    again = FakeLoop()
    loop_eval(out, scenarios="powdered_drink", seeds=2, triggers="dwell,recogniser",
              faults="none,offset", runner=again, progress=False)
    assert sorted(again.calls) == ["powdered_drink__seed0__recogniser__none",
                                   "powdered_drink__seed1__dwell__none"]


def test_the_report_sets_the_operator_eye_movements_beside_the_corpus(tmp_path, tiny_corpus):
    out = tmp_path / "b"
    loop_eval(out, scenarios="powdered_drink", seeds=1, triggers="recogniser",
              runner=FakeLoop(), progress=False, corpus_dir=tiny_corpus)
    report = (out / "report.md").read_text()
    assert "| fixation_duration_s_median |" in report
    assert (out / "corpus_eye_movements.json").is_file()
    row = next(line for line in report.splitlines() if line.startswith("| valid_fraction |"))
    assert not math.isnan(float(row.split("|")[3]))  # the corpus's figure is there
    # The figures are kept in loop.json too (the samples need not be kept).
    eye = json.loads((out / "loop.json").read_text())["eye_movements"]
    assert eye["runs"] == 2 and eye["beside"]["valid_fraction"]["corpus"] > 0.5


def test_bad_options_are_refused_before_any_run(tmp_path, capsys):
    fake = FakeLoop()
    with pytest.raises(UsageError, match="--seeds 0"):
        loop_eval(tmp_path / "x", seeds=0, runner=fake)
    with pytest.raises(UsageError, match="'kitchen'"):
        loop_eval(tmp_path / "x", scenarios="kitchen", runner=fake)
    with pytest.raises(UsageError, match="--triggers"):
        loop_eval(tmp_path / "x", triggers="gaze", runner=fake)
    assert fake.calls == [] and not (tmp_path / "x").exists()
    assert cli.main(["loop-eval", "--out", str(tmp_path / "y"), "--faults", "fog"]) == 2
    assert "fog" in capsys.readouterr().err


def test_the_recogniser_s_model_is_part_of_a_finished_run(tmp_path):
    """--model: the recogniser's runs go to the runner with it and name it; a battery asked
    with another model runs them again (the other triggers' runs stay)."""
    from gaze_autonomy.recognition.predict import default_loop_model_dir

    class ModelLoop(FakeLoop):
        def __call__(self, job, max_time_s, model_dir=None):
            r, samples = super().__call__(job, max_time_s)
            if job.trigger == "recogniser":
                r.model = str(model_dir or default_loop_model_dir())
            self.models = getattr(self, "models", []) + [model_dir]
            return r, samples

    out, other = tmp_path / "battery", tmp_path / "elsewhere"
    first = ModelLoop()
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=first,
              progress=False)
    assert first.calls == ["powdered_drink__seed0__intent__none",
                           "powdered_drink__seed0__recogniser__none"]
    assert first.models == [None, None]
    from gaze_autonomy.loop.battery import run_battery

    again = ModelLoop()
    jobs = [Job("powdered_drink", 0, "intent"), Job("powdered_drink", 0, "recogniser")]
    run_battery(out, jobs, runner=again, progress=False, model_dir=other)
    assert again.calls == ["powdered_drink__seed0__recogniser__none"]
    assert again.models == [other]
    same = ModelLoop()
    run_battery(out, jobs, runner=same, progress=False, model_dir=other)
    assert same.calls == []


def test_a_refused_trigger_is_not_an_execution():
    """A trigger whose plan the executor refused (nothing held, say) moved nothing: not a
    wrong execution, not an idle false trigger; counted as refused."""
    refused = LoopEvent(2.0, "trigger", "manipulate", "pitcher", correct=False,
                        latency_ms=900.0, outcome="refused")
    idle_refused = LoopEvent(3.0, "trigger", "reach", "mug", correct=False, during_idle=True,
                             outcome="refused")
    r = run(events=[trig(1.0), trig(1.5, correct=False), refused, idle_refused])
    assert r.wrong_triggers == 1 and r.false_triggers_idle == 0
    f = figures(judge_runs([r]))
    assert f["executions"] == 2 and f["wrong_trigger_count"] == 1
    assert f["refused_triggers"] == 2 and f["false_triggers_idle"] == 0


def test_the_idle_condition_measures_midas_touch_and_is_not_judged():
    clean = run(trigger="recogniser", idle_s=0.0)
    idle = run(trigger="recogniser", faults=("idle",), completed=False, idle_s=120.0,
               events=[trig(5.0, correct=False, idle=True), trig(50.0)])
    intent = run(trigger="intent")
    summary = summarize([intent, clean, idle])
    entry = next(e for e in summary["runs"] if e["condition"] == "idle")
    assert entry["success"] is None
    assert summary["success_rate"] == 1.0 and summary["judged"] == 1  # the clean run alone
    assert summary["idle_min"] == 2.0 and summary["false_triggers_per_min_idle"] == 0.5
    assert summary["by_trigger"]["recogniser"]["false_triggers_idle"] == 1
    assert ("idle",) in parse_fault_conditions("all")


def test_the_idle_condition_s_operator_idles_before_every_primitive():
    from gaze_autonomy.loop.battery import IDLE_RUN_S, idle_operator_config

    config = idle_operator_config()
    config.validate()
    assert config.idle_probability == 1.0 and IDLE_RUN_S >= 120.0


def test_an_executor_config_is_part_of_a_finished_run(tmp_path):
    """--executor-config: every run goes to the runner with it and records it; a battery
    asked with another config (or none) runs them all again; a bad file is refused first."""
    from gaze_autonomy.autonomy.config import DEFAULT_EXECUTOR_CONFIG

    class ConfigLoop(FakeLoop):
        def __call__(self, job, max_time_s, executor_config=None):
            self.configs = getattr(self, "configs", []) + [executor_config]
            return super().__call__(job, max_time_s)

    confirm = tmp_path / "confirm.yaml"
    confirm.write_text(DEFAULT_EXECUTOR_CONFIG.read_text().replace(
        "confirm_required: false", "confirm_required: true"))
    out = tmp_path / "battery"
    first = ConfigLoop()
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=first,
              progress=False, executor_config=confirm)
    assert first.configs == [confirm, confirm]
    run = json.loads((out / "runs" / "powdered_drink__seed0__recogniser__none.json").read_text())
    assert run["battery"]["executor_config"] == str(confirm.resolve())  # outside the checkout
    assert "--executor-config" in json.loads((out / "loop.json").read_text())["command"]
    same = ConfigLoop()
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=same,
              progress=False, executor_config=confirm)
    assert same.calls == []
    plain = ConfigLoop()
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=plain,
              progress=False)
    assert len(plain.calls) == 2 and plain.configs == [None, None]
    bad = tmp_path / "bad.yaml"
    bad.write_text("threshold: 7\n")
    with pytest.raises(ConfigError, match="threshold"):
        loop_eval(tmp_path / "z", runner=FakeLoop(), executor_config=bad)
    assert not (tmp_path / "z").exists()


def test_a_battery_records_the_checkout_s_files_by_paths_relative_to_it(tmp_path):
    """The shipped executor config and the loop's model are recorded relative to the checkout
    (a battery run in a worktree since removed is read again from any clone); a finished
    run that recorded them absolute in this checkout still counts."""
    from gaze_autonomy.autonomy.config import DEFAULT_EXECUTOR_CONFIG
    from gaze_autonomy.packages import portable_path, source_root
    from gaze_autonomy.recognition.predict import default_loop_model_dir

    assert portable_path(DEFAULT_EXECUTOR_CONFIG) == (
        "gaze_autonomy/autonomy/config/executor.yaml")
    model = portable_path(default_loop_model_dir())  # models/recogniser_loop in a checkout
    assert not Path(model).is_absolute() and (source_root() / model).resolve() == (
        default_loop_model_dir().resolve())
    assert portable_path(tmp_path) == str(tmp_path.resolve())  # outside: absolute

    class ModelLoop(FakeLoop):
        def __call__(self, job, max_time_s, executor_config=None):
            r, samples = super().__call__(job, max_time_s)
            if job.trigger == "recogniser":
                r.model = portable_path(default_loop_model_dir())
            return r, samples

    out = tmp_path / "battery"
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=ModelLoop(),
              progress=False, executor_config=DEFAULT_EXECUTOR_CONFIG)
    path = out / "runs" / "powdered_drink__seed0__recogniser__none.json"
    run = json.loads(path.read_text())
    assert run["battery"]["executor_config"] == "gaze_autonomy/autonomy/config/executor.yaml"
    assert run["model"] == model
    again = ModelLoop()
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=again,
              progress=False, executor_config=DEFAULT_EXECUTOR_CONFIG)
    assert again.calls == []
    # An older run's absolute paths in this checkout: the same files.
    run["battery"]["executor_config"] = str(source_root() / run["battery"]["executor_config"])
    run["model"] = str(default_loop_model_dir().resolve())
    path.write_text(json.dumps(run))
    older = ModelLoop()
    loop_eval(out, scenarios="powdered_drink", triggers="recogniser", runner=older,
              progress=False, executor_config=DEFAULT_EXECUTOR_CONFIG)
    assert older.calls == []
