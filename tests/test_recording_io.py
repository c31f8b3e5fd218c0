"""recording@1 on disk: exact round trip, deterministic bytes, errors that name file/line/column."""

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gaze_autonomy.errors import RecordingError
from gaze_autonomy.recording.io import (
    read_recording,
    recording_files,
    validate_recording,
    write_recording,
)
from gaze_autonomy.recording.summary import format_summary, stream_stats, summarize_recording
from gaze_autonomy.recording.types import (
    BodyTrajectory,
    CameraIntrinsics,
    GazeSamples,
    LabelSegment,
    Meta,
    ObjectEntry,
    PoseXyzQuat,
    Recording,
    SupportSurface,
)

OBJECTS = ("mug", "spoon", "coffee_can", "coffee_can_lid")


def _meta(objects=OBJECTS, **changes) -> Meta:
    meta = Meta(
        subject="s01",
        activity="instant_coffee",
        trial=3,
        dominant_hand="right",
        gaze_rate_hz=60.0,
        pose_rate_hz=30.0,
        camera=CameraIntrinsics(1088, 1080, 766.2, 766.1, 544.3, 540.2, (0.1, -0.2, 0, 0, 0.01)),
        head_T_camera=PoseXyzQuat((0.0, 0.05, 0.1), (0.5, -0.5, 0.5, -0.5)),
        objects=[
            ObjectEntry(n, f"package://gaze_autonomy/sdf/objects/{n}/{n}.obj", (0, 0, 0.04))
            for n in objects
        ],
        support_surface=SupportSurface("table", 0.75),
        extra={"import_report": {"blink_samples": 12}},
    )
    return replace(meta, **changes)


def _recording(n_gaze=20, n_pose=10, labels=True) -> Recording:
    rng = np.random.default_rng(0)
    t = np.arange(n_gaze) / 60.0
    uv = rng.uniform(0, 1000, (n_gaze, 2))
    uv[3:5] = np.nan
    conf = np.where(np.isnan(uv[:, 0]), 0.0, 1.0)
    q = rng.normal(size=(n_pose, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    tp = np.arange(n_pose) / 30.0
    poses = {
        "head": BodyTrajectory(tp, rng.normal(size=(n_pose, 3)), q),
        "mug": BodyTrajectory(tp[::2] + 0.001, rng.normal(size=(len(tp[::2]), 3)), q[::2]),
    }
    segments = [
        LabelSegment(0.0, 0.1, "right", "reach", "mug"),
        LabelSegment(0.1, 0.25, "right", "manipulate", "table", held="mug", subverb="pour"),
    ]
    return Recording(_meta(), GazeSamples(t, uv, conf), poses, segments if labels else None)


def _assert_same(a: Recording, b: Recording) -> None:
    assert a.meta == b.meta
    np.testing.assert_array_equal(a.gaze.t_s, b.gaze.t_s)
    np.testing.assert_array_equal(a.gaze.uv_px, b.gaze.uv_px)  # NaN == NaN for this assert
    np.testing.assert_array_equal(a.gaze.confidence, b.gaze.confidence)
    assert set(a.poses) == set(b.poses)
    for name in a.poses:
        np.testing.assert_array_equal(a.poses[name].t_s, b.poses[name].t_s)
        np.testing.assert_array_equal(a.poses[name].xyz_m, b.poses[name].xyz_m)
        np.testing.assert_array_equal(a.poses[name].quat_wxyz, b.poses[name].quat_wxyz)
    assert a.labels == b.labels


# ------------------------------------------------------------------ round trip, determinism

_finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
_json_value = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**9), 10**9) | _finite | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3)
    ),
    max_leaves=6,
)


@st.composite
def recordings(draw) -> Recording:
    objects = draw(st.lists(st.sampled_from(OBJECTS), unique=True, max_size=4))
    extra = draw(
        st.dictionaries(
            st.text(min_size=1, max_size=6).map(lambda s: "x_" + s), _json_value, max_size=3
        )
    )
    distortion = draw(st.sampled_from((5, 8)))
    meta = _meta(
        objects=objects,
        subject=draw(st.text(max_size=8)),
        trial=draw(st.integers(0, 99)),
        dominant_hand=draw(st.sampled_from(("left", "right"))),
        gaze_rate_hz=draw(st.floats(0, 1000)),
        camera=CameraIntrinsics(
            draw(st.integers(1, 4000)),
            draw(st.integers(1, 4000)),
            draw(st.floats(1, 5000)),
            draw(st.floats(1, 5000)),
            draw(_finite),
            draw(_finite),
            tuple(draw(st.lists(_finite, min_size=distortion, max_size=distortion))),
        ),
        extra=extra,
    )
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(0, 30))
    t = np.cumsum(rng.uniform(1e-6, 0.1, n)) - 0.05
    uv = rng.normal(500, 300, (n, 2))
    uv[rng.random(n) < 0.3] = np.nan
    conf = rng.random(n)
    conf[: n // 5] = 0.0
    poses = {}
    for body in ("head", "left_hand", "right_hand", *objects):
        if draw(st.booleans()):
            m = draw(st.integers(1, 12))
            q = rng.normal(size=(m, 4))
            # A few equal times across bodies are the common case (one mocap frame).
            tb = np.round(np.cumsum(rng.uniform(0.01, 0.05, m)), 2) + np.arange(m) * 1e-9
            poses[body] = BodyTrajectory(
                tb, rng.normal(size=(m, 3)), q / np.linalg.norm(q, axis=1, keepdims=True)
            )
    labels = None
    if draw(st.booleans()):
        places = ("", "table", *objects)
        labels = [
            LabelSegment(
                t0,
                t0 + draw(st.floats(1e-3, 10)),
                draw(st.sampled_from(("left", "right"))),
                draw(st.sampled_from(("reach", "move", "set_down", "manipulate"))),
                draw(st.sampled_from(places)),
                draw(st.sampled_from(places)),
                draw(st.sampled_from(("", "stir", "pour, then stir", 'say "hi"'))),
            )
            for t0 in draw(st.lists(_finite, max_size=4))
        ]
    return Recording(meta, GazeSamples(t, uv, conf), poses, labels)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(rec=recordings())
def test_write_read_round_trip_is_exact(rec, tmp_path):
    folder = write_recording(rec, tmp_path / "rec")
    back = read_recording(folder)
    _assert_same(rec, back)
    # Reading and writing again reproduces the bytes exactly.
    assert recording_files(back, folder) == {f.name: f.read_bytes() for f in folder.iterdir()}


def test_same_recording_gives_same_bytes(tmp_path):
    a = write_recording(_recording(), tmp_path / "a")
    b = write_recording(_recording(), tmp_path / "b")
    names = sorted(f.name for f in a.iterdir())
    assert names == ["gaze.csv", "labels.csv", "meta.json", "poses.csv"]
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes()


def test_rows_are_shortest_round_trip_decimals_and_dropouts_empty(tmp_path):
    folder = write_recording(_recording(), tmp_path / "rec")
    lines = (folder / "gaze.csv").read_text().splitlines()
    assert lines[0] == "t,u,v,confidence"
    assert lines[2].split(",")[0] == "0.016666666666666666"  # repr(1 / 60)
    assert lines[4].split(",")[1:] == ["", "", "0.0"]  # NaN u, v as empty fields
    poses = (folder / "poses.csv").read_text().splitlines()
    assert poses[0] == "t,body,x,y,z,qw,qx,qy,qz"
    # Sorted by time, head before objects at equal times.
    assert [p.split(",")[1] for p in poses[1:4]] == ["head", "mug", "head"]


def test_nan_text_in_gaze_reads_as_missing(tmp_path):
    folder = write_recording(_recording(), tmp_path / "rec")
    gaze = folder / "gaze.csv"
    lines = gaze.read_text().splitlines()
    lines[4] = lines[4].split(",")[0] + ",nan,NaN,0.0"
    gaze.write_text("\n".join(lines) + "\n")
    assert np.isnan(read_recording(folder).gaze.uv_px[3]).all()


def test_unknown_meta_keys_are_kept_and_written_back(tmp_path):
    folder = write_recording(_recording(), tmp_path / "rec")
    meta = json.loads((folder / "meta.json").read_text())
    meta["lab"] = {"site": "Lausanne", "systems": ["vicon", "pupil"]}
    (folder / "meta.json").write_text(json.dumps(meta))
    rec = read_recording(folder)
    assert rec.meta.extra["lab"] == {"site": "Lausanne", "systems": ["vicon", "pupil"]}
    again = write_recording(rec, tmp_path / "again")
    assert json.loads((again / "meta.json").read_text())["lab"]["site"] == "Lausanne"


def test_labels_file_is_optional(tmp_path):
    folder = write_recording(_recording(labels=False), tmp_path / "rec")
    assert not (folder / "labels.csv").exists()
    assert read_recording(folder).labels is None


def test_recording_without_gaze_or_poses(tmp_path):
    rec = _recording()
    empty = Recording(rec.meta, GazeSamples(np.zeros(0), np.zeros((0, 2)), np.zeros(0)), {}, None)
    folder = write_recording(empty, tmp_path / "rec")
    assert (folder / "gaze.csv").read_text() == "t,u,v,confidence\n"
    back = read_recording(folder)
    assert len(back.gaze) == 0 and back.poses == {} and back.gaze.uv_px.shape == (0, 2)


# ---------------------------------------------------------------------------- validation


def _edit_line(path: Path, line_no: int, column: str, value: str) -> None:
    lines = path.read_text().splitlines()
    header = lines[0].split(",")
    fields = lines[line_no - 1].split(",")
    fields[header.index(column)] = value
    lines[line_no - 1] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def folder(tmp_path) -> Path:
    return write_recording(_recording(), tmp_path / "rec")


def _error(folder: Path) -> str:
    with pytest.raises(RecordingError) as e:
        read_recording(folder)
    return str(e.value)


def test_bad_quaternion_names_file_line_and_column(folder):
    for column, value in (("qw", "0.42"), ("qx", "0"), ("qy", "0"), ("qz", "0")):
        _edit_line(folder / "poses.csv", 7, column, value)
    message = _error(folder)
    assert "poses.csv line 7: quaternion norm 0.42 (column qw..qz; must be 1 ± 0.001)" in message


def test_non_increasing_gaze_time(folder):
    _edit_line(folder / "gaze.csv", 9, "t", "0.1")
    assert re.search(r"gaze\.csv line 9: time 0\.1 is not after .*column t", _error(folder))


def test_non_increasing_time_of_one_body(folder):
    # poses.csv: head rows at 0, 1/30, ...; mug rows at 0.001, 0.0677, ... interleaved.
    lines = (folder / "poses.csv").read_text().splitlines()
    mug_lines = [i + 1 for i, line in enumerate(lines) if ",mug," in line]
    _edit_line(folder / "poses.csv", mug_lines[2], "t", "0.05")
    message = _error(folder)
    assert f"poses.csv line {mug_lines[2]}: time 0.05 is not after" in message
    assert "per body; body mug" in message


def test_unknown_body(folder):
    _edit_line(folder / "poses.csv", 4, "body", "cup")
    message = _error(folder)
    assert "poses.csv line 4: unknown body 'cup' (column body; known: " in message
    assert "coffee_can, coffee_can_lid, head, left_hand, mug, right_hand, spoon" in message


def test_bad_verb_hand_target_and_times_in_labels(folder):
    labels = folder / "labels.csv"
    original = labels.read_text()
    cases = [
        ("verb", "grab", "labels.csv line 3: verb 'grab' (column verb; allowed: manipulate, move,"),
        ("hand", "both", "labels.csv line 3: hand 'both' (column hand; allowed: left, right)"),
        ("target", "cup", "labels.csv line 3: target 'cup' is neither a meta object"),
        ("held", "kettle", "labels.csv line 3: held 'kettle' is neither"),
        ("t_end", "0.1", "labels.csv line 3: t_end 0.1 is not after t_start 0.1"),
    ]
    for column, value, expected in cases:
        labels.write_text(original)
        _edit_line(labels, 3, column, value)
        assert expected in _error(folder)


@pytest.mark.parametrize(
    "edit, expected",
    [
        (
            lambda m: m.update(dominant_hand="up"),
            "key 'dominant_hand' is 'up'; allowed: left, right",
        ),
        (lambda m: m.pop("pose_rate_hz"), "missing key 'pose_rate_hz' (required: activity,"),
        (lambda m: m.update(schema="recording@0"), "key 'schema' is 'recording@0'; must be"),
        (lambda m: m.update(trial="3"), "key 'trial' is '3'; must be an integer"),
        (lambda m: m["camera"].update(distortion=[0.0] * 6), "'camera.distortion' has 6 values"),
        (
            lambda m: m["camera"].update(fx=-1.0),
            "key 'camera.fx' is -1.0; must be a finite number > 0",
        ),
        (lambda m: m["camera"].update(focal=1.0), "unknown key 'camera.focal' (allowed: cx, cy,"),
        (lambda m: m["camera"].pop("head_T_camera"), "missing key 'camera.head_T_camera'"),
        (
            lambda m: m["camera"]["head_T_camera"].update(quat_wxyz=[2.0, 0, 0, 0]),
            "key 'camera.head_T_camera.quat_wxyz' has norm 2; must be 1 ± 0.001",
        ),
        (
            lambda m: m["objects"][1].update(name="mug"),
            "key 'objects[1].name' is 'mug': already used",
        ),
        (lambda m: m["objects"][0].update(name="head"), "key 'objects[0].name' is 'head'"),
        (
            lambda m: m["support_surface"].pop("height"),
            "'support_surface' needs 'height' (m) or 'mesh'",
        ),
    ],
)
def test_bad_meta_names_the_key_and_allowed_values(folder, edit, expected):
    meta = json.loads((folder / "meta.json").read_text())
    edit(meta)
    (folder / "meta.json").write_text(json.dumps(meta, indent=1))
    message = _error(folder)
    assert "meta.json: " in message and expected in message


def test_malformed_json_names_line_and_column(folder):
    (folder / "meta.json").write_text('{\n  "schema": "x",\n  oops\n}\n')
    assert "meta.json line 3 column 3: " in _error(folder)


@pytest.mark.parametrize(
    "file, edit, expected",
    [
        (
            "gaze.csv",
            ("confidence", "1.5"),
            "gaze.csv line 6: confidence 1.5 (column confidence; must be in [0, 1])",
        ),
        ("gaze.csv", ("confidence", ""), "gaze.csv line 6: '' is not a number (column confidence;"),
        ("gaze.csv", ("v", "3.5"), "gaze.csv line 6: only one of u, v is missing (columns u,v"),
        ("gaze.csv", ("t", "inf"), "gaze.csv line 6: inf is not finite (column t;"),
        ("poses.csv", ("y", "abc"), "poses.csv line 6: 'abc' is not a number (column y;"),
    ],
)
def test_bad_values_name_file_line_and_column(folder, file, edit, expected):
    _edit_line(folder / file, 6, *edit)
    assert expected in _error(folder)


def test_wrong_header_and_field_count(folder):
    gaze = folder / "gaze.csv"
    text = gaze.read_text()
    gaze.write_text(text.replace("t,u,v,confidence", "time,u,v,confidence", 1))
    assert "gaze.csv line 1: header is 'time,u,v,confidence'; must be 't,u,v,confidence'" in _error(
        folder
    )
    lines = text.splitlines()
    lines[5] += ",1"
    gaze.write_text("\n".join(lines) + "\n")
    assert "gaze.csv line 6: 5 fields; must be 4" in _error(folder)


def test_missing_file(folder):
    (folder / "poses.csv").unlink()
    assert "poses.csv: missing" in _error(folder)


def test_writer_refuses_what_the_reader_would_refuse(tmp_path):
    rec = _recording()
    rec.poses["head"].quat_wxyz[2] = [0.42, 0.0, 0.0, 0.0]
    with pytest.raises(RecordingError, match=r"poses\.csv line 5: quaternion norm 0\.42"):
        write_recording(rec, tmp_path / "rec")
    assert list(tmp_path.iterdir()) == []
    rec = _recording()
    rec.poses["cup"] = rec.poses.pop("mug")
    with pytest.raises(RecordingError, match="unknown body 'cup'"):
        write_recording(rec, tmp_path / "rec")
    rec = _recording()
    rec.meta.dominant_hand = "both"
    with pytest.raises(RecordingError, match="'dominant_hand' is 'both'; allowed: left, right"):
        write_recording(rec, tmp_path / "rec")


def test_validate_checks_relative_mesh_files(tmp_path):
    rec = _recording()
    rec.meta.objects[0] = ObjectEntry("mug", "meshes/mug.obj", (0.0, 0.0, 0.04))
    rec.meta.objects[1:] = []
    rec.labels = None
    folder = write_recording(rec, tmp_path / "rec")
    missing = r"key 'objects\[0\]\.mesh': 'meshes/mug\.obj' resolves to .*does not exist"
    with pytest.raises(RecordingError, match=missing):
        validate_recording(folder)
    (folder / "meshes").mkdir()
    (folder / "meshes" / "mug.obj").write_text("v 0 0 0\n")
    assert validate_recording(folder).meta.objects[0].name == "mug"


# ----------------------------------------------------------------------------- atomicity


def test_failed_write_leaves_no_folder_and_keeps_the_old_one(tmp_path, monkeypatch):
    calls = []
    real_write_bytes = Path.write_bytes

    def failing_write_bytes(self, data):
        calls.append(self.name)
        if len(calls) == 3:
            raise OSError("disk full")
        return real_write_bytes(self, data)

    monkeypatch.setattr(Path, "write_bytes", failing_write_bytes)
    with pytest.raises(OSError, match="disk full"):
        write_recording(_recording(), tmp_path / "rec")
    assert list(tmp_path.iterdir()) == []  # neither the folder nor a half-written temp folder

    monkeypatch.setattr(Path, "write_bytes", real_write_bytes)
    old = write_recording(_recording(labels=False), tmp_path / "rec")
    old_bytes = {f.name: f.read_bytes() for f in old.iterdir()}
    calls.clear()
    monkeypatch.setattr(Path, "write_bytes", failing_write_bytes)
    with pytest.raises(OSError, match="disk full"):
        write_recording(_recording(), tmp_path / "rec")
    assert [p.name for p in tmp_path.iterdir()] == ["rec"]
    assert {f.name: f.read_bytes() for f in old.iterdir()} == old_bytes


# ------------------------------------------------------------------------------- summary


def test_stream_stats_and_summary_of_a_known_stream():
    stats = stream_stats(np.array([0.0, 0.01, 0.02, 0.03, 0.10, 0.11]))
    assert stats["count"] == 6 and stats["duration_s"] == pytest.approx(0.11)
    assert stats["nominal_rate_hz"] == pytest.approx(100.0)
    assert stats["mean_rate_hz"] == pytest.approx(5 / 0.11)
    assert stats["gaps"] == 1 and stats["longest_gap_s"] == pytest.approx(0.07)
    summary = summarize_recording(_recording())
    assert summary["gaze"]["invalid_samples"] == 2 and summary["gaze"]["invalid_fraction"] == 0.1
    assert summary["poses"]["mug"]["count"] == 5 and summary["labels"] == 2
    text = format_summary(summary)
    assert "invalid 2 (10.0 %)" in text and "objects        mug, spoon, coffee_can" in text
