"""The seated person's head: postural sway, and head turns that share large gaze shifts.

The head frame (the eye tracker's, as in the scenario: x forward, y left, z up) has its
origin between the eyes. Its orientation is roll-pitch-yaw (Drake's R = Rz·Ry·Rx) about the
scenario's nominal head pose; it rotates about the neck (a pivot behind and below the eyes),
so a turn also moves the eyes a little.

Head turns (Freedman & Sparks 1997; Stahl 1999): gaze shifts within a subject-specific
range are made by the eyes alone; beyond it the head takes a share of the excess
(``head_gain``, less in pitch than in yaw), starting with the saccade and lasting longer
(a minimum-jerk step of 0.25 s + 5 ms/deg). Overlapping turns add up. Sway: a few
millimetres and fractions of a degree at 0.1–0.4 Hz (quiet sitting) plus breathing.
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.human.motion import Pose, min_jerk
from gaze_autonomy.human.subjects import SubjectParams
from gaze_autonomy.transforms import quat_from_rpy, quat_rotate

# Neck pivot in the head frame (m): behind and below the eyes.
NECK_PIVOT_H_M = np.array([-0.09, 0.0, -0.10])
# Head turn duration: base (s) + per degree of head movement (s/deg); onset after the saccade's.
HEAD_TURN_BASE_S = 0.25
HEAD_TURN_PER_DEG_S = 0.005
HEAD_ONSET_DELAY_S = 0.02
# Vertical gaze shifts recruit the head less than horizontal ones.
PITCH_GAIN_RATIO = 0.6
SWAY_FREQUENCIES_HZ = (0.11, 0.23, 0.37)
BREATHING_HZ = (0.2, 0.33)


def gaze_angles(d_W: np.ndarray) -> np.ndarray:
    """(yaw, pitch-down) in radians of world directions (N, 3): heading and depression."""
    d = np.asarray(d_W, dtype=float)
    return np.stack(
        [np.arctan2(d[:, 1], d[:, 0]), np.arctan2(-d[:, 2], np.hypot(d[:, 0], d[:, 1]))], 1
    )


@dataclass
class HeadPlan:
    """A trial's head motion, evaluable at any times."""

    p_W0: np.ndarray  # (3,) nominal head position (with the subject's seated offset)
    rpy0_rad: np.ndarray  # (3,) nominal roll, pitch, yaw
    t_turn_s: np.ndarray  # (K,) turn onsets
    d_yaw_rad: np.ndarray  # (K,)
    d_pitch_rad: np.ndarray  # (K,)
    turn_s: np.ndarray  # (K,) durations
    sway_m: np.ndarray  # (3, F) translation amplitudes per frequency
    sway_rad: np.ndarray  # (3, F) roll/pitch/yaw amplitudes per frequency
    sway_hz: np.ndarray  # (F,)
    sway_phase: np.ndarray  # (6, F)
    # neck_pivot_W(p_W0, rpy0_rad), when the caller has it already (the operator: every sample).
    pivot_W: np.ndarray | None = None

    def pose(self, t_s: np.ndarray) -> Pose:
        """Head poses X_WH (N, 3), (N, 4) at times ``t_s`` (N,)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        s = min_jerk((t[:, None] - self.t_turn_s[None, :]) / self.turn_s[None, :])  # (N, K)
        yaw = s @ self.d_yaw_rad
        pitch = s @ self.d_pitch_rad
        w = 2.0 * np.pi * t[:, None] * self.sway_hz[None, :]  # (N, F)
        amps = np.concatenate([self.sway_m, self.sway_rad])  # (6, F)
        sway = np.einsum("nif,if->ni", np.sin(w[:, None, :] + self.sway_phase[None]), amps)
        rpy = self.rpy0_rad + sway[:, 3:] + np.stack([np.zeros_like(yaw), pitch, yaw], 1)
        q = quat_from_rpy(rpy)
        pivot_W = self.pivot_W if self.pivot_W is not None else neck_pivot_W(self.p_W0,
                                                                             self.rpy0_rad)
        p = pivot_W - quat_rotate(q, np.broadcast_to(NECK_PIVOT_H_M, (len(t), 3))) + sway[:, :3]
        return p, q


def neck_pivot_W(p_W0: np.ndarray, rpy0_rad: np.ndarray) -> np.ndarray:
    """The neck pivot (3,) in the world for the nominal head pose (p_W0, rpy0): the point the
    head turns about."""
    return p_W0 + quat_rotate(quat_from_rpy(rpy0_rad), NECK_PIVOT_H_M)


def plan_head(
    X_WH0: Pose,
    eye_H: np.ndarray,
    targets_W: np.ndarray,
    t_saccade_s: np.ndarray,
    subject: SubjectParams,
    rng: np.random.Generator,
) -> HeadPlan:
    """Head motion for gaze shifts to ``targets_W`` (K, 3) starting at ``t_saccade_s`` (K,).

    ``eye_H`` is the tracked eye in the head frame; the gaze angles are taken from the
    nominal eye position (the head's own motion changes them by a fraction of a degree).
    """
    p0, rpy0 = nominal_head(X_WH0, subject)
    eye_W = p0 + quat_rotate(np.asarray(X_WH0[1], dtype=float), eye_H)
    angles = gaze_angles(np.asarray(targets_W) - eye_W)  # (K, 2)
    nominal = np.array([rpy0[2], rpy0[1]])
    head = np.zeros(2)  # head (yaw, pitch) offset from nominal, as commanded so far
    deltas = np.zeros((len(angles), 2))
    for k, g in enumerate(angles - nominal):
        deltas[k] = head_turn_rad(g, head, subject)
        head = head + deltas[k]
    size_deg = np.rad2deg(np.linalg.norm(deltas, axis=1))
    return HeadPlan(
        p_W0=p0,
        rpy0_rad=rpy0,
        t_turn_s=np.asarray(t_saccade_s, dtype=float) + HEAD_ONSET_DELAY_S,
        d_yaw_rad=deltas[:, 0],
        d_pitch_rad=deltas[:, 1],
        turn_s=head_turn_duration_s(size_deg),
        **draw_sway(subject, rng),
    )


def head_turn_rad(gaze_rad: np.ndarray, head_rad: np.ndarray, subject: SubjectParams):
    """The head's share (yaw, pitch) of a gaze shift to ``gaze_rad`` (yaw, pitch-down about
    the nominal head pose) with the head already turned by ``head_rad``: zero within the
    subject's threshold, ``head_gain`` of the excess beyond it (pitch: PITCH_GAIN_RATIO less)."""
    threshold = np.deg2rad(subject.head_threshold_deg)
    gain = np.array([subject.head_gain, subject.head_gain * PITCH_GAIN_RATIO])
    g = np.array([np.angle(np.exp(1j * gaze_rad[0])), gaze_rad[1]])
    excess = g - head_rad
    size = float(np.linalg.norm(excess))
    if size > threshold:
        return gain * (size - threshold) * excess / size
    return np.zeros(2)


def head_turn_duration_s(size_deg):
    """Duration (s) of head turns of ``size_deg`` degrees (minimum-jerk, slower when larger)."""
    return HEAD_TURN_BASE_S + HEAD_TURN_PER_DEG_S * np.asarray(size_deg)


def draw_sway(subject: SubjectParams, rng: np.random.Generator) -> dict:
    """The subject's postural sway: HeadPlan's ``sway_*`` fields, drawn from ``rng``."""
    F = len(SWAY_FREQUENCIES_HZ) + len(BREATHING_HZ)
    hz = np.array([*SWAY_FREQUENCIES_HZ, *BREATHING_HZ]) * rng.uniform(0.85, 1.15, F)
    amp_m = np.abs(rng.normal(1.0, 0.3, (3, F))) * subject.sway_m / np.sqrt(F)
    amp_rad = np.abs(rng.normal(1.0, 0.3, (3, F))) * np.deg2rad(subject.sway_deg) / np.sqrt(F)
    return dict(
        sway_m=amp_m,
        sway_rad=amp_rad,
        sway_hz=hz,
        sway_phase=rng.uniform(0.0, 2.0 * np.pi, (6, F)),
    )


def nominal_head(X_WH0: Pose, subject: SubjectParams) -> tuple[np.ndarray, np.ndarray]:
    """The seated head's nominal position (with the subject's offset) and roll-pitch-yaw."""
    p0 = np.asarray(X_WH0[0], dtype=float) + np.asarray(subject.head_offset_m)
    return p0, _rpy_of(np.asarray(X_WH0[1], dtype=float))


def _rpy_of(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (Drake convention) of a unit quaternion."""
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])
