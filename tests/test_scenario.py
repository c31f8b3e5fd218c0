"""Scenario schema: the shipped layouts and the errors a malformed file gets."""

import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gaze_autonomy.activity_objects import activity_objects
from gaze_autonomy.errors import ConfigError
from gaze_autonomy.scene import catalogue
from gaze_autonomy.scene.scenario import (
    Scenario,
    check_yaml_against_schema,
    load_scenario,
    object_poses,
    person_head_sphere,
    pose_matrix,
    scenario_names,
    scenario_path,
)

SHIPPED = ("cleaning_sponge", "instant_coffee", "powdered_drink")
TABLE_TOP_Z = 0.75


def test_the_three_activities_are_shipped():
    assert tuple(scenario_names()) == SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_each_scenario_holds_its_activity_objects(name):
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.activity == name
    assert sorted(p.name for p in scenario.objects) == sorted(activity_objects(name).objects)


@pytest.mark.parametrize("name", SHIPPED)
def test_layout_matches_the_seated_user_and_the_wheelchair_arm(name):
    scenario = load_scenario(name)
    X_WT = pose_matrix(scenario.table)
    assert X_WT[2, 3] == pytest.approx(TABLE_TOP_Z)
    near_edge_x = X_WT[0, 3] - catalogue.TABLE_TOP_SIZE_M[0] / 2
    # The user's eyes: ~0.45 m above the top, ~0.35 m behind the near edge, pitched down.
    head = np.asarray(scenario.head.xyz)
    assert head[2] - TABLE_TOP_Z == pytest.approx(0.45, abs=0.05)
    assert near_edge_x - head[0] == pytest.approx(0.35, abs=0.05)
    assert 30.0 <= scenario.head.rpy_deg[1] <= 40.0
    # Gaze direction (head +x) hits the table top in front of the user, on the table.
    forward = pose_matrix(scenario.head)[:3, 0]
    hit = head + forward * (TABLE_TOP_Z - head[2]) / forward[2]
    assert near_edge_x < hit[0] < near_edge_x + 0.6 and abs(hit[1]) < 0.2
    # The arm base: to the user's right, a little behind the near edge, about table height.
    base = np.asarray(scenario.arm_base.xyz)
    assert base[1] < head[1] - 0.3
    assert near_edge_x - 0.2 < base[0] < near_edge_x
    assert abs(base[2] - TABLE_TOP_Z) < 0.1


@pytest.mark.parametrize("name", SHIPPED)
def test_objects_rest_on_the_table_and_lids_on_their_seats(name):
    scenario = load_scenario(name)
    poses = object_poses(scenario)
    half_x, half_y = np.asarray(catalogue.TABLE_TOP_SIZE_M[:2]) / 2
    table_xy = pose_matrix(scenario.table)[:2, 3]
    for placement in scenario.objects:
        X_WO = poses[placement.name]
        if placement.seated_on:
            seat = catalogue.object_spec(placement.seated_on).frames["lid_seat"].xyz_m
            expected = poses[placement.seated_on][:3, :3] @ seat + poses[placement.seated_on][:3, 3]
            np.testing.assert_allclose(X_WO[:3, 3], expected, atol=1e-12)
            assert catalogue.object_spec(placement.name).fits_on == placement.seated_on
        else:
            assert X_WO[2, 3] == pytest.approx(TABLE_TOP_Z)
            np.testing.assert_allclose(X_WO[:3, 2], [0, 0, 1], atol=1e-12)  # upright
            reach = max(catalogue.object_spec(placement.name).extents_m[:2])
            assert np.all(np.abs(X_WO[:2, 3] - table_xy) < np.array([half_x, half_y]) - reach / 2)


def test_pose_matrix_uses_drakes_roll_pitch_yaw():
    from pydrake.math import RigidTransform, RollPitchYaw

    scenario = load_scenario("powdered_drink")
    pose = scenario.head
    X = RigidTransform(RollPitchYaw(np.deg2rad(pose.rpy_deg)), pose.xyz).GetAsMatrix4()
    np.testing.assert_allclose(pose_matrix(pose), X, atol=1e-12)


@pytest.mark.parametrize("name", SHIPPED)
def test_person_head_sphere_sits_behind_the_eyes_and_encloses_them(name):
    scenario = load_scenario(name)
    p_WC, radius = person_head_sphere(scenario)
    X_WH = pose_matrix(scenario.head)
    eyes = X_WH[:3, 3]
    assert radius == pytest.approx(0.15)
    # 7 cm behind and 2 cm below the eyes in the (pitched) head frame.
    np.testing.assert_allclose(X_WH[:3, :3].T @ (p_WC - eyes), [-0.07, 0.0, -0.02], atol=1e-12)
    assert np.linalg.norm(p_WC - eyes) < radius
    assert p_WC[0] < eyes[0] and p_WC[2] > TABLE_TOP_Z + 0.3


def test_an_explicit_person_head_centre_is_used_as_given(tmp_path):
    explicit = "person_head: {center_xyz: [-0.4, 0.0, 1.2], radius_m: 0.2}"
    path = _write(tmp_path, _shipped_text().replace("person_head: {radius_m: 0.15}", explicit))
    p_WC, radius = person_head_sphere(load_scenario(path))
    np.testing.assert_array_equal(p_WC, [-0.4, 0.0, 1.2])
    assert radius == 0.2


def test_a_bad_person_head_names_the_key_and_what_is_allowed(tmp_path):
    cases = {
        "person_head: {center_xyz: [-0.4, 0.0]}":
            "person_head.center_xyz has 2 values; expected 3 (metres) or none",
        "person_head: {radius_m: 0.0}": "person_head.radius_m is 0.0; expected > 0",
        # Metres typed as centimetres: the sphere is nowhere near the eyes.
        "person_head: {center_xyz: [-40.0, 0.0, 120.0]}": "does not contain the eyes at head.xyz",
        "person_head: {radius: 0.1}": "'person_head.radius' is not a known key; allowed: "
                                      "center_xyz, radius_m",
    }
    for new, expected in cases.items():
        path = _write(tmp_path, _shipped_text().replace("person_head: {radius_m: 0.15}", new))
        with pytest.raises(ConfigError) as e:
            load_scenario(path)
        assert expected in str(e.value) and str(path) in str(e.value), (new, str(e.value))


def _write(tmp_path, text: str):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return path


def _shipped_text(name: str = "powdered_drink") -> str:
    return scenario_path(name).read_text()


def test_unknown_object_names_the_file_the_key_and_the_objects(tmp_path):
    path = _write(tmp_path, _shipped_text().replace("name: spoon", "name: spooon"))
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    message = str(e.value)
    assert str(path) in message
    assert "objects[3].name" in message and "'spooon'" in message
    assert ", ".join(sorted(catalogue.OBJECT_NAMES)) in message


def test_malformed_yaml_names_the_file_line_and_column(tmp_path):
    path = _write(tmp_path, "name: x\ntable: {xyz: [0, 0\n")
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    assert str(path) in str(e.value)
    assert re.search(r"malformed YAML at line \d+, column \d+: ", str(e.value))


def test_unknown_key_names_the_key_path_and_the_allowed_keys(tmp_path):
    text = _shipped_text().replace("  xyz: [0.6, 0.0, 0.75]", "  xyz: [0.6, 0.0, 0.75]\n  scale: 2")
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    assert "'table.scale' is not a known key; allowed: rpy_deg, xyz" in str(e.value)


def test_mistyped_number_names_the_key_path(tmp_path):
    path = _write(tmp_path, _shipped_text().replace("time_step_s: 0.01", "time_step_s: fast"))
    with pytest.raises(ConfigError, match=r"line 29, column 14: time_step_s is 'fast'; expected a"):
        load_scenario(path)


def test_wrong_shape_and_unsupported_choices_name_the_allowed_values(tmp_path):
    cases = {
        "q_home_rad: [": ("q_home_rad: [0.0, ", "q_home_rad has 8 values; expected 7"),
        "contact_model: point": (
            "contact_model: rigid",
            "contact_model 'rigid' is not a supported contact model; "
            "allowed: hydroelastic_with_fallback, point",
        ),
        "seated_on: pitcher": (
            "seated_on: jug",
            "objects[1].seated_on 'jug' is not an object of this scenario",
        ),
        "q_home_rad: [0.0, -0.349": (
            "q_home_rad: [0.0, -20.0",
            "q_home_rad[1] is -20.0; joint_2 allows ±2.240 rad",
        ),
        "  - name: spoon\n    pose: {xyz: [0.12, -0.06, 0.75], rpy_deg: [0.0, 0.0, 0.0]}": (
            "  - name: spoon\n    seated_on: pitcher",
            "objects[3].seated_on is set, but 'spoon' is not a lid or cap; only lids and caps"
            " sit on containers: "
            "coffee_can_lid, pitcher_lid, spray_bottle_cap",
        ),
        "time_step_s: 0.01": (
            "time_step_s: 0.01\ngrasp: {period_s: 0.0}",
            "grasp.period_s is 0.0; expected > 0",
        ),
    }
    for old, (new, expected) in cases.items():
        path = _write(tmp_path, _shipped_text().replace(old, new, 1))
        with pytest.raises(ConfigError) as e:
            load_scenario(path)
        assert expected in str(e.value), (old, str(e.value))
        assert str(path) in str(e.value)


def test_a_lid_seats_only_on_the_container_it_closes(tmp_path):
    text = _shipped_text().replace(
        "  - name: pitcher_lid\n    seated_on: pitcher", "  - name: pitcher_lid\n    seated_on: mug"
    )
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    assert "seated_on 'mug' is not the container 'pitcher_lid' closes; allowed: pitcher" in str(
        e.value
    )
    assert "objects[1]" in str(e.value) and str(path) in str(e.value)


def test_missing_activity_object_is_named(tmp_path):
    text = _shipped_text().replace(
        "  - name: spoon\n    pose: {xyz: [0.12, -0.06, 0.75], rpy_deg: [0.0, 0.0, 0.0]}\n", ""
    )
    path = _write(tmp_path, text)
    with pytest.raises(
        ConfigError, match="objects lack spoon; must place all that activity 'powdered_drink' uses"
    ):
        load_scenario(path)


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="shipped: " + ", ".join(SHIPPED)):
        load_scenario("make_tea")


@settings(max_examples=30, deadline=None)
@given(key=st.from_regex(r"[a-z][a-z_]{0,12}", fullmatch=True))
def test_any_unknown_top_level_key_is_rejected_by_name(key):
    assume(key not in Scenario.__dataclass_fields__)
    with pytest.raises(ConfigError) as e:
        check_yaml_against_schema(f"name: x\n{key}: 1\n", Scenario, source="s.yaml")
    assert f"'{key}' is not a known key" in str(e.value)
    assert "line 2, column 1" in str(e.value)
