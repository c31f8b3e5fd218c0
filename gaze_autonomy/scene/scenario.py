"""Scenario schema: the physical layout of one activity's workspace, loaded from YAML.

A scenario places the table, the arm's base (beside the user's seat, like a wheelchair-mounted
arm), the activity's objects on the table, and the user's nominal head pose, and sets the
simulation's contact model and controller gains. Shipped scenarios live in
``gaze_autonomy/scenarios/NAME.yaml``. Loading first checks the YAML against the dataclass
schema (unknown keys, wrong types, with line and column), then goes through Drake's
``yaml_load_typed``, then checks names against the model catalogue, so a typo gives one error
naming the file, the key and the allowed values.
"""

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaze_autonomy.errors import ConfigError, allowed
from gaze_autonomy.shipped_files import (
    read_config_text,
    shipped_names,
    shipped_yaml_path,
    yaml_error_text,
)

SCENARIOS_DIR = Path(__file__).resolve().parents[1] / "scenarios"
CONTACT_MODELS = ("point", "hydroelastic_with_fallback")
# The discrete approximations Drake solves with its SAP solver (weld constraints need it).
SAP_APPROXIMATIONS = ("lagged", "sap", "similar")


@dataclass
class PoseConfig:
    """A pose in the parent (world) frame: translation in metres, roll-pitch-yaw in degrees."""

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class ObjectPlacement:
    """An activity object at rest: catalogue name and pose of its object frame.

    Object frames have their origin at the centre of the object's base, z up, so an object
    resting on the table has ``pose.xyz[2]`` equal to the table top height (a lid resting on
    its container sits higher).
    """

    name: str = ""
    pose: PoseConfig = field(default_factory=PoseConfig)
    # A lid or cap closed on its container: the name of that container (another object of
    # the scenario). The object's frame then sits on the container's ``lid_seat`` frame and
    # ``pose`` must be left out.
    seated_on: str = ""


@dataclass
class ArmControllerConfig:
    """Inverse-dynamics PID gains per joint 1..7, acting on joint accelerations.

    ``kp`` in 1/s², ``ki`` in 1/s³, ``kd`` in 1/s: the controller commands
    ``vd = kp·(q_d − q) + ki·∫(q_d − q) + kd·(v_d − v)`` through the arm's mass matrix.
    """

    kp: list[float] = field(default_factory=lambda: [900.0] * 7)
    ki: list[float] = field(default_factory=lambda: [0.0] * 7)
    kd: list[float] = field(default_factory=lambda: [60.0] * 7)


@dataclass
class GripperControllerConfig:
    """Finger-slider PD gains (both fingers): stiffness N/m and damping N·s/m.

    The damping is high on purpose: after a step in the width command each finger approaches
    at about ``kp / kd × error`` (≤ 74 mm/s per finger over its 42.5 mm travel, a width rate
    ≤ 148 mm/s, within the 2F-85's fastest 150 mm/s), and a blocked finger squeezes with
    ``kp × error`` up to its effort limit.
    """

    kp_n_per_m: float = 4000.0
    kd_n_s_per_m: float = 2300.0


@dataclass
class GraspConfig:
    """When the grasp controller may attach an object (see scene/grasping.py)."""

    # The gripper's grasp frame must be this close to one of the object's grasp frames.
    position_tolerance_m: float = 0.02
    # Approach axes (z) and closing axes (y, either sign) must agree within this angle.
    angle_tolerance_deg: float = 20.0
    # Period of the grasp controller's decision update.
    period_s: float = 0.01


# Centre of the sphere that encloses the seated person's head, in the head frame (origin
# between the eyes, x forward, z up): 7 cm behind and 2 cm below the eyes. With a 0.15 m
# radius it holds the adult head (nose ≈ 3 cm in front of the eyes, vertex ≈ 12 cm above,
# chin ≈ 12 cm below and 4 cm in front, back of the head ≈ 19 cm behind the glabella).
PERSON_HEAD_CENTER_H_M = (-0.07, 0.0, -0.02)
PERSON_HEAD_RADIUS_M = 0.15


@dataclass
class PersonHeadConfig:
    """The seated person's head as a sphere (world frame), kept clear by the safety monitor."""

    # Centre (m). Empty: PERSON_HEAD_CENTER_H_M in the nominal head frame ``head``.
    center_xyz: list[float] = field(default_factory=list)
    radius_m: float = PERSON_HEAD_RADIUS_M


@dataclass
class Scenario:
    """One workspace. All poses are in the world frame (z up, metres)."""

    name: str = ""
    # The paper's activity this layout serves: powdered_drink, instant_coffee, cleaning_sponge.
    activity: str = ""
    # Pose of the table model's frame, whose origin is at the centre of the table top surface.
    table: PoseConfig = field(default_factory=PoseConfig)
    # Pose of the arm's base_link (its mount on the seat/wheelchair frame).
    arm_base: PoseConfig = field(default_factory=PoseConfig)
    # Arm home configuration, joints 1..7 (rad).
    q_home_rad: list[float] = field(default_factory=lambda: [0.0] * 7)
    objects: list[ObjectPlacement] = field(default_factory=list)
    # The user's nominal head pose (the eye tracker's head frame: x forward, y left, z up).
    head: PoseConfig = field(default_factory=PoseConfig)
    # The head as a sphere for clearance checks; by default placed from ``head``.
    person_head: PersonHeadConfig = field(default_factory=PersonHeadConfig)
    # MultibodyPlant discrete time step (s).
    time_step_s: float = 0.002
    # MultibodyPlant contact model; see CONTACT_MODELS.
    contact_model: str = "point"
    # Discrete contact approximation; see SAP_APPROXIMATIONS. "lagged" was the fastest here
    # and kept resting objects stillest (0.0 mm against 0.6 mm for "sap" over 3 s at 10 ms).
    discrete_contact_approximation: str = "lagged"
    # Sets the point-contact stiffness of geometries that declare none (Drake estimates it
    # from the heaviest body's weight and this allowance).
    penetration_allowance_m: float = 1e-3
    # SAP's near-rigid regularisation (Drake's default 1.0) softens contacts of light bodies
    # to a time scale of a few steps: at 10 ms the fingers sank 4.5 mm into the mug's handle
    # under a 5 N squeeze. 0 turns it off: the declared stiffness holds (0.1 mm at 24 N).
    sap_near_rigid_threshold: float = 0.0
    arm_controller: ArmControllerConfig = field(default_factory=ArmControllerConfig)
    gripper_controller: GripperControllerConfig = field(default_factory=GripperControllerConfig)
    grasp: GraspConfig = field(default_factory=GraspConfig)


def scenario_names() -> list[str]:
    """The scenarios shipped with the package."""
    return shipped_names(SCENARIOS_DIR)


def scenario_path(name_or_path: str | Path) -> Path:
    """The YAML file for a shipped scenario name, or the given path if it is a file."""
    return shipped_yaml_path(name_or_path, SCENARIOS_DIR, "scenario")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Loads and validates a scenario (a shipped name or a YAML path)."""
    from pydrake.common.yaml import yaml_load_typed

    path = scenario_path(name_or_path)
    text = read_config_text(path, "scenario")
    check_yaml_against_schema(text, Scenario, source=str(path))
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError) as e:
        known = allowed(f.name for f in dataclasses.fields(Scenario))
        raise ConfigError(f"scenario '{path}': {e} (scenario keys: {known})") from None
    validate_scenario(scenario, source=str(path))
    return scenario


def check_yaml_against_schema(
    text: str, schema: type, source: str, kind: str = "scenario"
) -> None:
    """Raises ConfigError at the first YAML syntax error, unknown key or mistyped value.

    The message names the ``kind`` of file and the file, the line and column, the key path
    (``objects[1].pose.xyz``) and what is allowed there.
    """
    import yaml

    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        raise ConfigError(
            f"{kind} '{source}': malformed YAML at {yaml_error_text(e)}; must be a YAML mapping"
        ) from None
    if root is None:
        raise ConfigError(f"{kind} '{source}': the file is empty; expected a mapping of keys")
    _check_node(root, schema, "", f"{kind} '{source}'")


def _where(node) -> str:
    return f"line {node.start_mark.line + 1}, column {node.start_mark.column + 1}"


def _check_node(node, expected, key: str, what: str) -> None:
    import yaml

    label = key or "the document"

    def fail(message: str):
        raise ConfigError(f"{what}: {_where(node)}: {label} {message}")

    if dataclasses.is_dataclass(expected):
        if not isinstance(node, yaml.MappingNode):
            keys = allowed(f.name for f in dataclasses.fields(expected))
            fail(f"should be a mapping with keys: {keys}")
        hints = typing.get_type_hints(expected)
        for key_node, value_node in node.value:
            name = key_node.value
            if name not in hints:
                child = f"{key}.{name}" if key else name
                raise ConfigError(
                    f"{what}: {_where(key_node)}: '{child}' is not a known key; "
                    f"allowed: {allowed(hints)}"
                )
            _check_node(value_node, hints[name], f"{key}.{name}" if key else name, what)
        return
    if typing.get_origin(expected) is list:
        (item_type,) = typing.get_args(expected)
        if not isinstance(node, yaml.SequenceNode):
            fail("should be a list")
        for i, item in enumerate(node.value):
            _check_node(item, item_type, f"{key}[{i}]", what)
        return
    if not isinstance(node, yaml.ScalarNode):
        fail(f"should be a single {expected.__name__} value")
    if expected is float:
        try:
            value = float(node.value)
        except ValueError:
            fail(f"is '{node.value}'; expected a number")
        if not math.isfinite(value):
            fail(f"is '{node.value}'; expected a finite number")


def validate_scenario(scenario: Scenario, source: str = "<scenario>") -> None:
    """Checks names and shapes; raises ConfigError naming the key and the allowed values."""
    from gaze_autonomy.activity_objects import shipped_activity_objects
    from gaze_autonomy.scene.arm import GEN3_POSITION_LIMITS_RAD
    from gaze_autonomy.scene.catalogue import OBJECT_NAMES, object_spec

    def fail(key: str, message: str):
        raise ConfigError(f"scenario '{source}': {key} {message}")

    def check_pose(key: str, pose: PoseConfig):
        if len(pose.xyz) != 3:
            fail(f"{key}.xyz", f"has {len(pose.xyz)} values; expected 3 (metres)")
        if len(pose.rpy_deg) != 3:
            fail(f"{key}.rpy_deg", f"has {len(pose.rpy_deg)} values; expected 3 (degrees)")

    def check_gains(key: str, values: list[float]):
        if len(values) != 7:
            fail(key, f"has {len(values)} values; expected 7 (joints 1..7)")
        if any(v < 0 for v in values):
            fail(key, f"is {values}; gains must be >= 0")

    if not scenario.name:
        fail("name", "is empty; give the scenario a name")
    activity_objects = shipped_activity_objects()
    if scenario.activity and scenario.activity not in activity_objects:
        fail(
            "activity",
            f"'{scenario.activity}' is not a known activity; known: {allowed(activity_objects)}",
        )
    if len(scenario.q_home_rad) != 7:
        fail("q_home_rad", f"has {len(scenario.q_home_rad)} values; expected 7 (rad)")
    for j, (q, limit) in enumerate(zip(scenario.q_home_rad, GEN3_POSITION_LIMITS_RAD, strict=True)):
        if abs(q) > limit:
            # Most often a value typed in degrees.
            fail(f"q_home_rad[{j}]", f"is {q}; joint_{j + 1} allows ±{limit:.3f} rad")
    if scenario.time_step_s <= 0:
        fail("time_step_s", f"is {scenario.time_step_s}; expected > 0")
    if scenario.sap_near_rigid_threshold < 0:
        fail(
            "sap_near_rigid_threshold",
            f"is {scenario.sap_near_rigid_threshold}; expected >= 0",
        )
    if scenario.penetration_allowance_m <= 0:
        fail("penetration_allowance_m", f"is {scenario.penetration_allowance_m}; expected > 0")
    if scenario.contact_model not in CONTACT_MODELS:
        fail(
            "contact_model",
            f"'{scenario.contact_model}' is not a supported contact model; "
            f"allowed: {allowed(CONTACT_MODELS)}",
        )
    if scenario.discrete_contact_approximation not in SAP_APPROXIMATIONS:
        fail(
            "discrete_contact_approximation",
            f"'{scenario.discrete_contact_approximation}' is not supported; "
            f"allowed: {allowed(SAP_APPROXIMATIONS)}",
        )
    for key in ("table", "arm_base", "head"):
        check_pose(key, getattr(scenario, key))
    sphere = scenario.person_head
    if len(sphere.center_xyz) not in (0, 3):
        fail("person_head.center_xyz", f"has {len(sphere.center_xyz)} values; expected 3 "
             "(metres) or none (placed from head)")
    if sphere.radius_m <= 0:
        fail("person_head.radius_m", f"is {sphere.radius_m}; expected > 0")
    p_WC, radius = person_head_sphere(scenario)
    eyes_off = float(np.linalg.norm(np.asarray(scenario.head.xyz, dtype=float) - p_WC))
    if eyes_off >= radius:
        # A sphere that misses the eyes guards some other place than the person's head.
        fail("person_head", f"(centre {np.round(p_WC, 3).tolist()}, radius {radius} m) does not "
             f"contain the eyes at head.xyz {list(scenario.head.xyz)} ({eyes_off:.3f} m away)")
    for gain in ("kp", "ki", "kd"):
        check_gains(f"arm_controller.{gain}", getattr(scenario.arm_controller, gain))
    for section in ("gripper_controller", "grasp"):
        for f in dataclasses.fields(getattr(scenario, section)):
            value = getattr(getattr(scenario, section), f.name)
            if value <= 0:
                fail(f"{section}.{f.name}", f"is {value}; expected > 0")
    grasp = scenario.grasp
    steps = grasp.period_s / scenario.time_step_s
    if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
        # Events off the plant's own step times would make the simulator stop in between.
        fail(
            "grasp.period_s",
            f"is {grasp.period_s}; expected a whole multiple of time_step_s "
            f"({scenario.time_step_s})",
        )
    seen = set()
    for i, placement in enumerate(scenario.objects):
        if placement.name not in OBJECT_NAMES:
            fail(
                f"objects[{i}].name",
                f"'{placement.name}' is not a known object; known: {allowed(OBJECT_NAMES)}",
            )
        if placement.name in seen:
            fail(f"objects[{i}].name", f"'{placement.name}' appears twice; names must be unique")
        seen.add(placement.name)
        check_pose(f"objects[{i}].pose", placement.pose)
    names = [p.name for p in scenario.objects]
    for i, placement in enumerate(scenario.objects):
        if not placement.seated_on:
            continue
        key = f"objects[{i}].seated_on"
        if placement.seated_on not in names:
            fail(key, f"'{placement.seated_on}' is not an object of this scenario; must be one"
                 f" of its objects: {allowed(names)}")
        # Only a lid's own container has the seat it was shaped for (containers rest on
        # the table, so this also rules out stacking lids).
        fits_on = object_spec(placement.name).fits_on
        if fits_on is None:
            lids = [n for n in OBJECT_NAMES if object_spec(n).fits_on]
            fail(key, f"is set, but '{placement.name}' is not a lid or cap; only lids and caps sit"
                 " on containers: "
                 f"{allowed(lids)}")
        if placement.seated_on != fits_on:
            fail(key, f"'{placement.seated_on}' is not the container '{placement.name}' closes; "
                 f"allowed: {fits_on}")
        if placement.pose != PoseConfig():
            fail(f"objects[{i}].pose", f"is given, but '{placement.name}' is seated_on "
                 f"'{placement.seated_on}', which sets its pose; remove one of the two")
    if scenario.activity:
        missing = set(activity_objects[scenario.activity]) - seen
        if missing:
            fail(
                "objects",
                f"lack {allowed(missing)}; must place all that activity '{scenario.activity}'"
                " uses: "
                f"{allowed(activity_objects[scenario.activity])}",
            )


def pose_matrix(pose: PoseConfig) -> np.ndarray:
    """The (4, 4) homogeneous transform of a PoseConfig (Drake's roll-pitch-yaw convention)."""
    return _transform(pose.xyz, np.deg2rad(pose.rpy_deg))


def _transform(xyz_m, rpy_rad) -> np.ndarray:
    from gaze_autonomy.transforms import quat_from_rpy, quat_to_matrix

    X = np.eye(4)
    X[:3, :3] = quat_to_matrix(quat_from_rpy(np.asarray(rpy_rad, dtype=float)))
    X[:3, 3] = xyz_m
    return X


def person_head_sphere(scenario: Scenario) -> tuple[np.ndarray, float]:
    """The person's head sphere: world centre p_WC (3,) in metres and its radius."""
    sphere = scenario.person_head
    if sphere.center_xyz:
        return np.asarray(sphere.center_xyz, dtype=float), float(sphere.radius_m)
    X_WH = pose_matrix(scenario.head)
    p_WC = X_WH[:3, :3] @ np.asarray(PERSON_HEAD_CENTER_H_M) + X_WH[:3, 3]
    return p_WC, float(sphere.radius_m)


def head_sphere_in_head_frame(scenario: Scenario) -> np.ndarray:
    """The head sphere's centre p_HC (3,) in the head frame: where ``person_head_sphere``
    puts it relative to the scenario's nominal head."""
    p_WC, _ = person_head_sphere(scenario)
    X_WH0 = pose_matrix(scenario.head)
    return X_WH0[:3, :3].T @ (p_WC - X_WH0[:3, 3])


def head_sphere_centre_W(scenario: Scenario, X_WH=None) -> np.ndarray:
    """The head sphere's centre (3,) when the head frame is at ``X_WH`` (4×4; None: the
    scenario's nominal head, ``person_head_sphere``): the sphere keeps its place in the head
    frame (``head_sphere_in_head_frame``)."""
    if X_WH is None:
        return person_head_sphere(scenario)[0]
    X_WH = np.asarray(X_WH, dtype=float)
    return X_WH[:3, :3] @ head_sphere_in_head_frame(scenario) + X_WH[:3, 3]


def object_poses(scenario: Scenario) -> dict[str, np.ndarray]:
    """World poses X_WO (4, 4) of the scenario's objects, lids resolved onto their seats."""
    from gaze_autonomy.scene.catalogue import object_spec

    poses = {p.name: pose_matrix(p.pose) for p in scenario.objects if not p.seated_on}
    for placement in scenario.objects:
        if placement.seated_on:
            seat = object_spec(placement.seated_on).frames["lid_seat"]
            X_CS = _transform(seat.xyz_m, seat.rpy_rad)
            poses[placement.name] = poses[placement.seated_on] @ X_CS
    return {p.name: poses[p.name] for p in scenario.objects}
