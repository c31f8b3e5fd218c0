"""Fixation, saccade and blink detection on a gaze sample stream (velocity-threshold I-VT).

The detector is the Tobii I-VT fixation filter (Olsen 2012, "The Tobii I-VT Fixation Filter")
on top of the velocity-threshold identification of Salvucci & Goldberg (2000, "Identifying
fixations and saccades in eye-tracking protocols"), applied to unit gaze rays so that it works
for any tracker and any sample rate (60 Hz synthetic, 100 Hz Tobii, 200-250 Hz Pupil, 1 kHz
EyeLink). The steps, each with Olsen's default:

1. gap fill-in: invalid runs shorter than ``gap_fill_max_s`` between two valid samples are
   interpolated (brief dropouts must not split a fixation);
2. noise reduction: a moving median over ``median_window_s`` (Olsen's median filter, taken as
   the spherical medoid of the window's rays so that it does not depend on the frame);
3. velocity: the angle between the rays half a ``velocity_window_s`` before and after each
   sample, over the time between them (20 ms; at least one sample each side);
4. classification: valid samples below ``velocity_threshold_deg_s`` (30 deg/s, Olsen's I-VT
   fixation threshold; EyeLink's parser also uses 30 deg/s) are fixation samples, the others
   saccade samples;
5. merging: consecutive fixations less than ``merge_max_gap_s`` (75 ms) apart whose mean rays
   differ by less than ``merge_max_angle_deg`` (0.5 deg) become one, with no invalid sample
   between them;
6. short fixations (< ``min_fixation_s``, 60 ms) are discarded (their samples unclassified).

A saccade is a run of saccade samples left after merging; its amplitude is the angle between
the valid samples just before and just after the run (NaN when the run touches invalid data or
the stream's ends), its peak velocity the largest one-sample central-difference velocity
inside it. Blinks are raw
invalid runs of ``blink_min_s``-``blink_max_s`` (70-500 ms) between valid samples; shorter runs
are dropouts (filled in, see step 1; so ``gap_fill_max_s`` defaults to ``blink_min_s`` rather
than Olsen's 75 ms, making every invalid run either a filled dropout or a blink/loss), longer
runs tracking losses.

Frames: a head-mounted tracker's rays are in the scene-camera (head) frame, and so is the
detector, exactly as a lab runs a fixation filter on scene-camera pixels. The head moves, so a
"fixation" here is a period of stable eye-in-head direction: during a head turn the
vestibulo-ocular reflex rotates the eye in the head and a gaze that is fixed on a world object
can show as slow drift or even be split. This is the standard convention for head-mounted
data (Tobii Glasses, Pupil Cloud) and what the synthetic corpus is compared against.

Time: sample i covers [t_i, t_{i+1}); an event over samples [start, end) lasts
t_end - t_start with t_end the start time of sample ``end`` (EyeLink counts the same way). A
jump in time of more than ``max_sample_gap_factor`` nominal sample intervals (e.g. between
EyeLink trials) splits the stream into segments: no event, velocity or fill crosses one, and
the time between segments is not recording time.

Event tables are numpy structured arrays; angles in them are degrees because they feed
reports and literature comparisons (this module is such an edge); rays and maths inside are
radians.
"""

from dataclasses import dataclass

import numpy as np

from gaze_autonomy.errors import GazeError
from gaze_autonomy.gaze.camera import pixels_to_rays
from gaze_autonomy.recording.types import CameraIntrinsics

# Durations are compared with thresholds to within a microsecond, far below any sample
# interval, so that float timestamps (t = k / rate) land on the intended side.
_TIME_EPS_S = 1e-6
# Rows per chunk of the medoid smoother, bounding its (rows, k, k, 3) work array.
_MEDOID_CHUNK_ROWS = 4096

# Per-sample classes of ``EyeMovementEvents.sample_class``.
UNCLASSIFIED, FIXATION, SACCADE, INVALID = 0, 1, 2, 3

FIXATION_DTYPE = np.dtype(
    [
        ("start", np.int64),  # first sample index
        ("end", np.int64),  # one past the last sample index
        ("t_start_s", np.float64),
        ("t_end_s", np.float64),
        ("duration_s", np.float64),
        ("ray_C", np.float64, (3,)),  # mean unit ray of its fixation samples (tracker frame)
        ("dispersion_deg", np.float64),  # largest angle of a fixation sample from ray_C
    ]
)
SACCADE_DTYPE = np.dtype(
    [
        ("start", np.int64),
        ("end", np.int64),
        ("t_start_s", np.float64),
        ("t_end_s", np.float64),
        ("duration_s", np.float64),
        ("amplitude_deg", np.float64),  # NaN when not bounded by valid samples
        ("peak_velocity_deg_s", np.float64),
    ]
)
BLINK_DTYPE = np.dtype(
    [
        ("start", np.int64),
        ("end", np.int64),
        ("t_start_s", np.float64),
        ("t_end_s", np.float64),
        ("duration_s", np.float64),
    ]
)


@dataclass(frozen=True)
class IVTConfig:
    """Parameters of the I-VT detector; defaults are Olsen's (2012) Tobii I-VT fixation filter.

    ``SCREEN_IVT`` and ``HEAD_MOUNTED_IVT`` below are the two presets used for statistics.
    """

    velocity_threshold_deg_s: float = 30.0
    velocity_window_s: float = 0.020
    median_window_s: float = 0.020
    gap_fill_max_s: float = 0.070
    merge_max_gap_s: float = 0.075
    merge_max_angle_deg: float = 0.5
    min_fixation_s: float = 0.060
    blink_min_s: float = 0.070
    blink_max_s: float = 0.500
    max_sample_gap_factor: float = 2.5

    def __post_init__(self):
        for name, value in vars(self).items():
            if not np.isfinite(value) or value < 0:
                raise GazeError(f"IVTConfig.{name} = {value!r}: must be a finite number >= 0")
        if self.blink_max_s < self.blink_min_s:
            raise GazeError(
                f"IVTConfig.blink_max_s = {self.blink_max_s} is below blink_min_s = "
                f"{self.blink_min_s}"
            )


# Screen-based trackers (head still): Olsen's defaults.
SCREEN_IVT = IVTConfig()
# Head-mounted trackers in the scene-camera frame: head movement and the vestibulo-ocular
# reflex that counters it move the eye in the head at tens of deg/s during fixations on world
# objects, and video-based gaze estimates are noisier; so the threshold is raised to 100 deg/s,
# the value of Tobii Pro Lab's I-VT (Attention) preset for glasses (from its user manual; not
# verified first-hand). On the shared Pupil Neon recording it reproduces the vendor's own
# fixation detector (tests/test_real_data.py), where 30 deg/s shatters fixations.
HEAD_MOUNTED_IVT = IVTConfig(velocity_threshold_deg_s=100.0)


@dataclass
class EyeMovementEvents:
    """What the detector found in one stream: event tables and per-sample results."""

    fixations: np.ndarray  # FIXATION_DTYPE
    saccades: np.ndarray  # SACCADE_DTYPE
    blinks: np.ndarray  # BLINK_DTYPE, raw invalid runs of blink length
    n_dropouts: int  # raw invalid runs shorter than a blink (filled in)
    n_losses: int  # raw invalid runs longer than a blink, or touching a segment's end
    sample_class: np.ndarray  # (N,) int8: UNCLASSIFIED, FIXATION, SACCADE, INVALID
    velocity_deg_s: np.ndarray  # (N,) windowed angular velocity, NaN where undefined
    valid_fraction: float  # raw valid samples / all samples
    duration_s: float  # recorded time (sum over segments)
    rate_hz: float  # nominal sample rate (1 / median sample interval)


def angle_between_rad(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit (or any non-zero) vectors, (..., 3) -> (...), stable near 0 and pi."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.arctan2(cross, np.sum(a * b, axis=-1))


def rays_from_angles_deg(azimuth_deg: np.ndarray, elevation_deg: np.ndarray) -> np.ndarray:
    """Unit rays (OpenCV camera frame: x right, y down, z forward) from azimuth/elevation.

    Azimuth is positive to the right, elevation positive up (Pupil Cloud's convention; also
    used for screen degrees). NaN angles give NaN rays.
    """
    az = np.deg2rad(np.asarray(azimuth_deg, dtype=float))
    el = np.deg2rad(np.asarray(elevation_deg, dtype=float))
    return np.stack([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)], axis=-1)


def _runs(mask: np.ndarray, segment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the runs of True in ``mask`` that stay in one segment."""
    n = len(mask)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    same_as_prev = np.zeros(n, bool)
    same_as_prev[1:] = mask[:-1] & (segment[1:] == segment[:-1])
    same_as_next = np.zeros(n, bool)
    same_as_next[:-1] = mask[1:] & (segment[1:] == segment[:-1])
    starts = np.flatnonzero(mask & ~same_as_prev)
    ends = np.flatnonzero(mask & ~same_as_next) + 1
    return starts, ends


def _segments(t_s: np.ndarray, max_gap_factor: float) -> tuple[np.ndarray, float, np.ndarray]:
    """Segment id per sample, the nominal sample interval, and each sample's end time."""
    dt = np.diff(t_s)
    ok = np.isfinite(t_s)
    ok[1:] &= dt > 0
    if not ok.all():
        i = int(np.argmin(ok))
        previous = f" after {float(t_s[i - 1])!r}" if i else ""
        raise GazeError(
            f"gaze timestamps must be finite and strictly increasing; sample {i} is"
            f" {float(t_s[i])!r}{previous}"
        )
    dt_nominal = float(np.median(dt)) if len(dt) else 1.0
    gap = dt > max_gap_factor * dt_nominal
    segment = np.concatenate([[0], np.cumsum(gap)])
    t_next = np.empty_like(t_s)
    t_next[:-1] = np.where(gap, t_s[:-1] + dt_nominal, t_s[1:])
    t_next[-1:] = t_s[-1:] + dt_nominal
    return segment, dt_nominal, t_next


def _segment_bounds(segment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each sample, the first index of its segment and one past the last."""
    n = len(segment)
    first = np.flatnonzero(np.concatenate([[True], segment[1:] != segment[:-1]]))
    last_excl = np.concatenate([first[1:], [n]])
    return first[segment], last_excl[segment]


def _fill_gaps(ray, valid, segment, t_s, t_next, max_s):
    """Linearly interpolates rays over short invalid runs bounded by valid samples."""
    starts, ends = _runs(~valid, segment)
    seg_first, seg_end = _segment_bounds(segment)
    duration = t_next[ends - 1] - t_s[starts]
    bounded = (starts > seg_first[starts]) & (ends < seg_end[starts])
    fill = bounded & (duration < max_s - _TIME_EPS_S)
    if not fill.any():
        return ray, valid
    delta = np.zeros(len(ray) + 1, np.int64)
    np.add.at(delta, starts[fill], 1)
    np.add.at(delta, ends[fill], -1)
    to_fill = np.cumsum(delta[:-1]) > 0
    i = np.arange(len(ray))
    prev = np.maximum.accumulate(np.where(valid, i, -1))[to_fill]
    nxt = np.minimum.accumulate(np.where(valid, i, len(ray))[::-1])[::-1][to_fill]
    tau = ((t_s[to_fill] - t_s[prev]) / (t_s[nxt] - t_s[prev]))[:, None]
    r = (1.0 - tau) * ray[prev] + tau * ray[nxt]
    ray, valid = ray.copy(), valid.copy()
    ray[to_fill] = r / np.linalg.norm(r, axis=1, keepdims=True)
    valid[to_fill] = True
    return ray, valid


def _window_indices(n, half, seg_first, seg_end):
    """(N, 2*half+1) sample indices centred on each sample, clipped to its segment."""
    idx = np.arange(n)[:, None] + np.arange(-half, half + 1)[None, :]
    return np.clip(idx, seg_first[:, None], seg_end[:, None] - 1)


def _medoid_smooth(ray, valid, half, seg_first, seg_end):
    """Moving spherical medoid of valid rays: the window sample nearest (in summed angle) to
    all the others. Invalid rows stay NaN.

    It is the rotation-invariant form of a moving median: like the median it keeps a
    monotonic ramp (a saccade) sample for sample and removes outliers shorter than half a
    window, but unlike a component-wise median its result does not depend on the frame.
    """
    if half == 0 or not valid.any():
        return ray
    rows = np.flatnonzero(valid)
    idx = _window_indices(len(ray), half, seg_first, seg_end)
    out = ray.copy()
    for chunk in np.array_split(rows, max(1, -(-len(rows) // _MEDOID_CHUNK_ROWS))):
        w = ray[idx[chunk]]  # (R, k, 3), NaN rows where the neighbour is invalid
        chord = np.linalg.norm(w[:, :, None, :] - w[:, None, :, :], axis=-1)  # (R, k, k)
        total = np.nansum(2.0 * np.arcsin(np.minimum(chord / 2.0, 1.0)), axis=2)
        total[np.isnan(w[:, :, 0])] = np.inf
        out[chunk] = w[np.arange(len(chunk)), np.argmin(total, axis=1)]
    return out


def _velocity_rad_s(ray, valid, t_s, half, seg_first, seg_end):
    """Windowed angular speed over 2*half samples; one-sided where a window end is invalid.

    At a segment's ends the window is shifted inside (same span), so the first and last
    samples are no noisier than the others. NaN where both window ends are invalid.
    """
    n = len(ray)
    i = np.arange(n)
    b = np.minimum(np.maximum(i - half, seg_first) + 2 * half, seg_end - 1)
    a = np.maximum(b - 2 * half, seg_first)
    a = np.where(valid[a], a, i)
    b = np.where(valid[b], b, i)
    speed = np.full(n, np.nan)
    ok = valid & (a != b)
    speed[ok] = angle_between_rad(ray[a[ok]], ray[b[ok]]) / (t_s[b[ok]] - t_s[a[ok]])
    return speed


def _half_window(window_s: float, dt: float, minimum: int) -> int:
    return max(minimum, int(round(window_s / dt / 2.0)))


def detect_eye_movements(
    t_s: np.ndarray,
    ray_C: np.ndarray,
    valid: np.ndarray | None = None,
    config: IVTConfig = IVTConfig(),
) -> EyeMovementEvents:
    """Detects fixations, saccades and blinks in a stream of gaze rays (see the module doc).

    ``t_s`` (N,) strictly increasing seconds; ``ray_C`` (N, 3) gaze directions in the tracker's
    frame (normalised here; NaN rows are invalid); ``valid`` (N,) optional extra validity
    (e.g. confidence above a threshold, vendor blink flags).
    """
    t_s = np.asarray(t_s, dtype=float)
    ray = np.asarray(ray_C, dtype=float)
    if t_s.ndim != 1 or ray.shape != (len(t_s), 3):
        raise GazeError(f"t_s must be (N,) and ray_C (N, 3); got {t_s.shape} and {ray.shape}")
    n = len(t_s)
    norm = np.linalg.norm(ray, axis=1)
    raw_valid = np.isfinite(norm) & (norm > 0)
    if valid is not None:
        valid = np.asarray(valid, dtype=bool)
        if valid.shape != (n,):
            raise GazeError(f"valid must be (N,) = ({n},); got {valid.shape}")
        raw_valid &= valid
    ray = np.where(raw_valid[:, None], ray / np.where(raw_valid, norm, 1.0)[:, None], np.nan)
    if n == 0:
        empty = np.zeros(0, np.int8)
        return EyeMovementEvents(
            np.zeros(0, FIXATION_DTYPE),
            np.zeros(0, SACCADE_DTYPE),
            np.zeros(0, BLINK_DTYPE),
            0,
            0,
            empty,
            np.zeros(0),
            0.0,
            0.0,
            0.0,
        )

    segment, dt, t_next = _segments(t_s, config.max_sample_gap_factor)
    seg_first, seg_end = _segment_bounds(segment)
    blinks, n_dropouts, n_losses = _invalid_runs(
        raw_valid, segment, seg_first, seg_end, t_s, t_next, config
    )

    ray_f, valid_f = _fill_gaps(ray, raw_valid, segment, t_s, t_next, config.gap_fill_max_s)
    ray_f = _medoid_smooth(
        ray_f, valid_f, _half_window(config.median_window_s, dt, 0), seg_first, seg_end
    )
    speed = _velocity_rad_s(
        ray_f, valid_f, t_s, _half_window(config.velocity_window_s, dt, 1), seg_first, seg_end
    )
    threshold = np.deg2rad(config.velocity_threshold_deg_s)
    slow = valid_f & (speed < threshold)
    fast = valid_f & (speed >= threshold)

    sample_class = np.full(n, UNCLASSIFIED, np.int8)
    sample_class[fast] = SACCADE
    sample_class[~valid_f] = INVALID
    fixations = _fixations(ray_f, slow, valid_f, segment, t_s, t_next, sample_class, config)
    # Peak velocity from the shortest (one-sample) central difference of the medoid-smoothed
    # rays: the 20 ms detection window would flatten the peak of saccades shorter than ~50 ms.
    # At 60 Hz even this spans 33 ms, so peaks of saccades under ~15 deg read low.
    fine_speed = _velocity_rad_s(ray_f, valid_f, t_s, 1, seg_first, seg_end)
    saccades = _saccades(
        ray_f, valid_f, segment, seg_first, seg_end, t_s, t_next, fine_speed, sample_class
    )
    first_of_segment = np.flatnonzero(np.concatenate([[True], segment[1:] != segment[:-1]]))
    last_of_segment = np.concatenate([first_of_segment[1:], [n]]) - 1
    return EyeMovementEvents(
        fixations=fixations,
        saccades=saccades,
        blinks=blinks,
        n_dropouts=n_dropouts,
        n_losses=n_losses,
        sample_class=sample_class,
        velocity_deg_s=np.rad2deg(speed),
        valid_fraction=float(raw_valid.mean()),
        duration_s=float(np.sum(t_next[last_of_segment] - t_s[first_of_segment])),
        rate_hz=1.0 / dt,
    )


def detect_eye_movements_px(
    t_s: np.ndarray,
    uv_px: np.ndarray,
    cam: CameraIntrinsics,
    valid: np.ndarray | None = None,
    config: IVTConfig = IVTConfig(),
) -> EyeMovementEvents:
    """Detects eye movements from scene-camera pixels (N, 2) the way a lab does.

    Pixels become unit rays in the camera frame through the lens model
    (:func:`gaze_autonomy.gaze.camera.pixels_to_rays`), so angles are true visual angles even
    at the distorted edges of a wide-angle scene camera. NaN pixels (NaN rays) are invalid
    samples, and so are pixels the lens model cannot invert.
    """
    return detect_eye_movements(t_s, pixels_to_rays(uv_px, cam), valid, config)


def _invalid_runs(valid, segment, seg_first, seg_end, t_s, t_next, config):
    """Blink table, dropout count and loss count of the raw invalid runs."""
    starts, ends = _runs(~valid, segment)
    duration = t_next[ends - 1] - t_s[starts]
    bounded = (starts > seg_first[starts]) & (ends < seg_end[starts])
    long_enough = duration >= config.blink_min_s - _TIME_EPS_S
    is_blink = bounded & long_enough & (duration <= config.blink_max_s + _TIME_EPS_S)
    is_dropout = bounded & ~long_enough
    blinks = np.zeros(int(is_blink.sum()), BLINK_DTYPE)
    blinks["start"], blinks["end"] = starts[is_blink], ends[is_blink]
    blinks["t_start_s"] = t_s[starts[is_blink]]
    blinks["t_end_s"] = t_next[ends[is_blink] - 1]
    blinks["duration_s"] = duration[is_blink]
    n_losses = int(len(starts) - is_blink.sum() - is_dropout.sum())
    return blinks, int(is_dropout.sum()), n_losses


def _fixations(ray, slow, valid, segment, t_s, t_next, sample_class, config):
    """Fixation table from runs of slow samples: merge neighbours, drop short ones.

    Marks the samples of kept fixations (including merged-over samples) FIXATION in
    ``sample_class``. Merging compares each candidate with its predecessor as detected (not
    with the growing merged fixation), so chains of close candidates merge in one vectorised
    pass.
    """
    starts, ends = _runs(slow, segment)
    if len(starts) == 0:
        return np.zeros(0, FIXATION_DTYPE)
    ray_sum = np.concatenate([np.zeros((1, 3)), np.cumsum(np.where(slow[:, None], ray, 0), 0)])
    invalid_count = np.concatenate([[0], np.cumsum(~valid)])

    def mean_rays(s, e):
        m = ray_sum[e] - ray_sum[s]
        return m / np.linalg.norm(m, axis=1, keepdims=True)

    mean = mean_rays(starts, ends)
    gap_s = t_s[starts[1:]] - t_next[ends[:-1] - 1]
    merge_prev = np.concatenate(
        [
            [False],
            (
                (segment[starts[1:]] == segment[ends[:-1] - 1])
                & (gap_s <= config.merge_max_gap_s + _TIME_EPS_S)
                & (invalid_count[starts[1:]] - invalid_count[ends[:-1]] == 0)
                & (angle_between_rad(mean[1:], mean[:-1]) <= np.deg2rad(config.merge_max_angle_deg))
            ),
        ]
    )
    first = np.flatnonzero(~merge_prev)
    last = np.concatenate([first[1:], [len(starts)]]) - 1
    g_start, g_end = starts[first], ends[last]
    duration = t_next[g_end - 1] - t_s[g_start]
    keep = duration >= config.min_fixation_s - _TIME_EPS_S
    g_start, g_end, duration = g_start[keep], g_end[keep], duration[keep]

    table = np.zeros(len(g_start), FIXATION_DTYPE)
    table["start"], table["end"] = g_start, g_end
    table["t_start_s"], table["t_end_s"] = t_s[g_start], t_next[g_end - 1]
    table["duration_s"] = duration
    table["ray_C"] = mean_rays(g_start, g_end)
    inside = np.zeros(len(ray) + 1, np.int64)
    np.add.at(inside, g_start, 1)
    np.add.at(inside, g_end, -1)
    in_fixation = np.cumsum(inside[:-1]) > 0
    owner = np.searchsorted(g_start, np.arange(len(ray)), side="right") - 1
    spread = np.zeros(len(g_start))
    member = in_fixation & slow
    if member.any():
        ang = angle_between_rad(ray[member], table["ray_C"][owner[member]])
        np.maximum.at(spread, owner[member], ang)
    table["dispersion_deg"] = np.rad2deg(spread)
    sample_class[in_fixation] = FIXATION
    return table


def _saccades(ray, valid, segment, seg_first, seg_end, t_s, t_next, speed, sample_class):
    """Saccade table from the runs of SACCADE samples left after fixation merging."""
    starts, ends = _runs(sample_class == SACCADE, segment)
    table = np.zeros(len(starts), SACCADE_DTYPE)
    table["start"], table["end"] = starts, ends
    table["t_start_s"] = t_s[starts]
    table["t_end_s"] = t_next[ends - 1]
    table["duration_s"] = table["t_end_s"] - table["t_start_s"]
    before = starts - 1
    after = ends
    bounded = (starts > seg_first[starts]) & (ends < seg_end[starts])
    bounded[bounded] &= valid[before[bounded]] & valid[after[bounded]]
    amplitude = np.full(len(starts), np.nan)
    amplitude[bounded] = angle_between_rad(ray[before[bounded]], ray[after[bounded]])
    table["amplitude_deg"] = np.rad2deg(amplitude)
    # reduceat over interleaved (start, end) pairs: every even slot is one run's maximum.
    speed_padded = np.append(speed, 0.0)
    bounds = np.stack([starts, ends], axis=1).ravel()
    if len(bounds):
        table["peak_velocity_deg_s"] = np.rad2deg(np.maximum.reduceat(speed_padded, bounds)[::2])
    return table
