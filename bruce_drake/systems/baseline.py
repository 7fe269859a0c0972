"""Baseline controllers: joint impedance with gravity compensation; damping.

These need nothing but the joint encoders, so they run on the simulated and
on the real robot alike. The MHPC (systems/mhpc.py) is what must beat the
impedance baseline.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from bruce_drake import ports
from bruce_drake.config_schema import MAX_CONTROL_RATE_HZ, Rules
from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_JOINTS
from bruce_drake.models.transmission import Transmission
from bruce_drake.sides import ControllerSide, SideInputs

N = NUM_JOINTS


@dataclass
class Impedance:
    """Baseline: joint impedance about the nominal posture, gravity compensated.

    Gains are motor-side (N m/rad, N m s/rad), as the actuators take them.
    """

    rate_hz: float = 500.0
    kp: float = 40.0
    kd: float = 0.8
    gravity_compensation: bool = True

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.range("rate_hz", 0, MAX_CONTROL_RATE_HZ, lo_open=True, unit="Hz")
        r.gain("kp", "kd")
        r.done()


@dataclass
class Damping:
    """Passive: every motor in damping (kd, motor-side N m s/rad); the robot
    sinks to the ground. The safe state, and the first step of bring-up."""

    kd: float = 0.5

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.gain("kd")
        r.done()


class StandingGravityCompensation:
    """Joint torques that hold the robot's weight on both flat feet.

    With the base assumed upright and all four contact points on the ground,
    static balance is 0 = tau_g(q) + tau + J_c^T F. The six floating-base rows
    fix the contact forces F (least-norm solution); the joint rows then give
    the joint torques. The result is saturated at the motor limits (the
    model's ``motor_torque_peak`` unless ``limit_nm`` is given).
    """

    def __init__(self, model: BruceModel, transmission: Transmission | None = None, limit_nm: float | None = None):
        self._m = model
        self._ctx = model.plant.CreateDefaultContext()
        self._tx = transmission or Transmission()
        self._limit = model.params.motor_torque_peak if limit_nm is None else limit_nm
        self._q = model.q_nominal.copy()
        base_v = np.arange(model.base_v_start, model.base_v_start + 6)
        self._base_v, self._joint_v = base_v, model.joint_v_index

    def torques(self, q_joints: np.ndarray) -> np.ndarray:
        m = self._m
        self._q[m.joint_q_index] = q_joints
        m.plant.SetPositions(self._ctx, self._q)
        tau_g = m.plant.CalcGravityGeneralizedForces(self._ctx)
        J = np.vstack([m.contact_jacobian(self._ctx, side) for side in ("r", "l")])  # 12 x nv
        # Least-norm contact forces meeting the base rows: A F = b with A = J_b^T (6 x 12).
        A = J[:, self._base_v].T
        F = -A.T @ np.linalg.solve(A @ A.T, tau_g[self._base_v])
        tau = -tau_g[self._joint_v] - J[:, self._joint_v].T @ F
        # Clip per motor, as the actuators would (the input is finite by construction).
        tau_m = np.clip(self._tx.M_inv_T @ tau, -self._limit, self._limit)
        return self._tx.M.T @ tau_m


class ImpedanceController(LeafSystem):
    """Joint impedance about the nominal standing posture, gravity compensated.

    @system{ ImpedanceController,
        @input_port{joint_state},
        @output_port{command} }

    Sampled at ``rate_hz``; the command is held in discrete state between
    samples (a zero-order hold, no algebraic loop with the robot). The
    actuators close the PD loop themselves (motor-side kp, kd).
    """

    name = "impedance"

    def __init__(self, model: BruceModel, rate_hz=500.0, kp=40.0, kd=0.8, gravity_compensation=True,
                 q_target: np.ndarray | None = None):
        super().__init__()
        self._model = model
        self._q_target = np.array(model.q_nominal_joints if q_target is None else q_target, float)
        self._kp, self._kd = kp, kd
        self._gravity = StandingGravityCompensation(model) if gravity_compensation else None
        self._joint_state = self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * N)
        initial = ports.pack_command(self._q_target, 0.0, 0.0, kp, kd)
        state = self.DeclareDiscreteState(initial)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0, self._update)
        self.DeclareStateOutputPort(ports.COMMAND, state)

    def _update(self, context, discrete_state):
        q = self._joint_state.Eval(context)[:N]
        if not np.all(np.isfinite(q)):  # a broken reading: hold the posture without feed-forward
            tau = np.zeros(N)
        else:
            tau = self._gravity.torques(q) if self._gravity else np.zeros(N)
        discrete_state.set_value(ports.pack_command(self._q_target, 0.0, tau, self._kp, self._kd))


class DampingController(LeafSystem):
    """Every motor in damping: zero torque, zero stiffness, kd motor-side.

    @system{ DampingController, @input_port{joint_state}, @output_port{command} }
    """

    name = "damping"

    def __init__(self, kd=0.5):
        super().__init__()
        self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * N)
        state = self.DeclareDiscreteState(ports.pack_command(0.0, 0.0, 0.0, 0.0, kd))
        self.DeclareStateOutputPort(ports.COMMAND, state)


def add_impedance_side(inputs: SideInputs, config) -> ControllerSide:
    """The impedance baseline (an ``Impedance`` config) on the joint encoders."""
    controller = inputs.builder.AddNamedSystem("controller", ImpedanceController(
        inputs.model, config.rate_hz, config.kp, config.kd, config.gravity_compensation))
    inputs.builder.Connect(inputs.robot.GetOutputPort(ports.JOINT_STATE), controller.GetInputPort(ports.JOINT_STATE))
    return ControllerSide(ImpedanceController.name, controller.GetOutputPort(ports.COMMAND))


def add_damping_side(inputs: SideInputs, config) -> ControllerSide:
    """Every motor in damping (a ``Damping`` config)."""
    controller = inputs.builder.AddNamedSystem("controller", DampingController(config.kd))
    inputs.builder.Connect(inputs.robot.GetOutputPort(ports.JOINT_STATE), controller.GetInputPort(ports.JOINT_STATE))
    return ControllerSide(DampingController.name, controller.GetOutputPort(ports.COMMAND))
