"""The planner's kinematic copies of a station: one per held object, posed from a snapshot.

``PlanningWorld(scenario)`` builds, once, a kinematic plant for each case the executor meets:
nothing held, or one of the scenario's objects held. Every object not held stands on its own
free joint (its pose is set from the snapshot); a held object hangs from the gripper's grasp
frame on a free joint whose pose is the measured grasp offset X_GO, so the planner moves it
exactly as the simulated grasp will. Scene-graph contexts keep only pairs that involve the
robot (arm, gripper, held object), minus the held object against the gripper it is held by.

``WorldSnapshot`` is what the executor knows when it plans: arm state, object poses, which
object is held and how, the finger opening.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
from pydrake.multibody.tree import QuaternionFloatingJoint, SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from gaze_autonomy.autonomy import geometry, kinematics
from gaze_autonomy.errors import SceneError, allowed
from gaze_autonomy.scene import arm as arm_models
from gaze_autonomy.scene import controllers, grasping
from gaze_autonomy.scene.catalogue import SUPPORT_SURFACE_NAME, object_sdf_uri
from gaze_autonomy.scene.packages import add_to_package_map
from gaze_autonomy.scene.scenario import (
    Scenario,
    object_poses,
    person_head_sphere,
    pose_matrix,
)

# The planner keeps the robot (with the held object) this far outside the person's head sphere:
# the safety monitor's 0.10 m (config/safety.yaml head_clearance) and a 15 mm margin for the
# arm's tracking between the sampled states.
HEAD_KEEP_OUT_M = 0.115
# Pairs farther apart than this are not reported by clearance queries (a clearance reported
# as this bound means "at least this").
CLEARANCE_QUERY_M = 0.03
# The planning scene's body that carries the person's head sphere (grown by HEAD_KEEP_OUT_M).
HEAD_BODY_NAME = "person_head"
# The name ``PlanningScene.geometries`` gives the gripper's collision geometries by.
GRIPPER_GEOMETRIES = "<gripper>"


@dataclass
class WorldSnapshot:
    """What the planner knows: arm state, object poses X_WO (4×4), what is held and how."""

    q: np.ndarray
    object_poses_W: dict
    held: str = ""
    # Pose of the held object in the gripper's grasp frame (4×4), when something is held.
    X_GO: np.ndarray | None = None
    gripper_width_m: float = arm_models.GRIPPER_STROKE_M
    v: np.ndarray = field(default_factory=lambda: np.zeros(7))
    # What the held spoon carries: the container it scooped from ('' empty; see
    # ``primitives.held_load``). The affordance table's 'loaded' / 'empty' conditions read it.
    held_load: str = ""
    a: np.ndarray = field(default_factory=lambda: np.zeros(7))
    # What the objects not held carry (a spoon set down loaded keeps its load, as in
    # ``primitives.held_load``): for the dry run (``planned_outcome``), object -> container.
    loads: dict = field(default_factory=dict)
    # Where the person's head sphere is now (its centre, (3,) m; ``scenario.
    # head_sphere_centre_W`` of the head pose the eye tracker gives): None, the scenario's.
    p_W_head: np.ndarray | None = None


class PlanningScene:
    """One kinematic copy: table welded, objects on free joints, ``held`` hanging from G."""

    def __init__(self, scenario: Scenario, held: str):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), builder)
        parser = Parser(plant)
        add_to_package_map(parser.package_map())
        (table,) = parser.AddModels(url=object_sdf_uri(SUPPORT_SURFACE_NAME))
        self.table_body = plant.GetBodyByName(SUPPORT_SURFACE_NAME, table)
        plant.WeldFrames(
            plant.world_frame(), self.table_body.body_frame(),
            RigidTransform(pose_matrix(scenario.table)),
        )
        # The person's head, grown by the keep-out distance: an obstacle like any other, on a
        # free body so that it stands where the snapshot has the head (the person's seated
        # posture and head turns move it by centimetres: 46-52 mm from the scenario's head
        # for two of the loop's operators, where a reach passed the forearm 99.7 mm from it).
        self._p_W_head_nominal, radius = person_head_sphere(scenario)
        self.head_body = plant.AddRigidBody(
            HEAD_BODY_NAME, plant.AddModelInstance(HEAD_BODY_NAME),
            SpatialInertia.SolidSphereWithMass(1.0, radius))
        plant.RegisterCollisionGeometry(
            self.head_body, RigidTransform(), Sphere(radius + HEAD_KEEP_OUT_M),
            "person_head_keep_out", CoulombFriction(0.0, 0.0))
        self.object_names = tuple(p.name for p in scenario.objects)
        self.bodies = {}
        for name in self.object_names:
            (instance,) = parser.AddModels(url=object_sdf_uri(name))
            self.bodies[name] = plant.GetBodyByName(name, instance)
        X_WBase = RigidTransform(pose_matrix(scenario.arm_base))
        self.arm_instance, self.gripper_instance = arm_models.add_arm_and_gripper(
            plant, parser, X_WBase
        )
        self.gripper_frame = plant.GetFrameByName(
            arm_models.GRIPPER_GRASP_FRAME, self.gripper_instance
        )
        self.held = held
        self.held_joint = None
        if held:
            self.held_joint = plant.AddJoint(QuaternionFloatingJoint(
                "held_offset", self.gripper_frame, self.bodies[held].body_frame()
            ))
        plant.Finalize()
        self.diagram = builder.Build()
        self.plant, self.scene_graph = plant, scene_graph
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.arm_indices = grasping.arm_position_indices(plant, self.arm_instance)
        robot = [plant.get_body(i) for inst in (self.arm_instance, self.gripper_instance)
                 for i in plant.GetBodyIndices(inst)]
        self.robot_bodies = robot + ([self.bodies[held]] if held else [])
        gripper_bodies = set(plant.GetBodyIndices(self.gripper_instance))
        self._arm_link_geometries = {
            g for i in plant.GetBodyIndices(self.arm_instance) if i not in gripper_bodies
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(i))}
        grasping.exclude_environment_collisions(
            plant, scene_graph, scene_graph.GetMyMutableContextFromRoot(self.context),
            self.robot_bodies,
        )
        self._ignored, self._ignored_names, self._id_sets = [], [], {}
        # How many of ``_ignored`` (its first entries) SceneGraph filters already
        # (``drake_filtered``): the queries need not drop those pairs again in Python.
        self._filtered = 0
        self.chain = kinematics.arm_chain(plant, self.plant_context, self.arm_instance,
                                          self.gripper_frame)

        self._filters = scene_graph.collision_filter_manager(
            scene_graph.GetMyMutableContextFromRoot(self.context)
        )
        if held:
            gripper = GeometrySet(
                [g for i in plant.GetBodyIndices(self.gripper_instance)
                 for g in plant.GetCollisionGeometriesForBody(plant.get_body(i))]
            )
            self._filters.Apply(
                CollisionFilterDeclaration().ExcludeBetween(gripper, self.geometries(held))
            )

    def geometries(self, name: str) -> GeometrySet:
        """The collision geometries of an object (or 'table'; '*': every geometry;
        GRIPPER_GEOMETRIES: the gripper's)."""
        if name == GRIPPER_GEOMETRIES:
            return GeometrySet([g for i in self.plant.GetBodyIndices(self.gripper_instance)
                                for g in self.plant.GetCollisionGeometriesForBody(
                                    self.plant.get_body(i))])
        if name == "*":
            inspector = self.scene_graph.model_inspector()
            return GeometrySet([g for g in inspector.GetAllGeometryIds()
                                if inspector.GetProximityProperties(g) is not None])
        body = self.table_body if name == SUPPORT_SURFACE_NAME else self.bodies[name]
        return GeometrySet(self.plant.GetCollisionGeometriesForBody(body))

    def set_snapshot(self, snapshot: WorldSnapshot) -> None:
        """Poses the objects, the held object's offset, the fingers and the arm."""
        plant, ctx = self.plant, self.plant_context
        for name in self.object_names:
            if name == self.held:
                continue
            if name not in snapshot.object_poses_W:
                raise SceneError(f"snapshot has no pose for '{name}'; it has "
                                 f"{allowed(snapshot.object_poses_W)}")
            plant.SetFreeBodyPose(ctx, self.bodies[name], RigidTransform(
                snapshot.object_poses_W[name]))
        if self.held:
            if snapshot.X_GO is None:
                raise SceneError(f"snapshot holds '{self.held}' but gives no grasp offset X_GO")
            self.held_joint.SetPose(ctx, RigidTransform(snapshot.X_GO))
        p_W_head = (self._p_W_head_nominal if snapshot.p_W_head is None
                    else np.asarray(snapshot.p_W_head, dtype=float))
        plant.SetFreeBodyPose(ctx, self.head_body, RigidTransform(p_W_head))
        fingers = controllers.width_to_finger_positions_matrix()[:2, 0] * snapshot.gripper_width_m
        plant.SetPositions(ctx, self.gripper_instance, fingers)
        self.set_arm(snapshot.q)

    def set_arm(self, q) -> None:
        self.plant.SetPositions(self.plant_context, self.arm_instance, np.asarray(q, dtype=float))

    def X_WG(self, q=None) -> np.ndarray:
        if q is not None:
            self.set_arm(q)
        return self.gripper_frame.CalcPoseInWorld(self.plant_context).GetAsMatrix4()

    def X_WO(self, name: str, q=None) -> np.ndarray:
        if q is not None:
            self.set_arm(q)
        return self.bodies[name].EvalPoseInWorld(self.plant_context).GetAsMatrix4()

    def ignoring(self, pairs):
        """A context manager that leaves the given (name, name) collision pairs out ('*' as
        the second name: the first against everything) of this scene's clearance queries.

        The pairs are dropped from the query results in Python (cheap: a SceneGraph filter
        declaration costs milliseconds to apply and remove); ``drake_filtered`` applies them
        to SceneGraph itself for a solver's collision constraint."""
        return _Ignoring(self, pairs)

    def drake_filtered(self, arm_links_only: bool = False):
        """A context manager that applies the pairs being ignored as SceneGraph filters
        (``arm_links_only``: also the hand's, gripper and held object, against everything)."""
        pairs = list(self._ignored_names)
        if arm_links_only:
            pairs += [(GRIPPER_GEOMETRIES, "*")] + ([(self.held, "*")] if self.held else [])
        return _TransientFilter(self, pairs)

    def _ids(self, name: str):
        """Collision geometry ids of an object ('table'), None for '*' (every geometry)."""
        if name == "*":
            return None
        if name not in self._id_sets:
            body = self.table_body if name == SUPPORT_SURFACE_NAME else self.bodies[name]
            self._id_sets[name] = frozenset(self.plant.GetCollisionGeometriesForBody(body))
        return self._id_sets[name]

    @staticmethod
    def _kept_ids(a, b, ignored) -> bool:
        for A, B in ignored:
            if ((a in A and (B is None or b in B)) or (b in A and (B is None or a in B))):
                return False
        return True

    def _pairs(self, max_distance_m: float):
        """Signed distances (id_A, id_B, distance) of the kept pairs within the bound."""
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance_m)
        ignored = self._ignored[self._filtered:]  # those SceneGraph does not filter
        if not ignored:
            return [(p.id_A, p.id_B, p.distance) for p in pairs]
        return [(p.id_A, p.id_B, p.distance) for p in pairs
                if self._kept_ids(p.id_A, p.id_B, ignored)]

    def clearances_m(self, q=None, max_distance_m: float = CLEARANCE_QUERY_M):
        """(all, arm links): the smallest signed distance between the robot (with the held
        object) and the rest, and between an arm link (not the gripper, not the held object)
        and anything; both from one query, each at most ``max_distance_m``. Negative: the
        deepest penetration. The safety monitor lets the hand touch but keeps the arm's links
        1 mm from everything."""
        if q is not None:
            self.set_arm(q)
        overall = arm = max_distance_m
        links = self._arm_link_geometries
        for a, b, d in self._pairs(max_distance_m):
            d = -np.inf if d != d else d  # a distance that cannot be computed is not clear
            overall = min(overall, d)
            if a in links or b in links:
                arm = min(arm, d)
        return overall, arm

    def clearance_m(self, q=None) -> float:
        """The smallest signed distance between the robot (with the held object) and the rest."""
        return self.clearances_m(q)[0]

    def arm_link_clearance_m(self, q=None, max_distance_m: float = 0.005) -> float:
        """The smallest distance between an arm link and anything else (at most
        ``max_distance_m``)."""
        return self.clearances_m(q, max_distance_m)[1]

    def tool_speed_m_s(self, q, v) -> np.ndarray:
        """Speed (N,) of the gripper's grasp frame origin for joint states (N, 7)."""
        return kinematics.grasp_speeds_m_s(self.chain, q, v)


class _Ignoring:
    def __init__(self, scene: PlanningScene, pairs):
        self._scene, self._pairs = scene, list(pairs)

    def __enter__(self):
        for a, b in self._pairs:
            a, b = (b, a) if a == "*" else (a, b)
            self._scene._ignored.append((self._scene._ids(a), self._scene._ids(b)))
            self._scene._ignored_names.append((a, b))
        return self._scene

    def __exit__(self, *exc):
        n = len(self._pairs)
        if n:
            del self._scene._ignored[-n:]
            del self._scene._ignored_names[-n:]
        return False


class _TransientFilter:
    def __init__(self, scene: PlanningScene, pairs):
        self._scene, self._pairs, self._ids = scene, list(pairs), []

    def __enter__(self):
        for a, b in self._pairs:
            declaration = CollisionFilterDeclaration().ExcludeBetween(
                self._scene.geometries(a), self._scene.geometries(b)
            )
            self._ids.append(self._scene._filters.ApplyTransient(declaration))
        # Every pair being ignored is now filtered in SceneGraph (pairs ignored later, inside
        # this context, are still dropped in Python).
        self._filtered_before = self._scene._filtered
        self._scene._filtered = len(self._scene._ignored)
        return self._scene

    def __exit__(self, *exc):
        for i in self._ids:
            self._scene._filters.RemoveDeclaration(i)
        self._scene._filtered = self._filtered_before
        return False


class PlanningWorld:
    """The scenario's planning scenes, built on first use and kept (one per held object)."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.object_names = tuple(p.name for p in scenario.objects)
        self._scenes: dict = {}
        # The objects' convex hulls (set-down footprints, carry heights), loaded once here
        # rather than in the first plan that needs them (trimesh's import alone takes seconds).
        for name in self.object_names:
            geometry.hull_vertices(name)

    def build_scenes(self) -> "PlanningWorld":
        """Builds every planning scene now (nothing held, and each object held: ≈ 0.4 s each,
        most of it parsing the models), so that no trigger's planning pays for one."""
        for held in ("", *self.object_names):
            self.scene(held)
        return self

    def scene(self, held: str = "") -> PlanningScene:
        if held and held not in self.object_names:
            raise SceneError(f"'{held}' is not an object of scenario '{self.scenario.name}'; "
                             f"objects: {allowed(self.object_names)}")
        if held not in self._scenes:
            self._scenes[held] = PlanningScene(self.scenario, held)
        return self._scenes[held]

    def posed(self, snapshot: WorldSnapshot) -> PlanningScene:
        scene = self.scene(snapshot.held)
        scene.set_snapshot(snapshot)
        return scene

    def initial_snapshot(self) -> WorldSnapshot:
        """The scenario at rest: arm at home, gripper open, nothing held."""
        return WorldSnapshot(q=np.asarray(self.scenario.q_home_rad, dtype=float),
                             object_poses_W=object_poses(self.scenario))
