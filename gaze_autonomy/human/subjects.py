"""The simulated subjects: ten people with individual, seeded motor, gaze and tracker traits.

Every number here has its source in ``human/README.md``. A subject's parameters come from
``numpy.random.SeedSequence((seed, SUBJECT_STREAM, index))`` alone, so subject 7 is the same
person whichever other subjects or trials are generated.
"""

from dataclasses import asdict, dataclass

import numpy as np

from gaze_autonomy.errors import ConfigError

# Distinguishes the subject-parameter stream from the per-trial streams (generator.py,
# TRIAL_STREAM = 2) and from the closed-loop operators' subjects and runs (3 and 4).
SUBJECT_STREAM = 1
OPERATOR_STREAM = 3
OPERATOR_RUN_STREAM = 4
# The paper's ten subjects: two pure right-handers, six mixed right-handers, two neutral
# (Edinburgh Handedness Inventory).
HANDEDNESS_MIX = ("pure_right",) * 2 + ("mixed_right",) * 6 + ("neutral",) * 2
# Per action, the chance that the roles swap hands (the non-dominant hand leads).
ROLE_SWAP_PROBABILITY = {"pure_right": 0.03, "mixed_right": 0.12, "neutral": 0.35}


@dataclass(frozen=True)
class SubjectParams:
    """One simulated person. Times in seconds, angles in degrees (config-like edge values)."""

    subject: str  # "s01" .. "s10"
    handedness: str  # pure_right | mixed_right | neutral
    dominant_hand: str  # left | right: the hand whose primitive labels a step
    role_swap_probability: float
    # Motor: multiplies every nominal primitive duration (>1 slower).
    duration_scale: float
    # Per-primitive log-normal spread of durations.
    duration_log_sd: float
    # Pause between steps (median, s).
    pause_median_s: float
    # Eye-hand coordination (Land et al. 1999): gaze arrives `lead` before a primitive starts
    # and leaves `leave` before it ends; per-primitive standard deviations beside them.
    gaze_lead_s: float
    gaze_lead_sd_s: float
    gaze_leave_s: float
    gaze_leave_sd_s: float
    # Fixations: log-normal durations (median, log sd), minimum duration.
    fixation_median_s: float
    fixation_log_sd: float
    # Per fixation after the first of a primitive's span: chance of a glance at the table, of
    # a look-ahead to the next object the task needs, of a look back at an object just left,
    # of a look at what the other hand holds or works on.
    table_look_probability: float
    lookahead_probability: float
    lookback_probability: float
    other_hand_look_probability: float
    # Chance that a non-dominant primitive that starts during a dominant one gets a glance.
    other_hand_glance_probability: float
    # Fixational eye movements: drift (deg / sqrt(s)), microsaccade rate (1/s), size (deg).
    drift_deg_per_sqrt_s: float
    microsaccade_rate_hz: float
    microsaccade_median_deg: float
    # Blinks: rate (1/min), log-normal duration median (s).
    blink_rate_per_min: float
    blink_median_s: float
    # Tracker: calibration bias (deg, camera x and y), precision noise (deg RMS), headset
    # slippage random walk (deg / sqrt(min)), dropout episodes (1/min), calibration depth (m).
    bias_deg: tuple[float, float]
    precision_deg: float
    slippage_deg_per_sqrt_min: float
    dropout_rate_per_min: float
    calibration_depth_m: float
    # Head: gaze shifts larger than `head_threshold_deg` are shared with the head, which takes
    # `head_gain` of the excess; postural sway amplitude (m, deg).
    head_threshold_deg: float
    head_gain: float
    sway_m: float
    sway_deg: float
    # Seated posture: offset of the head from the scenario's nominal head pose (m, world).
    head_offset_m: tuple[float, float, float]

    def to_json(self) -> dict:
        """The parameters as a JSON-friendly dict (the generator's ``truth/subject.json``)."""
        d = asdict(self)
        for key in ("bias_deg", "head_offset_m"):
            d[key] = list(d[key])
        return d


def subject_name(index: int) -> str:
    """The subject's id, ``s01`` for index 0."""
    return f"s{index + 1:02d}"


def make_subject(seed: int, index: int) -> SubjectParams:
    """Subject ``index`` (0-based, < 10) of the population drawn with ``seed``."""
    if not 0 <= index < len(HANDEDNESS_MIX):
        raise ConfigError(f"subject index {index} is outside 0..{len(HANDEDNESS_MIX) - 1}")
    rng = np.random.default_rng(np.random.SeedSequence((seed, SUBJECT_STREAM, index)))
    return _draw_subject(rng, subject_name(index), HANDEDNESS_MIX[index])


def make_operator_subject(seed: int, index: int) -> SubjectParams:
    """Closed-loop operator ``index`` (0-based) of the operator family drawn with ``seed``.

    Operators are people the corpus never saw: their parameters come from
    ``SeedSequence((seed, OPERATOR_STREAM, index))``, whose second entropy word no corpus
    stream uses (subjects: SUBJECT_STREAM; trials: generator.TRIAL_STREAM), so for every pair
    of seeds an operator and a corpus subject draw from different seed sequences. Same
    population model, same handedness mix (cycled), named ``op01``, ``op02``...
    """
    if index < 0:
        raise ConfigError(f"operator index {index} is negative; allowed: 0 or more")
    rng = np.random.default_rng(np.random.SeedSequence((seed, OPERATOR_STREAM, index)))
    return _draw_subject(rng, f"op{index + 1:02d}", HANDEDNESS_MIX[index % len(HANDEDNESS_MIX)])


def _draw_subject(rng: np.random.Generator, name: str, handedness: str) -> SubjectParams:
    """One person's parameters drawn from ``rng`` (the population model of the README)."""
    # Neutral subjects have no clear preference: the hand they label as dominant is a coin.
    dominant = "right" if handedness != "neutral" or rng.random() < 0.5 else "left"
    bias_dir = rng.uniform(0.0, 2.0 * np.pi)
    bias_mag = rng.uniform(1.0, 1.5)
    u = rng.uniform
    return SubjectParams(
        subject=name,
        handedness=handedness,
        dominant_hand=dominant,
        role_swap_probability=ROLE_SWAP_PROBABILITY[handedness],
        duration_scale=float(np.exp(rng.normal(0.0, 0.12))),
        duration_log_sd=u(0.12, 0.22),
        pause_median_s=u(0.08, 0.25),
        gaze_lead_s=float(np.clip(rng.normal(0.56, 0.10), 0.35, 0.80)),
        gaze_lead_sd_s=u(0.15, 0.25),
        gaze_leave_s=float(np.clip(rng.normal(0.61, 0.10), 0.40, 0.85)),
        gaze_leave_sd_s=u(0.15, 0.25),
        fixation_median_s=u(0.36, 0.50),
        fixation_log_sd=u(0.40, 0.55),
        table_look_probability=u(0.04, 0.09),
        lookahead_probability=(lookahead := u(0.06, 0.12)),
        other_hand_glance_probability=u(0.3, 0.6),
        drift_deg_per_sqrt_s=u(0.10, 0.25),
        microsaccade_rate_hz=u(1.0, 2.0),
        microsaccade_median_deg=u(0.25, 0.45),
        blink_rate_per_min=u(6.0, 14.0),
        blink_median_s=u(0.09, 0.13),
        bias_deg=(float(bias_mag * np.cos(bias_dir)), float(bias_mag * np.sin(bias_dir))),
        precision_deg=u(0.08, 0.13),
        slippage_deg_per_sqrt_min=u(0.2, 0.6),
        dropout_rate_per_min=u(0.5, 2.0),
        calibration_depth_m=u(0.6, 0.8),
        head_threshold_deg=u(8.0, 15.0),
        head_gain=u(0.3, 0.6),
        sway_m=u(0.003, 0.008),
        sway_deg=u(0.3, 0.8),
        head_offset_m=tuple(float(x) for x in rng.normal(0.0, 0.015, size=3)),
        # Drawn last, so that adding them left every earlier parameter as it was. People look
        # back less often than they look ahead (Pelz & Canosa 2001; Mennie et al. 2007).
        lookback_probability=lookahead * u(0.35, 0.6),
        other_hand_look_probability=u(0.08, 0.15),
    )


def make_subjects(seed: int = 0, n: int = len(HANDEDNESS_MIX)) -> list[SubjectParams]:
    """The first ``n`` subjects of the population drawn with ``seed``."""
    return [make_subject(seed, i) for i in range(n)]
