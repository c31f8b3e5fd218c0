"""Tests of the object catalogue: names, YCB figures, frames, grasps, regions, mesh access."""

import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from gaze_autonomy.activity_objects import shipped_activity_objects
from gaze_autonomy.errors import ModelError
from gaze_autonomy.scene import catalogue
from gaze_autonomy.scene.packages import resolve_uri

CONTAINERS = ("mug", "pitcher", "coffee_can", "spray_bottle")
LIDS = ("pitcher_lid", "coffee_can_lid", "spray_bottle_cap")


def _rotation(rpy) -> np.ndarray:
    from pydrake.math import RollPitchYaw, RotationMatrix

    return RotationMatrix(RollPitchYaw(rpy)).matrix()


def _seat(lid: str) -> np.ndarray:
    return np.array(
        catalogue.object_spec(catalogue.object_spec(lid).fits_on).frames["lid_seat"].xyz_m
    )


# --- Names and activities -------------------------------------------------------------------
def test_names_and_activities_follow_the_papers_table_1():
    assert len(set(catalogue.OBJECT_NAMES)) == 9
    used = {n for names in shipped_activity_objects().values() for n in names}
    assert used == set(catalogue.OBJECT_NAMES)
    assert catalogue.SUPPORT_SURFACE_NAME not in catalogue.OBJECT_NAMES
    assert [catalogue.object_spec(n).name for n in catalogue.OBJECT_NAMES] == list(
        catalogue.OBJECT_NAMES
    )


def test_unknown_object_errors_name_the_valid_objects():
    for call in (catalogue.object_spec, catalogue.object_sdf_uri, catalogue.object_mesh_uri):
        with pytest.raises(ModelError, match="'mugg' is not in the catalogue") as error:
            call("mugg")
        for name in catalogue.OBJECT_NAMES:
            assert name in str(error.value)
    with pytest.raises(ModelError, match="table"):
        catalogue.object_mesh("tabel")


def test_uris_name_the_committed_files():
    for name in (*catalogue.OBJECT_NAMES, catalogue.SUPPORT_SURFACE_NAME):
        sdf = catalogue.object_sdf_uri(name)
        assert sdf.startswith("package://gaze_autonomy/sdf/") and sdf.endswith(f"/{name}.sdf")
        assert resolve_uri(sdf).is_file()
        assert resolve_uri(catalogue.object_mesh_uri(name)).is_file()


def test_object_mesh_is_loaded_once_and_in_the_object_frame():
    mesh = catalogue.object_mesh("mug")
    assert catalogue.object_mesh("mug") is mesh
    assert isinstance(mesh, trimesh.Trimesh)
    np.testing.assert_allclose(
        mesh.bounds[1] - mesh.bounds[0], catalogue.object_spec("mug").extents_m, atol=1e-6
    )
    assert mesh.bounds[0][2] == pytest.approx(0.0)


def test_center_of_mass_of_empty_containers():
    for name in catalogue.OBJECT_NAMES:
        com = catalogue.center_of_mass_m(name)
        assert com.shape == (3,)
        lo, hi = catalogue.object_mesh(name).bounds
        assert np.all(com > lo) and np.all(com < hi)
    # Round cans are symmetric; the mug's handle pulls its centre of mass toward +x.
    np.testing.assert_allclose(catalogue.center_of_mass_m("coffee_can")[:2], 0, atol=1e-6)
    assert catalogue.center_of_mass_m("mug")[0] > 0.002
    # An empty cup's mass is mostly its wall: the centre of mass sits below mid-height.
    assert catalogue.center_of_mass_m("mug")[2] < catalogue.object_spec("mug").extents_m[2] / 2


# --- YCB figures ----------------------------------------------------------------------------
# FACTS.md's table, typed in here independently of catalogue.YCB_ITEMS: item -> (mass kg,
# extents m). The coffee can's Ø102.3 mm is both horizontal extents.
FACTS_YCB = {
    "002_master_chef_can": (0.414, (0.1023, 0.1023, 0.1402)),
    "019_pitcher_base": (0.178, (0.1495, 0.1443, 0.2424)),
    "022_windex_bottle": (1.022, (0.0950, 0.0809, 0.2698)),
    "025_mug": (0.118, (0.1053, 0.0930, 0.0813)),
    "026_sponge": (0.0062, (0.1112, 0.0791, 0.0190)),
    "031_spoon": (0.030, (0.1957, 0.0415, 0.0210)),
}


def test_the_catalogues_ycb_figures_are_those_of_facts_md():
    assert sorted(catalogue.YCB_ITEMS) == sorted(FACTS_YCB)
    for item, (mass_kg, extents_m) in FACTS_YCB.items():
        ref = catalogue.YCB_ITEMS[item]
        assert ref.item == item
        assert ref.mass_kg == mass_kg, item
        assert ref.extents_m == extents_m, item
    # The documented tolerances (models/sdf/objects/README.md).
    assert (catalogue.MASS_TOLERANCE, catalogue.EXTENTS_TOLERANCE) == (0.01, 0.03)


@pytest.mark.parametrize("item", sorted(catalogue.YCB_ITEMS))
def test_models_match_the_ycb_figures(item):
    """Masses sum to the YCB mass; the assembled mesh's box (in YCB's yaw) is the YCB box."""
    ref = catalogue.YCB_ITEMS[item]
    mass = sum(catalogue.object_spec(p).mass_kg for p in ref.parts)
    assert mass == pytest.approx(ref.mass_kg, rel=catalogue.MASS_TOLERANCE)
    points = []
    for part in ref.parts:
        vertices = catalogue.object_mesh(part).vertices
        if catalogue.object_spec(part).fits_on:
            vertices = vertices + _seat(part)
        points.append(vertices)
    points = np.concatenate(points) @ _rotation((0, 0, ref.yaw_rad)).T
    extents = points.max(axis=0) - points.min(axis=0) - [0, 0, ref.added_height_m]
    np.testing.assert_allclose(extents, ref.extents_m, rtol=catalogue.EXTENTS_TOLERANCE)


def test_every_object_is_checked_against_a_ycb_item():
    checked = {p for ref in catalogue.YCB_ITEMS.values() for p in ref.parts}
    # The pitcher lid is the only object without YCB figures (they are unverified).
    assert set(catalogue.OBJECT_NAMES) - checked == {"pitcher_lid"}


# --- Frames ---------------------------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(
    roll=st.floats(-math.pi, math.pi),
    pitch=st.sampled_from([-math.pi / 2, math.pi / 2]) | st.floats(-1.5, 1.5),
    yaw=st.floats(-math.pi, math.pi),
)
def test_rpy_from_axes_inverts_drakes_roll_pitch_yaw(roll, pitch, yaw):
    R = _rotation((roll, pitch, yaw))
    rpy = catalogue.rpy_from_axes(R[:, 1], R[:, 2])
    np.testing.assert_allclose(_rotation(rpy), R, atol=1e-9)


def test_rpy_from_axes_rejects_skew_axes():
    with pytest.raises(ModelError, match="not orthogonal"):
        catalogue.rpy_from_axes([0, 1, 0], [0, 1, 1])


def test_frames_every_object_needs():
    for name in catalogue.OBJECT_NAMES:
        spec = catalogue.object_spec(name)
        assert "grasp" in spec.frames
        assert all(
            f == "grasp" or f.startswith("grasp_") or f in ("contents", "lid_seat")
            for f in spec.frames
        )
        assert spec.hollow == (name in CONTAINERS)
        assert ("contents" in spec.frames) == (name in CONTAINERS)
        assert spec.regions, name
    for lid in LIDS:
        container = catalogue.object_spec(lid).fits_on
        assert "lid_seat" in catalogue.object_spec(container).frames


@pytest.mark.parametrize("name", CONTAINERS)
def test_contents_point_is_in_the_cavity_under_an_open_mouth(name):
    mesh = catalogue.object_mesh(name)
    p = np.array(catalogue.object_spec(name).frames["contents"].xyz_m)
    assert not mesh.contains([p])[0]
    # Straight up from the contents nothing is hit: the mouth is open (lids are separate).
    assert not mesh.ray.intersects_any([p], [[0, 0, 1]])[0]
    # Sideways the wall surrounds it.
    directions = [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]]
    assert mesh.ray.intersects_any([p] * 4, directions).all()


@pytest.mark.parametrize("name", catalogue.OBJECT_NAMES)
def test_regions_are_on_the_surface_facing_out(name):
    mesh = catalogue.object_mesh(name)
    for region in catalogue.object_spec(name).regions.values():
        p = np.array(region.xyz_m)
        normal = _rotation(region.rpy_rad)[:, 2]
        distance = trimesh.proximity.signed_distance(mesh, [p])[0]
        assert abs(distance) < 0.0015, (name, region.name, distance)
        # A little way out along the normal is outside the solid.
        assert not mesh.contains([p + 0.002 * normal])[0], (name, region.name)


# --- Grasps ---------------------------------------------------------------------------------
def _obstacle_points(name: str, seated: bool) -> np.ndarray:
    """Surface samples of the object (and of its container when the lid is seated on it)."""
    mesh = catalogue.object_mesh(name)
    points = [mesh.vertices, trimesh.sample.sample_surface(mesh, 40000, seed=0)[0]]
    if seated:
        container = catalogue.object_spec(name).fits_on
        other = catalogue.object_mesh(container)
        extra = np.concatenate(
            [other.vertices, trimesh.sample.sample_surface(other, 40000, seed=1)[0]]
        )
        points.append(extra - _seat(name))
    return np.concatenate(points)


def _in_box(p, lo, hi) -> np.ndarray:
    return np.all((p >= lo) & (p <= hi), axis=1)


def _check_grasp(name: str, frame: catalogue.FrameSpec, seated: bool, support_z: float):
    """The gripper (catalogue.GRIPPER_*) fits the grasp: something between the pads,
    narrower than its opening with clearance, and the opened fingers and the palm, swept in
    along +z, touch neither the object (nor the container under a lid) nor the table."""
    R = _rotation(frame.rpy_rad)
    t = np.array(frame.xyz_m)
    p_G = (_obstacle_points(name, seated) - t) @ R  # rows: points in the grasp frame
    pad_x, pad_z = catalogue.GRIPPER_PAD_WIDTH_M / 2, catalogue.GRIPPER_PAD_LENGTH_M / 2
    half_open = catalogue.GRIPPER_MAX_OPENING_M / 2
    between = _in_box(p_G, [-pad_x, -half_open, -pad_z], [pad_x, half_open, pad_z])
    assert between.any(), f"{name}.{frame.name}: nothing between the pads"
    y_min, y_max = p_G[between, 1].min(), p_G[between, 1].max()
    assert y_min < 0 < y_max, f"{name}.{frame.name}: the part is not across the pinch point"
    clearance = 0.002
    width = y_max - y_min
    assert width + 2 * clearance < catalogue.GRIPPER_MAX_OPENING_M, (name, frame.name, width)
    # Open just wide enough (5 mm each side where the opening allows).
    margin = min(0.005, (catalogue.GRIPPER_MAX_OPENING_M - width) / 2)
    tip = catalogue.GRIPPER_FINGERTIP_BEYOND_PINCH_M
    thick = catalogue.GRIPPER_FINGER_THICKNESS_M
    far = -1.0  # the sweep: the approach comes from far back along -z
    fingers = [
        ([-pad_x, y_max + margin, far], [pad_x, y_max + margin + thick, tip]),
        ([-pad_x, y_min - margin - thick, far], [pad_x, y_min - margin, tip]),
    ]
    palm_x, palm_y = catalogue.GRIPPER_PALM_HALF_SIZE_M
    palm = ([-palm_x, -palm_y, far], [palm_x, palm_y, -catalogue.GRIPPER_PALM_BEHIND_PINCH_M])
    for lo, hi in (*fingers, palm):
        hit = _in_box(p_G, lo, hi)
        assert not hit.any(), f"{name}.{frame.name}: gripper hits the object at {p_G[hit][:3]}"
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        lowest = (corners @ R.T + t)[:, 2].min()
        assert lowest >= support_z - 1e-9, f"{name}.{frame.name}: gripper hits the table"


@pytest.mark.parametrize("name", catalogue.OBJECT_NAMES)
def test_grasp_frames_fit_the_gripper(name):
    spec = catalogue.object_spec(name)
    grasps = [f for f in spec.frames.values() if f.name.startswith("grasp")]
    for frame in grasps:
        # Resting on the table (object frame z = 0 is the table top).
        _check_grasp(name, frame, seated=False, support_z=0.0)
        if spec.fits_on:
            # Seated on its container, whose base is on the table below.
            _check_grasp(name, frame, seated=True, support_z=-_seat(name)[2])


def test_grasp_frames_are_right_handed_with_approach_into_the_object():
    for name in catalogue.OBJECT_NAMES:
        com = catalogue.center_of_mass_m(name)
        for frame in catalogue.object_spec(name).frames.values():
            R = _rotation(frame.rpy_rad)
            assert np.linalg.det(R) == pytest.approx(1.0)
            if frame.name == "grasp":
                # Approaching along +z never points away from the object's centre of mass.
                assert R[:, 2] @ (com - np.array(frame.xyz_m)) > 0, name
