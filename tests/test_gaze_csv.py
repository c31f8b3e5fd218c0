"""The per-sample gaze CSV and the ``gaze-autonomy gaze`` subcommand."""

import csv
import math

import numpy as np
import trimesh

from gaze_autonomy import cli
from gaze_autonomy.gaze.gaze_csv import gaze_recording_to_csv
from gaze_autonomy.gaze.gaze_table import GazeConfig, compute_gaze_table
from gaze_autonomy.gaze.synthetic import synthetic_gaze_recording
from gaze_autonomy.recording.io import write_recording
from gaze_autonomy.recording.types import ObjectEntry


def recording_folder(tmp_path):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    box.apply_translation((0, 0, 0.05))
    box.export(meshes / "box.obj")
    objects = [ObjectEntry("box", str(meshes / "box.obj"), (0.0, 0.0, 0.05))]
    rec = synthetic_gaze_recording(objects, np.array([[0.0, 0.0]]), duration_s=1.0, seed=2)
    folder = tmp_path / "trial"
    write_recording(rec, folder)
    return folder, rec


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_csv_columns_and_values_equal_the_gaze_table(tmp_path):
    folder, rec = recording_folder(tmp_path)
    out = tmp_path / "gaze.csv"
    table = gaze_recording_to_csv(folder, out)
    header, rows = read_csv(out)
    assert header == [
        "t", "valid", "gaze_object", "hit_x", "hit_y", "hit_z",
        "goa:box", "goa:table", "goas:box", "goas:table",
    ]
    assert len(rows) == len(rec.gaze) == 60
    expected = compute_gaze_table(rec, GazeConfig())
    valid = np.array([r[1] == "1" for r in rows])
    np.testing.assert_array_equal(valid, expected.valid)
    assert 0 < (~valid).sum() < 60
    assert [r[2] for r in rows] == list(expected.gaze_object_name)

    def number(text):
        return float(text) if text else math.nan

    values = np.array([[number(x) for x in r[3:]] for r in rows])
    reference = np.concatenate([expected.hit_W_m, expected.goa_rad, expected.goas_rad_s], axis=1)
    np.testing.assert_array_equal(values, reference)  # repr floats read back exactly
    invalid_row = rows[int(np.flatnonzero(~valid)[0])]
    assert invalid_row[2:] == [""] * 8
    assert table.column_names == ("box", "table")


def test_gaze_subcommand_writes_the_csv_and_a_summary(tmp_path, capsys):
    folder, _rec = recording_folder(tmp_path)
    out = tmp_path / "out" / "gaze.csv"
    assert cli.main(["gaze", str(folder), "--out", str(out), "--cone-deg", "2"]) == 0
    printed = capsys.readouterr().out
    assert "60 gaze samples" in printed and "box" in printed and str(out) in printed
    assert len(read_csv(out)[1]) == 60
    assert not list(out.parent.glob(".*tmp"))  # the atomic write left no temporary file


def test_gaze_subcommand_reports_a_bad_recording(tmp_path, capsys):
    assert cli.main(["gaze", str(tmp_path / "missing"), "--out", str(tmp_path / "g.csv")]) == 2
    assert "not a folder" in capsys.readouterr().err
    assert not (tmp_path / "g.csv").exists()


def test_subcommand_defaults_are_the_config_defaults():
    args = cli.build_parser().parse_args(["gaze", "x", "--out", "y"])
    config = GazeConfig()
    assert args.min_confidence == config.min_confidence
    assert args.max_pose_gap_ms / 1000.0 == config.max_pose_gap_s
    assert args.cone_deg == config.cone_half_angle_deg
    assert args.goas_window == config.goas_window
