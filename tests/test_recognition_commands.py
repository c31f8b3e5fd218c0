"""gaze-autonomy train and predict, end to end on a tiny corpus."""

import csv
import json

from gaze_autonomy.cli import EXIT_REFUSED, main


def test_train_then_predict_writes_a_run_and_one_row_per_gaze_sample(tiny_corpus, tmp_path):
    run = tmp_path / "run"
    code = main(["train", "--data", str(tiny_corpus), "--activities", "powdered_drink",
                 "--subjects", "s01", "--epochs", "1", "--window", "20",
                 "--features", "HO,GOA,GOAS", "--out", str(run)])
    assert code == 0
    card = json.loads((run / "card.json").read_text())
    assert card["feature_config"]["features"] == ["HO", "GOA", "GOAS"]
    assert card["feature_config"]["window_steps"] == 20
    assert card["command"] == (
        f"gaze-autonomy train --data {tiny_corpus} --activities powdered_drink "
        f"--features HO,GOA,GOAS --window 20 --epochs 1 --seed 0 --subjects s01 --out {run}"
    )
    assert card["metrics"]["subjects"] == ["s01"]
    assert (run / "loss.png").stat().st_size > 1000
    trial = sorted(tiny_corpus.glob("s02_*"))[0]
    out = tmp_path / "pred.csv"
    assert main(["predict", str(trial), "--model", str(run), "--out", str(out)]) == 0
    rows = list(csv.DictReader(out.open()))
    gaze_rows = (trial / "gaze.csv").read_text().count("\n") - 1
    assert len(rows) == gaze_rows
    assert list(rows[0])[:5] == ["t", "valid", "verb", "target", "confidence"]
    assert {"p_verb:reach", "p_target:support_surface", "label_verb", "label_target"} <= set(
        rows[0])
    assert rows[0]["valid"] == "0" and rows[0]["verb"] == ""  # no window yet
    predicted = [r for r in rows if r["valid"] == "1"]
    assert len(predicted) > 0.8 * len(rows)
    objects = {"pitcher", "pitcher_lid", "mug", "spoon", "table"}
    assert {r["target"] for r in predicted} <= objects
    assert {r["verb"] for r in predicted} <= {"reach", "move", "set_down", "manipulate"}


def test_predict_without_a_model_says_how_to_get_one(tiny_corpus, tmp_path, capsys):
    trial = sorted(tiny_corpus.glob("s02_*"))[0]
    code = main(["predict", str(trial), "--model", str(tmp_path / "none"),
                 "--out", str(tmp_path / "p.csv")])
    assert code == EXIT_REFUSED
    assert "no recogniser at" in capsys.readouterr().err
