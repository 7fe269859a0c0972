"""Conversions between the driver's values and the LCM messages.

The command message is the port contract's 50-vector plus a per-motor mode;
the status message carries the driver status (joint space) and its counters.
"""

from __future__ import annotations

import numpy as np

from bruce_drake import ports
from bruce_drake.hardware.driver import JOINT_MOTORS, DriverStatus
from bruce_drake.hardware.lcmtypes import lcmt_bruce_command, lcmt_bruce_status
from bruce_drake.hardware.protocol import Mode


def command_to_lcm(command, utime: int, seq: int, modes=None) -> lcmt_bruce_command:
    c = np.asarray(command, float)
    msg = lcmt_bruce_command()
    msg.utime, msg.seq = int(utime), int(seq)
    msg.mode = [int(Mode.IMPEDANCE)] * 10 if modes is None else [int(m) for m in modes]
    msg.q_des = c[ports.Q_DES].tolist()
    msg.v_des = c[ports.V_DES].tolist()
    msg.tau_ff = c[ports.TAU_FF].tolist()
    msg.kp_motor = c[ports.KP].tolist()
    msg.kd_motor = c[ports.KD].tolist()
    return msg


def command_from_lcm(msg: lcmt_bruce_command):
    """(command 50-vector, modes (10) or None when all IMPEDANCE, seq)."""
    command = np.concatenate([msg.q_des, msg.v_des, msg.tau_ff, msg.kp_motor, msg.kd_motor]).astype(float)
    modes = np.asarray(msg.mode, dtype=np.int64)
    return command, (None if np.all(modes == Mode.IMPEDANCE) else modes), int(msg.seq)


def status_to_lcm(status: DriverStatus, utime: int, seq: int, operator_seq: int = 0, operator_reply: str = "",
                  final: bool = False) -> lcmt_bruce_status:
    """``operator_seq``/``operator_reply``: the driver process's answer to the
    last operator request; ``final``: the status published after closing."""
    msg = lcmt_bruce_status()
    msg.utime, msg.seq = int(utime), int(seq)
    msg.reason, msg.reason_text, msg.closed = int(status.reason), status.reason_text, bool(final)
    msg.node_age = np.minimum(status.node_age, 1e9).tolist()
    msg.operator_seq, msg.operator_reply = int(operator_seq), operator_reply
    msg.command_seq = int(status.command_seq)
    msg.q = status.q.tolist()
    msg.v = status.v.tolist()
    msg.tau = status.tau.tolist()
    # Per joint: the OR of the fault bytes of the motors it depends on (hip roll and
    # pitch share the differential pair, the ankle depends on the knee motor too).
    motor_fault = np.asarray(status.fault, dtype=np.int64)
    msg.fault = [int(np.bitwise_or.reduce(motor_fault[JOINT_MOTORS[j]])) for j in range(10)]
    # An age is infinite before the first reply; LCM carries a large finite stand-in.
    msg.reply_age = np.minimum(status.reply_age, 1e9).tolist()
    msg.driver_state = int(status.state)
    c = status.counters
    msg.frames_sent, msg.frames_received = c.sent, c.received
    msg.replies_stale, msg.frames_rejected = c.stale, c.rejected
    msg.bus_errors, msg.ticks_skipped = c.bus_errors, c.ticks_skipped
    msg.replies_missing, msg.commands_stale, msg.commands_rejected = c.missing, c.commands_stale, c.commands_rejected
    msg.imu_accel = status.imu[:3].tolist()
    msg.imu_gyro = status.imu[3:].tolist()
    msg.imu_samples, msg.imu_flags = int(status.imu_samples), int(status.imu_flags)
    msg.contacts = [bool(x > 0.5) for x in status.contacts]
    msg.contacts_valid = bool(status.contacts_valid)
    return msg


def status_vectors(msg: lcmt_bruce_status) -> dict[str, np.ndarray]:
    """The robot block's outputs from a status message."""
    return {
        ports.JOINT_STATE: np.concatenate([msg.q, msg.v]).astype(float),
        ports.IMU: np.concatenate([msg.imu_accel, msg.imu_gyro]).astype(float),
        ports.CONTACTS: np.asarray(msg.contacts, float),
        ports.APPLIED_TORQUE: np.asarray(msg.tau, float),
    }
