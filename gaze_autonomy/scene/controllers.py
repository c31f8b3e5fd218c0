"""The station's low-level controllers: joint-space arm tracking and finger-width gripper control.

Arm: computed torque (Drake's ``InverseDynamicsController``: PID on joint positions, or, when
every integral gain is zero, ``PdInverseDynamicsController``: the same PD and inverse dynamics
without the PID's integral state) on a separate 7-DOF control plant that holds the arm and the
gripper lumped into one rigid body at the flange, plus the held object's weight as a
feed-forward (``HeldLoadFeedforward``: the controller is told the payload, as a real arm's is),
followed by a saturation at the actuators' effort limits. Gripper: the plant's own
implicit PD controllers on the two finger sliders, driven by a desired opening width; their
force is clipped by the finger actuators' effort limits. Everything here is Drake C++ systems,
so no Python runs in the physics loop. See ``scene/README.md`` for why.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, JointActuatorIndex, PdControllerGains
from pydrake.systems.controllers import InverseDynamics, InverseDynamicsController
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, Gain, MatrixGain, Saturation, SparseMatrixGain

from gaze_autonomy.errors import SceneError
from gaze_autonomy.scene import arm as arm_models
from gaze_autonomy.scene.packages import add_to_package_map
from gaze_autonomy.scene.scenario import ArmControllerConfig, GripperControllerConfig


def width_to_finger_positions_matrix() -> np.ndarray:
    """(4, 1) map from opening width (m) to the finger sliders' desired state [q_l, q_r, v_l, v_r].

    Each finger travels half the width (the gripper model's convention: width = q_l + q_r).
    """
    return np.array([[0.5], [0.5], [0.0], [0.0]])


def finger_state_to_width_matrix() -> np.ndarray:
    """(2, 4) map from the finger sliders' state [q_l, q_r, v_l, v_r] to [width m, rate m/s]."""
    return np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0]])


def make_arm_control_plant(plant, arm_instance, gripper_instance, X_WBase):
    """A finalized continuous plant of the arm alone, with the gripper as one lumped rigid body.

    ``plant`` is the station's finalized plant; the gripper's composite spatial inertia (all its
    bodies, fingers at their default positions) is measured about the arm's end-effector frame
    there. The base is welded at the station's ``X_WBase`` so gravity acts the same way.
    """
    context = plant.CreateDefaultContext()
    ee_frame = plant.GetFrameByName(arm_models.GEN3_END_EFFECTOR_FRAME, arm_instance)
    gripper_bodies = plant.GetBodyIndices(gripper_instance)
    M_GripperEe_Ee = plant.CalcSpatialInertia(context, ee_frame, gripper_bodies)

    control_plant = MultibodyPlant(time_step=0.0)
    parser = Parser(control_plant)
    add_to_package_map(parser.package_map())
    (control_arm,) = parser.AddModels(url=arm_models.GEN3_SDF_URL)
    control_plant.WeldFrames(
        control_plant.world_frame(),
        control_plant.GetFrameByName(arm_models.GEN3_BASE_FRAME, control_arm),
        X_WBase,
    )
    lumped = control_plant.AddRigidBody("gripper_lumped", control_arm, M_GripperEe_Ee)
    control_plant.WeldFrames(
        control_plant.GetFrameByName(arm_models.GEN3_END_EFFECTOR_FRAME, control_arm),
        lumped.body_frame(),
    )
    control_plant.Finalize()
    if control_plant.num_positions() != plant.num_positions(arm_instance):
        raise SceneError(
            f"arm control plant has {control_plant.num_positions()} positions but the station's "
            f"arm has {plant.num_positions(arm_instance)}"
        )
    return control_plant


def arm_effort_limits(plant, arm_instance) -> np.ndarray:
    """The arm actuators' effort limits (N·m), in joint order, from the model."""
    limits = []
    for name in arm_models.GEN3_JOINT_NAMES:
        joint = plant.GetJointByName(name, arm_instance)
        actuators = [
            plant.get_joint_actuator(i)
            for i in plant.GetJointActuatorIndices(arm_instance)
            if plant.get_joint_actuator(i).joint().index() == joint.index()
        ]
        if len(actuators) != 1:
            raise SceneError(f"arm joint '{name}' has {len(actuators)} actuators; expected 1")
        limits.append(actuators[0].effort_limit())
    return np.array(limits)


def check_arm_actuation_order(plant, arm_instance) -> None:
    """Raises unless the arm's actuators map 1:1 onto its joints in joint order (B = I).

    The inverse-dynamics controller outputs generalized forces, which the plant's actuation
    port takes as actuator efforts only when that map is the identity.
    """
    B = plant.MakeActuationMatrix()
    v_start = plant.GetJointByName(arm_models.GEN3_JOINT_NAMES[0], arm_instance).velocity_start()
    actuator_indices = plant.GetJointActuatorIndices(arm_instance)
    columns = [plant.get_joint_actuator(i).input_start() for i in actuator_indices]
    block = B[v_start:v_start + len(columns)][:, columns]
    if block.shape != (7, 7) or not np.allclose(block, np.eye(7)):
        driven = [plant.get_joint_actuator(i).joint().name() for i in actuator_indices]
        raise SceneError(
            f"the arm's actuators drive {driven}; expected one per joint, in the order "
            f"{list(arm_models.GEN3_JOINT_NAMES)}"
        )


def held_load_torque(J_v_WC, mass_kg: float, gravity_W) -> np.ndarray:
    """Joint torques (7,) that carry a point mass at C whose translational Jacobian (3, 7) is
    ``J_v_WC``: minus the generalized force its weight exerts, −Jᵀ·m·g."""
    return -np.asarray(J_v_WC).T @ (mass_kg * np.asarray(gravity_W, dtype=float))


class HeldLoadFeedforward(LeafSystem):
    """The held object's weight as arm joint torques, for the arm controller to add.

    The control plant knows the arm and the gripper, not what the gripper holds: a held
    object's weight would show up as tracking error (a 1 kg bottle held out lags joint 6 by
    0.08 rad). Given which object is held, this computes −Jᵀ·m·g at its centre of mass on the
    control plant (gravity only: the carried objects move slowly, their inertial forces are
    small beside their weight).

    Inputs: ``arm_state`` (14, station arm state), ``grasp_state`` (1, the held object's
    index or −1), ``body_poses`` (the station plant's). Output: ``torque`` (7).
    """

    def __init__(self, control_plant, object_bodies):
        super().__init__()
        self._plant = control_plant
        self._context = control_plant.CreateDefaultContext()
        self._ee = control_plant.GetFrameByName(arm_models.GEN3_END_EFFECTOR_FRAME)
        self._gravity = control_plant.gravity_field().gravity_vector()
        self._bodies = [int(b.index()) for b in object_bodies]
        self._mass = [b.default_mass() for b in object_bodies]
        self._com_B = [np.asarray(b.default_com(), dtype=float) for b in object_bodies]
        self._arm_state = self.DeclareVectorInputPort("arm_state", 14)
        self._grasp_state = self.DeclareVectorInputPort("grasp_state", 1)
        self._body_poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()]))
        self.DeclareVectorOutputPort("torque", 7, self._calc_torque)

    def _calc_torque(self, context, output):
        held = int(round(self._grasp_state.Eval(context)[0]))
        if held < 0 or held >= len(self._bodies):
            output.SetFromVector(np.zeros(7))
            return
        q = np.asarray(self._arm_state.Eval(context))[:7]
        self._plant.SetPositions(self._context, q)
        p_WC = self._body_poses.Eval(context)[self._bodies[held]].multiply(self._com_B[held])
        X_WEe = self._ee.CalcPoseInWorld(self._context)
        p_EeC = X_WEe.inverse().multiply(p_WC)
        J = self._plant.CalcJacobianTranslationalVelocity(
            self._context, JacobianWrtVariable.kV, self._ee, p_EeC,
            self._plant.world_frame(), self._plant.world_frame())
        output.SetFromVector(held_load_torque(J, self._mass[held], self._gravity))


class PdInverseDynamicsController(Diagram):
    """``InverseDynamicsController`` with ki = 0, minus the PID's integral state.

    Drake's controller always holds the PID's integral as continuous state, even when every
    ki is zero; that state alone makes the station a hybrid system, and the Simulator then runs
    its error-controlled integrator between events, evaluating the integral's derivative (so
    the arm's desired state, in the closed loop the executor's trajectory in Python) at every
    Runge-Kutta stage: 32 000 evaluations in 30 s of the loop instead of 3 000. This diagram
    computes the same thing without it, with the same operations in the same order (the same
    bits on random states: tests/test_station.py):
    vd* = kp·(q_d − q) + kd·(v_d − v), τ = InverseDynamics(q, v, vd*), actuation = B⁺·τ.

    Ports as ``InverseDynamicsController``'s: inputs ``estimated_state``, ``desired_state``
    (2n each: positions, velocities); outputs ``actuation`` (n), ``generalized_force`` (n).
    """

    def __init__(self, control_plant, kp, kd):
        super().__init__()
        kp, kd = np.asarray(kp, dtype=float), np.asarray(kd, dtype=float)
        n = control_plant.num_positions()
        if kp.shape != (n,) or kd.shape != (n,):
            raise SceneError(f"PD gains of shape {kp.shape} and {kd.shape}; the control plant "
                             f"has {n} positions")
        builder = DiagramBuilder()
        negate = builder.AddNamedSystem("-x", Gain(-1.0, 2 * n))
        error = builder.AddNamedSystem("x_d - x", Adder(2, 2 * n))
        pd = builder.AddNamedSystem("pd", MatrixGain(np.hstack([np.diag(kp), np.diag(kd)])))
        dynamics = builder.AddNamedSystem("InverseDynamics", InverseDynamics(
            control_plant, InverseDynamics.InverseDynamicsMode.kInverseDynamics))
        b_inverse = builder.AddNamedSystem(
            "B⁻¹", SparseMatrixGain(control_plant.MakeActuationMatrixPseudoinverse()))
        builder.Connect(negate.get_output_port(), error.get_input_port(1))
        builder.Connect(error.get_output_port(), pd.get_input_port())
        builder.Connect(pd.get_output_port(), dynamics.get_input_port_desired_acceleration())
        builder.Connect(dynamics.get_output_port_generalized_force(), b_inverse.get_input_port())
        builder.ExportInput(negate.get_input_port(), "estimated_state")
        builder.ConnectInput("estimated_state", dynamics.get_input_port_estimated_state())
        builder.ExportInput(error.get_input_port(0), "desired_state")
        builder.ExportOutput(b_inverse.get_output_port(), "actuation")
        builder.ExportOutput(dynamics.get_output_port_generalized_force(), "generalized_force")
        builder.BuildInto(self)
        self._control_plant = control_plant  # InverseDynamics does not own it

    def get_input_port_estimated_state(self):
        return self.GetInputPort("estimated_state")

    def get_input_port_desired_state(self):
        return self.GetInputPort("desired_state")

    def get_output_port_control(self):
        return self.GetOutputPort("actuation")


def add_arm_controller(
    builder, plant, arm_instance, gripper_instance, X_WBase, gains: ArmControllerConfig,
    object_bodies=(), grasp_state=None,
):
    """Adds the inverse-dynamics arm controller; returns its desired-state input port (14).

    With ``grasp_state`` (the grasp controller's held-object index output) the held one of
    ``object_bodies`` is carried by a ``HeldLoadFeedforward`` added to the controller's torque.
    """
    check_arm_actuation_order(plant, arm_instance)
    control_plant = make_arm_control_plant(plant, arm_instance, gripper_instance, X_WBase)
    kp, ki, kd = (np.asarray(g, dtype=float) for g in (gains.kp, gains.ki, gains.kd))
    if np.any(ki != 0.0):
        controller = InverseDynamicsController(control_plant, kp=kp, ki=ki, kd=kd,
                                               has_reference_acceleration=False)
    else:
        controller = PdInverseDynamicsController(control_plant, kp, kd)
    builder.AddNamedSystem("arm_controller", controller)
    effort = arm_effort_limits(plant, arm_instance)
    saturation = builder.AddNamedSystem("arm_effort_limits", Saturation(-effort, effort))
    builder.Connect(
        plant.get_state_output_port(arm_instance), controller.get_input_port_estimated_state()
    )
    torque = controller.get_output_port_control()
    if grasp_state is not None:
        load = builder.AddNamedSystem(
            "held_load_feedforward", HeldLoadFeedforward(control_plant, object_bodies))
        builder.Connect(plant.get_state_output_port(arm_instance), load.GetInputPort("arm_state"))
        builder.Connect(grasp_state, load.GetInputPort("grasp_state"))
        builder.Connect(plant.get_body_poses_output_port(), load.GetInputPort("body_poses"))
        total = builder.AddNamedSystem("arm_torque_sum", Adder(2, 7))
        builder.Connect(torque, total.get_input_port(0))
        builder.Connect(load.get_output_port(), total.get_input_port(1))
        torque = total.get_output_port()
    builder.Connect(torque, saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), plant.get_actuation_input_port(arm_instance))
    return controller.get_input_port_desired_state()


def set_gripper_gains(plant, gripper_instance, gains: GripperControllerConfig) -> None:
    """Makes the finger sliders' actuators PD-controlled (before Finalize)."""
    finger_joints = {
        plant.GetJointByName(name, gripper_instance).index()
        for name in arm_models.GRIPPER_FINGER_JOINT_NAMES
    }
    # GetJointActuatorIndices(instance) is only complete after Finalize; scan them all.
    for i in range(plant.num_actuators()):
        actuator = plant.get_mutable_joint_actuator(JointActuatorIndex(i))
        if actuator.joint().index() in finger_joints:
            actuator.set_controller_gains(
                PdControllerGains(p=gains.kp_n_per_m, d=gains.kd_n_s_per_m)
            )
            finger_joints.remove(actuator.joint().index())
    if finger_joints:
        raise SceneError(
            f"gripper joints {sorted(plant.get_joint(j).name() for j in finger_joints)} "
            "have no actuator to drive"
        )


def add_gripper_controller(builder, plant, gripper_instance):
    """Wires width command → finger PD set-points, and finger state → [width, rate].

    Returns ``(command_input_port, state_output_port)``. The command is clipped to the stroke
    (0 … 0.085 m) before it becomes the fingers' set-points.
    """
    finger_order = [
        plant.get_joint_actuator(i).joint().name()
        for i in plant.GetJointActuatorIndices(gripper_instance)
    ]
    if tuple(finger_order) != arm_models.GRIPPER_FINGER_JOINT_NAMES:
        raise SceneError(
            f"gripper actuators drive {finger_order}; expected "
            f"{list(arm_models.GRIPPER_FINGER_JOINT_NAMES)} in that order"
        )
    clip = builder.AddNamedSystem(
        "gripper_command_clip",
        Saturation(np.array([0.0]), np.array([arm_models.GRIPPER_STROKE_M])),
    )
    to_fingers = builder.AddNamedSystem(
        "gripper_width_to_fingers", MatrixGain(width_to_finger_positions_matrix())
    )
    to_width = builder.AddNamedSystem(
        "gripper_fingers_to_width", MatrixGain(finger_state_to_width_matrix())
    )
    builder.Connect(clip.get_output_port(), to_fingers.get_input_port())
    builder.Connect(
        to_fingers.get_output_port(), plant.get_desired_state_input_port(gripper_instance)
    )
    builder.Connect(plant.get_state_output_port(gripper_instance), to_width.get_input_port())
    return clip.get_input_port(), to_width.get_output_port()
