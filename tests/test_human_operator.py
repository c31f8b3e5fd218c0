"""The simulated operator alone: it reacts to the world it sees (poses set by hand here), never
to a timeline; its gaze is the corpus person's, readable by the gaze systems."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from gaze_autonomy.human.activity import load_activity
from gaze_autonomy.human.operator import SimulatedOperator, operator_setup
from gaze_autonomy.human.operator_model import EVIDENCE_S, OperatorConfig
from gaze_autonomy.human.subjects import make_operator_subject, make_subjects
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.scenario import load_scenario, object_poses
from gaze_autonomy.scene.station import build_station

DT = 1.0 / 60.0


@pytest.fixture(scope="module")
def station():
    scenario = load_scenario("powdered_drink")
    diagram, handles = build_station(scenario)
    return scenario, diagram, handles


class HandWorld:
    """Object and gripper poses put where a test says, fed to a standalone operator."""

    def __init__(self, station, config=None, seed=0, operator_index=0, run=0):
        scenario, diagram, handles = station
        self.handles = handles
        self.operator = SimulatedOperator.for_station(
            handles,
            "powdered_drink",
            seed=seed,
            operator_index=operator_index,
            run=run,
            config=config or OperatorConfig(patience_s=0.0),
        )
        plant = handles.plant
        ctx = diagram.CreateDefaultContext()
        self.poses = list(plant.get_body_poses_output_port().Eval(plant.GetMyContextFromRoot(ctx)))
        self.X_BG = handles.gripper_grasp_frame.GetFixedPoseInBodyFrame()
        self.gripper_body = int(handles.gripper_grasp_frame.body().index())
        self.X_WO = {n: RigidTransform(X) for n, X in object_poses(scenario).items()}
        self.X_WG = self.poses[self.gripper_body].multiply(self.X_BG)
        self.held = -1
        self.simulator = Simulator(self.operator)
        self.context = self.simulator.get_mutable_context()
        self._fix()

    def column(self, name):
        return (
            self.handles.object_index(name) if name != "table" else len(self.handles.object_names)
        )

    def put(self, name, X_WO):
        self.X_WO[name] = X_WO

    def grip(self, X_WG, holding=None):
        """The gripper at X_WG; ``holding`` moves with it (kept where it is in the gripper)."""
        if holding is not None:
            X_GO = self.X_WG.inverse().multiply(self.X_WO[holding])
            self.X_WO[holding] = X_WG.multiply(X_GO)
        self.X_WG = X_WG

    def _fix(self):
        poses = list(self.poses)
        for name, X in self.X_WO.items():
            poses[int(self.handles.object_body(name).index())] = X
        poses[self.gripper_body] = self.X_WG.multiply(self.X_BG.inverse())
        value = self.handles.plant.get_body_poses_output_port().Allocate()
        value.set_value(poses)
        self.operator.GetInputPort("body_poses").FixValue(self.context, value)
        self.operator.GetInputPort("grasp_state").FixValue(self.context, [float(self.held)])

    def run(self, t_s, each=None):
        """Advances to ``t_s``, one sample at a time; ``each(t)`` may move things first."""
        samples = []
        t = self.context.get_time()
        while t < t_s - 1e-9:
            t = min(t_s, t + DT)
            if each is not None:
                each(t)
            self._fix()
            self.simulator.AdvanceTo(t)
            samples.append(self.sample())
        return samples

    def sample(self):
        op, ctx = self.operator, self.context
        return {
            "t": ctx.get_time(),
            "intent": op.GetOutputPort("intent").Eval(ctx).copy(),
            "buttons": op.GetOutputPort("buttons").Eval(ctx).copy(),
            "idle": op.GetOutputPort("idle").Eval(ctx)[0],
            "truth": op.GetOutputPort("gaze_truth").Eval(ctx).copy(),
            "uv": op.GetOutputPort("gaze_pixel").Eval(ctx).copy(),
        }

    @property
    def state(self):
        return self.operator.state(self.context)

    def skip_to(self, index):
        """The operator takes primitives before ``index`` as done (as a Context edit)."""
        import copy

        state = copy.deepcopy(self.state)
        state.index, state.phase, state.phase_until_s = index, "intent", 0.0
        self.context.get_mutable_abstract_state(0).set_value(state)


def lifted(X, dz):
    return RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, dz])


def test_the_intent_advances_only_when_the_world_shows_the_primitive_done(station):
    w = HandWorld(station)
    samples = w.run(4.0)
    intent = samples[-1]["intent"]
    # Reach the pitcher lid: the first primitive of the dominant hand, and nothing has moved.
    assert intent[0] == 0 and VERBS[int(intent[1])] == "reach"
    assert intent[2] == w.column("pitcher_lid")
    assert {s["intent"][0] for s in samples if s["intent"][0] >= 0} == {0}
    # The gripper closes on the lid (grasp.state): reached; next, open the pitcher with it.
    w.grip(w.X_WO["pitcher_lid"], holding=None)
    w.held = w.handles.object_index("pitcher_lid")
    s = w.run(4.0 + 3 * DT)[-1]
    assert s["intent"][0] == 1 and s["intent"][3] == w.column("pitcher_lid")
    assert s["intent"][5] == pytest.approx(4.0, abs=1.5 * DT)  # onset: when it was seen
    # Held but not lifted off the seat: the pitcher is not open, however long one waits.
    assert w.run(7.0)[-1]["intent"][0] == 1
    # Lifted 6 cm off its seat: open. Set down on the table, upright, released: set down.
    w.grip(lifted(w.X_WG, 0.06), holding="pitcher_lid")
    assert w.run(7.2)[-1]["intent"][0] == 2
    X_spot = RigidTransform([0.45, 0.25, 0.75])
    w.grip(X_spot.multiply(w.X_WO["pitcher_lid"].inverse().multiply(w.X_WG)), holding="pitcher_lid")
    assert w.run(8.0)[-1]["intent"][0] == 2  # on the table, but still held
    w.held = -1
    assert w.run(8.3)[-1]["intent"][0] == 3  # released: next, reach the spoon
    assert w.state.patience_advances == 0


def test_without_the_world_the_intent_waits_for_patience(station):
    w = HandWorld(station, OperatorConfig(patience_s=1.5))
    samples = w.run(5.5)
    go = samples[0]["intent"]
    first = [s for s in samples if s["intent"][0] == 0]
    go_s = first[-1]["intent"][6]
    moved_on = next(s["t"] for s in samples if s["intent"][0] == 1)
    assert moved_on == pytest.approx(go_s + 1.5, abs=2 * DT)
    assert w.state.patience_advances == samples[-1]["intent"][0] >= 1
    # The next primitive needs the lid in the hand, which it is not: the operator first
    # wants it fetched (a recovery), and says so.
    s = [s for s in samples if s["intent"][0] == 1][-1]
    assert VERBS[int(s["intent"][1])] == "reach" and s["intent"][7] == 1.0
    assert go[0] == -1  # lead-in: no intent yet


def approach(w, name, t0, t1, start_m=0.3, end_m=0.03):
    """The gripper comes down on ``name``'s grasp site from above between t0 and t1."""
    X_site = w.X_WO[name].multiply(
        RigidTransform(
            w.handles.plant.GetFrameByName(
                "grasp", w.handles.object_body(name).model_instance()
            ).GetFixedPoseInBodyFrame()
        )
    )

    def each(t):
        s = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
        w.grip(lifted(X_site, start_m + (end_m - start_m) * s))

    return each


def test_a_wrong_reach_is_vetoed_after_the_reaction_time(station):
    w = HandWorld(station)
    w.run(3.0)
    assert w.sample()["intent"][2] == w.column("pitcher_lid")
    samples = w.run(6.0, approach(w, "mug", 3.0, 5.0))
    vetoed = [s["t"] for s in samples if s["buttons"][1] > 0]
    assert vetoed, "the robot went for the mug and nobody vetoed"
    # It is seen once the gripper is within 10 cm of the mug's handle and closing in.
    seen = w.state  # the reaction time of this operator
    reaction = w.operator.setup.traits.reaction_s
    t_close = 3.0 + 2.0 * (0.3 - 0.10) / (0.3 - 0.03)
    assert vetoed[0] == pytest.approx(t_close + EVIDENCE_S + reaction, abs=0.06)
    assert 0.25 <= reaction <= 0.6 and seen.vetoes == 1
    # The veto names what was seen (the loop's veto events carry it).
    assert seen.veto_reason.startswith("seen: closing in on mug (")
    assert "pitcher_lid" in seen.veto_reason
    # The intent is unchanged and looked at again: the eyes go back to the lid.
    after = [s for s in samples if s["t"] > vetoed[0] + 0.5]
    assert all(s["intent"][2] == w.column("pitcher_lid") for s in after)
    assert any(s["truth"][3] == w.column("pitcher_lid") for s in after)


def test_passing_by_an_object_on_the_way_to_the_intended_one_is_not_wrong():
    """The closed loop's powdered drink (seed 1): the reach for the pitcher went by the mug
    (tests/data/powdered_drink_reach_pitcher_past_mug.json), closing in on both alike (0.61
    and 0.60 mm a step), and the operator vetoed it as a reach for the mug. Heading for
    another object needs the intended one approached at most half as fast."""
    import json
    from pathlib import Path

    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import WorldView, wrong_action

    d = json.loads((Path(__file__).parent / "data" /
                    "powdered_drink_reach_pitcher_past_mug.json").read_text())
    view, previous = (WorldView(v["t_s"], tuple(v["names"]), np.array(v["p_WO"]),
                                np.array(v["q_WO"]), np.array(v["p_WG"]), np.array(v["q_WG"]),
                                v["held"]) for v in (d["view"], d["previous"]))
    mug = previous.nearest_grasp_distance_m("mug") - view.nearest_grasp_distance_m("mug")
    pitcher = (previous.nearest_grasp_distance_m("pitcher")
               - view.nearest_grasp_distance_m("pitcher"))
    assert view.nearest_grasp_distance_m("mug") < 0.1 and 0.9 * mug < pitcher < mug
    assert wrong_action(Primitive(verb="reach", target="pitcher"), view, previous) == ""


def test_the_right_reach_is_not_vetoed(station):
    w = HandWorld(station)
    w.run(2.5)
    samples = w.run(4.5, approach(w, "pitcher_lid", 2.5, 4.0))
    assert not any(s["buttons"][1] for s in samples)


def test_idle_periods_hold_no_intent_and_are_flagged(station):
    w = HandWorld(
        station, OperatorConfig(patience_s=0.0, idle_at_start_s=4.0, idle_kinds={"talk": 1.0})
    )
    samples = w.run(6.0)
    idle = [s for s in samples if s["t"] < 4.0 - 1e-9]
    assert all(s["idle"] == 1.0 and s["intent"][0] == -1 for s in idle)
    # Talking to someone beside the table: the eyes are off the table.
    assert np.mean([s["truth"][3] == -1 for s in idle[60:]]) > 0.9
    later = [s for s in samples if s["t"] > 4.0 + 1e-9]
    assert all(s["idle"] == 0.0 for s in later)
    assert later[-1]["intent"][0] == 0 and later[0]["intent"][5] == pytest.approx(4.0, abs=DT)


def test_after_a_done_primitive_an_idle_period_may_come(station):
    w = HandWorld(
        station, OperatorConfig(patience_s=1.0, idle_probability=1.0, idle_duration_s=[2.0, 2.0])
    )
    samples = w.run(6.5)
    idle = np.array([s["idle"] for s in samples])
    start = int(np.argmax(idle))
    length = int(np.argmin(idle[start:]))
    assert idle.any() and length * DT == pytest.approx(2.0, abs=2 * DT)
    first_done = next(s["t"] for s in samples if s["intent"][0] >= 1 or s["idle"])
    assert samples[start]["t"] == pytest.approx(first_done, abs=DT)
    assert all(s["intent"][0] == -1 for s in samples if s["idle"])


def test_the_eyes_go_to_the_target_and_the_go_time_is_the_lead_after(station):
    w = HandWorld(station)
    samples = w.run(5.0)
    onset = next(s for s in samples if s["intent"][0] == 0)
    t_onset, go_s = onset["intent"][5], samples[-1]["intent"][6]
    # The intent's first look: the saccade after the onset, then the eyes are on the lid.
    after = [s for s in samples if s["t"] >= t_onset]
    first_saccade = next(i for i, s in enumerate(after) if s["truth"][4] == 1)
    landed = next(s for s in after[first_saccade:] if s["truth"][4] == 0)
    assert landed["truth"][3] == w.column("pitcher_lid")
    arrival = landed["t"]
    assert arrival - t_onset < 0.5  # a saccade latency and a saccade
    lead = go_s - arrival
    assert 0.05 <= lead <= 1.3 and lead == pytest.approx(w.state.lead_s, abs=DT)
    # While nothing moves the eyes stay with the intended target most of the time.
    fixating = [s for s in samples if s["t"] > arrival and s["truth"][3] >= 0]
    assert np.mean([s["truth"][3] == w.column("pitcher_lid") for s in fixating]) > 0.7


def test_the_eyes_follow_a_carried_object_to_where_it_goes(station):
    w = HandWorld(station)
    # Lid off and on the table, the spoon reached: the intent is to move it to the pitcher.
    w.put("pitcher_lid", RigidTransform([0.45, 0.25, 0.75]))
    spoon_top = w.X_WO["spoon"].translation() + [0, 0, 0.03]
    w.grip(RigidTransform(RotationMatrix.MakeXRotation(math.pi), spoon_top))
    w.held = w.handles.object_index("spoon")
    op = w.operator
    w.skip_to(4)  # reach lid, open, set down, reach spoon: done
    start = w.X_WG.translation().copy()
    # The spoon ends with its bowl 2 cm above the pitcher's rim, where a person's move ends.
    goal = w.X_WO["pitcher"].translation() + [0.0, 0.0, 0.29]

    def carry(t):
        s = np.clip((t - 1.0) / 2.0, 0.0, 1.0)
        s = s**3 * (10 - 15 * s + 6 * s**2)
        w.grip(RigidTransform(w.X_WG.rotation(), start + s * (goal - start)), holding="spoon")

    samples = w.run(2.7, carry)
    moving = [s for s in samples if 1.2 < s["t"] and s["truth"][4] == 0 and s["truth"][3] >= 0]
    cols = [int(s["truth"][3]) for s in moving]
    spoon, pitcher = w.column("spoon"), w.column("pitcher")
    assert all(s["intent"][0] == 4 for s in samples) and op is w.operator
    assert np.mean([c in (spoon, pitcher) for c in cols]) > 0.8
    assert spoon in cols and pitcher in cols  # the held object and where it goes
    # The fixated point rides on the spoon: smooth pursuit, not a stare at the old place.
    spoon_looks = [s for s in moving if s["truth"][3] == spoon]
    p_spoon = np.array([s["truth"][:3] for s in spoon_looks])
    assert np.ptp(p_spoon[:, 2]) > 0.05
    # Over the pitcher and at rest: the move is seen done; next, stir.
    assert w.run(3.5, carry)[-1]["intent"][0] == 5


def test_a_spoon_paused_high_over_its_container_has_not_arrived_yet():
    """The executor's carry stops 5 cm above everything on the way before it descends into
    the mug: a spoon at rest there has not arrived for a drop (seen as arrived, the drop was
    judged from the descent on and never seen done); with its bowl at the rim it has."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.manipulation import tool_point
    from gaze_autonomy.scene.catalogue import object_spec

    drop = Primitive(verb="manipulate", target="mug", held="spoon", subverb="drop")
    move = Primitive(verb="move", target="mug", held="spoon")
    mug_W = np.array([0.22, -0.2, 0.75])
    top = mug_W[2] + object_spec("mug").extents_m[2]
    R = np.eye(3)
    s = np.linspace(0.0, 1.0, 60)[:, None]

    def carried_to(bowl_z):
        end = np.array([0.22, -0.2, bowl_z]) - tool_point("spoon")
        start = end + [0.15, 0.1, 0.0]
        return [(p, R) for p in [*(start + s * (end - start)), *[end] * 30]]

    names = ("pitcher", "mug", "spoon")
    assert _first_seen_done(move, carried_to(top + 0.06), names, drop) is None
    assert _first_seen_done(move, carried_to(top + 0.02), names, drop) is not None


def test_same_seed_same_operator_and_runs_differ(station):
    a = HandWorld(station, seed=5, run=1)
    b = HandWorld(station, seed=5, run=1)
    c = HandWorld(station, seed=5, run=2)
    ua, ub, uc = (np.array([s["uv"] for s in w.run(1.5)]) for w in (a, b, c))
    np.testing.assert_array_equal(ua, ub)
    assert not np.allclose(np.nan_to_num(ua), np.nan_to_num(uc))


def test_operators_are_people_the_corpus_never_saw():
    # Another seed sequence for every (seed, index): no operator is a corpus subject.
    corpus = {s.bias_deg for seed in range(3) for s in make_subjects(seed)}
    operators = [make_operator_subject(seed, i) for seed in range(3) for i in range(12)]
    assert not corpus & {op.bias_deg for op in operators}
    assert [op.subject for op in operators[:2]] == ["op01", "op02"]


def test_an_activity_object_the_station_lacks_is_named():
    from gaze_autonomy.errors import SceneError

    with pytest.raises(SceneError, match="spoon.*station objects: mug, pitcher, pitcher_lid"):
        operator_setup(load_activity("powdered_drink"), ("pitcher", "pitcher_lid", "mug"))


def test_the_gaze_systems_see_what_the_operator_looks_at():
    """operator -> GazeRayReconstructor -> GazeObjectSensor on the station: while the
    operator fixates its intended target, the sensor's gaze object is that target."""
    from pydrake.systems.framework import DiagramBuilder

    from gaze_autonomy.gaze.systems import GazeObjectSensor, GazeRayReconstructor
    from gaze_autonomy.gaze.targets import support_plane_from_scenario, targets_from_catalogue
    from gaze_autonomy.human.operator import GAZE_READOUT_OFFSET_S
    from gaze_autonomy.scene.station import fix_hold_inputs, make_simulator

    scenario = load_scenario("powdered_drink")
    builder = DiagramBuilder()
    station, handles = build_station(scenario)
    builder.AddNamedSystem("station", station)
    op = builder.AddNamedSystem(
        "operator", SimulatedOperator.for_station(handles, "powdered_drink", seed=1)
    )
    setup = op.setup
    rays = builder.AddNamedSystem(
        "rays",
        GazeRayReconstructor(setup.camera, setup.head_T_camera, offset_s=GAZE_READOUT_OFFSET_S),
    )
    targets = targets_from_catalogue(handles.object_names, support_plane_from_scenario(scenario))
    sensor = builder.AddNamedSystem("sensor", GazeObjectSensor(handles.plant, targets))
    builder.Connect(station.GetOutputPort("body_poses"), op.GetInputPort("body_poses"))
    builder.Connect(station.GetOutputPort("grasp.state"), op.GetInputPort("grasp_state"))
    for name in ("gaze_pixel", "gaze_confidence", "gaze_valid", "head_pose"):
        builder.Connect(op.GetOutputPort(name), rays.GetInputPort(name))
    for name in ("gaze_ray", "gaze_ray_valid"):
        builder.Connect(rays.GetOutputPort(name), sensor.GetInputPort(name))
    builder.Connect(station.GetOutputPort("body_poses"), sensor.GetInputPort("body_poses"))
    for name in ("arm.desired_state", "gripper.command", "grasp.command"):
        builder.ExportInput(station.GetInputPort(name), name)
    diagram = builder.Build()
    simulator = make_simulator(diagram, handles)
    context = simulator.get_mutable_context()
    fix_hold_inputs(diagram, handles, context)
    op_ctx, sensor_ctx = op.GetMyContextFromRoot(context), sensor.GetMyContextFromRoot(context)
    rows = []
    for k in range(1, 6 * 60):
        simulator.AdvanceTo(k / 60.0 + 2e-3)  # after the sensor's sample
        truth = op.GetOutputPort("gaze_truth").Eval(op_ctx)
        target = op.GetOutputPort("intent").Eval(op_ctx)[2]
        seen = sensor.GetOutputPort("gaze_object_index").Eval(sensor_ctx)[0]
        rows.append((truth[3], target, seen))
    rows = np.array(rows)
    on_target = rows[(rows[:, 0] == rows[:, 1]) & (rows[:, 1] >= 0)]
    assert len(on_target) > 100
    assert np.mean(on_target[:, 2] == on_target[:, 1]) > 0.6


def test_watching_a_person_do_it_the_intent_keeps_pace_with_the_world():
    """A corpus trial's hands move the objects (PlannedHandsWorld): the operator, who does
    not know the plan, sees each of the dominant hand's primitives done as it ends (a lid
    is open once it is off its seat, before the hand has finished lifting it)."""
    from gaze_autonomy.human.generator import plan_trial
    from gaze_autonomy.human.operator_world import run_operator_on_plan

    plan = plan_trial("powdered_drink", 0, 1, seed=0)
    dominant = [p.label for p in plan.hands.primitives if p.role == "dominant"]
    run = run_operator_on_plan(plan, seed=0, duration_s=dominant[5].t_end_s + 0.5)
    index = run.intent[:, 0]
    for k, label in enumerate(dominant[:5]):
        seen = run.t_s[np.argmax(index > k)]
        early = 0.6 if label.subverb == "open" else 0.25
        assert label.t_end_s - early < seen < label.t_end_s + 0.3, (k, label.verb, seen)
    assert not run.buttons[:, 1].any()  # nothing wrong was done: no veto


def test_operator_configs_load_from_yaml_and_bad_ones_are_named(tmp_path):
    from gaze_autonomy.errors import ConfigError
    from gaze_autonomy.human.operator_model import load_operator_config

    good = tmp_path / "op.yaml"
    good.write_text(
        "patience_s: 12\nidle_probability: 0.25\nidle_kinds: {talk: 2, look_around: 1}\n"
    )
    config = load_operator_config(good)
    assert config.patience_s == 12 and config.idle_kinds == {"talk": 2, "look_around": 1}
    for text, match in (
        ("patince_s: 3\n", "patince_s is not a known key; known: .*patience_s"),
        ("idle_probability: 1.5\n", "idle_probability is 1.5; allowed: 0 .. 1"),
        ("idle_kinds: {nap: 1}\n", "idle_kinds.nap is not an idle kind; allowed: look_around"),
        ("idle_duration_s: [5, 2]\n", r"idle_duration_s is \[5, 2\]; allowed: \[min, max\]"),
    ):
        bad = tmp_path / "bad.yaml"
        bad.write_text(text)
        with pytest.raises(ConfigError, match=match):
            load_operator_config(bad)


def test_a_move_to_the_wrong_target_is_vetoed(station):
    w = HandWorld(station)
    w.put("pitcher_lid", RigidTransform([0.45, 0.25, 0.75]))
    spoon_top = w.X_WO["spoon"].translation() + [0, 0, 0.03]
    w.grip(RigidTransform(RotationMatrix.MakeXRotation(math.pi), spoon_top))
    w.held = w.handles.object_index("spoon")
    w.skip_to(4)  # move the spoon to the pitcher...
    from gaze_autonomy.human.manipulation import tool_point

    start = w.X_WG.translation().copy()
    bowl = w.X_WO["spoon"].multiply(tool_point("spoon"))
    # ...but its bowl goes over the mug.
    goal = w.X_WO["mug"].translation() + [0.0, 0.0, 0.12] + (start - bowl)

    up = start + [0.0, 0.0, goal[2] - start[2]]

    def carry(t):
        # Lifted, then carried over to the mug.
        s_up, s_over = np.clip((t - 0.5) / 0.5, 0.0, 1.0), np.clip((t - 1.0) / 1.0, 0.0, 1.0)
        p = start + s_up * (up - start) + s_over * (goal - up)
        w.grip(RigidTransform(w.X_WG.rotation(), p), holding="spoon")

    samples = w.run(3.0, carry)
    assert samples[0]["intent"][2] == w.column("pitcher")
    vetoed = [s["t"] for s in samples if s["buttons"][1] > 0]
    assert vetoed and vetoed[0] > 1.0 + w.operator.setup.traits.reaction_s
    assert all(s["intent"][2] == w.column("pitcher") for s in samples)
    assert w.state.veto_reason == "seen: spoon carried to mug"


def test_resting_the_eyes_on_an_object_in_an_idle_period(station):
    w = HandWorld(
        station,
        OperatorConfig(patience_s=0.0, idle_at_start_s=3.0, idle_kinds={"rest_on_object": 1.0}),
    )
    samples = w.run(3.0)
    fixated = {int(s["truth"][3]) for s in samples[30:] if s["truth"][4] == 0}
    assert fixated == {w.column(w.state.idle_object)}
    assert all(s["idle"] == 1.0 and s["intent"][0] == -1 for s in samples)


def test_a_move_arrives_over_its_target_or_low_over_the_table():
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import WorldView, arrived

    names = ("pitcher", "mug", "spoon")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))

    def view(p_spoon):
        p = np.array([[0.3, 0.0, 0.75], [0.22, -0.2, 0.75], p_spoon])
        return WorldView(0.0, names, p, q, np.zeros(3), q[0], held=2)

    stir = Primitive(verb="manipulate", target="pitcher", held="spoon", subverb="stir")
    from gaze_autonomy.human.manipulation import tool_point

    bowl = tool_point("spoon")
    over_pitcher = np.array([0.3, 0.0, 0.95]) - bowl
    assert arrived(view(over_pitcher), "spoon", "pitcher", stir)
    assert not arrived(view(over_pitcher + [0.0, 0.0, 0.3]), "spoon", "pitcher", stir)
    drop = Primitive(verb="manipulate", target="mug", held="spoon", subverb="drop")
    assert not arrived(view(over_pitcher), "spoon", "mug", drop)
    assert arrived(view(np.array([0.5, 0.2, 0.80])), "spoon", "table", None)
    assert not arrived(view(np.array([0.5, 0.2, 0.95])), "spoon", "table", None)


def _first_seen_done(prim, spoon_poses, names=("pitcher", "mug", "spoon"), next_prim=None):
    """Time (s) at which ``prim`` is first seen done while the held spoon follows
    ``spoon_poses`` [(p_WO, R_WO)] at 60 Hz (the gripper 10 cm above it); None if never."""
    from gaze_autonomy.human.world_view import Progress, WorldView, primitive_done

    p_fixed = np.array([[0.3, 0.0, 0.75], [0.22, -0.2, 0.75]])
    q_up = np.array([1.0, 0.0, 0.0, 0.0])
    progress, previous = Progress(), None
    for k, (p, R) in enumerate(spoon_poses):
        q = RotationMatrix(R).ToQuaternion().wxyz()
        view = WorldView(k * DT, names, np.vstack([p_fixed, p]), np.vstack([q_up, q_up, q]),
                         p + [0.0, 0.0, 0.1], q, held=2)
        done, progress = primitive_done(prim, next_prim, view, previous, progress, 0.75)
        if done:
            return k * DT
        previous = view
    return None


def test_a_move_is_done_only_once_the_object_was_seen_carried():
    """A spoon grasped where it already counts as arrived (beside the mug) is not moved yet:
    the move is seen done only after a carry (the closed loop's cleaning_sponge: a bottle
    set down within spraying range of the sponge had its move seen done at the grasp)."""
    from gaze_autonomy.human.activity import Primitive

    move = Primitive(verb="move", target="mug", held="spoon")
    beside = np.array([0.22, -0.12, 0.76])
    R = np.eye(3)
    assert _first_seen_done(move, [(beside, R)] * 60) is None
    s = np.linspace(0.0, 1.0, 60)[:, None]
    carry = beside + [0.0, 0.1, 0.05] - s * np.array([0.0, 0.1, 0.05])  # 11 cm in 1 s
    t = _first_seen_done(move, [(p, R) for p in [*carry, *[beside] * 30]])
    assert t is not None and t >= 1.0


def test_a_lid_lowered_back_onto_its_seat_is_wrong_when_a_set_down_is_meant():
    """Holding the opened pitcher lid, the person wants it set down: the arm lowering it back
    onto the pitcher (a close) is wrong; lifting or carrying it off over the pitcher is not."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import WorldView, seat_offset_m, wrong_action

    names = ("pitcher", "pitcher_lid")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    p_pitcher = np.array([0.3, 0.0, 0.75])
    at_pitcher = WorldView(0.0, names, np.vstack([p_pitcher, p_pitcher]), q, np.zeros(3), q[0],
                           held=-1)
    seat = p_pitcher - seat_offset_m(at_pitcher, "pitcher_lid", "pitcher")[1] * np.array(
        [0.0, 0.0, 1.0])  # the lid's frame where it sits on the seat

    def view(t, offset):
        p_lid = seat + offset
        return WorldView(t, names, np.vstack([p_pitcher, p_lid]), q, p_lid + [0, 0, 0.1], q[0],
                         held=1)

    set_down = Primitive(verb="set_down", target="table", held="pitcher_lid")
    lowering = (view(0.0, [0, 0, 0.013]), view(DT, [0, 0, 0.01]))
    lifting = (view(0.0, [0, 0, 0.01]), view(DT, [0, 0, 0.013]))
    dipping = (view(0.0, [0, 0, 0.035]), view(DT, [0.002, 0, 0.03]))  # a hand's set-down
    carried_off = (view(0.0, [0.0, 0.0, 0.06]), view(DT, [0.0, 0.01, 0.06]))
    assert wrong_action(set_down, lowering[1], lowering[0]) == "pitcher_lid lowered onto pitcher"
    assert not wrong_action(set_down, lifting[1], lifting[0])
    assert not wrong_action(set_down, dipping[1], dipping[0])
    assert not wrong_action(set_down, carried_off[1], carried_off[0])
    close = Primitive(verb="manipulate", target="pitcher", held="pitcher_lid", subverb="close")
    assert not wrong_action(close, lowering[1], lowering[0])


BOTTLE_NAMES = ("spray_bottle", "spray_bottle_cap", "sponge")
P_BOTTLE, P_SPONGE = np.array([0.4, -0.1, 0.79]), np.array([0.7, -0.1, 0.75])
Q_UP = np.array([1.0, 0.0, 0.0, 0.0])


def _cap_seat_W() -> np.ndarray:
    """Where the spray bottle's cap sits seated on the bottle at P_BOTTLE (world, m)."""
    from gaze_autonomy.human.world_view import WorldView, seat_offset_m

    probe = WorldView(0.0, BOTTLE_NAMES, np.vstack([P_BOTTLE, P_BOTTLE, P_SPONGE]),
                      np.tile(Q_UP, (3, 1)), np.zeros(3), Q_UP, held=0)
    return P_BOTTLE - seat_offset_m(probe, "spray_bottle_cap", "spray_bottle")[1] * np.array(
        [0.0, 0.0, 1.0])


def test_a_bottle_has_arrived_to_spray_only_when_its_nozzle_is_aimed_at_the_sponge():
    """Within range is not enough (the closed loop's cleaning_sponge: a pause of the carry
    within 0.4 m of the sponge was seen as arrived, the spray seen done in the move itself)."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import WorldView, arrived

    seat = _cap_seat_W()  # the cap seated on the bottle

    def view(cap_yaw_rad):
        q_cap = np.array([np.cos(cap_yaw_rad / 2), 0.0, 0.0, np.sin(cap_yaw_rad / 2)])
        return WorldView(0.0, BOTTLE_NAMES, np.vstack([P_BOTTLE, seat, P_SPONGE]),
                         np.vstack([Q_UP, q_cap, Q_UP]), P_BOTTLE + [0, 0, 0.2], Q_UP, held=0)

    spray = Primitive(verb="manipulate", target="sponge", held="spray_bottle", subverb="spray")
    assert arrived(view(0.0), "spray_bottle", "sponge", spray)  # the nozzle (+x) at the sponge
    assert arrived(view(np.deg2rad(20.0)), "spray_bottle", "sponge", spray)
    assert not arrived(view(np.deg2rad(90.0)), "spray_bottle", "sponge", spray)
    assert not arrived(view(np.pi), "spray_bottle", "sponge", spray)


def test_the_bottle_lowered_onto_the_table_beside_the_sponge_is_wrong_when_a_spray_is_meant():
    """The closed loop's cleaning sponge (recogniser, seed 0): the arm set the bottle down
    beside the sponge (the free spot nearest the gaze, which is on the sponge) while the
    operator meant to spray it, and no one vetoed, since beside the target was not "away". A
    bottle is never sprayed from the table; its aim moving down high above the table is
    right."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import WorldView, wrong_action

    p_cap = np.array([0.3, 0.2, 0.75])

    def view(t, p_bottle):
        return WorldView(t, BOTTLE_NAMES, np.vstack([p_bottle, p_cap, P_SPONGE]),
                         np.vstack([Q_UP, Q_UP, Q_UP]), p_bottle + [0, 0, 0.1], Q_UP, held=0)

    beside = P_SPONGE + [-0.12, 0.0, 0.0]
    spray = Primitive(verb="manipulate", target="sponge", held="spray_bottle", subverb="spray")
    move = Primitive(verb="move", target="sponge", held="spray_bottle")
    def down_to(z_m):  # the bottle's base 3 mm lower than a step before, z_m above the table
        return view(DT, beside + [0, 0, z_m]), view(0.0, beside + [0, 0, z_m + 0.003])

    for prim in (spray, move):
        assert wrong_action(prim, *down_to(0.012)) == "spray_bottle lowered onto the table"
        assert not wrong_action(prim, *down_to(0.15))  # aiming high above the table


def test_the_spoon_lowered_onto_the_table_beside_the_pitcher_is_wrong_when_a_stir_is_meant():
    """make demo (powdered drink, recogniser, seed 0): the arm set the spoon down beside the
    pitcher (the free spot nearest the gaze, on the pitcher) while the operator meant to stir,
    18 s, and no one vetoed: beside the target was not "away from it". Lowered into the
    pitcher it is right."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import WorldView, footprint_m, wrong_action

    names = ("pitcher", "spoon")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    p_pitcher = np.array([0.4, 0.1, 0.75])

    def down_to(xy_offset, z_m):  # the spoon 3 mm lower than a step before
        def view(t, z):
            p_spoon = p_pitcher + [*xy_offset, z]
            return WorldView(t, names, np.vstack([p_pitcher, p_spoon]), q, p_spoon + [0, 0, 0.1],
                             q[0], held=1)
        return view(DT, z_m), view(0.0, z_m + 0.003)

    stir = Primitive(verb="manipulate", target="pitcher", held="spoon", subverb="stir")
    beside = (footprint_m("pitcher") + 0.03, 0.0)
    assert wrong_action(stir, *down_to(beside, 0.012)) == "spoon lowered onto the table"
    assert not wrong_action(stir, *down_to((0.01, 0.0), 0.06))  # into the pitcher


def test_a_slanted_lowering_into_the_pitcher_is_not_a_stir_but_circling_is():
    """The executor's move lowered the spoon into the pitcher at a slant (8 cm sideways) after
    a pause above it: with the horizontal path alone that was a stir seen done, one primitive
    early. A stir is circling: the path's heading turns."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.manipulation import tool_point

    stir = Primitive(verb="manipulate", target="pitcher", held="spoon", subverb="stir")
    inside = np.array([0.3, 0.0, 0.90]) - tool_point("spoon")
    R = np.eye(3)
    s = np.linspace(0.0, 1.0, 180)[:, None]
    lowering = inside + [-0.05, 0.0, 0.10] + s * np.array([0.08, 0.0, -0.15])
    # ... and settles with contact jitter, 3 mm back and forth.
    rest = [inside + [0.03 + 0.003 * (-1) ** k, 0.0, -0.05] for k in range(60)]
    assert _first_seen_done(stir, [(p, R) for p in [*lowering, *rest]]) is None
    a = np.linspace(0.0, 4 * np.pi, 240)  # two 1 cm circles in 4 s, as the executor stirs
    circles = inside + 0.01 * np.column_stack([np.cos(a) - 1.0, np.sin(a), 0 * a])
    t = _first_seen_done(stir, [(p, R) for p in [*circles, *[circles[-1]] * 30]])
    assert t is not None and t >= 4.0  # seen once it stopped circling


def test_a_drop_is_seen_done_when_the_spoon_has_rolled_back_not_at_the_roll():
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.manipulation import tool_point

    drop = Primitive(verb="manipulate", target="mug", held="spoon", subverb="drop")
    bowl_W = np.array([0.22, -0.2, 0.88])

    def posed(angle):
        R = RotationMatrix.MakeXRotation(angle).matrix()
        return bowl_W - R @ tool_point("spoon"), R  # rolled about the bowl

    roll = np.deg2rad(45.0) * np.concatenate(
        [np.linspace(0, 1, 60), np.ones(60), np.linspace(1, 0, 60), np.zeros(30)])
    poses = [posed(a) for a in roll]
    assert _first_seen_done(drop, poses[:120]) is None  # rolled and paused: not over
    t = _first_seen_done(drop, poses)
    assert t is not None and t >= 3.0


def test_the_nearest_grasp_distance_is_remembered_per_view_and_not_carried_by_replace():
    from dataclasses import replace

    from gaze_autonomy.human.world_view import WorldView, _grasp_points

    names = ("mug", "spoon")
    p = np.array([[0.5, 0.0, 0.75], [0.6, 0.2, 0.75]])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    view = WorldView(0.0, names, p, q, np.array([0.5, 0.1, 0.9]), q[0], held=-1)
    points = _grasp_points("spoon")  # (F, 3) in the spoon's frame; here unrotated
    expected = float(np.min(np.linalg.norm(p[1] + points - view.p_WG, axis=1)))
    assert view.nearest_grasp_distance_m("spoon") == pytest.approx(expected, abs=1e-12)
    assert view.nearest_grasp_distance_m("spoon") is view.nearest_grasp_distance_m("spoon")
    moved = replace(view, p_WG=view.p_WG + [0.0, 0.0, 0.1])
    assert moved.nearest_grasp_distance_m("spoon") != view.nearest_grasp_distance_m("spoon")


def test_a_lift_is_done_when_the_tube_is_out_or_the_head_stopped_off_its_seat():
    """The person draws the 12 cm dip tube out in one rise; the arm lifts the head 5 cm and
    holds it (the closed loop's cleaning_sponge: the operator waited its whole patience for
    9 cm while the recogniser had the executor insert and screw the head back)."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import (
        LIFTED_M,
        OFF_SEAT_M,
        Progress,
        WorldView,
        primitive_done,
    )

    seat = _cap_seat_W()
    lift = Primitive(verb="manipulate", target="spray_bottle", held="spray_bottle_cap",
                     subverb="lift")

    def first_done(heights):
        progress, previous = Progress(), None
        for k, h in enumerate(heights):
            p_cap = seat + [0.0, 0.0, h]
            view = WorldView(k * DT, BOTTLE_NAMES, np.vstack([P_BOTTLE, p_cap, P_SPONGE]),
                             np.tile(Q_UP, (3, 1)), p_cap + [0.0, 0.0, 0.05], Q_UP, held=1)
            done, progress = primitive_done(lift, None, view, previous, progress, 0.75)
            if done:
                return k * DT, h
            previous = view
        return None

    rise = list(np.linspace(0.0, 0.05, 60))  # 5 cm in 1 s
    stopped = first_done(rise + [0.05] * 30)
    assert stopped is not None and stopped[0] >= 1.0 and OFF_SEAT_M < stopped[1] < LIFTED_M
    drawn = first_done(list(np.linspace(0.0, 0.13, 120)))  # one rise: done once past LIFTED_M
    assert drawn is not None and drawn[1] > LIFTED_M
    assert first_done([0.02] * 60) is None  # stopped, but not off the seat


def test_the_same_pair_proposed_for_the_next_primitive_is_confirmed_again(station):
    """Confirm mode: the stir and then the scoop in the pitcher are both 'manipulate pitcher'.
    The operator confirms the proposal for each (it had confirmed the stir's and then never
    the scoop's: the proposal had not changed)."""
    w = HandWorld(station)
    proposal = [float(VERBS.index("manipulate")), float(w.column("pitcher"))]
    w.operator.GetInputPort("proposal").FixValue(w.context, proposal)
    stir, scoop = 5, 6
    assert w.operator.setup.primitives[stir].subverb == "stir"
    assert w.operator.setup.primitives[scoop].subverb == "scoop"
    # The spoon in the gripper, its bowl in the pitcher (the world of a stir).
    w.held = w.handles.object_index("spoon")
    w.put("spoon", lifted(w.X_WO["pitcher"], 0.05))
    w.skip_to(stir)
    t0 = w.context.get_time()
    samples = w.run(t0 + 1.5)
    assert samples[-1]["intent"][0] == stir
    first = [s["t"] for s in samples if s["buttons"][0] > 0]
    assert first, "the stir's proposal was not confirmed"
    w.skip_to(scoop)
    t1 = w.context.get_time()
    again = [s["t"] for s in w.run(t1 + 1.5) if s["buttons"][0] > 0 and s["t"] > t1 + 0.1]
    assert again, "the scoop's proposal (the same pair) was not confirmed"


def test_the_move_to_the_wanted_manipulations_target_is_confirmed_unless_there(station):
    """Confirm mode (cleaning sponge, recogniser, operator seed 5): past its patience for
    "move mug" the operator wanted the pour and refused every "move mug" proposed, which the
    pour needs first (64 vetoes, the run stalled). The move of the held object to the target
    of the manipulation wanted is confirmed; with the object already over the target it is
    refused (a move there again would only take it out and back)."""
    w = HandWorld(station)
    stir = 5
    assert w.operator.setup.primitives[stir].subverb == "stir"
    move = [float(VERBS.index("move")), float(w.column("pitcher"))]
    w.held = w.handles.object_index("spoon")
    w.skip_to(stir)
    X_away = RigidTransform(w.X_WO["pitcher"].rotation(),
                            w.X_WO["pitcher"].translation() + [0.0, -0.25, 0.15])
    w.put("spoon", X_away)
    w.operator.GetInputPort("proposal").FixValue(w.context, move)
    t0 = w.context.get_time()
    samples = w.run(t0 + 1.5)
    assert [s for s in samples if s["buttons"][0] > 0], "the move first was not confirmed"
    assert not [s for s in samples if s["buttons"][1] > 0]
    # Its bowl in the pitcher: there.
    from gaze_autonomy.human.world_view import arrived, working_point_W

    w.put("spoon", lifted(w.X_WO["pitcher"], 0.05))
    w.operator.GetInputPort("proposal").FixValue(w.context, [math.nan, math.nan])
    w.run(w.context.get_time() + 0.1)
    bowl = working_point_W(w.state.previous_view, "spoon", "stir")
    shift = w.X_WO["pitcher"].translation() - bowl
    w.put("spoon", RigidTransform(w.X_WO["spoon"].rotation(),
                                  w.X_WO["spoon"].translation() + [shift[0], shift[1], 0.0]))
    w.run(w.context.get_time() + 2.0)
    assert arrived(w.state.previous_view, "spoon", "pitcher", w.operator.setup.primitives[stir])
    w.operator.GetInputPort("proposal").FixValue(w.context, move)
    t1 = w.context.get_time()
    samples = w.run(t1 + 1.5)
    assert [s for s in samples if s["buttons"][1] > 0], "the move there again was not refused"
    assert not [s for s in samples if s["buttons"][0] > 0 and s["t"] > t1 + 0.1]


def test_a_press_answers_only_the_proposal_still_shown(station):
    """Confirm mode (instant coffee, recogniser, seed 0): a proposal replaced before the
    operator's reaction time had passed was answered anyway, the confirm meant for
    "manipulate pitcher" going to what was shown next. The operator presses only for the
    proposal still shown: the intended one replaced at once by another gets neither a
    confirm nor that proposal's veto; shown long enough, it is confirmed."""
    w = HandWorld(station)
    stir = 5
    w.held = w.handles.object_index("spoon")
    w.put("spoon", lifted(w.X_WO["pitcher"], 0.05))
    w.skip_to(stir)
    wanted = [float(VERBS.index("manipulate")), float(w.column("pitcher"))]
    other = [float(VERBS.index("set_down")), float(w.column("table"))]
    reaction = w.operator.setup.traits.reaction_s
    t0 = w.context.get_time()
    w.operator.GetInputPort("proposal").FixValue(w.context, wanted)
    w.run(t0 + 0.3 * reaction)  # shown for less than the reaction time...
    w.operator.GetInputPort("proposal").FixValue(w.context, [math.nan, math.nan])
    samples = w.run(t0 + 1.5)  # ... then nothing shown: no press at all
    assert not [s for s in samples if s["buttons"][0] > 0 or s["buttons"][1] > 0]
    t1 = w.context.get_time()
    w.operator.GetInputPort("proposal").FixValue(w.context, other)
    w.run(t1 + 0.3 * reaction)  # the other one, replaced by the wanted one before its veto
    w.operator.GetInputPort("proposal").FixValue(w.context, wanted)
    samples = w.run(t1 + 1.5)
    assert not [s for s in samples if s["buttons"][1] > 0], "the other's veto hit the wanted"
    assert [s for s in samples if s["buttons"][0] > 0], "the wanted one was not confirmed"


def test_a_wobble_is_neither_a_stop_nor_a_spray():
    """The closed loop's cleaning sponge (intent trigger): the heavy bottle wobbled in the
    gripper, its speed dipped below the rest speed for a frame while it was carried high
    over the table, already within spraying range and aimed; the move was seen done there,
    and the rest of the carry's turning was taken for the spray's nods. A bottle arrives to
    spray once lowered, and a spray needs it turned away from how it came in
    (SPRAY_SEEN_AWAY_RAD)."""
    from gaze_autonomy.human.activity import Primitive

    names = ("sponge", "mug", "spray_bottle")  # _first_seen_done's sponge at (0.3, 0, 0.75)
    move = Primitive(verb="move", target="sponge", held="spray_bottle")
    spray = Primitive(verb="manipulate", target="sponge", held="spray_bottle", subverb="spray")
    R = np.eye(3)
    start, above, end = (np.array([0.55, 0.2, 1.0]), np.array([0.3, 0.2, 1.0]),
                         np.array([0.3, 0.2, 0.79]))
    across = [start + (above - start) * k / 100 for k in range(101)]  # 0.25 m in 1.7 s
    across[60] = across[59]  # a frame without motion, already within range and aimed
    down = [above + (end - above) * k / 50 for k in range(1, 51)]
    assert _first_seen_done(move, [(p, R) for p in across], names, spray) is None
    t = _first_seen_done(move, [(p, R) for p in across + down + [end] * 30], names, spray)
    assert t is not None and t >= 2.5

    t_s = np.arange(180) / 60
    wobble = [RotationMatrix.MakeXRotation(np.deg2rad(1.0) * np.sin(4 * np.pi * t)).matrix()
              for t in t_s]  # +-1 degree at 2 Hz for 3 s
    assert _first_seen_done(spray, [(end, Rk) for Rk in wobble] + [(end, R)] * 30,
                            names) is None
    nods = np.deg2rad(5.0) * np.abs(np.sin(2 * np.pi * t_s))  # three 5-degree nods in 3 s
    t = _first_seen_done(spray, [(end, RotationMatrix.MakeYRotation(a).matrix())
                                 for a in nods] + [(end, R)] * 30, names)
    assert t is not None


def test_a_pour_from_a_bottle_held_above_the_mug_is_seen():
    """The executor pours the spray bottle upright above the mug, 3 cm clear of its rim: the
    neck (its pour point) is 24 cm over the mug's top. From 18 cm (ARRIVED_ABOVE_TOP_M) the
    operator saw neither the move arrive nor the pour, and waited its patience twice."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.hands import working_point_local

    names = ("sponge", "mug", "spray_bottle")  # _first_seen_done's mug at (0.22, -0.2, 0.75)
    pour = Primitive(verb="manipulate", target="mug", held="spray_bottle", subverb="pour")
    move = Primitive(verb="move", target="mug", held="spray_bottle")
    neck = working_point_local("pour", "spray_bottle")
    base = np.array([0.22, -0.2, 0.75 + 0.0813 + 0.03]) - [neck[0], neck[1], 0.0]
    start = base + [0.2, 0.1, 0.0]
    carry = [(start + (base - start) * k / 60, np.eye(3)) for k in range(61)]
    assert _first_seen_done(move, carry + [(base, np.eye(3))] * 20, names, pour) is not None

    def tilted(a):  # about the neck, which stays put
        R = RotationMatrix.MakeYRotation(a).matrix()
        return base + neck - R @ neck, R

    tilt = np.deg2rad(75.0) * np.concatenate(
        [np.linspace(0, 1, 150), np.ones(48), np.linspace(1, 0, 150), np.zeros(30)])
    assert _first_seen_done(pour, [tilted(a) for a in tilt], names) is not None


def test_the_held_pitcher_taken_away_from_the_mug_is_wrong_when_a_pour_is_meant():
    """Holding the pitcher, the person wants to pour into the mug; the arm set it down on the
    table instead (the closed loop's powdered drink, recogniser, 43726b7: the set-down ran
    5 s to its end unvetoed, since only its last lowering beside the mug was seen as wrong).
    Carried away from the mug, it is wrong as soon as it is RECEDE_M farther than it has
    been; carried to the mug, stirred about inside it, or at rest away from it, it is not."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import (
        RECEDE_M,
        WorldView,
        carried_off,
        target_distance_m,
    )

    names = ("pitcher", "mug")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    p_mug = np.array([0.22, -0.2, 0.75])

    def view(t, p_pitcher):
        return WorldView(t, names, np.vstack([p_pitcher, p_mug]), q,
                         np.asarray(p_pitcher) + [0, 0, 0.15], q[0], held=0)

    pour = Primitive(verb="manipulate", target="mug", held="pitcher", subverb="pour")

    def first_wrong(path):
        nearest, before = np.nan, None
        for k, p in enumerate(path):
            v = view(k * DT, p)
            d = target_distance_m(pour, v)
            nearest = d if nearest != nearest else min(nearest, d)
            if carried_off(pour, v, before, nearest):
                return k
            before = v
        return None

    start = np.array([0.5, 0.1, 0.80])
    s = np.linspace(0.0, 1.0, 120)[:, None]
    away = start + s * np.array([0.2, 0.15, 0.0])  # 25 cm in 2 s, away from the mug
    k = first_wrong(away)
    assert k is not None
    moved = np.linalg.norm(away[k] - start)
    assert RECEDE_M < moved < RECEDE_M + 0.03
    toward = start + s * (p_mug + [0.15, 0.0, 0.25] - start)
    assert first_wrong(toward) is None
    circle = [p_mug + [0.09, 0.0, 0.2] + 0.02 * np.array([np.cos(a), np.sin(a), 0.0])
              for a in np.linspace(0, 4 * np.pi, 120)]
    assert first_wrong(circle) is None
    assert first_wrong([away[-1]] * 30) is None  # at rest, away from the mug
    # Nothing intended for the mug: a set-down may take it anywhere.
    set_down = Primitive(verb="set_down", target="table", held="pitcher")
    assert np.isnan(target_distance_m(set_down, view(0.0, start)))


def _first_taken_from_act(prim, views):
    """Index of the first view in which the operator sees ``prim``'s held object taken from
    where it settled for the act (as the operator's state keeps the settled point); None if
    never."""
    from gaze_autonomy.human.world_view import settled_for_act, taken_from_act

    settled, before = None, None
    for k, v in enumerate(views):
        if settled is None:
            settled = settled_for_act(prim, v, before)
        if taken_from_act(prim, v, before, settled):
            return k
        before = v
    return None


def test_the_spoon_lifted_out_of_the_pitcher_is_wrong_as_it_leaves_when_a_stir_is_meant():
    """The closed loop (powdered drink, recogniser): the spoon rested in the pitcher for the
    stir, the arm lifted it out to set it down, and the veto came only when it was lowered
    onto the table 20 cm away. Seen as it clears the rim; the stir's own circles, the scoop's
    dip and lift, and a spoon lowered deeper before it settles are not."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.manipulation import tool_point
    from gaze_autonomy.human.world_view import WorldView
    from gaze_autonomy.scene.catalogue import object_spec

    names = ("pitcher", "spoon")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (2, 1))
    p_pitcher = np.array([0.4, 0.1, 0.75])
    top_z = p_pitcher[2] + object_spec("pitcher").extents_m[2]
    bowl_in = np.array([0.4, 0.1, top_z - 0.04])  # 4 cm below the rim, on the axis

    def views(bowl_path):
        out = []
        for k, bowl in enumerate(bowl_path):
            p_spoon = np.asarray(bowl) - tool_point("spoon")
            out.append(WorldView(k * DT, names, np.vstack([p_pitcher, p_spoon]), q,
                                 p_spoon + [0, 0, 0.1], q[0], held=1))
        return out

    stir = Primitive(verb="manipulate", target="pitcher", held="spoon", subverb="stir")
    s = np.linspace(0.0, 1.0, 60)[:, None]
    lowered = bowl_in + [0.0, 0.0, 0.06] - s * [0.0, 0.0, 0.06]  # in from 2 cm above the rim
    rest = [bowl_in] * 30
    a = np.linspace(0.0, 4 * np.pi, 240)
    circles = bowl_in + 0.01 * np.column_stack([np.cos(a) - 1.0, np.sin(a), 0 * a])
    up = bowl_in + np.linspace(0.0, 0.25, 150)[:, None] * [0.0, 0.0, 1.0]  # 0.1 m/s
    path = [*lowered, *rest, *circles, *rest]
    assert _first_taken_from_act(stir, views(path)) is None
    k = _first_taken_from_act(stir, views([*path, *up]))
    assert k is not None
    bowl_z = path[-1][2] + (k - len(path)) * 0.25 / 149
    assert top_z < bowl_z < top_z + 0.04  # seen as it clears the rim, not at the table
    scoop = Primitive(verb="manipulate", target="pitcher", held="spoon", subverb="scoop")
    dip = bowl_in + np.concatenate([np.linspace(0, -0.02, 40), np.linspace(-0.02, 0.015, 60),
                                    np.full(30, 0.015)])[:, None] * [0.0, 0.0, 1.0]
    assert _first_taken_from_act(scoop, views([*rest, *dip])) is None
    # Passing through without a pause (not settled for the stir): nothing to see yet; with
    # a pause, the same lift out is seen.
    assert _first_taken_from_act(stir, views([*lowered, *lowered[-2::-1]])) is None
    assert _first_taken_from_act(stir, views([*lowered, *rest, *lowered[::-1]])) is not None
    # At rest beside the pitcher's wall, below its rim (in the act's region, not over the
    # opening): the arm lifts it over and in first, which is no leaving.
    from gaze_autonomy.human.world_view import radius_m

    beside = bowl_in + [radius_m("pitcher") + 0.03, 0.0, 0.0]
    lift_over = beside + np.linspace(0.0, 0.1, 60)[:, None] * [0.0, 0.0, 1.0]
    assert _first_taken_from_act(stir, views([beside] * 30 + list(lift_over))) is None


def test_the_spray_bottle_carried_off_its_aim_is_wrong_as_it_goes_when_a_spray_is_meant():
    """The closed loop (cleaning sponge, recogniser, seed 0): the move left the bottle aimed
    at the sponge 20 cm off, the arm then carried it to a spot beside the sponge to set it
    down (within spraying range all the way), and the veto came only at the table. Seen once
    its pivot has gone SPRAY_DRIFT_M; the spray's own tilt about that pivot is not."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.world_view import SPRAY_DRIFT_M, WorldView
    from gaze_autonomy.scene.catalogue import SPRAY_PIVOT_HEIGHT_M

    seat_B = _cap_seat_W() - P_BOTTLE  # the cap's origin in the (upright) bottle's frame
    start = P_SPONGE + [-0.2, 0.0, 0.04]  # 20 cm off, 4 cm above the table, nozzle (+x) aimed

    def view(t, p_bottle, tilt_rad=0.0):
        # Tilted about the y axis through the pivot (toward the nozzle's side, +x).
        R = RotationMatrix.MakeYRotation(tilt_rad)
        pivot = np.asarray(p_bottle) + [0, 0, SPRAY_PIVOT_HEIGHT_M]
        p_b = pivot + R.multiply(np.asarray(p_bottle) - pivot)
        p_cap = p_b + R.multiply(seat_B)
        q_b = R.ToQuaternion().wxyz()
        return WorldView(t, BOTTLE_NAMES, np.vstack([p_b, p_cap, P_SPONGE]),
                         np.vstack([q_b, q_b, Q_UP]), p_b + R.multiply([0, 0, 0.2]), q_b,
                         held=0)

    spray = Primitive(verb="manipulate", target="sponge", held="spray_bottle", subverb="spray")
    rest = [view(k * DT, start) for k in range(30)]
    tilt = np.deg2rad(40.0) * np.concatenate([np.linspace(0, 1, 60), np.ones(60),
                                              np.linspace(1, 0, 60), np.zeros(30)])
    sprayed = [view((30 + k) * DT, start, a) for k, a in enumerate(tilt)]
    assert _first_taken_from_act(spray, [*rest, *sprayed]) is None
    s = np.linspace(0.0, 1.0, 90)[:, None]
    spot = P_SPONGE + [-0.1, 0.08, 0.0]  # beside the sponge, still within spraying range
    carried = [view((30 + k) * DT, p) for k, p in enumerate(start + s * (spot - start))]
    k = _first_taken_from_act(spray, [*rest, *carried])
    assert k is not None
    drift = np.linalg.norm(carried[k - 30].pose("spray_bottle")[0] - start)
    assert SPRAY_DRIFT_M < drift < SPRAY_DRIFT_M + 0.01
    # Left by the move at its farthest, 25-27 cm off, it has settled all the same.
    off = P_SPONGE + [-0.265, 0.0, 0.04]
    away = [view(k * DT, p) for k, p in enumerate([off] * 30 + list(off + s * (spot - off)))]
    assert _first_taken_from_act(spray, away) is not None
    # Farther off than the arm's move leaves it, it is carried nearer first: not settled.
    far = P_SPONGE + [-0.35, 0.0, 0.04]
    nearer = [view(k * DT, p) for k, p in enumerate([far] * 30 + list(far + s * (start - far)))]
    assert _first_taken_from_act(spray, nearer) is None


def test_after_a_veto_the_way_back_to_the_act_is_not_vetoed_as_leaving():
    """Powdered drink, recogniser, seed 0: the spoon's lift out of the pitcher (a set-down
    instead of the stir) was vetoed as it cleared the rim; the arm's move back into the
    pitcher then rose first and was vetoed as "lifted out" again. The operator vetoes the
    first lift, and after its veto no longer looks for leaving during that intent, only for
    the object carried farther from where it settled than it has come back."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.manipulation import tool_point
    from gaze_autonomy.human.operator_model import _update_buttons, initial_state
    from gaze_autonomy.human.world_view import WorldView
    from gaze_autonomy.scene.catalogue import object_spec

    names = ("pitcher", "pitcher_lid", "mug", "spoon")
    setup = operator_setup(load_activity("powdered_drink"), names)
    state = initial_state(setup)
    stir = Primitive(verb="manipulate", target="pitcher", held="spoon", subverb="stir")
    state.intent_key = (5, "manipulate", "pitcher", "spoon", False)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    p_pitcher = np.array([0.4, 0.1, 0.75])
    p_lid, p_mug = np.array([0.3, 0.3, 0.75]), np.array([0.2, -0.2, 0.75])
    bowl_in = p_pitcher + [0.0, 0.0, object_spec("pitcher").extents_m[2] - 0.04]
    rng = np.random.default_rng(0)
    path = [bowl_in] * 30 + list(bowl_in + np.linspace(0, 0.08, 48)[:, None] * [0, 0, 1.0])
    path += [path[-1]] * 60  # stopped by the veto, above the rim
    path += list(path[-1] + np.linspace(0, 0.25, 150)[:, None] * [0, 0, 1.0])  # the way back
    vetoes_at = []

    def watch(bowls, start=0):
        for k, bowl in enumerate(bowls, start=start):
            p_spoon = bowl - tool_point("spoon")
            view = WorldView(k * DT, names, np.vstack([p_pitcher, p_lid, p_mug, p_spoon]), q,
                             p_spoon + [0, 0, 0.1], q[0], held=3)
            before = state.vetoes
            _update_buttons(setup, state, stir, view, k * DT, None, rng, np.array([0, 0, 1.6]))
            if state.vetoes > before:
                vetoes_at.append(k)
            state.previous_view = view

    watch(path)
    assert len(vetoes_at) == 1 and vetoes_at[0] < 30 + 48 + 60
    assert "lifted out of pitcher" in state.veto_reason
    # Then carried off sideways instead (another set-down, powdered drink, recogniser,
    # seed 1: seen only at the table before): wrong once 3 cm farther than it came back.
    watch(list(path[-1] + np.linspace(0, 0.2, 120)[:, None] * [1.0, 0, 0]), start=len(path))
    assert len(vetoes_at) == 2 and "carried farther from pitcher again" in state.veto_reason
    moved = (vetoes_at[1] - len(path)) * 0.2 / 119
    assert 0.03 < moved < 0.12  # 3 cm, the evidence and the reaction time at 0.1 m/s


def test_the_spoon_lowered_into_the_mug_from_above_is_wrong_when_the_pitcher_is_meant():
    """make demo at 2797fc7: the spoon, grasped 14 cm from the mug, was lifted 37 cm, carried
    across high above everything and lowered straight into the mug while the person wanted
    it in the pitcher: no step closed in horizontally while over the mug, and no one vetoed
    for 15 s. Lowered into the mug it is wrong; lowered into the pitcher, and the carry
    across high above the mug, are not."""
    from gaze_autonomy.human.activity import Primitive
    from gaze_autonomy.human.manipulation import tool_point
    from gaze_autonomy.human.world_view import WorldView, wrong_action

    names = ("pitcher", "mug", "spoon")
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    p_pitcher, p_mug = np.array([0.4, 0.1, 0.75]), np.array([0.22, -0.2, 0.75])

    def view(t, bowl):
        p_spoon = np.asarray(bowl) - tool_point("spoon")
        return WorldView(t, names, np.vstack([p_pitcher, p_mug, p_spoon]), q,
                         p_spoon + [0, 0, 0.1], q[0], held=2)

    move = Primitive(verb="move", target="pitcher", held="spoon")

    def first_wrong(path):
        for k in range(1, len(path)):
            wrong = wrong_action(move, view(k * DT, path[k]), view((k - 1) * DT, path[k - 1]))
            if wrong:
                return k, wrong
        return None

    s = np.linspace(0.0, 1.0, 120)[:, None]
    down_into_mug = p_mug + [0.0, 0.0, 0.37] - s * [0.0, 0.0, 0.30]
    k, wrong = first_wrong(down_into_mug)
    assert wrong == "spoon carried to mug"
    assert down_into_mug[k][2] > p_mug[2] + 0.1  # seen on the way down, well above it
    across_high = np.array([0.19, -0.06, 1.12]) + s * ([0.22, -0.2, 1.12] - np.array(
        [0.19, -0.06, 1.12]))
    assert first_wrong(across_high) is None
    down_into_pitcher = p_pitcher + [0.0, 0.0, 0.37] - s * [0.0, 0.0, 0.30]
    assert first_wrong(down_into_pitcher) is None
