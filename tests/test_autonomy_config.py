"""The executor's config and affordance table: shipped files load; bad files name the key."""

import pytest

from gaze_autonomy.autonomy.config import load_affordances, load_executor_config
from gaze_autonomy.errors import ConfigError


def test_the_shipped_config_and_table_load():
    config = load_executor_config()
    assert 0 < config.threshold - config.hysteresis < config.threshold <= 1
    assert config.max_tool_speed_m_s <= 0.25
    table = load_affordances()
    # The paper's examples: mug + held pitcher -> pour; pitcher + held spoon -> stir and scoop.
    assert [s.name for s in table.subverbs("pitcher", "mug")] == ["pour"]
    assert {"stir", "scoop"} <= {s.name for s in table.subverbs("spoon", "pitcher")}
    assert [s.name for s in table.subverbs("spoon", "coffee_can")] == ["scoop"]
    assert table.move_goal("pitcher_lid", "pitcher") == "above_seat"
    assert table.subverbs("spoon", "sponge") == [] and table.move_goal("mug", "spoon") is None


@pytest.mark.parametrize(("text", "match"), [
    ("threshold: 0.6\ndwel_s: 0.2\n", "'dwel_s' is not a known key"),
    ("threshold: high\n", "expected a number"),
    ("threshold: 1.5\n", "threshold is 1.5; expected in"),
    ("threshold: 0.5\nhysteresis: 0.6\n", "hysteresis is 0.6"),
    ("period_s: 0\n", "period_s is 0"),
    ("confirm_after_vetoes: -1\n", "confirm_after_vetoes is -1; expected an integer"),
    ("confirm_window_s: -2\n", "confirm_window_s is -2"),
])
def test_a_bad_executor_config_names_the_key(tmp_path, text, match):
    path = tmp_path / "executor.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match) as error:
        load_executor_config(path)
    assert str(path) in str(error.value)


@pytest.mark.parametrize(("text", "match"), [
    ("move:\n  - {held: spoon, targets: [cup], goal: spoon_into}\n", "'cup' is not a known object"),
    ("move:\n  - {held: spoon, targets: [mug], goal: fling}\n", "'fling' is not a goal kind"),
    ("manipulate:\n  - {held: spoon, targets: [mug], subverbs: [{name: whisk}]}\n",
     "'whisk' is not a subverb"),
    ("manipulate:\n  - {held: spoon, targets: [mug], subverbs: []}\n", "subverbs is empty"),
    ("manipulate:\n  - {held: spoon, targets: [mug], subverbs: [{name: stir, when: wet}]}\n",
     "'wet' is not known"),
])
def test_a_bad_affordance_table_names_the_entry(tmp_path, text, match):
    path = tmp_path / "affordances.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_affordances(path)
