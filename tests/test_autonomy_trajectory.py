"""Ruckig joint trajectories: limits, chained segments with non-zero via velocities, stops,
re-timing for the tool speed."""

from dataclasses import replace

import numpy as np
import pytest

from gaze_autonomy.autonomy.trajectory import (
    JointState,
    PlanningError,
    braking_velocity_bound,
    check_limits,
    gen3_planning_limits,
    plan_joint_path,
    plan_path,
    plan_stop,
    retime_for_tool_speed,
)

LIMITS = gen3_planning_limits()
Q0 = np.zeros(7)
Q1 = np.array([0.4, -0.3, 0.2, 0.5, -0.2, 0.3, 0.1])
Q2 = np.array([0.8, -0.1, 0.0, 0.9, -0.4, 0.5, 0.3])


def test_a_segment_goes_from_state_to_state_within_every_limit():
    trajectory = plan_joint_path(JointState.at_rest(Q0), [Q1], LIMITS)
    np.testing.assert_allclose(trajectory.value(0.0).q, Q0, atol=1e-12)
    end = trajectory.final
    np.testing.assert_allclose(end.q, Q1, atol=1e-9)
    np.testing.assert_allclose(end.v, 0.0, atol=1e-9)
    assert check_limits(trajectory, LIMITS) == []
    # Held at the end afterwards, and at the start before it.
    np.testing.assert_allclose(trajectory.value(trajectory.end_s + 5.0).q, Q1, atol=1e-9)


def test_a_segment_from_rest_with_rounding_noise_to_the_same_posture_plans():
    """A closed-loop set-down from rest to the posture it was at: the state's velocity and
    acceleration held rounding noise (~1e-17, ~2e-16) and ruckig failed its time
    synchronisation at the set-down's reduced limits, refused 40 times in a row."""
    q = np.array([3.381798846713275, -0.8371684737622993, -0.1595379220761708,
                  -1.924307907424616, 5.429684766142568, -1.755314688623592, 2.761680011060532])
    v = np.array([-3.47e-18, -1.02e-17, 3.04e-18, 0.0, 6.07e-18, 2.621116985498831e-17, -1.91e-17])
    a = np.array([1.67e-16, 0.0, 0.0, 0.0, 0.0, -2.498001805406602e-16, -3.33e-16])
    slow = replace(LIMITS, velocity=np.full(7, 0.305445),
                   acceleration=np.array([1.0, 1, 1, 1, 2, 2, 2]),
                   jerk=np.array([10.0, 10, 10, 10, 20, 20, 20]))
    trajectory = plan_joint_path(JointState(q, v, a), [q], slow)
    assert trajectory.duration < 1e-6
    np.testing.assert_allclose(trajectory.final.q, q, atol=1e-12)


def test_chained_segments_pass_their_vias_with_the_given_velocity():
    via_v = 0.3 * (Q2 - Q0) / np.max(np.abs(Q2 - Q0)) * LIMITS.velocity
    trajectory = plan_joint_path(JointState.at_rest(Q0), [Q1, Q2], LIMITS, via_velocities=[via_v])
    t_via = trajectory.segments[0].duration
    at_via = trajectory.value(t_via)
    np.testing.assert_allclose(at_via.q, Q1, atol=1e-9)
    np.testing.assert_allclose(at_via.v, via_v, atol=1e-9)
    assert np.linalg.norm(at_via.v) > 0.1
    assert check_limits(trajectory, LIMITS) == []
    # Moving through the via is quicker than stopping there.
    stopping = plan_joint_path(JointState.at_rest(Q0), [Q1, Q2], LIMITS)
    assert trajectory.duration < stopping.duration


def test_a_via_with_velocity_at_a_joint_limit_is_passed_at_rest_rather_than_overshot():
    """A via on joint 6's bound (IK's goals sit there) passed with velocity: the segments on
    either side would overshoot the bound (by up to 0.64 mrad in the scripts' transits, where
    the safety monitor allows 1 mrad); the via is passed at rest instead, the others keep
    theirs."""
    upper = LIMITS.position_upper[5]
    q_via = Q1.copy()
    q_via[5] = upper
    v_via = np.zeros(7)
    v_via[5] = 0.2  # toward the bound
    v_via[0] = 0.1
    q_end = Q1.copy()
    q_end[5] = upper - 0.3
    q_end[0] += 0.3
    vias = [v_via, v_via]
    trajectory = plan_joint_path(JointState.at_rest(Q1), [0.5 * (Q1 + q_via), q_via, q_end],
                                 LIMITS, via_velocities=vias)
    assert check_limits(trajectory, LIMITS) == []
    at_via = trajectory.value(trajectory.segments[0].duration + trajectory.segments[1].duration)
    np.testing.assert_allclose(at_via.q, q_via, atol=1e-9)
    np.testing.assert_allclose(at_via.v, 0.0, atol=1e-9)


def test_a_trajectory_may_start_moving_online_update_from_the_current_state():
    moving = JointState(Q1, 0.5 * LIMITS.velocity, np.zeros(7))
    trajectory = plan_joint_path(moving, [Q2], LIMITS)
    np.testing.assert_allclose(trajectory.value(0.0).v, moving.v, atol=1e-9)
    assert check_limits(trajectory, LIMITS) == []


def test_the_stop_brings_velocity_and_acceleration_to_zero_within_the_limits():
    moving = JointState(Q1, 0.8 * LIMITS.velocity, 0.5 * LIMITS.acceleration)
    stop = plan_stop(moving, LIMITS)
    np.testing.assert_allclose(stop.final.v, 0.0, atol=1e-9)
    np.testing.assert_allclose(stop.final.a, 0.0, atol=1e-9)
    assert check_limits(stop, LIMITS) == []
    assert stop.duration < 3.0


def test_retiming_slows_the_trajectory_until_the_sampled_speed_is_within_bound():
    lever_m = 0.8  # a tool 0.8 m out on every joint: speed = 0.8 · |v|

    def speed(q, v):
        return lever_m * np.linalg.norm(v, axis=1)

    fast = plan_joint_path(JointState.at_rest(Q0), [Q2], LIMITS)
    _, _, v, _ = fast.sample(0.01)
    assert speed(None, v).max() > 0.25

    def plan(limits):
        return plan_joint_path(JointState.at_rest(Q0), [Q2], limits)

    slow, peak, limits = retime_for_tool_speed(plan, speed, LIMITS, 0.25)
    _, _, v, _ = slow.sample(0.005)
    assert speed(None, v).max() <= 0.25 + 1e-6
    assert peak <= 0.25
    assert slow.duration > fast.duration
    assert check_limits(slow, LIMITS) == []


def test_retiming_from_a_moving_start_keeps_the_joints_within_their_braking_bound():
    """A retarget plans from the moving command (here at half its velocity limit, accelerating
    at the limit). Scaling the jerk down with the velocity made ruckig take so long to brake
    the initial acceleration that the joints overshot their limits (or ruckig gave up); from
    a moving start only the velocities are scaled."""
    a_max = np.minimum(LIMITS.acceleration, 2.0)
    limits = replace(LIMITS, velocity=0.35 * LIMITS.velocity, acceleration=a_max,
                     jerk=a_max / 0.1)  # the executor's limits
    toward = np.sign(Q2 - Q1)
    moving = JointState(Q1, 0.5 * limits.velocity * toward, limits.acceleration * toward)

    def speed(q, v):
        return 0.8 * np.linalg.norm(v, axis=1)

    def plan(scaled):
        return plan_joint_path(moving, [Q2], scaled)

    retimed, peak, slowed = retime_for_tool_speed(plan, speed, limits, 0.5, moving_start=True)
    assert np.all(slowed.velocity < limits.velocity) and peak <= 0.5
    np.testing.assert_allclose(slowed.acceleration, limits.acceleration)
    _, _, v, _ = retimed.sample(0.005)
    assert np.all(np.abs(v).max(axis=0) <= braking_velocity_bound(limits) + 1e-6)
    with pytest.raises(PlanningError):  # scaled as from rest, it cannot be planned
        retime_for_tool_speed(plan, speed, limits, 0.5)


def test_bad_waypoints_are_refused():
    with pytest.raises(PlanningError, match="not finite"):
        plan_joint_path(JointState.at_rest(Q0), [np.full(7, np.nan)], LIMITS)
    with pytest.raises(PlanningError, match="via_velocities"):
        plan_joint_path(JointState.at_rest(Q0), [Q1, Q2], LIMITS, via_velocities=np.zeros((2, 7)))


def _curve(s):
    """A bent joint path (N, 7) for s (N,) in [0, 1]."""
    s = np.asarray(s, dtype=float)[:, None]
    return Q0 + (Q1 - Q0) * s + 0.3 * np.sin(np.pi * s) * (Q2 - Q1)


def test_a_path_segment_follows_its_joint_path_at_every_instant_within_every_limit():
    waypoints = _curve(np.linspace(0.0, 1.0, 21))
    followed = plan_path(waypoints, LIMITS)
    assert check_limits(followed, LIMITS) == []
    np.testing.assert_allclose(followed.value(0.0).q, Q0, atol=1e-12)
    np.testing.assert_allclose(followed.final.q, waypoints[-1], atol=1e-12)
    np.testing.assert_allclose(followed.final.v, 0.0, atol=1e-12)

    def off_path(trajectory):
        _, q, _, _ = trajectory.sample(0.005)
        dense = _curve(np.linspace(0.0, 1.0, 4001))
        return np.max(np.min(np.linalg.norm(q[:, None] - dense[None], axis=2), axis=1))

    # A chain of ruckig segments through the same points, with via velocities, times each
    # joint on its own between them and leaves the path; the followed path keeps to it.
    vias = np.gradient(waypoints, axis=0)[1:-1] * 2.0
    chained = plan_joint_path(JointState.at_rest(Q0), waypoints[1:], LIMITS, vias)
    assert off_path(followed) < 5e-4
    assert off_path(chained) > 10 * off_path(followed)


def test_a_path_comes_to_rest_at_its_breaks():
    corner = np.vstack([np.linspace(Q0, Q1, 6), np.linspace(Q1, Q2, 6)[1:]])
    trajectory = plan_path(corner, LIMITS, breaks=[5])
    assert len(trajectory.segments) == 2
    first = trajectory.value(trajectory.segments[0].duration)
    np.testing.assert_allclose(first.q, Q1, atol=1e-12)
    np.testing.assert_allclose(first.v, 0.0, atol=1e-12)
    assert check_limits(trajectory, LIMITS) == []


def test_a_path_needs_two_finite_waypoints():
    with pytest.raises(PlanningError, match="two or more finite"):
        plan_path([Q0], LIMITS)
    with pytest.raises(PlanningError, match="two or more finite"):
        plan_path([Q0, np.full(7, np.nan)], LIMITS)


def test_a_path_whose_spline_would_pass_a_joint_limit_is_refused():
    """Waypoints that run onto joint 7's bound and stay there (IK keeps each within it): the
    spline through them would overshoot between them."""
    waypoints = np.zeros((6, 7))
    waypoints[:, 6] = [6.0, 6.1, 6.2, 2 * np.pi, 2 * np.pi, 2 * np.pi]
    with pytest.raises(PlanningError, match="joint_7's limit by"):
        plan_path(waypoints, LIMITS)
    # Its extrema are those of the spline, not only of the waypoints.
    inside = waypoints.copy()
    inside[:, 6] -= 0.05
    segment = plan_path(inside, LIMITS).segments[0]
    dense = segment.spline(np.linspace(0.0, 1.0, 20001))
    low, high = segment.path.position_low, segment.path.position_high
    np.testing.assert_allclose(high, dense.max(axis=0), atol=1e-9)
    np.testing.assert_allclose(low, dense.min(axis=0), atol=1e-9)
    assert high[6] > inside[:, 6].max()
