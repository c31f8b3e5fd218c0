"""Drake systems of the gaze pipeline: thin periodic wrappers over the batch path's functions.

``GazeRayReconstructor`` samples the tracker (pixel, confidence) and the head pose at the
gaze rate and holds the world gaze ray; ``GazeObjectSensor`` casts that ray against the
objects at the plant's current body poses and holds the gaze object, GOA and GOAS. Both keep
everything in discrete state, updated by a periodic event, and output that state.

Timing: the sensor samples ``offset_s`` (default 1 ms) after the reconstructor, so it sees
this sample's ray (Drake applies simultaneous discrete updates to the pre-update state, which
would otherwise hand the sensor the previous sample's ray) and the object poses of (almost)
the same instant. Sample k's gaze object, GOA and GOAS are output from t_k + offset_s on.
Stepped over a recording, the two systems give the numbers of
:func:`gaze_autonomy.gaze.gaze_table.compute_gaze_table`: a step computes its one sample with
the float cores that the batch functions' one-row paths call too
(``rays.world_gaze_ray_floats``, ``raycast.cast_one_ray_floats``,
``angles.one_ray_angles_floats``; with a gaze cone the cast goes through ``cast_gaze``).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.errors import GazeError, allowed
from gaze_autonomy.gaze import angles, raycast, rays, vec3
from gaze_autonomy.gaze.angles import goas_update
from gaze_autonomy.gaze.gaze_table import GazeConfig
from gaze_autonomy.gaze.raycast import NO_TARGET, cast_gaze
from gaze_autonomy.gaze.targets import GazeTargets
from gaze_autonomy.recording.types import CameraIntrinsics, PoseXyzQuat

DEFAULT_GAZE_PERIOD_S = 1.0 / 60.0
DEFAULT_SENSOR_OFFSET_S = 1e-3


class GazeRayReconstructor(LeafSystem):
    """World gaze ray from the eye tracker's scene-camera pixel and the head pose.

    Input ports:
        gaze_pixel (2): u, v in scene-camera pixels; NaN when the tracker has no gaze.
        gaze_confidence (1, optional): the tracker's confidence in [0, 1]; unconnected
            means 1 (a simulated tracker that reports validity through gaze_valid only).
        gaze_valid (1, optional): > 0.5 when the tracker calls the sample usable (e.g. not a
            blink); unconnected means usable.
        head_pose (abstract RigidTransform): X_WH, the head (tracker) frame in the world.

    Output ports:
        gaze_ray (6): origin p_WC (m, the scene camera) then unit direction d_W; NaN when
            invalid.
        gaze_ray_valid (1): 1 when the sample is valid (see :mod:`gaze_autonomy.gaze.rays`).

    State: discrete groups ``gaze_ray`` (6) and ``gaze_ray_valid`` (1), sampled every
    ``period_s`` from ``offset_s`` on; initially invalid.
    """

    def __init__(
        self,
        camera: CameraIntrinsics,
        head_T_camera: PoseXyzQuat,
        config: GazeConfig | None = None,
        period_s: float = DEFAULT_GAZE_PERIOD_S,
        offset_s: float = 0.0,
    ):
        super().__init__()
        config = config or GazeConfig()
        config.validate()
        self._camera = camera
        self._head_T_camera = head_T_camera
        self._min_confidence = config.min_confidence
        self._pixel = self.DeclareVectorInputPort("gaze_pixel", 2)
        self._confidence = self.DeclareVectorInputPort("gaze_confidence", 1)
        self._valid_in = self.DeclareVectorInputPort("gaze_valid", 1)
        self._head = self.DeclareAbstractInputPort(
            "head_pose", AbstractValue.Make(RigidTransform())
        )
        self._ray_state = self.DeclareDiscreteState(np.full(6, np.nan))
        self._valid_state = self.DeclareDiscreteState(np.zeros(1))
        self.DeclareStateOutputPort("gaze_ray", self._ray_state)
        self.DeclareStateOutputPort("gaze_ray_valid", self._valid_state)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)

    def _sample(self, context, discrete_state) -> None:
        X_WH = self._head.Eval(context).GetAsMatrix34().tolist()  # rows of [R_WH | p_WH]
        valid_in = (
            self._valid_in.Eval(context)[0] > 0.5 if self._valid_in.HasValue(context) else True
        )
        confidence = (
            float(self._confidence.Eval(context)[0])
            if self._confidence.HasValue(context) else 1.0
        )
        u, v = self._pixel.Eval(context).tolist()
        # world_gaze_rays of this one sample, on floats (the module attribute: the copies
        # bench swaps it).
        origin, direction, valid = rays.world_gaze_ray_floats(
            u, v, confidence, self._camera, self._head_T_camera, [row[3] for row in X_WH],
            [row[:3] for row in X_WH], self._min_confidence, valid_in)
        discrete_state.set_value(self._ray_state, [*origin, *direction])
        discrete_state.set_value(self._valid_state, [float(valid)])


class GazeObjectSensor(LeafSystem):
    """Gaze object, GOA and GOAS of the gaze ray among the plant's posed objects and the table.

    Input ports:
        gaze_ray (6): origin p_WC (m) then unit direction d_W (GazeRayReconstructor).
        gaze_ray_valid (1): > 0.5 when the ray is valid.
        body_poses (abstract std::vector<RigidTransform>): the plant's ``body_poses`` output.

    Output ports (columns: the targets' objects in order, then the support surface):
        gaze_object (n + 1): one-hot of the gaze object; all zero when none.
        gaze_object_index (1): its column, -1 when none.
        goa (n + 1): gaze object angles (rad); NaN when invalid.
        goas (n + 1): their causal rates (rad/s); NaN when invalid.
        hit_point (3): world point where the ray meets the gaze object (m); NaN when none.
        gaze_valid (1): 1 when this sample's ray was valid.

    State: a discrete group per output, plus the GOAS history in one group (W times,
    W × (n + 1) GOA, the run length), sampled every ``period_s`` from ``offset_s`` on. The
    support surface is the targets' static plane; object poses come from ``body_poses`` at the
    bodies named like the objects.
    """

    def __init__(
        self,
        plant,
        targets: GazeTargets,
        config: GazeConfig | None = None,
        period_s: float = DEFAULT_GAZE_PERIOD_S,
        offset_s: float = DEFAULT_SENSOR_OFFSET_S,
    ):
        super().__init__()
        config = config or GazeConfig()
        config.validate()
        self._targets = targets
        self._cone_rad = config.cone_rad
        self._goas_max_gap_s = config.goas_max_gap_s
        self._offset_s = offset_s
        self._body_indices = [self._body_index(plant, name) for name in targets.names]
        columns = len(targets.column_names)
        self._columns = columns
        window = config.goas_window

        self._ray = self.DeclareVectorInputPort("gaze_ray", 6)
        self._ray_valid = self.DeclareVectorInputPort("gaze_ray_valid", 1)
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", plant.get_body_poses_output_port().Allocate()
        )
        self._one_hot = self.DeclareDiscreteState(np.zeros(columns))
        self._index = self.DeclareDiscreteState(np.array([float(NO_TARGET)]))
        self._goa = self.DeclareDiscreteState(np.full(columns, np.nan))
        self._goas = self.DeclareDiscreteState(np.full(columns, np.nan))
        self._hit = self.DeclareDiscreteState(np.full(3, np.nan))
        self._valid = self.DeclareDiscreteState(np.zeros(1))
        self._window = window
        self._history = self.DeclareDiscreteState(np.zeros(window + window * columns + 1))
        for name, index in (
            ("gaze_object", self._one_hot),
            ("gaze_object_index", self._index),
            ("goa", self._goa),
            ("goas", self._goas),
            ("hit_point", self._hit),
            ("gaze_valid", self._valid),
        ):
            self.DeclareStateOutputPort(name, index)
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)

    @staticmethod
    def _body_index(plant, name: str) -> int:
        if not plant.HasBodyNamed(name):
            bodies = [plant.get_body(BodyIndex(i)).name() for i in range(plant.num_bodies())]
            raise GazeError(f"the plant has no body '{name}' to pose; bodies: {allowed(bodies)}")
        return int(plant.GetBodyByName(name).index())

    def _sample(self, context, discrete_state) -> None:
        columns = self._columns
        ray = self._ray.Eval(context).tolist()
        valid = self._ray_valid.Eval(context)[0] > 0.5 and vec3.all_finite(ray)
        one_hot = np.zeros(columns)
        index = NO_TARGET
        if valid:
            poses = self._body_poses.Eval(context)
            # [R_WO | p_WO] of each object: one binding call per body.
            X_WO = [poses[i].GetAsMatrix34().tolist() for i in self._body_indices]
            p_WO = [[row[3] for row in X] for X in X_WO]
            R_WO = [[row[:3] for row in X] for X in X_WO]
            origin, direction = ray[:3], ray[3:]
            if self._cone_rad > 0.0:
                hits = cast_gaze(self._targets, np.array([origin]), np.array([direction]),
                                 np.array([p_WO]), np.array([R_WO]), self._cone_rad)
                index, hit = int(hits.index[0]), hits.p_W_m[0]
            else:  # cast_gaze of this one ray, on floats (module attributes, as above)
                index, _, hit = raycast.cast_one_ray_floats(
                    self._targets, origin, direction, p_WO, R_WO)
            if index != NO_TARGET:
                one_hot[index] = 1.0
            goa = angles.one_ray_angles_floats(self._targets, origin, direction, p_WO, R_WO)
        else:
            hit = np.full(3, np.nan)
            goa = np.full(columns, np.nan)
        t_s = context.get_time() - self._offset_s
        history = context.get_discrete_state(self._history).get_value()
        W = self._window
        # goas_update reads the history without changing it, so the state needs no copy.
        history_t, history_goa, count, goas = goas_update(
            history[:W],
            history[W:-1].reshape(W, columns),
            int(history[-1]),
            t_s,
            goa,
            valid,
            self._goas_max_gap_s,
        )
        discrete_state.set_value(self._one_hot, one_hot)
        discrete_state.set_value(self._index, [float(index)])
        discrete_state.set_value(self._goa, goa)
        discrete_state.set_value(self._goas, goas)
        discrete_state.set_value(self._hit, hit)
        discrete_state.set_value(self._valid, [float(valid)])
        discrete_state.set_value(
            self._history, np.concatenate([history_t, history_goa.ravel(), [float(count)]]))
