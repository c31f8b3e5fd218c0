"""Bad input never ends in a traceback: every command and reader, fed broken files and options,
exits with status 2 and one line naming the file (line, field) and what is allowed, and
leaves no output behind.

Readers: recording@1 (meta.json, gaze.csv, poses.csv, labels.csv), each importer (Pupil Cloud
gaze.csv + scene_camera.json, Pupil Core gaze_positions.csv + world.intrinsics +
info.player.json, Tobii Glasses 3 gazedata.gz, C3D, --camera JSON), scenario and activity
YAML, recogniser run folders (card.json, model.safetensors; predict --model reads them).
Mutations come from hypothesis strategies (tests/bad_input.py): truncated files, wrong
types, NaN and infinite numbers, time going backwards, missing and extra columns, other
encodings, empty files. Then, per command: paths that do not exist, folders where files
belong and the reverse, outputs that cannot be written (under a file; in /sys, which refuses
new files even to root in a container — skipped where it does not), and option values out of
range. The inputs tried are counted per reader and per command in the test summary.
"""

import gzip
import json
import shutil
import tempfile
from dataclasses import replace
from pathlib import Path

import msgpack
import numpy as np
import pytest
from bad_input import (
    COUNTS,
    READ_ONLY_DIR,
    attempt,
    csv_mutation,
    gzip_bytes,
    json_lines_mutation,
    json_mutation,
    read_only_dir,
    refused,
    replace_with_folder,
    tree_mutation,
    yaml_mutation,
)
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_importers import _write_c3d  # the c3d files the importer tests write

from gaze_autonomy.activity_objects import ACTIVITIES_DIR
from gaze_autonomy.human.activity import load_activity
from gaze_autonomy.recording.importers import import_recording
from gaze_autonomy.recording.io import read_recording, write_recording
from gaze_autonomy.recording.types import BodyTrajectory, GazeSamples, Recording
from gaze_autonomy.scene.scenario import SCENARIOS_DIR, load_scenario

EXAMPLES = 25  # per hypothesis test: ~0.05 s each for the readers, the battery ~1 min in all
BATTERY = settings(
    max_examples=EXAMPLES,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    deadline=None,
)


# ------------------------------------------------------------------------------- the seeds


def _trimmed(rec: Recording, t_end_s: float) -> Recording:
    """The first ``t_end_s`` seconds of a recording (gaze, poses, labels)."""
    g = rec.gaze
    k = g.t_s < t_end_s
    poses = {
        b: BodyTrajectory(p.t_s[p.t_s < t_end_s], p.xyz_m[p.t_s < t_end_s],
                          p.quat_wxyz[p.t_s < t_end_s])
        for b, p in rec.poses.items()
    }
    labels = [s for s in rec.labels if s.t_start_s < t_end_s]
    labels = [replace(s, t_end_s=min(s.t_end_s, t_end_s)) for s in labels]
    return Recording(rec.meta, GazeSamples(g.t_s[k], g.uv_px[k], g.confidence[k]), poses, labels)


def _pupil_cloud_rows(shared: Path | None) -> str:
    """The first 120 rows of the real Pupil Cloud export, or made-up rows of the same form."""
    real = shared / "pupil_cloud_export" / "gaze.csv" if shared else None
    if real is not None and real.is_file():
        return "".join(real.read_text(encoding="utf-8").splitlines(keepends=True)[:121])
    header = ("section id,recording id,timestamp [ns],gaze x [px],gaze y [px],worn,"
              "fixation id,blink id,azimuth [deg],elevation [deg]\n")
    t0 = 1_700_000_000_000_000_000
    rows = [f"s1,r1,{t0 + 4_000_000 * i},{500 + i},{520 - i},1,,{'1' if 40 <= i < 44 else ''},0,0\n"
            for i in range(120)]
    return header + "".join(rows)


def _tobii_lines(shared: Path | None) -> str:
    real = shared / "tobii_glasses3" / "gazedata.gz" if shared else None
    if real is not None and real.is_file():
        with gzip.open(real, "rt", encoding="utf-8") as f:
            return "".join(next(f) for _ in range(120))
    lines = [{"type": "gaze", "timestamp": 0.01 * i,
              "data": {} if i % 17 == 0 else {"gaze2d": [0.4 + 0.001 * i, 0.5]}}
             for i in range(120)]
    return "".join(json.dumps(x) + "\n" for x in lines)


def _c3d_points(frames=20) -> np.ndarray:
    """(3, 5, F) mm: a rigid five-marker cluster turning about z."""
    layout = np.array([[0, 0, 0], [100, 0, 0], [0, 60, 0], [0, 0, 40], [80, 50, 10]], float)
    angle = 0.04 * np.arange(frames)
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros((frames, 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1
    p = np.einsum("fij,nj->fni", R, layout) + [200.0, 300.0, 900.0]
    return p.transpose(2, 1, 0)  # (3, N, F)


@pytest.fixture(scope="module")
def seeds(tmp_path_factory, request) -> Path:
    """Valid inputs of every kind, each in its own folder, for the mutations to start from."""
    from gaze_autonomy.human.generator import plan_trial, trial_recording

    root = tmp_path_factory.mktemp("seeds")
    shared = None
    try:
        shared = request.getfixturevalue("shared_data")
    except pytest.skip.Exception:
        pass  # no real recordings: generated rows of the same form
    write_recording(_trimmed(trial_recording(plan_trial("powdered_drink", 0, 1, 0)), 2.0),
                    root / "rec")
    (root / "pupil_cloud").mkdir()
    (root / "pupil_cloud" / "gaze.csv").write_text(_pupil_cloud_rows(shared), encoding="utf-8")
    (root / "pupil_cloud" / "scene_camera.json").write_text(json.dumps({
        "camera_matrix": [[766.3, 0.0, 543.6], [0.0, 766.4, 566.1], [0.0, 0.0, 1.0]],
        "distortion_coefficients": [[-0.12, 0.1, 0.001, -0.0004, 0.02, 0.2, 0.01, 0.07]],
        "serial_number": "abc",
    }))
    core = root / "pupil_core"
    (core / "exports" / "000").mkdir(parents=True)
    K = [[794.3, 0.0, 633.0], [0.0, 793.5, 397.4], [0.0, 0.0, 1.0]]
    (core / "world.intrinsics").write_bytes(msgpack.packb({
        "version": 1,
        "(1280, 720)": {"camera_matrix": K, "dist_coefs": [[-0.37, 0.16, 0.0001, 0.0001, 0.03]],
                        "resolution": [1280, 720], "cam_type": "radial"},
    }, use_bin_type=True))
    (core / "info.player.json").write_text(
        json.dumps({"start_time_synced_s": 1000.0, "start_time_system_s": 1.7e9}))
    rows = ["gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,base_data"]
    rows += [f"{1002.5 + 0.004 * i:.3f},{i // 8},{0.9 if i % 9 else 0.3},"
             f"{0.4 + 0.002 * i:.4f},{0.6 - 0.001 * i:.4f},x" for i in range(60)]
    (core / "exports" / "000" / "gaze_positions.csv").write_text("\n".join(rows) + "\n")
    (root / "tobii").mkdir()
    (root / "tobii" / "gazedata.gz").write_bytes(gzip_bytes(_tobii_lines(shared).encode()))
    (root / "camera.json").write_text(json.dumps({
        "width": 1280, "height": 720, "fx": 600.0, "fy": 600.0, "cx": 640.0, "cy": 360.0,
        "distortion": [0.1, 0.0, 0.0, 0.0, 0.0],
    }))
    _write_c3d(root / "trial.c3d", ["H1", "H2", "H3", "H4", "H5"], _c3d_points(), 50.0)
    if shared is not None and (shared / "c3d" / "Vicon.c3d").is_file():
        shutil.copy(shared / "c3d" / "Vicon.c3d", root / "real_vicon.c3d")
    shutil.copy(SCENARIOS_DIR / "powdered_drink.yaml", root / "scenario.yaml")
    text = (ACTIVITIES_DIR / "powdered_drink.yaml").read_text(encoding="utf-8")
    (root / "activity.yaml").write_text(text, encoding="utf-8")
    return root


def _copy(seeds: Path, name: str, into: Path) -> Path:
    src = seeds / name
    dst = into / name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copy(src, dst)
    return dst


# ------------------------------------------------------------ the cases, one by one


def test_replay_of_a_recording_without_gaze_names_its_gaze_file(seeds, tmp_path, capsys):
    rec = read_recording(seeds / "rec")
    empty = GazeSamples(np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    write_recording(Recording(rec.meta, empty, rec.poses, rec.labels), tmp_path / "mocap_only")
    out = tmp_path / "replay.html"
    line = refused(capsys, ["replay", tmp_path / "mocap_only", "--record", out],
                   [str(tmp_path / "mocap_only" / "gaze.csv")], watch=[out])
    assert "no gaze samples" in line


def test_replay_start_past_the_end_is_refused(seeds, tmp_path, capsys):
    out = tmp_path / "replay.html"
    line = refused(capsys, ["replay", seeds / "rec", "--record", out, "--start", "30"],
                   ["gaze.csv"], watch=[out])
    assert "nothing to replay from --start 30 s" in line and "runs from 0 s to 1.98" in line


@pytest.mark.parametrize("matrix", [[[766.3, 0, 543.6], [0, 766.4]], "K", [["a", 0, 1]] * 3])
def test_pupil_cloud_scene_camera_with_a_ragged_or_text_matrix(matrix, seeds, tmp_path, capsys):
    src = _copy(seeds, "pupil_cloud", tmp_path)
    camera = json.loads((src / "scene_camera.json").read_text())
    camera["camera_matrix"] = matrix
    (src / "scene_camera.json").write_text(json.dumps(camera))
    line = refused(capsys, ["import", "pupil-cloud", src, "--out", tmp_path / "rec"],
                   [str(src / "scene_camera.json")], watch=[tmp_path / "rec"])
    assert "key 'camera_matrix'" in line


def test_outputs_that_name_a_folder_or_a_file(seeds, tmp_path, capsys):
    folder = tmp_path / "taken"
    folder.mkdir()
    (tmp_path / "file").write_text("x")
    refused(capsys, ["gaze", seeds / "rec", "--out", folder], [str(folder)], watch=[folder])
    refused(capsys, ["stats", seeds / "rec", "--out", folder, "--no-real"], [str(folder)],
            watch=[folder])
    refused(capsys, ["diagram", "--out", tmp_path / "file"], [str(tmp_path / "file")],
            watch=[tmp_path / "file"])


def test_generate_refuses_zero_processes_and_a_negative_seed(tmp_path, capsys):
    out = tmp_path / "corpus"
    refused(capsys, ["generate", "--out", out, "--processes", "0"], ["--processes"], [out])
    refused(capsys, ["generate", "--out", out, "--seed", "-1"], ["--seed"], [out])


def test_an_activity_naming_a_missing_scenario_fails_on_load(seeds, tmp_path, capsys):
    path = tmp_path / "activity.yaml"
    path.write_text((seeds / "activity.yaml").read_text().replace(
        "scenario: powdered_drink", "scenario: no_such_layout"))
    with pytest.raises(Exception, match="scenario 'no_such_layout' is neither a shipped"):
        load_activity(path)
    refused(capsys, ["generate", "--out", tmp_path / "c", "--activities", path], [str(path)],
            watch=[tmp_path / "c"])


def test_a_missing_head_trajectory_names_the_poses_file(seeds, tmp_path, capsys):
    rec = read_recording(seeds / "rec")
    poses = {b: p for b, p in rec.poses.items() if b != "head"}
    write_recording(Recording(rec.meta, rec.gaze, poses, rec.labels), tmp_path / "rec")
    line = refused(capsys, ["gaze", tmp_path / "rec", "--out", tmp_path / "g.csv"],
                   [str(tmp_path / "rec" / "poses.csv")], watch=[tmp_path / "g.csv"])
    assert "no poses for body 'head'" in line


# ----------------------------------------------------------- mutated files, reader by reader


def _mutated(data, seeds: Path, tmp: Path, kind: str, relative: str, mutate) -> Path:
    """A copy of seed ``kind`` in ``tmp`` with its file ``relative`` mutated; returns the copy."""
    copy = _copy(seeds, kind, tmp)
    path = copy / relative if relative else copy
    path.write_bytes(mutate(data, path.read_text(encoding="utf-8")))
    return copy


RECORDING_FILES = {
    "meta.json": json_mutation,
    "gaze.csv": csv_mutation,
    "poses.csv": csv_mutation,
    "labels.csv": csv_mutation,
}


@pytest.mark.parametrize("name", RECORDING_FILES)
@BATTERY
@given(data=st.data())
def test_recording_reader(name, seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        rec = _mutated(data, seeds, Path(tmp), "rec", name, RECORDING_FILES[name])
        out = Path(tmp) / "g.csv"
        # A mutated meta.json may make poses.csv or labels.csv wrong: any file may be named.
        attempt(capsys, lambda: read_recording(rec), ["gaze", rec, "--out", out],
                [str(rec / f) for f in RECORDING_FILES], watch=[out], name=f"recording@1 {name}")


def _import_attempt(capsys, fmt, src, tmp: Path, names, extra=(), reader_name=""):
    out = tmp / "out"
    kwargs = {}
    if "--camera" in extra:
        kwargs["camera_file"] = Path(extra[extra.index("--camera") + 1])
    if "--body" in extra:
        kwargs["bodies"] = {"head": ["H*"]}

    def reader():
        import_recording(fmt, src, tmp / "probe", **kwargs)
        shutil.rmtree(tmp / "probe")

    attempt(capsys, reader, ["import", fmt, src, "--out", out, *extra], names, watch=[out],
            name=reader_name)


VENDOR_FILES = {
    ("pupil-cloud", "gaze.csv"): csv_mutation,
    ("pupil-cloud", "scene_camera.json"): json_mutation,
    ("pupil-core", "exports/000/gaze_positions.csv"): csv_mutation,
    ("pupil-core", "info.player.json"): json_mutation,
}
SEED_OF = {"pupil-cloud": "pupil_cloud", "pupil-core": "pupil_core", "tobii-g3": "tobii"}


@pytest.mark.parametrize("fmt, name", VENDOR_FILES)
@BATTERY
@given(data=st.data())
def test_importer_text_files(fmt, name, seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        src = _mutated(data, seeds, Path(tmp), SEED_OF[fmt], name, VENDOR_FILES[(fmt, name)])
        export = src / "exports" / "000" if fmt == "pupil-core" else src
        _import_attempt(capsys, fmt, export, Path(tmp), [str(src / name)],
                        reader_name=f"{fmt} {Path(name).name}")


@BATTERY
@given(data=st.data())
def test_pupil_core_world_intrinsics(seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        src = _copy(seeds, "pupil_core", Path(tmp))
        path = src / "world.intrinsics"
        raw = path.read_bytes()
        if data.draw(st.booleans(), label="byte-level"):
            raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="cut at")]
        else:
            value = tree_mutation(data, msgpack.unpackb(raw, raw=False))
            try:
                raw = msgpack.packb(value, use_bin_type=True)
            except OverflowError:  # msgpack holds 64-bit integers only: not a file to try
                assume(False)
        path.write_bytes(raw)
        _import_attempt(capsys, "pupil-core", src / "exports" / "000", Path(tmp), [str(path)],
                        reader_name="pupil-core world.intrinsics")


@BATTERY
@given(data=st.data())
def test_tobii_gazedata(seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        src = _copy(seeds, "tobii", Path(tmp))
        path = src / "gazedata.gz"
        text = gzip.decompress(path.read_bytes()).decode("utf-8")
        op = data.draw(st.sampled_from(("lines", "lines", "cut_gzip", "not_gzip")), label="op")
        if op == "lines":
            raw = gzip_bytes(json_lines_mutation(data, text))
        elif op == "cut_gzip":
            raw = path.read_bytes()
            raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="cut at")]
        else:
            raw = text.encode("utf-8")
        path.write_bytes(raw)
        _import_attempt(capsys, "tobii-g3", src, Path(tmp), [str(path)],
                        reader_name="tobii-g3 gazedata.gz")


@BATTERY
@given(data=st.data())
def test_camera_file(seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        camera = _mutated(data, seeds, Path(tmp), "camera.json", "", json_mutation)
        _import_attempt(capsys, "tobii-g3", seeds / "tobii", Path(tmp), [str(camera)],
                        extra=("--camera", str(camera)), reader_name="--camera JSON")


C3D_FAULTS = st.fixed_dictionaries({
    # (a rate of 0 cannot be written: ezc3d's writer aborts the process)
    "rate": st.sampled_from([50.0, -100.0, float("nan"), float("inf"), 1e-300]),
    "units": st.sampled_from(["mm", "m", "ft", "", "MM"]),
    "labels": st.sampled_from([("H1", "H2", "H3", "H4", "H5"), ("H1", "H1", "H1", "H1", "H1"),
                               ("X1", "X2", "X3", "X4", "X5"), ("H1", "H2", "", "", "")]),
    "frames": st.sampled_from([20, 1, 2]),
    "missing": st.sampled_from(["none", "all", "one_marker", "four_markers", "inf"]),
})


@BATTERY
@given(fault=C3D_FAULTS)
def test_c3d_reader(fault, capsys):
    with tempfile.TemporaryDirectory() as tmp:
        points = _c3d_points(fault["frames"])
        if fault["missing"] == "all":
            points[:] = np.nan
        elif fault["missing"] == "one_marker":
            points[:, 0] = np.nan
        elif fault["missing"] == "four_markers":
            points[:, :4] = np.nan
        elif fault["missing"] == "inf":
            points[:, 1, 0] = np.inf
        path = Path(tmp) / "trial.c3d"
        _write_c3d(path, fault["labels"], points, fault["rate"], fault["units"])
        _import_attempt(capsys, "c3d", path, Path(tmp), [str(path)], extra=("--body", "head=H*"),
                        reader_name="c3d")


@BATTERY
@given(data=st.data())
def test_c3d_truncated(seeds, capsys, data):
    files = [seeds / "trial.c3d", *sorted(seeds.glob("real_*.c3d"))]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "trial.c3d"
        raw = data.draw(st.sampled_from(files), label="file").read_bytes()
        path.write_bytes(raw[: data.draw(st.integers(0, len(raw) - 1), label="cut at")])
        _import_attempt(capsys, "c3d", path, Path(tmp), [str(path)], extra=("--body", "head=H*"),
                        reader_name="c3d")


@BATTERY
@given(data=st.data())
def test_scenario_yaml(seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        path = _mutated(data, seeds, Path(tmp), "scenario.yaml", "", yaml_mutation)
        record = Path(tmp) / "view.html"
        attempt(capsys, lambda: load_scenario(path), ["view", "--scenario", path, "--record",
                record], [str(path)], watch=[record], name="scenario YAML")


@BATTERY
@given(data=st.data())
def test_activity_yaml(seeds, capsys, data):
    with tempfile.TemporaryDirectory() as tmp:
        path = _mutated(data, seeds, Path(tmp), "activity.yaml", "", yaml_mutation)
        out = Path(tmp) / "corpus"
        attempt(capsys, lambda: load_activity(path), ["generate", "--out", out, "--activities",
                path, "--subjects", "1", "--trials", "1"], [str(path)], watch=[out],
                name="activity YAML")


def _config_loaders():
    from gaze_autonomy.autonomy.config import (
        DEFAULT_AFFORDANCES,
        DEFAULT_EXECUTOR_CONFIG,
        load_affordances,
        load_executor_config,
    )
    from gaze_autonomy.autonomy.safety import SAFETY_CONFIG_PATH, load_safety_config

    return {
        "executor config YAML": (load_executor_config, DEFAULT_EXECUTOR_CONFIG),
        "affordances YAML": (load_affordances, DEFAULT_AFFORDANCES),
        "safety config YAML": (load_safety_config, SAFETY_CONFIG_PATH),
    }


@pytest.mark.parametrize("name", ["executor config YAML", "affordances YAML",
                                  "safety config YAML"])
@BATTERY
@given(data=st.data())
def test_autonomy_config_yaml(name, capsys, data):
    # No command takes these files yet (execute uses the shipped ones): the reader alone.
    loader, seed = _config_loaders()[name]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / Path(seed).name
        path.write_bytes(yaml_mutation(data, Path(seed).read_text(encoding="utf-8")))
        attempt(capsys, lambda: loader(path), None, [str(path)], name=name)


# ------------------------------------------------------------- command by command: paths, options

# {rec} a valid recording, {missing} a path that does not exist, {file} an existing file,
# {folder} an existing folder holding one file, {under_file} a path below a file, {ro} a
# folder where this process may not create files; names: what the line must name.
COMMAND_CASES = [
    ("validate {missing}", ["{missing}"]),
    ("validate {file}", ["{file}"]),
    ("validate {folder}", ["{folder}/meta.json"]),
    ("gaze {missing} --out {new}", ["{missing}"]),
    ("gaze {file} --out {new}", ["{file}"]),
    ("gaze {rec} --out {folder}", ["{folder}"]),
    ("gaze {rec} --out {under_file}", ["{file}"]),
    ("gaze {rec} --out {ro}/g.csv", ["{ro}"]),
    ("gaze {rec} --out {new} --min-confidence nan", ["min_confidence"]),
    ("gaze {rec} --out {new} --min-confidence 2", ["min_confidence"]),
    ("gaze {rec} --out {new} --max-pose-gap-ms 0", ["max_pose_gap_s"]),
    ("gaze {rec} --out {new} --max-pose-gap-ms nan", ["max_pose_gap_s"]),
    ("gaze {rec} --out {new} --cone-deg 90", ["cone_half_angle_deg"]),
    ("gaze {rec} --out {new} --goas-window 1", ["goas_window"]),
    ("gaze {rec} --out {new} --goas-window five", ["--goas-window"]),
    ("replay {missing} --record {new}", ["{missing}"]),
    ("replay {rec}", ["--meshcat"]),
    ("replay {rec} --record {folder}", ["{folder}"]),
    ("replay {rec} --record {under_file}", ["{file}"]),
    ("replay {rec} --record {ro}/r.html", ["{ro}"]),
    ("replay {rec} --record {new} --start nan", ["--start"]),
    ("replay {rec} --record {new} --start -1", ["--start"]),
    ("replay {rec} --record {new} --start 1 --end 0.5", ["--start"]),
    ("generate --out {file}", ["{file}"]),
    ("generate --out {under_file}", ["{file}"]),
    ("generate --out {ro}/corpus", ["{ro}"]),
    ("generate --out {new} --subjects 0", ["--subjects"]),
    ("generate --out {new} --subjects 11", ["--subjects"]),
    ("generate --out {new} --trials 0", ["--trials"]),
    ("generate --out {new} --processes -2", ["--processes"]),
    ("generate --out {new} --activities make_tea", ["make_tea"]),
    ("generate --out {new} --activities {missing}.yaml", ["{missing}.yaml"]),
    ("stats {missing} --out {new}.json --no-real", ["{missing}"]),
    ("stats {file} --out {new}.json --no-real", ["{file}"]),
    ("stats {folder} --out {new}.json --no-real", ["{folder}"]),
    ("stats {rec} --out {folder} --no-real", ["{folder}"]),
    ("stats {rec} --out {under_file} --no-real", ["{file}"]),
    ("stats {rec} --out {ro}/s.json --no-real", ["{ro}"]),
    ("stats {rec} --out {new}.png --no-real", ["{new}.png"]),
    ("import pupil-cloud {missing} --out {new}", ["{missing}"]),
    ("import pupil-cloud {folder} --out {new}", ["{folder}/gaze.csv"]),
    ("import pupil-cloud {seeds}/pupil_cloud --out {file}", ["{file}"]),
    ("import pupil-cloud {seeds}/pupil_cloud --out {under_file}", ["{file}"]),
    ("import pupil-cloud {seeds}/pupil_cloud --out {ro}/rec", ["{ro}"]),
    ("import pupil-cloud {seeds}/pupil_cloud --out {new} --resolution 0x0", ["--resolution"]),
    ("import pupil-cloud {seeds}/pupil_cloud --out {new} --camera {missing}", ["{missing}"]),
    ("import pupil-cloud {seeds}/pupil_cloud --out {new} --camera {folder}", ["{folder}"]),
    ("import pupil-core {seeds}/pupil_cloud --out {new}", ["{seeds}/pupil_cloud"]),
    ("import pupil-core {folder} --out {new}", ["{folder}"]),
    ("import tobii-g3 {file} --out {new}", ["{file}"]),
    ("import tobii-g3 {seeds}/tobii --out {new} --resolution 10x10", ["--resolution"]),
    ("import tobii-g3 {seeds}/tobii --out {new} --body head=H*", ["--body"]),
    ("import c3d {missing}.c3d --out {new} --body head=H*", ["{missing}.c3d"]),
    ("import c3d {folder} --out {new} --body head=H*", ["{folder}"]),
    ("import c3d {file} --out {new} --body head=H*", ["{file}"]),
    ("import c3d {seeds}/trial.c3d --out {new}", ["--body"]),
    ("import c3d {seeds}/trial.c3d --out {new} --body head", ["--body"]),
    ("import c3d {seeds}/trial.c3d --out {new} --body head=Z*", ["{seeds}/trial.c3d"]),
    ("import c3d {seeds}/trial.c3d --out {new} --body box=H*", ["box"]),
    ("import c3d {seeds}/trial.c3d --out {new} --body head=H* --time-offset nan",
     ["--time-offset"]),
    ("view --scenario make_tea", ["make_tea"]),
    ("view --scenario {missing}.yaml", ["{missing}.yaml"]),
    ("view --scenario {folder}", ["{folder}"]),
    ("view --scenario powdered_drink --record {folder}", ["{folder}"]),
    ("view --scenario powdered_drink --record {under_file}", ["{file}"]),
    ("view --scenario powdered_drink --record {ro}/v.html", ["{ro}"]),
    ("diagram --out {file}", ["{file}"]),
    ("diagram --out {under_file}", ["{file}"]),
    ("diagram --out {ro}/d", ["{ro}"]),
    ("diagram --scenario make_tea --out {new}", ["make_tea"]),
    ("bench --out {folder}", ["{folder}"]),
    ("bench --out {under_file}", ["{file}"]),
    ("bench --out {ro}/b.json", ["{ro}"]),
    ("bench --only nothing", ["--only"]),
    ("execute --scenario make_tea", ["make_tea"]),
    ("execute --scenario {missing}.yaml", ["{missing}.yaml"]),
    # Refused before the run (minutes long), not after it.
    ("execute --scenario powdered_drink --out {folder}", ["{folder}"]),
    ("execute --scenario powdered_drink --record {under_file}", ["{file}"]),
    ("train --data {missing} --out {new}", ["{missing}"]),
    ("train --data {file} --out {new}", ["{file}"]),
    ("train --data {folder} --out {new}", ["{folder}"]),
    ("train --data {rec} --out {file}", ["{file}"]),
    ("train --data {rec} --out {ro}/run", ["{ro}"]),
    ("train --data {rec} --out {new} --window 0", ["window"]),
    ("train --data {rec} --out {new} --lr nan", ["lr"]),
    ("train --data {rec} --out {new} --features nonsense", ["nonsense"]),
    ("train --data {rec} --out {new} --gaze-cone-deg nan", ["gaze_cone_deg"]),
    ("train --data {rec} --out {new} --gaze-cone-deg 50", ["gaze_cone_deg"]),
    ("operator-stats --out {folder}", ["{folder}"]),
    ("operator-stats --out {under_file}", ["{file}"]),
    ("operator-stats --out {ro}/o.json", ["{ro}"]),
    ("operator-stats --out {new}.json --operators 0", ["--operators"]),
    ("operator-stats --out {new}.json --activities make_tea", ["make_tea"]),
    ("operator-stats --out {new}.json --duration nan", ["duration"]),
    ("operator-stats --out {new}.json --corpus {missing}", ["{missing}"]),
    # loop-eval refuses every option before its first run (each takes many minutes).
    ("loop-eval --out {file}", ["{file}"]),
    ("loop-eval --out {under_file}", ["{file}"]),
    ("loop-eval --out {ro}/b", ["{ro}"]),
    ("loop-eval --out {new} --seeds 0", ["--seeds"]),
    ("loop-eval --out {new} --processes 0", ["--processes"]),
    ("loop-eval --out {new} --max-time-s nan", ["--max-time-s"]),
    ("loop-eval --out {new} --scenarios make_tea", ["make_tea"]),
    ("loop-eval --out {new} --triggers gaze", ["gaze"]),
    ("loop-eval --out {new} --faults fog", ["fog"]),
    ("loop-eval --out {new} --model {missing}", ["{missing}"]),
    ("loop-eval --out {new} --model {folder}", ["{folder}"]),
    ("loop-eval --out {new} --corpus {missing}", ["{missing}"]),
    ("evaluate --data {missing} --out {new}", ["{missing}"]),
    ("evaluate --data {file} --out {new}", ["{file}"]),
    # predict looks for its model first (none is bundled yet), so each names a --model.
    ("predict {missing} --model {folder} --out {new}.csv", ["{folder}", "{missing}"]),
    ("predict {rec} --model {missing} --out {new}.csv", ["{missing}"]),
    ("predict {rec} --model {file} --out {new}.csv", ["{file}"]),
]


@pytest.mark.parametrize("case, names", COMMAND_CASES, ids=[c for c, _ in COMMAND_CASES])
def test_command(case, names, seeds, tmp_path, capsys):
    ro = read_only_dir()
    if "{ro}" in case and ro is None:
        pytest.skip(f"{READ_ONLY_DIR} is writable here: no folder to refuse a write")
    (tmp_path / "file").write_text("not a folder\n")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder" / "other.txt").write_text("x")
    where = {
        "rec": seeds / "rec", "seeds": seeds, "missing": tmp_path / "missing",
        "file": tmp_path / "file", "folder": tmp_path / "folder",
        "under_file": tmp_path / "file" / "out", "new": tmp_path / "new", "ro": ro,
    }
    argv = [arg.format(**where) for arg in case.split(" ")]
    refused(capsys, argv, [n.format(**where) for n in names],
            watch=[tmp_path, seeds / "rec"])


# (seed, file in it, command on the copy {copy}; {new} an output path)
FILE_CASES = [
    ("rec", "meta.json", "validate {copy}"),
    ("rec", "gaze.csv", "gaze {copy} --out {new}"),
    ("rec", "poses.csv", "gaze {copy} --out {new}"),
    ("rec", "labels.csv", "replay {copy} --record {new}"),
    ("pupil_cloud", "gaze.csv", "import pupil-cloud {copy} --out {new}"),
    ("pupil_cloud", "scene_camera.json", "import pupil-cloud {copy} --out {new}"),
    ("pupil_core", "exports/000/gaze_positions.csv", "import pupil-core {copy}/exports/000 --out"
     " {new}"),
    ("pupil_core", "world.intrinsics", "import pupil-core {copy}/exports/000 --out {new}"),
    ("pupil_core", "info.player.json", "import pupil-core {copy}/exports/000 --out {new}"),
    ("tobii", "gazedata.gz", "import tobii-g3 {copy} --out {new}"),
]


@pytest.mark.parametrize("fault", ["folder", "deleted"])
@pytest.mark.parametrize("seed, name, case", FILE_CASES, ids=[f"{s}/{n}" for s, n, _ in FILE_CASES])
def test_a_folder_where_a_file_belongs_or_no_file(seed, name, case, fault, seeds, tmp_path, capsys):
    copy = _copy(seeds, seed, tmp_path)
    if fault == "folder":
        replace_with_folder(copy / name)
    else:
        (copy / name).unlink()
    argv = [a.format(copy=copy, new=tmp_path / "new") for a in case.split(" ")]
    try:
        refused(capsys, argv, [str(copy / name), str(copy)], watch=[tmp_path],
                kind="command", name=f"{argv[0]} (a file {fault})")
    except AssertionError as e:
        # Optional files (labels.csv, scene_camera.json, info.player.json) may be absent.
        if fault == "deleted" and "exit 0" in str(e):
            COUNTS[("command", f"{argv[0]} (a file {fault})", "accepted")] += 1
            return
        raise


@pytest.fixture(scope="module")
def trained_run(seeds, tmp_path_factory) -> Path:
    """A recogniser run folder (one epoch on the seed recording): card.json + weights."""
    from gaze_autonomy.recognition.training import TrainConfig, train_run

    data = tmp_path_factory.mktemp("data")
    shutil.copytree(seeds / "rec", data / "rec")
    out = tmp_path_factory.mktemp("runs") / "run"
    train_run(data, "powdered_drink", out, train_config=TrainConfig(epochs=1), progress=False)
    return out


def _run_copy(trained_run: Path, tmp: Path) -> Path:
    run = tmp / "run"
    shutil.copytree(trained_run, run)
    return run


def _rehash(run: Path) -> None:
    """Writes the weights' sha256 into the card, so the weights themselves get read."""
    import hashlib

    from gaze_autonomy.recognition.training import CARD_FILE, WEIGHTS_FILE

    card = json.loads((run / CARD_FILE).read_text("utf-8"))
    card["weights_sha256"] = hashlib.sha256((run / WEIGHTS_FILE).read_bytes()).hexdigest()
    (run / CARD_FILE).write_text(json.dumps(card), "utf-8")


@pytest.mark.parametrize("part", ["card", "weights", "weights rehashed"])
@settings(BATTERY, max_examples=15)
@given(data=st.data())
def test_recogniser_run(part, trained_run, seeds, capsys, data):
    from gaze_autonomy.recognition.training import CARD_FILE, WEIGHTS_FILE, load_run

    with tempfile.TemporaryDirectory() as tmp:
        run = _run_copy(trained_run, Path(tmp))
        name = CARD_FILE if part == "card" else WEIGHTS_FILE
        if part == "card":
            (run / name).write_bytes(json_mutation(data, (run / name).read_text("utf-8")))
        else:
            raw = bytearray((run / name).read_bytes())
            header_end = 8 + int.from_bytes(raw[:8], "little")  # safetensors: length, JSON
            if data.draw(st.booleans(), label="cut"):
                raw = raw[: data.draw(st.integers(0, len(raw) - 1), label="cut at")]
            else:  # a stray byte in the length or the JSON header
                raw[data.draw(st.integers(0, header_end - 1), label="at")] = data.draw(
                    st.integers(0, 255), label="byte")
            (run / name).write_bytes(bytes(raw))
            if part == "weights rehashed":
                _rehash(run)
        out = Path(tmp) / "p.csv"
        attempt(capsys, lambda: load_run(run), ["predict", seeds / "rec", "--model", run,
                "--out", out], [str(run)], watch=[out], name=f"recogniser run {part}")


# (what the card says instead, what the one line must hold)
CARD_CASES = [
    ({"classes": None}, "classes is None; expected its feature_config's 16 classes"),
    ({"classes": 7}, "classes is 7; expected"),
    ({"classes": ["reach:object_1"]}, "classes is ['reach:object_1']; expected"),
    ({"feature_config": {"features": 5}}, "feature_config: features 5: expected a non-empty set"),
    ({"feature_config": {"min_valid_fraction": "half"}}, "min_valid_fraction is 'half'; expected"),
    ({"package_version": None}, "lacks package_version; a gaze-autonomy/recogniser@1 card needs"),
    ({"weights_sha256": "0" * 64}, "differs from the card.json's weights_sha256 000000000000…; "
     "expected the weights"),
    ({"model_config": {"lstm_hidden": 10**9}}, "model_config lstm_hidden is 1000000000; expected"),
    ({"normalisation": {"std": 0.0}}, "normalisation std is [0.0, 0.0"),
    ({"n_windows": "many"}, "n_windows is 'many'; expected an integer >= 0"),
]


@pytest.mark.parametrize("change, says", CARD_CASES, ids=[str(c) for c, _ in CARD_CASES])
def test_recogniser_card_field(change, says, trained_run, seeds, tmp_path, capsys):
    from gaze_autonomy.recognition.training import CARD_FILE

    run = _run_copy(trained_run, tmp_path)
    card = json.loads((run / CARD_FILE).read_text("utf-8"))
    for key, value in change.items():
        if key == "package_version":
            del card[key]
        elif isinstance(value, dict):  # one field inside the object; a list field filled
            field, v = next(iter(value.items()))
            card[key][field] = [v] * len(card[key][field]) if key == "normalisation" else v
        else:
            card[key] = value
    (run / CARD_FILE).write_text(json.dumps(card), "utf-8")
    out = tmp_path / "p.csv"
    line = refused(capsys, ["predict", seeds / "rec", "--model", run, "--out", out],
                   [str(run / CARD_FILE), str(run)], watch=[out], name="predict (a card field)")
    assert says in line, line
