"""The corpus generator: deterministic bytes, valid recording@1 folders, truth kept aside."""

import json
from pathlib import Path

import numpy as np
import pytest

from gaze_autonomy.cli import main
from gaze_autonomy.errors import ActivityError
from gaze_autonomy.human.generator import (
    TRUTH_DIR,
    TRUTH_SUBJECT_FILE,
    generate_corpus,
    plan_trial,
    read_truth,
    trial_recording,
)
from gaze_autonomy.recording.io import read_recording, validate_recording


def folder_bytes(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus")
    return generate_corpus(
        out, subjects=1, trials=1, activities="all", seed=3, progress=False, processes=1
    )


def test_every_trial_is_a_valid_recording(corpus):
    assert [p.name for p in corpus] == [
        "s01_cleaning_sponge_t1",
        "s01_instant_coffee_t1",
        "s01_powdered_drink_t1",
    ]
    for folder in corpus:
        rec = validate_recording(folder)
        assert rec.meta.gaze_rate_hz == 60.0 and rec.meta.pose_rate_hz == 100.0
        assert set(rec.poses) == {
            "head",
            "left_hand",
            "right_hand",
            *(o.name for o in rec.meta.objects),
        }
        assert rec.labels and {s.verb for s in rec.labels} == {
            "reach",
            "move",
            "set_down",
            "manipulate",
        }
        # Pixels only: what the lab has. The truth sits in its own folder, which the reader
        # ignores (the recording reads the same without it).
        assert (folder / TRUTH_DIR / "gaze_truth.csv").is_file()
        assert rec.meta.extra["generator"]["seed"] == 3
        # The subject's true parameters are truth too: meta.json holds none of them.
        subject = json.loads((folder / TRUTH_DIR / TRUTH_SUBJECT_FILE).read_text())
        assert {"bias_deg", "gaze_lead_s", "precision_deg", "blink_rate_per_min"} <= set(subject)
        meta_text = (folder / "meta.json").read_text()
        hidden = set(subject) - {"subject", "dominant_hand"}  # these two a lab does know
        assert not [key for key in hidden if f'"{key}"' in meta_text]


def test_same_seed_same_bytes_whatever_subset_or_processes(corpus, tmp_path):
    again = generate_corpus(
        tmp_path,
        subjects=1,
        trials=1,
        activities="powdered_drink,cleaning_sponge",
        seed=3,
        progress=False,
        processes=2,
    )
    by_name = {p.name: p for p in corpus}
    for folder in again:
        assert folder_bytes(folder) == folder_bytes(by_name[folder.name])
    other = generate_corpus(
        tmp_path / "seed4",
        subjects=1,
        trials=1,
        activities="powdered_drink",
        seed=4,
        progress=False,
    )
    assert folder_bytes(other[0]) != folder_bytes(by_name[other[0].name])


def test_trials_differ_and_subjects_are_themselves():
    a, b = plan_trial("instant_coffee", 0, 1, 0), plan_trial("instant_coffee", 0, 2, 0)
    assert a.subject == b.subject
    assert a.t_end_s != b.t_end_s


def test_the_truth_side_file_matches_the_plan(corpus):
    folder = next(p for p in corpus if "powdered" in p.name)
    truth = read_truth(folder)
    plan = plan_trial("powdered_drink", 0, 1, 3)
    t = plan.gaze_times()
    assert np.allclose(truth["t"], t, atol=1e-4)
    g = plan.true_gaze(t)
    assert np.allclose(
        np.stack([truth["dir_x"], truth["dir_y"], truth["dir_z"]], 1), g.dir_W, atol=1e-5
    )
    rec = read_recording(folder)
    # The recorded pixels are not the ideal ones: the tracker's errors are in them.
    ok = np.isfinite(rec.gaze.uv_px[:, 0]) & np.isfinite(truth["u_ideal"])
    px = np.hypot(
        rec.gaze.uv_px[ok, 0] - truth["u_ideal"][ok], rec.gaze.uv_px[ok, 1] - truth["v_ideal"][ok]
    )
    assert 3.0 < np.median(px) < 40.0  # ~0.5-4 deg at 500 px/rad
    assert set(truth["event"]) >= {"fixation", "saccade", "blink"}


def test_online_sampling_matches_the_recording():
    plan = plan_trial("cleaning_sponge", 4, 2, 0)
    rec = trial_recording(plan)
    for k in (0, 611, 1200, len(rec.gaze) - 1):
        one = plan.sample(rec.gaze.t_s[k])
        assert np.allclose(one.uv_px[0], rec.gaze.uv_px[k], equal_nan=True)
        assert one.confidence[0] == rec.gaze.confidence[k]
    # Against the objects' actual poses (the closed loop): moving the mug moves the gaze
    # whenever the person looks at the mug.
    t = plan.gaze_times()
    on_mug = np.flatnonzero(plan.fixations.body[plan.true_gaze(t).fixation] == "mug")
    k = on_mug[len(on_mug) // 2]
    p, q = plan.hands.body_pose("mug", t[k : k + 1])
    moved = plan.sample(t[k], object_poses={"mug": (p[0] + [0.05, 0.0, 0.0], q[0])})
    base = plan.sample(t[k])
    assert np.hypot(*(moved.uv_px[0] - base.uv_px[0])) > 5.0 or not np.isfinite(base.uv_px[0, 0])


def test_the_generate_command(tmp_path, capsys):
    out = tmp_path / "c"
    assert (
        main(
            [
                "generate",
                "--out",
                str(out),
                "--subjects",
                "1",
                "--trials",
                "1",
                "--activities",
                "instant_coffee",
                "--no-truth",
            ]
        )
        == 0
    )
    assert "wrote 1 recording@1 folders" in capsys.readouterr().out
    folder = out / "s01_instant_coffee_t1"
    validate_recording(folder)
    assert not (folder / TRUTH_DIR).exists()
    assert main(["generate", "--out", str(out), "--activities", "make_tea"]) == 2
    with pytest.raises(ActivityError, match="shipped: cleaning_sponge"):
        generate_corpus(out, activities="make_tea")
