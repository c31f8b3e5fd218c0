"""An aborted primitive never lets go in the air: the spoon really held in the station (reach
done by the executor), the move toward the mug vetoed half-way (slow: ~15 s of sim)."""

import numpy as np
import pytest

from gaze_autonomy.autonomy.execute import IntentStep, build_execute_diagram, set_intent
from gaze_autonomy.autonomy.modes import Mode
from gaze_autonomy.scene.scenario import load_scenario
from gaze_autonomy.scene.station import make_simulator

pytestmark = pytest.mark.slow


def advance_until(simulator, context, done, timeout_s):
    t_end = context.get_time() + timeout_s
    while not done() and context.get_time() < t_end:
        simulator.AdvanceTo(context.get_time() + 0.05)
    assert done(), f"not reached within {timeout_s} s"


def test_a_vetoed_move_keeps_the_spoon_held_in_the_air_and_the_arm_comes_to_rest():
    scenario = load_scenario("powdered_drink")
    diagram, station, executor, handles = build_execute_diagram(scenario)
    simulator = make_simulator(diagram, handles)
    context = simulator.get_mutable_context()
    set_intent(diagram, context, IntentStep("reach", "spoon"))
    simulator.Initialize()
    records = diagram.GetOutputPort("executor.records")
    advance_until(simulator, context, lambda: len(records.Eval(context)) == 1, 30.0)
    assert records.Eval(context)[0].post_condition_met
    spoon = handles.object_names.index("spoon")
    grasp_state = station.GetOutputPort("grasp.state")
    station_context = station.GetMyContextFromRoot(context)
    assert grasp_state.Eval(station_context)[0] == spoon

    set_intent(diagram, context, None)
    simulator.AdvanceTo(context.get_time() + 0.1)
    set_intent(diagram, context, IntentStep("move", "mug"))
    mode = diagram.GetOutputPort("executor.mode")
    advance_until(simulator, context, lambda: Mode(int(mode.Eval(context)[0])) == Mode.EXECUTING
                  or diagram.GetOutputPort("executor.last_refusal").Eval(context), 10.0)
    assert not diagram.GetOutputPort("executor.last_refusal").Eval(context)
    simulator.AdvanceTo(context.get_time() + 1.5)  # lifting the spoon off the table
    poses = station.GetOutputPort("body_poses")
    spoon_body = handles.object_bodies[spoon].index()
    diagram.GetInputPort("intent.buttons").FixValue(context, [0.0, 1.0, 0.0])  # veto
    simulator.AdvanceTo(context.get_time() + 0.02)
    assert Mode(int(mode.Eval(context)[0])) == Mode.ABORTED
    X_WS_at_veto = poses.Eval(station_context)[spoon_body].GetAsMatrix4()
    simulator.AdvanceTo(context.get_time() + 2.0)

    (_, move) = records.Eval(context)
    assert move.outcome == "aborted" and "veto" in move.detail
    # Still held, still squeezed, never told to let go; the spoon is up in the air where the
    # stop left it (it moved only by the stopping distance), the arm at rest.
    assert grasp_state.Eval(station_context)[0] == spoon
    executor_context = executor.GetMyContextFromRoot(context)
    assert executor.GetOutputPort("grasp_command").Eval(executor_context)[0] == spoon
    assert executor.GetOutputPort("gripper_command").Eval(executor_context)[0] == 0.0
    X_WS = poses.Eval(station_context)[spoon_body].GetAsMatrix4()
    assert X_WS[2, 3] > scenario.table.xyz[2] + 0.02
    assert np.linalg.norm(X_WS[:3, 3] - X_WS_at_veto[:3, 3]) < 0.05
    v = station.GetOutputPort("arm.state").Eval(station_context)[7:]
    assert np.max(np.abs(v)) < 1e-2
