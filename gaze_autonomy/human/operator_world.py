"""A world for the operator without a robot: a corpus trial's hands move the objects.

For the operator's own tests and statistics, before (and beside) the closed loop: the
objects move as a simulated person's hands move them in a planned corpus trial
(``generator.plan_trial``), the hand playing the dominant role stands in for the gripper,
and what it holds is the grasp state. The operator watching this world does not know the
plan; it sees poses, as it sees the station's. This is a stand-in for the arm's motion, not a
model of it (the arm is slower, and its post-conditions come from the executor).
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from gaze_autonomy.human.generator import TrialPlan

OPERATOR_SAMPLE_LAG_S = 1e-4


class PlannedHandsWorld(LeafSystem):
    """Body poses and grasp state of a planned corpus trial, as the station would give them.

    Output ports:
        body_poses (abstract std::vector<RigidTransform>): every body of ``plant`` (the
            station's, for the body indices): the trial's objects where its hands put them,
            the gripper body where the dominant-role hand is; the rest as in a default
            context.
        grasp_state (1): index (in ``object_names``) of what that hand holds, or -1.
    """

    def __init__(self, plant, gripper_grasp_frame, object_names, plan: TrialPlan):
        super().__init__()
        self._plan = plan
        self._names = tuple(object_names)
        context = plant.CreateDefaultContext()
        self._template = list(plant.get_body_poses_output_port().Eval(context))
        self._object_bodies = [int(plant.GetBodyByName(n).index()) for n in self._names]
        self._gripper_body = int(gripper_grasp_frame.body().index())
        self._X_GB = gripper_grasp_frame.GetFixedPoseInBodyFrame().inverse()
        self.DeclareAbstractOutputPort(
            "body_poses",
            lambda: plant.get_body_poses_output_port().Allocate(),
            self._calc_poses,
        )
        self.DeclareVectorOutputPort("grasp_state", 1, self._calc_grasp)

    def gripper_hand(self, t_s: float) -> str:
        """The hand of the latest dominant-role primitive started by ``t_s``."""
        hand = self._plan.subject.dominant_hand
        for prim in self._plan.hands.primitives:
            if prim.label.t_start_s > t_s:
                break
            if prim.role == "dominant":
                hand = prim.label.hand
        return hand

    def _calc_poses(self, context, out) -> None:
        t = np.array([context.get_time()])
        poses = list(self._template)
        for name, i in zip(self._names, self._object_bodies, strict=True):
            if name in self._plan.workspace.objects:
                poses[i] = _rigid(*self._plan.hands.body_pose(name, t))
        X_WG = _rigid(*self._plan.hands.body_pose(self.gripper_hand(t[0]), t))
        poses[self._gripper_body] = X_WG.multiply(self._X_GB)
        out.set_value(poses)

    def _calc_grasp(self, context, out) -> None:
        t = context.get_time()
        hand = self.gripper_hand(t)
        held = -1
        for name, track in self._plan.hands.objects.items():
            if track.parent_at(t).parent == hand and name in self._names:
                held = self._names.index(name)
        out.SetAtIndex(0, float(held))


def _rigid(p: np.ndarray, q: np.ndarray) -> RigidTransform:
    return RigidTransform(RotationMatrix(Quaternion(np.asarray(q[0], dtype=float))), p[0])


@dataclass
class OperatorRun:
    """The operator's outputs at every 60 Hz sample of one run."""

    t_s: np.ndarray  # (N,)
    uv_px: np.ndarray  # (N, 2)
    confidence: np.ndarray  # (N,)
    intent: np.ndarray  # (N, 8)
    idle: np.ndarray  # (N,)
    buttons: np.ndarray  # (N, 3)
    truth: np.ndarray  # (N, 5)
    column_names: tuple[str, ...]  # the objects, then the table
    labels: list  # the world's primitives (the corpus plan's label segments)


def run_operator_on_plan(
    plan: TrialPlan,
    seed: int = 0,
    operator_index: int = 0,
    run: int = 0,
    config=None,
    duration_s: float | None = None,
) -> OperatorRun:
    """Simulates an operator watching ``plan``'s hands do the activity (for ``duration_s``,
    default the trial and 1 s more); samples its outputs just after each of its updates."""
    from gaze_autonomy.human.operator import SimulatedOperator
    from gaze_autonomy.scene.scenario import load_scenario
    from gaze_autonomy.scene.station import build_station

    _, handles = build_station(load_scenario(plan.workspace.scenario_name))
    builder = DiagramBuilder()
    world = builder.AddNamedSystem(
        "world",
        PlannedHandsWorld(handles.plant, handles.gripper_grasp_frame, handles.object_names, plan),
    )
    op = builder.AddNamedSystem(
        "operator",
        SimulatedOperator.for_station(handles, plan.activity, seed, operator_index, run, config),
    )
    builder.Connect(world.GetOutputPort("body_poses"), op.GetInputPort("body_poses"))
    builder.Connect(world.GetOutputPort("grasp_state"), op.GetInputPort("grasp_state"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = op.GetMyContextFromRoot(simulator.get_mutable_context())
    duration_s = plan.t_end_s + 1.0 if duration_s is None else duration_s
    n = int(np.floor(duration_s * 60.0))
    ports = {
        k: op.GetOutputPort(k)
        for k in ("gaze_pixel", "gaze_confidence", "intent", "idle", "buttons", "gaze_truth")
    }
    rows: dict[str, list] = {k: [] for k in ports}
    t = []
    for k in range(n):
        simulator.AdvanceTo(k / 60.0 + OPERATOR_SAMPLE_LAG_S)
        t.append(k / 60.0)
        for name, port in ports.items():
            rows[name].append(port.Eval(ctx).copy())
    a = {k: np.array(v) for k, v in rows.items()}
    return OperatorRun(
        t_s=np.array(t),
        uv_px=a["gaze_pixel"],
        confidence=a["gaze_confidence"][:, 0],
        intent=a["intent"],
        idle=a["idle"][:, 0],
        buttons=a["buttons"],
        truth=a["gaze_truth"],
        column_names=(*handles.object_names, "table"),
        labels=plan.hands.labels(),
    )
