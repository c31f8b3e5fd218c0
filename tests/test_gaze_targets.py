"""Gaze targets: meshes and centres of mass from a recording or the catalogue, the support plane."""

import math

import numpy as np
import pytest
import trimesh

from gaze_autonomy.errors import GazeError
from gaze_autonomy.gaze.raycast import cast_rays
from gaze_autonomy.gaze.targets import (
    GazeTargets,
    SupportPlane,
    support_plane_from_recording,
    support_plane_from_scenario,
    targets_from_catalogue,
)
from gaze_autonomy.recording.types import (
    CameraIntrinsics,
    GazeSamples,
    Meta,
    PoseXyzQuat,
    Recording,
    SupportSurface,
)
from gaze_autonomy.transforms import quat_from_rpy, quat_to_matrix


def recording_with_support(support: SupportSurface) -> Recording:
    meta = Meta(
        subject="s", activity="a", trial=1, dominant_hand="left", gaze_rate_hz=60.0,
        pose_rate_hz=100.0, camera=CameraIntrinsics(640, 480, 500.0, 500.0, 320.0, 240.0),
        head_T_camera=PoseXyzQuat(), objects=[], support_surface=support,
    )
    empty = GazeSamples(np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    return Recording(meta=meta, gaze=empty, poses={})


def test_support_mesh_bounds_the_plane_and_gives_its_height(tmp_path):
    top = trimesh.creation.box(extents=(1.0, 0.6, 0.03))
    top.apply_translation((0.5, 0.1, 0.735))  # top face at z = 0.75, x 0..1, y -0.2..0.4
    top.export(tmp_path / "table.obj")
    plane = support_plane_from_recording(
        recording_with_support(SupportSurface(name="desk", mesh="table.obj")), tmp_path
    )
    assert plane.name == "desk"
    assert plane.height_m == pytest.approx(0.75)
    assert plane.center_xy_m == pytest.approx((0.5, 0.1))
    assert plane.half_extents_xy_m == pytest.approx((0.5, 0.3))
    with pytest.raises(GazeError, match="neither a height nor a mesh"):
        support_plane_from_recording(recording_with_support(SupportSurface()), tmp_path)


def test_yawed_outline_of_a_scenario_table():
    from gaze_autonomy.scene.scenario import load_scenario

    scenario = load_scenario("powdered_drink")
    plane = support_plane_from_scenario(scenario)
    assert plane.height_m == scenario.table.xyz[2]
    assert plane.half_extents_xy_m == (0.6, 0.4)
    turned = SupportPlane(height_m=0.0, half_extents_xy_m=(0.6, 0.1), yaw_rad=math.pi / 2)
    down = np.array([[0.0, 0.0, -1.0]])
    no_objects = (np.zeros((1, 0, 3)), np.zeros((1, 0, 3, 3)))
    targets = GazeTargets((), [], np.zeros((0, 3)), turned)
    # Turned by 90°, the 1.2 m side lies along y: (0, 0.5) is on it, (0.5, 0) is not.
    assert cast_rays(targets, np.array([[0.0, 0.5, 1.0]]), down, *no_objects).index[0] == 0
    assert cast_rays(targets, np.array([[0.5, 0.0, 1.0]]), down, *no_objects).index[0] == -1


def test_catalogue_targets_of_an_activity_are_hit_where_the_scenario_puts_them():
    from gaze_autonomy.activity_objects import activity_objects
    from gaze_autonomy.scene.catalogue import center_of_mass_m
    from gaze_autonomy.scene.scenario import load_scenario

    scenario = load_scenario("powdered_drink")
    names = activity_objects("powdered_drink").objects
    targets = targets_from_catalogue(names, support_plane_from_scenario(scenario))
    assert targets.column_names == (*names, "table")
    placed = {p.name: p for p in scenario.objects if not p.seated_on}
    # From 0.5 m above each free-standing object, straight down through its centre of mass:
    # the first hit is that object (its top), never the table under it.
    for name, placement in placed.items():
        k = targets.column(name)
        p_WO = np.zeros((1, len(names), 3))
        R_WO = np.broadcast_to(np.eye(3), (1, len(names), 3, 3)).copy()
        p_WO[0, :, 2] = -10.0  # the other objects out of the way
        p_WO[0, k] = placement.pose.xyz
        R_WO[0, k] = quat_to_matrix(quat_from_rpy(np.radians(placement.pose.rpy_deg)))
        com_W = p_WO[0, k] + R_WO[0, k] @ center_of_mass_m(name)
        hits = cast_rays(targets, (com_W + [0, 0, 0.5])[None], np.array([[0, 0, -1.0]]), p_WO, R_WO)
        assert hits.index[0] == k, name


def test_targets_reject_inconsistent_inputs():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    with pytest.raises(GazeError, match="2 object names, 1 meshes"):
        GazeTargets(("a", "b"), [box], np.zeros((1, 3)), SupportPlane())
    with pytest.raises(GazeError, match="must be unique"):
        GazeTargets(("table",), [box], np.zeros((1, 3)), SupportPlane(name="table"))
    targets = GazeTargets(("a",), [box], np.zeros((1, 3)), SupportPlane())
    with pytest.raises(GazeError, match="'b' is not a gaze target; targets: a, table"):
        targets.column("b")


def test_without_embree_the_trimesh_caster_finds_the_same_first_hits(monkeypatch):
    import sys

    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    box.apply_translation((0.0, 0.0, 0.05))
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.05)
    ball.apply_translation((0.0, 0.0, 0.05))

    def targets():
        table = SupportPlane(half_extents_xy_m=(0.3, 0.3))
        # The ball first: in the merged caster the box's mesh lies beyond the ball's box.
        return GazeTargets(("ball", "box"), [ball, box], np.zeros((2, 3)), table)

    embree = targets()
    monkeypatch.setitem(sys.modules, "embreex", None)  # `import embreex` now fails
    fallback = targets()
    assert (embree.caster.backend, fallback.caster.backend) == ("embree", "trimesh")
    # Rays from around the two objects (the ball behind the box for some) toward random
    # points near them: hits, misses and occlusions alike.
    rng = np.random.default_rng(2)
    n = 60
    p_WO = np.tile([[0.2, 0.05, 0.75], [0.0, 0.0, 0.75]], (n, 1, 1))
    turns = quat_from_rpy(np.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.4]]))
    R_WO = np.tile(quat_to_matrix(turns), (n, 1, 1, 1))
    aim = p_WO[:, 1] + rng.uniform(-0.1, 0.3, (n, 3)) * [1.0, 0.5, 0.5] + [0, 0, 0.05]
    origin = aim + rng.normal(size=(n, 3)) * [0.5, 0.5, 0.1] + [-0.6, 0.0, 0.3]
    d = (aim - origin) / np.linalg.norm(aim - origin, axis=1, keepdims=True)
    a = cast_rays(embree, origin, d, p_WO, R_WO)
    b = cast_rays(fallback, origin, d, p_WO, R_WO)
    assert set(a.index.tolist()) >= {-1, 0, 1, 2}
    assert a.index.tolist() == b.index.tolist()
    np.testing.assert_allclose(a.distance_m, b.distance_m, atol=1e-9)
    one = cast_rays(fallback, origin[:1], d[:1], p_WO[:1], R_WO[:1])
    assert one.index[0] == b.index[0] and one.distance_m[0] == b.distance_m[0]
