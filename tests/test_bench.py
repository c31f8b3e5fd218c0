"""``gaze-autonomy bench``: the command writes one JSON object of the DESIGN.md figure names.

A smoke run of the quick gaze benchmarks only: the numbers are not checked against targets
(benchmarks are never timed tests), only that each named figure is measured.
"""

import json
import math

from gaze_autonomy.cli import main


def test_quick_gaze_bench_writes_its_named_figures(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "gaze", "--quick", "--out", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert json.loads(capsys.readouterr().out) == figures
    for name in ("gaze_step_us_p50", "gaze_step_us_p99", "gaze_batch_s"):
        assert math.isfinite(figures[name]) and figures[name] > 0, name
    assert figures["gaze_step_us_p99"] >= figures["gaze_step_us_p50"]
    assert not {"sim_realtime_factor", "generate_corpus_s"} & set(figures)  # --only gaze
    assert set(figures["machine"]) == {"python", "platform"}



def test_quick_recognition_bench_times_the_pipeline_beside_plain_torch(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "recognition", "--quick", "--out", str(out)]) == 0
    capsys.readouterr()
    figures = json.loads(out.read_text())
    for name in ("pipeline_step_us_p50", "pipeline_step_us_p99", "recogniser_step_us_p50",
                 "recogniser_step_us_p99", "torch_call_us_p50", "train_windows_per_s",
                 "train_windows_per_cpu_s", "loso_fold_s"):
        assert math.isfinite(figures[name]) and figures[name] > 0, name
    # The whole step holds the recogniser's update, which holds the network's call.
    assert figures["pipeline_step_us_p50"] > figures["recogniser_step_us_p50"]
    assert figures["recogniser_bench_steps"] > 500
