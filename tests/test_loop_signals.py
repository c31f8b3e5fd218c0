"""The closed loop's glue on fixed inputs: the recogniser → executor slot mapping, the intent
trigger, the recipe's subverb, the gripper's hand objects, the proposal (pure functions)."""

import numpy as np
import pytest

from gaze_autonomy.autonomy.executor import PrimitiveRecord
from gaze_autonomy.errors import ConfigError
from gaze_autonomy.features.config import FeatureConfig
from gaze_autonomy.human.activity import SUBVERBS, load_activity
from gaze_autonomy.loop import signals
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.viz.overlays import (
    add_caption_to_html,
    caption_timeline,
    fill_scale,
    ray_pose,
    target_probabilities,
)

STATION = ("pitcher", "pitcher_lid", "mug", "spoon")


def test_recogniser_classes_land_in_the_executor_slots_of_the_current_object_order():
    classes = FeatureConfig().class_names  # 'reach:object_1' ... 'manipulate:support_surface'
    slots = signals.class_slots(classes)
    pair = np.zeros(len(classes))
    pair[classes.index("move:object_2")] = 0.7
    pair[classes.index("set_down:support_surface")] = 0.2
    pair[classes.index("manipulate:object_1")] = 0.1
    order = ("spoon", "pitcher", "mug", "", "table")  # Object 1..4, then the support surface
    p, names = signals.recogniser_to_executor(pair, slots, order)
    p = p.reshape(len(VERBS), 4)
    assert names == ("spoon", "pitcher", "mug", "table")
    assert p[VERBS.index("move"), 1] == 0.7  # move pitcher
    assert p[VERBS.index("set_down"), 3] == 0.2  # set down on the table
    assert p[VERBS.index("manipulate"), 0] == 0.1  # manipulate spoon
    assert p.sum() == pytest.approx(1.0)


def test_an_absent_slot_has_no_name_and_nan_is_passed_on():
    slots = signals.class_slots(FeatureConfig().class_names)
    order = ("mug", "", "", "", "table")
    p, names = signals.recogniser_to_executor(np.full(16, np.nan), slots, order)
    assert names == ("mug", "", "", "table")
    assert np.isnan(p).all()


def test_object_classes_beyond_the_executor_slots_are_dropped_and_bad_classes_refused():
    slots = signals.class_slots(("reach:object_1", "reach:object_4", "move:support_surface"))
    assert slots.tolist() == [[0, 0], [0, -1], [1, 3]]
    with pytest.raises(ConfigError, match="verb must be"):
        signals.class_slots(("fly:object_1",))
    with pytest.raises(ConfigError, match="target must be"):
        signals.class_slots(("reach:kettle",))


def test_the_intent_trigger_is_one_hot_from_the_go_time_on():
    # primitive 3, manipulate the pitcher (column 0) holding the spoon (column 3), stir.
    intent = [3, VERBS.index("manipulate"), 0, 3, SUBVERBS.index("stir"), 10.0, 10.6, 0]
    before = signals.intent_to_executor(intent, 10.5, STATION, SUBVERBS)
    assert not before[0].any() and before[1] == ("",) * 4 and before[2] == ""
    p, names, subverb = signals.intent_to_executor(intent, 10.6, STATION, SUBVERBS)
    assert p.reshape(4, 4)[VERBS.index("manipulate"), 0] == 1.0 and p.sum() == 1.0
    assert names == ("pitcher", "", "", "") and subverb == "stir"
    table = [5, VERBS.index("set_down"), len(STATION), 3, -1, 0.0, 0.5, 0]
    assert signals.intent_to_executor(table, 1.0, STATION, SUBVERBS)[1][0] == "table"
    none = [-1, -1, -1, -1, -1, np.nan, np.nan, 0]
    assert not signals.intent_to_executor(none, 99.0, STATION, SUBVERBS)[0].any()


def _done(verb, target, held, subverb=""):
    return PrimitiveRecord(verb, target, subverb, held, "done", True, "")


def test_the_recipe_gives_the_next_manipulation_of_the_held_object_on_its_target():
    script = signals.script_manipulations(load_activity("powdered_drink").primitives("dominant"))
    assert script[:3] == (("pitcher_lid", "pitcher", "open"), ("spoon", "pitcher", "stir"),
                          ("spoon", "pitcher", "scoop"))
    records = [_done("reach", "spoon", "")]
    assert signals.script_subverbs(script, records, "spoon", "pitcher")[0] == "stir"
    records.append(_done("manipulate", "pitcher", "spoon", "stir"))
    assert signals.script_subverbs(script, records, "spoon", "pitcher")[0] == "scoop"
    assert signals.script_subverbs(script, records, "spoon", "mug")[0] == "drop"
    records += [_done("manipulate", "pitcher", "spoon", "scoop")] * 2
    assert signals.script_subverbs(script, records, "spoon", "pitcher") == ()  # recipe is past it
    assert signals.script_subverbs(script, records, "", "pitcher") == ()


def test_the_recipe_does_not_run_ahead_of_what_was_done():
    """Instant coffee: the mug gets drop, drop, stir. A stir fired again while the recipe
    waited for the first drop had moved it on to the second drop and then to stir; it no
    longer counts."""
    script = signals.script_manipulations(load_activity("instant_coffee").primitives("dominant"))
    assert [s for h, t, s in script if (h, t) == ("spoon", "mug")] == ["drop", "drop", "stir"]
    records = [_done("manipulate", "mug", "spoon", "stir")] * 3
    assert signals.script_subverbs(script, records, "spoon", "mug")[0] == "drop"
    records.append(_done("manipulate", "mug", "spoon", "drop"))
    assert signals.script_subverbs(script, records, "spoon", "mug")[0] == "drop"
    records.append(_done("manipulate", "mug", "spoon", "drop"))
    assert signals.script_subverbs(script, records, "spoon", "mug")[0] == "stir"
    assert signals.script_subverbs(script, records[:3], "spoon", "mug") == ("drop", "drop",
                                                                           "stir")
    assert signals.script_subverbs(script, records, "", "mug") == ()


def test_the_proposal_from_the_executors_current_primitive():
    assert signals.proposal_from_primitive("manipulate pitcher (stir)", STATION).tolist() == [
        VERBS.index("manipulate"), 0]
    assert signals.proposal_from_primitive("set_down table", STATION).tolist() == [2, 4]
    assert np.isnan(signals.proposal_from_primitive("", STATION)).all()
    assert np.isnan(signals.proposal_from_primitive("reach kettle", STATION)).all()


def test_the_gripper_object_fills_the_dominant_hand_and_the_other_stays_empty():
    objects = ("pitcher", "pitcher_lid", "mug", "spoon")  # the activity's order
    station = ("mug", "pitcher", "pitcher_lid", "spoon")
    assert signals.hand_objects_from_grasp(3, station, objects, "right").tolist() == [-1, 3]
    assert signals.hand_objects_from_grasp(0, station, objects, "left").tolist() == [2, -1]
    assert signals.hand_objects_from_grasp(-1, station, objects, "right").tolist() == [-1, -1]


def test_overlay_colours_ray_and_caption():
    names = ("spoon", "pitcher", "", "table")
    p = np.zeros((4, 4))
    p[0, 1], p[3, 1], p[1, 0] = 0.5, 0.3, 0.2
    assert target_probabilities(p.ravel(), names, ("pitcher", "mug", "spoon")).tolist() == [
        0.8, 0.0, 0.2]
    assert fill_scale(np.nan) == fill_scale(0.0) == [0.02, 0.02, 1.0]
    assert fill_scale(0.5) == [0.5, 0.5, 1.0] and fill_scale(2.0) == [1.0, 1.0, 1.0]
    X, length = ray_pose([0, 0, 1], [0, 0, -2], [0, 0, 0.25])
    assert length == pytest.approx(0.75) and X.translation() == pytest.approx([0, 0, 0.625])
    assert ray_pose([0, 0, 1], [np.nan] * 3, [0, 0, 0]) is None
    timeline = caption_timeline([(0.0, "idle"), (2.0, "executing: reach mug")],
                                [(1.0, "reach mug")])
    assert [t for t, _ in timeline] == [0.0, 1.0, 2.0]
    assert timeline[-1][1] == "robot: executing: reach mug\nperson wants: reach mug"
    page = add_caption_to_html("<html><body></body></html>", [(0.0, "a </script> b")])
    assert page.index("loop-caption") < page.index("</body>")
    assert "a </script> b" not in page


def test_the_table_gaze_point_is_a_fixation_on_the_table_not_a_saccade_across_it():
    """A single sample on the table (a saccade from one object to another) does not move the
    set-down spot; six in a row do, and the spot is their mean; it is held hold_s."""
    from pydrake.systems.analysis import Simulator

    from gaze_autonomy.loop.systems import TableGazePoint

    table = 3
    system = TableGazePoint(table, hold_s=1.0)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    index, hit = system.get_input_port(0), system.get_input_port(1)

    def look(column, point, seconds):
        index.FixValue(context, [float(column)])
        hit.FixValue(context, np.asarray(point, dtype=float))
        simulator.AdvanceTo(context.get_time() + seconds)
        return system.get_output_port(0).Eval(context)

    assert np.isnan(look(0, [0.4, 0.0, 0.75], 0.2)).all()  # on an object
    assert np.isnan(look(table, [1.1, 0.0, 0.75], 1.5 / 60)).all()  # one sample: a saccade
    assert np.isnan(look(0, [0.4, 0.0, 0.75], 0.1)).all()
    spot = look(table, [0.5, 0.1, 0.75], 0.2)  # a fixation
    np.testing.assert_allclose(spot, [0.5, 0.1, 0.75])
    np.testing.assert_allclose(look(1, [0.3, 0.2, 0.8], 0.5), spot)  # held while on the object
    assert np.isnan(look(1, [0.3, 0.2, 0.8], 1.0)).all()  # ... for hold_s
    assert np.isnan(look(table, [np.nan] * 3, 0.2)).all()  # no hit point: nothing


def test_the_recipe_subverb_system_gives_the_remaining_ones_or_none():
    from pydrake.common.value import AbstractValue

    from gaze_autonomy.autonomy.primitives import NO_SUBVERB_LEFT
    from gaze_autonomy.loop.systems import RecipeSubverb

    script = signals.script_manipulations(load_activity("powdered_drink").primitives("dominant"))
    system = RecipeSubverb(script, STATION)
    context = system.CreateDefaultContext()

    def subverb(held, records):
        system.GetInputPort("grasp_state").FixValue(
            context, [STATION.index(held) if held else -1])
        system.GetInputPort("records").FixValue(context, AbstractValue.Make(tuple(records)))
        return system.GetOutputPort("subverb").Eval(context)

    from gaze_autonomy.autonomy.primitives import subverb_hint_for

    hint = subverb("spoon", [])
    assert hint == "pitcher=stir,scoop,scoop;pitcher_lid=none;mug=drop,drop"
    done = [_done("manipulate", "pitcher", "spoon", s) for s in ("stir", "scoop", "scoop")]
    assert subverb_hint_for(subverb("spoon", done[:1]), "pitcher") == "scoop,scoop"
    assert subverb_hint_for(subverb("spoon", done), "pitcher") == NO_SUBVERB_LEFT
    # Each target its own: the recogniser favouring the mug when the pitcher is planned (a
    # scoop "in the mug") no longer mixes them up.
    assert subverb_hint_for(subverb("spoon", done), "mug") == "drop,drop"
    assert subverb_hint_for(subverb("pitcher_lid", []), "pitcher") == "open,close"
    assert subverb_hint_for(hint, "table") == ""
    assert subverb_hint_for("stir", "mug") == "stir"  # a plain hint is for any target
    assert subverb("", []) == ""


def test_the_proposal_shows_only_a_pair_that_waits_for_the_confirm():
    """PrimitiveProposal: the armed pair while the executor waits for the operator's confirm;
    nothing (NaN) otherwise, so a primitive done or running is not shown to be confirmed."""
    from gaze_autonomy.loop.systems import PrimitiveProposal

    system = PrimitiveProposal(STATION)
    context = system.CreateDefaultContext()
    system.GetInputPort("current_primitive").FixValue(context, "reach mug")
    awaiting = system.GetInputPort("awaiting_confirm")
    awaiting.FixValue(context, [1.0])
    assert system.GetOutputPort("proposal").Eval(context).tolist() == [
        float(VERBS.index("reach")), float(STATION.index("mug"))]
    awaiting.FixValue(context, [0.0])
    assert np.isnan(system.GetOutputPort("proposal").Eval(context)).all()
