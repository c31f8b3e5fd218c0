"""The station: one scenario's table, objects, arm, gripper and controllers as a Drake Diagram.

``build_station(scenario, meshcat=None)`` returns ``(diagram, StationHandles)``. The diagram's
exported ports (stable names, looked up with ``diagram.GetInputPort(name)``):

Inputs:
  - ``arm.desired_state`` (14): desired joint positions (rad) and velocities (rad/s), joints 1..7.
  - ``gripper.command`` (1): desired opening width (m), clipped to 0 … 0.085.
  - ``grasp.command`` (1): index of the object to hold (``StationHandles.object_names``), or -1.
Outputs:
  - ``arm.state`` (14): joint positions and velocities.
  - ``arm.torque_commanded`` (7): the arm controller's joint torques after effort limits (N·m).
  - ``gripper.state`` (2): opening width (m) and its rate (m/s).
  - ``grasp.state`` (1): index of the object held now, or -1.
  - ``body_poses``: the plant's body poses (``std::vector<RigidTransform>``, by BodyIndex).
  - ``query_object``: SceneGraph's QueryObject (for distance and ray queries).
  - ``contact_results``: the plant's ContactResults.

Simulate it with ``make_simulator(diagram, handles)``, which installs the monitor that makes
grasps physical (see scene/grasping.py and scene/README.md).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Cylinder, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.math import RigidTransform
from pydrake.multibody.meshcat import ContactVisualizer, ContactVisualizerParams
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from gaze_autonomy.errors import SceneError, allowed
from gaze_autonomy.scene import arm as arm_models
from gaze_autonomy.scene import controllers, grasping
from gaze_autonomy.scene.catalogue import SUPPORT_SURFACE_NAME, object_sdf_uri
from gaze_autonomy.scene.packages import add_to_package_map
from gaze_autonomy.scene.scenario import Scenario, object_poses, pose_matrix

GRIPPER_OPEN_WIDTH_M = arm_models.GRIPPER_STROKE_M


@dataclass(frozen=True)
class StationHandles:
    """What callers need to drive and inspect a built station (systems, bodies, frames)."""

    scenario: Scenario
    plant: object
    scene_graph: object
    arm_instance: object
    gripper_instance: object
    table_body: object
    # Activity objects in scenario order; grasp.command and grasp.state use these indices.
    object_names: tuple[str, ...]
    object_bodies: tuple
    gripper_grasp_frame: object
    grasp_controller: object
    grasp_proxy_joints: tuple

    def object_index(self, name: str) -> int:
        """The index of an object in ``object_names`` (for ``grasp.command``)."""
        if name not in self.object_names:
            raise SceneError(
                f"object '{name}' is not in scenario '{self.scenario.name}'; "
                f"objects: {allowed(self.object_names)}"
            )
        return self.object_names.index(name)

    def object_body(self, name: str):
        """The plant body of an object of this scenario."""
        return self.object_bodies[self.object_index(name)]

    @property
    def q_home_rad(self) -> np.ndarray:
        return np.asarray(self.scenario.q_home_rad, dtype=float)


def build_station(scenario: Scenario, meshcat=None, show_contacts: bool = False):
    """Builds the station Diagram for ``scenario``; returns ``(diagram, StationHandles)``.

    ``meshcat`` (a pydrake.geometry.Meshcat, or None) gets a MeshcatVisualizer of the
    illustration geometry, and contact forces too with ``show_contacts``.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(
            time_step=scenario.time_step_s,
            discrete_contact_approximation=scenario.discrete_contact_approximation,
            contact_model=scenario.contact_model,
            penetration_allowance=scenario.penetration_allowance_m,
            sap_near_rigid_threshold=scenario.sap_near_rigid_threshold,
        ),
        builder,
    )
    plant.set_name("plant")
    scene_graph.set_name("scene_graph")
    parser = Parser(plant)
    add_to_package_map(parser.package_map())

    (table_instance,) = parser.AddModels(url=object_sdf_uri(SUPPORT_SURFACE_NAME))
    table_body = plant.GetBodyByName(SUPPORT_SURFACE_NAME, table_instance)
    plant.WeldFrames(
        plant.world_frame(), table_body.body_frame(), RigidTransform(pose_matrix(scenario.table))
    )

    X_WO = object_poses(scenario)
    object_bodies = []
    for placement in scenario.objects:
        (instance,) = parser.AddModels(url=object_sdf_uri(placement.name))
        body = plant.GetBodyByName(placement.name, instance)
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(X_WO[placement.name]))
        object_bodies.append(body)

    X_WBase = RigidTransform(pose_matrix(scenario.arm_base))
    arm_instance, gripper_instance = arm_models.add_arm_and_gripper(plant, parser, X_WBase)
    _add_mount_post(plant, X_WBase)
    controllers.set_gripper_gains(plant, gripper_instance, scenario.gripper_controller)
    gripper_grasp_frame = plant.GetFrameByName(arm_models.GRIPPER_GRASP_FRAME, gripper_instance)
    proxy_joints = grasping.add_grasp_proxies(plant, gripper_grasp_frame, object_bodies)
    plant.Finalize()

    plant.SetDefaultPositions(arm_instance, np.asarray(scenario.q_home_rad, dtype=float))
    open_fingers = controllers.width_to_finger_positions_matrix()[:2, 0] * GRIPPER_OPEN_WIDTH_M
    plant.SetDefaultPositions(gripper_instance, open_fingers)
    grasping.set_proxy_default_poses(plant, gripper_grasp_frame, proxy_joints)

    gripper_command, gripper_state = controllers.add_gripper_controller(
        builder, plant, gripper_instance
    )
    grasp_controller = builder.AddNamedSystem(
        "grasp_controller",
        grasping.GraspController(plant, gripper_grasp_frame, object_bodies, scenario.grasp),
    )
    # The arm controller carries the held object's weight (grasp_controller says which).
    arm_desired = controllers.add_arm_controller(
        builder, plant, arm_instance, gripper_instance, X_WBase, scenario.arm_controller,
        object_bodies, grasp_controller.GetOutputPort("attached"),
    )
    builder.Connect(
        plant.get_body_poses_output_port(), grasp_controller.GetInputPort("body_poses")
    )
    builder.Connect(gripper_state, grasp_controller.GetInputPort("gripper_state"))

    # Both the gripper controller and the grasp controller read the width command.
    builder.ExportInput(arm_desired, "arm.desired_state")
    builder.ExportInput(gripper_command, "gripper.command")
    builder.ConnectInput("gripper.command", grasp_controller.GetInputPort("gripper_command"))
    builder.ExportInput(grasp_controller.GetInputPort("command"), "grasp.command")
    builder.ExportOutput(plant.get_state_output_port(arm_instance), "arm.state")
    builder.ExportOutput(
        builder.GetSubsystemByName("arm_effort_limits").get_output_port(), "arm.torque_commanded"
    )
    builder.ExportOutput(gripper_state, "gripper.state")
    builder.ExportOutput(grasp_controller.GetOutputPort("attached"), "grasp.state")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )
        if show_contacts:
            ContactVisualizer.AddToBuilder(builder, plant, meshcat, ContactVisualizerParams())

    diagram = builder.Build()
    diagram.set_name(f"station_{scenario.name}")
    handles = StationHandles(
        scenario=scenario,
        plant=plant,
        scene_graph=scene_graph,
        arm_instance=arm_instance,
        gripper_instance=gripper_instance,
        table_body=table_body,
        object_names=tuple(p.name for p in scenario.objects),
        object_bodies=tuple(object_bodies),
        gripper_grasp_frame=gripper_grasp_frame,
        grasp_controller=grasp_controller,
        grasp_proxy_joints=tuple(proxy_joints),
    )
    return diagram, handles


MOUNT_POST_RADIUS_M = 0.04
MOUNT_POST_RGBA = (0.25, 0.25, 0.28, 1.0)


def _add_mount_post(plant, X_WBase) -> None:
    """A visual-only post from the floor to the arm's base: the wheelchair mount, not modelled.

    Without it the arm would seem to float; it has no collision geometry, so it changes
    nothing in the physics.
    """
    height = X_WBase.translation()[2]
    if height <= 0:
        return
    X_WPost = RigidTransform(X_WBase.translation() - [0.0, 0.0, height / 2])
    plant.RegisterVisualGeometry(
        plant.world_body(), X_WPost, Cylinder(MOUNT_POST_RADIUS_M, height), "arm_mount_post",
        np.array(MOUNT_POST_RGBA),
    )


def fix_hold_inputs(diagram, handles: StationHandles, context, q_rad=None) -> None:
    """Fixes the inputs to hold the arm at ``q_rad`` (default: home), gripper open, no grasp."""
    q = handles.q_home_rad if q_rad is None else np.asarray(q_rad, dtype=float)
    diagram.GetInputPort("arm.desired_state").FixValue(context, np.concatenate([q, np.zeros(7)]))
    diagram.GetInputPort("gripper.command").FixValue(context, [GRIPPER_OPEN_WIDTH_M])
    diagram.GetInputPort("grasp.command").FixValue(context, [-1.0])


def sync_grasp_proxies(handles: StationHandles, context) -> None:
    """Re-seats the grasp proxies after object or arm poses were set by hand in ``context``."""
    plant = handles.plant
    grasping.sync_grasp_proxies(
        plant.GetMyMutableContextFromRoot(context),
        handles.gripper_grasp_frame,
        handles.grasp_proxy_joints,
    )


def make_simulator(diagram, handles: StationHandles, context=None, extra_monitor=None):
    """A Simulator for the station whose monitor makes the GraspController's grasps physical.

    ``context`` (optional) is the diagram context to simulate; its grasp proxies are re-seated
    first. ``extra_monitor(root_context)`` runs after the grasp monitor at every step.
    """
    simulator = Simulator(diagram, context) if context is not None else Simulator(diagram)
    sync_grasp_proxies(handles, simulator.get_mutable_context())
    simulator.set_monitor(
        grasping.make_grasp_monitor(
            handles.plant, handles.grasp_controller, handles.grasp_proxy_joints, extra_monitor
        )
    )
    return simulator


# Scripted motion for `gaze-autonomy view` and the benchmark: the arm unfolds from home to
# Kinova's factory "Home" posture (forearm up, gripper forward over the table's edge) and
# folds back, with a (1 - cos) profile: periodic, smooth, at rest at home at t = 0.
SCRIPT_READY_RAD = arm_models.GEN3_HOME_POSITION_RAD
SCRIPT_PERIOD_S = 6.0
SCRIPT_SAMPLE_S = 0.05


def scripted_joint_positions(q_home_rad, t_s):
    """Joint positions (len(t), 7) and velocities (rad/s) of the scripted motion at ``t_s``."""
    t = np.atleast_1d(np.asarray(t_s, dtype=float))[:, None]
    omega = 2.0 * np.pi / SCRIPT_PERIOD_S
    delta = SCRIPT_READY_RAD - np.asarray(q_home_rad, dtype=float)
    q = np.asarray(q_home_rad, dtype=float) + 0.5 * (1.0 - np.cos(omega * t)) * delta
    v = 0.5 * omega * np.sin(omega * t) * delta
    return q, v


def scripted_joint_trajectory(q_home_rad, duration_s: float, speed: float = 1.0):
    """The scripted motion as a cubic-Hermite PiecewisePolynomial over [0, duration_s],
    played ``speed`` times as fast (0.5: half the joint and tool speeds)."""
    from pydrake.trajectories import PiecewisePolynomial

    n = max(2, int(np.ceil(duration_s / SCRIPT_SAMPLE_S)) + 1)
    t = np.linspace(0.0, duration_s, n)
    q, v = scripted_joint_positions(q_home_rad, speed * t)
    return PiecewisePolynomial.CubicHermite(t, q.T, speed * v.T)


def build_scripted_station(
    scenario: Scenario, duration_s: float, meshcat=None, show_contacts: bool = False
):
    """The station with its arm driven by the scripted motion, gripper open, nothing grasped.

    Returns ``(diagram, station, handles)``: the outer diagram, the station subsystem in it,
    and the station's handles.
    """
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource

    builder = DiagramBuilder()
    station, handles = build_station(scenario, meshcat=meshcat, show_contacts=show_contacts)
    builder.AddNamedSystem("station", station)
    source = builder.AddNamedSystem(
        "scripted_motion",
        TrajectorySource(
            scripted_joint_trajectory(scenario.q_home_rad, duration_s), output_derivative_order=1
        ),
    )
    gripper = builder.AddNamedSystem("gripper_open", ConstantVectorSource([GRIPPER_OPEN_WIDTH_M]))
    no_grasp = builder.AddNamedSystem("no_grasp", ConstantVectorSource([-1.0]))
    builder.Connect(source.get_output_port(), station.GetInputPort("arm.desired_state"))
    builder.Connect(gripper.get_output_port(), station.GetInputPort("gripper.command"))
    builder.Connect(no_grasp.get_output_port(), station.GetInputPort("grasp.command"))
    diagram = builder.Build()
    diagram.set_name(f"scripted_{scenario.name}")
    return diagram, station, handles


@dataclass(frozen=True)
class ScriptedRun:
    """Summary of one scripted-motion simulation."""

    scenario: str
    sim_time_s: float
    wall_time_s: float
    # This process's CPU time over the same stepping: on a shared machine it tells the
    # code's own speed apart from time lost to other processes.
    cpu_time_s: float
    max_joint_error_rad: float

    @property
    def realtime_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s

    @property
    def cpu_realtime_factor(self) -> float:
        return self.sim_time_s / self.cpu_time_s


def simulate_scripted(
    scenario: Scenario,
    duration_s: float,
    meshcat=None,
    show_contacts: bool = False,
    realtime_rate: float = 0.0,
    progress: bool = False,
    chunk_s: float = 0.1,
) -> ScriptedRun:
    """Simulates the scripted motion for ``duration_s``; times only the stepping itself.

    ``realtime_rate`` > 0 paces the simulation (for watching it live); ``progress`` shows a
    tqdm bar. The tracking error is sampled at the end of every chunk.
    """
    import time

    from tqdm import tqdm

    diagram, station, handles = build_scripted_station(
        scenario, duration_s, meshcat=meshcat, show_contacts=show_contacts
    )
    simulator = make_simulator(diagram, handles)
    simulator.set_target_realtime_rate(realtime_rate)
    context = simulator.get_mutable_context()
    station_context = station.GetMyContextFromRoot(context)
    trajectory = scripted_joint_trajectory(scenario.q_home_rad, duration_s)
    simulator.Initialize()
    stops = np.append(np.arange(chunk_s, duration_s, chunk_s), duration_s)
    max_error = 0.0
    start, start_cpu = time.perf_counter(), time.process_time()
    for t in tqdm(stops, desc=f"simulating {scenario.name}", unit="chunk", disable=not progress):
        simulator.AdvanceTo(float(t))
        q = station.GetOutputPort("arm.state").Eval(station_context)[:7]
        max_error = max(max_error, float(np.abs(q - trajectory.value(t).ravel()).max()))
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    return ScriptedRun(scenario.name, float(duration_s), wall, cpu, max_error)


@dataclass(frozen=True)
class PlanningScene:
    """A kinematic copy of a station for inverse kinematics and collision checks.

    The table and the objects are welded where ``object_poses`` puts them, so the plant's only
    positions are the arm's 7 and the gripper's 2; a fresh diagram context's scene graph
    checks only the robot against itself and the world.
    """

    diagram: object
    plant: object
    scene_graph: object
    arm_instance: object
    gripper_instance: object
    gripper_grasp_frame: object
    object_names: tuple[str, ...]
    object_bodies: tuple

    def robot_bodies(self) -> list:
        plant = self.plant
        return [
            plant.get_body(i)
            for instance in (self.arm_instance, self.gripper_instance)
            for i in plant.GetBodyIndices(instance)
        ]

    def create_context(self, q_arm_rad=None, gripper_width_m: float = GRIPPER_OPEN_WIDTH_M):
        """A diagram context with the arm at ``q_arm_rad`` (default home) and the fingers set."""
        context = self.diagram.CreateDefaultContext()
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        if q_arm_rad is not None:
            self.plant.SetPositions(plant_context, self.arm_instance, np.asarray(q_arm_rad))
        fingers = controllers.width_to_finger_positions_matrix()[:2, 0] * gripper_width_m
        self.plant.SetPositions(plant_context, self.gripper_instance, fingers)
        grasping.exclude_environment_collisions(
            self.plant,
            self.scene_graph,
            self.scene_graph.GetMyMutableContextFromRoot(context),
            self.robot_bodies(),
        )
        return context


def build_planning_scene(scenario: Scenario, object_poses_W: dict | None = None) -> PlanningScene:
    """The planning copy of ``scenario``'s station; objects at ``object_poses_W`` (name → 4×4
    X_WO; default: the scenario's own poses, lids on their containers). Objects missing from
    the dict are left out (e.g. a lid taken off)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
    parser = Parser(plant)
    add_to_package_map(parser.package_map())
    (table_instance,) = parser.AddModels(url=object_sdf_uri(SUPPORT_SURFACE_NAME))
    plant.WeldFrames(
        plant.world_frame(),
        plant.GetBodyByName(SUPPORT_SURFACE_NAME, table_instance).body_frame(),
        RigidTransform(pose_matrix(scenario.table)),
    )
    poses = object_poses(scenario) if object_poses_W is None else object_poses_W
    names, bodies = [], []
    for name, X_WO in poses.items():
        (instance,) = parser.AddModels(url=object_sdf_uri(name))
        body = plant.GetBodyByName(name, instance)
        plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform(X_WO))
        names.append(name)
        bodies.append(body)
    X_WBase = RigidTransform(pose_matrix(scenario.arm_base))
    arm_instance, gripper_instance = arm_models.add_arm_and_gripper(plant, parser, X_WBase)
    plant.Finalize()
    plant.SetDefaultPositions(arm_instance, np.asarray(scenario.q_home_rad, dtype=float))
    diagram = builder.Build()
    return PlanningScene(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        arm_instance=arm_instance,
        gripper_instance=gripper_instance,
        gripper_grasp_frame=plant.GetFrameByName(arm_models.GRIPPER_GRASP_FRAME, gripper_instance),
        object_names=tuple(names),
        object_bodies=tuple(bodies),
    )
