"""The primitive planner: goals by IK, ruckig within limits and the tool-speed bound, and bad
requests refused with a reason and no motion. Planning only (no simulation)."""

import numpy as np
import pytest

from gaze_autonomy.autonomy import geometry as geo
from gaze_autonomy.autonomy.config import load_affordances
from gaze_autonomy.autonomy.primitives import (
    NO_SUBVERB_LEFT,
    Plan,
    PrimitivePlanner,
    PrimitiveRequest,
    Refusal,
    planned_outcome,
)
from gaze_autonomy.autonomy.trajectory import check_limits
from gaze_autonomy.autonomy.world import PlanningWorld
from gaze_autonomy.scene.scenario import load_scenario

MAX_TOOL_SPEED_M_S = 0.25


@pytest.fixture(scope="module")
def planner():
    world = PlanningWorld(load_scenario("powdered_drink"))
    return PrimitivePlanner(world, load_affordances())


def assert_within_limits(planner, snapshot, plan):
    """Every motion stage within the joint limits and the tool-speed bound (sampled)."""
    scene = planner.world.scene(plan.held)
    for stage in plan.stages:
        if stage.trajectory is None:
            continue
        assert check_limits(stage.trajectory, planner.limits) == [], stage.label
        _, q, v, _ = stage.trajectory.sample(0.01)
        assert scene.tool_speed_m_s(q, v).max() <= MAX_TOOL_SPEED_M_S + 1e-6, stage.label


def test_reach_spoon_then_move_it_into_the_mug_within_limits(planner):
    snapshot = planner.world.initial_snapshot()
    reach = planner.plan(snapshot, PrimitiveRequest("reach", "spoon"))
    assert isinstance(reach, Plan), reach
    assert [s.label for s in reach.stages] == ["transit", "approach", "close"]
    assert reach.stages[0].retargetable and not reach.stages[1].retargetable
    assert_within_limits(planner, snapshot, reach)
    # The approach ends with the gripper's grasp frame on the spoon's.
    scene = planner.world.posed(snapshot)
    X_WG = scene.X_WG(reach.stages[1].trajectory.final.q)
    X_WF = snapshot.object_poses_W["spoon"] @ geo.frame_in_object("spoon", "grasp")
    assert np.linalg.norm(X_WG[:3, 3] - X_WF[:3, 3]) <= 0.0015
    held = planned_outcome(planner.world, snapshot, reach)
    assert held.held == "spoon"
    move = planner.plan(held, PrimitiveRequest("move", "mug"))
    assert isinstance(move, Plan), move
    assert_within_limits(planner, held, move)
    # The bowl ends inside the mug, below its rim.
    after = planned_outcome(planner.world, held, move)
    bowl = (after.object_poses_W["spoon"] @ geo.frame_in_object("spoon", "bowl"))[:3, 3]
    X_WM = after.object_poses_W["mug"]
    p = np.linalg.inv(X_WM) @ np.append(bowl, 1)
    r, rim = geo.mouth("mug")
    assert np.hypot(p[0], p[1]) < r and 0 < p[2] < rim


def test_a_manipulation_starts_only_where_the_move_left_the_object(planner):
    """The recogniser names the next act's target before the move there is done ("scoop
    the coffee can" with the spoon still in the mug); each act is planned from where the
    object is, so it would have scooped the mug. Refused with a reason, no motion."""
    snapshot = planner.world.initial_snapshot()
    holding = planned_outcome(planner.world, snapshot,
                              planner.plan(snapshot, PrimitiveRequest("reach", "spoon")))
    for subverb in ("stir", "scoop"):  # (a drop needs a loaded spoon first)
        early = planner.plan(holding, PrimitiveRequest("manipulate", "mug", subverb=subverb))
        assert isinstance(early, Refusal), subverb
        assert "bowl is not in the mug" in early.reason, early.reason
        # ... and the executor's ``move_before_manipulate`` asks for the move instead.
        request = PrimitiveRequest("manipulate", "mug", subverb=subverb)
        assert planner.move_comes_first(holding, request)
    # Not for a pair without a move (the spoon has no move onto the table) or a reach.
    assert not planner.move_comes_first(holding, PrimitiveRequest("manipulate", "table"))
    assert not planner.move_comes_first(holding, PrimitiveRequest("reach", "mug"))
    moved = planned_outcome(planner.world, holding,
                            planner.plan(holding, PrimitiveRequest("move", "mug")))
    assert not planner.move_comes_first(moved, PrimitiveRequest("manipulate", "mug",
                                                                subverb="stir"))
    stir = planner.plan(moved, PrimitiveRequest("manipulate", "mug", subverb="stir"))
    assert isinstance(stir, Plan), stir.reason
    # In the mug, not in the pitcher.
    other = planner.plan(moved, PrimitiveRequest("manipulate", "pitcher", subverb="stir"))
    assert isinstance(other, Refusal) and "not in the pitcher" in other.reason


def test_a_spoon_drops_only_what_it_scooped(planner):
    """Stir and scoop with an empty spoon, drop with a loaded one (the affordance table's
    'loaded' / 'empty'); the load follows the executor's records (``held_load``) and the
    dry run (``planned_outcome``). A recogniser firing "manipulate the mug" again after the
    drop had the spoon drop nothing, and a second scoop fired with the spoon full."""
    from gaze_autonomy.autonomy.executor import PrimitiveRecord
    from gaze_autonomy.autonomy.primitives import held_load

    snapshot = planner.world.initial_snapshot()
    X_WL = snapshot.object_poses_W["pitcher_lid"].copy()
    X_WL[:3, 3] = (0.45, 0.25, planner.table_z)  # the lid off, on the table
    snapshot.object_poses_W = {**snapshot.object_poses_W, "pitcher_lid": X_WL}
    holding = planned_outcome(planner.world, snapshot,
                              planner.plan(snapshot, PrimitiveRequest("reach", "spoon")))
    in_pitcher = planned_outcome(planner.world, holding,
                                 planner.plan(holding, PrimitiveRequest("move", "pitcher")))
    assert in_pitcher.held_load == ""
    drop = planner.plan(in_pitcher, PrimitiveRequest("manipulate", "pitcher", subverb="drop"))
    assert isinstance(drop, Refusal) and "the spoon empty" in drop.reason
    scoop = planner.plan(in_pitcher, PrimitiveRequest("manipulate", "pitcher", subverb="scoop"))
    assert isinstance(scoop, Plan), scoop.reason
    loaded = planned_outcome(planner.world, in_pitcher, scoop)
    assert loaded.held_load == "pitcher"
    again = planner.plan(loaded, PrimitiveRequest("manipulate", "pitcher"))
    assert isinstance(again, Plan) and again.subverb == "drop"  # the only one that fits
    refused = planner.plan(loaded, PrimitiveRequest("manipulate", "pitcher", subverb="scoop"))
    assert isinstance(refused, Refusal) and "carries what it scooped" in refused.reason
    # The dry run keeps the load of a spoon set down and grasped again, as the executor does.
    gaze = (0.35, -0.25, planner.table_z)
    put = planned_outcome(planner.world, loaded, planner.plan(
        loaded, PrimitiveRequest("set_down", "table", gaze_point_W=gaze)))
    assert put.held == "" and put.held_load == "" and put.loads == {"spoon": "pitcher"}
    regrasp = planner.plan(put, PrimitiveRequest("reach", "spoon"))
    assert isinstance(regrasp, Plan), regrasp.reason
    again_held = planned_outcome(planner.world, put, regrasp)
    assert again_held.held_load == "pitcher" and again_held.loads == {}

    def record(verb, subverb="", held="spoon", met=True, outcome="done"):
        return PrimitiveRecord(verb, "pitcher", subverb, held, outcome, met, "")

    records = [record("reach", held=""), record("move"), record("manipulate", "stir")]
    assert held_load(records, "spoon") == ""
    records.append(record("manipulate", "scoop"))
    assert held_load(records, "spoon") == "pitcher"
    assert held_load(records + [record("manipulate", "drop", outcome="aborted")],
                     "spoon") == "pitcher"
    assert held_load(records + [record("manipulate", "drop")], "spoon") == ""
    # Set down and grasped again, it keeps it (the simulation moves no contents).
    assert held_load(records + [record("set_down"), record("reach", held="")],
                     "spoon") == "pitcher"
    assert held_load(records[:-1] + [record("manipulate", "scoop", met=False)], "spoon") == ""
    assert held_load(records, "") == ""


@pytest.mark.parametrize(("verb", "target", "held", "match"), [
    ("reach", "cup", "", "target 'cup' is not in the scene"),
    ("reach", "table", "", "cannot be grasped"),
    ("fly", "mug", "", "verb 'fly' is unknown"),
    ("move", "mug", "", "nothing is held"),
    ("reach", "mug", "spoon", "already holds 'spoon'"),
    ("manipulate", "spoon", "pitcher_lid", "not in the affordance table"),
    ("move", "spoon", "pitcher_lid", "not in the affordance table"),
])
def test_disallowed_requests_are_refused_with_a_reason(planner, verb, target, held, match):
    snapshot = planner.world.initial_snapshot()
    if held:
        snapshot.held = held
        snapshot.X_GO = np.eye(4)
    result = planner.plan(snapshot, PrimitiveRequest(verb, target))
    assert isinstance(result, Refusal)
    assert match in result.reason


def test_an_unreachable_goal_is_refused_with_the_ik_reason(planner):
    snapshot = planner.world.initial_snapshot()
    far = snapshot.object_poses_W["spoon"].copy()
    far[:3, 3] = (1.15, 0.38, 0.75)  # the table's far corner, beyond the arm's reach
    snapshot.object_poses_W = {**snapshot.object_poses_W, "spoon": far}
    result = planner.plan(snapshot, PrimitiveRequest("reach", "spoon"))
    assert isinstance(result, Refusal)
    assert "no IK solution" in result.reason
    assert result.ik_attempts > 1  # several seeds were tried


def test_set_down_needs_a_gaze_point_on_the_table(planner):
    snapshot = planner.world.initial_snapshot()
    reach = planner.plan(snapshot, PrimitiveRequest("reach", "spoon"))
    held = planned_outcome(planner.world, snapshot, reach)
    for gaze, match in [((2.0, 0.0, 0.75), "off the table top"), (None, "no gaze point"),
                        ((np.nan, 0.0, 0.75), "no gaze point")]:
        result = planner.plan(held, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
        assert isinstance(result, Refusal) and match in result.reason


def test_subverbs_come_from_the_affordance_table_and_the_state(planner):
    snapshot = planner.world.initial_snapshot()
    reach = planner.plan(snapshot, PrimitiveRequest("reach", "pitcher_lid"))
    holding = planned_outcome(planner.world, snapshot, reach)
    # The lid is on the pitcher: open fits, close does not.
    opened = planner.plan(holding, PrimitiveRequest("manipulate", "pitcher"))
    assert isinstance(opened, Plan) and opened.subverb == "open"
    closing = planner.plan(holding, PrimitiveRequest("manipulate", "pitcher", subverb="close"))
    assert isinstance(closing, Refusal) and "on its seat" in closing.reason
    wrong = planner.plan(holding, PrimitiveRequest("manipulate", "pitcher", subverb="stir"))
    assert isinstance(wrong, Refusal) and "not allowed" in wrong.reason
    assert_within_limits(planner, holding, opened)
    # Moved "to the pitcher" from its seat the lid would come off: that is the open, refused
    # as a move (the recogniser's "move coffee_can" had lifted a lid off with no open done).
    moved = planner.plan(holding, PrimitiveRequest("move", "pitcher"))
    assert isinstance(moved, Refusal) and "on its seat already" in moved.reason
    off = planned_outcome(planner.world, holding, opened)
    assert isinstance(planner.plan(off, PrimitiveRequest("move", "pitcher")), Plan)


def test_a_recipe_hint_passes_over_what_the_world_already_shows(planner):
    """The loop's hint is the recipe's remaining manipulations of the pair ("open,close"):
    the recogniser had the lid carried to above its seat (a move) before any open was done,
    so the recipe still began with "open", and the close at the end was refused for ever
    ("the pitcher_lid is off its seat"). An entry already achieved is passed over; a blocked
    one (a drop with an empty spoon) is refused, not replaced by the next."""
    snapshot = planner.world.initial_snapshot()
    holding = planned_outcome(planner.world, snapshot,
                              planner.plan(snapshot, PrimitiveRequest("reach", "pitcher_lid")))
    opened = planner.plan(holding, PrimitiveRequest("manipulate", "pitcher", "open,close"))
    assert isinstance(opened, Plan) and opened.subverb == "open"  # seated: open it
    off = planned_outcome(planner.world, holding, opened)
    closing = planner.plan(off, PrimitiveRequest("manipulate", "pitcher", "open,close"))
    assert isinstance(closing, Plan) and closing.subverb == "close"
    alone = planner.plan(off, PrimitiveRequest("manipulate", "pitcher", "open"))
    assert isinstance(alone, Refusal) and "off its seat" in alone.reason
    # The recipe has none of the pair left: refused (a fifth stir after the recipe's).
    spent = planner.plan(off, PrimitiveRequest("manipulate", "pitcher", NO_SUBVERB_LEFT))
    assert isinstance(spent, Refusal) and "no manipulation of it left" in spent.reason


@pytest.mark.parametrize("verb, target, held, refused", [
    ("reach", "spoon", "", ""),
    ("reach", "spoon", "pitcher_lid", "already holds"),
    ("reach", "table", "", "cannot be grasped"),
    ("move", "mug", "", "nothing is held"),
    ("move", "mug", "spoon", ""),
    ("move", "sponge", "spoon", "not in the affordance table"),
    ("manipulate", "mug", "spoon", ""),
    ("manipulate", "mug", "pitcher_lid", "not in the affordance table"),
    ("set_down", "table", "spoon", ""),
    ("set_down", "mug", "spoon", "table only"),
    ("set_down", "spoon", "spoon", "the held object"),
])
def test_affordance_refusal_is_the_planners_rule(verb, target, held, refused):
    """``AffordanceTable.refusal``: the executor's trigger (``allowable_only``) and the
    planner's request check are one rule."""
    reason = load_affordances().refusal(verb, target, held)
    assert (refused in reason) if refused else reason == ""


def test_reach_transit_goes_over_a_tall_object_in_the_way(planner):
    """The closed loop's dwell run: the pitcher's lid set down behind the pitcher, the gripper
    8 cm back from the lid's grasp frame (where the set-down's retreat leaves it), then reach
    the spoon. The direct line runs through the 24 cm pitcher and 12 cm up is not enough (the
    fingers grazed its rim between the vias: 'the path passes 9.9 mm into something'); the
    transit goes over the pitcher's top instead."""
    from gaze_autonomy.autonomy.ik import GRIPPER, pose_goal, solve_ik

    snapshot = planner.world.initial_snapshot()
    X_WL = snapshot.object_poses_W["pitcher_lid"].copy()
    X_WL[:3, 3] = (0.39, -0.12, planner.table_z)
    snapshot.object_poses_W = {**snapshot.object_poses_W, "pitcher_lid": X_WL}
    scene = planner.world.posed(snapshot)
    X_back = X_WL @ geo.frame_in_object("pitcher_lid", "grasp") @ geo.X(p=(0, 0, -0.08))
    arm = solve_ik(scene, pose_goal("retreat", GRIPPER, X_back, min_distance_m=0.0),
                   np.vstack([snapshot.q]))
    assert arm.success, arm.reason
    snapshot.q = arm.q
    scene = planner.world.posed(snapshot)
    X_WP = snapshot.object_poses_W["pitcher"]
    top = geo.highest_z("pitcher", X_WP)
    assert scene.X_WG()[2, 3] + 0.12 < top + 0.02  # the old detour stays below the rim

    reach = planner.plan(snapshot, PrimitiveRequest("reach", "spoon"))
    assert isinstance(reach, Plan), reach.reason
    assert_within_limits(planner, snapshot, reach)
    _, q, _, _ = reach.stages[0].trajectory.sample(0.05)
    z = [scene.X_WG(qk)[2, 3] for qk in q]
    assert max(z) >= top + 0.05
    assert reach.min_clearance_m >= 0.0


@pytest.mark.parametrize("depth_m", [0.006, 0.012])
def test_the_executors_scoop_in_the_coffee_can_is_seen_as_a_scoop(monkeypatch, depth_m):
    """In the closed loop the spoon sits in the gripper so that the coffee can's rim leaves
    room for the shallowest dip only (6 mm; 12 and 20 mm: 'clearance -1.7 mm'); that scoop
    came back up 8 mm and the operator, watching for a dip and lift, never saw it done (the
    loop waited its 30 s patience, twice an instant coffee). The scoop now ends with the bowl
    SCOOP_RISE_M above where it dipped in, still inside the can, and a person sees it. (In
    this dry run the spoon is where the nominal grasp puts it: 6 and 12 mm fit, 20 mm passes
    the gripper 1 mm into the rim.)"""
    from gaze_autonomy.autonomy import primitives
    from gaze_autonomy.autonomy.primitives import SCOOP_RISE_M
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import Progress, WorldView, primitive_done
    from gaze_autonomy.transforms import matrix_to_quat

    planner = PrimitivePlanner(PlanningWorld(load_scenario("instant_coffee")), load_affordances())
    snapshot = planner.world.initial_snapshot()
    X_WL = snapshot.object_poses_W["coffee_can_lid"].copy()
    X_WL[:3, 3] = (0.45, 0.25, planner.table_z)  # the lid off, on the table
    snapshot.object_poses_W = {**snapshot.object_poses_W, "coffee_can_lid": X_WL}
    for request in (PrimitiveRequest("reach", "spoon"), PrimitiveRequest("move", "coffee_can")):
        plan = planner.plan(snapshot, request)
        assert isinstance(plan, Plan), plan.reason
        snapshot = planned_outcome(planner.world, snapshot, plan)
    monkeypatch.setattr(primitives, "SCOOP_DEPTHS_M", (depth_m,))
    scoop = planner.plan(snapshot, PrimitiveRequest("manipulate", "coffee_can"))
    assert isinstance(scoop, Plan) and scoop.subverb == "scoop", scoop
    assert scoop.post.params["depth_m"] == depth_m
    assert_within_limits(planner, snapshot, scoop)

    scene = planner.world.scene("spoon")
    names = tuple(snapshot.object_poses_W)
    i_spoon = names.index("spoon")
    prim = Primitive(verb="manipulate", target="coffee_can", held="spoon", subverb="scoop")
    progress, previous, seen, bowl_z = Progress(), None, None, []
    _, q, _, _ = scoop.stages[0].trajectory.sample(1 / 60)
    q = np.vstack([q, np.repeat(q[-1:], 30, axis=0)])  # and at rest for 0.5 s
    for k, qk in enumerate(q):
        X_WG = scene.X_WG(qk)
        poses = {**snapshot.object_poses_W, "spoon": X_WG @ snapshot.X_GO}
        bowl_z.append((poses["spoon"] @ geo.frame_in_object("spoon", "bowl"))[2, 3])
        p = np.array([poses[n][:3, 3] for n in names])
        quats = np.array([matrix_to_quat(poses[n][:3, :3]) for n in names])
        view = WorldView(k / 60, names, p, quats, X_WG[:3, 3], matrix_to_quat(X_WG[:3, :3]),
                         held=i_spoon)
        done, progress = primitive_done(prim, None, view, previous, progress, planner.table_z)
        if done and seen is None:
            seen = k / 60
        previous = view
    assert bowl_z[-1] >= bowl_z[0] + SCOOP_RISE_M - 0.002  # lifted out of the contents ...
    _, rim = geo.mouth("coffee_can")
    assert bowl_z[-1] < snapshot.object_poses_W["coffee_can"][2, 3] + rim  # ... still inside
    assert seen is not None, f"not seen: {progress}"


def test_the_reach_sphere_holds_every_grasp_frame_pose():
    from gaze_autonomy.autonomy import kinematics

    chain = PlanningWorld(load_scenario("powdered_drink")).scene("").chain
    centre, radius, _ = kinematics.reach_sphere(chain)
    q = np.random.default_rng(0).uniform(-np.pi, np.pi, (5000, 7))
    G = kinematics.grasp_poses(chain, q)[:, :3, 3]
    d = np.linalg.norm(G - centre, axis=1)
    assert d.max() <= radius + 1e-9
    assert d.max() > radius - 0.03  # and it is a tight bound (Gen3: 0.90 m + the gripper)
    centre, radius, p_G = kinematics.reach_sphere(chain, "wrist")
    X_WG = kinematics.grasp_poses(chain, q)
    wrist = X_WG[:, :3, :3] @ p_G + X_WG[:, :3, 3]
    assert np.linalg.norm(wrist - centre, axis=1).max() <= radius + 1e-9
    X_WF, _ = kinematics.link_poses(chain, q)
    assert np.allclose(wrist, X_WF[:, 6, :3, 3], atol=1e-9)  # p_G is joint 7's origin


@pytest.fixture(scope="module")
def cap_lifted():
    """The cleaning sponge's planner, and the world after the spray bottle's cap is reached,
    unscrewed and lifted off (a dry run)."""
    planner = PrimitivePlanner(PlanningWorld(load_scenario("cleaning_sponge")),
                               load_affordances())
    snapshot = planner.world.initial_snapshot()
    for request in (PrimitiveRequest("reach", "spray_bottle_cap"),
                    PrimitiveRequest("manipulate", "spray_bottle", "unscrew"),
                    PrimitiveRequest("manipulate", "spray_bottle", "lift")):
        plan = planner.plan(snapshot, request)
        assert isinstance(plan, Plan), plan.reason
        snapshot = planned_outcome(planner.world, snapshot, plan)
    return planner, snapshot


def test_a_lid_held_on_its_seat_is_lifted_straight_off_before_it_is_set_down(cap_lifted):
    """The closed loop's cleaning sponge: a wrong reach grasped the cap screwed on the bottle
    and the set-down carried it off at once (its dip tube through the bottle's neck; joint 7
    0.083 rad behind its command, a monitored stop). A set-down of a lid on its seat lifts it
    straight off first (the lift's path), then sets it down on the table."""
    planner, _ = cap_lifted
    start = planner.world.initial_snapshot()
    grasped = planned_outcome(planner.world, start, planner.plan(
        start, PrimitiveRequest("reach", "spray_bottle_cap")))
    assert grasped.held == "spray_bottle_cap"
    assert planner._seated(grasped, "spray_bottle_cap", "spray_bottle")
    gaze = np.array([0.5, 0.2, planner.table_z])
    plan = planner.plan(grasped, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
    assert isinstance(plan, Plan), plan.reason
    assert plan.stages[0].label == "lift off" and plan.post.kind == "placed"
    scene = planner.world.posed(grasped)
    _, q, _, _ = plan.stages[0].trajectory.sample(0.02)
    p_cap = np.array([scene.X_WO("spray_bottle_cap", qk)[:3, 3] for qk in q])
    assert np.abs(p_cap[:, :2] - p_cap[0, :2]).max() < 0.003  # straight up
    assert p_cap[-1, 2] - p_cap[0, 2] > 0.04
    after = planned_outcome(planner.world, grasped, plan)
    assert after.held == "" and not planner._seated(after, "spray_bottle_cap", "spray_bottle")


def test_a_gaze_point_beyond_reach_sets_down_at_the_nearest_spot_within_it(cap_lifted):
    """The closed loop's cleaning sponge: the ray past the small lifted cap met the table's
    far end (1.1 m from the arm's shoulder), every spot near it was out of reach, and 96 IK
    failures took a minute before the refusal. The candidates are the free spots within
    reach nearest the gaze point (``kinematics.reach_sphere``)."""
    planner, snapshot = cap_lifted
    gaze = np.array([0.965, 0.013, planner.table_z])
    c, r = planner._reach_disc(snapshot, "spray_bottle_cap")
    assert np.linalg.norm(gaze[:2] - c) > r  # beyond reach for certain
    result = planner.plan(snapshot, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
    assert isinstance(result, Plan), result.reason
    spot = result.post.params["spot_W"]
    assert np.linalg.norm(spot - c) <= r
    assert np.linalg.norm(spot - gaze[:2]) < np.linalg.norm(gaze[:2] - c) - r + 0.15


def test_a_set_down_leaves_the_object_where_it_can_be_grasped_again(cap_lifted, monkeypatch):
    """The closed loop's cleaning sponge (recogniser, seed 0): the cap was set down turned
    where no pre-grasp orientation could be met, and every later reach for it was refused.
    A spot is taken only where a pre-grasp of the object let go there has an IK solution
    with the hand empty: the cap set down is reached again; a spot where it could not be
    is refused."""
    planner, snapshot = cap_lifted
    gaze = np.array([0.45, 0.25, planner.table_z])
    request = PrimitiveRequest("set_down", "table", gaze_point_W=gaze)
    first = planner.plan(snapshot, request)
    assert isinstance(first, Plan), first.reason
    down = planned_outcome(planner.world, snapshot, first)
    again = planner.plan(down, PrimitiveRequest("reach", "spray_bottle_cap"))
    assert isinstance(again, Plan), again.reason
    # Where it lies, it is graspable; 1.5 m out, beyond the arm's reach, it is not.
    X_cap = down.object_poses_W["spray_bottle_cap"]
    assert planner._graspable_at(snapshot, "spray_bottle_cap", X_cap, down.q)
    far = X_cap.copy()
    far[:2, 3] += (1.5, 0.0)
    assert not planner._graspable_at(snapshot, "spray_bottle_cap", far, down.q)
    # Where the loop left it (tests/data/cleaning_sponge_cap_unreachable.json, 55 s after
    # the cap's set-down, once the spray bottle had been set down in its way in: next test)
    # the check says what the reach finds: no pre-grasp, refused.
    stuck = _loop_state("cleaning_sponge_cap_unreachable.json")
    assert not planner._graspable_at(stuck, "spray_bottle_cap",
                                     stuck.object_poses_W["spray_bottle_cap"], stuck.q)
    assert isinstance(planner.plan(stuck, PrimitiveRequest("reach", "spray_bottle_cap")),
                      Refusal)
    # A spot where it could not be grasped again is no spot: the set-down that took it is
    # refused there, with the reason.
    spot = first.post.params["spot_W"]
    yaw = float(np.arctan2(X_cap[1, 0], X_cap[0, 0]))
    monkeypatch.setattr(planner, "_free_spots", lambda *args: [(spot, yaw)])
    monkeypatch.setattr(type(planner), "_graspable_at", lambda *args: False)
    refused = planner.plan(snapshot, request)
    assert isinstance(refused, Refusal)
    assert "could not be grasped again there" in refused.reason, refused.reason


def test_a_set_down_leaves_the_last_way_in_to_another_objects_grasp_free(cap_lifted):
    """The closed loop's cleaning sponge (recogniser, seed 0, 92 s): the spray bottle was set
    down between the robot and the cap lying on the table, on the way in to the cap's only
    (side) grasp, and every later reach for the cap was refused (95 vetoed triggers, the run
    stalled at the cap). Spots on the last way in to another object's grasp are not free: the
    bottle goes elsewhere near the gaze point, and the cap is reached afterwards."""
    import json
    from pathlib import Path

    planner, _ = cap_lifted
    state = _loop_state("cleaning_sponge_bottle_set_down_by_cap.json")
    gaze = np.array(json.loads((Path(__file__).parent / "data" /
                                "cleaning_sponge_bottle_set_down_by_cap.json").read_text())
                    ["gaze_point_W"])
    # Where it had been set down (0.399, 0.005) is on the cap's way in.
    ways = planner._grasp_corridors(state, "spray_bottle")["spray_bottle_cap"]
    assert len(ways) == 1
    assert geo.polygon_distances(np.array([[0.399, 0.005]]), ways[0])[0] == 0.0
    plan = planner.plan(state, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
    assert isinstance(plan, Plan), plan.reason
    spot = plan.post.params["spot_W"]
    assert np.linalg.norm(spot - gaze[:2]) < 0.15
    after = planned_outcome(planner.world, state, plan)
    reach = planner.plan(after, PrimitiveRequest("reach", "spray_bottle_cap"))
    assert isinstance(reach, Plan), reach.reason


def test_a_set_down_keeps_off_the_only_way_in_the_arm_can_take(cap_lifted):
    """The closed loop's cleaning sponge (recogniser, operator seed 7, 32 s): the cap was set
    down across the way in to the spray bottle's near grasp, and every later reach for the
    bottle was refused (the gripper's coupling 5 mm into the cap). The bottle's far grasp,
    which the arm cannot come in by, had counted as a way in left free. Only ways in the
    empty gripper can take count: the cap goes elsewhere, and the bottle is reached after."""
    import json
    from pathlib import Path

    planner, _ = cap_lifted
    name = "cleaning_sponge_cap_set_down_across_bottle.json"
    state = _loop_state(name)
    gaze = np.array(json.loads((Path(__file__).parent / "data" / name).read_text())
                    ["gaze_point_W"])
    assert planner._ways_in(state, "spray_bottle_cap")["spray_bottle"] == ["grasp"]
    way = planner._grasp_corridors(state, "spray_bottle_cap")["spray_bottle"]
    # Where it had been set down (0.321, -0.113) is on that way in.
    assert geo.polygon_distances(np.array([[0.321, -0.113]]), way[0])[0] == 0.0
    plan = planner.plan(state, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
    assert isinstance(plan, Plan), plan.reason
    assert geo.polygon_distances(plan.post.params["spot_W"][None], way[0])[0] > 0.0
    after = planned_outcome(planner.world, state, plan)
    reach = planner.plan(after, PrimitiveRequest("reach", "spray_bottle"))
    assert isinstance(reach, Plan), reach.reason


def test_a_grasp_the_strict_tolerance_misses_is_met_within_the_loose_one(cap_lifted):
    """The closed loop's cleaning sponge (intent, operator seed 9): the cap's unscrew turned the
    spray bottle 12.7° and its grasp could be met 3.15° off at best; every reach for it was
    refused by 2.7 mrad over GRASP_TOL_RAD. Where no approach meets the strict tolerance, the
    grasp within GRASP_LOOSE_TOL_RAD is planned."""
    import json
    from pathlib import Path

    from gaze_autonomy.autonomy.primitives import GRASP_LOOSE_TOL_RAD, GRASP_TOL_RAD

    planner, _ = cap_lifted
    name = "cleaning_sponge_cap_set_down_bottle_turned.json"
    state = _loop_state(name)
    assert np.degrees(abs(geo.yaw_rad(state.object_poses_W["spray_bottle"]))) > 12.0
    gaze = np.array(json.loads((Path(__file__).parent / "data" / name).read_text())
                    ["gaze_point_W"])
    set_down = planner.plan(state, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
    assert isinstance(set_down, Plan), set_down.reason
    after = planned_outcome(planner.world, state, set_down)
    reach = planner.plan(after, PrimitiveRequest("reach", "spray_bottle"))
    assert isinstance(reach, Plan), reach.reason
    q = reach.stages[1].trajectory.final.q  # the approach's end: the grasp
    scene = planner.world.scene("")
    X_WG = scene.X_WG(q)
    X_WF = after.object_poses_W["spray_bottle"] @ geo.frame_in_object("spray_bottle", "grasp")
    R = X_WF[:3, :3].T @ X_WG[:3, :3]
    angle = np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))
    assert GRASP_TOL_RAD < angle <= GRASP_LOOSE_TOL_RAD + 1e-6


def test_a_reach_from_a_wound_wrist_unwinds_it_where_home_is_no_way(cap_lifted):
    """The closed loop's cleaning sponge (intent, operator seed 4, 120 s) after the spray
    bottle's set-down: joint 5 at 5.44 rad, no line to the cap's pre-grasp without a branch
    jump, and from home the line passed the upper arm into the person's head keep-out; the
    reach was refused every time and the run stalled. The wrist turns back a whole turn in
    place, high over the table, and the line goes on from there."""
    planner, _ = cap_lifted
    wound = _loop_state("cleaning_sponge_cap_reach_wrist_wound.json")
    plan = planner.plan(wound, PrimitiveRequest("reach", "spray_bottle_cap"))
    assert isinstance(plan, Plan), plan.reason
    transit = plan.stages[0].trajectory
    ends = np.array([seg.at_time(seg.duration)[0] for seg in transit.segments])
    assert not any(np.allclose(q, planner.q_home, atol=1e-6) for q in ends)
    # One segment turns joint 5 a whole turn back; the gripper ends where it began.
    starts = np.vstack([wound.q, ends[:-1]])
    turned = np.flatnonzero(np.abs(np.abs(ends[:, 4] - starts[:, 4]) - 2 * np.pi) < 1e-6)
    assert len(turned) == 1 and abs(ends[turned[0], 4]) < np.pi
    scene = planner.world.scene("")
    k = turned[0]
    assert np.allclose(scene.X_WG(starts[k]), scene.X_WG(ends[k]), atol=1e-6)
    assert check_limits(transit, planner.limits) == []
    assert planned_outcome(planner.world, wound, plan).held == "spray_bottle_cap"


def test_the_screw_after_the_insert_is_done_on_the_seat_and_the_insert_is_not(cap_lifted):
    """``on_seat_now`` (the executor renews a spent "manipulate spray_bottle" by it): after
    the insert the cap is seated and the screw is done there; with the cap lifted off the
    next act is the insert, which is not done on the seat."""
    planner, lifted = cap_lifted
    hint = "spray_bottle=insert,screw;mug=none;sponge=none"
    request = PrimitiveRequest("manipulate", "spray_bottle", hint)
    assert not planner.on_seat_now(lifted, request)
    insert = planner.plan(lifted, request)
    assert isinstance(insert, Plan) and insert.subverb == "insert", insert
    seated = planned_outcome(planner.world, lifted, insert)
    assert planner.subverb_now(seated, request) == "screw"
    assert planner.on_seat_now(seated, request)
    assert not planner.on_seat_now(seated, PrimitiveRequest("manipulate", "mug", hint))
    assert not planner.on_seat_now(seated, PrimitiveRequest("move", "spray_bottle", hint))


def test_a_screw_with_the_cap_off_its_seat_inserts_it_first(cap_lifted):
    """The recipe's "screw" needs the cap inserted: a wrong trigger had done the insert early,
    the cap was set down off the bottle again, and the screw was refused for ever ("the
    spray_bottle_cap is off its seat"). With the cap off its seat the hint "screw" gives the
    insert; seated, the screw."""
    planner, snapshot = cap_lifted
    insert = planner.plan(snapshot, PrimitiveRequest("manipulate", "spray_bottle", "screw"))
    assert isinstance(insert, Plan) and insert.subverb == "insert", insert
    seated = planned_outcome(planner.world, snapshot, insert)
    screw = planner.plan(seated, PrimitiveRequest("manipulate", "spray_bottle", "screw"))
    assert isinstance(screw, Plan) and screw.subverb == "screw", screw


def test_a_set_down_keeps_the_wrist_off_full_stretch():
    """Set down at full stretch (the wrist 5.8 cm inside its reach sphere, the spray bottle
    0.78 m out), the station's controller went unstable as the bottle met the table. A far
    gaze point gives the nearest spot with joint 7's origin SET_DOWN_REACH_MARGIN_M inside."""
    from gaze_autonomy.autonomy.primitives import SET_DOWN_REACH_MARGIN_M

    planner = PrimitivePlanner(PlanningWorld(load_scenario("cleaning_sponge")),
                               load_affordances())
    snapshot = planner.world.initial_snapshot()
    holding = planned_outcome(planner.world, snapshot,
                              planner.plan(snapshot, PrimitiveRequest("reach", "spray_bottle")))
    assert holding.held == "spray_bottle"
    gaze = (0.78, 0.025, planner.table_z)
    plan = planner.plan(holding, PrimitiveRequest("set_down", "table", gaze_point_W=gaze))
    assert isinstance(plan, Plan), plan.reason
    put = planned_outcome(planner.world, holding, plan)
    scene = planner.world.scene("spray_bottle")
    wrist = scene.X_WG(plan.stages[2].trajectory.final.q) @ np.append(planner.p_G_wrist, 1.0)
    inside = planner.reach_radius_m - np.linalg.norm(wrist[:3] - planner.reach_centre_W)
    # (the goal's tilt tolerance lets the wrist sit ~17 mm off the margin; 44 mm without it)
    assert inside >= SET_DOWN_REACH_MARGIN_M - 0.02, inside
    assert np.linalg.norm(put.object_poses_W["spray_bottle"][:2, 3] - gaze[:2]) < 0.3


@pytest.mark.parametrize("spoon_yaw_deg", [45, 90])
def test_a_loaded_spoon_goes_into_the_mug_where_it_can_drop(planner, spoon_yaw_deg):
    """A spoon set down and grasped again, turned 45-135° from where it began, went into the
    mug where no roll of the drop could be reached (refused 11 times in closed loop): a loaded
    spoon's move goal is one from which the drop's roll can be reached, either way round."""
    import dataclasses

    snapshot = planner.world.initial_snapshot()
    X = snapshot.object_poses_W["spoon"].copy()
    X[:3, :3] = geo.Rz(np.deg2rad(spoon_yaw_deg)) @ X[:3, :3]
    snapshot = dataclasses.replace(snapshot,
                                   object_poses_W={**snapshot.object_poses_W, "spoon": X})
    holding = dataclasses.replace(planned_outcome(
        planner.world, snapshot, planner.plan(snapshot, PrimitiveRequest("reach", "spoon"))),
        held_load="pitcher")
    move = planner.plan(holding, PrimitiveRequest("move", "mug"))
    assert isinstance(move, Plan), move.reason
    drop = planner.plan(planned_outcome(planner.world, holding, move),
                        PrimitiveRequest("manipulate", "mug", "drop"))
    assert isinstance(drop, Plan) and drop.subverb == "drop", drop


def _loop_state(name):
    """A WorldSnapshot saved from a closed-loop run (tests/data/NAME)."""
    import json
    from pathlib import Path

    from gaze_autonomy.autonomy.world import WorldSnapshot

    d = json.loads((Path(__file__).parent / "data" / name).read_text())
    return WorldSnapshot(
        q=np.array(d["q"]), held=d["held"],
        X_GO=None if d["X_GO"] is None else np.array(d["X_GO"]),
        gripper_width_m=d["gripper_width_m"], v=np.array(d.get("v", np.zeros(7))),
        object_poses_W={k: np.array(v) for k, v in d["object_poses_W"].items()},
        p_W_head=None if d.get("p_W_head") is None else np.array(d["p_W_head"]))


def _refused_then_moved(planner, state, manipulation, reason, target):
    """From ``state``: ``manipulation`` (subverb, target) is refused with ``reason`` in its
    text, and a move to ``target`` plans; the world after that move."""
    subverb, on = manipulation
    refused = planner.plan(state, PrimitiveRequest("manipulate", on, subverb))
    assert isinstance(refused, Refusal) and reason in refused.reason, refused
    move = planner.plan(state, PrimitiveRequest("move", target))
    assert isinstance(move, Plan), move.reason
    return planned_outcome(planner.world, state, move)


def test_a_lid_goes_over_its_seat_where_its_seating_can_be_followed(cap_lifted):
    """The closed loop's cleaning sponge carried the cap over the bottle with the elbow at its
    limit (joint 4 at -2.56 of ±2.57 rad, tests/data/cleaning_sponge_cap_over_bottle.json).
    The insert's sixth IK point could only be reached on another branch (joint 1 turning
    4.4 rad between points 5 mm apart); the line is refused as such, not followed into the
    bottle ("the path passes 68.9 mm into something"), and the move over the seat takes a goal
    from which the insert and the screw can be followed."""
    from gaze_autonomy.autonomy.primitives import CHAIN_MAX_STEP_RAD

    planner, _ = cap_lifted
    over = _refused_then_moved(planner, _loop_state("cleaning_sponge_cap_over_bottle.json"),
                               ("insert", "spray_bottle"), "another branch", "spray_bottle")
    assert abs(over.q[3]) < 2.4  # the elbow off its limit
    for subverb in ("insert", "screw"):
        plan = planner.plan(over, PrimitiveRequest("manipulate", "spray_bottle", subverb))
        assert isinstance(plan, Plan) and plan.subverb == subverb, plan
        for stage in plan.stages:
            if stage.trajectory is not None:
                _, q, _, _ = stage.trajectory.sample(0.01)  # a 3 cm lowering, a 40° twist
                assert np.abs(q - q[0]).max() < CHAIN_MAX_STEP_RAD, stage.label
        over = planned_outcome(planner.world, over, plan)
    assert planner._seated(over, "spray_bottle_cap", "spray_bottle")


def test_a_line_is_refused_where_a_point_jumps_branch_but_an_empty_wrist_may_unwind(
        planner, monkeypatch):
    """_ik_chain on scripted IK answers: a point 4.4 rad from the one before on joint 1 (the
    cap's insert solved from the home seed) refuses the line; joint 7 (continuous, ±2π) at the
    end of its range turning 5.87 rad, a whole turn less 0.41 rad, is an unwinding an empty
    gripper may do in a transit (the closed loop's reach of the spray bottle), not holding."""
    from types import SimpleNamespace

    from gaze_autonomy.autonomy.primitives import _Refuse

    def chain(steps, held):
        qs = iter(np.cumsum(np.vstack([np.zeros(7), *steps]), axis=0)[1:])
        monkeypatch.setattr(planner, "_ik", lambda *a, **k: SimpleNamespace(q=next(qs)))
        goals = [SimpleNamespace(name=f"line {k}") for k in range(len(steps))]
        return planner._ik_chain(SimpleNamespace(held=held), goals, np.zeros(7))

    small = np.full(7, 0.05)
    jump = np.array([4.4, 0, 0, 0, 0, 0, 0])
    unwind = np.array([0, 0, 0, 0, 0, 0, -5.87])
    assert len(chain([small, small], "")) == 2
    with pytest.raises(_Refuse, match="joint 1 turns 4.40 rad"):
        chain([small, jump], "")
    assert len(chain([small, unwind, small], "")) == 3
    with pytest.raises(_Refuse, match="joint 7 turns 5.87 rad"):
        chain([small, unwind], "spoon")
    with pytest.raises(_Refuse, match="joint 4"):  # not a continuous joint: no unwinding
        chain([np.array([0, 0, 0, 2 * np.pi - 0.1, 0, 0, 0])], "")


def test_a_reach_from_a_wound_up_wrist_goes_by_the_home_posture(cap_lifted):
    """The closed loop's cleaning sponge right after the screw (the wrist wound up, joints 5
    and 7 at 4.55 and 5.77 rad; tests/data/cleaning_sponge_reach_after_screw.json): no
    straight transit to the bottle's pre-grasp, direct or over, can be followed without a
    branch jump (joint 1 turning 2.8 rad between two points), so the reach was refused. It
    rises, goes back to the home posture in joint space and on along the line from there."""
    planner, _ = cap_lifted
    wound = _loop_state("cleaning_sponge_reach_after_screw.json")
    plan = planner.plan(wound, PrimitiveRequest("reach", "spray_bottle"))
    assert isinstance(plan, Plan), plan.reason
    transit = plan.stages[0].trajectory
    assert plan.stages[0].label == "transit"
    ends = [np.asarray(seg.at_time(seg.duration)[0]) for seg in transit.segments]
    assert any(np.allclose(q, planner.q_home, atol=1e-6) for q in ends)  # by home
    assert check_limits(transit, planner.limits) == []
    assert planned_outcome(planner.world, wound, plan).held == "spray_bottle"


def test_a_reach_from_low_over_the_table_folds_the_arm_up_before_going_home(cap_lifted):
    """The closed loop's cleaning sponge (seed 1) after the cap's set-down, the arm stretched
    low over the table (joint 2 at -1.71 rad, joint 6 at its limit;
    tests/data/cleaning_sponge_reach_stretched_low.json): no straight transit can be followed,
    and the way home with all joints at once passed 61 mm into the table even after the rise.
    The pitch joints go home first (the arm folds up off the table), then the others."""
    from gaze_autonomy.autonomy.primitives import HOME_STAGES

    planner, _ = cap_lifted
    low = _loop_state("cleaning_sponge_reach_stretched_low.json")
    plan = planner.plan(low, PrimitiveRequest("reach", "spray_bottle"))
    assert isinstance(plan, Plan), plan.reason
    transit = plan.stages[0].trajectory
    ends = [np.asarray(seg.at_time(seg.duration)[0]) for seg in transit.segments]
    home = [k for k, q in enumerate(ends) if np.allclose(q, planner.q_home, atol=1e-6)]
    assert home, "not by home"
    pitch = list(HOME_STAGES[1])
    folded = ends[home[0] - 1]  # where the pitch joints alone were home
    assert np.allclose(folded[pitch], planner.q_home[pitch], atol=1e-6)
    others = [j for j in range(7) if j not in pitch]
    assert np.all(np.abs(folded[others] - planner.q_home[others]) > 0.1)
    assert check_limits(transit, planner.limits) == []
    assert plan.min_clearance_m > 0.0
    assert planned_outcome(planner.world, low, plan).held == "spray_bottle"


def test_a_grasp_the_straight_transit_cannot_meet_goes_by_home(cap_lifted, monkeypatch):
    """The closed loop's cleaning sponge, the cap set down beside the bottle: the straight
    transit and approach wound joint 5 to its limit (2π) and the grasp missed its orientation
    by 18.4 mrad, and the reach was refused. Where the approach from a straight transit is
    refused, the reach goes by the home posture and takes the approach from there (here on
    the first reach of the cap, with the approach refused after any other transit)."""
    from gaze_autonomy.autonomy.primitives import _Refuse

    planner, _ = cap_lifted
    start = planner.world.initial_snapshot()
    approach, via_home = PrimitivePlanner._approach, PrimitivePlanner._transit_via_home
    starts, home_seen = [], []

    def approach_from_home_only(self, scene, at_pre, *args):
        starts.append(at_pre)
        if not home_seen:
            raise _Refuse("scripted: the grasp misses its orientation")
        return approach(self, scene, at_pre, *args)

    def marking(self, *args):
        home_seen.append(True)
        return via_home(self, *args)

    monkeypatch.setattr(PrimitivePlanner, "_approach", approach_from_home_only)
    monkeypatch.setattr(PrimitivePlanner, "_transit_via_home", marking)
    plan = planner.plan(start, PrimitiveRequest("reach", "spray_bottle_cap"))
    assert isinstance(plan, Plan), plan.reason
    assert len(starts) == 2 and planner._by_home(plan.stages[0].trajectory)
    assert planned_outcome(planner.world, start, plan).held == "spray_bottle_cap"


def test_a_spray_that_cannot_aim_at_its_target_is_refused_and_no_move_goes_there(cap_lifted):
    """The closed loop's cleaning sponge (seed 1) carried the spray bottle 15 cm from the
    sponge (tests/data/cleaning_sponge_spray_from_15cm.json), where even the 60° tilt aims the
    nozzle 94 mm past it: the spray ran and its post-condition failed. The spray is refused
    with the reason, and a move to the sponge takes only a goal from which a tilt aims within
    the post-condition's tolerance."""
    from gaze_autonomy.autonomy.postconditions import AIM_TOL_M

    planner, _ = cap_lifted
    state = _loop_state("cleaning_sponge_spray_from_15cm.json")
    there = _refused_then_moved(planner, state, ("spray", "sponge"), "misses by 94 mm", "sponge")
    # Within range but not aimable is not "there": the executor moves it to its aim first (a
    # bottle stopped beside the sponge by a vetoed set-down was refused its spray 13 times).
    request = PrimitiveRequest("manipulate", "sponge")
    assert planner.move_comes_first(state, request)
    assert not planner.move_comes_first(there, request)
    X_WB = there.object_poses_W["spray_bottle"]
    spray = planner._spray_target(there, "spray_bottle", "sponge")
    assert planner._spray_aim(*spray, X_WB)[3] <= AIM_TOL_M
    spray = planner.plan(there, PrimitiveRequest("manipulate", "sponge", "spray"))
    assert isinstance(spray, Plan), spray.reason


def test_a_close_pass_between_two_check_points_refuses_the_path(planner, monkeypatch):
    """The check points alone see a close pass only where one falls. A stretch whose check
    points are too near for their spacing to vouch for it is checked between them; a transit
    also keeps the hand 5 mm clear; and the arm links' 4 mm is not excused by a shallow
    penetration elsewhere (a retargeted reach's plan passed the forearm 0.25 mm into the mug
    in closed loop: a penetration under 1 mm returned before the links were looked at).
    Scripted distances on a turn of joint 1: 1 mm at a point between two check points, 0.5 mm
    more per mrad from it."""
    from gaze_autonomy.autonomy.primitives import (
        ARM_LINK_CLEARANCE_M,
        TRANSIT_HAND_CLEARANCE_M,
        _Refuse,
        path_check_points,
    )
    from gaze_autonomy.autonomy.trajectory import JointState, plan_joint_path

    scene = planner.world.scene("")
    q0 = planner.q_home
    q1 = q0 + np.array([0.3, 0, 0, 0, 0, 0, 0])
    path = plan_joint_path(JointState.at_rest(q0), np.atleast_2d(q1), planner.limits)
    _, q = path_check_points(path, with_times=True)
    k = len(q) // 2
    q_star = 0.5 * (q[k, 0] + q[k + 1, 0])

    def scripted(dip_m, hand_m=1.0):
        def clearances_m(qk=None, max_distance_m=1.0):
            d = min(dip_m + 0.5 * abs(qk[0] - q_star), max_distance_m)
            near = abs(qk[0] - q_star) < 0.05  # the hand near something there only
            return (min(d, hand_m) if near else d), d
        return clearances_m

    monkeypatch.setattr(scene, "clearances_m", scripted(0.001))
    monkeypatch.setattr(scene, "clearance_m", lambda qk=None: 0.05)
    assert min(scripted(0.001)(x)[1] for x in q) > ARM_LINK_CLEARANCE_M  # the points alone pass
    with pytest.raises(_Refuse, match="an arm link passes 1.0 mm"):
        planner._path_clearance(scene, path, [q1])
    monkeypatch.setattr(scene, "clearances_m", scripted(0.006))
    assert planner._path_clearance(scene, path, [q1]) == 0.05  # 6 mm at the dip: clear
    # The hand 3 mm from something: allowed, except in a transit.
    monkeypatch.setattr(scene, "clearances_m", scripted(0.006, hand_m=0.003))
    assert planner._path_clearance(scene, path, [q1]) == 0.05
    with pytest.raises(_Refuse, match="the robot passes 3.0 mm"):
        planner._path_clearance(scene, path, [q1], hand_clearance_m=TRANSIT_HAND_CLEARANCE_M)
    # The forearm 0.25 mm into something where the hand touches (0.5 mm deep, allowed).
    monkeypatch.setattr(scene, "clearances_m", lambda qk=None, max_distance_m=1.0:
                        (-0.0005, -0.00025))
    with pytest.raises(_Refuse, match="an arm link passes -0.2 mm"):
        planner._path_clearance(scene, path, [q1])


def test_an_arm_link_starting_nearer_than_its_clearance_may_move_away_but_not_closer(
        cap_lifted):
    """`execute`, cleaning sponge (tests/data/cleaning_sponge_cap_grasped_by_sponge.json): the
    cap grasped where it lay, the bracelet came to rest 2.96 mm above the sponge (planned
    4 mm, the arm's tracking), and every move from there was refused ("an arm link passes
    3.0 mm"): 10 of 16 primitives. A path starting nearer than ARM_LINK_CLEARANCE_M keeps to
    where it starts (less ARM_LINK_START_SLACK_M, not below ARM_LINK_FLOOR_M): the move to
    the bottle plans, and a motion lowering the wrist toward the sponge is still refused."""
    from gaze_autonomy.autonomy.ik import GRIPPER, pose_goal
    from gaze_autonomy.autonomy.primitives import (
        ARM_LINK_CLEARANCE_M,
        ARM_LINK_FLOOR_M,
        JointState,
        _Refuse,
    )

    planner, _ = cap_lifted
    state = _loop_state("cleaning_sponge_cap_grasped_by_sponge.json")
    scene = planner.world.posed(state)
    with scene.ignoring(planner._resting_pairs(state, state.held)), scene.drake_filtered():
        start_arm = scene.clearances_m(state.q, 0.01)[1]
    assert ARM_LINK_FLOOR_M < start_arm < ARM_LINK_CLEARANCE_M
    move = planner.plan(state, PrimitiveRequest("move", "spray_bottle"))
    assert isinstance(move, Plan), move.reason
    # Down 2.5 mm (the bracelet toward the sponge; the held cap's pairs with the table, where
    # it rests, ignored as a lift ignores them): below where it starts, refused.
    resting = planner._resting_pairs(state, state.held)
    X_down = geo.translated(scene.X_WG(state.q), (0.0, 0.0, -0.0025))
    down = planner._ik(scene, pose_goal("down", GRIPPER, X_down, tol_m=0.0003,
                                        min_distance_m=-0.01, ignore_pairs=resting),
                       state.q, state.q)
    start = JointState(np.asarray(state.q), np.zeros(7), np.zeros(7))
    with pytest.raises(_Refuse, match="an arm link passes"):
        planner._trajectory(scene, start, [down.q], ignore=resting, label="down")


def test_a_spray_bottle_turned_half_a_turn_is_reached_by_its_half_turned_grasp(cap_lifted):
    """The spray bottle has one catalogue grasp (pinched across its depth from its -y face);
    turned half a turn (by the arm's moves, or knocked: the closed loop's cleaning sponge,
    recogniser, seed 0, "pre-grasp misses by 127 mm" until the cap) that grasp faces away from
    the arm and every reach was refused. Its body is the same turned half a turn, so the planner
    also has the grasp turned so (``geometry.HALF_TURN_GRASPS``): the turned bottle is reached
    from its other face; the catalogue's frames (the simulated person's) are unchanged."""
    from gaze_autonomy.scene.catalogue import object_spec

    planner, _ = cap_lifted
    assert geo.grasp_frame_names("spray_bottle") == ["grasp", "grasp_half_turn"]
    assert "grasp_half_turn" not in object_spec("spray_bottle").frames
    assert geo.grasp_frame_names("mug") == ["grasp", "grasp_rim"]
    np.testing.assert_allclose(geo.frame_in_object("spray_bottle", "grasp_half_turn"),
                               geo.X(geo.Rz(np.pi)) @ geo.frame_in_object("spray_bottle", "grasp"))
    snapshot = planner.world.initial_snapshot()
    poses = dict(snapshot.object_poses_W)
    X_B = poses["spray_bottle"]
    turned = X_B.copy()
    turned[:3, :3] = geo.Rz(np.pi) @ X_B[:3, :3]
    poses["spray_bottle_cap"] = turned @ np.linalg.inv(X_B) @ poses["spray_bottle_cap"]
    poses["spray_bottle"] = turned
    from gaze_autonomy.autonomy.world import WorldSnapshot

    state = WorldSnapshot(snapshot.q, poses)
    reach = planner.plan(state, PrimitiveRequest("reach", "spray_bottle"))
    assert isinstance(reach, Plan), reach.reason
    scene = planner.world.posed(state)
    X_WG = scene.X_WG(reach.stages[1].trajectory.final.q)  # the approach's end: the grasp
    X_want = turned @ geo.frame_in_object("spray_bottle", "grasp_half_turn")
    assert np.linalg.norm(X_WG[:3, 3] - X_want[:3, 3]) < 0.002


def test_ignored_pairs_dropped_in_python_and_in_scene_graph(planner):
    """A pair ignored is left out of the clearance queries whether it is dropped from the
    results (``ignoring``) or filtered in SceneGraph (``drake_filtered``, where the queries
    skip the Python filter for what SceneGraph filters), and one ignored inside the filter
    is still dropped; all of it undone on leaving."""
    snapshot = planner.world.initial_snapshot()
    p_WG = planner.world.scene("").X_WG(snapshot.q)[:3, 3]
    for name, dx in (("mug", 0.08), ("pitcher_lid", -0.08)):  # two objects beside the hand
        snapshot.object_poses_W[name] = snapshot.object_poses_W[name].copy()
        snapshot.object_poses_W[name][:3, 3] = p_WG + [dx, 0.0, 0.0]
    scene = planner.world.posed(snapshot)
    names = [*planner.world.object_names, "table"]

    def near():
        return {n for a, b, _ in scene._pairs(0.1) for n in names
                if a in scene._ids(n) or b in scene._ids(n)}

    before = near()
    assert {"mug", "pitcher_lid"} <= before, before
    first, second = "mug", "pitcher_lid"
    with scene.ignoring([(first, "*")]):
        assert near() == before - {first}
        with scene.drake_filtered():
            assert scene._filtered == 1
            assert near() == before - {first}
            with scene.ignoring([(second, "*")]):
                assert near() == before - {first, second}
            assert near() == before - {first}
        assert scene._filtered == 0
        assert near() == before - {first}
    assert near() == before


def test_a_lift_that_cannot_keep_the_pose_all_the_way_up_keeps_it_off_the_table_only(
        cap_lifted, monkeypatch):
    """The closed loop's cleaning sponge (recogniser, seed 1, 229 s;
    tests/data/cleaning_sponge_bottle_held_high_lift.json): the spray bottle held where its
    vertical lift kept its orientation only to 'lift 8' (24 cm up), so every move and every
    set-down was refused (74 set-down candidates) and the run ended holding it. The lift
    now keeps the pose for its first LIFT_STRICT_M and above that keeps within the transit's
    tolerances: the set-down is planned, and the bottle upright on the table after it."""
    from gaze_autonomy.autonomy import primitives

    planner, _ = cap_lifted
    state = _loop_state("cleaning_sponge_bottle_held_high_lift.json")
    request = PrimitiveRequest("set_down", "table", gaze_point_W=np.array(
        [0.36, 0.02, planner.table_z]))
    plan = planner.plan(state, request)
    assert isinstance(plan, Plan), plan.reason
    assert plan.post.kind == "placed"
    after = planned_outcome(planner.world, state, plan)
    z_axis = after.object_poses_W["spray_bottle"][:3, 2]
    assert z_axis[2] > np.cos(np.deg2rad(2.0))  # upright
    # Kept strict all the way up, as before, it is refused at the lift.
    monkeypatch.setattr(primitives, "LIFT_STRICT_M", 10.0)
    refused = planner.plan(state, request)
    assert isinstance(refused, Refusal) and "'lift 8'" in refused.reason, refused


def test_a_spot_counts_as_graspable_again_only_if_reached_from_home_too(cap_lifted, monkeypatch):
    """The cap let go at the edge of the arm's reach (0.82 m from its base; cleaning sponge,
    intent, operator seed 4) had a pre-grasp solvable from the release posture only, and every
    later reach, seeded from where the arm then was and from home, was refused. A set-down
    spot now counts as graspable again only if its pre-grasp is solved from home as well."""
    from types import SimpleNamespace

    planner, snapshot = cap_lifted
    X_cap = snapshot.object_poses_W["spray_bottle_cap"].copy()
    q_release = planner.q_home + 0.3
    asked = []

    def ik(scene, goal, q_prev, q_start, raise_on_fail=True, snopt=True):
        asked.append(np.array(q_prev))
        return SimpleNamespace(success=bool(np.allclose(q_prev, q_release)))

    monkeypatch.setattr(planner, "_ik", ik)
    assert not planner._graspable_at(snapshot, "spray_bottle_cap", X_cap, q_release)
    assert any(np.allclose(q, planner.q_home) for q in asked)
    monkeypatch.setattr(planner, "_ik", lambda *a, **k: SimpleNamespace(success=True))
    assert planner._graspable_at(snapshot, "spray_bottle_cap", X_cap, q_release)


def test_a_set_down_keeps_its_margin_from_another_objects_last_way_in(cap_lifted):
    """The closed loop's cleaning sponge under tracker dropout (recogniser, operator seed 0;
    tests/data/cleaning_sponge_bottle_beside_cap_way_in.json): the spray bottle was set down
    2.5 mm beside the corridor of the cap's one way in, the finger bar came 4.4 mm into the
    bottle at every pre-grasp, and every later reach for the cap was refused. No spot offered
    for the bottle now comes within CORRIDOR_MARGIN_M of that corridor."""
    from dataclasses import replace

    from gaze_autonomy.autonomy.primitives import CORRIDOR_MARGIN_M

    planner, _ = cap_lifted
    state = _loop_state("cleaning_sponge_bottle_beside_cap_way_in.json")
    assert planner._ways_in(state, "spray_bottle")["spray_bottle_cap"] == ["grasp"]
    holding = replace(state, held="spray_bottle")
    (corridor,) = planner._grasp_corridors(holding, "spray_bottle")["spray_bottle_cap"]
    hull = geo.hull_2d(geo.hull_vertices("spray_bottle")[:, :2])

    def gap(p, yaw):
        F = hull @ geo.Rz(yaw)[:2, :2].T
        D = geo.hull_2d((corridor[:, None] - F[None]).reshape(-1, 2))
        return float(geo.polygon_distances(np.array([p]), D)[0])

    where = state.object_poses_W["spray_bottle"][:2, 3]
    assert gap(where, 0.0) < CORRIDOR_MARGIN_M  # where it was set down
    spots = planner._free_spots(holding, "spray_bottle", where, 0.0)
    assert spots
    assert min(gap(p, yaw) for p, yaw in spots) >= CORRIDOR_MARGIN_M


def test_the_seating_check_poses_the_screw_at_the_points_the_screw_is_planned_at(cap_lifted):
    """A move over the seat is taken only where the insert and the screw after it can be
    followed (``_seating_reachable``); the check IK'd the screw's 40° twist at 10° points
    while the screw itself is IK'd every SEATED_TWIST_STEP_RAD, so a check could pass where the
    screw's finer chain is refused. Its twist is now the screw's own poses."""
    from gaze_autonomy.autonomy.primitives import SEATED_TWIST_STEP_RAD, UNSCREW_RAD

    planner, lifted = cap_lifted
    scene = planner.world.posed(lifted)
    X_WL = scene.X_WO("spray_bottle_cap", lifted.q)
    lowering, twist = planner._seating_poses(lifted, "spray_bottle_cap", "spray_bottle", X_WL)
    lowered = planner._close_poses(lifted, "spray_bottle_cap", "spray_bottle", X_WL, 0.0, True)
    screw = planner._close_poses(lifted, "spray_bottle_cap", "spray_bottle", lowered[-1],
                                 -UNSCREW_RAD, False, SEATED_TWIST_STEP_RAD)
    np.testing.assert_allclose(np.array(lowering), np.array(lowered), atol=1e-12)
    assert len(twist) == len(screw) == 20
    np.testing.assert_allclose(np.array(twist), np.array(screw), atol=1e-12)


def test_a_lid_goes_over_its_seat_where_the_screw_can_twist_it_without_a_swing(cap_lifted):
    """The closed loop's cleaning sponge (recogniser, tracker dropout, operator seed 1) held
    the cap with joint 7 0.07 rad from its -2π bound (tests/data/
    cleaning_sponge_cap_held_joint7_near_bound.json, the snapshot when "move spray_bottle"
    fired). The move over the bottle passed its seating check, whose twist swung joints 2, 3
    and 6 by up to 0.43 rad between 2° points, and the screw after the insert was refused at
    every try (its chain jumped branch). The move now takes a goal whose twist keeps within
    SEATED_TWIST_MAX_STEP_RAD, and the insert and the screw both plan from it."""
    from gaze_autonomy.autonomy.primitives import SEATED_TWIST_MAX_STEP_RAD

    planner, _ = cap_lifted
    state = _loop_state("cleaning_sponge_cap_held_joint7_near_bound.json")
    for subverb in ("", "insert", "screw"):
        verb = "manipulate" if subverb else "move"
        plan = planner.plan(state, PrimitiveRequest(verb, "spray_bottle", subverb))
        assert isinstance(plan, Plan), (subverb, plan.reason)
        if subverb == "screw":  # followed through its 2° points (the spline's knots)
            spline = plan.stages[0].trajectory.segments[0].spline
            knots = spline(spline.x)
            assert len(knots) == 21  # from the insert's end, 20 points
            assert np.abs(np.diff(knots, axis=0)).max() <= SEATED_TWIST_MAX_STEP_RAD
        state = planned_outcome(planner.world, state, plan)
    assert planner._seated(state, "spray_bottle_cap", "spray_bottle")
