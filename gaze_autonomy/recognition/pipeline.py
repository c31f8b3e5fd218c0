"""The whole online recognition pipeline as one diagram, driven by a recording.

RecordingPlayback → GazeRayReconstructor (t_k) → GazeObjectSensor (t_k + 1 ms) →
FeatureExtractor (+ 2 ms) → ActionPrimitiveRecogniser (+ 3 ms): the closed loop's sensing
half, stepped over a recording instead of a simulated person. The equality test (online ==
batch) and the benchmarks (``pipeline_step_us``) build it here.
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import Diagram, DiagramBuilder

from gaze_autonomy.activity_objects import ActivityObjects
from gaze_autonomy.features.hand_objects import hand_objects, keep_dominant_hand
from gaze_autonomy.features.playback import RecordingPlayback
from gaze_autonomy.features.systems import FeatureExtractor
from gaze_autonomy.gaze.gaze_table import GazeConfig
from gaze_autonomy.gaze.systems import GazeObjectSensor, GazeRayReconstructor
from gaze_autonomy.gaze.targets import targets_from_recording
from gaze_autonomy.recognition.systems import ActionPrimitiveRecogniser
from gaze_autonomy.recognition.training import TrainedRecogniser
from gaze_autonomy.recording.types import Recording


@dataclass
class RecognitionPipeline:
    """The built diagram and its systems."""

    diagram: Diagram
    playback: RecordingPlayback
    reconstructor: GazeRayReconstructor
    sensor: GazeObjectSensor
    extractor: FeatureExtractor
    recogniser: ActionPrimitiveRecogniser
    period_s: float


def _pose_plant(names) -> MultibodyPlant:
    """A plant of free bodies named like the objects: only its body-pose layout is used."""
    plant = MultibodyPlant(0.0)
    for name in names:
        plant.AddRigidBody(name, SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    return plant


def build_pipeline(
    recording: Recording,
    folder: Path | None,
    trained: TrainedRecogniser,
    activity: ActivityObjects,
    gaze_config: GazeConfig | None = None,
) -> RecognitionPipeline:
    """The diagram of the whole online pipeline over ``recording`` (module docstring)."""
    gaze_config = trained.feature_config.gaze_config(gaze_config)
    targets = targets_from_recording(recording, folder)
    period_s = 1.0 / float(recording.meta.gaze_rate_hz)
    meshes = [targets.meshes[targets.names.index(name)] for name in activity.objects]
    hands, _ = hand_objects(recording, np.asarray(recording.gaze.t_s), activity.objects, meshes)
    if trained.feature_config.hands == "dominant":
        hands = keep_dominant_hand(hands, recording.meta.dominant_hand)
    plant = _pose_plant(targets.names)
    builder = DiagramBuilder()
    playback = builder.AddSystem(
        RecordingPlayback(recording, plant, targets.names, hands, gaze_config.max_pose_gap_s))
    rec = builder.AddSystem(GazeRayReconstructor(
        recording.meta.camera, recording.meta.head_T_camera, gaze_config, period_s=period_s))
    sensor = builder.AddSystem(GazeObjectSensor(plant, targets, gaze_config, period_s=period_s))
    extractor = builder.AddSystem(FeatureExtractor(
        activity.objects, targets.column_names, trained.feature_config, period_s=period_s))
    recogniser = builder.AddSystem(ActionPrimitiveRecogniser(trained, period_s=period_s))
    for name in ("gaze_pixel", "gaze_confidence", "gaze_valid", "head_pose"):
        builder.Connect(playback.GetOutputPort(name), rec.GetInputPort(name))
    builder.Connect(playback.GetOutputPort("body_poses"), sensor.GetInputPort("body_poses"))
    builder.Connect(rec.GetOutputPort("gaze_ray"), sensor.GetInputPort("gaze_ray"))
    builder.Connect(rec.GetOutputPort("gaze_ray_valid"), sensor.GetInputPort("gaze_ray_valid"))
    for name in ("gaze_object_index", "goa", "goas", "gaze_valid"):
        builder.Connect(sensor.GetOutputPort(name), extractor.GetInputPort(name))
    builder.Connect(playback.GetOutputPort("hand_objects"), extractor.GetInputPort("hand_objects"))
    builder.Connect(extractor.GetOutputPort("window"), recogniser.GetInputPort("window"))
    builder.Connect(extractor.GetOutputPort("object_order"),
                    recogniser.GetInputPort("object_order"))
    diagram = builder.Build()
    diagram.set_name("recognition_pipeline")
    return RecognitionPipeline(diagram, playback, rec, sensor, extractor, recogniser, period_s)
