"""The safety monitor: limits, tool speed, clearances and tracking checked every control step.

A ``SafetyMonitor`` LeafSystem watches the station (see scene/station.py) once per control
period and trips a *monitored stop* (ISO/TS 15066's safety-rated monitored stop: the robot is
brought to rest and held there) on the first violation of any of:

- ``joint_position``: a joint beyond its limit (``scene.arm.GEN3_POSITION_LIMITS_RAD``);
- ``joint_velocity``: a joint faster than its hardware limit (``GEN3_VELOCITY_LIMITS_RAD_S``);
- ``tool_speed``: the gripper's grasp frame faster than 250 mm/s (ISO 10218 / ISO/TS 15066
  reduced speed near a person), less a margin;
- ``table_clearance``, ``object_clearance``: the robot (arm, gripper and the object it holds)
  too close to, or inside, the table or another object;
- ``head_clearance``: any of those too close to the person's head sphere (``scenario.person_head``);
- ``tracking_error``: measured joint positions too far from the commanded ones;
- ``invalid_input``: a NaN or infinite input, or a held-object index that names no object
  (never silently OK: the geometric checks are skipped, and the stop trips on this kind).

Which pairs count (the monitor's own collision filter; the station's SceneGraph filters are
left alone, since its contacts are physics): only robot-versus-environment pairs. The robot is
the arm's links, the gripper, and the object ``grasp.state`` says is held; the environment is
the table and every other object. So a held object against the gripper holding it, an object
resting on the table, a lid on its container, and the robot's own links are never violations.
The arm's links must keep ``arm_min_distance_m`` from the environment; the *hand* (gripper and
held object) must touch things to grasp, set down and stir, so it may touch them but not push
more than ``hand_max_penetration_m`` into them. Thresholds: ``SafetyConfig`` and
``config/safety.yaml`` (why each value, in the README beside this file).

The checks are pure functions of numpy arrays (``joint_position_excess_rad``,
``tool_speed_m_s``, ``check_*``) and one stateless function of a QueryObject
(``robot_clearances``); the system moves values between ports, its state and those functions.
"""

import copy
import dataclasses
import enum
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Box, Capsule, Cylinder, Ellipsoid, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.errors import ConfigError, SceneError, allowed
from gaze_autonomy.scene.arm import (
    GEN3_JOINT_NAMES,
    GEN3_POSITION_LIMITS_RAD,
    GEN3_VELOCITY_LIMITS_RAD_S,
)
from gaze_autonomy.scene.scenario import (
    check_yaml_against_schema,
    head_sphere_in_head_frame,
    person_head_sphere,
)

SAFETY_CONFIG_PATH = Path(__file__).resolve().parent / "config" / "safety.yaml"


class ViolationKind(enum.IntEnum):
    """What a violation is about; the order of the ``violation_counts`` output."""

    JOINT_POSITION = 0
    JOINT_VELOCITY = 1
    TOOL_SPEED = 2
    TABLE_CLEARANCE = 3
    OBJECT_CLEARANCE = 4
    HEAD_CLEARANCE = 5
    TRACKING_ERROR = 6
    INVALID_INPUT = 7

    @property
    def label(self) -> str:
        return self.name.lower()


VIOLATION_KINDS = tuple(ViolationKind)


@dataclass
class SafetyConfig:
    """The monitor's thresholds (SI units). See config/safety.yaml for why each value."""

    # A joint counts as beyond its limit past this (SAP enforces joint limits as soft
    # constraints, so a joint resting on its limit can sit a hair beyond it).
    joint_position_tolerance_rad: float = 0.001
    # Allowed fraction of the hardware joint velocity limits.
    joint_velocity_fraction: float = 1.0
    # The tool (gripper grasp frame) speed limit and the margin below it at which the monitor
    # trips, so that the one control period it takes to react still ends below the limit.
    tool_speed_limit_m_s: float = 0.25
    tool_speed_margin_m_s: float = 0.0
    # The arm's links must keep this far from the table and the objects.
    arm_min_distance_m: float = 0.001
    # The gripper and the held object may touch the table and objects, not sink deeper.
    hand_max_penetration_m: float = 0.003
    # Every robot geometry (and the held object) keeps this far outside the head sphere.
    head_min_distance_m: float = 0.10
    # Largest allowed |commanded − measured| joint position.
    tracking_error_rad: float = 0.08
    # Distances to the table and objects are computed up to this bound (the clearance_m
    # output saturates there; at head_min_distance_m + this for the head).
    clearance_query_m: float = 0.05

    @property
    def tool_speed_trip_m_s(self) -> float:
        """The speed above which the monitor trips (limit − margin)."""
        return self.tool_speed_limit_m_s - self.tool_speed_margin_m_s


def validate_safety_config(config: SafetyConfig, source: str = "<safety config>") -> None:
    """Raises ConfigError naming the key and what it allows."""

    def fail(key: str, message: str):
        raise ConfigError(f"safety config '{source}': {key} {message}")

    for f in dataclasses.fields(SafetyConfig):
        value = getattr(config, f.name)
        if not np.isfinite(value):
            fail(f.name, f"is {value}; expected a finite number")
    for key in ("joint_position_tolerance_rad", "tool_speed_margin_m_s", "arm_min_distance_m",
                "hand_max_penetration_m", "head_min_distance_m"):
        if getattr(config, key) < 0:
            fail(key, f"is {getattr(config, key)}; expected >= 0")
    for key in ("tool_speed_limit_m_s", "tracking_error_rad", "clearance_query_m"):
        if getattr(config, key) <= 0:
            fail(key, f"is {getattr(config, key)}; expected > 0")
    if not 0 < config.joint_velocity_fraction <= 1:
        fail("joint_velocity_fraction", f"is {config.joint_velocity_fraction}; "
             "expected in (0, 1] (a fraction of the hardware limits)")
    if config.tool_speed_margin_m_s >= config.tool_speed_limit_m_s:
        fail("tool_speed_margin_m_s", f"is {config.tool_speed_margin_m_s}; expected below "
             f"tool_speed_limit_m_s ({config.tool_speed_limit_m_s})")
    if config.clearance_query_m <= config.arm_min_distance_m:
        fail("clearance_query_m", f"is {config.clearance_query_m}; expected above "
             f"arm_min_distance_m ({config.arm_min_distance_m})")


def head_keepout_sphere(scenario, config: SafetyConfig | None = None,
                        margin_m: float = 0.0) -> tuple[np.ndarray, float]:
    """The sphere the robot must stay out of near the person: (p_W centre (3,), radius m).

    The scenario's head sphere grown by ``head_min_distance_m`` (+ ``margin_m``): a planner
    that keeps every robot geometry and the held object outside it, with a margin for
    tracking, never trips ``head_clearance``.
    """
    config = SafetyConfig() if config is None else config
    p_W, radius = person_head_sphere(scenario)
    return p_W, radius + config.head_min_distance_m + margin_m


def load_safety_config(path: str | Path | None = None) -> SafetyConfig:
    """Loads and validates a safety config YAML (default: the shipped config/safety.yaml)."""
    from pydrake.common.yaml import yaml_load_typed

    path = SAFETY_CONFIG_PATH if path is None else Path(path)
    if not path.is_file():
        raise ConfigError(f"safety config '{path}' does not exist")
    from gaze_autonomy.shipped_files import read_config_text

    text = read_config_text(path, "safety config")
    check_yaml_against_schema(text, SafetyConfig, source=str(path), kind="safety config")
    try:
        config = yaml_load_typed(schema=SafetyConfig, data=text, defaults=SafetyConfig())
    except (RuntimeError, ValueError) as e:
        raise ConfigError(f"safety config '{path}': {e}") from None
    validate_safety_config(config, source=str(path))
    return config


# --- the checks: pure functions ------------------------------------------------------------

@dataclass(frozen=True)
class Finding:
    """One check's failure: how far the measured value is and where its threshold was."""

    kind: ViolationKind
    value: float
    threshold: float
    detail: str


@dataclass(frozen=True)
class SafetyViolation:
    """A violation as logged and output: its kind, the time it began, and what happened."""

    kind: ViolationKind
    t_s: float
    value: float
    threshold: float
    detail: str

    @classmethod
    def at(cls, finding: Finding, t_s: float) -> "SafetyViolation":
        return cls(finding.kind, float(t_s), finding.value, finding.threshold, finding.detail)

    def as_dict(self) -> dict:
        """JSON-ready: kind as its label."""
        return {"kind": self.kind.label, "t_s": self.t_s, "value": self.value,
                "threshold": self.threshold, "detail": self.detail}


def joint_position_excess_rad(q_rad, limits_rad=GEN3_POSITION_LIMITS_RAD) -> np.ndarray:
    """How far each joint is beyond its symmetric limit (..., 7); negative inside the range."""
    return np.abs(np.asarray(q_rad, dtype=float)) - np.asarray(limits_rad, dtype=float)


def joint_velocity_ratio(v_rad_s, limits_rad_s=GEN3_VELOCITY_LIMITS_RAD_S) -> np.ndarray:
    """|v| as a fraction of each joint's velocity limit (..., 7)."""
    return np.abs(np.asarray(v_rad_s, dtype=float)) / np.asarray(limits_rad_s, dtype=float)


def tool_speed_m_s(p_prev_m, p_now_m, dt_s) -> np.ndarray:
    """Mean speed (...) of a point that moved from ``p_prev_m`` to ``p_now_m`` (..., 3) in dt_s."""
    step = np.asarray(p_now_m, dtype=float) - np.asarray(p_prev_m, dtype=float)
    return np.linalg.norm(step, axis=-1) / np.asarray(dt_s, dtype=float)


def tracking_error_rad(q_desired_rad, q_measured_rad) -> np.ndarray:
    """The largest |commanded − measured| joint position (...) over the last axis."""
    diff = np.asarray(q_desired_rad, dtype=float) - np.asarray(q_measured_rad, dtype=float)
    return np.abs(diff).max(axis=-1)


def check_finite(**arrays) -> Finding | None:
    """An ``invalid_input`` finding naming the inputs that hold NaN or infinite values."""
    if np.isfinite(np.concatenate([np.ravel(a) for a in arrays.values()])).all():
        return None
    bad = [name for name, a in arrays.items() if not np.all(np.isfinite(np.asarray(a, float)))]
    if not bad:
        return None
    return Finding(ViolationKind.INVALID_INPUT, float("nan"), 0.0,
                   f"non-finite values in {', '.join(bad)}")


def _joint_finding(kind: ViolationKind, measure, threshold: float, describe) -> Finding | None:
    """A finding for the joint whose ``measure`` is largest, if it exceeds ``threshold``
    (NaN does); ``describe(j)`` says what happened at joint index j."""
    j = int(np.argmax(measure))
    if measure[j] <= threshold:
        return None
    return Finding(kind, float(measure[j]), threshold, describe(j))


def check_joint_positions(q_rad, tolerance_rad: float,
                          limits_rad=GEN3_POSITION_LIMITS_RAD) -> Finding | None:
    """A ``joint_position`` finding for the joint furthest beyond its limit, if any is."""
    q_rad = np.asarray(q_rad, dtype=float)
    return _joint_finding(
        ViolationKind.JOINT_POSITION, joint_position_excess_rad(q_rad, limits_rad), tolerance_rad,
        lambda j: f"{GEN3_JOINT_NAMES[j]} at {q_rad[j]:+.4f} rad, limit ±{limits_rad[j]:.4f} rad")


def check_joint_velocities(v_rad_s, fraction: float,
                           limits_rad_s=GEN3_VELOCITY_LIMITS_RAD_S) -> Finding | None:
    """A ``joint_velocity`` finding for the joint fastest relative to its limit, if too fast."""
    v_rad_s = np.asarray(v_rad_s, dtype=float)
    return _joint_finding(
        ViolationKind.JOINT_VELOCITY, joint_velocity_ratio(v_rad_s, limits_rad_s), fraction,
        lambda j: f"{GEN3_JOINT_NAMES[j]} at {v_rad_s[j]:+.4f} rad/s, "
                  f"limit {fraction * limits_rad_s[j]:.4f} rad/s")


def check_tool_speed(speed_m_s: float, config: SafetyConfig) -> Finding | None:
    """A ``tool_speed`` finding when the tool is faster than the trip speed (limit − margin)."""
    trip = config.tool_speed_trip_m_s
    if speed_m_s <= trip:  # NaN is not
        return None
    return Finding(ViolationKind.TOOL_SPEED, float(speed_m_s), trip,
                   f"tool at {1000 * speed_m_s:.0f} mm/s, trips above {1000 * trip:.0f} mm/s "
                   f"(limit {1000 * config.tool_speed_limit_m_s:.0f} mm/s)")


def check_tracking(q_desired_rad, q_measured_rad, threshold_rad: float) -> Finding | None:
    """A ``tracking_error`` finding when a joint is over ``threshold_rad`` from its command."""
    diff = np.abs(np.asarray(q_desired_rad, float) - np.asarray(q_measured_rad, float))
    return _joint_finding(ViolationKind.TRACKING_ERROR, diff, threshold_rad,
                          lambda j: f"{GEN3_JOINT_NAMES[j]} {diff[j]:.4f} rad from its command")


@dataclass(frozen=True)
class Clearances:
    """Smallest signed distances (m) of the robot to the environment, with the closest pair.

    ``arm`` is the arm's links; ``hand`` the gripper and the held object. Values at the query
    bound mean "at least that far".
    """

    table_arm_m: float
    table_hand_m: float
    object_arm_m: float
    object_hand_m: float
    head_m: float
    names: dict  # field name -> "robot body vs environment body" of the closest pair

    def summary_m(self) -> tuple[float, float, float]:
        """(table, objects, head): the smallest of arm and hand for each."""
        # np.minimum, not min: a NaN must come through, whichever side it is on.
        return (float(np.minimum(self.table_arm_m, self.table_hand_m)),
                float(np.minimum(self.object_arm_m, self.object_hand_m)), float(self.head_m))


def check_clearances(c: Clearances, config: SafetyConfig) -> list[Finding]:
    """Table, object and head findings; the arm keeps a distance, the hand may touch."""
    findings = []
    for kind, env in ((ViolationKind.TABLE_CLEARANCE, "table"),
                      (ViolationKind.OBJECT_CLEARANCE, "object")):
        tests = ((f"{env}_arm_m", config.arm_min_distance_m),
                 (f"{env}_hand_m", -config.hand_max_penetration_m))
        # The worse of arm and hand, measured against its own threshold.
        key, limit = min(tests, key=lambda kv: getattr(c, kv[0]) - kv[1])
        value = getattr(c, key)
        if value < limit:
            findings.append(Finding(kind, value, limit,
                                    f"{c.names.get(key, '?')} at {1000 * value:+.1f} mm "
                                    f"(allowed >= {1000 * limit:+.1f} mm)"))
    if c.head_m < config.head_min_distance_m:
        limit = config.head_min_distance_m
        findings.append(Finding(ViolationKind.HEAD_CLEARANCE, c.head_m, limit,
                                f"{c.names.get('head_m', '?')} {1000 * c.head_m:+.1f} mm from the "
                                f"head sphere (allowed >= {1000 * limit:.0f} mm)"))
    return findings


def bounding_radius_m(shape) -> float:
    """Radius of a sphere about the shape's own origin that encloses it."""
    if isinstance(shape, Sphere):
        return shape.radius()
    if isinstance(shape, Box):
        return 0.5 * float(np.linalg.norm(shape.size()))
    if isinstance(shape, Cylinder):
        return float(np.hypot(shape.radius(), shape.length() / 2))
    if isinstance(shape, Capsule):
        return shape.radius() + shape.length() / 2
    if isinstance(shape, Ellipsoid):
        return max(shape.a(), shape.b(), shape.c())
    raise SceneError(f"the safety monitor cannot bound a {type(shape).__name__} collision "
                     "shape; supported: Box, Capsule, Cylinder, Ellipsoid, Sphere")


def bounding_box_half_extents_m(shape) -> np.ndarray:
    """Half extents (3,) of a box about the shape's own frame that encloses it."""
    if isinstance(shape, Box):
        return 0.5 * np.asarray(shape.size(), dtype=float)
    if isinstance(shape, Cylinder):
        return np.array([shape.radius(), shape.radius(), shape.length() / 2])
    if isinstance(shape, Capsule):
        return np.array([shape.radius(), shape.radius(), shape.radius() + shape.length() / 2])
    if isinstance(shape, Ellipsoid):
        return np.array([shape.a(), shape.b(), shape.c()])
    return np.full(3, bounding_radius_m(shape))


def sphere_box_gaps_m(c_A_m, r_A_m, R_WB_boxes, p_WB_boxes_m, half_B_m) -> np.ndarray:
    """(A, B) distances between spheres (c_A (A, 3), r_A (A,)) and boxes (rotations R_WB
    (B, 3, 3), centres p_WB (B, 3), half extents (B, 3)); negative where they overlap (then a
    bound, not the depth)."""
    n_boxes = len(R_WB_boxes)
    # The sphere centres in every box frame, laid out (A, 3, B) so that each coordinate is
    # one contiguous (A, B) block: one matrix product instead of a per-pair einsum (5x faster).
    R_cols = R_WB_boxes.transpose(1, 2, 0).reshape(3, 3 * n_boxes)
    p_in_box = _rotate_rows(R_WB_boxes.transpose(0, 2, 1), p_WB_boxes_m)  # (B, 3)
    local = (np.asarray(c_A_m) @ R_cols).reshape(len(c_A_m), 3, n_boxes) - p_in_box.T[None]
    out = np.maximum(np.abs(local) - np.asarray(half_B_m).T[None], 0.0)
    squared = out[:, 0] * out[:, 0] + out[:, 1] * out[:, 1] + out[:, 2] * out[:, 2]
    return np.sqrt(squared) - np.asarray(r_A_m)[:, None]


def _rotate_rows(R, v):
    """R[n] @ v[n] for (N, 3, 3) and (N, 3), by columns (numpy's batched matmul and einsum
    loop per 3x3 product, several times slower at these sizes)."""
    return R[:, :, 0] * v[:, 0:1] + R[:, :, 1] * v[:, 1:2] + R[:, :, 2] * v[:, 2:3]


def _compose_rows(R_a, R_b):
    """R_a[n] @ R_b[n] for (N, 3, 3) stacks, by columns (as ``_rotate_rows``)."""
    return (R_a[:, :, 0:1] * R_b[:, 0:1, :] + R_a[:, :, 1:2] * R_b[:, 1:2, :]
            + R_a[:, :, 2:3] * R_b[:, 2:3, :])


@dataclass(frozen=True)
class RobotGeometry:
    """The station's collision geometries, grouped for the monitor (built once).

    Robot bodies welded to the world (the arm's base) are left out: they cannot move toward
    anything.
    """

    ids: tuple  # (G,) GeometryId per geometry
    body_of: np.ndarray  # (G,) row in the body arrays of each geometry's body
    X_BG: np.ndarray  # (G, 4, 4) geometry pose in its body frame
    radius_m: np.ndarray  # (G,) radius of a sphere about the geometry's origin enclosing it
    half_extents_m: np.ndarray  # (G, 3) of a box in the geometry frame enclosing it
    body_index: np.ndarray  # (B,) plant BodyIndex
    body_names: tuple[str, ...]  # (B,)
    # Part of each body: ARM, GRIPPER, TABLE, or OBJECT0 + k for the station's object k.
    body_part: np.ndarray  # (B,)
    # Per held index + 1 (-1: nothing held): (robot geometry rows, environment geometry rows).
    splits: tuple

    ARM = 0
    GRIPPER = 1
    TABLE = 2
    OBJECT0 = 3

    @classmethod
    def from_station(cls, handles) -> "RobotGeometry":
        plant = handles.plant
        inspector = handles.scene_graph.model_inspector()
        fixed = {int(b.index()) for b in plant.GetBodiesWeldedTo(plant.world_body())}

        def moving(instance):
            return [plant.get_body(i) for i in plant.GetBodyIndices(instance)
                    if int(i) not in fixed]

        groups = [(cls.ARM, moving(handles.arm_instance)),
                  (cls.GRIPPER, moving(handles.gripper_instance)),
                  (cls.TABLE, [handles.table_body])]
        groups += [(cls.OBJECT0 + k, [b]) for k, b in enumerate(handles.object_bodies)]
        ids, body_of, X_BG, radii, halves = [], [], [], [], []
        body_index, names, parts = [], [], []
        for part, bodies in groups:
            for body in bodies:
                for g in plant.GetCollisionGeometriesForBody(body):
                    ids.append(g)
                    body_of.append(len(body_index))
                    X_BG.append(inspector.GetPoseInFrame(g).GetAsMatrix4())
                    radii.append(bounding_radius_m(inspector.GetShape(g)))
                    halves.append(bounding_box_half_extents_m(inspector.GetShape(g)))
                body_index.append(int(body.index()))
                names.append(body.name())
                parts.append(part)
        body_of, parts = np.array(body_of), np.array(parts)
        splits = []
        for held in range(-1, len(handles.object_bodies)):
            held_part = cls.OBJECT0 + held if held >= 0 else -1
            robot = ((parts <= cls.GRIPPER) | (parts == held_part))[body_of]
            splits.append((np.flatnonzero(robot), np.flatnonzero(~robot)))
        return cls(tuple(ids), body_of, np.array(X_BG), np.array(radii), np.array(halves),
                   np.array(body_index), tuple(names), parts, tuple(splits))

    def body_poses_W(self, body_poses) -> np.ndarray:
        """(B, 4, 4) world poses of the listed bodies, from the plant's body poses."""
        return np.array([body_poses[b].GetAsMatrix4() for b in self.body_index])

    @functools.cached_property
    def gathered_splits(self) -> tuple:
        """``splits`` as gathered arrays (``_SplitArrays``), in the same order; made once."""
        return tuple(_SplitArrays.of(self, robot, env) for robot, env in self.splits)


@dataclass(frozen=True)
class _SplitArrays:
    """One robot / environment split of ``RobotGeometry`` gathered into the arrays that
    ``robot_clearances`` needs (built once per held index: it runs every control step)."""

    robot: np.ndarray  # (R,) geometry rows of the robot
    env: np.ndarray  # (E,) geometry rows of the environment
    robot_body_rows: np.ndarray  # (R,) body row of each
    env_body_rows: np.ndarray  # (E,)
    p_BG_robot: np.ndarray  # (R, 3) geometry origins in their body frames
    R_BG_env: np.ndarray  # (E, 3, 3)
    p_BG_env: np.ndarray  # (E, 3)
    radius_robot_m: np.ndarray  # (R,)
    half_env_m: np.ndarray  # (E, 3)
    robot_ids: tuple  # (R,) GeometryId
    env_ids: tuple  # (E,)
    robot_arm: np.ndarray  # (R,) 1 for an arm link's geometry, else 0
    env_table: np.ndarray  # (E,) 2 for the table's geometry, else 0
    robot_row_of_id: dict  # GeometryId -> geometry row, robot geometries only

    @classmethod
    def of(cls, geometry: "RobotGeometry", robot, env) -> "_SplitArrays":
        rb, eb = geometry.body_of[robot], geometry.body_of[env]
        return cls(
            robot=robot, env=env, robot_body_rows=rb, env_body_rows=eb,
            p_BG_robot=geometry.X_BG[robot, :3, 3], R_BG_env=geometry.X_BG[env, :3, :3],
            p_BG_env=geometry.X_BG[env, :3, 3], radius_robot_m=geometry.radius_m[robot],
            half_env_m=geometry.half_extents_m[env],
            robot_ids=tuple(geometry.ids[k] for k in robot.tolist()),
            env_ids=tuple(geometry.ids[k] for k in env.tolist()),
            robot_arm=(geometry.body_part[rb] == RobotGeometry.ARM).astype(int),
            env_table=2 * (geometry.body_part[eb] == RobotGeometry.TABLE).astype(int),
            robot_row_of_id={geometry.ids[k]: k for k in robot.tolist()},
        )


_CLEARANCE_KEYS = ("object_hand_m", "object_arm_m", "table_hand_m", "table_arm_m")


def robot_clearances(query_object, geometry: RobotGeometry, X_WB, held_index: int,
                     p_W_head_m, head_radius_m: float, bound_m: float,
                     head_bound_m: float) -> Clearances:
    """The robot's smallest signed distances to the table, the objects and the head sphere.

    ``X_WB`` (B, 4, 4) are the poses of ``geometry``'s bodies. The robot is the arm, the
    gripper and object ``held_index`` (-1: none); the environment is the table and the other
    objects. Exact SceneGraph distances are asked only for the pairs that may be within
    ``bound_m`` (the robot geometries' bounding spheres against the environment geometries'
    bounding boxes); farther pairs count as ``bound_m``. The head sphere's distance
    saturates at ``head_bound_m``.
    """
    split = geometry.gathered_splits[held_index + 1]
    X_WB_robot = X_WB[split.robot_body_rows]
    c_robot = _rotate_rows(X_WB_robot[:, :3, :3], split.p_BG_robot) + X_WB_robot[:, :3, 3]
    X_WB_env = X_WB[split.env_body_rows]
    R_WG_env = _compose_rows(X_WB_env[:, :3, :3], split.R_BG_env)
    p_WG_env = _rotate_rows(X_WB_env[:, :3, :3], split.p_BG_env) + X_WB_env[:, :3, 3]
    gaps = sphere_box_gaps_m(c_robot, split.radius_robot_m, R_WG_env, p_WG_env,
                             split.half_env_m)
    i, j = np.nonzero(gaps < bound_m)
    best = dict.fromkeys(_CLEARANCE_KEYS, bound_m)
    names = {}
    if len(i):
        robot_ids, env_ids = split.robot_ids, split.env_ids
        d = np.array([query_object.ComputeSignedDistancePairClosestPoints(
            robot_ids[a], env_ids[b]).distance
            for a, b in zip(i.tolist(), j.tolist(), strict=True)])
        slots = split.env_table[j] + split.robot_arm[i]
        named = []
        for slot, key in enumerate(_CLEARANCE_KEYS):
            (rows,) = np.nonzero(slots == slot)
            if not len(rows):
                continue
            # A NaN replaces any number: a distance that cannot be computed must not read as
            # clear (the first NaN pair is named); else the first pair at the smallest
            # distance, if below the bound.
            nan = np.isnan(d[rows])
            if nan.any():
                k = rows[np.argmax(nan)]
            else:
                k = rows[np.argmin(d[rows])]
                if not d[k] < bound_m:
                    continue
            best[key] = float(d[k])
            a, b = split.robot_body_rows[i[k]], split.env_body_rows[j[k]]
            # Named in the order the pairs first came below the bound (as a scan would).
            first = rows[np.argmax(nan | (d[rows] < bound_m))]
            named.append((first, key, f"{geometry.body_names[a]} vs {geometry.body_names[b]}"))
        names = {key: name for _, key, name in sorted(named)}
    head = head_bound_m
    robot_row_of_id = split.robot_row_of_id
    for result in query_object.ComputeSignedDistanceToPoint(
            np.asarray(p_W_head_m, dtype=float), head_radius_m + head_bound_m):
        k = robot_row_of_id.get(result.id_G)
        if k is not None and (result.distance - head_radius_m < head
                              or (result.distance != result.distance and head == head)):
            head = result.distance - head_radius_m
            names["head_m"] = geometry.body_names[geometry.body_of[k]]
    return Clearances(head_m=head, names=names, **best)


# --- the monitor's state and how one step advances it (pure) -----------------------------

@dataclass(frozen=True)
class MonitorState:
    """Everything the monitor remembers (held in its Context as one abstract state)."""

    # The violation that latched the current stop, or None (running).
    stopped_by: SafetyViolation | None = None
    # Kinds violated at the last update (an onset is a kind not in here).
    active: frozenset = frozenset()
    # Onsets per kind, in ViolationKind order.
    counts: tuple = (0,) * len(VIOLATION_KINDS)
    # The log: every onset, in time order.
    events: tuple = ()
    # The tool's world position (m) and the time of the last valid update, for its speed.
    p_W_tool_m: tuple | None = None
    t_tool_s: float = 0.0
    # (table, objects, head) smallest signed distances at the last update (m).
    clearance_m: tuple = (np.inf, np.inf, np.inf)

    # Immutable: Drake's state copies need not copy it.
    def __copy__(self):
        return self

    def __deepcopy__(self, memo):
        return self


def advance_monitor_state(old: MonitorState, findings: list, t_s: float, reset: bool = False,
                          **measured) -> MonitorState:
    """The state after an update at ``t_s`` that found ``findings``.

    Each kind that newly appears is counted and logged once (an onset); the first finding
    latches the stop; ``reset`` clears the latch only at an update that found nothing.
    ``measured`` replaces ``p_W_tool_m``, ``t_tool_s`` and ``clearance_m``.
    """
    kinds = [f.kind for f in findings]
    onsets = [f for f in findings if f.kind not in old.active]
    counts = list(old.counts)
    for f in onsets:
        counts[f.kind] += 1
    stopped_by = old.stopped_by
    if stopped_by is None and findings:
        stopped_by = SafetyViolation.at(findings[0], t_s)
    elif stopped_by is not None and reset and not findings:
        stopped_by = None
    return dataclasses.replace(
        old, stopped_by=stopped_by, active=frozenset(kinds), counts=tuple(counts),
        events=old.events + tuple(SafetyViolation.at(f, t_s) for f in onsets), **measured,
    )


class SafetyMonitor(LeafSystem):
    """Checks the station every control period and latches a monitored stop on a violation.

    Input ports:
      - ``arm_state`` (14): measured joint positions (rad) and velocities (rad/s), from the
        station's ``arm.state``.
      - ``arm_desired_state`` (14): the command sent to the station's ``arm.desired_state``.
      - ``grasp_state`` (1): the index of the held object or -1 (station ``grasp.state``).
      - ``body_poses`` (abstract): the plant's body poses (station ``body_poses``).
      - ``query_object`` (abstract): SceneGraph's QueryObject (station ``query_object``).
      - ``reset`` (1, optional): > 0.5 clears a latched stop at an update that finds nothing.
      - ``head_pose`` (abstract RigidTransform X_WH, optional): the person's head frame now
        (the simulated operator's ``head_pose``); the head sphere keeps its place in that
        frame. Unconnected: the sphere stays where the scenario puts it.
    Output ports (they depend on the state only, so a consumer may feed the monitor's inputs):
      - ``stop`` (1): 1.0 from the first violation until a reset, else 0.0.
      - ``violation`` (abstract): the ``SafetyViolation`` that latched the stop, or None.
      - ``violation_counts`` (8): onsets so far per ``ViolationKind``, in its order.
      - ``events`` (abstract): tuple of every ``SafetyViolation`` onset so far, in time order.
      - ``clearance_m`` (3): smallest signed distances (m) of the robot (with the held object)
        to the table, to the objects and to the head sphere at the last update, saturated at
        ``config.clearance_query_m`` (the head at ``head_min_distance_m`` + that); NaN after
        an update whose inputs were invalid.

    The update (a periodic unrestricted update every ``period_s``, the station's control
    period by default) reads the inputs at the start of the step; its outputs change after
    it, so a consumer updating at the same instant sees a stop one period later.
    """

    def __init__(self, handles, config: SafetyConfig | None = None, period_s: float | None = None):
        super().__init__()
        self._config = SafetyConfig() if config is None else config
        validate_safety_config(self._config)
        scenario = handles.scenario
        self._period_s = scenario.time_step_s if period_s is None else float(period_s)
        self._geometry = RobotGeometry.from_station(handles)
        self._num_objects = len(handles.object_bodies)
        frame = handles.gripper_grasp_frame
        # The tool's body carries collision geometry (it is the gripper's base).
        self._tool_row = list(self._geometry.body_index).index(int(frame.body().index()))
        self._X_BT = frame.GetFixedPoseInBodyFrame().GetAsMatrix4()
        self._p_W_head_m, self._head_radius_m = person_head_sphere(scenario)
        # The sphere's centre in the head frame, so that it follows a moving head.
        self._p_H_head_m = head_sphere_in_head_frame(scenario)
        plant = handles.plant

        self._arm_state = self.DeclareVectorInputPort("arm_state", 14)
        self._arm_desired_state = self.DeclareVectorInputPort("arm_desired_state", 14)
        self._grasp_state = self.DeclareVectorInputPort("grasp_state", 1)
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate())
        self._query_object = self.DeclareAbstractInputPort(
            "query_object", handles.scene_graph.get_query_output_port().Allocate())
        self._reset = self.DeclareVectorInputPort("reset", 1)
        self._head_pose = self.DeclareAbstractInputPort(
            "head_pose", AbstractValue.Make(RigidTransform()))

        self._state_index = self.DeclareAbstractState(AbstractValue.Make(MonitorState()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period_s, 0.0, self._update)
        # The same check on demand (CalcForcedUnrestrictedUpdate): for tests and the benchmark.
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)
        state_only = {self.abstract_state_ticket(self._state_index)}
        self.DeclareVectorOutputPort("stop", 1, self._calc_stop, prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort(
            "violation", lambda: AbstractValue.Make(None), self._calc_violation,
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("violation_counts", len(VIOLATION_KINDS),
                                     self._calc_counts, prerequisites_of_calc=state_only)
        self.DeclareAbstractOutputPort(
            "events", lambda: AbstractValue.Make(()), self._calc_events,
            prerequisites_of_calc=state_only)
        self.DeclareVectorOutputPort("clearance_m", 3, self._calc_clearance,
                                     prerequisites_of_calc=state_only)

    @property
    def config(self) -> SafetyConfig:
        return copy.copy(self._config)

    @property
    def period_s(self) -> float:
        return self._period_s

    def monitor_state(self, context) -> MonitorState:
        """The monitor's state in its own ``context`` (for logs and tests)."""
        return context.get_abstract_state(self._state_index).get_value()

    def _findings(self, context, old: MonitorState):
        """This update's findings and the measurements to remember."""
        config = self._config
        t = context.get_time()
        x = self._arm_state.Eval(context)
        x_d = self._arm_desired_state.Eval(context)
        held = float(self._grasp_state.Eval(context)[0])
        X_WB_all = self._geometry.body_poses_W(self._body_poses.Eval(context))
        X_WB = X_WB_all[self._tool_row]
        p_W_tool = X_WB[:3, :3] @ self._X_BT[:3, 3] + X_WB[:3, 3]
        p_W_head = self._p_W_head_m
        if self._head_pose.HasValue(context):
            X_WH = self._head_pose.Eval(context).GetAsMatrix4()
            p_W_head = X_WH[:3, :3] @ self._p_H_head_m + X_WH[:3, 3]
        invalid = check_finite(arm_state=x, arm_desired_state=x_d, grasp_state=[held],
                               body_poses=X_WB_all, head_pose=p_W_head)
        if invalid is None and not (held == round(held) and -1 <= held < self._num_objects):
            last = self._num_objects - 1
            invalid = Finding(ViolationKind.INVALID_INPUT, held, -1.0,
                              f"grasp_state {held} names no object; -1 or 0..{last}")
        if invalid is not None:
            # Nothing measured can be trusted: no speed from this position, no distances.
            return [invalid], {"p_W_tool_m": None, "clearance_m": (np.nan,) * 3}
        q, v = x[:7], x[7:]
        findings = [
            check_joint_positions(q, config.joint_position_tolerance_rad),
            check_joint_velocities(v, config.joint_velocity_fraction),
        ]
        if old.p_W_tool_m is not None and t > old.t_tool_s:
            speed = float(tool_speed_m_s(old.p_W_tool_m, p_W_tool, t - old.t_tool_s))
            findings.append(check_tool_speed(speed, config))
        clearances = robot_clearances(
            self._query_object.Eval(context), self._geometry, X_WB_all, int(held),
            p_W_head, self._head_radius_m, config.clearance_query_m,
            config.head_min_distance_m + config.clearance_query_m)
        summary = clearances.summary_m()
        if not np.all(np.isfinite(summary)):
            findings.append(Finding(ViolationKind.INVALID_INPUT, float("nan"), 0.0,
                                    "non-finite distance from query_object"))
        else:
            findings += check_clearances(clearances, config)
        findings.append(check_tracking(x_d[:7], q, config.tracking_error_rad))
        findings = sorted((f for f in findings if f is not None), key=lambda f: f.kind)
        return findings, {"p_W_tool_m": tuple(p_W_tool), "t_tool_s": t, "clearance_m": summary}

    def _update(self, context, state):
        old = self.monitor_state(context)
        findings, measured = self._findings(context, old)
        reset = self._reset.HasValue(context) and self._reset.Eval(context)[0] > 0.5
        new = advance_monitor_state(old, findings, context.get_time(), reset=reset, **measured)
        state.get_mutable_abstract_state(self._state_index).set_value(new)

    def _calc_stop(self, context, output):
        output.SetAtIndex(0, 0.0 if self.monitor_state(context).stopped_by is None else 1.0)

    def _calc_violation(self, context, output):
        output.set_value(self.monitor_state(context).stopped_by)

    def _calc_counts(self, context, output):
        output.SetFromVector(np.asarray(self.monitor_state(context).counts, dtype=float))

    def _calc_events(self, context, output):
        output.set_value(self.monitor_state(context).events)

    def _calc_clearance(self, context, output):
        output.SetFromVector(np.asarray(self.monitor_state(context).clearance_m, dtype=float))


def violation_counts_by_label(counts) -> dict[str, int]:
    """The ``violation_counts`` output as {kind label: count}."""
    if len(counts) != len(VIOLATION_KINDS):
        raise SceneError(f"violation_counts has {len(counts)} values; expected "
                         f"{len(VIOLATION_KINDS)} ({allowed(k.label for k in VIOLATION_KINDS)})")
    return {k.label: int(c) for k, c in zip(VIOLATION_KINDS, counts, strict=True)}


def add_safety_monitor(builder, station, handles, arm_desired_state_source,
                       config: SafetyConfig | None = None, name: str = "safety_monitor",
                       stop_to=None, head_pose_source=None):
    """Adds a SafetyMonitor to ``builder`` and connects it to ``station`` (already added).

    ``arm_desired_state_source`` is the output port that drives the station's
    ``arm.desired_state`` (the monitor compares it with the measured state). ``stop_to``
    (optional) is an input port that gets the latched ``stop`` (e.g. the executor's
    ``safety_stop``); ``head_pose_source`` (optional) an output port of the person's head
    pose X_WH (e.g. the simulated operator's ``head_pose``). Returns the monitor.
    """
    monitor = builder.AddNamedSystem(name, SafetyMonitor(handles, config))
    for source, sink in (("arm.state", "arm_state"), ("grasp.state", "grasp_state"),
                         ("body_poses", "body_poses"), ("query_object", "query_object")):
        builder.Connect(station.GetOutputPort(source), monitor.GetInputPort(sink))
    builder.Connect(arm_desired_state_source, monitor.GetInputPort("arm_desired_state"))
    if stop_to is not None:
        builder.Connect(monitor.GetOutputPort("stop"), stop_to)
    if head_pose_source is not None:
        builder.Connect(head_pose_source, monitor.GetInputPort("head_pose"))
    return monitor


def build_monitored_scripted_station(scenario, duration_s: float, speed: float = 1.0,
                                     config: SafetyConfig | None = None,
                                     with_monitor: bool = True):
    """The station tracking its scripted motion (``speed`` times as fast), with a monitor.

    Gripper open, nothing grasped. Returns ``(diagram, handles, monitor)`` (monitor None
    when ``with_monitor`` is False: the same diagram without it, for comparisons).
    """
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource

    from gaze_autonomy.scene import station as st

    builder = DiagramBuilder()
    station, handles = st.build_station(scenario)
    builder.AddNamedSystem("station", station)
    source = builder.AddNamedSystem("scripted_motion", TrajectorySource(
        st.scripted_joint_trajectory(scenario.q_home_rad, duration_s, speed),
        output_derivative_order=1))
    gripper = builder.AddNamedSystem(
        "gripper_open", ConstantVectorSource([st.GRIPPER_OPEN_WIDTH_M]))
    no_grasp = builder.AddNamedSystem("no_grasp", ConstantVectorSource([-1.0]))
    builder.Connect(source.get_output_port(), station.GetInputPort("arm.desired_state"))
    builder.Connect(gripper.get_output_port(), station.GetInputPort("gripper.command"))
    builder.Connect(no_grasp.get_output_port(), station.GetInputPort("grasp.command"))
    monitor = None
    if with_monitor:
        monitor = add_safety_monitor(builder, station, handles, source.get_output_port(), config)
    diagram = builder.Build()
    diagram.set_name(f"monitored_{scenario.name}")
    return diagram, handles, monitor
