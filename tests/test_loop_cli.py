"""`gaze-autonomy simulate`: a short closed-loop run, its summary, run record and recording."""

import json

from gaze_autonomy import cli
from gaze_autonomy.loop.records import LoopRun


def test_simulate_writes_the_run_record_and_a_captioned_recording(tmp_path, capsys):
    out, record = tmp_path / "run.json", tmp_path / "run.html"
    status = cli.main(["simulate", "--scenario", "powdered_drink", "--trigger", "intent",
                       "--max-time", "1.5", "--threshold", "0.55", "--out", str(out),
                       "--record", str(record)])
    assert status == 0
    printed = capsys.readouterr().out
    assert "powdered_drink (trigger intent, operator seed 0): not completed" in printed
    assert "triggers 0 (0 the intended pair, 0 wrong" in printed  # its go time is ~1.7 s
    run = LoopRun.from_json(json.loads(out.read_text()))
    assert run.n_primitives == 21 and run.primitives_done == 0 and run.time_s == 1.5
    assert [(e.verb, e.target) for e in run.events if e.kind == "intent_onset"] == [
        ("reach", "pitcher_lid")]
    page = record.read_text()
    assert "loop-caption" in page and "person wants: reach pitcher_lid" in page


def test_simulate_refuses_a_bad_threshold_and_an_unknown_activity(tmp_path, capsys):
    assert cli.main(["simulate", "--scenario", "powdered_drink", "--threshold", "1.5"]) == 2
    assert "not a probability" in capsys.readouterr().err
    assert cli.main(["simulate", "--scenario", "kettle", "--max-time", "1"]) == 2


def test_simulate_passes_the_executor_config_and_the_confirm_to_the_run(tmp_path, monkeypatch):
    import gaze_autonomy.loop.run as run_module
    from gaze_autonomy.loop.commands import simulate

    seen = {}
    monkeypatch.setattr(run_module, "run_loop",
                        lambda *a, executor_config=None, **k: seen.setdefault("c", executor_config))
    config = tmp_path / "executor.yaml"
    config.write_text("threshold: 0.7\ndwell_s: 0.5\n")
    simulate("powdered_drink", executor_config=config, confirm=True)
    assert (seen["c"].threshold, seen["c"].dwell_s, seen["c"].confirm_required) == (0.7, 0.5, True)
    seen.clear()
    simulate("powdered_drink", executor_config=config, threshold=0.55)
    assert (seen["c"].threshold, seen["c"].confirm_required) == (0.55, False)


def test_simulate_refuses_a_bad_executor_config_naming_the_file_and_the_key(tmp_path, capsys):
    config = tmp_path / "executor.yaml"
    config.write_text("threshold: 1.5\n")
    assert cli.main(["simulate", "--scenario", "powdered_drink", "--executor-config",
                     str(config), "--max-time", "1"]) == 2
    err = capsys.readouterr().err
    assert str(config) in err and "threshold" in err and "(0, 1]" in err
