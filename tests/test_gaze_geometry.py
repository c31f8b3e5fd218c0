"""Gaze geometry: pose interpolation, first-hit ray casting, GOA, GOAS and the batch table."""

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from gaze_autonomy.errors import GazeError
from gaze_autonomy.gaze import angles, camera
from gaze_autonomy.gaze.gaze_table import GazeConfig, compute_gaze_table
from gaze_autonomy.gaze.pose_interpolation import interpolate_poses
from gaze_autonomy.gaze.raycast import NO_TARGET, cast_gaze, cast_rays
from gaze_autonomy.gaze.rays import world_gaze_rays
from gaze_autonomy.gaze.targets import GazeTargets, SupportPlane
from gaze_autonomy.recording.types import (
    BodyTrajectory,
    CameraIntrinsics,
    GazeSamples,
    Meta,
    ObjectEntry,
    PoseXyzQuat,
    Recording,
    SupportSurface,
)
from gaze_autonomy.transforms import (
    matrix_to_quat,
    quat_from_axis_angle,
    quat_from_rpy,
    quat_to_matrix,
)

TABLE_Z = 0.75
BOX_SIZE = 0.1
BALL_RADIUS = 0.05


def box_mesh() -> trimesh.Trimesh:
    """A 10 cm cube in its object frame (origin at the centre of its base, z up)."""
    mesh = trimesh.creation.box(extents=(BOX_SIZE,) * 3)
    mesh.apply_translation((0.0, 0.0, BOX_SIZE / 2))
    return mesh


def ball_mesh() -> trimesh.Trimesh:
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=BALL_RADIUS)
    mesh.apply_translation((0.0, 0.0, BALL_RADIUS))
    return mesh


def make_targets(half_extents=(math.inf, math.inf)) -> GazeTargets:
    return GazeTargets(
        names=("box", "ball"),
        meshes=[box_mesh(), ball_mesh()],
        com_O_m=[(0.0, 0.0, BOX_SIZE / 2), (0.0, 0.0, BALL_RADIUS)],
        support=SupportPlane(name="table", height_m=TABLE_Z, half_extents_xy_m=half_extents),
    )


# Box at x = 1 m straight ahead of the eye, ball 0.3 m to its left (+y); both on the table.
P_WO = np.array([[1.0, 0.0, TABLE_Z], [1.0, 0.3, TABLE_Z]])


def poses(n: int = 1, yaw_box: float = 0.0):
    p = np.broadcast_to(P_WO, (n, 2, 3)).copy()
    R = np.broadcast_to(np.eye(3), (n, 2, 3, 3)).copy()
    R[:, 0] = quat_to_matrix(quat_from_rpy(np.array([0.0, 0.0, yaw_box])))
    return p, R


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float).reshape(-1, 3)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


EYE = np.array([[0.0, 0.0, TABLE_Z + 0.05]])  # at the height of the objects' centres


# --- pose interpolation ---------------------------------------------------------------------


def test_slerp_at_gaze_times_matches_the_closed_form_rotation():
    # Head yawing at 1 rad/s about a tilted axis, poses at 100 Hz, queries at 60 Hz.
    axis = unit([0.3, -0.2, 1.0])[0]
    t_pose = np.arange(0.0, 1.0001, 0.01)
    traj = BodyTrajectory(
        t_s=t_pose,
        xyz_m=np.stack([t_pose, 2 * t_pose, np.ones_like(t_pose)], axis=1),
        quat_wxyz=quat_from_axis_angle(np.broadcast_to(axis, (len(t_pose), 3)), t_pose),
    )
    t = np.arange(0.0, 1.0, 1 / 60)
    p, q, ok = interpolate_poses(traj, t)
    assert ok.all()
    expected = quat_from_axis_angle(np.broadcast_to(axis, (len(t), 3)), t)
    # Both w-positive (quat_angle_rad's arccos cannot resolve below ~3e-8 rad).
    np.testing.assert_allclose(q, expected, atol=1e-12)
    np.testing.assert_allclose(p, np.stack([t, 2 * t, np.ones_like(t)], axis=1), atol=1e-12)


def test_pose_gaps_and_times_outside_the_stream_are_invalid():
    t_pose = np.array([0.0, 0.01, 0.02, 0.10, 0.11])  # 80 ms hole between 0.02 and 0.10
    traj = BodyTrajectory(
        t_s=t_pose, xyz_m=np.zeros((5, 3)), quat_wxyz=np.tile([1.0, 0, 0, 0], (5, 1))
    )
    t = np.array([-0.001, 0.0, 0.015, 0.05, 0.105, 0.11, 0.12])
    p, q, ok = interpolate_poses(traj, t, max_gap_s=0.05)
    assert ok.tolist() == [False, True, True, False, True, True, False]
    assert np.isnan(p[~ok]).all() and np.isnan(q[~ok]).all()
    assert interpolate_poses(traj, t, max_gap_s=0.1)[2][3]


def test_a_query_exactly_at_a_pose_sample_beside_a_gap_is_that_sample():
    # 60 Hz gaze meets 100 Hz poses exactly every 50 ms; the samples on either side of a
    # hole are known poses, the hole itself is not.
    t_pose = np.array([0.0, 0.01, 0.02, 0.10, 0.11])
    xyz = np.arange(15.0).reshape(5, 3)
    quat = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (5, 1)), np.arange(5) * 0.1)
    traj = BodyTrajectory(t_s=t_pose, xyz_m=xyz, quat_wxyz=quat)
    p, q, ok = interpolate_poses(traj, np.array([0.02, 0.0200001, 0.0999999, 0.10]), 0.05)
    assert ok.tolist() == [True, False, False, True]
    np.testing.assert_array_equal(p[[0, 3]], xyz[[2, 3]])
    np.testing.assert_allclose(q[[0, 3]], quat[[2, 3]], atol=1e-15)
    # A stream whose samples are all farther apart than the limit still answers at them.
    sparse = BodyTrajectory(t_s=t_pose[[0, 3]], xyz_m=xyz[[0, 3]], quat_wxyz=quat[[0, 3]])
    ok = interpolate_poses(sparse, np.array([0.0, 0.05, 0.10]), 0.05)[2]
    assert ok.tolist() == [True, False, True]


def test_non_finite_pose_rows_count_as_missing():
    t_pose = np.arange(0.0, 0.1, 0.01)
    xyz = np.zeros((10, 3))
    xyz[3:8] = np.nan  # 60 ms without the body
    traj = BodyTrajectory(t_s=t_pose, xyz_m=xyz, quat_wxyz=np.tile([1.0, 0, 0, 0], (10, 1)))
    ok = interpolate_poses(traj, np.array([0.015, 0.05, 0.085]), max_gap_s=0.05)[2]
    assert ok.tolist() == [True, False, True]


# --- ray casting ----------------------------------------------------------------------------


def test_first_hits_computed_by_hand():
    targets = make_targets()
    p, R = poses()
    # Straight ahead: the box's front face at x = 0.95.
    hits = cast_rays(targets, EYE, unit([1, 0, 0]), p, R)
    assert hits.index.tolist() == [0]
    np.testing.assert_allclose(hits.distance_m, [0.95], atol=1e-12)
    np.testing.assert_allclose(hits.p_W_m, [[0.95, 0.0, TABLE_Z + 0.05]], atol=1e-12)
    # Toward the ball's centre: its surface, one radius short (the icosphere's facets are
    # within 0.1 mm of the sphere).
    to_ball = P_WO[1] + [0, 0, BALL_RADIUS] - EYE[0]
    hits = cast_rays(targets, EYE, unit(to_ball), p, R)
    assert hits.index.tolist() == [1]
    assert abs(hits.distance_m[0] - (np.linalg.norm(to_ball) - BALL_RADIUS)) < 1e-4
    # Down at 45° from 0.45 m above the table: the table 0.45 m ahead.
    hits = cast_rays(targets, np.array([[0.0, 0.0, TABLE_Z + 0.45]]), unit([1, 0, -1]), p, R)
    assert hits.index.tolist() == [2]
    np.testing.assert_allclose(hits.p_W_m, [[0.45, 0.0, TABLE_Z]], atol=1e-12)
    # Up, away from everything.
    hits = cast_rays(targets, EYE, unit([1, 0, 1]), p, R)
    assert hits.index.tolist() == [NO_TARGET] and np.isnan(hits.p_W_m).all()


def test_objects_are_hit_at_their_current_pose():
    targets = make_targets()
    p, R = poses(yaw_box=np.pi / 4)
    # A box turned 45° shows its edge: x = 1 - 0.05·√2.
    hits = cast_rays(targets, EYE, unit([1, 0, 0]), p, R)
    np.testing.assert_allclose(hits.distance_m, [1.0 - 0.05 * math.sqrt(2)], atol=1e-12)
    p[0, 0, 2] += 0.5  # lifted above the line of sight: the ray reaches the far side (none)
    assert cast_rays(targets, EYE, unit([1, 0, 0]), p, R).index.tolist() == [NO_TARGET]


def test_nearer_object_occludes_the_farther_one():
    targets = make_targets()
    p, R = poses()
    p[0, 1] = [2.0, 0.0, TABLE_Z]  # ball behind the box on the same line of sight
    hits = cast_rays(targets, EYE, unit([1, 0, 0]), p, R)
    assert hits.index.tolist() == [0]
    p[0, 0] = [3.0, 0.0, TABLE_Z]  # now the box is behind the ball
    hits = cast_rays(targets, EYE, unit([1, 0, 0]), p, R)
    assert hits.index.tolist() == [1]
    assert abs(hits.distance_m[0] - (2.0 - BALL_RADIUS)) < 1e-4


def test_bounded_table_and_nan_rays():
    targets = make_targets(half_extents=(0.6, 0.4))
    p, R = poses(2)
    origin = np.array([[0.0, 0.0, TABLE_Z + 0.45], [np.nan, 0.0, 1.0]])
    # 0.45 m ahead is on the 1.2 m × 0.8 m table; 0.9 m ahead (the ray at 26.6°) is beyond it.
    d = np.concatenate([unit([2, 0, -1]), [[np.nan, np.nan, np.nan]]])
    hits = cast_rays(targets, origin, d, p, R)
    assert hits.index.tolist() == [NO_TARGET, NO_TARGET]
    hits = cast_rays(targets, origin[:1], unit([1, 0, -1]), p[:1], R[:1])
    assert hits.index.tolist() == [2]


def test_angular_tolerance_catches_a_near_miss_only_when_enabled():
    targets = make_targets()
    p, R = poses()
    centre = P_WO[1] + [0, 0, BALL_RADIUS] - EYE[0]
    dist = np.linalg.norm(centre)
    # Aim 1° beyond the ball's angular radius, to its left (+y side seen from the eye).
    miss = math.asin(BALL_RADIUS / dist) + math.radians(1.0)
    yaw = math.atan2(centre[1], centre[0]) + miss
    d = unit([math.cos(yaw), math.sin(yaw), 0.0])
    assert cast_gaze(targets, EYE, d, p, R).index.tolist() == [NO_TARGET]
    hits = cast_gaze(targets, EYE, d, p, R, cone_rad=math.radians(2.0))
    assert hits.index.tolist() == [1]
    assert abs(np.linalg.norm(hits.p_W_m[0] - (P_WO[1] + [0, 0, BALL_RADIUS])) - 0.05) < 1e-3
    # A central hit on the box is never replaced by a cone hit.
    assert cast_gaze(targets, EYE, unit([1, 0, 0]), p, R, math.radians(2.0)).index[0] == 0


def _all_hit_distances(targets, origin, d, p, R) -> list[float]:
    """Every intersection of one ray with every posed mesh and the plane (trimesh, float64)."""
    from trimesh.ray.ray_triangle import RayMeshIntersector

    out = []
    for k, mesh in enumerate(targets.meshes):
        posed = mesh.copy()
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = R[0, k], p[0, k]
        posed.apply_transform(X)
        loc, _, _ = RayMeshIntersector(posed).intersects_location(origin, d, multiple_hits=True)
        out += list(np.linalg.norm(np.reshape(loc, (-1, 3)) - origin[0], axis=1))
    with np.errstate(divide="ignore", over="ignore"):
        t_plane = (TABLE_Z - origin[0, 2]) / d[0, 2]
    if 0 < t_plane < np.inf:
        out.append(t_plane)
    return out


@settings(max_examples=60, deadline=None)
@given(
    st.floats(-0.3, 0.5), st.floats(-0.5, 0.5), st.floats(0.78, 1.3),
    st.floats(-0.6, 0.6), st.floats(-0.7, 0.1), st.floats(-np.pi, np.pi),
)
def test_reported_hit_is_never_farther_than_any_hit(x, y, z, yaw, pitch, box_yaw):
    targets = make_targets()
    p, R = poses(yaw_box=box_yaw)
    origin = np.array([[x, y, z]])
    d = unit([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    hits = cast_rays(targets, origin, d, p, R)
    every = _all_hit_distances(targets, origin, d, p, R)
    if hits.index[0] == NO_TARGET:
        assert not every
    else:
        assert hits.distance_m[0] <= min(every) + 1e-6
        np.testing.assert_allclose(hits.p_W_m[0], origin[0] + hits.distance_m[0] * d[0])
    goa = angles.gaze_object_angles(targets, origin, d, p, R)
    assert ((goa >= 0) & (goa <= np.pi)).all()


# --- GOA ------------------------------------------------------------------------------------


def test_goa_by_hand():
    targets = make_targets()
    p, R = poses(3)
    d = np.concatenate([unit([1, 0, 0]), unit([1, 0, -1]), unit([-1, 0, 0])])
    goa = angles.gaze_object_angles(targets, np.repeat(EYE, 3, axis=0), d, p, R)
    # Straight at the box's centre of mass; the ball's is 0.3 m to the side at 1 m.
    np.testing.assert_allclose(goa[0], [0.0, math.atan2(0.3, 1.0), np.pi / 2], atol=1e-7)
    # The support's GOA is the angle from straight down: 45° for a ray 45° below the horizon.
    np.testing.assert_allclose(goa[1, 2], np.pi / 4, atol=1e-12)
    np.testing.assert_allclose(goa[2, :2], [np.pi, np.pi - math.atan2(0.3, 1.0)], atol=1e-7)


# --- GOAS -----------------------------------------------------------------------------------


def test_goas_of_a_ramp_is_its_slope_and_restarts_after_gaps():
    t = np.arange(20) / 60.0
    goa = np.stack([0.5 + 2.0 * t, 1.0 - 0.5 * t], axis=1)
    valid = np.ones(20, dtype=bool)
    valid[8] = False
    goa[8] = np.nan
    goas = angles.goas_rad_s(t, goa, valid, window=5)
    assert goas[0].tolist() == [0.0, 0.0]  # no past yet
    np.testing.assert_allclose(goas[1:8], np.tile([2.0, -0.5], (7, 1)), atol=1e-9)
    assert np.isnan(goas[8]).all()
    assert goas[9].tolist() == [0.0, 0.0]  # a new run after the gap
    np.testing.assert_allclose(goas[10:], np.tile([2.0, -0.5], (10, 1)), atol=1e-9)
    # Two valid samples further apart than the gap limit also restart the run.
    t_gap = t.copy()
    t_gap[12:] += 0.1
    assert angles.goas_rad_s(t_gap, goa, valid, window=5)[12].tolist() == [0.0, 0.0]


def test_goas_is_causal_and_the_online_update_matches_the_batch():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.014, 0.019, 60))
    goa = rng.uniform(0.0, np.pi, (60, 3))
    valid = rng.uniform(size=60) > 0.15
    goa[~valid] = np.nan
    batch = angles.goas_rad_s(t, goa, valid, window=5)
    # Changing the future does not change the past.
    later = goa.copy()
    later[40:] += 1.0
    np.testing.assert_array_equal(angles.goas_rad_s(t, later, valid, window=5)[:40], batch[:40])
    ht, hg, count = angles.goas_history_init(3, window=5)
    for i in range(60):
        ht, hg, count, step = angles.goas_update(ht, hg, count, t[i], goa[i], bool(valid[i]))
        np.testing.assert_array_equal(step, batch[i])


def test_goas_suppresses_tracker_noise_as_documented():
    # 0.1° white noise on a constant GOA at 60 Hz: GOAS noise ≈ 1.9 °/s (raw difference: 8.5).
    rng = np.random.default_rng(0)
    t = np.arange(6000) / 60.0
    goa = 1.0 + np.radians(0.1) * rng.standard_normal((6000, 1))
    goas = angles.goas_rad_s(t, goa, np.ones(6000, dtype=bool), window=5)
    std_deg_s = np.degrees(goas[10:].std())
    predicted = 0.1 * math.sqrt(12 / (5 * 24)) * 60
    assert abs(std_deg_s - predicted) < 0.1 * predicted
    assert std_deg_s < 0.3 * np.degrees(np.diff(goa[:, 0]).std() * 60)


# --- rays and the batch table ---------------------------------------------------------------

# Head frame: x forward, y left, z up; the scene camera looks along x with image x to the
# right (-y) and image y down (-z).
R_HC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
HEAD_T_CAMERA = PoseXyzQuat(xyz=(0.0, 0.0, 0.0), quat_wxyz=tuple(matrix_to_quat(R_HC)))
CAM = CameraIntrinsics(
    width=640, height=480, fx=400.0, fy=400.0, cx=320.0, cy=240.0,
    distortion=(-0.2, 0.05, 0.0005, -0.0003, 0.0),
)
HEAD_P = np.array([0.0, 0.0, 1.2])


def pixel_of(p_W) -> np.ndarray:
    p_C = camera.world_points_to_camera(
        np.atleast_2d(p_W), HEAD_P[None], np.array([[1.0, 0, 0, 0]]), HEAD_T_CAMERA
    )
    return camera.project_points(p_C, CAM)[0]


@settings(max_examples=50, deadline=None)
@given(st.floats(-0.5, 639.5), st.floats(-0.5, 479.5), st.floats(-np.pi, np.pi))
def test_world_rays_are_unit_and_start_at_the_camera(u, v, yaw):
    q = quat_from_rpy(np.array([[0.1, -0.2, yaw]]))
    origin, d, valid = world_gaze_rays(
        np.array([[u, v]]), np.array([0.9]), CAM, HEAD_T_CAMERA, HEAD_P[None], quat_to_matrix(q)
    )
    assert valid.all()
    np.testing.assert_allclose(origin, HEAD_P[None])
    assert abs(np.linalg.norm(d) - 1.0) < 1e-12


def write_recording(tmp_path, uv, confidence, t_s, head_t=None) -> Recording:
    box_mesh().export(tmp_path / "box.obj")
    ball_mesh().export(tmp_path / "ball.obj")
    head_t = np.arange(-0.1, 1.0, 0.01) if head_t is None else head_t
    m = len(head_t)
    still = lambda xyz: BodyTrajectory(  # noqa: E731
        t_s=head_t, xyz_m=np.tile(xyz, (m, 1)), quat_wxyz=np.tile([1.0, 0, 0, 0], (m, 1))
    )
    meta = Meta(
        subject="s01", activity="test", trial=1, dominant_hand="right", gaze_rate_hz=60.0,
        pose_rate_hz=100.0, camera=CAM, head_T_camera=HEAD_T_CAMERA,
        objects=[
            ObjectEntry("box", "box.obj", (0.0, 0.0, BOX_SIZE / 2)),
            ObjectEntry("ball", "ball.obj", (0.0, 0.0, BALL_RADIUS)),
        ],
        support_surface=SupportSurface(name="table", height=TABLE_Z),
    )
    return Recording(
        meta=meta,
        gaze=GazeSamples(t_s=t_s, uv_px=uv, confidence=confidence),
        poses={"head": still(HEAD_P), "box": still(P_WO[0]), "ball": still(P_WO[1])},
    )


def test_gaze_table_of_a_recording_known_answers_and_invalid_samples(tmp_path):
    t = np.arange(12) / 60.0
    box_centre = P_WO[0] + [0, 0, BOX_SIZE / 2]
    uv = np.tile(pixel_of(box_centre), (12, 1))
    uv[6:] = pixel_of(P_WO[1] + [0, 0, BALL_RADIUS])
    confidence = np.full(12, 0.95)
    uv[2] = np.nan  # blink
    confidence[3] = 0.4  # below the 0.6 threshold
    uv[4] = [700.0, 100.0]  # off the 640-pixel-wide image
    uv[9] = pixel_of([1.5, -0.2, TABLE_Z])  # on the table
    rec = write_recording(tmp_path, uv, confidence, t)
    table = compute_gaze_table(rec, GazeConfig(), base_dir=tmp_path)
    assert table.column_names == ("box", "ball", "table")
    assert table.valid.tolist() == [True] * 2 + [False] * 3 + [True] * 7
    assert table.gaze_object_name.tolist() == (
        ["box"] * 2 + [""] * 3 + ["box", "ball", "ball", "ball", "table", "ball", "ball"]
    )
    # The ray from the eye (1.2 m) to the box centre (0.8 m, 1 m ahead) meets its front face
    # x = 0.95 at z = 1.2 - 0.4 · 0.95.
    np.testing.assert_allclose(table.hit_W_m[0], [0.95, 0.0, 1.2 - 0.38], atol=1e-6)
    np.testing.assert_allclose(table.hit_W_m[9], [1.5, -0.2, TABLE_Z], atol=1e-6)
    np.testing.assert_allclose(table.goa_rad[0, 0], 0.0, atol=1e-6)
    assert np.isnan(table.goa_rad[2:5]).all() and np.isnan(table.goas_rad_s[2:5]).all()
    assert np.isnan(table.ray_dir_W[2:5]).all()
    assert table.goas_rad_s[5].tolist() == [0.0, 0.0, 0.0]  # first sample after the gap
    np.testing.assert_allclose(table.goas_rad_s[1], 0.0, atol=1e-6)  # a steady fixation
    assert table.goas_rad_s[6, 0] > 1.0  # the saccade from the box to the ball


def test_gaze_table_invalid_without_head_pose_and_config_errors(tmp_path):
    t = np.arange(6) / 60.0
    uv = np.tile(pixel_of(P_WO[0] + [0, 0, 0.05]), (6, 1))
    rec = write_recording(tmp_path, uv, np.ones(6), t, head_t=np.array([0.0, 0.01, 0.02, 0.09]))
    table = compute_gaze_table(rec, base_dir=tmp_path)
    # Head poses cover 0–20 ms, then a 70 ms hole: only t = 0 and 16.7 ms are valid.
    assert table.valid.tolist() == [True, True, False, False, False, False]
    assert table.gaze_object.tolist() == [0, 0, -1, -1, -1, -1]
    with pytest.raises(GazeError, match="min_confidence"):
        compute_gaze_table(rec, GazeConfig(min_confidence=1.5), base_dir=tmp_path)
    with pytest.raises(GazeError, match=r"goas_window is 5\.0; expected an integer >= 2"):
        compute_gaze_table(rec, GazeConfig(goas_window=5.0), base_dir=tmp_path)
    with pytest.raises(GazeError, match="GOAS window is 1; expected an integer >= 2"):
        angles.goas_rad_s(t, np.zeros((6, 1)), np.ones(6, dtype=bool), window=1)
    del rec.poses["ball"]
    with pytest.raises(
        GazeError, match=r"poses.csv: no poses for body 'ball' .*; bodies with poses: box, head"
    ):
        compute_gaze_table(rec, base_dir=tmp_path)
    rec.poses.clear()  # an eye-tracker import: no motion capture at all
    with pytest.raises(GazeError, match=r"no poses for body 'head' .*; bodies with poses: none"):
        compute_gaze_table(rec, base_dir=tmp_path)


# --- the online one-sample paths are the batch, bit for bit ---------------------------------
# One sample (the 60 Hz step) runs on plain floats; these properties hold it to the
# vectorised path: the same numbers, not merely close ones, so the gaze object never differs.

# A bounded table, turned and off-centre, so that the outline test is exercised too.
TURNED_TABLE = SupportPlane(
    name="table", height_m=TABLE_Z, center_xy_m=(0.9, 0.1), half_extents_xy_m=(0.6, 0.4),
    yaw_rad=0.4,
)
AXES = [(1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0)]


def turned_table_targets() -> GazeTargets:
    return GazeTargets(
        names=("box", "ball"),
        meshes=[box_mesh(), ball_mesh()],
        com_O_m=[(0.0, 0.0, BOX_SIZE / 2), (0.0, 0.0, BALL_RADIUS)],
        support=TURNED_TABLE,
    )


# One ray: origin, and a direction aimed at a point near an object's centre (±8 cm, so
# grazing and missing its box as often as hitting it), or along an axis (exact zeros).
ray_strategy = st.tuples(
    st.tuples(st.floats(-0.3, 1.5), st.floats(-0.6, 0.6), st.floats(0.7, 1.4)),
    st.sampled_from([0, 1]),
    st.tuples(*[st.floats(-0.08, 0.08)] * 3),
    st.sampled_from([None, *AXES]),
)
# Object pose: roll, pitch, yaw (with exact quarter turns), and a shift along x.
pose_strategy = st.tuples(
    st.sampled_from([0.0, 0.3, np.pi / 2]), st.sampled_from([0.0, -0.2, np.pi / 2]),
    st.floats(-np.pi, np.pi), st.floats(-0.2, 0.2),
)


def rays_and_poses(rays, object_poses):
    """(origin (M + 1, 3), unit dir, p_WO (M + 1, 2, 3), R_WO) of the drawn rays, with a
    NaN ray last (so that there are always two or more: the vectorised path)."""
    p = np.tile(P_WO, (len(rays) + 1, 1, 1))
    R = np.empty((len(rays) + 1, 2, 3, 3))
    for k, (roll, pitch, yaw, dx) in enumerate(object_poses):
        p[:, k, 0] += dx
        R[:, k] = quat_to_matrix(quat_from_rpy(np.array([roll, pitch, yaw])))
    origin, direction = [], []
    for o, k, offset, axis in rays:
        aim = p[0, k] + R[0, k] @ (np.array([0.0, 0.0, 0.05]) + offset)
        origin.append(o)
        direction.append(unit(axis if axis is not None else aim - np.array(o))[0])
    origin.append([np.nan] * 3)
    direction.append([np.nan] * 3)
    return np.array(origin), np.array(direction), p, R


@settings(max_examples=150, deadline=None)
@given(st.lists(ray_strategy, min_size=1, max_size=6), st.tuples(pose_strategy, pose_strategy))
def test_one_ray_cast_and_angles_equal_the_batch_bit_for_bit(rays, object_poses):
    targets = turned_table_targets()
    origin, d, p, R = rays_and_poses(rays, object_poses)
    batch = cast_rays(targets, origin, d, p, R)
    goa = angles.gaze_object_angles(targets, origin, d, p, R)
    for i in range(len(origin)):
        row = slice(i, i + 1)
        one = cast_rays(targets, origin[row], d[row], p[row], R[row])
        assert one.index.tolist() == batch.index[row].tolist()
        np.testing.assert_array_equal(one.distance_m, batch.distance_m[row])
        np.testing.assert_array_equal(one.p_W_m, batch.p_W_m[row])
        np.testing.assert_array_equal(
            angles.gaze_object_angles(targets, origin[row], d[row], p[row], R[row]), goa[row]
        )


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.sampled_from(["on", "off", "nan"]), st.floats(0.0, 1.0),
            st.floats(-np.pi, np.pi), st.booleans(), st.booleans(),
        ),
        min_size=2, max_size=6,
    ),
    st.floats(-0.5, 639.5), st.floats(-0.5, 479.5),
)
def test_one_sample_world_ray_equals_the_batch_bit_for_bit(samples, u, v):
    pixel = {"on": [u, v], "off": [u + 700.0, v], "nan": [np.nan, np.nan]}
    uv = np.array([pixel[kind] for kind, *_ in samples])
    confidence = np.array([c for _, c, *_ in samples])
    q = quat_from_rpy(np.array([[0.1, -0.2, yaw] for _, _, yaw, *_ in samples]))
    p_WH = np.tile(HEAD_P, (len(samples), 1))
    p_WH[[not known for *_, known, _ in samples]] = np.nan  # head pose unknown
    valid_in = np.array([flag for *_, flag in samples])
    args = (CAM, HEAD_T_CAMERA)
    batch = world_gaze_rays(uv, confidence, *args, p_WH, quat_to_matrix(q), 0.6, valid_in)
    for i in range(len(samples)):
        row = slice(i, i + 1)
        one = world_gaze_rays(
            uv[row], confidence[row], *args, p_WH[row], quat_to_matrix(q[row]), 0.6,
            valid_in[row],
        )
        for a, b in zip(one, batch, strict=True):
            np.testing.assert_array_equal(a, b[row])


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.sampled_from([1 / 60, 1 / 60, 1 / 50, 0.1]), st.booleans(),
                  st.floats(0.0, np.pi), st.floats(0.0, np.pi)),
        min_size=1, max_size=25,
    ),
    st.integers(2, 7),
)
def test_online_goas_equals_the_batch_bit_for_bit_for_any_window_and_gaps(samples, window):
    t = np.cumsum([dt for dt, *_ in samples])
    valid = np.array([ok for _, ok, *_ in samples])
    goa = np.array([g for *_, g0, g1 in samples for g in (g0, g1)]).reshape(-1, 2)
    goa[~valid] = np.nan
    batch = angles.goas_rad_s(t, goa, valid, window=window)
    history = angles.goas_history_init(2, window=window)
    for i in range(len(t)):
        *history, step = angles.goas_update(*history, t[i], goa[i], bool(valid[i]))
        np.testing.assert_array_equal(step, batch[i])


def test_one_ray_path_skips_no_object_whose_box_corner_the_ray_grazes():
    # The one-ray path skips objects by a bounding sphere about their frame origin, through
    # their (padded) boxes' farthest corners. Rays tangent to that sphere at (and 1e-8 of
    # the way either side of) the box's top corners, the points nearest the sphere, must
    # still give the batch's answers.
    targets = turned_table_targets()
    rng = np.random.default_rng(5)
    p, R = poses(yaw_box=0.3)
    p[0, 0, 2] += 0.3  # held up in the air: no table in front of it
    R[0, 0] = R[0, 0] @ quat_to_matrix(quat_from_rpy(np.array([0.2, -0.1, 0.0])))
    half = BOX_SIZE / 2
    top_O = np.array([[x, y, BOX_SIZE] for x in (-half, half) for y in (-half, half)])
    aims, directions = [], []
    for scale in (1.0 - 1e-8, 1.0, 1.0 + 1e-8):
        for corner in top_O * scale:
            radial = R[0, 0] @ corner
            for _ in range(4):
                tangent = np.cross(radial, rng.normal(size=3))
                aims.append(p[0, 0] + radial)
                directions.append(tangent / np.linalg.norm(tangent))
    d = np.array(directions)
    origin = np.array(aims) - 0.6 * d
    n = len(d)
    batch = cast_rays(targets, origin, d, np.repeat(p, n, 0), np.repeat(R, n, 0))
    assert (batch.index == 0).sum() >= n / 4  # the box's corners are hit, not all missed
    for i in range(n):
        one = cast_rays(targets, origin[i : i + 1], d[i : i + 1], p, R)
        assert one.index[0] == batch.index[i]
        assert one.distance_m[0] == batch.distance_m[i]


def test_a_ray_cut_to_its_box_never_reaches_the_next_mesh_in_the_merged_caster():
    # Ball first: in the merged caster the box's mesh lies 10 cm beyond the ball's box along
    # x. A ray along +x through a corner of the ball's box misses the sphere; uncut, it would
    # go on to the box's copy. Here the real box stands behind the eye, out of the way.
    targets = GazeTargets(
        ("ball", "box"), [ball_mesh(), box_mesh()], [(0, 0, BALL_RADIUS), (0, 0, BOX_SIZE / 2)],
        SupportPlane(height_m=TABLE_Z),
    )
    p = np.array([[[1.0, 0.0, TABLE_Z], [-2.0, 0.0, TABLE_Z]]] * 2)
    R = np.broadcast_to(np.eye(3), (2, 2, 3, 3))
    corner = 0.9 * BALL_RADIUS
    origin = np.array([[0.0, corner, TABLE_Z + BALL_RADIUS + corner]] * 2)
    d = np.array([[1.0, 0.0, 0.0]] * 2)
    assert cast_rays(targets, origin, d, p, R).index.tolist() == [NO_TARGET] * 2
    assert cast_rays(targets, origin[:1], d[:1], p[:1], R[:1]).index.tolist() == [NO_TARGET]
    # Through the ball's centre: the ball.
    origin[:, 1:] = [0.0, TABLE_Z + BALL_RADIUS]
    assert cast_rays(targets, origin[:1], d[:1], p[:1], R[:1]).index.tolist() == [0]
