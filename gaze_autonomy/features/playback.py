"""A recording played into the online gaze pipeline's input ports, sample by sample.

``RecordingPlayback`` outputs gaze sample k, the head and object poses interpolated at its
time and the hand objects (:func:`hand_objects.hand_objects`) on [k / rate, (k + 1) / rate),
so a diagram of GazeRayReconstructor → GazeObjectSensor → FeatureExtractor → recogniser
stepped at the gaze rate sees what the batch path computes from the same recording. It is how
``predict``'s online twin, the equality tests and the benchmarks drive the Drake systems.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.gaze.gaze_table import body_poses_at
from gaze_autonomy.recording.types import HEAD_BODY, Recording


class RecordingPlayback(LeafSystem):
    """Sample k of a recording on [k / rate, (k + 1) / rate).

    Output ports:
        gaze_pixel (2), gaze_confidence (1): the tracker's sample.
        gaze_valid (1): 1 where the head and every object have a pose at the sample (the
            batch path marks the others invalid).
        head_pose (abstract RigidTransform): X_WH.
        body_poses (abstract std::vector<RigidTransform>): ``plant``'s body poses, the named
            objects posed, the rest identity.
        hand_objects (2): left and right hand objects as positions in ``objects``, -1 empty.
    """

    def __init__(self, recording: Recording, plant, objects, hand_codes: np.ndarray,
                 max_pose_gap_s: float):
        super().__init__()
        g = recording.gaze
        self._rate = float(recording.meta.gaze_rate_hz)
        self._n = len(g.t_s)
        p, R, ok = body_poses_at(recording, HEAD_BODY, g.t_s, max_pose_gap_s)
        indices = [int(plant.GetBodyByName(name).index()) for name in objects]
        poses = [body_poses_at(recording, name, g.t_s, max_pose_gap_s) for name in objects]
        ok = ok & np.all([o[2] for o in poses], axis=0) if poses else ok
        # Every output of every sample built here: a step copies them (AbstractValue.SetFrom
        # of a C++ value; no list of RigidTransforms converted per step).
        self._uv = np.asarray(g.uv_px, dtype=float)
        self._conf = np.asarray(g.confidence, dtype=float).reshape(-1, 1)
        self._ok = ok.astype(float).reshape(-1, 1)
        self._head = [AbstractValue.Make(self._pose(p[k], R[k])) for k in range(self._n)]
        identity = [RigidTransform() for _ in range(plant.num_bodies())]
        self._bodies = []
        for k in range(self._n):
            frame = list(identity)
            for index, (p_O, R_O, _) in zip(indices, poses, strict=True):
                frame[index] = self._pose(p_O[k], R_O[k])
            value = plant.get_body_poses_output_port().Allocate()
            value.set_value(frame)
            self._bodies.append(value)
        self._hands = np.asarray(hand_codes, dtype=float)
        self.DeclareVectorOutputPort(
            "gaze_pixel", 2, lambda c, o: o.SetFromVector(self._uv[self._k(c)]))
        self.DeclareVectorOutputPort(
            "gaze_confidence", 1, lambda c, o: o.SetFromVector(self._conf[self._k(c)]))
        self.DeclareVectorOutputPort(
            "gaze_valid", 1, lambda c, o: o.SetFromVector(self._ok[self._k(c)]))
        self.DeclareAbstractOutputPort(
            "head_pose", lambda: AbstractValue.Make(RigidTransform()),
            lambda c, o: o.SetFrom(self._head[self._k(c)]))
        self.DeclareAbstractOutputPort(
            "body_poses", lambda: plant.get_body_poses_output_port().Allocate(),
            lambda c, o: o.SetFrom(self._bodies[self._k(c)]))
        self.DeclareVectorOutputPort(
            "hand_objects", 2, lambda c, o: o.SetFromVector(self._hands[self._k(c)]))

    def __len__(self) -> int:
        return self._n

    def _k(self, context) -> int:
        return min(int(math.floor(context.get_time() * self._rate + 1e-6)), self._n - 1)

    @staticmethod
    def _pose(p, R) -> RigidTransform:
        if not np.isfinite(p).all():
            return RigidTransform()
        return RigidTransform(RotationMatrix(R), p)
