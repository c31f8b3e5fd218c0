"""The dwell trigger: a fixation held on one object for dwell_s fires the next allowable
primitive on it, given what the gripper holds and the affordance table."""

import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.analysis import Simulator

from gaze_autonomy.autonomy.config import load_affordances
from gaze_autonomy.autonomy.executor import PrimitiveRecord
from gaze_autonomy.autonomy.geometry import frame_in_object
from gaze_autonomy.errors import ConfigError
from gaze_autonomy.loop.dwell import (
    DwellConfig,
    DwellState,
    DwellTrigger,
    advance_dwell,
    held_at_target,
    load_dwell_config,
    looked_at,
    next_primitive,
    slot_names,
)
from gaze_autonomy.recording.types import VERBS

PERIOD = 1.0 / 60.0
NAMES = ("pitcher", "pitcher_lid", "mug", "spoon")
TABLE_COLUMN = len(NAMES)
AFFORDANCES = load_affordances()


STRICT = DwellConfig(max_gap_s=0.0, capture_deg=0.0)


def run_stream(columns, config=STRICT, decide=lambda c, t: "reach"):
    """Steps advance_dwell over a 60 Hz stream of looked-at columns (-1 nothing); returns
    (time, column, verb) of each firing."""
    state, fired = DwellState(), []
    for k, c in enumerate(columns):
        before = state.fired_until_s
        t = k * PERIOD
        state = advance_dwell(state, int(c), t, lambda col, t=t: decide(col, t), config)
        if state.fired_until_s != before:
            fired.append((round(k * PERIOD, 4), state.fired_column, VERBS[state.fired_verb]))
    return fired


def test_a_fixation_fires_once_it_has_lasted_the_dwell_and_again_after_another():
    # 0.5 s on the mug, then 2.5 s on the spoon: the mug never fires; the spoon fires at
    # 0.5 + 1.0 s and again at 2.5 s (the dwell restarts at each firing).
    columns = [2] * 30 + [3] * 150
    assert run_stream(columns) == [(1.5, 3, "reach"), (2.5, 3, "reach")]


def test_a_short_gap_does_not_break_the_fixation_a_long_one_does():
    blink = [3] * 30 + [-1] * 6 + [3] * 84  # a 0.1 s blink at 0.5 s
    # Strict: the dwell starts again after the blink, at 0.6 s, and fires at 1.6 s.
    assert run_stream(blink)[0][0] == 1.6
    # Gaps up to 0.2 s bridged (the default): the fixation runs through it, fires at 1.0 s.
    assert run_stream(blink, DwellConfig())[0][0] == 1.0
    glance = [3] * 30 + [2] * 9 + [3] * 81  # a 0.15 s glance at the mug
    assert run_stream(glance, DwellConfig())[0][:2] == (1.0, 3)
    # 0.3 s on the mug ends the spoon's fixation; the mug's counts from when the gaze got
    # there (0.5 s), so 1 s on the mug with the gap back on the spoon fires on the mug.
    away = [3] * 30 + [2] * 18 + [3] * 11 + [2] * 60
    assert run_stream(away, DwellConfig())[0][:2] == (1.5, 2)


def test_no_fire_when_nothing_is_allowed_on_the_fixated_object():
    assert run_stream([3] * 120, decide=lambda c, t: None) == []
    # ... and it fires as soon as something becomes allowed (the dwell has already passed).
    fired = run_stream([1] * 120, decide=lambda c, t: "move" if t >= 1.5 - 1e-9 else None)
    assert fired == [(1.5, 1, "move")]


def test_no_gaze_object_never_fires():
    assert run_stream([-1] * 200) == []
    assert run_stream([-1] * 200, DwellConfig()) == []


def test_an_object_near_the_ray_is_looked_at_before_the_one_it_hits():
    deg = np.deg2rad
    # The ray hits the table (column 4) 3 deg from the lid's centre: the lid is looked at.
    goa = deg([10.0, 3.0, 20.0, 30.0, 50.0])
    assert looked_at(4, goa, True, 4, deg(4.0)) == 1
    assert looked_at(4, goa, True, 4, deg(2.0)) == 4  # outside the capture: what it hits
    assert looked_at(4, goa, True, 4, 0.0) == 4
    assert looked_at(4, goa, False, 4, deg(4.0)) == -1  # invalid: nothing
    assert looked_at(-1, np.full(5, np.nan), True, 4, deg(4.0)) == -1


@pytest.mark.parametrize("target,held,at,verb", [
    ("spoon", "", False, "reach"),
    ("pitcher_lid", "", False, "reach"),
    ("table", "", False, None),
    ("table", "spoon", False, "set_down"),
    ("spoon", "spoon", False, None),
    ("pitcher", "spoon", False, "move"),
    ("pitcher", "spoon", True, "manipulate"),
    ("mug", "pitcher", False, "move"),
    ("mug", "pitcher", True, "manipulate"),
    ("pitcher", "pitcher_lid", True, "manipulate"),  # lid seated: open it where it is
    ("pitcher", "pitcher_lid", False, "move"),
    ("spoon", "pitcher", False, None),  # not in the affordance table
    ("mug", "pitcher_lid", False, None),
])
def test_the_next_allowable_primitive(target, held, at, verb):
    assert next_primitive(target, held, AFFORDANCES, at) == verb


def record(verb, target, held="", outcome="done"):
    return PrimitiveRecord(verb, target, "", held, outcome, outcome == "done", "")


def test_the_held_object_is_at_the_target_of_its_last_done_move_or_manipulation():
    grasp = [record("reach", "spoon")]
    assert not held_at_target("spoon", "pitcher", grasp, False)
    moved = grasp + [record("move", "pitcher", "spoon")]
    assert held_at_target("spoon", "pitcher", moved, False)
    assert not held_at_target("spoon", "mug", moved, False)
    stirred = moved + [record("manipulate", "pitcher", "spoon"),
                       record("move", "mug", "spoon", outcome="aborted")]
    assert held_at_target("spoon", "pitcher", stirred, False)  # the aborted move counts not
    # A done move of the spoon before it was set down and grasped again does not count.
    again = stirred + [record("set_down", "table", "spoon"), record("reach", "spoon")]
    assert not held_at_target("spoon", "pitcher", again, False)
    # Nothing done with it since its reach: seated on the target or not.
    lid = [record("reach", "pitcher_lid")]
    assert held_at_target("pitcher_lid", "pitcher", lid, True)
    assert not held_at_target("pitcher_lid", "pitcher", lid, False)


def test_slots_put_the_target_first_and_the_table_last():
    assert slot_names(NAMES, "spoon") == ("spoon", "pitcher", "pitcher_lid", "table")
    assert slot_names(NAMES, "table") == ("pitcher", "pitcher_lid", "mug", "table")
    assert slot_names(NAMES, None) == ("pitcher", "pitcher_lid", "mug", "table")
    assert slot_names(("mug", "spoon"), "spoon") == ("spoon", "mug", "", "table")


def test_the_config_file_loads_and_bad_values_are_refused(tmp_path):
    assert load_dwell_config() == DwellConfig(dwell_s=1.0, hold_s=0.5, max_gap_s=0.2,
                                              capture_deg=4.0)
    bad = tmp_path / "d.yaml"
    bad.write_text("dwell_s: -1\n")
    with pytest.raises(ConfigError, match="dwell_s is -1.0; expected > 0"):
        load_dwell_config(bad)
    bad.write_text("dwel_s: 1\n")
    with pytest.raises(ConfigError, match="dwel_s"):
        load_dwell_config(bad)


# --- the system ---------------------------------------------------------------------------------
def make_plant():
    plant = MultibodyPlant(0.0)
    for name in NAMES:
        plant.AddRigidBody(name, SpatialInertia.SolidSphereWithMass(0.1, 0.05))
    plant.Finalize()
    return plant


def poses_value(plant, X_by_name):
    value = plant.get_body_poses_output_port().Allocate()
    poses = [RigidTransform() for _ in range(plant.num_bodies())]
    for name, X in X_by_name.items():
        poses[int(plant.GetBodyByName(name).index())] = RigidTransform(X)
    value.set_value(poses)
    return value


def apart():
    """Every object standing 20 cm from the next: no lid on any seat."""
    return {n: np.array([[1, 0, 0, 0.2 * i], [0, 1, 0, 0], [0, 0, 1, 0.75], [0, 0, 0, 1.0]])
            for i, n in enumerate(NAMES)}


def make_trigger(column, held=-1, poses=None, records=()):
    plant = make_plant()
    trigger = DwellTrigger(plant, NAMES, config=DwellConfig(dwell_s=1.0, hold_s=0.5))
    context = trigger.CreateDefaultContext()
    trigger.GetInputPort("gaze_object_index").FixValue(context, [float(column)])
    # The angles put no object's centre near the ray: what it hits is looked at.
    trigger.GetInputPort("goa").FixValue(context, np.full(len(NAMES) + 1, 0.5))
    trigger.GetInputPort("gaze_valid").FixValue(context, [1.0])
    trigger.GetInputPort("grasp_state").FixValue(context, [float(held)])
    trigger.GetInputPort("body_poses").FixValue(context, poses_value(plant, poses or apart()))
    trigger.GetInputPort("records").FixValue(context, AbstractValue.Make(tuple(records)))
    simulator = Simulator(trigger, context)
    return trigger, simulator


def pair(trigger, simulator):
    context = simulator.get_context()
    p = trigger.GetOutputPort("pair_probabilities").Eval(context).reshape(len(VERBS), 4)
    names = trigger.GetOutputPort("target_names").Eval(context)
    hot = [(VERBS[i], names[j]) for i, j in zip(*np.nonzero(p), strict=True)]
    assert set(np.unique(p)) <= {0.0, 1.0}
    return hot


def test_the_system_fires_a_reach_after_the_dwell_holds_it_then_lets_go():
    trigger, sim = make_trigger(column=3)  # the spoon, nothing held
    sim.AdvanceTo(0.95)
    assert pair(trigger, sim) == []
    sim.AdvanceTo(1.01)
    assert pair(trigger, sim) == [("reach", "spoon")]
    assert trigger.GetOutputPort("target_names").Eval(sim.get_context())[0] == "spoon"
    sim.AdvanceTo(1.51)
    assert pair(trigger, sim) == []  # held for hold_s only


def test_a_fired_pair_awaiting_the_operators_confirm_is_held_until_answered():
    """In confirm mode the executor shows the armed pair and waits: the trigger holds it past
    hold_s while the executor awaits the confirm, and lets go once it no longer does (the
    press came, or the veto)."""
    trigger, sim = make_trigger(column=3)
    context = sim.get_mutable_context()
    trigger.GetInputPort("awaiting_confirm").FixValue(context, [0.0])
    sim.AdvanceTo(1.01)
    trigger.GetInputPort("gaze_object_index").FixValue(context, [-1.0])  # the eyes move on
    trigger.GetInputPort("awaiting_confirm").FixValue(context, [1.0])
    sim.AdvanceTo(2.5)
    assert pair(trigger, sim) == [("reach", "spoon")]
    trigger.GetInputPort("awaiting_confirm").FixValue(context, [0.0])
    assert pair(trigger, sim) == []


def test_a_fired_reach_is_withdrawn_once_its_object_is_held():
    trigger, sim = make_trigger(column=3)
    sim.AdvanceTo(1.01)
    # The spoon got grasped.
    trigger.GetInputPort("grasp_state").FixValue(sim.get_mutable_context(), [3.0])
    assert pair(trigger, sim) == []


def test_a_lid_held_on_its_seat_is_opened_and_off_it_moved_there():
    seated = apart()
    seated["pitcher_lid"] = seated["pitcher"] @ frame_in_object("pitcher", "lid_seat")
    records = [record("reach", "pitcher_lid")]
    trigger, sim = make_trigger(column=0, held=1, poses=seated, records=records)
    sim.AdvanceTo(1.01)
    assert pair(trigger, sim) == [("manipulate", "pitcher")]
    trigger, sim = make_trigger(column=0, held=1, poses=apart(), records=records)
    sim.AdvanceTo(1.01)
    assert pair(trigger, sim) == [("move", "pitcher")]


def test_a_dwell_on_the_table_sets_the_held_object_down():
    trigger, sim = make_trigger(column=TABLE_COLUMN, held=3)
    sim.AdvanceTo(1.01)
    assert pair(trigger, sim) == [("set_down", "table")]


def test_the_initial_state_outputs_nothing():
    trigger, sim = make_trigger(column=3)
    assert pair(trigger, sim) == []
    state = sim.get_context().get_discrete_state(0).value()
    assert math.isnan(DwellState.from_vector(state).since_s)


def test_a_lid_seen_past_the_tracker_bias_is_reached():
    # The ray hits the table behind the lid, whose centre is 3 deg from it.
    trigger, sim = make_trigger(column=TABLE_COLUMN)
    goa = np.deg2rad([10.0, 3.0, 20.0, 30.0, 50.0])
    trigger.GetInputPort("goa").FixValue(sim.get_mutable_context(), goa)
    sim.AdvanceTo(1.01)
    assert pair(trigger, sim) == [("reach", "pitcher_lid")]
