"""The offline protocol: fold planning, resumable fold files, and one tiny end-to-end `evaluate`.

The end-to-end runs use a 2-subject, 1-trial corpus of Activities 1 and 2 generated here, two
folds, one epoch and a 10-step window: they check the plumbing and the report's shape, not the
scores.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from gaze_autonomy.errors import EvaluationError
from gaze_autonomy.evaluation.offline import (
    ALL_FEATURES,
    NO_GOA_FEATURES,
    FoldSpec,
    ProtocolConfig,
    TrialInfo,
    choose_subjects,
    decode,
    encode,
    evaluate,
    fold_done,
    fold_path,
    plan_folds,
    run_folds,
    scan_data,
)


def _data(
    subjects=("s01", "s02", "s03"),
    activities=("powdered_drink", "instant_coffee", "cleaning_sponge"),
):
    return [TrialInfo(Path(f"/x/{s}_{a}"), s, a, f"{s}{a}") for s in subjects for a in activities]


def test_sequences_are_stored_one_character_a_step():
    codes = np.array([-1, 0, 3, 9, 10, 35, -1])
    assert encode(codes) == "-039az-"
    np.testing.assert_array_equal(decode(encode(codes)), codes)
    with pytest.raises(EvaluationError):
        encode(np.array([36]))
    with pytest.raises(EvaluationError):
        decode("0!")


def test_held_out_subjects_spread_over_the_sorted_subjects():
    subjects = [f"s{i:02d}" for i in range(10, 0, -1)]
    assert choose_subjects(subjects, 10) == sorted(subjects)
    assert choose_subjects(subjects, 2) == ["s01", "s06"]
    assert choose_subjects(subjects, 3) == ["s01", "s04", "s07"]


def test_table2_trains_two_activities_and_tests_each_model_on_all_three():
    plan = plan_folds(ProtocolConfig(protocols=("table2",), folds=2), _data())
    assert [(p, s.train_activity, s.test_subject) for p, s in plan] == [
        ("table2", "powdered_drink", "s01"),
        ("table2", "powdered_drink", "s02"),
        ("table2", "instant_coffee", "s01"),
        ("table2", "instant_coffee", "s02"),
    ]
    for _, s in plan:
        assert s.test_activities == ("powdered_drink", "instant_coffee", "cleaning_sponge")
        assert s.features == ALL_FEATURES and s.window_steps == 75 and s.epochs == 20


def test_figure_8_folds_run_right_after_table_2s_first_activity():
    plan = plan_folds(ProtocolConfig(protocols=("table2", "latency"), folds=1), _data())
    assert [(s.train_activity, s.features) for _, s in plan] == [
        ("powdered_drink", ALL_FEATURES),
        ("powdered_drink", NO_GOA_FEATURES),
        ("instant_coffee", ALL_FEATURES),
    ]


def test_folds_shared_by_protocols_run_once_testing_the_union():
    cfg = ProtocolConfig(
        protocols=("table2", "latency", "ablation", "window"), folds=1, windows=(5, 75)
    )
    plan = plan_folds(cfg, _data())
    keys = [json.dumps(s.training_key(), sort_keys=True) for _, s in plan]
    assert len(keys) == len(set(keys))
    act1_all = [
        s
        for _, s in plan
        if s.train_activity == "powdered_drink"
        and s.features == ALL_FEATURES
        and s.window_steps == 75
    ]
    assert len(act1_all) == 1 and len(act1_all[0].test_activities) == 3
    # table2 (2 models), latency adds HO+GO, ablation adds 4 more sets, window adds w = 5.
    assert len(plan) == 2 + 1 + 4 + 1
    assert any(s.features == NO_GOA_FEATURES for _, s in plan)


def test_unknown_protocols_activities_and_single_subjects_are_refused():
    with pytest.raises(EvaluationError, match="ablation"):
        plan_folds(ProtocolConfig(protocols=("tabel2",)), _data())
    with pytest.raises(EvaluationError, match="paper's are 1, 2, 3"):
        plan_folds(ProtocolConfig(train_activities=("4",)), _data())
    with pytest.raises(EvaluationError, match="at least two"):
        plan_folds(ProtocolConfig(protocols=("table2",)), _data(subjects=("s01",)))
    with pytest.raises(EvaluationError, match="^corpus/: no trial of activity 'cleaning_sponge'"):
        plan_folds(ProtocolConfig(), _data(activities=("powdered_drink", "instant_coffee")),
                   where="corpus/")


def test_a_fold_is_done_only_with_every_test_activity_on_the_current_data(tmp_path):
    data = _data()
    spec = FoldSpec("powdered_drink", "s01", test_activities=("powdered_drink",))
    path = fold_path(tmp_path, spec, data)
    assert path.parent.name == "HO+GO+GOA+GOAS-w75" and path.name.startswith("s01-")
    from gaze_autonomy.evaluation.offline import test_fingerprint

    result = {
        "tests": {
            "powdered_drink": {"data_fingerprint": test_fingerprint(data, "powdered_drink", "s01")}
        }
    }
    assert fold_done(result, spec, data)
    assert not fold_done(
        result, FoldSpec("powdered_drink", "s01", test_activities=("instant_coffee",)), data
    )
    changed = [TrialInfo(t.folder, t.subject, t.activity, t.fingerprint + "!") for t in data]
    assert not fold_done(result, spec, changed)
    # Another training set (one trial changed) is another fold file.
    assert fold_path(tmp_path, spec, changed) != path


def test_the_data_fingerprint_ignores_provenance_in_meta_extra(tmp_path):
    from gaze_autonomy.evaluation.offline import content_fingerprint

    (tmp_path / "gaze.csv").write_text("t,u,v,confidence\n0,1,2,1\n")
    meta = {"subject": "s01", "activity": "powdered_drink", "extra": {"generator": {"version": 1}}}
    first = content_fingerprint(tmp_path, meta)
    assert content_fingerprint(tmp_path, {**meta, "extra": {"generator": {"version": 2}}}) == first
    assert content_fingerprint(tmp_path, {**meta, "subject": "s02"}) != first
    (tmp_path / "gaze.csv").write_text("t,u,v,confidence\n0,1,3,1\n")
    assert content_fingerprint(tmp_path, meta) != first


def test_the_data_fingerprint_is_the_same_for_the_same_data_written_on_another_machine(tmp_path):
    """The last bits of a number differ between CPUs (a corpus regenerated on a new machine:
    every committed fold looked undone); a change of the data does not hide in them."""
    from gaze_autonomy.evaluation.offline import content_fingerprint

    x = 312.64245531381255
    meta = {"subject": "s01", "objects": [{"name": "mug", "center_of_mass": [0.0053, 7e-18]}]}

    def fingerprint(u, body="head", com=7e-18, y=-0.0):
        (tmp_path / "gaze.csv").write_text(
            f"t,u,v,confidence\n0.0,{u!r},87.5,0.93\n0.0167,,,0.0\n")  # a blink: no gaze
        (tmp_path / "poses.csv").write_text(
            f"t,body,x,y,z,qw,qx,qy,qz\n0.0,{body},0.1,{y!r},0.7,1.0,0.0,0.0,0.0\n")
        (tmp_path / "labels.csv").write_text(
            "t_start,t_end,hand,verb,target,held,subverb\n1.08,1.82,right,reach,mug,,\n")
        m = {**meta, "objects": [{"name": "mug", "center_of_mass": [0.0053, com]}]}
        return content_fingerprint(tmp_path, m)

    first = fingerprint(x)
    assert fingerprint(float(np.nextafter(x, np.inf))) == first  # one ulp
    assert fingerprint(x, com=-3e-18, y=0.0) == first  # noise about zero, and its sign
    assert fingerprint(x + 1e-4) != first  # 0.1 mpx
    assert fingerprint(x, body="left_hand") != first
    assert fingerprint(x, com=1e-6) != first


# --- end to end on a tiny generated corpus -----------------------------------------------------


@pytest.fixture(scope="module")
def tiny_corpus(tmp_path_factory) -> Path:
    from gaze_autonomy.human.generator import generate_corpus

    out = tmp_path_factory.mktemp("corpus")
    generate_corpus(
        out,
        subjects=2,
        trials=1,
        activities=["powdered_drink", "instant_coffee"],
        seed=0,
        processes=1,
        truth=False,
        progress=False,
    )
    return out


@pytest.fixture(scope="module")
def feature_cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("features")


TINY = dict(
    protocols=("table2", "latency"),
    train_activities=("1",),
    test_activities=("1", "2"),
    folds=2,
    epochs=1,
    window_steps=10,
)


def test_evaluate_end_to_end_writes_the_report_and_a_rerun_skips_finished_folds(
    tiny_corpus, feature_cache, tmp_path
):
    report_dir = tmp_path / "report"
    report = evaluate(
        tiny_corpus,
        report_dir,
        ProtocolConfig(**TINY),
        processes=1,
        cache_dir=feature_cache,
        progress=False,
        command="gaze-autonomy evaluate ...",
    )
    # Two held-out subjects, all features and HO+GO: four folds.
    assert report["folds_done"] == 4 and report["folds_planned"] == 4
    folds = sorted((report_dir / "folds").rglob("*.json"))
    assert len(folds) == 4
    assert set(report["accuracy"]) == {"verb", "target"}
    for which in ("verb", "target"):
        f1 = report["f1"][which]
        assert set(f1) == {"per_class", "weighted", "macro"}
        n = len(report["confusion"][which]["classes"])
        assert np.asarray(report["confusion"][which]["confusion"]).shape == (n, n)
        assert "all" in report["latency_ms"][which]
    assert set(report["table2"]) == {"1->1", "1->2"}
    assert report["table2"]["1->1"]["folds"] == ["s01", "s02"]
    assert "verb" in report["latency_comparison"]
    assert set(report["segments"]["verb"]) == {"edit", "f1@10", "f1@25", "f1@50"}
    assert report["earliness"]["reaches"] > 0
    for name in ("report.json", "report.md", "fig5_confusion.png", "fig8_latency.png"):
        assert (report_dir / name).is_file(), name
    md = (report_dir / "report.md").read_text()
    assert "Table 2" in md and "/ 74.8" in md  # the paper's 1->1 reach F1 beside ours
    # The fold holds per-step sequences as long as its trials.
    fold = json.loads(folds[0].read_text())
    trial = next(iter(fold["tests"].values()))["trials"][0]
    assert len(trial["verb_pred"]) == len(trial["verb_true"]) == trial["steps"]
    assert fold["fold_s"] > 0 and fold["train"]["train_windows_per_s"] > 0

    stamps = {p: p.stat().st_mtime_ns for p in folds}
    done = run_folds(
        [s for _, s in plan_folds(ProtocolConfig(**TINY), scan_data(tiny_corpus))],
        tiny_corpus,
        report_dir,
        scan_data(tiny_corpus),
        processes=1,
        progress=False,
    )
    assert len(done.skipped) == 4 and not done.ran
    assert {p: p.stat().st_mtime_ns for p in folds} == stamps

    # A sweep's report over the same folder keeps Table 2 and Figure 8 whole: its own plan
    # (six feature sets, one held-out subject) has two of its folds among the four, and the
    # report draws on all four (it had rebuilt Table 2 from the sweep's one subject).
    sweep = evaluate(tiny_corpus, report_dir,
                     ProtocolConfig(**{**TINY, "protocols": ("ablation",), "sweep_folds": 1}),
                     run=False, progress=False)
    assert (sweep["folds_done"], sweep["folds_planned"], sweep["folds_in_report"]) == (2, 6, 4)
    assert sweep["table2"]["1->1"]["folds"] == ["s01", "s02"]
    assert set(sweep["ablation"]) == {"HO+GO+GOA+GOAS", "HO+GO"}
    assert sweep["ablation"]["HO+GO"]["folds"] == ["s01"]
    assert "2 of 6 planned folds finished; the report draws on all 4" in (
        report_dir / "report.md").read_text()


def test_folds_run_as_ray_tasks_on_a_local_ray(tiny_corpus, feature_cache, tmp_path):
    ray = pytest.importorskip("ray")
    cfg = ProtocolConfig(
        protocols=("table2",),
        train_activities=("1",),
        test_activities=("1",),
        folds=2,
        epochs=1,
        window_steps=10,
    )
    data = scan_data(tiny_corpus)
    specs = [s for _, s in plan_folds(cfg, data)]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        done = run_folds(
            specs,
            tiny_corpus,
            tmp_path,
            data,
            ray_address="auto",
            cache_dir=feature_cache,
            progress=False,
        )
    finally:
        ray.shutdown()
    assert len(done.ran) == 2
    for spec in specs:
        result = json.loads(fold_path(tmp_path, spec, data).read_text())
        assert result["spec"]["test_subject"] == spec.test_subject
        assert result["tests"]["powdered_drink"]["trials"]


def test_the_evaluate_command_rebuilds_a_report_and_refuses_unknown_protocols(
    tiny_corpus, tmp_path, capsys
):
    from gaze_autonomy.cli import main

    out = tmp_path / "report"
    args = [
        "evaluate",
        "--data",
        str(tiny_corpus),
        "--out",
        str(out),
        "--train-activity",
        "1",
        "--test-activity",
        "1",
        "--folds",
        "2",
    ]
    assert main([*args, "--report-only", "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["folds_done"] == 0 and report["folds_planned"] == 4  # 2 subjects × (all, HO+GO)
    assert (
        "--folds 2" in report["command"]
        and "0 of 4 planned folds" in (out / "report.md").read_text()
    )
    assert main([*args, "--protocol", "tabel2"]) == 2
    assert "tabel2" in capsys.readouterr().err
