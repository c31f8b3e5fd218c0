"""The operator's eye-movement statistics: the corpus's detector on the operator's pixels."""

import numpy as np
import pytest

from gaze_autonomy.evaluation.operator_stats import (
    intent_leads_s,
    operator_beside_corpus,
    operator_eye_movements,
)


@pytest.fixture(scope="module")
def run():
    from gaze_autonomy.human.generator import plan_trial
    from gaze_autonomy.human.operator_world import run_operator_on_plan

    return run_operator_on_plan(plan_trial("instant_coffee", 1, 1, seed=0), seed=2, duration_s=12)


def test_the_detector_finds_fixations_saccades_and_blinks_in_the_operators_gaze(run):
    stats = operator_eye_movements([run])
    assert stats["runs"] == 1 and stats["recorded_s"] == pytest.approx(12.0, abs=0.05)
    # Fixations of a few hundred ms (Land et al. 1999: ~0.47 s in tasks), task-sized saccades,
    # a tracker that loses a few percent of the samples, as in the corpus.
    assert 0.2 < stats["fixation_duration_s"]["mean"] < 0.8
    assert 2.0 < stats["saccade_amplitude_deg"]["median"] < 25.0
    assert 0.9 < stats["valid_fraction"] < 1.0
    # The modelled lead: go time after the eyes land on each intent's target (0.05-1.3 s).
    leads = intent_leads_s(run)
    assert len(leads) >= 3 and all(0.0 < x <= 1.3 + 1e-9 for x in leads)


def test_the_comparison_sets_each_figure_beside_the_corpus(run):
    stats = operator_eye_movements([run])
    table = operator_beside_corpus(stats, stats)
    assert (
        table["fixation_duration_s_median"]["operator"]
        == table["fixation_duration_s_median"]["corpus"]
    )
    assert np.isfinite(table["blink_rate_per_min"]["operator"])


def test_the_operator_stats_command(tmp_path, capsys):
    import json

    from gaze_autonomy.cli import main
    from gaze_autonomy.human.generator import generate_corpus

    corpus = tmp_path / "corpus"
    generate_corpus(corpus, subjects=1, trials=1, activities="powdered_drink", progress=False,
                    processes=1)
    out = tmp_path / "op.json"
    args = ["operator-stats", "--activities", "powdered_drink", "--operators", "1",
            "--duration", "4", "--corpus", str(corpus), "--out", str(out)]
    assert main(args) == 0
    result = json.loads(out.read_text())
    assert result["compared"]["valid_fraction"]["corpus"] > 0.9
    assert result["operator_eye_movements"]["recorded_s"] == pytest.approx(4.0, abs=0.05)
    assert "fixation_duration_s_median" in capsys.readouterr().out
    assert main(["operator-stats", "--operators", "0", "--out", str(out)]) == 2
