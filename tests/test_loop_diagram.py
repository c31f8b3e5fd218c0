"""The closed-loop diagram: a short stretch of the powdered drink as a smoke test, the
recogniser's probabilities reaching the executor, the overlays, the committed diagrams."""

from pathlib import Path

import numpy as np
import pytest

from gaze_autonomy.loop.diagram import build_loop_diagram
from gaze_autonomy.loop.records import LoopRun
from gaze_autonomy.loop.run import run_loop
from gaze_autonomy.recording.types import VERBS
from gaze_autonomy.scene.scenario import head_sphere_centre_W
from gaze_autonomy.scene.station import make_simulator

REPO = Path(__file__).resolve().parents[1]


def test_under_the_intent_trigger_the_first_reach_fires_at_the_operators_go_time():
    # Stopped right after the first trigger, before the executor plans it.
    out = run_loop("powdered_drink", "intent", seed=0, max_time_s=4.0,
                   until=lambda log: any(e.kind == "trigger" for e in log.events))
    run = out.run
    assert isinstance(run, LoopRun) and run.trigger == "intent" and not run.completed
    onset = [e for e in run.events if e.kind == "intent_onset"]
    assert (onset[0].verb, onset[0].target) == ("reach", "pitcher_lid")
    triggers = [e for e in run.events if e.kind == "trigger"]
    assert len(triggers) == 1
    first = triggers[0]
    assert (first.verb, first.target, first.correct, first.during_idle) == (
        "reach", "pitcher_lid", True, False)
    # The intent's go time is its onset + the eyes' arrival + the lead (~0.56 s); the executor
    # arms after its dwell (0.25 s) and plans at its next 10 ms update.
    go_s = out.samples.intent[-1, 6]
    assert first.t_s == pytest.approx(go_s + 0.25, abs=0.03)
    assert first.latency_ms == pytest.approx((first.t_s - onset[0].t_s) * 1e3)
    assert run.count("veto") == run.count("safety_violation") == run.wrong_triggers == 0
    assert out.sim_time_s == pytest.approx(first.t_s, abs=0.01)
    # The operator's samples, one per 60 Hz update from t = 0.
    t = out.samples.t_s
    assert np.allclose(np.diff(t), 1 / 60) and t[0] == 0.0 and t[-1] <= out.sim_time_s
    assert out.samples.uv_px.shape == (len(t), 2) and out.samples.truth.shape == (len(t), 5)
    assert out.status[-1][1] == "planning: reach pitcher_lid"


def test_the_recogniser_output_reaches_the_executor_in_its_slots():
    parts = build_loop_diagram("powdered_drink", "recogniser", seed=0)
    # The gaze sensor finds the gaze object the way the model was trained to (its card's cone).
    cone_deg = parts.trained.feature_config.gaze_cone_deg
    assert cone_deg > 0.0 and parts.sensor._cone_rad == pytest.approx(np.radians(cone_deg))
    simulator = make_simulator(parts.diagram, parts.handles)
    simulator.Initialize()
    root = simulator.get_mutable_context()
    simulator.AdvanceTo(1.4)  # the 1.25 s window is full
    rec = parts.recogniser.GetMyContextFromRoot(root)
    ex = parts.executor.GetMyContextFromRoot(root)
    order = parts.extractor.GetOutputPort("object_order").Eval(
        parts.extractor.GetMyContextFromRoot(root))
    pair = parts.recogniser.GetOutputPort("pair_probabilities").Eval(rec)
    p = parts.executor.GetInputPort("pair_probabilities").Eval(ex)
    names = parts.executor.GetInputPort("target_names").Eval(ex)
    assert np.isfinite(pair).all() and pair.sum() == pytest.approx(1.0, abs=1e-5)
    assert names == (*order[:3], "table")
    assert np.allclose(p, pair)  # the bundled model's classes are the executor's slot order
    # The person wants the pitcher lid (and looks at it): reach is the verb, the lid or its
    # pitcher the target.
    best = int(np.argmax(p))
    assert VERBS[best // 4] == "reach" and names[best % 4] in ("pitcher_lid", "pitcher")
    # The operator's hands are empty and so is the gripper: no hand object yet.
    hands = parts.hand_objects.GetOutputPort("hand_objects").Eval(
        parts.hand_objects.GetMyContextFromRoot(root))
    assert hands.tolist() == [-1.0, -1.0]
    # The executor plans round the operator's head where the operator holds it, as the
    # safety monitor checks it (not where the scenario has it).
    X_WH = parts.operator.GetOutputPort("head_pose").Eval(
        parts.operator.GetMyContextFromRoot(root)).GetAsMatrix4()
    snapshot = parts.executor._snapshot(ex, parts.executor.state(ex), root.get_time())
    np.testing.assert_allclose(snapshot.p_W_head, head_sphere_centre_W(parts.scenario, X_WH))
    assert np.linalg.norm(snapshot.p_W_head - head_sphere_centre_W(parts.scenario)) > 1e-4


def test_the_overlays_exist_from_the_first_frame():
    from pydrake.geometry import Meshcat

    from gaze_autonomy.viz.overlays import LoopOverlays

    meshcat = Meshcat()
    parts = build_loop_diagram("powdered_drink", "intent", seed=0, meshcat=meshcat)
    paths = ["/loop/ray", "/loop/hit"] + [f(n) for n in parts.object_names
                                          for f in (LoopOverlays.halo_path, LoopOverlays.fill_path)]
    assert all(meshcat.HasPath(p) for p in paths)  # created with the system, before any frame
    meshcat.StartRecording(frames_per_second=30.0, set_visualizations_while_recording=False)
    simulator = make_simulator(parts.diagram, parts.handles)
    simulator.Initialize()  # the first frame (t = 0) is published here
    simulator.AdvanceTo(0.5)
    meshcat.StopRecording()
    meshcat.PublishRecording()
    page = meshcat.StaticHtml()
    assert all(meshcat.HasPath(p) for p in paths)
    assert "loop" in page and len(page) > 100_000


def test_committed_diagrams_match_the_code(tmp_path):
    """diagrams/*.dot are what `gaze-autonomy diagram --out diagrams/` writes today."""
    from gaze_autonomy.loop.commands import diagram_builders, export_diagrams

    written = export_diagrams(tmp_path)
    names = sorted(diagram_builders())
    assert sorted(p.stem for p in written if p.suffix == ".dot") == names
    for name in names:
        committed = REPO / "diagrams" / f"{name}.dot"
        assert (tmp_path / f"{name}.dot").read_text() == committed.read_text(), (
            f"the {name} diagram changed: run `gaze-autonomy diagram --out diagrams/` and "
            "commit the result")
    loop = (tmp_path / "loop_recogniser.dot").read_text()
    for system in ("operator", "gaze_rays", "gaze_sensor", "features", "recogniser",
                   "recogniser_to_executor", "executor", "safety_monitor", "station"):
        assert system in loop


def test_an_activity_added_as_yaml_alone_runs_in_closed_loop(tmp_path):
    """A new activity file naming a shipped scenario: nothing in the loop is written per
    activity; its first primitive is intended and triggered (the recogniser watching)."""
    activity = tmp_path / "stir_the_mug.yaml"
    activity.write_text(
        "name: stir_the_mug\nscenario: powdered_drink\nobjects: [mug, spoon]\nactions:\n"
        "  - name: stir\n    steps:\n"
        "      - dominant: {verb: reach, target: spoon}\n"
        "      - dominant: {verb: move, target: mug, held: spoon}\n"
        "      - dominant: {verb: manipulate, subverb: stir, target: mug, held: spoon}\n"
        "      - dominant: {verb: set_down, target: table, held: spoon}\n")
    out = run_loop(activity, "intent", seed=1, max_time_s=4.0, watch_recogniser=True,
                   until=lambda log: any(e.kind == "trigger" for e in log.events))
    assert out.run.scenario == "stir_the_mug" and out.run.n_primitives == 4
    (first,) = [e for e in out.run.events if e.kind == "trigger"]
    assert (first.verb, first.target, first.correct) == ("reach", "spoon", True)


def test_in_confirm_mode_the_operator_sees_the_armed_pair_and_confirms_it():
    """confirm_required: the executor shows the armed pair (current_primitive), the operator
    presses confirm after a reaction time because it is what they want, and only then is it
    planned (before the fix the armed pair was never shown, so nothing was ever planned)."""
    import dataclasses

    from gaze_autonomy.autonomy.config import load_executor_config

    config = dataclasses.replace(load_executor_config(), confirm_required=True)
    out = run_loop("powdered_drink", "intent", seed=0, max_time_s=6.0, executor_config=config,
                   until=lambda log: any(e.kind == "trigger" for e in log.events))
    (first,) = [e for e in out.run.events if e.kind == "trigger"]
    assert (first.verb, first.target, first.correct) == ("reach", "pitcher_lid", True)
    assert any(text == "armed: reach pitcher_lid" for _, text in out.status)
    confirm = out.samples.buttons[:, 0] > 0.5
    assert confirm.any() and out.samples.t_s[np.argmax(confirm)] <= first.t_s
    go_s = out.samples.intent[-1, 6]
    assert first.t_s > go_s + 0.25 + 0.1  # the dwell, then the operator's reaction


def test_a_run_ends_soon_after_a_safety_violation_latches_the_stop():
    """The monitor's stop latches (the loop has no reset): the run ends LATCHED_STOP_GRACE_S
    after the violation instead of idling to the time cap. A tool-speed limit of 1 cm/s trips
    on the first reach."""
    from gaze_autonomy.autonomy.safety import SafetyConfig
    from gaze_autonomy.loop.run import LATCHED_STOP_GRACE_S

    out = run_loop("powdered_drink", "intent", seed=0, max_time_s=40.0,
                   safety_config=SafetyConfig(tool_speed_limit_m_s=0.01))
    (violation,) = [e for e in out.run.events if e.kind == "safety_violation"][:1]
    assert "tool_speed" in violation.detail and not out.run.completed
    assert out.sim_time_s == pytest.approx(violation.t_s + LATCHED_STOP_GRACE_S, abs=0.05)
