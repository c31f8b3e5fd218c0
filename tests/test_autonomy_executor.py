"""The PrimitiveExecutor alone (inputs fixed, its own Simulator): modes, refusals, stop."""

from dataclasses import replace

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator

from gaze_autonomy.autonomy.config import ExecutorConfig, load_affordances
from gaze_autonomy.autonomy.executor import (
    TARGET_SLOTS,
    PrimitiveExecutor,
    pair_probabilities_by_name,
)
from gaze_autonomy.autonomy.modes import Mode
from gaze_autonomy.autonomy.primitives import PrimitivePlanner
from gaze_autonomy.autonomy.trajectory import braking_velocity_bound
from gaze_autonomy.autonomy.world import PlanningWorld
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.scenario import load_scenario
from gaze_autonomy.scene.station import GRIPPER_OPEN_WIDTH_M, build_station

CONFIG = ExecutorConfig(threshold=0.6, dwell_s=0.05, hysteresis=0.15, period_s=0.01)


@pytest.fixture(scope="module")
def parts():
    scenario = load_scenario("powdered_drink")
    station, handles = build_station(scenario)
    poses = station.GetOutputPort("body_poses").Eval(station.CreateDefaultContext())
    planner = PrimitivePlanner(PlanningWorld(scenario), load_affordances(), CONFIG)
    return handles, poses, planner


def make(parts, verb=None, target="", p=1.0, buttons=(0, 0, 0)):
    handles, poses, planner = parts
    executor = PrimitiveExecutor(planner, handles, CONFIG)
    context = executor.CreateDefaultContext()
    set_intent(executor, context, verb, target, p)
    executor.GetInputPort("gaze_point").FixValue(context, np.full(3, np.nan))
    executor.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(poses))
    executor.GetInputPort("arm_state").FixValue(
        context, np.concatenate([handles.q_home_rad, np.zeros(7)]))
    executor.GetInputPort("gripper_state").FixValue(context, [GRIPPER_OPEN_WIDTH_M, 0.0])
    executor.GetInputPort("grasp_state").FixValue(context, [-1.0])
    executor.GetInputPort("buttons").FixValue(context, np.asarray(buttons, dtype=float))
    return executor, context


def set_intent(executor, context, verb, target, p):
    probabilities = np.zeros((len(VERBS), TARGET_SLOTS))
    if verb is not None:
        probabilities[VERBS.index(verb), 0] = p
    executor.GetInputPort("pair_probabilities").FixValue(context, probabilities.ravel())
    executor.GetInputPort("target_names").FixValue(
        context, AbstractValue.Make((target, "", "", "table")))
    executor.GetInputPort("subverb").FixValue(context, AbstractValue.Make(""))


def mode(executor, context):
    return Mode(int(executor.GetOutputPort("mode").Eval(context)[0]))


def arm(executor, context):
    return executor.GetOutputPort("arm_desired_state").Eval(context)


def test_at_rest_it_holds_home_with_the_gripper_open(parts):
    executor, context = make(parts)
    Simulator(executor, context).AdvanceTo(0.3)
    np.testing.assert_allclose(arm(executor, context), np.concatenate(
        [parts[0].q_home_rad, np.zeros(7)]))
    assert executor.GetOutputPort("gripper_command").Eval(context)[0] == GRIPPER_OPEN_WIDTH_M
    assert executor.GetOutputPort("grasp_command").Eval(context)[0] == -1
    assert mode(executor, context) == Mode.IDLE


def test_nan_probabilities_give_no_motion(parts):
    executor, context = make(parts, "reach", "spoon", p=np.nan)
    Simulator(executor, context).AdvanceTo(0.3)
    assert mode(executor, context) == Mode.IDLE
    np.testing.assert_allclose(arm(executor, context)[:7], parts[0].q_home_rad)


@pytest.mark.parametrize(("verb", "target", "match"), [
    ("reach", "cup", "target 'cup' is not in the scene"),
    ("move", "mug", "nothing is held"),
    ("set_down", "table", "nothing is held"),
])
def test_a_refused_pair_is_logged_with_its_reason_and_nothing_moves(parts, verb, target, match):
    executor, context = make(parts, verb, target)
    Simulator(executor, context).AdvanceTo(0.3)
    assert match in executor.GetOutputPort("last_refusal").Eval(context)
    (record,) = executor.GetOutputPort("records").Eval(context)
    assert record.outcome == "refused" and not record.post_condition_met
    np.testing.assert_allclose(arm(executor, context), np.concatenate(
        [parts[0].q_home_rad, np.zeros(7)]))


def test_a_pair_above_threshold_plans_and_moves_then_stop_brings_it_to_rest(parts):
    executor, context = make(parts, "reach", "spoon")
    simulator = Simulator(executor, context)
    simulator.AdvanceTo(0.1)
    assert mode(executor, context) == Mode.EXECUTING
    assert executor.GetOutputPort("current_primitive").Eval(context) == "reach spoon"
    simulator.AdvanceTo(0.8)
    moving = arm(executor, context)
    assert np.linalg.norm(moving[7:]) > 0.01  # the arm is commanded to move
    executor.GetInputPort("buttons").FixValue(context, [0.0, 0.0, 1.0])
    simulator.AdvanceTo(0.81)
    assert mode(executor, context) == Mode.ABORTED
    simulator.AdvanceTo(3.0)
    stopped = arm(executor, context)
    np.testing.assert_allclose(stopped[7:], 0.0, atol=1e-9)
    # The stop is jerk-limited from where the command was: no jump in position.
    assert np.max(np.abs(stopped[:7] - moving[:7])) < 0.5
    (record,) = executor.GetOutputPort("records").Eval(context)
    assert record.outcome == "aborted" and "stop" in record.detail
    # The gripper was never told to open or to let go.
    assert executor.GetOutputPort("gripper_command").Eval(context)[0] == GRIPPER_OPEN_WIDTH_M


def test_a_new_reach_target_during_the_transit_replans_from_the_moving_command(parts):
    executor, context = make(parts, "reach", "spoon")
    simulator = Simulator(executor, context)
    simulator.AdvanceTo(0.6)
    assert executor.GetOutputPort("current_primitive").Eval(context) == "reach spoon"
    before = arm(executor, context).copy()
    assert np.linalg.norm(before[7:]) > 0.01  # moving
    set_intent(executor, context, "reach", "mug", 1.0)
    t = 0.6
    commands = []
    while t < 2.0 and not (mode(executor, context) == Mode.EXECUTING and executor.GetOutputPort(
            "current_primitive").Eval(context) == "reach mug"):
        t += 0.01
        simulator.AdvanceTo(t)
        commands.append(arm(executor, context).copy())
    assert executor.GetOutputPort("current_primitive").Eval(context) == "reach mug"
    assert mode(executor, context) == Mode.EXECUTING
    # Replanned from the commanded state: the command never jumps, and it was still moving
    # when the new plan took over (ruckig's online update from a moving state).
    steps = np.abs(np.diff(np.array([before] + commands)[:, :7], axis=0)).max()
    assert steps < 0.02
    assert np.linalg.norm(commands[-1][7:]) > 0.01


def test_a_reach_whose_target_is_moved_in_the_transit_is_replanned_to_where_it_is(parts):
    """The battery's nudge fault: the spoon pushed 3 cm while the arm is on its way. The
    reach is replanned from the moving command (the same pair, not a new trigger) and its
    pre-grasp follows the spoon; moved 5 mm, it is not."""
    from pydrake.math import RigidTransform

    from gaze_autonomy.autonomy.executor import TARGET_MOVED_M

    handles, poses, planner = parts
    spoon = int(handles.object_body("spoon").index())

    def pushed(dxy_m):
        moved = list(poses)
        X = poses[spoon]
        moved[spoon] = RigidTransform(X.rotation(), X.translation() + [*dxy_m, 0.0])
        return AbstractValue.Make(moved)

    for dxy_m, replans in (((0.03, 0.0), True), ((0.005, 0.0), False)):
        assert (np.hypot(*dxy_m) > TARGET_MOVED_M) == replans
        executor, context = make(parts, "reach", "spoon")
        simulator = Simulator(executor, context)
        simulator.AdvanceTo(0.6)
        first = executor.state(context).plan
        executor.GetInputPort("body_poses").FixValue(context, pushed(dxy_m))
        t, modes_seen = 0.6, set()
        while t < 1.0:
            t += 0.01
            simulator.AdvanceTo(t)
            modes_seen.add(mode(executor, context))
        state = executor.state(context)
        assert mode(executor, context) == Mode.EXECUTING
        assert executor.GetOutputPort("current_primitive").Eval(context) == "reach spoon"
        assert (state.plan is not first) == replans
        if replans:
            assert Mode.PLANNING in modes_seen
            # The new plan ends at a pre-grasp 3 cm along with the spoon.
            end = [s for s in state.plan.stages if s.trajectory is not None][0].trajectory
            scene = planner.world.scene("")
            p_then = first.stages[0].trajectory.final.q
            shift = scene.X_WG(end.final.q)[:3, 3] - scene.X_WG(p_then)[:3, 3]
            np.testing.assert_allclose(shift[:2], dxy_m, atol=0.01)
        assert len(executor.GetOutputPort("records").Eval(context)) == 0


@pytest.mark.parametrize("t_retarget_s", [0.2, 0.5])
def test_a_retarget_while_accelerating_keeps_every_joint_and_the_tool_within_limits(
        parts, t_retarget_s):
    """Retargeted while the transit is still speeding up: the new plan starts from that
    moving state, and no commanded joint goes faster than the planner's limits allow from it
    (``braking_velocity_bound``), nor the tool faster than 250 mm/s. (These transits need no
    re-timing for the tool speed; the re-timing from a moving start is tested with the
    trajectories.)"""
    handles, _, planner = parts
    executor, context = make(parts, "reach", "spoon")
    simulator = Simulator(executor, context)
    simulator.AdvanceTo(t_retarget_s)
    set_intent(executor, context, "reach", "mug", 1.0)
    scene = planner.world.scene("")
    bound = braking_velocity_bound(planner.limits)
    commands = []
    t = t_retarget_s
    while t < t_retarget_s + 3.0:
        t += 0.01
        simulator.AdvanceTo(t)
        commands.append(arm(executor, context).copy())
    assert executor.GetOutputPort("current_primitive").Eval(context) == "reach mug"
    commands = np.array(commands)
    assert np.all(np.abs(commands[:, 7:]) <= bound + 1e-6)
    assert scene.tool_speed_m_s(commands[:, :7], commands[:, 7:]).max() <= 0.25


def test_pair_probabilities_are_named_by_slot_skipping_empty_slots_and_non_finite_values():
    p = np.zeros((len(VERBS), TARGET_SLOTS))
    p[0] = [0.7, np.nan, 0.2, 0.1]  # reach: mug, NaN for the spoon, ...
    p[2, 3] = np.inf  # set down on the table: not finite, counts as 0
    p[3, 1] = 0.4
    names = ("mug", "spoon", "", "table")
    out = pair_probabilities_by_name(p.ravel(), names)
    assert out[("reach", "mug")] == 0.7 and out[("reach", "spoon")] == 0.0
    assert out[("set_down", "table")] == 0.0 and out[("manipulate", "spoon")] == 0.4
    assert all(target for _, target in out) and len(out) == len(VERBS) * 3
    assert list(out)[:3] == [("reach", "mug"), ("reach", "spoon"), ("reach", "table")]


def test_a_target_in_two_slots_gets_the_larger_probability():
    p = np.zeros((len(VERBS), TARGET_SLOTS))
    p[1, 0], p[1, 2] = 0.3, 0.6
    out = pair_probabilities_by_name(p.ravel(), ("mug", "spoon", "mug", "table"))
    assert out[("move", "mug")] == 0.6


@pytest.mark.parametrize("stages, outcome", [
    (("carry", "release", "retreat"), "done"), (("carry", "release"), "done"),
    (("carry",), "aborted")])
def test_a_veto_in_a_set_downs_retreat_keeps_it_done_when_its_post_condition_holds(
        parts, stages, outcome):
    """The object is already released upright on the table when the release or the retreat
    is stopped (the operator saw it set down, moved on, and vetoed the rest as not heading for
    the next object): the record is 'done' with its post-condition met; a veto in the carry is
    an abort."""
    from gaze_autonomy.autonomy.executor import ExecutorState
    from gaze_autonomy.autonomy.modes import ModeState
    from gaze_autonomy.autonomy.primitives import Plan, PostCondition, PrimitiveRequest, Stage
    from gaze_autonomy.autonomy.trajectory import JointState, plan_stop

    handles, poses, planner = parts
    executor, context = make(parts)
    spoon = poses[int(handles.object_body("spoon").index())]
    q = np.asarray(handles.q_home_rad, dtype=float)
    # A motion that lasts a while (a stop from 0.2 rad/s), so that the veto comes during it.
    still = plan_stop(JointState(q, np.full(7, 0.2), np.zeros(7)), planner.limits)
    assert still.duration > 0.05
    post = PostCondition("placed", "spoon", "table",
                         {"spot_W": spoon.translation()[:2], "table_z": planner.table_z})
    kinds = {"carry": "motion", "release": "release", "retreat": "motion"}
    plan = Plan(PrimitiveRequest("set_down", "table", "", None), "", "spoon",
                [Stage(label, kinds[label], still if kinds[label] == "motion" else None)
                 for label in ("carry", "release", "retreat")], post, 0, 0.01)
    # Executing the last of ``stages`` (the veto comes there).
    state = ExecutorState(modes=ModeState(mode=Mode.EXECUTING, active=("set_down", "table")),
                          plan=plan, stage=len(stages) - 1, trajectory=still, hold_q=q)
    context.get_mutable_abstract_state(0).set_value(state)
    # The fingers still closed: a release stage waits for them to open.
    executor.GetInputPort("gripper_state").FixValue(context, [0.0, 0.0])
    executor.GetInputPort("buttons").FixValue(context, [0.0, 1.0, 0.0])  # veto
    Simulator(executor, context).AdvanceTo(0.02)
    assert mode(executor, context) == Mode.ABORTED
    (record,) = executor.GetOutputPort("records").Eval(context)
    assert record.outcome == outcome and record.post_condition_met == (outcome == "done")
    assert "veto" in record.detail


def snapshot_of(executor, context, state=None):
    """The snapshot callable an update hands the executor's probability rules."""
    return lambda: executor._snapshot(context, state or executor.state(context), 0.0)


def _holding_spoon(parts, config, target, subverb=""):
    """An executor whose arm holds the spoon where its reach grasps it (a dry run), the
    intent "manipulate ``target``" at probability 1, the subverb hint ``subverb``."""
    from gaze_autonomy.autonomy.primitives import PrimitiveRequest

    handles, _, planner = parts
    reach = planner.plan(planner.world.initial_snapshot(), PrimitiveRequest("reach", "spoon"))
    q_grasp = reach.stages[1].trajectory.final.q
    station, station_handles = build_station(load_scenario("powdered_drink"))
    station_context = station.CreateDefaultContext()
    station_handles.plant.SetPositions(
        station_handles.plant.GetMyMutableContextFromRoot(station_context),
        station_handles.arm_instance, q_grasp)
    poses = station.GetOutputPort("body_poses").Eval(station_context)
    executor = PrimitiveExecutor(planner, handles, config)
    context = executor.CreateDefaultContext()
    set_intent(executor, context, "manipulate", target, 1.0)
    executor.GetInputPort("subverb").FixValue(context, AbstractValue.Make(subverb))
    executor.GetInputPort("gaze_point").FixValue(context, np.full(3, np.nan))
    executor.GetInputPort("body_poses").FixValue(context, AbstractValue.Make(poses))
    executor.GetInputPort("arm_state").FixValue(context, np.concatenate([q_grasp, np.zeros(7)]))
    executor.GetInputPort("gripper_state").FixValue(context, [0.0, 0.0])
    executor.GetInputPort("grasp_state").FixValue(context, [float(handles.object_index("spoon"))])
    executor.GetInputPort("buttons").FixValue(context, np.zeros(3))
    return executor, context


@pytest.mark.parametrize("move_first, confirm", [(True, False), (False, False), (True, True)])
def test_a_manipulation_fired_before_the_move_moves_there_first(parts, move_first, confirm):
    """The spoon in the gripper, not yet in the mug, and "manipulate the mug" fires (the eyes
    on the mug, the spoon in hand: the recogniser calls the act while the move is still to
    come). With ``move_before_manipulate`` the executor plans, shows and records the move to
    the mug, and the manipulation stays unspent to fire once the spoon is there; without it the
    manipulation is refused, no motion. In confirm mode the operator is shown the move."""
    from dataclasses import replace

    config = replace(CONFIG, move_before_manipulate=move_first, confirm_required=confirm)
    executor, context = _holding_spoon(parts, config, "mug")
    held_still = arm(executor, context).copy()
    built = []  # the times a snapshot was built at: once an update at most (the rule and
    snapshot = executor._snapshot  # the planner in the same update share it)
    executor._snapshot = lambda c, s, t: built.append(t) or snapshot(c, s, t)
    simulator = Simulator(executor, context)
    t = 0.0
    while mode(executor, context) not in (Mode.EXECUTING, Mode.IDLE) or t < 0.1:
        t += CONFIG.period_s
        simulator.AdvanceTo(t)
        if confirm and mode(executor, context) == Mode.ARMED:
            break
        assert t < 1.0
    assert built and len(built) == len(set(built)), built
    state = executor.state(context)
    if confirm:
        assert mode(executor, context) == Mode.ARMED and state.modes.candidate == ("move", "mug")
        assert executor.GetOutputPort("current_primitive").Eval(context) == "move mug"
        assert np.array_equal(arm(executor, context), held_still)
    elif move_first:
        assert mode(executor, context) == Mode.EXECUTING
        assert state.modes.active == ("move", "mug") and state.plan.request.verb == "move"
        assert executor.GetOutputPort("current_primitive").Eval(context) == "move mug"
        assert ("manipulate", "mug") not in state.modes.spent
    else:
        assert mode(executor, context) == Mode.IDLE
        (record,) = state.records
        assert record.outcome == "refused" and "bowl is not in the mug" in record.detail
        assert np.array_equal(arm(executor, context), held_still)  # no motion


def test_a_manipulation_with_none_left_counts_for_the_one_left(parts):
    """The cleaning sponge (recogniser, nudge, seed 0): holding the spray bottle by the sponge,
    the recogniser fired "manipulate mug" (its pour done) and "manipulate spray_bottle_cap"
    seven times, each refused, and the spray never fired. With ``manipulation_left`` the
    probability of a manipulation the recipe has none of left for the held object counts
    for its one manipulation left; with two left, a script's hint, nothing held, or the
    option off, the pairs stay as they are."""
    from dataclasses import replace

    handles, _, planner = parts
    p = {("manipulate", "mug"): 0.5, ("manipulate", "spoon"): 0.2, ("reach", "pitcher"): 0.1,
         ("manipulate", "pitcher"): 0.1}

    by_hint = replace(CONFIG, left_by_state=False)  # the hints alone here

    def left(hint, held="spoon", config=by_hint):
        executor = PrimitiveExecutor(planner, handles, config)
        context = executor.CreateDefaultContext()
        executor.GetInputPort("subverb").FixValue(context, AbstractValue.Make(hint))
        return executor._manipulation_left(context, snapshot_of(executor, context), p, held)

    out = left("mug=none;pitcher=stir;pitcher_lid=none")
    assert out[("manipulate", "pitcher")] == pytest.approx(0.8)  # 0.1 + the mug's and spoon's
    assert out[("manipulate", "mug")] == 0.0 and out[("manipulate", "spoon")] == 0.0
    assert out[("reach", "pitcher")] == 0.1
    assert left("mug=drop;pitcher=stir;pitcher_lid=none") == p  # two left: which one?
    assert left("stir") == p  # a script's hint says nothing of the other targets
    assert left("mug=none;pitcher=stir", held="") == p
    assert left("mug=none;pitcher=stir",
                config=replace(by_hint, manipulation_left=False)) == p


@pytest.mark.parametrize("scooped, config, expected", [
    (True, CONFIG, ("manipulate", "mug")),      # loaded: the pitcher's scoop is ruled out now
    (False, CONFIG, ("manipulate", "pitcher")),  # empty: both acts can be done, as they are
    (True, replace(CONFIG, left_by_state=False), ("manipulate", "pitcher")),
])
def test_a_manipulation_the_held_object_s_state_rules_out_counts_for_the_one_left(
        parts, scooped, config, expected):
    """The powdered drink (confirm, seed 2): the spoon loaded from the pitcher, the pitcher's
    second scoop and the mug's drop left, the recogniser said "manipulate pitcher" for 174 s
    (27 proposals refused). With ``left_by_state`` a target whose next act the held object's
    state rules out (a scoop with a loaded spoon) counts as having none left, and its
    probability goes to the one left; with an empty spoon, or the option off, it stays."""
    from gaze_autonomy.autonomy.executor import ExecutorState, PrimitiveRecord

    executor, context = _holding_spoon(parts, config, "pitcher", "mug=drop;pitcher=scoop")
    scoop = PrimitiveRecord("manipulate", "pitcher", "scoop", "spoon", "done", True, "")
    state = ExecutorState(records=(scoop,) if scooped else ())
    p = {("manipulate", "pitcher"): 0.8, ("move", "mug"): 0.1}
    snapshot = snapshot_of(executor, context, state)
    out = executor._manipulation_left(context, snapshot, p, "spoon")
    assert max(out, key=out.get) == expected and out[expected] == pytest.approx(0.8)
    # Far below the threshold it is not judged (each judgement poses the scene).
    assert executor._manipulation_left(context, snapshot, {("manipulate", "pitcher"): 0.1},
                                       "spoon") == {("manipulate", "pitcher"): 0.1}


def test_a_manipulation_with_none_left_moves_to_the_one_left_first(parts):
    """Holding the spoon, with only the mug's stir left, "manipulate pitcher" fires: the
    executor plans the move to the mug (the manipulation left, moved to first)."""

    executor, context = _holding_spoon(parts, CONFIG, "pitcher",
                                       "mug=stir;pitcher=none;pitcher_lid=none")
    simulator = Simulator(executor, context)
    t = 0.0
    while mode(executor, context) != Mode.EXECUTING:
        t += CONFIG.period_s
        simulator.AdvanceTo(t)
        assert t < 1.0, executor.state(context).records
    assert executor.state(context).modes.active == ("move", "mug")


def test_a_move_to_where_the_held_object_is_for_its_next_act_counts_for_the_act(
        parts, monkeypatch):
    """make demo at 1955e85: the stir done, the spoon in the pitcher, the scoop next, and the
    recogniser's "move pitcher" fired: planned as a move, it lifted the spoon out first and
    the person vetoed it. With ``manipulate_when_there`` the probability of a move to where
    the held object already is for its next act (``done_in_place_now``, on the loop's
    state) counts for the act; where it is not there, or with the option off, it stays."""
    import json
    from dataclasses import replace
    from pathlib import Path

    from gaze_autonomy.autonomy.primitives import PrimitiveRequest
    from gaze_autonomy.autonomy.world import WorldSnapshot

    _, _, planner = parts
    d = json.loads((Path(__file__).parent / "data" /
                    "powdered_drink_spoon_in_pitcher_after_stir.json").read_text())
    state = WorldSnapshot(q=np.array(d["q"]), held=d["held"], X_GO=np.array(d["X_GO"]),
                          gripper_width_m=d["gripper_width_m"], v=np.array(d["v"]),
                          object_poses_W={k: np.array(v) for k, v in d["object_poses_W"].items()})
    scoop = PrimitiveRequest("manipulate", "pitcher", "mug=drop;pitcher=scoop")
    assert planner.done_in_place_now(state, scoop) and not planner.move_comes_first(state, scoop)
    drop = PrimitiveRequest("manipulate", "mug", "mug=drop;pitcher=scoop")
    # The drop with the spoon empty is refused as it is: neither way.
    assert not planner.done_in_place_now(state, drop) and not planner.move_comes_first(state, drop)
    stir_mug = PrimitiveRequest("manipulate", "mug", "mug=stir;pitcher=none")
    assert planner.move_comes_first(state, stir_mug)  # the mug's stir: the move there first
    # The executor's conversion, the planner's judgement scripted.
    p = {("move", "pitcher"): 0.8, ("reach", "mug"): 0.1}
    for there, config, expected in ((True, CONFIG, {("manipulate", "pitcher"): 0.8}),
                                    (False, CONFIG, {("move", "pitcher"): 0.8}),
                                    (True, replace(CONFIG, manipulate_when_there=False),
                                     {("move", "pitcher"): 0.8})):
        executor, context = _holding_spoon(parts, config, "pitcher")
        monkeypatch.setattr(executor._planner, "done_in_place_now", lambda *a, t=there: t)
        out = executor._moves_first(context, snapshot_of(executor, context), p, "spoon")
        assert {k: v for k, v in out.items() if v > 0.5} == expected


@pytest.mark.parametrize("hint, last, there, on_seat, config, renewed", [
    ("mug=stir;pitcher=none", "drop", True, False, CONFIG, True),  # the stir next, in the mug
    ("mug=stir;pitcher=none", "drop", False, False, CONFIG, False),  # not there: move first
    ("mug=drop,stir;pitcher=none", "drop", True, False, CONFIG, False),  # again: scoop first
    ("mug=none;pitcher=none", "drop", True, False, CONFIG, False),  # nothing left on the mug
    ("mug=stir;pitcher=none", "drop", True, False, replace(CONFIG, renew_in_place=False),
     False),
    # A cap's act done on its seat (the screw after the insert; the pair's name is the
    # planner's business here, the fixture holds a spoon).
    ("mug=screw;pitcher=none", "insert", False, True, CONFIG, True),
    ("mug=screw;pitcher=none", "insert", False, False, CONFIG, False),
])
def test_the_manipulation_just_done_is_renewed_when_the_next_act_there_is_another(
        parts, monkeypatch, hint, last, there, on_seat, config, renewed):
    """The drop into the mug done, "manipulate mug" high for the stir: the executor renews the
    spent pair (it may fire again) only when the recipe's next act on the mug is another one
    and the spoon is where it is done, or a cap's next act is done on its seat with the cap
    seated (the planner's judgements, ``done_in_place_now`` and ``on_seat_now``, scripted
    here; the planner's own are tested in test_autonomy_planner.py)."""
    from gaze_autonomy.autonomy.executor import ExecutorState, PrimitiveRecord
    from gaze_autonomy.autonomy.modes import ModeState

    pair = ("manipulate", "mug")
    executor, context = _holding_spoon(parts, config, "mug", hint)
    monkeypatch.setattr(executor._planner, "done_in_place_now", lambda *a: there)
    monkeypatch.setattr(executor._planner, "on_seat_now", lambda *a: on_seat)
    done = PrimitiveRecord("manipulate", "mug", last, "spoon", "done", True, "")
    state = ExecutorState(modes=ModeState(mode=Mode.DONE, spent=frozenset({pair})),
                          records=(done,))
    out = executor._renewed(context, state, snapshot_of(executor, context, state),
                            {pair: 0.9}, "spoon")
    assert out == (frozenset({pair}) if renewed else frozenset())
    # Never while the pair is low (it is released anyway), nor while executing.
    assert not executor._renewed(context, state, snapshot_of(executor, context, state),
                                  {pair: 0.2}, "spoon")
    executing = replace(state, modes=replace(state.modes, mode=Mode.EXECUTING))
    assert not executor._renewed(
        context, executing, snapshot_of(executor, context, executing), {pair: 0.9}, "spoon")


def test_plans_keep_out_of_the_head_where_the_head_pose_input_has_it(parts):
    """The planner's head sphere stands where the connected ``head_pose`` puts the person's
    head (the loop's operators sit 46-52 mm from the scenario's head; a reach planned round
    the scenario's head passed the forearm 99.7 mm from theirs, a safety stop). Unconnected,
    or at the nominal head, the reach is planned; with the head over the pitcher it is
    refused; a non-finite head pose gives no plan and no motion."""
    from pydrake.math import RigidTransform

    from gaze_autonomy.autonomy.primitives import Plan, PrimitiveRequest, Refusal
    from gaze_autonomy.scene.scenario import head_sphere_centre_W, pose_matrix

    handles, poses, planner = parts
    scenario = planner.world.scenario
    X_WH0 = pose_matrix(scenario.head)
    executor, context = make(parts, "reach", "pitcher")
    state = executor.state(context)
    assert executor._snapshot(context, state, 0.0).p_W_head is None  # unconnected
    head = executor.GetInputPort("head_pose")
    head.FixValue(context, RigidTransform(X_WH0))
    snapshot = executor._snapshot(context, state, 0.0)
    np.testing.assert_allclose(snapshot.p_W_head, head_sphere_centre_W(scenario), atol=1e-12)
    request = PrimitiveRequest("reach", "pitcher")
    assert isinstance(planner.plan(snapshot, request), Plan)
    # The head moved so that its sphere's centre is 10 cm above the pitcher.
    p_target = poses[int(handles.object_body("pitcher").index())].translation() + [0, 0, 0.1]
    X_WH = X_WH0.copy()
    X_WH[:3, 3] += p_target - head_sphere_centre_W(scenario, X_WH0)
    head.FixValue(context, RigidTransform(X_WH))
    snapshot = executor._snapshot(context, state, 0.0)
    np.testing.assert_allclose(snapshot.p_W_head, p_target, atol=1e-9)
    refusal = planner.plan(snapshot, request)
    assert isinstance(refusal, Refusal), refusal
    X_bad = X_WH0.copy()
    X_bad[0, 3] = np.nan
    head.FixValue(context, RigidTransform(X_bad))
    still = arm(executor, context).copy()
    Simulator(executor, context).AdvanceTo(0.3)
    (record,) = executor.state(context).records
    assert record.outcome == "refused" and "head pose is not finite" in record.detail
    assert np.array_equal(arm(executor, context), still)
