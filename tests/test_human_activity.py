"""Activity scripts: the shipped Table 1 activities load, and a bad file gives one clear error."""

from pathlib import Path

import pytest

from gaze_autonomy.activity_objects import activity_names, activity_objects
from gaze_autonomy.errors import ActivityError
from gaze_autonomy.human.activity import SUBVERBS, load_activity

# The paper's Table 1: the objects and the manipulate subverbs of each activity.
TABLE_1_OBJECTS = {
    "powdered_drink": ("pitcher", "pitcher_lid", "mug", "spoon"),
    "instant_coffee": ("coffee_can", "coffee_can_lid", "mug", "spoon"),
    "cleaning_sponge": ("spray_bottle", "spray_bottle_cap", "mug", "sponge"),
}
TABLE_1_SUBVERBS = {
    "powdered_drink": {"open", "close", "stir", "scoop", "drop", "pour"},
    "instant_coffee": {"open", "close", "stir", "scoop", "drop"},
    "cleaning_sponge": {"screw", "unscrew", "lift", "pour", "insert", "spray"},
}

GOOD = """\
name: tiny
scenario: powdered_drink
objects: [pitcher, pitcher_lid, mug, spoon]
actions:
  - name: fetch the spoon
    steps:
      - dominant: {verb: reach, target: spoon}
      - dominant: {verb: move, target: mug, held: spoon}
      - dominant: {verb: manipulate, subverb: stir, target: mug, held: spoon}
        other: {verb: reach, target: mug}
      - dominant: {verb: set_down, target: table, held: spoon}
        release: [other]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "activity.yaml"
    path.write_text(text)
    return path


def test_shipped_activities_are_table_1():
    assert activity_names() == sorted(TABLE_1_OBJECTS)
    for name in activity_names():
        activity = load_activity(name)
        assert tuple(activity.objects) == TABLE_1_OBJECTS[name]
        assert activity_objects(name).objects == TABLE_1_OBJECTS[name]
        subverbs = {p.subverb for role in ("dominant", "other") for p in activity.primitives(role)}
        assert subverbs - {""} == TABLE_1_SUBVERBS[name]
        verbs = {p.verb for p in activity.primitives("dominant")}
        assert verbs == {"reach", "move", "set_down", "manipulate"}
        # Bimanual: the other hand acts in every activity, at the same step as the dominant one.
        assert any(s.dominant and s.other for s in activity.steps())


def test_a_new_activity_is_a_new_file(tmp_path):
    activity = load_activity(write(tmp_path, GOOD))
    assert activity.name == "tiny"
    assert [p.verb for p in activity.primitives("dominant")] == [
        "reach",
        "move",
        "manipulate",
        "set_down",
    ]
    assert activity.primitives("other")[0].target == "mug"


@pytest.mark.parametrize(
    "old, new, expected",
    [
        (
            "verb: reach, target: spoon",
            "verb: grab, target: spoon",
            r"actions\[0\].steps\[0\].dominant.verb 'grab' is not a verb; allowed: manipulate, "
            r"move, reach, set_down",
        ),
        (
            "subverb: stir",
            "subverb: whisk",
            r"'whisk' is not a manipulate subverb; allowed: close, drop, insert, lift, open",
        ),
        (
            "target: mug, held: spoon}\n      - dominant: {verb: manipulate",
            "target: mug, held: mug}\n      - dominant: {verb: manipulate",
            r"steps\[1\].dominant.held is 'mug', but the hand holds 'spoon'",
        ),
        (
            "{verb: reach, target: spoon}",
            "{verb: reach, target: kettle}",
            r"target 'kettle' is not an activity object or the support surface; allowed: mug, "
            r"pitcher, pitcher_lid, spoon, table",
        ),
        (
            "{verb: reach, target: spoon}",
            "{verb: reach, target: spoon, frame: grasp_bowl}",
            r"frame 'grasp_bowl' is not a grasp frame of 'spoon'; allowed: grasp",
        ),
        ("        release: [other]\n", "", r"actions end with the other hand still holding 'mug'"),
        (
            "{verb: reach, target: spoon}",
            "{verb: reach, target: spoon, speed: 2}",
            r"line 7: actions\[0\].steps\[0\].dominant.speed is not a known key; "
            r"known: duration_s, frame, held, subverb, target, verb",
        ),
        (
            "objects: [pitcher, pitcher_lid, mug, spoon]",
            "objects: [pitcher, kettle]",
            r"objects\[1\] 'kettle' is not a known object",
        ),
    ],
)
def test_a_bad_activity_gives_one_clear_error(tmp_path, old, new, expected):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(ActivityError, match=expected) as info:
        load_activity(path)
    assert str(path) in str(info.value)


def test_unknown_activity_lists_the_shipped_ones():
    with pytest.raises(
        ActivityError, match="shipped: cleaning_sponge, instant_coffee, powdered_drink"
    ):
        load_activity("make_tea")


def test_subverbs_cover_table_1():
    assert set().union(*TABLE_1_SUBVERBS.values()) == set(SUBVERBS)
