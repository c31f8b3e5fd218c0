"""The safety monitor: each check alone, planted violations trip it, a normal run does not."""

import dataclasses
import math

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource

from gaze_autonomy.autonomy import safety as sf
from gaze_autonomy.autonomy.safety import SafetyConfig, ViolationKind
from gaze_autonomy.errors import ConfigError
from gaze_autonomy.scene import station as st
from gaze_autonomy.scene.arm import GEN3_POSITION_LIMITS_RAD, GEN3_VELOCITY_LIMITS_RAD_S
from gaze_autonomy.scene.scenario import (
    PoseConfig,
    load_scenario,
    person_head_sphere,
    pose_matrix,
)

SCENARIO = "instant_coffee"
K = ViolationKind


# --- the pure checks ---------------------------------------------------------------------

def test_joint_position_check_names_the_joint_beyond_its_limit():
    q = np.zeros(7)
    assert sf.check_joint_positions(q, 0.001) is None
    q[1] = GEN3_POSITION_LIMITS_RAD[1] + 0.0005  # within the tolerance
    assert sf.check_joint_positions(q, 0.001) is None
    q[3] = -(GEN3_POSITION_LIMITS_RAD[3] + 0.01)
    finding = sf.check_joint_positions(q, 0.001)
    assert finding.kind is K.JOINT_POSITION
    assert finding.value == pytest.approx(0.01)
    assert "joint_4" in finding.detail and "±2.5700" in finding.detail


def test_excess_and_ratio_are_vectorised_over_steps():
    q = np.array([[0.0] * 7, [7.0] + [0.0] * 6])  # (2, 7)
    excess = sf.joint_position_excess_rad(q)
    assert excess.shape == (2, 7) and excess[1, 0] == pytest.approx(7.0 - 2 * math.pi)
    ratio = sf.joint_velocity_ratio(np.tile(GEN3_VELOCITY_LIMITS_RAD_S / 2, (3, 1)))
    np.testing.assert_allclose(ratio, 0.5)


def test_joint_velocity_check_uses_a_fraction_of_the_hardware_limits():
    v = np.zeros(7)
    v[5] = 1.0  # joint 6 allows 1.2218 rad/s
    assert sf.check_joint_velocities(v, 1.0) is None
    finding = sf.check_joint_velocities(v, 0.5)
    assert finding.kind is K.JOINT_VELOCITY and finding.value == pytest.approx(1.0 / 1.2218)
    assert "joint_6" in finding.detail


def test_tool_speed_is_distance_over_time_and_trips_above_limit_less_margin():
    speed = sf.tool_speed_m_s([[0.0, 0.0, 0.0]], [[0.003, 0.004, 0.0]], 0.02)
    np.testing.assert_allclose(speed, [0.25])
    config = SafetyConfig()
    assert config.tool_speed_trip_m_s == 0.25
    assert sf.check_tool_speed(0.25, config) is None  # at the limit is allowed
    assert sf.check_tool_speed(0.251, config).kind is K.TOOL_SPEED
    stricter = SafetyConfig(tool_speed_margin_m_s=0.02)
    finding = sf.check_tool_speed(0.24, stricter)
    assert finding.threshold == pytest.approx(0.23) and "240 mm/s" in finding.detail


def test_tracking_check_is_the_largest_joint_error():
    q = np.zeros(7)
    q_d = q.copy()
    q_d[2] = 0.04
    assert sf.tracking_error_rad(q_d, q) == pytest.approx(0.04)
    assert sf.check_tracking(q_d, q, 0.05) is None
    q_d[6] = -0.06
    finding = sf.check_tracking(q_d, q, 0.05)
    assert finding.kind is K.TRACKING_ERROR and finding.value == pytest.approx(0.06)
    assert "joint_7" in finding.detail


def test_a_nan_or_infinity_is_an_invalid_input_naming_the_input():
    assert sf.check_finite(a=np.zeros(3), b=[1.0]) is None
    finding = sf.check_finite(a=np.zeros(3), b=[np.nan], c=[np.inf])
    assert finding.kind is K.INVALID_INPUT and finding.detail == "non-finite values in b, c"
    # The checks themselves never read a NaN as within their limits.
    nan7 = np.full(7, np.nan)
    assert sf.check_joint_positions(nan7, 0.001) is not None
    assert sf.check_joint_velocities(nan7, 1.0) is not None
    assert sf.check_tracking(nan7, np.zeros(7), 0.05) is not None
    assert sf.check_tool_speed(float("nan"), SafetyConfig()) is not None


def _clearances(**kw):
    values = dict(table_arm_m=0.05, table_hand_m=0.05, object_arm_m=0.05, object_hand_m=0.05,
                  head_m=0.15, names={})
    values.update(kw)
    return sf.Clearances(**values)


def test_the_arm_keeps_clear_while_the_hand_may_touch_but_not_sink_in():
    config = SafetyConfig()
    assert sf.check_clearances(_clearances(), config) == []
    # The hand resting on the table or squeezing an object (touch, shallow) is allowed ...
    assert sf.check_clearances(_clearances(table_hand_m=-0.002, object_hand_m=0.0), config) == []
    # ... the arm touching is not, nor the hand 5 mm inside.
    (arm,) = sf.check_clearances(_clearances(table_arm_m=0.0005), config)
    assert arm.kind is K.TABLE_CLEARANCE and arm.threshold == config.arm_min_distance_m
    (hand,) = sf.check_clearances(_clearances(object_hand_m=-0.005), config)
    assert hand.kind is K.OBJECT_CLEARANCE and hand.threshold == -config.hand_max_penetration_m
    (head,) = sf.check_clearances(_clearances(head_m=0.08), config)
    assert head.kind is K.HEAD_CLEARANCE and head.value == 0.08


def test_a_nan_distance_is_never_read_as_clear():
    c = _clearances(object_arm_m=float("nan"))
    assert np.isnan(c.summary_m()[1])
    assert np.isnan(_clearances(object_hand_m=float("nan")).summary_m()[1])


def test_sphere_box_gaps_bound_the_true_distance():
    X = np.eye(4)[None].copy()
    X[0, :3, 3] = [1.0, 0.0, 0.0]
    half = np.array([[0.1, 0.2, 0.3]])
    c = np.array([[1.0, 0.0, 0.5], [1.0, 0.0, 0.0], [1.5, 0.5, 0.0]])
    gaps = sf.sphere_box_gaps_m(c, np.array([0.05, 0.05, 0.1]), X[:, :3, :3], X[:, :3, 3], half)
    np.testing.assert_allclose(gaps[:, 0], [0.15, -0.05, np.hypot(0.4, 0.3) - 0.1])
    # The same box turned 90 degrees about z: its 0.2 m half extent now lies along world x.
    X_turned = X.copy()
    X_turned[0, :3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    boxes = np.concatenate([X, X_turned])
    both = sf.sphere_box_gaps_m(np.array([[1.5, 0.0, 0.0]]), np.zeros(1), boxes[:, :3, :3],
                                boxes[:, :3, 3], np.concatenate([half, half]))
    np.testing.assert_allclose(both, [[0.4, 0.3]])


def test_state_counts_onsets_by_kind_and_latches_the_first_until_a_clean_reset():
    f_track = sf.Finding(K.TRACKING_ERROR, 0.06, 0.05, "joint_1")
    f_speed = sf.Finding(K.TOOL_SPEED, 0.3, 0.25, "tool")
    s = sf.MonitorState()
    s = sf.advance_monitor_state(s, [f_track], 0.00)
    s = sf.advance_monitor_state(s, [f_track], 0.01)  # still on: not a new onset
    s = sf.advance_monitor_state(s, [], 0.02, reset=False)
    s = sf.advance_monitor_state(s, [f_speed, f_track], 0.03)
    assert s.counts[K.TRACKING_ERROR] == 2 and s.counts[K.TOOL_SPEED] == 1
    assert sum(s.counts) == 3
    assert [(e.kind, e.t_s) for e in s.events] == [
        (K.TRACKING_ERROR, 0.00), (K.TOOL_SPEED, 0.03), (K.TRACKING_ERROR, 0.03)]
    assert s.stopped_by.kind is K.TRACKING_ERROR and s.stopped_by.t_s == 0.0
    s = sf.advance_monitor_state(s, [f_track], 0.04, reset=True)  # not clean: stays stopped
    assert s.stopped_by is not None
    s = sf.advance_monitor_state(s, [], 0.05, reset=True)
    assert s.stopped_by is None and sum(s.counts) == 3


# --- the config --------------------------------------------------------------------------

def test_the_shipped_config_holds_the_documented_defaults():
    assert sf.load_safety_config() == SafetyConfig()
    assert SafetyConfig().tool_speed_limit_m_s == 0.25


def test_a_bad_config_names_the_file_the_key_and_what_is_allowed(tmp_path):
    text = sf.SAFETY_CONFIG_PATH.read_text()
    cases = {
        ("tool_speed_margin_m_s: 0.0", "tool_speed_margin_m_s: 0.3"):
            "tool_speed_margin_m_s is 0.3; expected below tool_speed_limit_m_s (0.25)",
        ("joint_velocity_fraction: 1.0", "joint_velocity_fraction: 1.5"):
            "joint_velocity_fraction is 1.5; expected in (0, 1]",
        ("head_min_distance_m: 0.10", "head_min_distance_m: -0.1"):
            "head_min_distance_m is -0.1; expected >= 0",
        ("tracking_error_rad: 0.08", "tracking_error_rad: lots"):
            "tracking_error_rad is 'lots'; expected a number",
        ("tracking_error_rad: 0.08", "tracking_eror_rad: 0.08"):
            "'tracking_eror_rad' is not a known key; allowed: arm_min_distance_m",
    }
    for (old, new), expected in cases.items():
        path = tmp_path / "safety.yaml"
        path.write_text(text.replace(old, new))
        with pytest.raises(ConfigError) as e:
            sf.load_safety_config(path)
        assert expected in str(e.value) and f"safety config '{path}'" in str(e.value), str(e.value)


# --- the system, its inputs fixed --------------------------------------------------------

class _Fixed:
    """A monitor alone, its inputs fixed from a station's context (one scenario)."""

    def __init__(self, scenario=None, config=None):
        self.scenario = load_scenario(SCENARIO) if scenario is None else scenario
        self.station, self.handles = st.build_station(self.scenario)
        self.station_context = self.station.CreateDefaultContext()
        self.plant = self.handles.plant
        self.plant_context = self.plant.GetMyMutableContextFromRoot(self.station_context)
        self.monitor = sf.SafetyMonitor(self.handles, config)
        self.context = self.monitor.CreateDefaultContext()
        self.q_home = self.handles.q_home_rad
        self.fix(self.q_home)

    def fix(self, q, v=None, q_desired=None, held=-1, arm_positions=None):
        """Inputs: measured q, v and the command; the plant's arm at ``arm_positions``
        (default q) for body poses and distances."""
        v = np.zeros(7) if v is None else v
        q_desired = q if q_desired is None else q_desired
        self.plant.SetPositions(self.plant_context, self.handles.arm_instance,
                                q if arm_positions is None else arm_positions)
        m, c = self.monitor, self.context
        m.GetInputPort("arm_state").FixValue(c, np.concatenate([q, v]))
        m.GetInputPort("arm_desired_state").FixValue(c, np.concatenate([q_desired, np.zeros(7)]))
        m.GetInputPort("grasp_state").FixValue(c, [float(held)])
        for name in ("body_poses", "query_object"):
            value = m.GetInputPort(name).Allocate()
            value.set_value(self.station.GetOutputPort(name).Eval(self.station_context))
            m.GetInputPort(name).FixValue(c, value)

    def check(self, t_s=None):
        """One update at ``t_s`` (default: one period after the last)."""
        if t_s is None:
            t_s = self.context.get_time() + self.monitor.period_s
        self.context.SetTime(t_s)
        self.monitor.ExecuteForcedEvents(self.context)
        return self.monitor.monitor_state(self.context)

    def output(self, name):
        return self.monitor.GetOutputPort(name).Eval(self.context)

    def tool_position(self):
        return self.handles.gripper_grasp_frame.CalcPoseInWorld(self.plant_context).translation()


@pytest.fixture(scope="module")
def fixed():
    return _Fixed()


@pytest.fixture
def home(fixed):
    """The module's monitor with a fresh state, its inputs fixed at home."""
    fixed.context = fixed.monitor.CreateDefaultContext()
    fixed.fix(fixed.q_home)
    return fixed


def _kinds(state):
    return {k for k in K if state.counts[k]}


def test_at_home_nothing_trips_and_the_outputs_say_so(home):
    state = home.check(0.0)
    assert state.stopped_by is None and sum(state.counts) == 0
    assert home.output("stop")[0] == 0.0
    assert home.output("violation") is None and home.output("events") == ()
    np.testing.assert_array_equal(home.output("violation_counts"), np.zeros(len(K)))
    # Objects rest on the table and a lid on its can: none of that is the robot's business.
    # Everything is farther than the query bounds (5 cm; the head 10 + 5 cm): saturated.
    np.testing.assert_allclose(home.output("clearance_m"), [0.05, 0.05, 0.15], atol=1e-12)


def test_a_joint_beyond_its_limit_trips_joint_position(home):
    q = home.q_home.copy()
    q[1] = GEN3_POSITION_LIMITS_RAD[1] + 0.01
    home.fix(q, arm_positions=home.q_home)
    state = home.check(0.0)
    assert _kinds(state) == {K.JOINT_POSITION}
    assert home.output("stop")[0] == 1.0
    violation = home.output("violation")
    assert violation.kind is K.JOINT_POSITION and violation.t_s == 0.0
    assert "joint_2" in violation.detail


def test_a_fast_joint_trips_joint_velocity(home):
    v = np.zeros(7)
    v[0] = 1.5  # joint 1 allows 1.3963 rad/s
    home.fix(home.q_home, v=v)
    assert _kinds(home.check(0.0)) == {K.JOINT_VELOCITY}


def test_a_fast_tool_trips_tool_speed_at_its_measured_speed(home):
    home.check(0.0)
    p0 = home.tool_position()
    q = home.q_home.copy()
    q[0] += 0.01  # joint 1 turns: the tool moves ~1.3 mm, 0.13 m/s over 10 ms
    home.fix(home.q_home, arm_positions=q)
    assert sum(home.check(0.01).counts) == 0
    p1 = home.tool_position()
    q[0] += 0.03  # ~3.9 mm in 10 ms
    home.fix(home.q_home, arm_positions=q)
    state = home.check(0.02)
    assert _kinds(state) == {K.TOOL_SPEED}
    expected = np.linalg.norm(home.tool_position() - p1) / 0.01
    assert 0.3 < expected < 0.5
    assert state.stopped_by.value == pytest.approx(expected)
    assert np.linalg.norm(p1 - p0) / 0.01 < 0.25


def test_tracking_error_trips_beyond_its_threshold(home):
    q_d = home.q_home.copy()
    q_d[4] += 0.07
    home.fix(home.q_home, q_desired=q_d)
    assert sum(home.check(0.0).counts) == 0
    q_d[4] += 0.02
    home.fix(home.q_home, q_desired=q_d)
    state = home.check(0.01)
    assert _kinds(state) == {K.TRACKING_ERROR}
    assert state.stopped_by.value == pytest.approx(0.09)


def test_a_nan_input_is_its_own_kind_and_never_silently_ok(home):
    x = home.q_home.copy()
    x[2] = np.nan
    home.fix(x, arm_positions=home.q_home)
    state = home.check(0.0)
    assert _kinds(state) == {K.INVALID_INPUT}
    assert "arm_state" in state.stopped_by.detail
    assert np.all(np.isnan(home.output("clearance_m")))
    home.context = home.monitor.CreateDefaultContext()
    home.fix(home.q_home, held=7)  # the scenario has 4 objects
    state = home.check(0.0)
    assert _kinds(state) == {K.INVALID_INPUT}
    assert state.stopped_by.detail == "grasp_state 7.0 names no object; -1 or 0..3"


def test_counts_accumulate_by_kind_and_the_stop_latches_until_reset(home):
    q_d = home.q_home.copy()
    q_d[0] += 0.1
    v = np.zeros(7)
    v[6] = 2.0
    steps = [dict(q_desired=q_d), {}, dict(q_desired=q_d, v=v), dict(v=v), {}]
    for k, inputs in enumerate(steps):
        home.fix(home.q_home, **inputs)
        home.check(0.01 * k)
        assert home.output("stop")[0] == 1.0
    counts = sf.violation_counts_by_label(home.output("violation_counts"))
    assert counts["tracking_error"] == 2 and counts["joint_velocity"] == 1
    assert sum(counts.values()) == 3
    events = home.output("events")
    assert [(e.kind.label, round(e.t_s, 3)) for e in events] == [
        ("tracking_error", 0.0), ("joint_velocity", 0.02), ("tracking_error", 0.02)]
    assert home.output("violation").t_s == 0.0  # the first one latched the stop
    home.monitor.GetInputPort("reset").FixValue(home.context, [1.0])
    home.check()
    assert home.output("stop")[0] == 0.0 and home.output("violation") is None
    assert sum(home.output("violation_counts")) == 3  # counts survive a reset


def test_outputs_depend_on_the_state_only_so_an_executor_may_close_the_loop(home):
    m = home.monitor
    for i in range(m.num_input_ports()):
        for o in range(m.num_output_ports()):
            assert not m.HasDirectFeedthrough(i, o), (m.get_input_port(i).get_name(),
                                                      m.get_output_port(o).get_name())


# --- planted geometry --------------------------------------------------------------------

def _brute_force_m(fixed, held=-1):
    """(table_hand, object_hand, table_arm, object_arm) over every robot-environment pair."""
    h, plant = fixed.handles, fixed.plant
    query = fixed.station.GetOutputPort("query_object").Eval(fixed.station_context)

    def geometries(bodies):
        return [g for b in bodies for g in plant.GetCollisionGeometriesForBody(b)]

    fixed = plant.GetBodiesWeldedTo(plant.world_body())  # the arm's base cannot move
    arm = geometries(plant.get_body(i) for i in plant.GetBodyIndices(h.arm_instance)
                     if plant.get_body(i) not in fixed)
    hand = geometries([plant.get_body(i) for i in plant.GetBodyIndices(h.gripper_instance)]
                      + ([h.object_bodies[held]] if held >= 0 else []))
    table = geometries([h.table_body])
    objects = geometries(b for k, b in enumerate(h.object_bodies) if k != held)
    return tuple(
        min(query.ComputeSignedDistancePairClosestPoints(a, b).distance for a in A for b in B)
        for A, B in ((hand, table), (hand, objects), (arm, table), (arm, objects)))


def _monitor_clearances(fixed, bound_m=1.0, held=-1):
    query = fixed.station.GetOutputPort("query_object").Eval(fixed.station_context)
    geometry = fixed.monitor._geometry
    X_WB = geometry.body_poses_W(fixed.station.GetOutputPort("body_poses").Eval(
        fixed.station_context))
    centre, radius = person_head_sphere(fixed.scenario)
    return sf.robot_clearances(query, geometry, X_WB, held, centre, radius, bound_m, bound_m)


def test_the_pruned_distances_equal_a_brute_force_over_every_pair(home):
    for held in (-1, home.handles.object_index("spoon")):
        c = _monitor_clearances(home, held=held)
        np.testing.assert_allclose(
            (c.table_hand_m, c.object_hand_m, c.table_arm_m, c.object_arm_m),
            _brute_force_m(home, held), atol=1e-9)
    c = _monitor_clearances(home, bound_m=0.06)
    assert c.table_arm_m == 0.06 and c.object_arm_m == 0.06  # beyond the bound: the bound


def _with_table_moved(scenario, dx=0.0, dz=0.0):
    x, y, z = scenario.table.xyz
    return dataclasses.replace(scenario, table=PoseConfig(xyz=[x + dx, y, z + dz]))


def test_the_hand_inside_a_raised_table_trips_table_clearance(fixed):
    gap = _monitor_clearances(fixed).table_hand_m
    assert 0.10 < gap < 0.16  # the gripper hangs 10-16 cm above the table's corner at home
    inside = _Fixed(_with_table_moved(fixed.scenario, dz=gap + 0.02))
    table_hand = _brute_force_m(inside)[0]
    assert table_hand < -SafetyConfig().hand_max_penetration_m
    state = inside.check(0.0)
    # The objects, left where they were, are now inside the table too: not the robot's business.
    assert _kinds(state) == {K.TABLE_CLEARANCE}
    assert state.stopped_by.value == pytest.approx(table_hand)
    assert "finger" in state.stopped_by.detail and "vs table" in state.stopped_by.detail


def test_an_object_through_an_arm_link_trips_object_clearance(home):
    can = home.handles.object_body("coffee_can")
    X_WO0 = can.EvalPoseInWorld(home.plant_context)
    forearm = home.plant.GetBodyByName("forearm_link")
    (g,) = home.plant.GetCollisionGeometriesForBody(forearm)
    query = home.station.GetOutputPort("query_object").Eval(home.station_context)
    # The can's base plate through the middle of the forearm (the can floats at 1.3 m).
    home.plant.SetFreeBodyPose(home.plant_context, can,
                               RigidTransform(query.GetPoseInWorld(g).translation()))
    try:
        home.fix(home.q_home)
        object_arm = _brute_force_m(home)[3]
        assert object_arm < 0
        state = home.check(0.0)
        assert _kinds(state) == {K.OBJECT_CLEARANCE}
        assert state.stopped_by.value == pytest.approx(object_arm)
        assert state.stopped_by.detail.startswith("forearm_link vs coffee_can")
    finally:
        home.plant.SetFreeBodyPose(home.plant_context, can, X_WO0)


def test_an_object_in_the_gripper_trips_unless_it_is_the_held_one(home):
    mug = home.handles.object_index("mug")
    body = home.handles.object_body("mug")
    X_WO0 = body.EvalPoseInWorld(home.plant_context)
    # The mug upright with its base through the middle of the gripper's housing.
    p_WB = home.plant.GetBodyByName("gripper_base").EvalPoseInWorld(home.plant_context)
    home.plant.SetFreeBodyPose(home.plant_context, body, RigidTransform(p_WB.translation()))
    try:
        home.fix(home.q_home)
        state = home.check(0.0)
        assert _kinds(state) == {K.OBJECT_CLEARANCE}
        assert "vs mug" in state.stopped_by.detail
        home.context = home.monitor.CreateDefaultContext()
        home.fix(home.q_home, held=mug)
        assert sum(home.check(0.0).counts) == 0  # held: it is part of the robot
    finally:
        home.plant.SetFreeBodyPose(home.plant_context, body, X_WO0)


def test_the_head_sphere_trips_head_clearance_at_its_exact_distance(fixed):
    centre, radius = person_head_sphere(fixed.scenario)
    # With the nominal 0.15 m sphere the nearest link is 0.15+ m away (saturated): widen it.
    query = fixed.station.GetOutputPort("query_object").Eval(fixed.station_context)
    X_WB = fixed.monitor._geometry.body_poses_W(
        fixed.station.GetOutputPort("body_poses").Eval(fixed.station_context))
    home_gap = sf.robot_clearances(query, fixed.monitor._geometry, X_WB, -1, centre, radius,
                                   0.05, 1.0).head_m
    assert 0.2 < home_gap < 0.35
    for clearance, trips in ((0.05, True), (0.12, False)):
        sphere = dataclasses.replace(fixed.scenario.person_head, center_xyz=list(centre),
                                     radius_m=radius + home_gap - clearance)
        scenario = dataclasses.replace(fixed.scenario, person_head=sphere)
        monitor = sf.SafetyMonitor(dataclasses.replace(fixed.handles, scenario=scenario))
        context = monitor.CreateDefaultContext()
        for name in ("arm_state", "arm_desired_state", "grasp_state", "body_poses",
                     "query_object"):
            monitor.GetInputPort(name).FixValue(
                context, fixed.monitor.GetInputPort(name).Eval(fixed.context))
        monitor.ExecuteForcedEvents(context)
        state = monitor.monitor_state(context)
        assert monitor.GetOutputPort("clearance_m").Eval(context)[2] == pytest.approx(clearance)
        assert _kinds(state) == ({K.HEAD_CLEARANCE} if trips else set())


def test_the_head_sphere_follows_a_connected_head_pose(home):
    X_WH0 = RigidTransform(pose_matrix(home.scenario.head))
    head = home.monitor.GetInputPort("head_pose")
    head.FixValue(home.context, X_WH0)
    assert sum(home.check(0.0).counts) == 0
    assert home.output("clearance_m")[2] == pytest.approx(0.15)  # nominal: as unconnected
    # The person leans 30 cm toward the arm (to their right, -y).
    head.FixValue(home.context, RigidTransform([0.0, -0.30, 0.0]) @ X_WH0)
    state = home.check()
    assert _kinds(state) == {K.HEAD_CLEARANCE}
    assert state.stopped_by.value < SafetyConfig().head_min_distance_m
    head.FixValue(home.context, RigidTransform([np.nan, 0.0, 0.0]) @ X_WH0)
    assert K.INVALID_INPUT in home.check().active


def test_the_head_keepout_sphere_is_the_head_grown_by_the_clearance(fixed):
    centre, radius = person_head_sphere(fixed.scenario)
    p, r = sf.head_keepout_sphere(fixed.scenario, SafetyConfig(head_min_distance_m=0.2), 0.03)
    np.testing.assert_array_equal(p, centre)
    assert r == pytest.approx(radius + 0.23)


# --- in a running station ----------------------------------------------------------------

def _run(speed: float, duration_s: float):
    """The station tracking the scripted motion ``speed`` times as fast, with a monitor:
    the monitor's final state and the smallest clearances seen every 0.1 s."""
    diagram, handles, monitor = sf.build_monitored_scripted_station(
        load_scenario(SCENARIO), duration_s, speed)
    simulator = st.make_simulator(diagram, handles)
    context = monitor.GetMyContextFromRoot(simulator.get_context())
    lowest = np.full(3, np.inf)
    for t in np.arange(0.1, duration_s + 1e-9, 0.1):
        simulator.AdvanceTo(t)
        lowest = np.minimum(lowest, monitor.GetOutputPort("clearance_m").Eval(context))
    return monitor.monitor_state(context), lowest


def test_a_normal_run_tracking_a_slow_motion_trips_nothing():
    # Half the demo's speed: home to Kinova's Home posture in 6 s, the tool under 130 mm/s.
    state, lowest = _run(speed=0.5, duration_s=6.0)
    assert sum(state.counts) == 0 and state.stopped_by is None, state.events
    assert state.p_W_tool_m is not None
    assert np.all(lowest > 0.01) and np.all(np.isfinite(lowest))


def test_a_fast_motion_in_a_running_station_latches_a_stop():
    # 1.5 times the demo's speed: ~380 mm/s at the tool, ~1.4 rad/s at joint 6.
    state, _ = _run(speed=1.5, duration_s=1.0)
    assert state.stopped_by is not None
    assert {K.TOOL_SPEED, K.JOINT_VELOCITY} <= _kinds(state)
    first = {e.kind: e.t_s for e in reversed(state.events)}
    assert 0.2 < first[K.TOOL_SPEED] < 0.9


class _HoldOnStop(LeafSystem):
    """A stand-in for the executor: passes the command through until ``stop``, then holds
    the arm where it was measured at that instant (at rest)."""

    def __init__(self, period_s):
        super().__init__()
        self.DeclareVectorInputPort("command", 14)
        self.DeclareVectorInputPort("safety_stop", 1)
        self.DeclareVectorInputPort("arm_state", 14)
        held = self.DeclareDiscreteState(8)  # [stopped, q_hold (7)]
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, 0.0, self._update)
        self.DeclareVectorOutputPort("arm_desired_state", 14, self._calc,
                                     prerequisites_of_calc={self.xd_ticket()})
        self._held = held

    def _update(self, context, discrete_state):
        x = context.get_discrete_state(self._held).get_value()
        if x[0] < 0.5 and self.get_input_port(1).Eval(context)[0] > 0.5:
            discrete_state.set_value(self._held, np.concatenate(
                [[1.0], self.get_input_port(2).Eval(context)[:7]]))

    def _calc(self, context, output):
        x = context.get_discrete_state(self._held).get_value()
        if x[0] > 0.5:
            output.SetFromVector(np.concatenate([x[1:], np.zeros(7)]))
        else:
            output.SetFromVector(self.get_input_port(0).Eval(context))


def test_the_stop_fed_back_to_what_commands_the_arm_brings_it_to_rest():
    scenario = load_scenario(SCENARIO)
    builder = DiagramBuilder()
    station, handles = st.build_station(scenario)
    builder.AddNamedSystem("station", station)
    source = builder.AddSystem(TrajectorySource(
        st.scripted_joint_trajectory(scenario.q_home_rad, 2.0, speed=1.5),
        output_derivative_order=1))
    gate = builder.AddNamedSystem("gate", _HoldOnStop(scenario.time_step_s))
    for port, value in (("gripper.command", st.GRIPPER_OPEN_WIDTH_M), ("grasp.command", -1.0)):
        builder.Connect(builder.AddSystem(ConstantVectorSource([value])).get_output_port(),
                        station.GetInputPort(port))
    builder.Connect(source.get_output_port(), gate.GetInputPort("command"))
    builder.Connect(station.GetOutputPort("arm.state"), gate.GetInputPort("arm_state"))
    builder.Connect(gate.GetOutputPort("arm_desired_state"),
                    station.GetInputPort("arm.desired_state"))
    monitor = sf.add_safety_monitor(builder, station, handles,
                                    gate.GetOutputPort("arm_desired_state"),
                                    stop_to=gate.GetInputPort("safety_stop"))
    diagram = builder.Build()  # stop -> gate -> arm_desired_state -> monitor: no algebraic loop
    simulator = st.make_simulator(diagram, handles)
    simulator.AdvanceTo(2.0)
    context = monitor.GetMyContextFromRoot(simulator.get_context())
    state = monitor.monitor_state(context)
    assert state.stopped_by is not None and state.stopped_by.t_s < 1.0
    v = station.GetOutputPort("arm.state").Eval(station.GetMyContextFromRoot(
        simulator.get_context()))[7:]
    assert np.abs(v).max() < 1e-3  # held at rest a second after the stop


def test_the_quick_benchmark_measures_its_named_figures():
    from gaze_autonomy.autonomy import bench_safety

    figures = {}
    bench_safety.run(figures, quick=True)
    assert set(figures) == {"safety_step_us_p50", "safety_step_us_p99",
                            "safety_step_cold_us_p50", "safety_sim_slowdown"}
    assert all(math.isfinite(v) and v > 0 for v in figures.values())
    assert figures["safety_step_us_p99"] >= figures["safety_step_us_p50"]


def test_gathered_splits_hold_each_splits_rows_in_order(fixed):
    """robot_clearances reads the split's arrays gathered once: the same rows, ids, poses."""
    geometry = fixed.monitor._geometry
    assert len(geometry.gathered_splits) == len(geometry.splits)
    for (robot, env), split in zip(geometry.splits, geometry.gathered_splits, strict=True):
        np.testing.assert_array_equal(split.robot, robot)
        np.testing.assert_array_equal(split.env_body_rows, geometry.body_of[env])
        np.testing.assert_array_equal(split.R_BG_env, geometry.X_BG[env, :3, :3])
        assert split.robot_ids == tuple(geometry.ids[k] for k in robot)
        assert set(split.robot_arm) <= {0, 1} and set(split.env_table) <= {0, 2}
    assert geometry.gathered_splits is geometry.gathered_splits  # made once


class _NanForOnePair:
    """A QueryObject stand-in: the real distances, but NaN for the ``nan_call``-th pair asked."""

    def __init__(self, query, nan_call: int):
        self._query, self._nan_call, self.calls = query, nan_call, []

    def ComputeSignedDistancePairClosestPoints(self, a, b):  # noqa: N802 (Drake's name)
        self.calls.append((a, b))
        result = self._query.ComputeSignedDistancePairClosestPoints(a, b)
        if len(self.calls) - 1 != self._nan_call:
            return result
        return type("Pair", (), {"distance": float("nan")})()

    def ComputeSignedDistanceToPoint(self, p, bound):  # noqa: N802
        return self._query.ComputeSignedDistanceToPoint(p, bound)


def test_a_distance_that_cannot_be_computed_reads_as_nan_naming_its_pair(home):
    """The spoon held (touching the table): a NaN for the one table pair is what its slot
    reports, named; the other slots keep their real values."""
    query = home.station.GetOutputPort("query_object").Eval(home.station_context)
    geometry = home.monitor._geometry
    X_WB = geometry.body_poses_W(home.station.GetOutputPort("body_poses").Eval(
        home.station_context))
    centre, radius = person_head_sphere(home.scenario)
    held = home.handles.object_index("spoon")
    clean = sf.robot_clearances(query, geometry, X_WB, held, centre, radius, 0.05, 0.05)
    assert clean.table_hand_m < 0.05 and clean.names["table_hand_m"] == "spoon vs table"
    probe = _NanForOnePair(query, nan_call=-1)
    sf.robot_clearances(probe, geometry, X_WB, held, centre, radius, 0.05, 0.05)
    inspector = home.handles.scene_graph.model_inspector()
    table_calls = [k for k, (a, b) in enumerate(probe.calls)
                   if inspector.GetName(b).startswith("table")
                   and inspector.GetName(a).startswith("spoon")]
    stub = _NanForOnePair(query, nan_call=table_calls[-1])
    c = sf.robot_clearances(stub, geometry, X_WB, held, centre, radius, 0.05, 0.05)
    assert np.isnan(c.table_hand_m) and c.names["table_hand_m"] == "spoon vs table"
    assert (c.object_hand_m, c.object_arm_m, c.table_arm_m) == (
        clean.object_hand_m, clean.object_arm_m, clean.table_arm_m)
