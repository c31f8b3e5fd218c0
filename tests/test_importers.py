"""Importers: real exports give the README's figures; synthetic files pin down each conversion."""

import csv
import gzip
import json
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gaze_autonomy.cli import main
from gaze_autonomy.errors import RecordingError
from gaze_autonomy.recording.importers import import_recording
from gaze_autonomy.recording.importers.assembly import ImportedGaze, TrialInfo, gaze_recording
from gaze_autonomy.recording.importers.c3d import fit_rigid_poses, parse_body_specs
from gaze_autonomy.recording.importers.pupil_cloud import PUPIL_INVISIBLE_DEFAULT
from gaze_autonomy.recording.importers.pupil_core import read_world_intrinsics
from gaze_autonomy.recording.importers.tobii_g3 import TOBII_G3_DEFAULT
from gaze_autonomy.recording.io import read_recording, validate_recording
from gaze_autonomy.transforms import quat_from_axis_angle, quat_to_matrix


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# ------------------------------------------------------------------------- real exports


def test_pupil_cloud_export(shared_data, tmp_path):
    src = shared_data / "pupil_cloud_export"
    raw = _rows(src / "gaze.csv")
    t_ns = np.array([int(r["timestamp [ns]"]) for r in raw])
    in_blink = np.array([r["blink id"] != "" for r in raw])

    rec = import_recording("pupil-cloud", src, tmp_path / "rec")
    assert len(rec.gaze) == len(raw) == 5338
    assert rec.gaze.t_s[0] == 0.0
    assert rec.gaze.t_s[-1] == pytest.approx((t_ns[-1] - t_ns[0]) * 1e-9, abs=1e-9)
    assert rec.gaze.t_s[-1] == pytest.approx(26.75, abs=0.005)  # README: 26.75 s
    # ~250 Hz nominal (median interval); the stream has gaps, so the mean rate is lower.
    assert rec.meta.gaze_rate_hz == pytest.approx(1e9 / np.median(np.diff(t_ns)), rel=1e-4)
    assert 245 < rec.meta.gaze_rate_hz < 252
    invalid = np.isnan(rec.gaze.uv_px[:, 0])
    np.testing.assert_array_equal(invalid, in_blink)  # every sample is worn in this export
    assert invalid.mean() == pytest.approx(0.394, abs=0.001)  # README: 39 % in blinks
    np.testing.assert_array_equal(rec.gaze.confidence, np.where(in_blink, 0.0, 1.0))
    np.testing.assert_array_equal(
        rec.gaze.uv_px[~invalid, 0],
        [float(r["gaze x [px]"]) for r, b in zip(raw, in_blink, strict=True) if not b],
    )
    report = rec.meta.extra["import_report"]["pupil-cloud"]
    assert report["invalid_reasons"] == {"blink": 2103, "not_worn": 0, "no_gaze_xy": 0}
    assert report["rows_dropped"] == {"repeated_time": 0}
    assert "Pupil Invisible scene camera defaults" in report["camera"]
    assert rec.meta.camera == PUPIL_INVISIBLE_DEFAULT
    start = rec.meta.extra["original_start_time"]["gaze"]
    assert start["value"] == int(t_ns[0]) and start["unit"] == "ns"
    assert rec.poses == {} and rec.meta.objects == []
    back = validate_recording(tmp_path / "rec")
    np.testing.assert_array_equal(back.gaze.t_s, rec.gaze.t_s)


def test_tobii_glasses3(shared_data, tmp_path):
    with gzip.open(shared_data / "tobii_glasses3" / "gazedata.gz", "rt") as f:
        raw = [json.loads(line) for line in f]
    t = np.array([r["timestamp"] for r in raw])
    empty = np.array([r["data"] == {} for r in raw])

    rec = import_recording("tobii-g3", shared_data / "tobii_glasses3", tmp_path / "rec")
    assert len(rec.gaze) == len(raw) == 6547
    np.testing.assert_allclose(rec.gaze.t_s, t - t[0], atol=1e-12)
    assert rec.gaze.t_s[-1] == pytest.approx(65.6, abs=0.05)  # README: 65.6 s
    assert rec.meta.gaze_rate_hz == pytest.approx(100.0, abs=0.2)  # README: 100 Hz
    invalid = np.isnan(rec.gaze.uv_px[:, 0])
    np.testing.assert_array_equal(invalid, empty)
    assert invalid.mean() == pytest.approx(412 / 6547) and invalid.mean() == pytest.approx(
        0.063, abs=0.0005
    )  # README: 6.3 % dropouts
    first = raw[0]["data"]["gaze2d"]
    np.testing.assert_allclose(rec.gaze.uv_px[0], [first[0] * 1920, first[1] * 1080])
    report = rec.meta.extra["import_report"]["tobii-g3"]
    assert report["invalid_reasons"] == {"dropout_empty_data": 412, "no_gaze2d": 0}
    assert rec.meta.camera == TOBII_G3_DEFAULT
    assert rec.meta.camera.fx == pytest.approx(879.7, abs=0.1)  # 960 / tan(47.5°)


def test_vicon_box_is_lifted_228_mm(shared_data, tmp_path):
    import ezc3d

    path = shared_data / "c3d" / "Vicon.c3d"
    c3d = ezc3d.c3d(str(path))
    labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
    box = [i for i, label in enumerate(labels) if label.startswith("boite:")]
    markers_m = np.transpose(c3d["data"]["points"][:3, box], (2, 1, 0)) / 1000.0  # (F, 8, 3)
    complete = np.isfinite(markers_m).all(axis=(1, 2))

    (tmp_path / "box.obj").write_text("v 0 0 0\n")
    rec = import_recording(
        "c3d",
        path,
        tmp_path / "rec",
        bodies=parse_body_specs(["box=boite:*"]),
        meshes={"box": "../box.obj"},
    )
    traj = rec.poses["box"]
    assert len(traj) == 580 and rec.meta.pose_rate_hz == 100.0  # every frame has >= 3 markers
    np.testing.assert_allclose(traj.t_s, np.arange(580) / 100.0)
    # The body frame is the centroid of the markers; where all are seen, it is their mean.
    np.testing.assert_allclose(traj.xyz_m[complete], markers_m[complete].mean(axis=1), atol=1e-6)
    rise_m = traj.xyz_m[-1, 2] - traj.xyz_m[0, 2]
    first, last = np.flatnonzero(complete)[[0, -1]]
    assert rise_m == pytest.approx(
        markers_m[last, :, 2].mean() - markers_m[first, :, 2].mean(), abs=1e-4
    )
    assert rise_m == pytest.approx(0.228, abs=0.002)  # README: lifted ~228 mm
    np.testing.assert_allclose(traj.quat_wxyz[0], [1, 0, 0, 0], atol=1e-9)  # reference frame 0
    # The fitted pose carries the reference layout onto the markers of every frame.
    reference = markers_m[first] - markers_m[first].mean(axis=0)
    predicted = (
        np.einsum("fij,nj->fni", quat_to_matrix(traj.quat_wxyz), reference) + traj.xyz_m[:, None]
    )
    err = np.linalg.norm(predicted - markers_m, axis=2)
    assert np.nanmax(err) < 0.004
    report = rec.meta.extra["import_report"]["c3d"]["bodies"]["box"]
    assert report["marker_samples_missing"] == int((~np.isfinite(markers_m).all(axis=2)).sum())
    assert report["rms_residual_mm"] == pytest.approx(1e3 * np.sqrt(np.nanmean(err**2)), rel=1e-6)
    assert report["rms_residual_mm"] < 1.0
    assert report["frames_dropped_fewer_than_3_markers"] == 0
    # README: 51 markers (8 on the box, 43 upper-limb), 38 analog channels, ~1 % missing.
    c3d_report = rec.meta.extra["import_report"]["c3d"]
    assert (c3d_report["markers_in_file"], c3d_report["markers_not_in_any_body"]) == (51, 43)
    assert c3d_report["analog_channels_not_imported"] == 38
    all_markers = np.asarray(c3d["data"]["points"][:3])
    assert np.isnan(all_markers).any(axis=0).mean() == pytest.approx(0.01, abs=0.002)
    assert (
        len(rec.gaze) == 0 and (tmp_path / "rec" / "gaze.csv").read_text() == "t,u,v,confidence\n"
    )
    assert validate_recording(tmp_path / "rec").meta.objects[0].name == "box"


def test_qualisys_c3d_rate_and_duration(shared_data, tmp_path):
    # README: Qualisys C3D, 200 Hz, 55 markers, 1.7 s.
    rec = import_recording(
        "c3d", shared_data / "c3d" / "Qualisys.c3d", tmp_path / "rec",
        bodies=parse_body_specs(["head=?_HD?"]),  # 4 head markers, front and back
    )
    report = rec.meta.extra["import_report"]["c3d"]
    assert rec.meta.pose_rate_hz == 200.0 and report["markers_in_file"] == 55
    assert report["units"] == "mm"
    assert report["duration_s"] == pytest.approx(1.7, abs=0.01)
    np.testing.assert_allclose(np.diff(rec.poses["head"].t_s), 0.005, atol=1e-12)
    assert report["bodies"]["head"]["markers"] == ["L_HDF", "L_HDB", "R_HDB", "R_HDF"]
    assert report["bodies"]["head"]["rms_residual_mm"] < 2.0  # a rigid head band


def test_c3d_merges_into_an_eye_tracker_recording(shared_data, tmp_path, capsys):
    out = tmp_path / "trial"
    (tmp_path / "box.obj").write_text("v 0 0 0\n")
    assert (
        main(
            [
                "import",
                "pupil-cloud",
                str(shared_data / "pupil_cloud_export"),
                "--out",
                str(out),
                "--subject",
                "s03",
                "--trial",
                "2",
            ]
        )
        == 0
    )
    assert (
        main(
            [
                "import",
                "c3d",
                str(shared_data / "c3d" / "Vicon.c3d"),
                "--out",
                str(out),
                "--body",
                "box=boite:*",
                "--mesh",
                "box=../box.obj",
                "--time-offset",
                "1.25",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "rms_residual_mm" in printed and "box                580 rows" in printed
    rec = read_recording(out)
    assert len(rec.gaze) == 5338 and rec.meta.subject == "s03" and rec.meta.trial == 2
    assert rec.poses["box"].t_s[0] == 1.25
    assert set(rec.meta.extra["import_report"]) == {"pupil-cloud", "c3d"}
    assert set(rec.meta.extra["original_start_time"]) == {"gaze", "poses"}
    assert rec.meta.camera == PUPIL_INVISIBLE_DEFAULT
    # A second eye-tracker import would replace the gaze: refused unless asked.
    with pytest.raises(RecordingError, match="already holds 5338 gaze samples"):
        import_recording("tobii-g3", shared_data / "tobii_glasses3", out)
    with pytest.raises(RecordingError, match="already holds poses of 'box'"):
        import_recording(
            "c3d",
            shared_data / "c3d" / "Vicon.c3d",
            out,
            bodies={"box": ["boite:*"]},
            meshes={"box": "../box.obj"},
        )
    rec = import_recording("tobii-g3", shared_data / "tobii_glasses3", out, overwrite=True)
    assert read_recording(out).poses == {} and len(read_recording(out).gaze) == 6547
    # Never into a folder of other things, nor over a file.
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("keep")
    (tmp_path / "file.txt").write_text("keep")
    for other in (tmp_path / "notes", tmp_path / "file.txt"):
        with pytest.raises(RecordingError, match="exists and is not a recording folder"):
            import_recording("tobii-g3", shared_data / "tobii_glasses3", other, overwrite=True)
    assert (tmp_path / "file.txt").read_text() == "keep"


def test_validate_command(shared_data, tmp_path, capsys):
    import_recording("tobii-g3", shared_data / "tobii_glasses3", tmp_path / "rec")
    capsys.readouterr()
    assert main(["validate", str(tmp_path / "rec")]) == 0
    out = capsys.readouterr().out
    assert "valid gaze-autonomy/recording@1" in out and "invalid 412 (6.3 %)" in out


# ---------------------------------------------------------------------- rigid-body fit


@settings(max_examples=30, deadline=None)
@given(
    axis=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
        lambda v: np.linalg.norm(v) > 0.1
    ),
    angle=st.floats(-3.1, 3.1),
    seed=st.integers(0, 1000),
)
def test_rigid_fit_recovers_a_known_pose_with_missing_markers(axis, angle, seed):
    rng = np.random.default_rng(seed)
    reference = rng.normal(scale=0.1, size=(6, 3))
    reference -= reference.mean(axis=0)
    q = quat_from_axis_angle(np.asarray(axis) / np.linalg.norm(axis), angle)
    R, p = quat_to_matrix(q), rng.normal(size=3)
    frame = reference @ R.T + p
    markers = np.stack([frame, frame, frame, frame])
    markers[1, [0, 4]] = np.nan  # 4 markers left: still a fit
    markers[2, :4] = np.nan  # 2 left: dropped
    markers[3, 3:] = np.nan  # 3 left
    fit = fit_rigid_poses(reference, markers)
    np.testing.assert_array_equal(fit.fitted, [True, True, False, True])
    np.testing.assert_array_equal(fit.few_markers, [False, False, True, False])
    for f in (0, 1, 3):
        np.testing.assert_allclose(fit.R[f], R, atol=1e-9)
        np.testing.assert_allclose(fit.p_m[f], p, atol=1e-9)
    assert fit.rms_m < 1e-9 and np.isnan(fit.R[2]).all()


def test_rigid_fit_residual_and_collinear_markers():
    reference = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]])
    reference -= reference.mean(axis=0)
    noisy = reference + np.array([[0.001, 0, 0], [-0.001, 0, 0], [0, 0, 0], [0, 0, 0]])
    line = reference.copy()
    line[2:] = np.nan  # two markers
    collinear_ref = np.array([[0.0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0]])
    fit = fit_rigid_poses(reference, np.stack([noisy, line]))
    assert fit.fitted.tolist() == [True, False]
    assert 0 < fit.frame_rms_m[0] < 0.001
    fit = fit_rigid_poses(collinear_ref, collinear_ref[None])
    assert fit.collinear.tolist() == [True] and not fit.fitted.any()


def _write_c3d(path: Path, labels, points_mm: np.ndarray, rate_hz: float, units="mm"):
    import ezc3d

    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate_hz]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    data = np.ones((4, *points_mm.shape[1:]))
    data[:3] = points_mm
    c3d["data"]["points"] = data
    c3d.write(str(path))


def test_c3d_synthetic_rotating_cluster(tmp_path):
    rate = 50.0
    n = 20
    layout = np.array([[0, 0, 0], [100, 0, 0], [0, 60, 0], [0, 0, 40], [80, 50, 10]], float)  # mm
    t = np.arange(n) / rate
    angle = 0.8 * t
    R = quat_to_matrix(quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), angle))  # (n, 3, 3)
    p = np.stack([300 + 100 * t, 200 * np.ones(n), 750 + 200 * t], axis=1)
    points = np.einsum("fij,nj->fni", R, layout) + p[:, None]  # (n, 5, 3) mm
    points[0, 1] = np.nan  # frame 0 incomplete: the reference is frame 1
    points[5, :3] = np.nan  # 2 markers: dropped
    labels = ["cup:a", "cup:b", "cup:c", "cup:d", "cup:e", "other"]
    points = np.concatenate([points, np.full((n, 1, 3), 5.0)], axis=1)
    _write_c3d(tmp_path / "m.c3d", labels, np.moveaxis(points, 2, 0).swapaxes(1, 2), rate)

    rec = import_recording(
        "c3d",
        tmp_path / "m.c3d",
        tmp_path / "rec",
        bodies={"right_hand": ["cup:*"]},
        info=TrialInfo(subject="s07", dominant_hand="left"),
    )
    traj = rec.poses["right_hand"]
    assert rec.meta.objects == [] and rec.meta.dominant_hand == "left"
    keep = np.arange(n) != 5
    np.testing.assert_allclose(traj.t_s, t[keep])
    # Body frame: the centroid of frame 1, lab axes of frame 1 -> rotation relative to frame 1.
    centroid_body = R[1].T @ (points[1, :5].mean(axis=0) - p[1])  # centroid in the layout frame
    expected_p_mm = np.einsum("fij,j->fi", R, centroid_body) + p
    np.testing.assert_allclose(traj.xyz_m, expected_p_mm[keep] / 1000, atol=1e-6)
    expected_R = np.einsum("fij,kj->fik", R, R[1])  # R(t) R(1)^T
    np.testing.assert_allclose(quat_to_matrix(traj.quat_wxyz), expected_R[keep], atol=1e-6)
    report = rec.meta.extra["import_report"]["c3d"]
    assert report["bodies"]["right_hand"]["reference_frame"] == 1
    assert report["bodies"]["right_hand"]["frames_dropped_fewer_than_3_markers"] == 1
    assert report["markers_not_in_any_body"] == 1
    assert rec.meta.extra["original_start_time"]["poses"]["value"] == 0.0


def test_c3d_errors_name_what_is_wrong(tmp_path):
    points = np.random.default_rng(0).normal(size=(3, 4, 5)) * 100
    _write_c3d(tmp_path / "m.c3d", ["a:1", "a:2", "a:3", "b"], points, 100.0)
    with pytest.raises(
        RecordingError, match=r"body 'x' \(zz:\*\) matches 0 markers; needs at least 3"
    ):
        import_recording("c3d", tmp_path / "m.c3d", tmp_path / "r", bodies={"x": ["zz:*"]})
    with pytest.raises(RecordingError, match="give its mesh with --mesh box=FILE_OR_URI"):
        import_recording("c3d", tmp_path / "m.c3d", tmp_path / "r", bodies={"box": ["a:*"]})
    with pytest.raises(RecordingError, match="marker 'a:1' matches bodies 'head' and 'left_hand'"):
        import_recording(
            "c3d",
            tmp_path / "m.c3d",
            tmp_path / "r",
            bodies={"head": ["a:*"], "left_hand": ["a:1", "a:2", "b"]},
        )
    with pytest.raises(RecordingError, match="must be NAME=MARKER_GLOB"):
        parse_body_specs(["box"])
    _write_c3d(tmp_path / "in.c3d", ["a:1", "a:2", "a:3"], points[:, :3], 100.0, units="in")
    with pytest.raises(RecordingError, match="POINT:UNITS 'in'; allowed: cm, m, mm"):
        import_recording("c3d", tmp_path / "in.c3d", tmp_path / "r", bodies={"head": ["a:*"]})
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------- Pupil Core


def _pupil_intrinsics(path: Path, entries: dict) -> None:
    """Writes ``world.intrinsics`` as Pupil's Camera_Model.save does (msgpack, use_bin_type)."""
    data = {"version": 1}
    for (w, h), (K, D, cam_type) in entries.items():
        data[str((w, h))] = {
            "camera_matrix": K,
            "dist_coefs": D,
            "resolution": (w, h),
            "cam_type": cam_type,
        }
    path.write_bytes(msgpack.packb(data, use_bin_type=True))


K_1280 = [
    [794.3311439869655, 0.0, 633.0104437728625],
    [0.0, 793.5290139393004, 397.36927353414865],
    [0.0, 0.0, 1.0],
]
D_1280 = [
    [
        -0.3758628065070806,
        0.1643326166951343,
        0.00012182540692089567,
        0.00013422608638039466,
        0.03343691733865076,
    ]
]


@pytest.fixture
def pupil_core_export(tmp_path) -> Path:
    recording = tmp_path / "pupil_rec"
    export = recording / "exports" / "000"
    export.mkdir(parents=True)
    _pupil_intrinsics(recording / "world.intrinsics", {(1280, 720): (K_1280, D_1280, "radial")})
    (recording / "info.player.json").write_text(
        json.dumps({"start_time_synced_s": 1000.0, "start_time_system_s": 1.7e9})
    )
    rows = [
        # gaze_timestamp, world_index, confidence, norm_pos_x, norm_pos_y
        (1002.50, 0, 0.98, 0.5, 0.5),
        (1002.504, 0, 0.91, 0.0, 0.0),  # bottom-left corner
        (1002.504, 0, 0.95, 0.25, 1.0),  # same time, more confident: kept
        (1002.512, 1, 0.30, 1.0, 0.75),  # low confidence: kept, flagged
        (1002.508, 1, 0.99, 0.1, 0.2),  # out of order: reordered
        (1002.516, 1, 0.00, "", ""),  # no position
    ]
    with open(export / "gaze_positions.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "gaze_timestamp",
                "world_index",
                "confidence",
                "norm_pos_x",
                "norm_pos_y",
                "base_data",
                "gaze_point_3d_x",
                "gaze_point_3d_y",
                "gaze_point_3d_z",
            ]
        )
        for r in rows:
            w.writerow([*r, "1002.5-0", 10.0, 20.0, 500.0])
    return export


def test_pupil_core_pixels_top_left_and_report(pupil_core_export, tmp_path):
    rec = import_recording("pupil-core", pupil_core_export, tmp_path / "rec")
    cam = rec.meta.camera
    assert (cam.width, cam.height, cam.fx, cam.cy) == (1280, 720, K_1280[0][0], K_1280[1][2])
    assert cam.distortion == tuple(D_1280[0])
    np.testing.assert_allclose(rec.gaze.t_s, [0.0, 0.004, 0.008, 0.012, 0.016], atol=1e-9)
    expected = [[640, 360], [320, 0], [128, 576], [1280, 180], [np.nan, np.nan]]
    np.testing.assert_allclose(rec.gaze.uv_px, expected)
    np.testing.assert_allclose(rec.gaze.confidence, [0.98, 0.95, 0.99, 0.30, 0.0])
    report = rec.meta.extra["import_report"]["pupil-core"]
    assert report["rows_read"] == 6 and report["rows_dropped"] == {"repeated_time": 1}
    assert report["out_of_order_rows_reordered"] == 1
    assert report["invalid_reasons"] == {"no_position": 1}
    assert report["flagged"] == {"confidence_below_0.6": 1}
    assert report["outside_image_samples"] == 1  # u = 1280 is just past the last pixel
    start = rec.meta.extra["original_start_time"]["gaze"]
    assert start["value"] == 1002.5 and start["utc_epoch_s"] == pytest.approx(1.7e9 + 2.5)


def test_pupil_core_csv_errors_name_the_line_and_column(pupil_core_export, tmp_path):
    path = pupil_core_export / "gaze_positions.csv"
    lines = path.read_text().splitlines()
    # A blank line does not shift the numbering: the bad row is line 5 of the file.
    bad = lines[:3] + ["", lines[3].replace("0.25", "abc", 1)] + lines[4:]
    path.write_text("\n".join(bad) + "\n")
    with pytest.raises(RecordingError, match=r"line 5: 'abc' is not a number \(column norm_pos_x"):
        import_recording("pupil-core", pupil_core_export, tmp_path / "rec")
    path.write_text("\n".join(lines[:2] + ["1002.6,2,0.9"]) + "\n")
    with pytest.raises(RecordingError, match=r"line 3: 3 fields; must be 9, as in the header"):
        import_recording("pupil-core", pupil_core_export, tmp_path / "rec")
    path.write_text("\n".join([lines[0]] + [line.replace(",0.98,", ",,", 1) for line in lines[1:]]))
    with pytest.raises(RecordingError, match=r"line 2: '' is not a number \(column confidence;"):
        import_recording("pupil-core", pupil_core_export, tmp_path / "rec")
    path.write_text("gaze_timestamp,norm_pos_x,norm_pos_y\n1.0,0.5,0.5\n")
    with pytest.raises(RecordingError, match=r"line 1: missing column 'confidence'"):
        import_recording("pupil-core", pupil_core_export, tmp_path / "rec")


def test_outside_image_count_is_the_gaze_pipelines_rule():
    # The image spans [-0.5, width - 0.5] (pixel centres at integers): the samples the gaze
    # pipeline calls off-image are the ones the import report counts.
    from gaze_autonomy.gaze.camera import pixels_in_image

    cam = TOBII_G3_DEFAULT
    uv = np.array([[-0.25, 10.0], [-0.75, 10.0], [1919.5, 1079.5], [1919.7, 5.0], [5.0, 1079.8],
                   [np.nan, np.nan]])
    gaze = ImportedGaze(
        t_raw=np.arange(6.0), uv_px=uv, confidence=np.ones(6), seconds_per_unit=1.0,
        clock="test", unit="s", invalid_reasons={}, dropped={},
    )
    rec = gaze_recording("tobii-g3", Path("x"), gaze, cam, "test", TrialInfo())
    report = rec.meta.extra["import_report"]["tobii-g3"]
    assert report["outside_image_samples"] == 3
    assert (~pixels_in_image(uv[:5], cam)).sum() == 3


def test_world_intrinsics_resolutions_and_models(tmp_path):
    path = tmp_path / "world.intrinsics"
    K_640 = [[400.0, 0, 320], [0, 400.0, 240], [0, 0, 1]]
    _pupil_intrinsics(
        path, {(1280, 720): (K_1280, D_1280, "radial"), (640, 480): (K_640, [[0.0] * 4], "fisheye")}
    )
    with pytest.raises(RecordingError, match=r"several resolutions \(640x480, 1280x720\)"):
        read_world_intrinsics(path)
    assert read_world_intrinsics(path, (1280, 720)).fx == K_1280[0][0]
    with pytest.raises(RecordingError, match="cam_type 'fisheye'; recording@1 holds OpenCV radial"):
        read_world_intrinsics(path, (640, 480))
    with pytest.raises(RecordingError, match="no intrinsics for 1920x1080"):
        read_world_intrinsics(path, (1920, 1080))


# -------------------------------------------------------------------- Pupil Cloud, Tobii


def _pupil_cloud_csv(path: Path, rows, recording_ids=("r1",)) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "section id",
                "recording id",
                "timestamp [ns]",
                "gaze x [px]",
                "gaze y [px]",
                "worn",
                "fixation id",
                "blink id",
                "azimuth [deg]",
                "elevation [deg]",
            ]
        )
        for i, (t, x, y, worn, blink) in enumerate(rows):
            w.writerow(
                ["s1", recording_ids[i % len(recording_ids)], t, x, y, worn, "", blink, 0, 0]
            )


def test_pupil_cloud_worn_blink_and_scene_camera(tmp_path):
    src = tmp_path / "export"
    src.mkdir()
    t0 = 1_700_000_000_000_000_000
    _pupil_cloud_csv(
        src / "gaze.csv",
        [
            (t0, 100.5, 200.25, 1, ""),
            (t0 + 5_000_000, 101, 201, 0, ""),
            (t0 + 10_000_000, 102, 202, 1, "7"),
            (t0 + 15_000_000, "", "", 1, ""),
        ],
    )
    neon_K = [[888.4, 0.0, 805.1], [0.0, 888.1, 618.6], [0.0, 0.0, 1.0]]
    (src / "scene_camera.json").write_text(
        json.dumps(
            {
                "camera_matrix": neon_K,
                "distortion_coefficients": [[0.05, -0.1, 0, 0, 0.02, 0.1, 0, 0]],
                "serial_number": "x",
            }
        )
    )
    rec = import_recording("pupil-cloud", src, tmp_path / "rec")
    np.testing.assert_allclose(rec.gaze.t_s, [0, 0.005, 0.010, 0.015])
    np.testing.assert_array_equal(rec.gaze.uv_px[0], [100.5, 200.25])
    assert np.isnan(rec.gaze.uv_px[1:]).all() and rec.gaze.confidence.tolist() == [1, 0, 0, 0]
    report = rec.meta.extra["import_report"]["pupil-cloud"]
    assert report["invalid_reasons"] == {"blink": 1, "not_worn": 1, "no_gaze_xy": 1}
    assert (rec.meta.camera.width, rec.meta.camera.height) == (1600, 1200)  # Neon by its centre
    assert "image size 1600×1200 assumed (Neon)" in report["camera"]

    _pupil_cloud_csv(src / "gaze.csv", [(t0, 1, 1, 1, ""), (t0 + 1, 1, 1, 1, "")], ("r1", "r2"))
    with pytest.raises(RecordingError, match="holds 2 different 'recording id' values"):
        import_recording("pupil-cloud", src, tmp_path / "rec2")
    _pupil_cloud_csv(src / "gaze.csv", [(t0, 1, 1, 1, ""), ("12.5e3", 1, 1, 1, "")])
    with pytest.raises(RecordingError, match=r"gaze\.csv line 3: '12\.5e3' is not an integer"):
        import_recording("pupil-cloud", src, tmp_path / "rec2")


def test_tobii_lines_and_camera_file(tmp_path):
    src = tmp_path / "g3"
    src.mkdir()
    lines = [
        {"type": "gaze", "timestamp": 2.0, "data": {"gaze2d": [0.5, 0.25]}},
        {"type": "gaze", "timestamp": 2.01, "data": {}},
        {"type": "syncport", "timestamp": 2.015, "data": {"value": 1}},
        {"type": "gaze", "timestamp": 2.02, "data": {"eyeleft": {"pupildiameter": 3.1}}},
    ]
    with gzip.open(src / "gazedata.gz", "wt") as f:
        f.write("\n".join(json.dumps(line) for line in lines) + "\n")
    camera = {
        "width": 1280,
        "height": 720,
        "fx": 600.0,
        "fy": 600.0,
        "cx": 640.0,
        "cy": 360.0,
        "distortion": [0.1, 0, 0, 0, 0],
    }
    (tmp_path / "cam.json").write_text(json.dumps(camera))
    rec = import_recording("tobii-g3", src, tmp_path / "rec", camera_file=tmp_path / "cam.json")
    np.testing.assert_allclose(rec.gaze.t_s, [0, 0.01, 0.02], atol=1e-12)
    np.testing.assert_array_equal(rec.gaze.uv_px[0], [640, 180])
    report = rec.meta.extra["import_report"]["tobii-g3"]
    assert report["invalid_reasons"] == {"dropout_empty_data": 1, "no_gaze2d": 1}
    assert report["rows_dropped"] == {"lines_of_type_syncport": 1, "repeated_time": 0}
    assert (
        rec.meta.camera.width == 1280
        and rec.meta.extra["original_start_time"]["gaze"]["value"] == 2.0
    )

    with gzip.open(src / "gazedata.gz", "wt") as f:
        f.write(json.dumps(lines[0]) + "\n{not json\n")
    with pytest.raises(RecordingError, match=r"gazedata\.gz line 2 column 2: "):
        import_recording("tobii-g3", src, tmp_path / "rec2")
    camera["distortion"] = [0.1, 0.0]
    (tmp_path / "cam.json").write_text(json.dumps(camera))
    with pytest.raises(RecordingError, match=r"cam\.json: key 'camera\.distortion' has 2 values"):
        import_recording("tobii-g3", src, tmp_path / "rec2", camera_file=tmp_path / "cam.json")
