"""The simulated operator as a Drake system: the person in the closed loop.

A thin wrapper over :mod:`gaze_autonomy.human.operator_model`: every 60 Hz sample it reads
what the person sees (the station's body poses and grasp state), steps the behaviour, and
holds the result in its abstract state, which the outputs only read. See the model's module
docstring for the behaviour and ``human/README.md`` for the figures.
"""

import dataclasses

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.errors import SceneError, allowed
from gaze_autonomy.human.activity import Activity, load_activity
from gaze_autonomy.human.head import draw_sway, nominal_head
from gaze_autonomy.human.operator_model import (
    OperatorConfig,
    OperatorSetup,
    OperatorState,
    draw_traits,
    initial_state,
    operator_step,
)
from gaze_autonomy.human.subjects import OPERATOR_RUN_STREAM, OPERATOR_STREAM, make_operator_subject
from gaze_autonomy.human.tracker import CAMERA, GAZE_RATE_HZ, HEAD_T_CAMERA
from gaze_autonomy.human.workspace import make_workspace
from gaze_autonomy.human.world_view import WorldView, infer_held

# Build the GazeRayReconstructor with this offset so that it samples just after the operator
# (simultaneous events would hand it the previous sample).
GAZE_READOUT_OFFSET_S = 0.5e-3
OPERATOR_PERIOD_S = 1.0 / GAZE_RATE_HZ


def operator_setup(
    activity: Activity,
    object_names,
    seed: int = 0,
    operator_index: int = 0,
    run: int = 0,
    config: OperatorConfig | None = None,
) -> OperatorSetup:
    """Everything fixed for one run of operator ``operator_index`` (seed family ``seed``).

    The person is :func:`subjects.make_operator_subject` (a seed family the corpus never
    uses); the reaction time, workspace and sway come from further streams of the same
    family; the run's per-step draws from ``(seed, OPERATOR_RUN_STREAM, operator, run, k)``.
    """
    config = config or OperatorConfig()
    config.validate()
    names = tuple(object_names)
    missing = [n for n in activity.objects if n not in names]
    if missing:
        raise SceneError(
            f"activity '{activity.name}' needs object '{missing[0]}', which the station does "
            f"not have; station objects: {allowed(names)}"
        )
    subject = make_operator_subject(seed, operator_index)

    def stream(k):
        return np.random.default_rng(
            np.random.SeedSequence((seed, OPERATOR_STREAM, operator_index, k))
        )

    workspace = make_workspace(activity, stream(1))
    return OperatorSetup(
        subject=subject,
        traits=draw_traits(stream(2)),
        activity=activity,
        primitives=tuple(activity.primitives("dominant")),
        workspace=workspace,
        names=names,
        seed_key=(seed, OPERATOR_RUN_STREAM, operator_index, run),
        config=config,
        head0=nominal_head(workspace.X_WH0, subject),
        sway=draw_sway(subject, stream(3)),
        camera=CAMERA,
        head_T_camera=HEAD_T_CAMERA,
    )


class SimulatedOperator(LeafSystem):
    """The person who wants the activity done and can only look (and press three buttons).

    Input ports:
        body_poses (abstract std::vector<RigidTransform>): the station's ``body_poses``.
        grasp_state (1, optional): the station's ``grasp.state`` (held object index in
            ``object_names`` order, -1 none); unconnected: the object moving rigidly with the
            gripper is taken as held.
        proposal (2, optional): [verb index, target column] the interface shows as about to
            be done (confirm mode); NaN or unconnected: nothing shown.

    Output ports (columns: ``object_names`` in order, then the table):
        gaze_pixel (2): scene-camera pixel u, v (distorted); NaN when the tracker has none.
        gaze_confidence (1): in [0, 1].
        gaze_valid (1): 1 when the tracker reports a gaze.
        head_pose (abstract RigidTransform): X_WH, the head (tracker) frame.
        buttons (3): confirm, veto, stop; 1 while pressed.
        intent (8): primitive index in the activity's dominant sequence (-1: no intent),
            verb index (recording.types.VERBS), target column, held column (-1), subverb index
            (activity.SUBVERBS, -1), onset_s, go_s, 1 if a recovery (mend the world first).
        idle (1): 1 during an idle period.
        activity_done (1): 1 once every primitive was seen done.
        gaze_truth (5): true point of regard (world, m), fixated column (-1: none, in a
            saccade, or off the table), 1 during a saccade.

    State: one abstract :class:`operator_model.OperatorState`, updated by a periodic
    unrestricted event every 1/60 s from t = 0. Build the GazeRayReconstructor with
    ``offset_s=GAZE_READOUT_OFFSET_S``.
    """

    def __init__(self, plant, gripper_grasp_frame, setup: OperatorSetup):
        super().__init__()
        self._setup = setup
        self._object_bodies = []
        for name in setup.names:
            if not plant.HasBodyNamed(name):
                raise SceneError(f"the plant has no body '{name}' for the operator to see")
            self._object_bodies.append(int(plant.GetBodyByName(name).index()))
        self._gripper_body = int(gripper_grasp_frame.body().index())
        self._X_BG = gripper_grasp_frame.GetFixedPoseInBodyFrame()
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self._grasp_state = self.DeclareVectorInputPort("grasp_state", 1)
        self._proposal = self.DeclareVectorInputPort("proposal", 2)
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial_state(setup)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(OPERATOR_PERIOD_S, 0.0, self.handle_update)
        outputs = (
            ("gaze_pixel", 2, lambda s: s.out.uv_px),
            ("gaze_confidence", 1, lambda s: [s.out.confidence]),
            ("gaze_valid", 1, lambda s: [float(s.out.valid)]),
            ("buttons", 3, lambda s: s.out.buttons),
            ("intent", 8, lambda s: s.out.intent),
            ("idle", 1, lambda s: [float(s.out.idle)]),
            ("activity_done", 1, lambda s: [float(s.out.done)]),
            ("gaze_truth", 5, lambda s: [*s.out.por_W, s.out.fixated_column, float(s.out.saccade)]),
        )
        for name, size, read in outputs:
            self.DeclareVectorOutputPort(
                name,
                size,
                lambda context, out, read=read: out.SetFromVector(read(self._read(context))),
                {self.abstract_state_ticket(self._state)},
            )
        self.DeclareAbstractOutputPort(
            "head_pose",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_head_pose,
            {self.abstract_state_ticket(self._state)},
        )

    @classmethod
    def for_station(
        cls,
        handles,
        activity: str | Activity,
        seed: int = 0,
        operator_index: int = 0,
        run: int = 0,
        config: OperatorConfig | None = None,
    ) -> "SimulatedOperator":
        """An operator for a built station (``scene.station.StationHandles``)."""
        act = load_activity(activity) if isinstance(activity, str) else activity
        setup = operator_setup(act, handles.object_names, seed, operator_index, run, config)
        return cls(handles.plant, handles.gripper_grasp_frame, setup)

    @property
    def setup(self) -> OperatorSetup:
        return self._setup

    def state(self, context) -> OperatorState:
        """The operator's state in ``context`` (for logs and tests; do not modify)."""
        return self._read(context)

    def _read(self, context) -> OperatorState:
        return context.get_abstract_state(self._state).get_value()

    def _calc_head_pose(self, context, out) -> None:
        s = self._read(context).out
        R = RotationMatrix(Quaternion(np.asarray(s.q_WH, dtype=float)))
        out.set_value(RigidTransform(R, np.asarray(s.p_WH, dtype=float)))

    def _view(self, context, previous: WorldView | None) -> WorldView:
        poses = self._body_poses.Eval(context)
        X = [poses[i] for i in self._object_bodies]
        R = [x.rotation() for x in X]
        X_WG = poses[self._gripper_body].multiply(self._X_BG)
        R_WG = X_WG.rotation()
        known = self._grasp_state.HasValue(context)
        view = WorldView(
            t_s=float(context.get_time()),
            names=self._setup.names,
            p_WO=np.array([x.translation() for x in X]),
            q_WO=np.array([r.ToQuaternion().wxyz() for r in R]),
            p_WG=np.asarray(X_WG.translation()),
            q_WG=np.asarray(R_WG.ToQuaternion().wxyz()),
            held=int(round(float(self._grasp_state.Eval(context)[0]))) if known else -1,
            R_WO=np.array([r.matrix() for r in R]),
            R_WG=R_WG.matrix(),
        )
        if known:
            return view
        return dataclasses.replace(view, held=infer_held(view, previous))

    def handle_update(self, context, state) -> None:
        """The 60 Hz event's handler: writes the next OperatorState into ``state`` (public so
        that the benchmark can time it on a diagram context; it never changes ``context``)."""
        current = self._read(context)
        view = self._view(context, current.previous_view)
        proposal = self._proposal.Eval(context) if self._proposal.HasValue(context) else None
        state.get_mutable_abstract_state(self._state).set_value(
            operator_step(self._setup, current, view, proposal)
        )
