"""The hands: what each labelled primitive does to the hand and the objects (one trial each)."""

import numpy as np
import pytest

from gaze_autonomy.activity_objects import activity_names
from gaze_autonomy.human.generator import plan_trial
from gaze_autonomy.human.manipulation import inv, mul
from gaze_autonomy.human.workspace import frame_pose
from gaze_autonomy.scene.catalogue import object_spec


@pytest.fixture(scope="module", params=activity_names())
def plan(request):
    return plan_trial(request.param, subject_index=2, trial=1, seed=0)


def at(plan, body, t):
    p, q = plan.hands.body_pose(body, np.array([t]))
    return p[0], q[0]


def test_a_reach_ends_with_the_hand_at_the_targets_grasp_frame(plan):
    reaches = [p for p in plan.hands.primitives if p.label.verb == "reach"]
    assert reaches
    for prim in reaches:
        lab = prim.label
        X_WO = at(plan, lab.target, lab.t_end_s)
        X_WG = mul(X_WO, frame_pose(object_spec(lab.target).frames[prim.grasp_frame]))
        p_hand, q_hand = at(plan, lab.hand, lab.t_end_s)
        assert np.linalg.norm(p_hand - X_WG[0]) < 1e-9
        assert abs(abs(np.dot(q_hand, X_WG[1])) - 1.0) < 1e-9
        # Before the reach the hand was elsewhere: it did travel.
        assert np.linalg.norm(at(plan, lab.hand, lab.t_start_s)[0] - X_WG[0]) > 0.02


def test_a_move_brings_the_held_object_toward_its_target(plan):
    moves = [p.label for p in plan.hands.primitives if p.label.verb == "move"]
    assert moves
    for lab in moves:
        gap = [
            np.linalg.norm(at(plan, lab.held, t)[0][:2] - at(plan, lab.target, t)[0][:2])
            for t in (lab.t_start_s, lab.t_end_s)
        ]
        assert gap[1] < gap[0] - 0.005, lab


def test_the_held_object_moves_with_its_hand(plan):
    for prim in plan.hands.primitives:
        lab = prim.label
        if lab.verb not in ("move", "manipulate"):
            continue
        t = np.linspace(lab.t_start_s, lab.t_end_s, 7)[1:-1]
        p_o, q_o = plan.hands.body_pose(lab.held, t)
        p_h, q_h = plan.hands.body_pose(lab.hand, t)
        # The object's pose in the hand stays constant while it is carried.
        rel = [mul(inv((p_h[i], q_h[i])), (p_o[i], q_o[i])) for i in range(len(t))]
        assert np.allclose([r[0] for r in rel], rel[0][0], atol=1e-9)


def test_a_set_down_leaves_the_object_on_a_free_spot_of_the_table(plan):
    ws = plan.workspace
    for lab in (p.label for p in plan.hands.primitives if p.label.verb == "set_down"):
        p, q = at(plan, lab.held, lab.t_end_s + 0.05)
        assert abs(p[2] - ws.table_z_m) < 1e-9
        assert ws.on_table(p[:2], ws.footprint_m[lab.held])
        # Upright, and clear of every other object resting on the table.
        assert np.allclose(np.abs(q[1:3]), 0.0, atol=1e-9)
        for other in ws.objects:
            if other == lab.held or plan.hands.objects[other].parent_at(lab.t_end_s).parent:
                continue
            d = np.linalg.norm(at(plan, other, lab.t_end_s)[0][:2] - p[:2])
            assert d >= ws.footprint_m[other] + ws.footprint_m[lab.held], (lab, other)
        # The hand let go: the object stays put until a primitive deals with it again.
        again = [
            q.label.t_start_s
            for q in plan.hands.primitives
            if q.label.t_start_s >= lab.t_end_s and lab.held in (q.label.target, q.label.held)
        ]
        later = np.linspace(lab.t_end_s, min(again, default=plan.t_end_s), 20)
        assert np.allclose(plan.hands.body_pose(lab.held, later)[0], p)


def test_objects_stay_above_the_table_and_hands_move_like_hands(plan):
    t = plan.pose_times()
    z_table = plan.workspace.table_z_m
    for name in plan.workspace.objects:
        assert plan.hands.body_pose(name, t)[0][:, 2].min() >= z_table - 1e-9
    for hand in ("left", "right"):
        p, _ = plan.hands.body_pose(hand, t)
        speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
        assert speed.max() < 2.0  # m/s: natural reaches peak near 1 m/s
        assert np.linalg.norm(p[0] - p[-1]) < 1e-9  # from rest back to rest


def test_primitives_last_about_as_long_as_the_papers():
    durations = [
        p.label.t_end_s - p.label.t_start_s
        for name in activity_names()
        for s in (0, 5)
        for p in plan_trial(name, s, 1, 0).hands.primitives
    ]
    # The paper: primitives last 1.2 s on average.
    assert 1.0 <= np.mean(durations) <= 1.9
    assert np.min(durations) > 0.3


def test_manipulations_look_like_their_subverb(plan):
    for prim in plan.hands.primitives:
        lab = prim.label
        if lab.verb != "manipulate":
            continue
        t = np.linspace(lab.t_start_s, lab.t_end_s, 200)
        p, q = plan.hands.body_pose(lab.held, t)
        tilt = np.degrees(2 * np.arcsin(np.clip(np.linalg.norm(q[:, 1:3], axis=1), 0, 1)))
        if lab.subverb == "pour":
            assert tilt.max() > 50  # the container tips over the target
            assert tilt[-1] < 5
        if lab.subverb == "stir":
            c = np.median(p[len(t) // 3 : 2 * len(t) // 3, :2], axis=0)
            r = np.linalg.norm(p[len(t) // 3 : 2 * len(t) // 3, :2] - c, axis=1)
            assert r.min() > 0.003  # it circles
        if lab.subverb in ("unscrew", "screw"):
            yaw = np.unwrap(2 * np.arctan2(q[:, 3], q[:, 0]))
            assert abs(yaw[-1] - yaw[0]) > np.radians(270)  # the cap turns
        if lab.subverb in ("open", "lift"):
            assert p[-1, 2] - p[0, 2] > 0.05
