"""`loop-eval` on the real loop: one activity, one seed, the intent trigger, a short time cap."""

import json

import numpy as np

from gaze_autonomy import cli


def test_loop_eval_runs_one_activity_one_seed_with_the_intent_trigger(tmp_path):
    out = tmp_path / "battery"
    status = cli.main(["loop-eval", "--scenarios", "powdered_drink", "--seeds", "1",
                       "--triggers", "intent", "--max-time-s", "2.5", "--out", str(out),
                       "--quiet"])
    assert status == 0
    run = json.loads((out / "runs" / "powdered_drink__seed0__intent__none.json").read_text())
    assert run["trigger"] == "intent" and run["time_s"] == 2.5 and not run["completed"]
    kinds = [e["kind"] for e in run["events"]]
    # The operator starts intending the first reach, and the intent trigger fires it.
    assert kinds[0] == "intent_onset"
    trigger = next(e for e in run["events"] if e["kind"] == "trigger")
    assert trigger["correct"] and 0 < trigger["latency_ms"] < 3000
    with np.load(out / "samples" / "powdered_drink__seed0__intent__none.npz") as z:
        n = len(z["t_s"])
        assert 145 <= n <= 151 and z["uv_px"].shape == (n, 2)
    loop = json.loads((out / "loop.json").read_text())
    assert loop["by_trigger"]["intent"]["n_runs"] == 1
    assert loop["by_trigger"]["intent"]["success_rate"] == 0.0  # not completed in 2.5 s
    assert "recogniser" not in loop["by_trigger"]
    assert (out / "report.md").is_file()
