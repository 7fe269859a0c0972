"""The BRUCE-CAN host driver: one I/O cycle per tick, safety state machine, host watchdogs.

One :meth:`BruceCanDriver.cycle`:

1. host watchdogs (while ENABLED): no advancing command for longer than
   ``command_timeout_s`` (silent, or repeating an old sequence number), or
   any actuator's newest valid reply older than ``max_reply_age_s`` -> DAMP;
2. sends SYNC and one JOINT_CMD per actuator, all with this cycle's 4-bit seq;
3. calls the ``service`` hook (the emulator in tests; nothing on the robot);
4. collects replies until every node has answered or ``reply_deadline_s``
   has passed. A JOINT_STATE whose seq is not this cycle's (late, stale,
   duplicated) is counted stale and ignored; a malformed or unknown frame is
   counted rejected; an error frame counts as a bus error; an NMT DAMP frame
   from anyone else on the bus (the e-stop) latches DAMP. The sense board
   answers with IMU_ACCEL / IMU_GYRO, means since the previous SYNC, and
   IMU_META, how many samples they hold; all three with this cycle's seq make
   the sense board fresh. A mean of no samples repeats the last one: it is
   passed on with its count (0), and an IMU that takes no sample (neither one
   averaged nor one left out as out of range) for ``max_reply_age_s`` -> DAMP.

Safety state machine (host side; the actuators hold the same one)::

    DISABLED --enable()--> ENABLED --(watchdog | fault | e-stop | bad command
       ^                     |        | send error | damp())--> DAMP (latched)
       |                  disable()                              |
       +---------------------+------------ clear() <-------------+

ENABLE is accepted only from DISABLED, with every node answering fresh and
fault-free and (BRUCE-CAN v1.1) every actuator's configuration registers --
Kp, Kd, torque limit, watchdog -- written with the configured values and
read back equal (:meth:`BruceCanDriver.verify_configuration`; a mismatch
refuses ENABLE naming node and register) (the start guard's first half); for ``start_guard_s`` after
enabling the driver holds the pose measured at ENABLE and ignores commands
(as Drake's iiwa driver holds position until it has a command it trusts).
DAMP is left only by ``clear()`` (CLEAR_FAULT, back to DISABLED) and then
``enable()``. :meth:`close` -- also reached from ``with`` on an exception
or Ctrl-C -- puts every actuator in damping.

Command: the port contract's 50-vector (``bruce_drake.ports``): joint-space
q_des, v_des, tau_ff and motor-side kp, kd per motor node. It is clamped
(q_des to the joint limits and the ankle to its knee-dependent range,
|v_des| to ``max_joint_velocity``, motor
torques to ``motor_torque_limit`` (the model's ``motor_torque_peak`` unless
configured otherwise), gains to >= 0); a non-finite value latches DAMP. Gains
map onto JOINT_CMD's one ``gain_scale`` byte as described in
:class:`bruce_drake.hardware.config.Hardware`.

Everything that measures time reads the injected ``clock`` (monotonic).
"""

from __future__ import annotations

import enum
import math
import struct
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Optional

import can
import numpy as np

from bruce_drake import ports
from bruce_drake.hardware import protocol as P
from bruce_drake.hardware.config import Hardware
from bruce_drake.models.config import resolve_params
from bruce_drake.models.joints import LEG_JOINTS, NUM_JOINTS
from bruce_drake.models.params import load_params
from bruce_drake.models.transmission import Transmission, ankle_range_table

N = NUM_JOINTS
# Configuration is exchanged only while DISABLED, off the control path: an
# actuator may take longer than the cycle's reply deadline to answer it, so
# wait up to this long (the exchange ends as soon as every node answered).
CONFIG_REPLY_TIMEOUT_S = 0.05
_NODES = P.ACTUATOR_NODES


class DriverState(enum.IntEnum):
    """Host safety state; values equal lcmt_bruce_status.STATE_*."""

    DISABLED = 0
    ENABLED = 1
    DAMP = 2


class Reason(enum.IntEnum):
    """Why the last state transition happened; values equal lcmt_bruce_status.REASON_*."""

    NONE = 0  # no transition yet
    OPERATOR = 1  # enable, disable, damp or clear asked for (operator channel, CLI, API)
    ESTOP = 2  # operator e-stop, or an NMT DAMP frame from another node on the bus
    COMMAND_TIMEOUT = 3  # no command for command_timeout_s
    COMMAND_STALLED = 4  # commands arrive but their sequence number does not advance
    BAD_COMMAND = 5  # non-finite or malformed command
    REPLY_TIMEOUT = 6  # an actuator's newest reply older than max_reply_age_s
    SENSE_TIMEOUT = 7  # the sense board's newest IMU frames too old
    NODE_FAULT = 8  # fault bits in a reply or a health frame
    BUS_ERROR = 9  # a frame could not be sent
    CLOSED = 10  # the driver shut down


@dataclass
class DriverSettings:
    """What the driver needs from the configuration, in arrays.

    q_min, q_max: joint position limits [rad] (10, stack joint order);
    kp_register, kd_register: the actuators' configured gains (10, motor side);
    motor_torque_limit: N m per motor (default: the 'paper' parameters' peak).
    """

    period_s: float = 0.002
    reply_deadline_s: float = 0.0015
    homing_offsets: np.ndarray = field(default_factory=lambda: np.zeros(N))
    kp_register: np.ndarray = field(default_factory=lambda: np.full(N, 40.0))
    kd_register: np.ndarray = field(default_factory=lambda: np.full(N, 1.0))
    host_residual_gains: bool = True
    motor_torque_limit: float = field(default_factory=lambda: load_params("paper").motor_torque_peak)
    q_min: np.ndarray = field(default_factory=lambda: np.full(N, -np.pi))
    q_max: np.ndarray = field(default_factory=lambda: np.full(N, np.pi))
    max_joint_velocity: float = 20.0
    max_reply_age_s: float = 0.010
    command_timeout_s: float = 0.050
    start_guard_s: float = 0.25
    actuator_watchdog_s: float = 0.020  # written to every actuator's watchdog register

    @classmethod
    def from_hardware(cls, hw: Hardware) -> "DriverSettings":
        """From a Hardware config: joint and motor torque limits from its model
        (the torque limit ``hw.motor_torque_limit`` instead, if that is set)."""
        params = resolve_params(hw.model)
        limits = params.limits
        lo = np.array([getattr(limits, j)[0] for j in LEG_JOINTS] * 2)
        hi = np.array([getattr(limits, j)[1] for j in LEG_JOINTS] * 2)
        return cls(
            period_s=1.0 / hw.rate_hz,
            reply_deadline_s=hw.reply_deadline_s,
            homing_offsets=np.asarray(hw.homing_offsets, float),
            kp_register=np.asarray(hw.kp_register, float),
            kd_register=np.asarray(hw.kd_register, float),
            host_residual_gains=hw.host_residual_gains,
            motor_torque_limit=params.motor_torque_peak if hw.motor_torque_limit is None else hw.motor_torque_limit,
            q_min=lo,
            q_max=hi,
            max_joint_velocity=hw.max_joint_velocity,
            max_reply_age_s=hw.max_reply_age_s,
            command_timeout_s=hw.command_timeout_s,
            start_guard_s=hw.start_guard_s,
            actuator_watchdog_s=hw.actuator_watchdog_s,
        )


@dataclass
class Counters:
    """Since the driver started. ``stale`` counts replies with the wrong seq
    (late, duplicated, reordered); ``missing`` expected replies that did not
    come by the deadline; ``clamped`` commands changed by a limit."""

    cycles: int = 0
    sent: int = 0
    received: int = 0
    stale: int = 0
    rejected: int = 0
    bus_errors: int = 0
    missing: int = 0
    clamped: int = 0
    commands_rejected: int = 0
    commands_stale: int = 0  # commands whose seq did not advance (repeated, replayed), ignored
    ticks_skipped: int = 0


@dataclass
class DriverStatus:
    """One cycle's outcome, joint space unless named motor."""

    time: float
    state: DriverState
    seq: int
    q: np.ndarray  # (10) rad
    v: np.ndarray  # (10) rad/s
    tau: np.ndarray  # (10) joint torque the actuators report applying, N m
    fault: np.ndarray  # (10) fault byte per MOTOR node (lcm_bridge ORs them per joint)
    reply_age: np.ndarray  # (10) per joint: the oldest of its motors' newest replies, s
    imu: np.ndarray  # (6) specific force, angular rate (IMU frame)
    contacts: np.ndarray  # (4) 1.0 closed
    contacts_valid: bool
    imu_age: float
    imu_samples: int  # IMU samples in the newest mean (IMU_META; 0: none this cycle)
    imu_flags: int  # protocol.ImuFlag of this cycle's IMU_META
    node_age: np.ndarray  # (11) newest valid reply per node: actuators 1-10, then the sense board, s
    command_seq: int
    damp_reason: str
    reason: Reason  # of the last transition
    reason_text: str
    counters: Counters


def _float32(x: float) -> float:
    """x as a CONFIG frame carries it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


class DriverError(RuntimeError):
    """A request the safety state machine refuses (the message says why)."""


# Joint j depends on motor i where M^-1[j, i] != 0 (hip roll/pitch on both hip motors).
JOINT_MOTORS = np.abs(np.linalg.inv(Transmission().M)) > 1e-12
_DAMP_CMD = P.JointCommand(P.Mode.DAMP, 0, 0.0, 0.0, 0.0, 0.0)
_MAX_LATE_FRAMES = 64
_KNEES = np.array([LEG_JOINTS.index("knee"), 5 + LEG_JOINTS.index("knee")])
_ANKLES = np.array([LEG_JOINTS.index("ankle"), 5 + LEG_JOINTS.index("ankle")])
# Table III, interpolated as ankle_range does, without its input checks (hot path).
_KNEE_TABLE, _ANKLE_MIN_TABLE, _ANKLE_MAX_TABLE = ankle_range_table()
_ZEROS = np.zeros(N)
_ONES = np.ones(N)
_ALL_DAMP = [P.Mode.DAMP] * N
_ALL_IMPEDANCE = [P.Mode.IMPEDANCE] * N


class BruceCanDriver:
    """Host side of BRUCE-CAN v1 (see the module docstring).

    Args:
        transport: a :class:`~bruce_drake.hardware.transport.CanTransport`.
        settings: :class:`DriverSettings`.
        clock: monotonic seconds (``time.monotonic``; a ManualClock in tests).
        service: called after sending and before collecting (emulated devices
            serviced synchronously); None on the robot.
    """

    def __init__(self, transport, settings: DriverSettings, clock: Callable[[], float] = time.monotonic,
                 service: Optional[Callable[[], None]] = None):
        self.transport = transport
        self.settings = s = settings
        self.clock = clock
        self.service = service
        self.tx = Transmission(s.homing_offsets)
        self._M, self._Minv_T = self.tx.M, self.tx.M_inv_T
        self.state = DriverState.DISABLED
        self.damp_reason = ""
        self.reason, self.reason_text = Reason.NONE, ""
        self.counters = Counters()
        self._seq = 0
        # Newest valid reply per motor: motor side.
        self._p = np.zeros(N)
        self._pd = np.zeros(N)
        self._tau_m = np.zeros(N)
        self._fault = np.zeros(N, dtype=np.int64)
        self._reply_time = np.full(N, -math.inf)
        self._got = np.zeros(N, dtype=bool)
        self._health: dict[int, P.JointHealth] = {}
        self._accel = np.zeros(3)
        self._gyro = np.zeros(3)
        self._contacts = np.zeros(4)
        self._contacts_valid = False
        self._accel_time = -math.inf
        self._gyro_time = -math.inf
        self._got_accel = self._got_gyro = self._got_meta = False
        self._imu_samples = 0
        self._imu_flags = 0
        self._sense_time = -math.inf
        self._imu_sample_time = -math.inf  # newest cycle whose IMU took a sample
        self._config_register: Optional[P.Register] = None  # the register of the exchange under way
        self._config_replies: dict[int, P.ConfigReply] = {}
        self._command: Optional[np.ndarray] = None
        self._modes: Optional[np.ndarray] = None
        self._command_time = -math.inf
        self._command_seq = -1
        self._stale_since_accept = 0
        self._enabled_at = -math.inf
        self._hold_p = np.zeros(N)
        kp, kd = s.kp_register, s.kd_register
        self._inv_kp = np.where(kp > 0, 1.0 / np.where(kp > 0, kp, 1.0), np.inf)
        self._inv_kd = np.where(kd > 0, 1.0 / np.where(kd > 0, kd, 1.0), np.inf)
        self.last_sent: list[P.Frame] = []  # this cycle's frames, for inspection

    # --- requests -----------------------------------------------------------

    def set_command(self, command, seq: int = -1, modes=None) -> bool:
        """Takes the latest command (port-contract 50-vector); returns False if refused.

        ``modes``: optional per-motor protocol.Mode (10); IMPEDANCE by default.
        A non-finite value is a controller fault: the command is refused and
        the driver latches DAMP.

        ``seq`` (>= 0: a sequenced source such as LCM; -1: the in-process
        diagram, whose command is fresh by construction): while ENABLED it must
        exceed the last accepted one; a repeated or older command is counted
        (``commands_stale``) and ignored, so a frozen controller or a replay
        does not keep the watchdog fed. While not ENABLED nothing is applied,
        so any seq but the last one re-baselines (a restarted controller
        starts again from 1); the same seq again is still stale.
        """
        if seq >= 0 and (seq == self._command_seq
                         or (self.state == DriverState.ENABLED and seq < self._command_seq)):
            self.counters.commands_stale += 1
            self._stale_since_accept += 1
            return False
        c = np.asarray(command, dtype=float)
        if c.shape != (5 * N,) or not np.all(np.isfinite(c)):
            self.counters.commands_rejected += 1
            self.damp("non-finite or malformed command" if c.size == 5 * N else f"command of shape {c.shape}",
                      Reason.BAD_COMMAND)
            return False
        if modes is not None:
            modes = np.asarray(modes, dtype=np.int64)
            if modes.shape != (N,) or np.any((modes < 0) | (modes > 2)):
                self.counters.commands_rejected += 1
                self.damp(f"command with invalid modes {modes}", Reason.BAD_COMMAND)
                return False
        self._stale_since_accept = 0
        self._command = c
        self._modes = modes
        self._command_time = self.clock()
        self._command_seq = seq
        return True

    def enable(self) -> None:
        """DISABLED -> ENABLED; raises DriverError (nothing sent) when not safe to."""
        reason = self.enable_refusal() or self.verify_configuration()
        if reason:
            raise DriverError(f"ENABLE refused: {reason}")
        if not self._send_nmt(P.NmtCommand.ENABLE):
            self.damp("ENABLE could not be sent (bus off?)", Reason.BUS_ERROR)
            raise DriverError("ENABLE could not be sent (bus off?); the driver is in DAMP")
        self.state = DriverState.ENABLED
        self._transition(Reason.OPERATOR, "enabled")
        self._enabled_at = self.clock()
        self._hold_p = self._p.copy()
        # A command older than the enable is not one to act on (the start guard
        # holds the pose until the next); its arrival still counts for the
        # command watchdog, so a controller already running keeps it fed.
        self._command = None

    @property
    def command_seq(self) -> int:
        """The seq of the last accepted command (-1: none yet)."""
        return self._command_seq

    @property
    def command(self) -> Optional[np.ndarray]:
        """The command being applied (a copy; None before the first after ENABLE)."""
        return None if self._command is None else self._command.copy()

    def has_fresh_command(self) -> bool:
        """An advancing command came within ``command_timeout_s``: enabling now
        would not trip the command watchdog for lack of one."""
        return self.clock() - self._command_time <= self.settings.command_timeout_s

    def enable_refusal(self) -> str:
        """Why :meth:`enable` would refuse now ('' when it would not)."""
        if self.state != DriverState.DISABLED:
            return f"state is {self.state.name}, ENABLE only from DISABLED (after DAMP: clear() first)"
        now = self.clock()
        age = now - self._reply_time
        stale = [n for n, a in zip(_NODES, age) if not a <= self.settings.max_reply_age_s]
        if stale:
            return f"nodes {stale} have no fresh reply"
        if not now - min(self._accel_time, self._gyro_time) <= self.settings.max_reply_age_s:
            return "the sense board has no fresh reply"
        faulty = {n: str(P.Fault(int(f))) for n, f in zip(_NODES, self._fault) if f}
        if faulty:
            return f"faults reported: {faulty}"
        return ""

    def configuration_targets(self) -> dict[P.Register, np.ndarray]:
        """What each actuator's registers must hold (10 values each, node order)."""
        s = self.settings
        return {P.Register.KP: np.asarray(s.kp_register, float), P.Register.KD: np.asarray(s.kd_register, float),
                P.Register.TORQUE_LIMIT: np.full(N, float(s.motor_torque_limit)),
                P.Register.WATCHDOG: np.full(N, 1000.0 * s.actuator_watchdog_s)}

    def verify_configuration(self) -> str:
        """Writes every configuration register of every actuator, then reads each
        back; '' when all hold the configured values, else what is wrong, node
        and register named. Only while DISABLED (an actuator refuses a write
        otherwise). Blocks for up to eight reply deadlines (one exchange per
        register and direction, each at most CONFIG_REPLY_TIMEOUT_S;
        configuration frames travel only here)."""
        if self.state != DriverState.DISABLED:
            return f"configuration is written only while DISABLED (state {self.state.name})"
        problems = []
        for register, values in self.configuration_targets().items():
            name = register.name.lower()
            for read_only in (False, True):
                replies = self._config_exchange(register, values, read_only)
                if replies is None:
                    self.damp("configuration could not be sent (bus off?)", Reason.BUS_ERROR)
                    return "configuration could not be sent (bus off?); the driver is in DAMP"
                silent = [n for n in _NODES if n not in replies]
                if silent:
                    problems.append(f"node{'s' if len(silent) > 1 else ''} {', '.join(map(str, silent))} "
                                    f"register {name}: no CONFIG_REPLY")
                for node, r in sorted(replies.items()):
                    want = _float32(values[node - 1])
                    if r.result != P.ConfigResult.OK:
                        problems.append(f"node {node} register {name}: {'read' if read_only else 'write'} "
                                        f"answered {r.result.name}")
                    elif not abs(r.value - want) <= 1e-6 * max(1.0, abs(want)):
                        problems.append(f"node {node} register {name}: configured {want:g}, reads back {r.value:g}")
                if problems:
                    return "; ".join(problems)
        return ""

    def _config_exchange(self, register: P.Register, values, read_only: bool) -> Optional[dict[int, P.ConfigReply]]:
        """The replies to one CONFIG_WRITE per actuator, by node; None when a frame could not be sent."""
        self._config_register, self._config_replies = register, {}
        try:
            frames = [P.encode_config_write(n, P.ConfigWrite(register, read_only, float(values[n - 1])))
                      for n in _NODES]
            if not self._send_frames(frames):
                return None
            if self.service is not None:
                self.service()
            self._collect(self.clock() + max(self.settings.reply_deadline_s, CONFIG_REPLY_TIMEOUT_S),
                          lambda: len(self._config_replies) == N)
            return self._config_replies
        finally:
            self._config_register = None

    def disable(self) -> None:
        """ENABLED -> DISABLED (no torque). From DAMP nothing happens: clear() first."""
        if self.state == DriverState.ENABLED:
            self._send_nmt(P.NmtCommand.DISABLE)
            self.state = DriverState.DISABLED
            self._transition(Reason.OPERATOR, "disabled")

    def damp(self, reason: str, code: Reason = Reason.OPERATOR) -> None:
        """Latches DAMP (all actuators damping) and says why; idempotent (the
        first reason is kept: it is the one that explains the rest)."""
        if self.state == DriverState.DAMP:
            return
        self.state = DriverState.DAMP
        self.damp_reason = reason
        self._transition(code, reason)
        self._send_nmt(P.NmtCommand.DAMP)

    def _transition(self, code: Reason, text: str) -> None:
        self.reason, self.reason_text = code, text

    def clear(self) -> None:
        """DAMP -> DISABLED by CLEAR_FAULT; ENABLE is then needed to move again."""
        if self.state != DriverState.DAMP:
            return
        self._send_nmt(P.NmtCommand.CLEAR_FAULT)
        self.state = DriverState.DISABLED
        self.damp_reason = ""
        self._transition(Reason.OPERATOR, "cleared")

    def close(self) -> None:
        """Damping on the way out (every path: normal, exception, Ctrl-C)."""
        try:
            self.damp(self.damp_reason or "driver closed", Reason.CLOSED)
            self._send_nmt(P.NmtCommand.DAMP)  # again, in case DAMP was entered before a bus recovered
            self._send_frames(P.encode_joint_commands(self._seq, _ALL_DAMP, _ZEROS, _ZEROS, _ZEROS, _ZEROS))
        finally:
            self.transport.close()

    def __enter__(self) -> "BruceCanDriver":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    # --- the cycle ------------------------------------------------------------

    def cycle(self) -> DriverStatus:
        """One I/O cycle (see the module docstring); returns its status."""
        s = self.settings
        now = self.clock()
        self.counters.cycles += 1
        if self.state == DriverState.ENABLED:
            self._check_watchdogs(now)
        self._seq = P.next_seq(self._seq)
        frames = [P.encode_sync(P.Sync(self._seq))]
        frames += self._joint_frames(now)
        self.last_sent = frames
        self._got[:] = False
        self._got_accel = self._got_gyro = self._got_meta = False
        self._imu_samples = self._imu_flags = 0
        if not self._send_frames(frames) and self.state != DriverState.DAMP:
            self.damp("send failed (bus off?)", Reason.BUS_ERROR)
        if self.service is not None:
            self.service()
        self._collect(now + s.reply_deadline_s, self._cycle_answered)
        if self._got_accel and self._got_gyro and self._got_meta:
            self._accel_time = self._gyro_time = self._sense_time
            # Out of range still shows the IMU sampling (a hard impact); missed does not.
            if self._imu_samples or self._imu_flags & P.ImuFlag.OUT_OF_RANGE:
                self._imu_sample_time = self._sense_time
        self.counters.missing += (int(N - self._got.sum()) + (not self._got_accel) + (not self._got_gyro)
                                  + (not self._got_meta))
        return self.status()

    def _check_watchdogs(self, now: float) -> None:
        s = self.settings
        guard_over = now - self._enabled_at >= s.start_guard_s
        if guard_over and not now - self._command_time <= s.command_timeout_s:
            silent = now - self._command_time
            if self._stale_since_accept:
                self.damp(f"command seq {self._command_seq} has not advanced for {silent:.3f} s "
                          f"({self._stale_since_accept} repeated or older commands ignored)", Reason.COMMAND_STALLED)
            else:
                self.damp(f"command input silent for {silent:.3f} s" if math.isfinite(silent)
                          else "command input silent: no command since ENABLE", Reason.COMMAND_TIMEOUT)
            return
        age = now - self._reply_time
        worst = int(np.argmax(age))
        if not age[worst] <= s.max_reply_age_s:
            self.damp(f"node {worst + 1}: newest reply {age[worst]:.4f} s old", Reason.REPLY_TIMEOUT)
            return
        if not now - min(self._accel_time, self._gyro_time) <= s.max_reply_age_s:
            self.damp("sense board: no fresh IMU frame", Reason.SENSE_TIMEOUT)
        elif not now - self._imu_sample_time <= s.max_reply_age_s:
            self.damp(f"sense board: the IMU took no sample for {now - self._imu_sample_time:.4f} s",
                      Reason.SENSE_TIMEOUT)

    def _joint_frames(self, now: float) -> list[P.Frame]:
        seq = self._seq
        if self.state != DriverState.ENABLED:
            return P.encode_joint_commands(seq, _ALL_DAMP, _ZEROS, _ZEROS, _ZEROS, _ZEROS)
        s = self.settings
        if now - self._enabled_at < s.start_guard_s or self._command is None:
            # Start guard: hold the pose measured at ENABLE with the register gains.
            return P.encode_joint_commands(seq, _ALL_IMPEDANCE, self._hold_p, _ZEROS, _ZEROS, _ONES)
        p_des, pd_des, tau_m, scale = self.motor_command(self._command)
        modes = self._modes
        if modes is None:
            return P.encode_joint_commands(seq, _ALL_IMPEDANCE, p_des, pd_des, tau_m, scale)
        damp = modes == P.Mode.DAMP
        torque_only = modes == P.Mode.TORQUE_ONLY
        keep = ~damp
        return P.encode_joint_commands(seq, modes.tolist(), np.where(keep, p_des, 0.0), np.where(keep, pd_des, 0.0),
                                       np.where(keep, tau_m, 0.0), np.where(keep & ~torque_only, scale, 0.0))

    def motor_command(self, command: np.ndarray):
        """Clamped motor-side (p_des, pd_des, tau_ff, gain_scale) from a port-contract command.

        ``command`` is finite (``set_command`` refuses anything else). This runs
        every cycle: np.minimum/np.maximum and one comparison array stand in for
        np.clip and several np.any calls, which cost more on ten values.
        """
        s = self.settings
        q_cmd, v_cmd, kp_cmd, kd_cmd = (command[ports.Q_DES], command[ports.V_DES],
                                        command[ports.KP], command[ports.KD])
        q_des = np.minimum(np.maximum(q_cmd, s.q_min), s.q_max)
        # The ankle's range depends on the knee (paper Table III, the linkage).
        knees = q_des[_KNEES]
        lo = np.interp(knees, _KNEE_TABLE, _ANKLE_MIN_TABLE)
        hi = np.interp(knees, _KNEE_TABLE, _ANKLE_MAX_TABLE)
        q_des[_ANKLES] = np.minimum(np.maximum(q_des[_ANKLES], lo), hi)
        v_des = np.minimum(np.maximum(v_cmd, -s.max_joint_velocity), s.max_joint_velocity)
        kp = np.maximum(kp_cmd, 0.0)
        kd = np.maximum(kd_cmd, 0.0)
        p_des = self._M @ q_des + self.tx.offset
        pd_des = self._M @ v_des
        tau_m = self._Minv_T @ command[ports.TAU_FF]
        scale = np.minimum(np.maximum(np.minimum(kp * self._inv_kp, kd * self._inv_kd), 0.0), 1.0)
        scale = np.floor(scale * P.GAIN_SCALE_STEPS) / P.GAIN_SCALE_STEPS  # what the byte carries
        if s.host_residual_gains:
            tau_m = tau_m + (kp - scale * s.kp_register) * (p_des - self._p) \
                + (kd - scale * s.kd_register) * (pd_des - self._pd)
        lim = s.motor_torque_limit
        # Clamped if a limit changed q or v, a gain was negative or a torque saturates.
        if ((q_des != q_cmd).any() or (v_des != v_cmd).any() or (np.abs(tau_m) > lim).any()
                or (kp != kp_cmd).any() or (kd != kd_cmd).any()):
            self.counters.clamped += 1
        return p_des, pd_des, np.minimum(np.maximum(tau_m, -lim), lim), scale

    def _send_frames(self, frames) -> bool:
        for frame in frames:
            try:
                self.transport.send(frame)
            except can.CanError:
                self.counters.bus_errors += 1
                return False
            self.counters.sent += 1
        return True

    def _send_nmt(self, command: P.NmtCommand) -> bool:
        return self._send_frames([P.encode_nmt(P.Nmt(command, P.ALL_NODES))])

    def _cycle_answered(self) -> bool:
        return self._got_accel and self._got_gyro and self._got_meta and self._got.all()

    def _collect(self, deadline: float, done: Callable[[], bool]) -> None:
        """Waits for replies until ``done()`` or ``deadline``; frames already queued by then
        are still read (the deadline bounds the waiting, not the reading), at
        most ``_MAX_LATE_FRAMES`` of them, so a babbling node cannot hold the cycle.
        Each wait takes every frame queued by its end (one call, not one per frame)."""
        recv, clock, handle = self.transport.recv_batch, self.clock, self._handle
        while not done():
            remaining = deadline - clock()
            frames = recv(max(remaining, 0.0), _MAX_LATE_FRAMES if remaining <= 0 else 256)
            if not frames:
                return
            for msg in frames:
                handle(msg)
            if remaining <= 0:
                return

    def _handle(self, msg: can.Message) -> None:
        c = self.counters
        c.received += 1
        if msg.is_error_frame:
            c.bus_errors += 1
            return
        if msg.is_extended_id or msg.is_remote_frame:
            c.rejected += 1
            return
        try:
            kind, node, value = P.decode_frame(msg.arbitration_id, msg.data)
        except P.FrameError:
            c.rejected += 1
            return
        if kind is P.FrameKind.JOINT_STATE:
            i = node - 1
            if value.seq != self._seq or self._got[i]:
                c.stale += 1
                return
            self._got[i] = True
            self._p[i], self._pd[i], self._tau_m[i] = value.q, value.qd, value.tau
            self._fault[i] = int(value.fault)
            self._reply_time[i] = self.clock()
            if value.fault and self.state == DriverState.ENABLED:
                self.damp(f"node {node} reports {P.Fault(value.fault)!r}", Reason.NODE_FAULT)
        elif kind is P.FrameKind.IMU_ACCEL:
            if value.seq != self._seq or self._got_accel:
                c.stale += 1
                return
            self._got_accel = True
            self._accel[:] = value.accel
            self._contacts[:] = value.contacts
            self._contacts_valid = value.contacts_valid
            self._sense_time = self.clock()
        elif kind is P.FrameKind.IMU_GYRO:
            if value.seq != self._seq or self._got_gyro:
                c.stale += 1
                return
            self._got_gyro = True
            self._gyro[:] = value.gyro
            self._sense_time = self.clock()
        elif kind is P.FrameKind.IMU_META:
            if value.seq != self._seq or self._got_meta:
                c.stale += 1
                return
            self._got_meta = True
            self._imu_samples, self._imu_flags = value.samples, int(value.flags)
            self._sense_time = self.clock()
        elif kind is P.FrameKind.CONFIG_REPLY:
            if value.register != self._config_register or node in self._config_replies:
                c.stale += 1  # an answer to an exchange that has ended
                return
            self._config_replies[node] = value
        elif kind is P.FrameKind.JOINT_HEALTH:
            self._health[node] = value
            if value.fault and self.state == DriverState.ENABLED:
                self.damp(f"node {node} health reports {P.Fault(value.fault)!r}", Reason.NODE_FAULT)
        elif kind is P.FrameKind.NMT:
            # We do not hear our own frames: an NMT is someone else's, e.g. an e-stop button.
            if value.command == P.NmtCommand.DAMP:
                self.damp(f"e-stop frame on the bus (target {value.target_node})", Reason.ESTOP)
        else:  # JOINT_CMD, SYNC or CONFIG_WRITE from another host: not ours to act on
            c.rejected += 1

    # --- readout ----------------------------------------------------------------

    def status(self) -> DriverStatus:
        now = self.clock()
        age = now - self._reply_time
        joint_age = np.where(JOINT_MOTORS, age[None, :], -np.inf).max(axis=1)
        # The transmission's maps without their input checks (these arrays are ours, finite):
        # row vectors times (M^-1)^T, exactly as Transmission computes them.
        M_inv_T = self._Minv_T
        return DriverStatus(
            time=now,
            state=self.state,
            seq=self._seq,
            q=(self._p - self.tx.offset) @ M_inv_T,
            v=self._pd @ M_inv_T,
            tau=self._tau_m @ self._M,
            fault=self._fault.copy(),
            reply_age=joint_age,
            imu=np.concatenate([self._accel, self._gyro]),
            contacts=self._contacts.copy(),
            contacts_valid=self._contacts_valid,
            imu_age=now - min(self._accel_time, self._gyro_time),
            imu_samples=self._imu_samples,
            imu_flags=self._imu_flags,
            node_age=np.append(age, now - min(self._accel_time, self._gyro_time)),
            command_seq=self._command_seq,
            damp_reason=self.damp_reason,
            reason=self.reason,
            reason_text=self.reason_text,
            counters=replace(self.counters),
        )

    @property
    def health(self) -> dict[int, P.JointHealth]:
        """Newest JOINT_HEALTH per node."""
        return dict(self._health)
