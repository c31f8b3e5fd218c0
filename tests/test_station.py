"""The station diagram: its ports, its controllers, and a still scene that stays still."""

import logging
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from gaze_autonomy.scene import arm as arm_models
from gaze_autonomy.scene import controllers
from gaze_autonomy.scene import station as st
from gaze_autonomy.scene.scenario import load_scenario

SCENARIOS = ("powdered_drink", "instant_coffee", "cleaning_sponge")
HOLD_S = 5.0


class _Hold:
    """One scenario built and simulated for HOLD_S with the controller holding home."""

    def __init__(self, name: str):
        self.scenario = load_scenario(name)
        handler = _ListHandler()
        drake_logger = logging.getLogger("drake")
        drake_logger.addHandler(handler)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                self.diagram, self.handles = st.build_station(self.scenario)
                simulator = st.make_simulator(self.diagram, self.handles)
                context = simulator.get_mutable_context()
                st.fix_hold_inputs(self.diagram, self.handles, context)
                plant_context = self.handles.plant.GetMyContextFromRoot(context)
                self.X_WO0 = self._object_poses(plant_context)
                self.p_WG0 = self._gripper_position(plant_context)
                simulator.AdvanceTo(HOLD_S)
                self.X_WO = self._object_poses(plant_context)
                self.p_WG = self._gripper_position(plant_context)
        finally:
            drake_logger.removeHandler(handler)
        self.messages = handler.messages + [str(w.message) for w in caught]

    def _object_poses(self, plant_context):
        handles = self.handles
        return {
            name: body.EvalPoseInWorld(plant_context).GetAsMatrix4()
            for name, body in zip(handles.object_names, handles.object_bodies, strict=True)
        }

    def _gripper_position(self, plant_context):
        return self.handles.gripper_grasp_frame.CalcPoseInWorld(plant_context).translation()


class _ListHandler(logging.Handler):
    def __init__(self):
        super().__init__(level=logging.WARNING)
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())


_HOLDS: dict = {}


def _hold(name: str) -> _Hold:
    if name not in _HOLDS:
        _HOLDS[name] = _Hold(name)
    return _HOLDS[name]


@pytest.fixture(scope="module")
def powdered():
    return _hold("powdered_drink")


def test_exported_ports_have_stable_names_and_sizes(powdered):
    diagram = powdered.diagram
    inputs = {"arm.desired_state": 14, "gripper.command": 1, "grasp.command": 1}
    outputs = {"arm.state": 14, "arm.torque_commanded": 7, "gripper.state": 2, "grasp.state": 1}
    for name, size in inputs.items():
        assert diagram.GetInputPort(name).size() == size, name
    for name, size in outputs.items():
        assert diagram.GetOutputPort(name).size() == size, name
    for name in ("body_poses", "query_object", "contact_results"):
        diagram.GetOutputPort(name)  # abstract-valued; raises if missing
    assert diagram.num_input_ports() == len(inputs)


def test_plant_is_discrete_with_the_sap_solver(powdered):
    from pydrake.multibody.plant import DiscreteContactSolver

    plant = powdered.handles.plant
    assert plant.time_step() == powdered.scenario.time_step_s
    assert plant.get_discrete_contact_solver() == DiscreteContactSolver.kSap


@pytest.mark.parametrize("name", SCENARIOS)
def test_holding_home_for_5_s_logs_no_drake_warning(name):
    assert _hold(name).messages == []


@pytest.mark.parametrize("name", SCENARIOS)
def test_holding_home_the_gripper_drifts_less_than_1_mm(name):
    hold = _hold(name)
    assert np.linalg.norm(hold.p_WG - hold.p_WG0) < 1e-3


def _resting_cases():
    for name in SCENARIOS:
        for placement in load_scenario(name).objects:
            yield pytest.param(name, placement.name, id=f"{name}-{placement.name}")


@pytest.mark.parametrize(("name", "obj"), list(_resting_cases()))
def test_resting_objects_move_less_than_1_mm_in_5_s(name, obj):
    hold = _hold(name)
    X0, X = hold.X_WO0[obj], hold.X_WO[obj]
    assert np.linalg.norm(X[:3, 3] - X0[:3, 3]) < 1e-3
    # and stay upright to within half a degree
    assert np.arccos(np.clip(X[:3, 2] @ X0[:3, 2], -1, 1)) < np.deg2rad(0.5)


def test_initial_scene_interpenetrates_nowhere(powdered):
    context = powdered.diagram.CreateDefaultContext()
    plant = powdered.handles.plant
    query = plant.get_geometry_query_input_port().Eval(plant.GetMyContextFromRoot(context))
    depths = [pair.depth for pair in query.ComputePointPairPenetration()]
    assert max(depths, default=0.0) < 1e-4


def test_gripper_opens_and_closes_to_the_commanded_width(powdered):
    diagram, handles = powdered.diagram, powdered.handles
    simulator = st.make_simulator(diagram, handles)
    context = simulator.get_mutable_context()
    st.fix_hold_inputs(diagram, handles, context)
    state = diagram.GetOutputPort("gripper.state")
    assert state.Eval(context)[0] == pytest.approx(st.GRIPPER_OPEN_WIDTH_M)
    for width, t in ((0.040, 3.0), (0.0, 6.0), (0.2, 9.0)):  # 0.2 is clipped to the stroke
        diagram.GetInputPort("gripper.command").FixValue(context, [width])
        simulator.AdvanceTo(t)
        expected = min(width, arm_models.GRIPPER_STROKE_M)
        assert state.Eval(context)[0] == pytest.approx(expected, abs=1e-3)
        assert abs(state.Eval(context)[1]) < 0.01


def test_fingers_move_no_faster_than_the_2f85(powdered):
    """Drake does not enforce the fingers' velocity limits: the PD damping must keep a full
    close and a full open within Robotiq's fastest opening rate, and still be quick."""
    diagram, handles = powdered.diagram, powdered.handles
    rates = []

    def record(root_context):
        rates.append(diagram.GetOutputPort("gripper.state").Eval(root_context)[1])

    simulator = st.make_simulator(diagram, handles, extra_monitor=record)
    context = simulator.get_mutable_context()
    st.fix_hold_inputs(diagram, handles, context)
    fastest_m_s = arm_models.GRIPPER_OPENING_SPEED_RANGE_M_S[1]
    for width, t in ((0.0, 3.0), (arm_models.GRIPPER_STROKE_M, 6.0)):
        diagram.GetInputPort("gripper.command").FixValue(context, [width])
        rates.clear()
        simulator.AdvanceTo(t)
        assert max(np.abs(rates)) <= fastest_m_s
        assert max(np.abs(rates)) > 0.9 * fastest_m_s
        assert diagram.GetOutputPort("gripper.state").Eval(context)[0] == pytest.approx(
            width, abs=2e-3
        )


def test_width_maps_are_each_others_inverse_on_the_stroke():
    to_fingers = controllers.width_to_finger_positions_matrix()
    to_width = controllers.finger_state_to_width_matrix()
    for width in np.linspace(0.0, arm_models.GRIPPER_STROKE_M, 5):
        x = to_fingers @ [width]
        assert np.all(x[:2] <= arm_models.GRIPPER_FINGER_TRAVEL_M + 1e-12)
        np.testing.assert_allclose(to_width @ x, [width, 0.0], atol=1e-12)


def test_control_plant_lumps_the_gripper_mass_at_the_flange(powdered):
    from pydrake.math import RigidTransform
    from pydrake.multibody.tree import BodyIndex

    handles = powdered.handles
    plant = handles.plant
    control = controllers.make_arm_control_plant(
        plant, handles.arm_instance, handles.gripper_instance,
        RigidTransform(np.eye(4)),
    )
    gripper_mass = sum(
        plant.get_body(i).default_mass() for i in plant.GetBodyIndices(handles.gripper_instance)
    )
    arm_mass = sum(
        plant.get_body(i).default_mass() for i in plant.GetBodyIndices(handles.arm_instance)
    )
    lumped = control.GetBodyByName("gripper_lumped")
    assert lumped.default_mass() == pytest.approx(gripper_mass)
    assert gripper_mass == pytest.approx(0.925, abs=0.01)  # the 2F-85's
    control_mass = sum(
        control.get_body(BodyIndex(i)).default_mass() for i in range(1, control.num_bodies())
    )
    assert control_mass == pytest.approx(arm_mass + gripper_mass)


def _arm_control_plant(powdered):
    from pydrake.math import RigidTransform

    from gaze_autonomy.scene.scenario import pose_matrix

    handles = powdered.handles
    return controllers.make_arm_control_plant(
        handles.plant, handles.arm_instance, handles.gripper_instance,
        RigidTransform(pose_matrix(powdered.scenario.arm_base)))


def test_pd_controller_gives_the_inverse_dynamics_controllers_bits_without_its_state(powdered):
    """With ki = 0 the stateless PD computed torque equals Drake's InverseDynamicsController
    bit for bit (same operations, same order), and holds no continuous state."""
    from pydrake.systems.controllers import InverseDynamicsController

    control = _arm_control_plant(powdered)
    gains = powdered.scenario.arm_controller
    assert not any(gains.ki)
    drake_pid = InverseDynamicsController(
        control, kp=np.asarray(gains.kp), ki=np.zeros(7), kd=np.asarray(gains.kd),
        has_reference_acceleration=False)
    pd = controllers.PdInverseDynamicsController(control, gains.kp, gains.kd)
    pid_context, pd_context = drake_pid.CreateDefaultContext(), pd.CreateDefaultContext()
    assert pid_context.num_continuous_states() == 7 and pd_context.num_total_states() == 0
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, x_d = rng.normal(size=14), rng.normal(size=14)
        for system, context in ((drake_pid, pid_context), (pd, pd_context)):
            system.get_input_port_estimated_state().FixValue(context, x)
            system.get_input_port_desired_state().FixValue(context, x_d)
        for port in ("actuation", "generalized_force"):
            np.testing.assert_array_equal(pd.GetOutputPort(port).Eval(pd_context),
                                          drake_pid.GetOutputPort(port).Eval(pid_context))


def test_station_has_no_continuous_state_unless_an_integral_gain_is_set(powdered):
    import dataclasses

    context = powdered.diagram.CreateDefaultContext()
    assert context.num_continuous_states() == 0
    scenario = powdered.scenario
    with_ki = dataclasses.replace(scenario, arm_controller=dataclasses.replace(
        scenario.arm_controller, ki=[1.0] * 7))
    diagram, _ = st.build_station(with_ki)
    assert diagram.CreateDefaultContext().num_continuous_states() == 7


def test_pd_controller_refuses_gains_of_the_wrong_size(powdered):
    from gaze_autonomy.errors import SceneError

    with pytest.raises(SceneError, match="7 positions"):
        controllers.PdInverseDynamicsController(_arm_control_plant(powdered), [1.0] * 6,
                                                [1.0] * 7)


def test_scripted_motion_starts_at_rest_at_home_and_is_tracked():
    scenario = load_scenario("cleaning_sponge")
    q, v = st.scripted_joint_positions(scenario.q_home_rad, [0.0, st.SCRIPT_PERIOD_S])
    np.testing.assert_allclose(q, [scenario.q_home_rad] * 2, atol=1e-12)  # periodic
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    # Velocities are the positions' derivatives.
    t = np.linspace(0.1, 6.0, 50)
    q, v = st.scripted_joint_positions(scenario.q_home_rad, t)
    dq = (st.scripted_joint_positions(scenario.q_home_rad, t + 1e-6)[0] - q) / 1e-6
    np.testing.assert_allclose(v, dq, atol=1e-4)
    assert np.all(np.abs(v) <= arm_models.GEN3_VELOCITY_LIMITS_RAD_S)
    run = st.simulate_scripted(scenario, duration_s=3.0)
    assert run.sim_time_s == 3.0
    assert run.max_joint_error_rad < 0.02


def test_stable_graphviz_sorts_only_runs_of_edges():
    from gaze_autonomy.scene.commands import stable_graphviz

    text = "digraph {\na [x]\ns2 -> s9\ns1 -> s3\nb [y]\ns5 -> s4\n}\n"
    assert stable_graphviz(text) == "digraph {\na [x]\ns1 -> s3\ns2 -> s9\nb [y]\ns5 -> s4\n}\n"


def test_stable_graphviz_numbers_systems_in_the_order_drawn():
    from gaze_autonomy.scene.commands import stable_graphviz

    def dot(diagram, first, second):
        return (
            f"digraph _{diagram} {{\nsubgraph cluster{diagram}diagram {{\n"
            f"s{diagram}in [label=<joint_1 gen3>]\ns{first} [a]\ns{second} [b]\n"
            f"s{diagram}in:0:e -> s{second}:u0:w\ns{first}:y1:e -> s{diagram}out:0:w\n}}\n}}\n"
        )

    assert stable_graphviz(dot(350, 2, 335)) == stable_graphviz(dot(41, 7, 12)) == dot(0, 1, 2)


def test_diagram_export_writes_the_station_graph_the_same_every_time(tmp_path):
    import shutil

    from gaze_autonomy.scene.commands import export_station_diagram

    written = export_station_diagram("cleaning_sponge", tmp_path / "diagrams")
    dot = (tmp_path / "diagrams" / "station.dot").read_text()
    assert dot.startswith("digraph") and "arm.desired_state" in dot and "grasp_controller" in dot
    expected = {"station.dot"} | ({"station.svg"} if shutil.which("dot") else set())
    assert {p.name for p in written} == expected
    # Built again in this process its systems get new ids; the file must not change.
    export_station_diagram("cleaning_sponge", tmp_path / "again")
    assert (tmp_path / "again" / "station.dot").read_text() == dot


def test_view_command_simulates_headless_and_reports(capsys):
    from gaze_autonomy.cli import main

    assert main(["view", "--scenario", "cleaning_sponge", "--duration", "0.5"]) == 0
    out = capsys.readouterr().out
    assert re.search(r"cleaning_sponge: simulated 0\.5 s in [\d.]+ s \([\d.]+x real time\)", out)


def test_view_command_records_a_standalone_html_replay(tmp_path, capsys):
    from gaze_autonomy.cli import main

    out = tmp_path / "view.html"
    args = ["view", "--scenario", "cleaning_sponge", "--duration", "0.3", "--record", str(out)]
    assert main(args) == 0
    html = out.read_text()
    assert html.lstrip().startswith("<!DOCTYPE html>")
    assert "set_animation" in html  # the recorded frames, published into the page
    assert f"recording: {out}" in capsys.readouterr().out


@pytest.mark.parametrize("duration", ["-1", "0", "inf", "ten"])
def test_view_command_rejects_a_duration_that_is_not_positive_seconds(duration, capsys):
    from gaze_autonomy.cli import main

    assert main(["view", "--scenario", "cleaning_sponge", "--duration", duration]) == 2
    assert f"'{duration}' is not a finite duration in seconds > 0" in capsys.readouterr().err


def test_view_command_names_an_unknown_scenario(capsys):
    from gaze_autonomy.cli import main

    assert main(["view", "--scenario", "make_tea"]) == 2
    assert "shipped: cleaning_sponge, instant_coffee, powdered_drink" in capsys.readouterr().err


def test_unknown_object_name_lists_the_scenarios_objects(powdered):
    from gaze_autonomy.errors import SceneError

    with pytest.raises(SceneError, match="objects: mug, pitcher, pitcher_lid, spoon"):
        powdered.handles.object_index("kettle")


def test_committed_station_diagram_is_up_to_date(tmp_path):
    """diagrams/station.dot is what `gaze-autonomy diagram --out diagrams/` writes today."""
    from gaze_autonomy.scene.commands import export_station_diagram

    committed = Path(__file__).resolve().parents[1] / "diagrams" / "station.dot"
    export_station_diagram("powdered_drink", tmp_path)
    assert (tmp_path / "station.dot").read_text() == committed.read_text(), (
        "the station changed: run `gaze-autonomy diagram --out diagrams/` and commit the result"
    )
