"""Gaze behaviour from the simulated truth: eye-hand timing, fixations, saccades, tracker."""

import numpy as np
import pytest

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.gaze.camera import camera_rays_to_world, pixels_to_rays
from gaze_autonomy.human.gaze_model import LOOKBACK_S, SACCADE_BASE_S, SACCADE_PER_DEG_S
from gaze_autonomy.human.generator import plan_trial
from gaze_autonomy.human.head import plan_head
from gaze_autonomy.human.subjects import make_subject
from gaze_autonomy.human.tracker import EYE_H_M
from gaze_autonomy.scene.catalogue import object_spec
from gaze_autonomy.transforms import quat_rotate


@pytest.fixture(scope="module")
def plans():
    return [plan_trial(name, s, 1, seed=0) for name in activity_names() for s in (1, 7)]


def angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def test_the_eyes_lead_the_hands(plans):
    leads, leaves = [], []
    for plan in plans:
        fix = plan.fixations
        for i, prim in enumerate(plan.hands.primitives):
            lab = prim.label
            owned = np.flatnonzero((fix.primitive == i) & (fix.kind == "task"))
            if lab.hand != plan.subject.dominant_hand or not len(owned):
                continue
            if lab.verb == "reach":
                leads.append(lab.t_start_s - fix.t_on_s[owned[0]])
            later = np.flatnonzero((fix.t_on_s > fix.t_on_s[owned[-1]]) & (fix.primitive != i))
            if len(later) and lab.t_end_s - lab.t_start_s > 1.5:
                leaves.append(lab.t_end_s - fix.t_on_s[later[0]])
    # Land, Mennie & Rusted 1999: 0.56 s ahead of the hand; leaving 0.61 s before the end.
    assert 0.35 <= np.mean(leads) <= 0.75, np.mean(leads)
    assert np.mean(np.array(leads) > 0) > 0.9
    assert 0.3 <= np.mean(leaves) <= 0.9, np.mean(leaves)


def test_fixations_land_on_task_regions_never_on_hands(plans):
    for plan in plans:
        fix = plan.fixations
        assert set(fix.body) <= set(plan.workspace.objects) | {"table"}
        for k in np.flatnonzero(fix.kind == "task"):
            if fix.body[k] == "table":
                continue
            spec = object_spec(fix.body[k])
            # The catalogue's regions, and a container's contents (stirred, poured into).
            places = [r.xyz_m for r in spec.regions.values()]
            places += [spec.frames["contents"].xyz_m] if "contents" in spec.frames else []
            assert np.min(np.linalg.norm(np.array(places) - fix.p_local[k], axis=1)) < 0.03
        # Frequent looks at the table.
        assert 0.1 <= np.mean(fix.body == "table") <= 0.5


def _involved(prim):
    return {prim.label.target, prim.label.held} - {"", "table"}


def _held_by(plan, hand, t_s):
    return {n for n, tr in plan.hands.objects.items() if tr.parent_at(t_s).parent == hand}


def test_monitoring_looks_go_where_they_say(plans):
    # Land et al. 1999: locating objects used later, checking; Mennie et al. 2007.
    counts = {"lookahead": 0, "lookback": 0, "other_hand": 0}
    slack_s = 0.2  # a fixation starts a saccade after the moment it was chosen
    for plan in plans:
        fix, prims = plan.fixations, plan.hands.primitives
        for k in np.flatnonzero(np.isin(fix.kind, list(counts)) & (fix.primitive >= 0)):
            prim, body, t = prims[fix.primitive[k]], fix.body[k], fix.t_on_s[k]
            counts[fix.kind[k]] += 1
            assert body not in _involved(prim)
            if fix.kind[k] == "lookahead":
                later = [p for p in prims if p.label.t_start_s > t - slack_s]
                assert any(body in _involved(p) for p in later) or (
                    body == "table" and any(p.label.verb == "set_down" for p in later)
                )
            elif fix.kind[k] == "lookback":
                assert any(
                    body in _involved(p) and t - LOOKBACK_S - slack_s < p.label.t_end_s <= t
                    for p in prims
                )
            else:
                other = "left" if prim.label.hand == "right" else "right"
                active = [
                    p
                    for p in prims
                    if p.label.hand == other and p.label.t_start_s - slack_s <= t < p.label.t_end_s
                ]
                held = _held_by(plan, other, t) | _held_by(plan, other, t - slack_s)
                assert body in held or any(body in _involved(p) for p in active)
    assert all(n > 0 for n in counts.values()), counts


def test_the_other_hands_target_is_glanced_at_once_the_dominant_hand_is_under_way(plans):
    # Riek et al. 2003: with both hands reaching, gaze goes to one target, then the other.
    glances = 0
    for plan in plans:
        fix, prims = plan.fixations, plan.hands.primitives
        dominant = [p.label for p in prims if p.label.hand == plan.subject.dominant_hand]
        for k in np.flatnonzero(fix.kind == "glance"):
            glances += 1
            assert prims[fix.primitive[k]].label.hand != plan.subject.dominant_hand
            assert any(lab.t_start_s <= fix.t_on_s[k] < lab.t_end_s for lab in dominant)
    assert glances > 0


def test_a_spoon_in_a_container_is_seen_above_the_rim(plans):
    # The bowl inside the pitcher or can is hidden: the eyes look at the handle above the
    # rim or into the container (its contents), never at the hidden bowl.
    seen = 0
    for plan in plans:
        for prim in plan.hands.primitives:
            if prim.label.subverb not in ("stir", "scoop"):
                continue
            seen += 1
            assert prim.looks[0].body == prim.label.target
            assert prim.looks[0].region == "contents"
            spoon = {lk.region for lk in prim.looks if lk.body == prim.label.held}
            assert spoon and not spoon & {"bowl", "bowl_back"}
            assert sum(lk.weight for lk in prim.looks) == pytest.approx(1.0)
    assert seen > 0


def test_fixation_durations_and_the_main_sequence(plans):
    durations = np.concatenate([(p.fixations.t_off_s - p.fixations.t_on_s)[:-1] for p in plans])
    assert 0.22 <= np.median(durations) <= 0.45
    assert durations.min() >= 0.059
    for plan in plans:
        fix, amp = plan.fixations, plan.saccade_amplitude_deg
        saccade = fix.t_on_s[1:] - fix.t_off_s[:-1]
        main = SACCADE_BASE_S + SACCADE_PER_DEG_S * amp[1:]
        assert np.allclose(saccade, main, atol=1e-9)
        assert 4.0 <= np.median(amp[1:]) <= 20.0


def test_the_true_gaze_follows_the_plan(plans):
    plan = plans[0]
    t = plan.gaze_times()
    truth = plan.true_gaze(t)
    fix = plan.fixations
    from gaze_autonomy.human.gaze_model import fixation_points

    planned = fixation_points(plan.hands, fix, t, truth.fixation)
    off = angle_deg(truth.dir_W, planned - truth.eye_W)
    # In fixation: within fixational drift + microsaccades of the planned point.
    assert np.percentile(off[~truth.saccade], 99) < 1.5
    assert np.allclose(np.linalg.norm(truth.dir_W, axis=1), 1.0)
    # Microsaccades 1-2 per second of fixation.
    rate = plan.eye.microsaccades / np.sum(~truth.saccade) * 60.0
    assert 0.5 <= rate <= 2.5


def test_the_head_shares_large_gaze_shifts():
    # Known geometry: from straight ahead the gaze jumps 30 deg to the left. Beyond the
    # subject's threshold the head takes head_gain of the eyes' excess eccentricity
    # (Freedman & Sparks 1997); the next shift, to a point within the threshold of where the
    # head now points, is made by the eyes alone.
    subject = make_subject(0, 1)
    expected = subject.head_gain * (30.0 - subject.head_threshold_deg)
    yaw_deg = np.array([0.0, 30.0, expected + 0.5 * subject.head_threshold_deg])
    d = np.stack([np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg)), np.zeros(3)], 1)
    X_WH0 = (np.array([0.0, 0.0, 1.2]), np.array([1.0, 0.0, 0.0, 0.0]))
    eye_W = X_WH0[0] + EYE_H_M
    head = plan_head(
        X_WH0,
        EYE_H_M,
        eye_W + 0.7 * d,
        np.array([0.0, 1.0, 2.0]),
        subject,
        np.random.default_rng(0),
    )

    def yaw_at(t):
        fwd = quat_rotate(head.pose(np.array([t]))[1], np.array([[1.0, 0.0, 0.0]]))[0]
        return np.degrees(np.arctan2(fwd[1], fwd[0]))

    sway = 2.0 * subject.sway_deg
    assert abs(yaw_at(1.95) - yaw_at(0.95) - expected) < sway
    assert abs(yaw_at(2.95) - yaw_at(1.95)) < sway
    # The turn starts with the saccade and takes longer than it (0.25 s + 5 ms/deg).
    assert abs(yaw_at(1.1) - yaw_at(0.95)) < 0.5 * expected


def test_a_head_plan_given_its_neck_pivot_poses_the_head_bit_for_bit_the_same():
    import dataclasses

    from gaze_autonomy.human.head import neck_pivot_W

    subject = make_subject(0, 1)
    X_WH0 = (np.array([0.0, 0.0, 1.2]), np.array([1.0, 0.0, 0.0, 0.0]))
    head = plan_head(X_WH0, EYE_H_M, X_WH0[0] + [[0.7, 0.3, -0.4], [0.6, -0.2, -0.5]],
                     np.array([0.3, 1.2]), subject, np.random.default_rng(0))
    given = dataclasses.replace(head, pivot_W=neck_pivot_W(head.p_W0, head.rpy0_rad))
    for t in (np.array([0.0]), np.array([1.25]), np.linspace(0.0, 3.0, 40)):
        for a, b in zip(head.pose(t), given.pose(t), strict=True):
            assert np.array_equal(a, b)


def test_the_tracker_is_as_good_and_as_bad_as_a_real_one(plans):
    accuracy = []
    for plan in plans:
        t = plan.gaze_times()
        out = plan.sample(t)
        truth = plan.true_gaze(t)
        valid = np.isfinite(out.uv_px[:, 0])
        invalid = 1.0 - valid.mean()
        assert 0.005 <= invalid <= 0.06  # 97-99 % valid samples (MacInnes et al. 2018)
        assert np.all(out.confidence[~valid] == 0.0)
        blinks_per_min = len(plan.eye.blinks_s) / plan.t_end_s * 60.0
        assert 3.0 <= blinks_per_min <= 30.0
        # Accuracy: the ray rebuilt from the reported pixel misses the true point of regard
        # by about the tracker's accuracy (1-1.5 deg bias plus parallax and slippage).
        rays_C = pixels_to_rays(out.uv_px[valid], plan.camera)
        origin, d = camera_rays_to_world(
            rays_C, out.p_WH[valid], out.q_WH[valid], plan.head_T_camera
        )
        err = angle_deg(d, truth.por_W[valid] - origin)
        ok = plan.tracker.event[valid] == ""
        accuracy.append(np.median(err[ok]))
        assert 0.2 <= accuracy[-1] <= 3.5, accuracy[-1]
        # Precision: sample-to-sample RMS of the tracker noise ~0.1 deg.
        e = plan.tracker.error_deg
        clean = plan.tracker.event == ""
        step = np.linalg.norm(np.diff(e, axis=0), axis=1)[clean[1:] & clean[:-1]]
        precision = np.sqrt(np.mean(step**2))
        assert abs(precision - plan.subject.precision_deg) < 0.25 * plan.subject.precision_deg
    # The paper's tracker: ~1.4 deg; head-mounted trackers in use 0.8-3 deg (FACTS.md).
    assert 0.8 <= np.mean(accuracy) <= 2.5


def test_a_set_down_not_yet_planned_gives_no_table_look_ahead():
    """The operator plans later primitives only as far as the world tells it: a set-down with
    no spot chosen has no table looks, and locating 'the table' is then no look at all (it
    raised in the closed loop's idle condition)."""
    import numpy as np

    from gaze_autonomy.human.gaze_model import _lookahead_looks
    from gaze_autonomy.human.hands import PlannedPrimitive
    from gaze_autonomy.recording.types import LabelSegment

    now = PlannedPrimitive(LabelSegment(0.0, 1.0, "right", "move", "mug", "spoon"), "dominant", [])
    later = PlannedPrimitive(LabelSegment(5.0, 6.0, "right", "set_down", "table", "spoon"),
                             "dominant", [])
    rng = np.random.default_rng(0)
    assert _lookahead_looks([now, later], 0, 0.5, rng) is None
