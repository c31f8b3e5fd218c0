"""The battery's faults: a faulty eye tracker between the operator and the gaze systems, and a
target object nudged under the arm.

:class:`TrackerFaults` sits between the operator's outputs and the ``GazeRayReconstructor``
and does to the tracker's samples what ``config/faults.yaml`` says (``FaultConfig``):

- ``dropout``: bursts of ``dropout_burst_s`` (0.5 s) with no gaze (NaN pixel, confidence 0,
  invalid), starting as a seeded Poisson process at ``dropout_rate_per_min`` (6/min);
- ``noise``: the precision raised to ``noise_precision_deg`` (1.5°): white angular noise of
  RMS sample-to-sample distance sqrt(1.5² − base²) added to every ray (each axis s.d. half of
  that, the simulated tracker's own convention), base being the operator's own 0.1°;
- ``offset``: a calibration error, every ray turned by ``offset_deg`` (2°) in one seeded
  direction of the image;
- ``latency``: the samples delivered ``latency_s`` (30 ms) late through a delay line (linear
  between the 60 Hz samples on each side; the nearer one across a loss); the head pose is not
  delayed, so the head's motion over those 30 ms shows as gaze error, as on a real headset.

Angles act on rays, not pixels: pixel → ray (``gaze.camera.pixels_to_rays``, the lens
inverted) → turned → pixel (``project_points``, the lens applied), so an angle is the same
angle anywhere in the image. With no tracker fault the outputs are the inputs, bit for bit.

:func:`nudge_object` is the fifth fault: it acts on the station's plant context between
simulator steps (the loop runner calls it when the reach on the object starts).
"""

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.framework import LeafSystem

from gaze_autonomy.autonomy.config import _load_typed
from gaze_autonomy.errors import ConfigError, SceneError, allowed
from gaze_autonomy.gaze.camera import pixels_to_rays, project_points
from gaze_autonomy.loop.dwell import seated_on
from gaze_autonomy.loop.records import FAULTS
from gaze_autonomy.recording.types import CameraIntrinsics
from gaze_autonomy.scene.catalogue import object_spec

DEFAULT_FAULT_CONFIG = Path(__file__).resolve().parent / "config" / "faults.yaml"
TRACKER_FAULTS = ("dropout", "noise", "offset", "latency")
DEFAULT_PERIOD_S = 1.0 / 60.0
# After the operator's update (t = k / 60) and before the reconstructor reads (0.5 ms).
DEFAULT_OFFSET_S = 0.25e-3
# Seed streams (second entropy word), one per random thing, so each is the same whatever
# other faults are on.
DROPOUT_STREAM, NOISE_STREAM, OFFSET_STREAM, NUDGE_STREAM = 101, 102, 103, 104
NOISE_BLOCK = 600  # samples drawn at once (10 s at 60 Hz)
# Columns of the delay line: time, u, v, confidence, valid.
_LINE = 5


@dataclass
class FaultConfig:
    """How strong each fault is (see config/faults.yaml)."""

    dropout_rate_per_min: float = 6.0
    dropout_burst_s: float = 0.5
    noise_precision_deg: float = 1.5
    base_precision_deg: float = 0.1
    offset_deg: float = 2.0
    latency_s: float = 0.030
    nudge_m: float = 0.03

    def validate(self, source: str = "<config>") -> None:
        def fail(key, expected):
            raise ConfigError(f"fault config '{source}': {key} is {getattr(self, key)}; "
                              f"expected {expected}")

        for key in ("dropout_rate_per_min", "base_precision_deg", "offset_deg", "latency_s",
                    "nudge_m"):
            if not getattr(self, key) >= 0:
                fail(key, ">= 0")
        if not self.dropout_burst_s > 0:
            fail("dropout_burst_s", "> 0")
        if not self.noise_precision_deg >= self.base_precision_deg:
            fail("noise_precision_deg", f">= base_precision_deg ({self.base_precision_deg})")

    @property
    def added_noise_sd_deg(self) -> float:
        """Each axis's s.d. of the added noise: half its RMS sample-to-sample distance."""
        return 0.5 * math.sqrt(self.noise_precision_deg ** 2 - self.base_precision_deg ** 2)


def load_fault_config(path: str | Path = DEFAULT_FAULT_CONFIG) -> FaultConfig:
    """Loads and checks a fault config (default: loop/config/faults.yaml)."""
    config = _load_typed(Path(path), FaultConfig, "fault config")
    config.validate(str(path))
    return config


def check_faults(faults: Sequence[str]) -> tuple[str, ...]:
    """The fault names as a tuple; ConfigError naming the allowed ones for an unknown name."""
    bad = [f for f in faults if f not in FAULTS]
    if bad:
        raise ConfigError(f"faults {bad}: each must be {allowed(FAULTS)}")
    return tuple(faults)


# --- the pure core ------------------------------------------------------------------------------
def dropout_starts(seed: int, rate_per_min: float, horizon_s: float) -> np.ndarray:
    """Start times (s) of the dropout bursts in [0, horizon_s): a Poisson process, seeded."""
    if rate_per_min <= 0:
        return np.zeros(0)
    rng = np.random.default_rng(np.random.SeedSequence((seed, DROPOUT_STREAM)))
    mean_gap_s = 60.0 / rate_per_min
    gaps = rng.exponential(mean_gap_s, int(horizon_s / mean_gap_s * 2 + 20))
    starts = np.cumsum(gaps)
    return starts[starts < horizon_s]


def in_dropout(t_s, starts: np.ndarray, burst_s: float):
    """Whether each time lies in a burst [start, start + burst_s)."""
    t = np.asarray(t_s, dtype=float)
    if not len(starts):
        return np.zeros(t.shape, bool) if t.ndim else False
    last = np.searchsorted(starts, t, side="right") - 1
    inside = (last >= 0) & (t - starts[np.maximum(last, 0)] < burst_s)
    return inside if inside.ndim else bool(inside)


@functools.lru_cache(maxsize=8)
def _noise_block(seed: int, block: int) -> np.ndarray:
    rng = np.random.default_rng(np.random.SeedSequence((seed, NOISE_STREAM, block)))
    out = rng.standard_normal((NOISE_BLOCK, 2))
    out.flags.writeable = False
    return out


def noise_deg(seed: int, k, sd_deg: float) -> np.ndarray:
    """The added noise (deg, image u and v directions) of samples ``k`` (N,): (N, 2); the same
    numbers for a sample whatever else is drawn."""
    k = np.atleast_1d(np.asarray(k, dtype=np.int64))
    rows = [_noise_block(seed, int(b))[int(i)] for b, i in zip(k // NOISE_BLOCK, k % NOISE_BLOCK,
                                                               strict=True)]
    return sd_deg * np.array(rows).reshape(-1, 2)


def offset_direction_rad(seed: int) -> float:
    """The calibration offset's direction in the image (rad from +u toward +v), seeded."""
    rng = np.random.default_rng(np.random.SeedSequence((seed, OFFSET_STREAM)))
    return float(rng.uniform(0.0, 2.0 * np.pi))


def turn_pixels(uv_px: np.ndarray, angle_deg: np.ndarray, camera: CameraIntrinsics) -> np.ndarray:
    """Pixels (N, 2) whose rays are those of ``uv_px`` turned by the angles ``angle_deg`` (N, 2)
    (toward the image's +u and +v): by |angle| exactly, in that image direction.

    Pixel → ray through the lens model, the ray turned in the plane it spans with the image
    direction, → pixel with the lens applied. NaN pixels stay NaN.
    """
    uv_px = np.asarray(uv_px, dtype=float).reshape(-1, 2)
    a = np.deg2rad(np.asarray(angle_deg, dtype=float).reshape(-1, 2))
    d = pixels_to_rays(uv_px, camera)  # (N, 3), camera frame
    theta = np.hypot(a[:, 0], a[:, 1])
    w = np.zeros_like(d)
    w[:, 0], w[:, 1] = a[:, 0], a[:, 1]
    tangent = w - np.sum(w * d, axis=1, keepdims=True) * d
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.divide(tangent, norm, out=np.zeros_like(tangent), where=norm > 0)
    turned = np.cos(theta)[:, None] * d + np.sin(theta)[:, None] * tangent
    return project_points(turned, camera)


def delayed_sample(line: np.ndarray, t_s: float) -> np.ndarray:
    """(u, v, confidence, valid) at time ``t_s`` from a delay line (B, 5) of (t, u, v,
    confidence, valid) rows, oldest first: linear between the two samples around it when both
    are valid, else the nearer one's; no sample yet: NaN, 0, 0."""
    t = line[:, 0]
    known = np.isfinite(t)
    if not known.any() or t_s < t[known][0] - 1e-9:
        return np.array([np.nan, np.nan, 0.0, 0.0])
    rows = line[known]
    j = int(np.searchsorted(rows[:, 0], t_s + 1e-9, side="right")) - 1
    if j >= len(rows) - 1 or abs(rows[j, 0] - t_s) <= 1e-9:
        return rows[min(j, len(rows) - 1), 1:].copy()
    a, b = rows[j], rows[j + 1]
    if a[4] > 0.5 and b[4] > 0.5 and np.all(np.isfinite(a[1:3])) and np.all(np.isfinite(b[1:3])):
        f = (t_s - a[0]) / (b[0] - a[0])
        return np.concatenate([a[1:4] + f * (b[1:4] - a[1:4]), [1.0]])
    return (a if t_s - a[0] <= b[0] - t_s else b)[1:].copy()


class TrackerFaults(LeafSystem):
    """A faulty eye tracker: the operator's tracker samples with the chosen faults applied.

    Input ports (from the operator):
        gaze_pixel (2): scene-camera pixel (distorted), NaN when none.
        gaze_confidence (1): [0, 1].
        gaze_valid (1): 1 / 0.
        head_pose (abstract RigidTransform): X_WH.
    Output ports (to the GazeRayReconstructor's inputs of the same names):
        gaze_pixel (2), gaze_confidence (1), gaze_valid (1): the faulty samples.
        head_pose (abstract RigidTransform): the input, passed through (not delayed).

    State: discrete groups ``sample`` (u, v, confidence, valid: what is output) and the delay
    line (the last samples received), updated every ``period_s`` from ``offset_s`` on.
    ``faults``: any of TRACKER_FAULTS (others, i.e. ``nudge``, are not the tracker's and are
    ignored); ``seed`` draws the dropout bursts, the noise and the offset's direction.
    """

    def __init__(self, camera: CameraIntrinsics, faults: Sequence[str] = (), seed: int = 0,
                 config: FaultConfig | None = None, period_s: float = DEFAULT_PERIOD_S,
                 offset_s: float = DEFAULT_OFFSET_S, horizon_s: float = 7200.0):
        super().__init__()
        faults = check_faults(faults)
        self._config = config or load_fault_config()
        self._config.validate()
        self._camera = camera
        self._on = {f: f in faults for f in TRACKER_FAULTS}
        self._seed = int(seed)
        self._period_s, self._offset_s = float(period_s), float(offset_s)
        self._latency_s = self._config.latency_s if self._on["latency"] else 0.0
        self._starts = (dropout_starts(seed, self._config.dropout_rate_per_min, horizon_s)
                        if self._on["dropout"] else np.zeros(0))
        phi = offset_direction_rad(seed)
        self._offset_deg = (self._config.offset_deg * np.array([math.cos(phi), math.sin(phi)])
                            if self._on["offset"] else np.zeros(2))
        self._noise_sd_deg = self._config.added_noise_sd_deg if self._on["noise"] else 0.0
        rows = math.ceil(self._latency_s / self._period_s + 1e-9) + 2

        self._pixel = self.DeclareVectorInputPort("gaze_pixel", 2)
        self._confidence = self.DeclareVectorInputPort("gaze_confidence", 1)
        self._valid = self.DeclareVectorInputPort("gaze_valid", 1)
        self._head = self.DeclareAbstractInputPort("head_pose",
                                                   AbstractValue.Make(RigidTransform()))
        self._sample_state = self.DeclareDiscreteState(np.array([np.nan, np.nan, 0.0, 0.0]))
        line = np.full((rows, _LINE), np.nan)
        self._line_state = self.DeclareDiscreteState(line.ravel())
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._sample)
        self.DeclareVectorOutputPort("gaze_pixel", 2, self._calc_pixel,
                                     {self.discrete_state_ticket(self._sample_state)})
        self.DeclareVectorOutputPort("gaze_confidence", 1, self._calc_confidence,
                                     {self.discrete_state_ticket(self._sample_state)})
        self.DeclareVectorOutputPort("gaze_valid", 1, self._calc_valid,
                                     {self.discrete_state_ticket(self._sample_state)})
        self.DeclareAbstractOutputPort("head_pose", lambda: AbstractValue.Make(RigidTransform()),
                                       self._calc_head, {self._head.ticket()})

    def _sample(self, context, discrete_state) -> None:
        t = context.get_time()
        received = np.concatenate([[t], self._pixel.Eval(context),
                                   self._confidence.Eval(context), self._valid.Eval(context)])
        line = context.get_discrete_state(self._line_state).value().reshape(-1, _LINE)
        line = np.vstack([line[1:], received])
        sample = delayed_sample(line, t - self._latency_s) if self._latency_s else received[1:]
        if in_dropout(t, self._starts, self._config.dropout_burst_s):
            sample = np.array([np.nan, np.nan, 0.0, 0.0])
        angle = self._offset_deg
        if self._noise_sd_deg:
            k = round((t - self._offset_s) / self._period_s)
            angle = angle + noise_deg(self._seed, [k], self._noise_sd_deg)[0]
        if np.any(angle) and np.all(np.isfinite(sample[:2])):
            sample = sample.copy()
            sample[:2] = turn_pixels(sample[None, :2], angle[None, :], self._camera)[0]
        discrete_state.set_value(self._sample_state, sample)
        discrete_state.set_value(self._line_state, line.ravel())

    def _out(self, context) -> np.ndarray:
        return context.get_discrete_state(self._sample_state).value()

    def _calc_pixel(self, context, output) -> None:
        output.SetFromVector(self._out(context)[:2])

    def _calc_confidence(self, context, output) -> None:
        output.SetFromVector(self._out(context)[2:3])

    def _calc_valid(self, context, output) -> None:
        output.SetFromVector(self._out(context)[3:4])

    def _calc_head(self, context, output) -> None:
        output.set_value(self._head.Eval(context))


# --- the nudge ----------------------------------------------------------------------------------
def nudge_offset(seed: int, magnitude_m: float | None = None) -> np.ndarray:
    """The nudge (dx, dy) in metres: ``magnitude_m`` (default the config's 3 cm) in a seeded
    horizontal direction."""
    magnitude_m = load_fault_config().nudge_m if magnitude_m is None else magnitude_m
    rng = np.random.default_rng(np.random.SeedSequence((seed, NUDGE_STREAM)))
    phi = rng.uniform(0.0, 2.0 * np.pi)
    return magnitude_m * np.array([math.cos(phi), math.sin(phi)])


def nudge_object(handles, root_context, name: str, dxy_m) -> tuple[str, ...]:
    """Moves object ``name`` (and a lid or cap seated on it) horizontally by ``dxy_m`` in the
    station's plant context inside ``root_context``, at rest; returns the names moved.

    Call it between simulator steps. Refuses (SceneError) an object the gripper holds or a
    name the station does not have.
    """
    from gaze_autonomy.scene.grasping import attached_index_in_plant
    from gaze_autonomy.scene.station import sync_grasp_proxies

    names = tuple(handles.object_names)
    if name not in names:
        raise SceneError(f"nudge: '{name}' is not a station object; objects: {allowed(names)}")
    plant = handles.plant
    plant_context = plant.GetMyMutableContextFromRoot(root_context)
    held = attached_index_in_plant(plant_context, handles.grasp_proxy_joints)
    if held == names.index(name):
        raise SceneError(f"nudge: '{name}' is held by the gripper; nudge an object on the table")
    X_WO = {n: b.EvalPoseInWorld(plant_context).GetAsMatrix4()
            for n, b in zip(names, handles.object_bodies, strict=True)}
    moved = (name, *[n for n in names if n != name and seated_on(n, name, X_WO)])
    d = np.array([float(dxy_m[0]), float(dxy_m[1]), 0.0])
    for n in moved:
        body = handles.object_bodies[names.index(n)]
        X = X_WO[n].copy()
        X[:3, 3] += d
        plant.SetFreeBodyPose(plant_context, body, RigidTransform(X))
        plant.SetFreeBodySpatialVelocity(plant_context, body, SpatialVelocity.Zero())
    sync_grasp_proxies(handles, root_context)
    return moved


# --- the loop's plug-in -------------------------------------------------------------------------
def insert_tracker_faults(builder, parts, faults: Sequence[str], gaze_ports: dict) -> dict:
    """The loop's ``FAULT_BUILDER``: a TrackerFaults between the operator's four gaze ports
    and the reconstructor (when a tracker fault is asked for), and the nudge's monitor in
    ``parts.monitors`` (when ``nudge`` is). Returns the ports the reconstructor reads."""
    faults = check_faults(faults)
    if "nudge" in faults:
        parts.monitors.append(nudge_monitor(parts, nudge_offset(parts.seed)))
    if not any(f in TRACKER_FAULTS for f in faults):
        return gaze_ports
    system = builder.AddNamedSystem("tracker_faults", TrackerFaults(
        parts.operator.setup.camera, faults, seed=parts.seed))
    for name, port in gaze_ports.items():
        builder.Connect(port, system.GetInputPort(name))
    return {name: system.GetOutputPort(name) for name in gaze_ports}


def nudge_monitor(parts, dxy_m):
    """A monitor ``(root_context) -> [LoopEvent]`` for run_loop: once, when the executor starts
    executing the first reach whose target is not a lid on its seat, that target is nudged by
    ``dxy_m``. Its one flag (nudged yet) lives in the closure: the fault is outside the
    diagram, acting on its context between steps, as a person knocking the table would."""
    from gaze_autonomy.autonomy.modes import Mode
    from gaze_autonomy.loop.records import LoopEvent

    names = tuple(parts.handles.object_names)
    nudged = []

    def monitor(root_context):
        if nudged:
            return []
        executor = parts.executor
        context = executor.GetMyContextFromRoot(root_context)
        if int(executor.GetOutputPort("mode").Eval(context)[0]) != Mode.EXECUTING.value:
            return []
        verb, _, rest = executor.GetOutputPort("current_primitive").Eval(context).partition(" ")
        target = rest.split(" ")[0]
        if verb != "reach" or target not in names:
            return []
        plant_context = parts.handles.plant.GetMyContextFromRoot(root_context)
        X_WO = {n: b.EvalPoseInWorld(plant_context).GetAsMatrix4()
                for n, b in zip(names, parts.handles.object_bodies, strict=True)}
        host = object_spec(target).fits_on
        if host in X_WO and seated_on(target, host, X_WO):
            return []
        moved = nudge_object(parts.handles, root_context, target, dxy_m)
        nudged.append(target)
        return [LoopEvent(root_context.get_time(), "fault", target=target,
                          detail=f"nudge {'+'.join(moved)} by ({dxy_m[0]:+.3f}, "
                                 f"{dxy_m[1]:+.3f}) m")]

    return monitor
