"""The hardware robot block's configuration: :class:`Hardware` (``robot: !Hardware``),
its :class:`CanBus` list and the :class:`HardwareEmulator` section.

The emulator's simulated robot is configured as ``robot: !Sim`` is
(:class:`~bruce_drake.systems.sim_config.Sim`); naming it loads no simulator.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from bruce_drake.config_schema import ConfigError, positive
from bruce_drake.hardware.protocol import ACTUATOR_NODES, SENSE_NODE
from bruce_drake.models.config import ModelConfig
from bruce_drake.systems.sim_config import Sim

NODES = (*ACTUATOR_NODES, SENSE_NODE)
# DrakeLcm's providers: UDP multicast (the robot), in-process (tests), log file.
LCM_SCHEMES = ("udpm", "memq", "file")


@dataclass
class CanBus:
    """One CAN bus: a python-can interface and channel, and the nodes on it.

    ``interface`` is any python-can interface name ('socketcan' on the robot,
    'virtual' in tests and with the in-process emulator, 'udp_multicast' with
    ``channel: GROUP[:PORT]`` between processes on one machine). ``nodes`` lists the BRUCE-CAN
    nodes wired to this bus (actuators 1-10, sense board 20); every node must
    be on exactly one bus.
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1000000
    nodes: list[int] = field(default_factory=lambda: list(NODES))
    log: str = ""  # write every frame to this python-can log file (.log, .asc, .blf, .csv); '' = off

    def validate(self, prefix: str) -> None:
        import can

        if self.interface not in can.interfaces.VALID_INTERFACES:
            raise ConfigError(f"{prefix}.interface: python-can has no interface '{self.interface}' (known: "
                              f"{', '.join(sorted(can.interfaces.VALID_INTERFACES))})")
        if not self.channel.strip():
            raise ConfigError(f"{prefix}.channel: must name a channel (e.g. can0), got '{self.channel}'")
        positive(self, prefix, ("bitrate",))
        if self.log:
            suffix = Path(self.log.removesuffix(".gz")).suffix.lower()
            if suffix not in can.io.logger.MESSAGE_WRITERS:
                raise ConfigError(f"{prefix}.log: python-can writes no '{suffix}' files (known: "
                                  f"{', '.join(sorted(can.io.logger.MESSAGE_WRITERS))}), got '{self.log}'")
        for node in self.nodes:
            if node not in NODES:
                raise ConfigError(f"{prefix}.nodes: unknown node {node} (actuators 1-10, sense board 20)")
        if len(set(self.nodes)) != len(self.nodes):
            raise ConfigError(f"{prefix}.nodes: a node is listed twice, got {self.nodes}")


@dataclass
class HardwareEmulator:
    """Emulated actuators and sense board answering on the (virtual) bus,
    driven by a simulated BRUCE (the ``sim`` section, as for ``robot: !Sim``).

    ``encoder_offsets`` [rad, motor side] is the emulated robot's
    uncalibrated encoder zero: it reports ``p_true + encoder_offsets``, so
    ``robot.homing_offsets`` must equal it for joint angles to come out right.
    The emulated motors saturate at ``sim.model``'s ``motor_torque_peak``.
    """

    enabled: bool = False  # in the driver's process, on virtual buses; `bruce-drake emulate` runs it as its own
    physics: str = "sim"  # 'sim': the simulated robot of `sim`; 'held': a robot held still in the standing pose
    sim: Sim = field(default_factory=Sim)
    encoder_offsets: list[float] = field(default_factory=lambda: [0.0] * 10)
    watchdog_s: float = 0.020  # actuator watchdog: no valid JOINT_CMD for this long -> DAMP (latched)
    damping_kd: float = 0.5  # the actuators' DAMP-mode register, N m s/rad motor side

    def validate(self, prefix: str) -> None:
        if self.physics not in ("sim", "held"):
            raise ConfigError(f"{prefix}.physics: expected 'sim' or 'held', got '{self.physics}'")
        self.sim.validate(f"{prefix}.sim")
        if len(self.encoder_offsets) != 10:
            raise ConfigError(f"{prefix}.encoder_offsets: expected 10 values, got {len(self.encoder_offsets)}")
        positive(self, prefix, ("watchdog_s",))
        if self.damping_kd < 0:
            raise ConfigError(f"{prefix}.damping_kd: must be >= 0, got {self.damping_kd}")


@dataclass
class Hardware:
    """The real robot (or the emulator) over BRUCE-CAN; see docs/bringup.md.

    mode: 'in_process' -- the robot block owns the CAN driver and runs one
    I/O cycle per tick; 'lcm' -- the robot block publishes commands and reads
    status over LCM from a separate ``bruce-drake driver`` process.

    Gains: JOINT_CMD carries only one ``gain_scale`` byte; the actuators hold
    Kp and Kd as configuration registers (set while DISABLED, outside
    BRUCE-CAN v1). ``kp_register`` and ``kd_register`` [motor side, N m/rad,
    N m s/rad] are what the actuators were configured with; the driver sends
    ``gain_scale = min(kp/Kp, kd/Kd)`` clipped to [0, 1] per motor, so the
    actuator is never stiffer or more damped than asked, and with
    ``host_residual_gains`` adds the rest, ``(kp - s Kp)(p_des - p) +
    (kd - s Kd)(pd_des - pd)``, to tau_ff from the latest reply.

    Motor torques are clamped to ``motor_torque_limit`` [N m per motor];
    unset, to the model's ``motor_torque_peak`` (its parameter file). Set it
    lower for a cautious bring-up.
    """

    mode: str = "in_process"  # 'in_process' or 'lcm'
    buses: list[CanBus] = field(default_factory=lambda: [CanBus()])
    rate_hz: float = 500.0
    reply_deadline_s: float = 0.0015  # collect replies this long after sending
    clock: str = "monotonic"  # 'monotonic' (robot) or 'sim' (deterministic emulator runs)
    model: ModelConfig = field(default_factory=ModelConfig)  # joint limits and torque limits
    homing_offsets: list[float] = field(default_factory=lambda: [0.0] * 10)  # motor side [rad]
    kp_register: list[float] = field(default_factory=lambda: [40.0] * 10)
    kd_register: list[float] = field(default_factory=lambda: [1.0] * 10)
    host_residual_gains: bool = True
    motor_torque_limit: Optional[float] = None  # N m per motor; unset: the model's motor_torque_peak
    max_joint_velocity: float = 20.0  # rad/s, |v_des| is clipped to it
    max_reply_age_s: float = 0.010  # host watchdog on every actuator's newest valid reply
    command_timeout_s: float = 0.050  # host watchdog on the command input
    start_guard_s: float = 0.25  # after ENABLE, hold the measured pose and ignore commands
    actuator_watchdog_s: float = 0.020  # written to every actuator's watchdog register before ENABLE
    auto_enable: bool = False  # enable as soon as every node answers (emulator, tests)
    lcm_url: str = "udpm://239.255.76.67:7667?ttl=0"  # LCM default; tests use memq:// (in-process only)
    command_channel: str = "BRUCE_COMMAND"
    status_channel: str = "BRUCE_STATUS"
    operator_channel: str = "BRUCE_OPERATOR"  # enable / disable / damp / clear / e-stop requests
    emulator: HardwareEmulator = field(default_factory=HardwareEmulator)
    # SCHED_FIFO priority (1-99) of the driver, emulator and diagram processes, all their threads;
    # 0: the normal scheduler. Needs root, CAP_SYS_NICE or an rtprio limit; without, each process
    # says so and runs normally (hardware/realtime.py, set_realtime_priority).
    realtime_priority: int = 0

    def validate(self, prefix: str) -> None:
        if self.mode not in ("in_process", "lcm"):
            raise ConfigError(f"{prefix}.mode: expected 'in_process' or 'lcm', got '{self.mode}'")
        if self.clock not in ("monotonic", "sim"):
            raise ConfigError(f"{prefix}.clock: expected 'monotonic' or 'sim', got '{self.clock}'")
        positive(self, prefix, ("rate_hz", "reply_deadline_s", "max_joint_velocity", "max_reply_age_s",
                                "command_timeout_s", "actuator_watchdog_s"))
        if not 0.001 <= self.actuator_watchdog_s <= 1.0:
            raise ConfigError(f"{prefix}.actuator_watchdog_s: the register holds 1..1000 ms, "
                              f"got {self.actuator_watchdog_s} s")
        if self.motor_torque_limit is not None and not self.motor_torque_limit > 0:
            raise ConfigError(f"{prefix}.motor_torque_limit: must be > 0 (or unset), got {self.motor_torque_limit}")
        if self.reply_deadline_s >= 1.0 / self.rate_hz:
            raise ConfigError(f"{prefix}.reply_deadline_s: {self.reply_deadline_s} must be shorter than the "
                              f"period 1/rate_hz = {1.0 / self.rate_hz}")
        scheme = self.lcm_url.split("://", 1)[0] if "://" in self.lcm_url else ""
        if scheme not in LCM_SCHEMES:
            raise ConfigError(f"{prefix}.lcm_url: expected <provider>://..., the provider one of "
                              f"{', '.join(LCM_SCHEMES)}, got '{self.lcm_url}'")
        for key in ("command_channel", "status_channel"):
            if not getattr(self, key).strip():
                raise ConfigError(f"{prefix}.{key}: must name an LCM channel, got '{getattr(self, key)}'")
        if self.command_channel == self.status_channel:
            raise ConfigError(f"{prefix}.status_channel: must differ from command_channel "
                              f"('{self.command_channel}')")
        if self.start_guard_s < 0:
            raise ConfigError(f"{prefix}.start_guard_s: must be >= 0, got {self.start_guard_s}")
        self.model.validate(f"{prefix}.model")
        for key in ("homing_offsets", "kp_register", "kd_register"):
            if len(getattr(self, key)) != 10:
                raise ConfigError(f"{prefix}.{key}: expected 10 values (motor nodes 1-10), "
                                  f"got {len(getattr(self, key))}")
        for key in ("kp_register", "kd_register"):
            if any(not g >= 0 for g in getattr(self, key)):
                raise ConfigError(f"{prefix}.{key}: gains must be >= 0")
        if not self.buses or len(self.buses) > 2:
            raise ConfigError(f"{prefix}.buses: expected one or two buses, got {len(self.buses)}")
        seen = {}
        for i, bus in enumerate(self.buses):
            bus.validate(f"{prefix}.buses[{i}]")
            for node in bus.nodes:
                if node in seen:
                    raise ConfigError(f"{prefix}.buses[{i}].nodes: node {node} is already on bus {seen[node]}")
                seen[node] = i
        missing = sorted(set(NODES) - set(seen))
        if missing:
            raise ConfigError(f"{prefix}.buses: nodes {missing} are on no bus")
        if self.clock == "sim" and not (self.mode == "in_process" and self.emulator.enabled):
            raise ConfigError(f"{prefix}.clock: 'sim' is only for the in-process emulator (mode: in_process, "
                              "emulator.enabled: true); a robot runs on 'monotonic'")
        if self.emulator.enabled:
            real = [i for i, b in enumerate(self.buses) if b.interface != "virtual"]
            if real:
                raise ConfigError(f"{prefix}.buses[{real[0]}].interface: the emulator answers on 'virtual' buses "
                                  f"only, got '{self.buses[real[0]].interface}'")
        self.emulator.validate(f"{prefix}.emulator")
