"""Jerk-limited joint trajectories: ruckig state-to-state segments, chained, and re-timed.

Only ruckig's Community features are used: one segment goes from a full state (position,
velocity, acceleration) to a target state; a multi-point motion is a chain of such segments
whose via states carry non-zero velocities. Ruckig's intermediate-waypoint feature (which
calls a cloud service) is never used.

A ``JointTrajectory`` is a list of ruckig trajectories laid end to end; ``value(t)`` gives
(q, v, a) at any time, holding the final state after the end. ``plan_joint_path`` makes one
through given joint waypoints within ``JointLimits``, and ``retime_for_tool_speed`` scales
those limits until a sampled tool speed stays within its bound.
"""

from dataclasses import dataclass, field, replace

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, RuckigError, Trajectory
from scipy.interpolate import CubicSpline

from gaze_autonomy.errors import GazeAutonomyError
from gaze_autonomy.scene import arm as arm_models

DOFS = 7


class PlanningError(GazeAutonomyError):
    """A motion could not be planned (IK found no goal, ruckig refused a segment...)."""


@dataclass(frozen=True)
class JointLimits:
    """Per-joint velocity (rad/s), acceleration (rad/s²) and jerk (rad/s³) bounds, and the
    joint position range (rad)."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    position_lower: np.ndarray = field(default_factory=lambda: -arm_models.GEN3_POSITION_LIMITS_RAD)
    position_upper: np.ndarray = field(default_factory=lambda: arm_models.GEN3_POSITION_LIMITS_RAD)

    def scaled(self, factor: float) -> "JointLimits":
        """The limits of the same motion slowed in time by 1/factor (v·f, a·f², j·f³)."""
        return replace(
            self,
            velocity=self.velocity * factor,
            acceleration=self.acceleration * factor**2,
            jerk=self.jerk * factor**3,
        )


def gen3_planning_limits() -> JointLimits:
    """Kinova's conservative planning set (ros_kortex joint_limits.yaml) and the chosen jerk."""
    return JointLimits(
        velocity=arm_models.GEN3_PLANNING_VELOCITY_LIMITS_RAD_S.copy(),
        acceleration=arm_models.GEN3_PLANNING_ACCELERATION_LIMITS_RAD_S2.copy(),
        jerk=arm_models.GEN3_PLANNING_JERK_LIMITS_RAD_S3.copy(),
    )


@dataclass(frozen=True)
class JointState:
    """A joint-space state: positions, velocities, accelerations (7 each)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray

    @staticmethod
    def at_rest(q) -> "JointState":
        q = np.asarray(q, dtype=float)
        return JointState(q, np.zeros_like(q), np.zeros_like(q))


class JointTrajectory:
    """Ruckig segments end to end, starting at ``start_s``; holds its last state afterwards."""

    def __init__(self, segments: list, start_s: float = 0.0):
        if not segments:
            raise PlanningError("a joint trajectory needs at least one segment")
        self.segments = list(segments)
        self.start_s = float(start_s)
        self._ends = np.cumsum([s.duration for s in self.segments])
        self._samples: dict = {}

    @property
    def duration(self) -> float:
        return float(self._ends[-1])

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration

    def shifted(self, start_s: float) -> "JointTrajectory":
        return JointTrajectory(self.segments, start_s)

    def value(self, t_s: float) -> JointState:
        """(q, v, a) at absolute time ``t_s`` (clamped to the trajectory's span)."""
        tau = min(max(float(t_s) - self.start_s, 0.0), self.duration)
        k = int(np.searchsorted(self._ends, tau, side="left"))
        k = min(k, len(self.segments) - 1)
        local = tau - (self._ends[k - 1] if k > 0 else 0.0)
        q, v, a = self.segments[k].at_time(min(local, self.segments[k].duration))
        return JointState(np.array(q), np.array(v), np.array(a))

    def sample(self, dt_s: float = 0.01):
        """Times (N,) from the start and positions, velocities, accelerations (N, 7) (kept:
        a trajectory is never changed, and its samples are asked for more than once)."""
        if dt_s not in self._samples:
            n = max(2, int(np.ceil(self.duration / dt_s)) + 1)
            t = np.linspace(0.0, self.duration, n)
            q, v, a = np.empty((n, DOFS)), np.empty((n, DOFS)), np.empty((n, DOFS))
            # Each sample on the first segment whose end it does not pass.
            which = np.minimum(np.searchsorted(self._ends, t, side="left"),
                               len(self.segments) - 1)
            begins = np.concatenate([[0.0], self._ends[:-1]])
            for k, segment in enumerate(self.segments):
                rows = np.flatnonzero(which == k)
                if not len(rows):
                    continue
                local = np.minimum(t[rows] - begins[k], segment.duration)
                if isinstance(segment, PathSegment):
                    q[rows], v[rows], a[rows] = segment.at_times(local)
                    continue
                for i, tau in zip(rows, local, strict=True):
                    q[i], v[i], a[i] = segment.at_time(tau)
            for array in (t, q, v, a):
                array.flags.writeable = False
            self._samples[dt_s] = (t, q, v, a)
        return self._samples[dt_s]

    @property
    def final(self) -> JointState:
        return self.value(self.end_s)


# Velocities and accelerations below this are rounding noise (rad/s, rad/s²), made zero
# before ruckig sees them: a set-down planned from rest (v ~1e-17, a ~2e-16 left by the last
# segment's end) to the same posture failed ruckig's time synchronisation ("error in step 2
# in dof 5 for t sync: 0"), refused 40 times in a closed-loop run.
STATE_NOISE = 1e-12


def _denoised(x) -> list:
    x = np.asarray(x, dtype=float)
    return np.where(np.abs(x) < STATE_NOISE, 0.0, x).tolist()


def _segment(start: JointState, target: JointState, limits: JointLimits, interface=None):
    otg = Ruckig(DOFS)
    inp = InputParameter(DOFS)
    inp.current_position = list(start.q)
    inp.current_velocity = _denoised(start.v)
    inp.current_acceleration = _denoised(start.a)
    inp.target_position = list(target.q)
    inp.target_velocity = _denoised(target.v)
    inp.target_acceleration = _denoised(target.a)
    inp.max_velocity = list(limits.velocity)
    inp.max_acceleration = list(limits.acceleration)
    inp.max_jerk = list(limits.jerk)
    if interface is not None:
        inp.control_interface = interface
    else:
        inp.max_position = list(limits.position_upper)
        inp.min_position = list(limits.position_lower)
    return _calculate(otg, inp, DOFS, f"the segment {np.round(start.q, 3).tolist()} -> "
                                      f"{np.round(target.q, 3).tolist()}")


def _calculate(otg, inp, dofs: int, what: str) -> Trajectory:
    """Ruckig's trajectory for ``inp``, or a PlanningError naming ``what`` it was for."""
    trajectory = Trajectory(dofs)
    try:
        result = otg.calculate(inp, trajectory)
    except (RuntimeError, ValueError, RuckigError) as e:
        # Ruckig raises on invalid input (a state beyond a limit) and on a step that fails
        # (RuckigError); its Python binding raises ValueError for a result code it does not
        # name (-101, a duration beyond its numerical range). Both were met braking from a
        # moving state with a tiny jerk limit.
        raise PlanningError(f"ruckig refused {what}: {e}") from None
    if result not in (Result.Working, Result.Finished):
        raise PlanningError(f"ruckig could not plan {what}: {result}")
    return trajectory


def plan_joint_path(
    start: JointState, waypoints_q, limits: JointLimits, via_velocities=None
) -> JointTrajectory:
    """A chain of ruckig segments from ``start`` through ``waypoints_q`` (M, 7), at rest at the
    last. ``via_velocities`` (M-1, 7), optional: the velocity at each intermediate waypoint
    (zero by default: the arm stops there); accelerations at the vias are zero."""
    waypoints_q = np.atleast_2d(np.asarray(waypoints_q, dtype=float))
    m = len(waypoints_q)
    vias = np.zeros((max(m - 1, 0), DOFS)) if via_velocities is None else np.asarray(
        via_velocities, dtype=float
    )
    if vias.shape != (max(m - 1, 0), DOFS):
        raise PlanningError(f"via_velocities has shape {vias.shape}; expected {(m - 1, DOFS)}")
    if not np.all(np.isfinite(waypoints_q)):
        raise PlanningError("a joint waypoint is not finite")
    segments = _chain(start, waypoints_q, vias, limits)
    # A segment that passes through a via with velocity may overshoot a position limit the
    # waypoints sit at (IK's goals on a joint's bound; ruckig's position limits are not a
    # guarantee there): up to 0.64 mrad on joint 6 in the three scripts' transits. The vias
    # at both ends of such a segment are then passed at rest (a segment from rest to rest
    # stays between its ends).
    beyond = [k for k, segment in enumerate(segments) if _beyond(segment, limits)]
    if beyond and np.any(vias):
        vias = vias.copy()
        for k in beyond:
            vias[max(k - 1, 0):k + 1] = 0.0
        segments = _chain(start, waypoints_q, vias, limits)
    return JointTrajectory(segments)


def _chain(start: JointState, waypoints_q, vias, limits: JointLimits) -> list:
    segments, current, m = [], start, len(waypoints_q)
    for k, q in enumerate(waypoints_q):
        v = vias[k] if k < m - 1 else np.zeros(DOFS)
        target = JointState(q, v, np.zeros(DOFS))
        segments.append(_segment(current, target, limits))
        current = target
    return segments


def _beyond(segment, limits: JointLimits, tol_rad: float = 1e-9) -> bool:
    """Whether a ruckig segment's exact position extrema pass a joint's limit."""
    extrema = segment.position_extrema
    low = np.array([e.min for e in extrema])
    high = np.array([e.max for e in extrema])
    return bool(np.any(low < limits.position_lower - tol_rad)
                or np.any(high > limits.position_upper + tol_rad))


class JointSpline:
    """A C2 natural cubic spline q(s) through joint waypoints at equal steps of s in [0, 1],
    with what timing it needs: its position extrema and largest derivatives. Built once per
    path; ``PathSegment`` times it for given limits (a re-timing for the tool speed only
    scales them)."""

    def __init__(self, waypoints_q):
        waypoints_q = np.atleast_2d(np.asarray(waypoints_q, dtype=float))
        if len(waypoints_q) < 2 or not np.all(np.isfinite(waypoints_q)):
            raise PlanningError("a path segment needs two or more finite joint waypoints")
        s = np.linspace(0.0, 1.0, len(waypoints_q))
        self.spline = CubicSpline(s, waypoints_q, axis=0, bc_type="natural")
        self.position_low, self.position_high = self._position_extrema()
        self.d1, self.d2, self.d3 = self._largest_derivatives()

    def _position_extrema(self):
        """Per joint, the spline's smallest and largest position over s in [0, 1] (at a knot
        or where q_s vanishes inside a piece)."""
        c = self.spline.c
        h = np.diff(self.spline.x)[:, None]
        values = [self.spline(self.spline.x)]
        # Roots of 3 c0 x^2 + 2 c1 x + c2 inside each piece.
        a, b, cc = 3 * c[0], 2 * c[1], c[2]
        disc = np.maximum(b * b - 4 * a * cc, 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            for sign in (1.0, -1.0):
                r = np.where(np.abs(a) > 1e-15, (-b + sign * np.sqrt(disc)) / (2 * a),
                             np.where(np.abs(b) > 1e-15, -cc / b, -1.0))
                inside = (r > 0) & (r < h)
                v = c[0] * r**3 + c[1] * r**2 + c[2] * r + c[3]
                values.append(np.where(inside, v, c[3]))
        stacked = np.concatenate(values, axis=0)
        return stacked.min(axis=0), stacked.max(axis=0)

    def _largest_derivatives(self):
        """Per joint, the largest |q_s|, |q_ss|, |q_sss| of the spline over s in [0, 1]:
        q_sss is constant on each piece, q_ss linear (largest at a knot) and q_s quadratic
        (largest at a knot or at its vertex inside the piece)."""
        c = self.spline.c  # (4, pieces, 7): c0 x^3 + c1 x^2 + c2 x + c3, x = s - s_k
        h = np.diff(self.spline.x)[:, None]
        d3 = np.max(np.abs(6 * c[0]), axis=0)
        d2 = np.max(np.maximum(np.abs(2 * c[1]), np.abs(6 * c[0] * h + 2 * c[1])), axis=0)
        ends = np.maximum(np.abs(c[2]), np.abs(3 * c[0] * h**2 + 2 * c[1] * h + c[2]))
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(c[0] != 0, -c[1] / (3 * c[0]), -1.0)
        inside = (x > 0) & (x < h)
        vertex = np.where(inside, np.abs(3 * c[0] * x**2 + 2 * c[1] * x + c[2]), 0.0)
        return np.max(np.maximum(ends, vertex), axis=0), d2, d3


class PathSegment:
    """A joint path followed exactly: a ``JointSpline`` q(s) timed by one jerk-limited ruckig
    profile s(t) from rest to rest.

    A chain of ruckig segments times each joint on its own between its vias, so between
    them the arm leaves the line its waypoints lie on: a seated cap's 40° twist through 1°
    vias strayed 1 mm off its axis (0.1 mm of clearance). On a ``PathSegment`` every joint
    is on q(s) at every instant; only the spline's own error between waypoints is left.

    The bounds on s follow from the path's largest derivatives D1, D2, D3 (per joint, over
    the spline's pieces) so that each joint stays within ``limits``: with v = q_s ṡ,
    a = q_ss ṡ² + q_s s̈ and j = q_sss ṡ³ + 3 q_ss ṡ s̈ + q_s s⃛, take ṡ ≤ v/D1, (a/2D2)^½ and
    (j/3D3)^⅓; s̈ ≤ a/2D1 and j/(9 D2 ṡ); s⃛ ≤ j/3D1.
    """

    def __init__(self, path: JointSpline, limits: JointLimits):
        self.path, self.spline = path, path.spline
        beyond = np.maximum(limits.position_lower - path.position_low,
                            path.position_high - limits.position_upper)
        if np.max(beyond) > 1e-9:
            j = int(np.argmax(beyond))
            # Waypoints on a joint's bound (IK keeps them within it): the spline through
            # them overshoots between (joint 7 by 1.7 mrad past -2π in a closed-loop screw).
            raise PlanningError(f"the path's spline passes joint_{j + 1}'s limit by "
                                f"{beyond[j] * 1e3:.2f} mrad between its waypoints")
        d1, d2, d3 = path.d1, path.d2, path.d3
        tiny = 1e-12
        v = min(np.min(limits.velocity / np.maximum(d1, tiny)),
                np.min(np.sqrt(limits.acceleration / np.maximum(2 * d2, tiny))),
                np.min(np.cbrt(limits.jerk / np.maximum(3 * d3, tiny))))
        a = min(np.min(limits.acceleration / np.maximum(2 * d1, tiny)),
                np.min(limits.jerk / np.maximum(9 * d2 * v, tiny)))
        j = np.min(limits.jerk / np.maximum(3 * d1, tiny))
        self.s_limits = (float(v), float(a), float(j))
        inp = InputParameter(1)
        inp.current_position, inp.target_position = [0.0], [1.0]
        inp.current_velocity = inp.current_acceleration = [0.0]
        inp.target_velocity = inp.target_acceleration = [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
        self.profile = _calculate(Ruckig(1), inp, 1, "the path's timing")
        self.duration = float(self.profile.duration)

    def at_time(self, t_s: float):
        """(q, v, a) at ``t_s`` from the segment's start, like a ruckig trajectory's."""
        q, v, a = self.at_times(np.array([t_s]))
        return q[0].tolist(), v[0].tolist(), a[0].tolist()

    def at_times(self, t_s):
        """(q, v, a), each (N, 7), at the times ``t_s`` (N,): the spline evaluated once for
        all of them (``JointTrajectory.sample``; one at a time it cost 25 µs a sample)."""
        s, sd, sdd = np.array([[x[0] for x in self.profile.at_time(t)]
                               for t in np.clip(t_s, 0.0, self.duration)]).T.reshape(3, -1)
        s = np.clip(s, 0.0, 1.0)
        q, q1, q2 = self.spline(s), self.spline(s, 1), self.spline(s, 2)
        return q, q1 * sd[:, None], q2 * (sd * sd)[:, None] + q1 * sdd[:, None]


class JointPath:
    """The joint path through ``waypoints_q`` (M, 7), to be followed exactly: one
    ``JointSpline`` between each pair of ``breaks`` (waypoint indices where it comes to rest:
    a lid's lift and then its twist; one spline through the corner would bound the whole
    path's speed by its bend). Built once; ``timed(limits)`` for each set of limits."""

    def __init__(self, waypoints_q, breaks=()):
        waypoints_q = np.atleast_2d(np.asarray(waypoints_q, dtype=float))
        cuts = [0, *sorted(k for k in set(breaks) if 0 < k < len(waypoints_q) - 1),
                len(waypoints_q) - 1]
        self.pieces = [JointSpline(waypoints_q[a:b + 1])
                       for a, b in zip(cuts[:-1], cuts[1:], strict=True)]

    def timed(self, limits: JointLimits) -> JointTrajectory:
        """A ``JointTrajectory`` along the path from rest to rest (at rest at each break)."""
        return JointTrajectory([PathSegment(piece, limits) for piece in self.pieces])


def plan_path(waypoints_q, limits: JointLimits, breaks=()) -> JointTrajectory:
    """A ``JointTrajectory`` that follows the joint path through ``waypoints_q`` (M, 7)
    exactly (``PathSegment``), from rest at the first to rest at the last, and at rest at the
    waypoints whose indices are in ``breaks`` (``JointPath``)."""
    return JointPath(waypoints_q, breaks).timed(limits)


def plan_stop(start: JointState, limits: JointLimits) -> JointTrajectory:
    """The jerk-limited stop from ``start``: velocity and acceleration brought to zero."""
    target = JointState(start.q, np.zeros(DOFS), np.zeros(DOFS))
    return JointTrajectory([_segment(start, target, limits, ControlInterface.Velocity)])


def check_limits(trajectory: JointTrajectory, limits: JointLimits, dt_s: float = 0.005,
                 rtol: float = 1e-3) -> list[str]:
    """Names of the limits the sampled trajectory exceeds (empty: within all of them).

    Jerk is estimated by finite differences of the sampled acceleration, so it is checked
    with a sampling allowance.
    """
    t, q, v, a = trajectory.sample(dt_s)
    problems = []
    if np.any(q < limits.position_lower - 1e-6) or np.any(q > limits.position_upper + 1e-6):
        problems.append("position")
    if np.any(np.abs(v) > limits.velocity * (1 + rtol) + 1e-9):
        problems.append("velocity")
    if np.any(np.abs(a) > limits.acceleration * (1 + rtol) + 1e-9):
        problems.append("acceleration")
    if len(t) > 2:
        jerk = np.diff(a, axis=0) / np.diff(t)[:, None]
        if np.any(np.abs(jerk) > limits.jerk * 1.05 + 1e-6):
            problems.append("jerk")
    return problems


def retime_for_tool_speed(
    plan, tool_speed_m_s, limits: JointLimits, max_speed_m_s: float, attempts: int = 6,
    dt_s: float = 0.01, moving_start: bool = False,
):
    """Replans with scaled limits until the sampled tool speed is within ``max_speed_m_s``.

    ``plan(limits) -> JointTrajectory`` builds the trajectory; ``tool_speed_m_s(q, v)`` gives
    the tool speed (N,) for sampled states. Returns ``(trajectory, peak_speed_m_s, limits)``.
    Each attempt scales the limits by 0.95 × bound / peak (at least 10 % slower): from rest,
    all of them (v·f, a·f², j·f³: the same path, slower); from a moving start
    (``moving_start``: a retarget), the velocities alone, since ruckig brakes an initial
    acceleration at the jerk limit and a scaled-down jerk let the joints overshoot their
    velocity limits several times (``braking_velocity_bound``).
    """
    current = limits
    for _ in range(attempts):
        trajectory = plan(current)
        _, q, v, _ = trajectory.sample(dt_s)
        peak = float(np.max(tool_speed_m_s(q, v)))
        if peak <= max_speed_m_s:
            return trajectory, peak, current
        factor = min(0.9, 0.95 * max_speed_m_s / peak)
        current = (replace(current, velocity=current.velocity * factor) if moving_start
                   else current.scaled(factor))
    raise PlanningError(
        f"the tool speed stayed {peak:.3f} m/s > {max_speed_m_s} m/s after {attempts} re-timings"
    )


def braking_velocity_bound(limits: JointLimits) -> np.ndarray:
    """The fastest (rad/s, per joint) a trajectory within ``limits`` may move when it starts
    from a state within them: the velocity limit plus what an initial acceleration adds while
    the jerk limit brings it to zero (a² / 2j)."""
    return limits.velocity + limits.acceleration**2 / (2.0 * limits.jerk)
