"""Simulated BEAR actuators (force mode) behind the transmission."""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bruce_drake import ports
from bruce_drake.models.joints import NUM_JOINTS
from bruce_drake.models.transmission import MOTOR_TORQUE_PEAK_NM, Transmission

N = NUM_JOINTS


class BruceActuators(LeafSystem):
    """Joint command -> joint torque, computed per motor as the BEARs do.

    On each motor axis: tau_m = M^-T tau_ff + kp (p_des - p) + kd (pd_des - pd),
    saturated at ``torque_limit`` (N m, per motor or one value), then mapped
    back to joint torque tau = M^T tau_m. A command holding NaN or Inf is
    refused as the actuator electronics would refuse it: the motors go to
    damping (tau_m = -damping_gain pd) for that sample, and
    ``num_rejected_commands`` counts it.

    @system{ BruceActuators,
        @input_port{command} @input_port{joint_state},
        @output_port{joint_torque} }
    """

    def __init__(self, transmission: Transmission | None = None, torque_limit=MOTOR_TORQUE_PEAK_NM,
                 damping_gain: float = 0.5):
        super().__init__()
        self._tx = transmission or Transmission()
        self._M = self._tx.M
        self._Minv_T = self._tx.M_inv_T
        self._limit = np.broadcast_to(np.asarray(torque_limit, float), (N,)).copy()
        if not np.all(self._limit > 0):
            raise ValueError("torque_limit must be > 0")
        self._damping = damping_gain
        self.num_rejected_commands = 0
        self.command_port = self.DeclareVectorInputPort(ports.COMMAND, 5 * N)
        self.joint_state_port = self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * N)
        self.DeclareVectorOutputPort("joint_torque", N, self._calc_torque)

    def motor_torque(self, command: np.ndarray, joint_state: np.ndarray) -> np.ndarray:
        q, v = joint_state[:N], joint_state[N:]
        pd = self._M @ v
        if not np.all(np.isfinite(command)):
            self.num_rejected_commands += 1
            tau_m = -self._damping * pd
        else:
            e = self._M @ (command[ports.Q_DES] - q)
            ed = self._M @ command[ports.V_DES] - pd
            tau_m = self._Minv_T @ command[ports.TAU_FF] + command[ports.KP] * e + command[ports.KD] * ed
        return np.clip(tau_m, -self._limit, self._limit)

    def _calc_torque(self, context, output: BasicVector):
        tau_m = self.motor_torque(self.command_port.Eval(context), self.joint_state_port.Eval(context))
        output.SetFromVector(self._M.T @ tau_m)
