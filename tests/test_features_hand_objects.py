"""Hand objects from the annotation and from motion capture."""

import numpy as np

from gaze_autonomy.features.hand_objects import (
    EMPTY,
    hand_objects,
    hand_objects_from_labels,
    hand_objects_from_poses,
)
from gaze_autonomy.gaze.targets import targets_from_recording
from gaze_autonomy.recording.io import read_recording
from gaze_autonomy.recording.types import LabelSegment

OBJECTS = ("pitcher", "pitcher_lid", "mug", "spoon")
P, LID, MUG, SPOON = range(4)


def seg(t0, t1, hand, verb, target, held="", subverb=""):
    return LabelSegment(t0, t1, hand, verb, target, held, subverb)


def test_a_reach_leaves_its_target_in_the_hand_until_a_set_down_or_a_release():
    segments = [
        seg(1.0, 2.0, "right", "reach", "pitcher_lid"),
        seg(2.0, 3.0, "right", "manipulate", "pitcher", "pitcher_lid", "open"),
        seg(3.5, 4.5, "right", "set_down", "table", "pitcher_lid"),
        seg(5.0, 6.0, "right", "reach", "pitcher_lid"),
        seg(6.0, 7.0, "right", "manipulate", "pitcher", "pitcher_lid", "close"),
        seg(1.0, 2.0, "left", "reach", "mug"),
        # No release is annotated: the next reach starts with an empty hand.
        seg(8.0, 9.0, "left", "reach", "spoon"),
    ]
    t = np.array([0.5, 1.5, 2.5, 3.2, 4.0, 4.8, 5.5, 6.5, 7.5, 8.5, 9.5])
    codes = hand_objects_from_labels(segments, t, OBJECTS)
    np.testing.assert_array_equal(
        codes[:, 1],  # right hand
        [EMPTY, EMPTY, LID, LID, LID, EMPTY, EMPTY, LID, EMPTY, EMPTY, EMPTY],
    )
    np.testing.assert_array_equal(
        codes[:, 0],  # left hand: the mug from the end of its reach to the next reach
        [EMPTY, EMPTY, MUG, MUG, MUG, MUG, MUG, MUG, MUG, EMPTY, SPOON],
    )


def test_held_objects_outside_the_list_and_overlapping_segments():
    segments = [
        seg(0.0, 2.0, "right", "reach", "spoon"),
        seg(1.0, 3.0, "right", "move", "mug", "spoon"),  # takes over from its start
        seg(3.0, 4.0, "right", "move", "mug", "ladle"),  # not an activity object
    ]
    codes = hand_objects_from_labels(segments, np.array([0.5, 1.5, 2.5, 3.5, 4.5]), OBJECTS)
    np.testing.assert_array_equal(codes[:, 1], [EMPTY, SPOON, SPOON, EMPTY, EMPTY])


def test_motion_capture_agrees_with_the_annotation_where_objects_move(tiny_corpus):
    folder = sorted(tiny_corpus.iterdir())[0]
    rec = read_recording(folder)
    t = rec.gaze.t_s
    from_labels, source = hand_objects(rec, t, OBJECTS)
    assert source == "labels"
    targets = targets_from_recording(rec, folder)
    meshes = [targets.meshes[targets.names.index(name)] for name in OBJECTS]
    from_poses = hand_objects_from_poses(rec, t, OBJECTS, meshes)
    # Poses see an object in a hand only while it moves with it; the annotation also while
    # it is held still (the other hand steadying the pitcher), so compare where poses see one.
    seen = from_poses != EMPTY
    assert seen.mean() > 0.2
    assert np.mean(from_poses[seen] == from_labels[seen]) > 0.95
    rec.labels = None
    again, source = hand_objects(rec, t, OBJECTS, meshes)
    assert source == "poses"
    np.testing.assert_array_equal(again, from_poses)
