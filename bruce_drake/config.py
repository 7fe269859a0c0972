"""Scenario configuration: one YAML file, loaded into these dataclasses.

The file is read with Drake's ``yaml_load_typed``: the robot block is chosen
by a YAML tag (``robot: !Sim {...}``; ``!Hardware`` for the robot), and so is
the controller (``controller: !Impedance {...}``). Unknown keys and values of
the wrong type fail at load time; :func:`load_scenario` adds the file and
key path to Drake's message, and :meth:`Scenario.validate` checks values.
``--set key.path=value`` overrides single keys after loading.

Only what differs from the defaults needs to be written; ``bruce-drake
show-config`` prints the resolved configuration.
"""

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from bruce_drake.systems.estimator import EstimatorConfig
from bruce_drake.systems.jump import Jump
from bruce_drake.systems.mhpc import Mhpc
from bruce_drake.systems.pushes import Push
from bruce_drake.systems.scene import FlatGround, SeesawBoard
from bruce_drake.systems.seesaw import Seesaw
from bruce_drake.systems.sensors import ContactSwitchConfig, EncoderConfig, ImuConfig
from bruce_drake.systems.walking.config import Walk


class ConfigError(ValueError):
    """A scenario that cannot be used; the message names the key."""


@dataclass
class ModelConfig:
    """Which BRUCE: a variant name ('paper', 'bruce_op') or a parameter file,
    plus simple perturbations for studying model error."""

    params: str = "paper"
    body_mass_scale: float = 1.0  # multiplies the body (base) mass


@dataclass
class Sim:
    """The simulated robot block (MultibodyPlant + actuator and sensor models)."""

    time_step: float = 0.001
    discrete_contact_approximation: str = "lagged"  # 'lagged' or 'sap'
    penetration_allowance: float = 0.001
    stiction_tolerance: float = 1e-3
    friction: float = 0.8
    model: ModelConfig = field(default_factory=ModelConfig)
    motor_torque_limit: float = 10.5  # N m per motor (peak)
    imu: ImuConfig = field(default_factory=ImuConfig)
    contact_switch: ContactSwitchConfig = field(default_factory=ContactSwitchConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    # What the robot stands on: !FlatGround {} or !SeesawBoard {...}.
    scene: Union[FlatGround, SeesawBoard] = field(default_factory=FlatGround)


@dataclass
class CanBus:
    """One CAN bus: a python-can interface and channel, and the nodes on it.

    ``interface`` is any python-can interface name ('socketcan' on the robot,
    'virtual' in tests and with the emulator). ``nodes`` lists the BRUCE-CAN
    nodes wired to this bus (actuators 1-10, sense board 20); every node must
    be on exactly one bus.
    """

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1000000
    nodes: list[int] = field(default_factory=lambda: [*range(1, 11), 20])
    log: str = ""  # write every frame to this python-can log file (.log, .asc, .blf, .csv); '' = off


@dataclass
class HardwareEmulator:
    """Emulated actuators and sense board answering on the (virtual) bus,
    driven by a simulated BRUCE (the ``sim`` section, as for ``robot: !Sim``).

    ``encoder_offsets`` [rad, motor side] is the emulated robot's
    uncalibrated encoder zero: it reports ``p_true + encoder_offsets``, so
    ``robot.homing_offsets`` must equal it for joint angles to come out right.
    """

    enabled: bool = False
    sim: Sim = field(default_factory=Sim)
    encoder_offsets: list[float] = field(default_factory=lambda: [0.0] * 10)
    watchdog_s: float = 0.020  # actuator watchdog: no valid JOINT_CMD for this long -> DAMP (latched)
    damping_kd: float = 0.5  # the actuators' DAMP-mode register, N m s/rad motor side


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
    motor_torque_limit: float = 10.5  # N m per motor, tau_ff is clipped to it
    max_joint_velocity: float = 20.0  # rad/s, |v_des| is clipped to it
    max_reply_age_s: float = 0.010  # host watchdog on every actuator's newest valid reply
    command_timeout_s: float = 0.050  # host watchdog on the command input
    start_guard_s: float = 0.25  # after ENABLE, hold the measured pose and ignore commands
    auto_enable: bool = False  # enable as soon as every node answers (emulator, tests)
    lcm_url: str = "udpm://239.255.76.67:7667?ttl=0"  # LCM default; tests use memq:// (in-process only)
    command_channel: str = "BRUCE_COMMAND"
    status_channel: str = "BRUCE_STATUS"
    emulator: HardwareEmulator = field(default_factory=HardwareEmulator)

    def validate(self) -> None:
        """Raises ConfigError naming the first bad key (``robot.`` prefix)."""
        if self.mode not in ("in_process", "lcm"):
            raise ConfigError(f"robot.mode: expected 'in_process' or 'lcm', got '{self.mode}'")
        if self.clock not in ("monotonic", "sim"):
            raise ConfigError(f"robot.clock: expected 'monotonic' or 'sim', got '{self.clock}'")
        for key in ("rate_hz", "reply_deadline_s", "motor_torque_limit", "max_joint_velocity",
                    "max_reply_age_s", "command_timeout_s"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"robot.{key}: must be > 0, got {getattr(self, key)}")
        if self.reply_deadline_s >= 1.0 / self.rate_hz:
            raise ConfigError(f"robot.reply_deadline_s: {self.reply_deadline_s} must be shorter than the "
                              f"period 1/rate_hz = {1.0 / self.rate_hz}")
        if self.start_guard_s < 0:
            raise ConfigError("robot.start_guard_s: must be >= 0")
        for key in ("homing_offsets", "kp_register", "kd_register"):
            if len(getattr(self, key)) != 10:
                raise ConfigError(f"robot.{key}: expected 10 values (motor nodes 1-10), got {len(getattr(self, key))}")
        for key in ("kp_register", "kd_register"):
            if any(not g >= 0 for g in getattr(self, key)):
                raise ConfigError(f"robot.{key}: gains must be >= 0")
        if not self.buses or len(self.buses) > 2:
            raise ConfigError(f"robot.buses: expected one or two buses, got {len(self.buses)}")
        seen = {}
        for i, bus in enumerate(self.buses):
            for node in bus.nodes:
                if node not in (*range(1, 11), 20):
                    raise ConfigError(f"robot.buses[{i}].nodes: unknown node {node} (actuators 1-10, sense board 20)")
                if node in seen:
                    raise ConfigError(f"robot.buses[{i}].nodes: node {node} is already on bus {seen[node]}")
                seen[node] = i
        missing = sorted(set((*range(1, 11), 20)) - set(seen))
        if missing:
            raise ConfigError(f"robot.buses: nodes {missing} are on no bus")
        if self.clock == "sim" and not (self.mode == "in_process" and self.emulator.enabled):
            raise ConfigError("robot.clock: 'sim' is only for the in-process emulator (mode: in_process, "
                              "emulator.enabled: true); a robot runs on 'monotonic'")
        if self.emulator.enabled:
            real = [i for i, b in enumerate(self.buses) if b.interface != "virtual"]
            if real:
                raise ConfigError(f"robot.buses[{real[0]}].interface: the emulator answers on 'virtual' buses only, "
                                  f"got '{self.buses[real[0]].interface}'")
        if len(self.emulator.encoder_offsets) != 10:
            raise ConfigError("robot.emulator.encoder_offsets: expected 10 values")
        if not self.emulator.watchdog_s > 0:
            raise ConfigError("robot.emulator.watchdog_s: must be > 0")


@dataclass
class Impedance:
    """Baseline: joint impedance about the nominal posture, gravity compensated.

    Gains are motor-side (N m/rad, N m s/rad), as the actuators take them.
    """

    rate_hz: float = 500.0
    kp: float = 40.0
    kd: float = 0.8
    gravity_compensation: bool = True


@dataclass
class Damping:
    """Passive: every motor in damping (kd, motor-side N m s/rad); the robot
    sinks to the ground. The safe state, and the first step of bring-up."""

    kd: float = 0.5


@dataclass
class InitialState:
    """Initial pose: the nominal standing posture, lifted by ``drop_height``
    [m] (the robot falls onto its feet), shifted by ``base_offset`` [m]."""

    drop_height: float = 0.0
    base_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    base_velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class Outputs:
    """What a run writes to its directory."""

    recording: bool = True  # Meshcat recording as recording.html
    recording_fps: float = 32.0
    log_period: float = 0.004  # s between logged samples (250 Hz)
    plots: bool = True


STATE_SOURCES = ("estimator", "ground_truth")


@dataclass
class Scenario:
    name: str = "scenario"
    robot: Union[Sim, Hardware] = field(default_factory=Sim)
    # The controller's own model, separate from the simulated plant's. Unset:
    # the same as the robot's model (no model error); on hardware, 'paper'.
    controller_model: Optional[ModelConfig] = None
    controller: Union[Impedance, Damping, Mhpc, Jump, Seesaw, Walk] = field(default_factory=Impedance)
    duration: float = 2.0
    realtime_rate: float = 0.0  # 0 runs as fast as possible
    initial_state: InitialState = field(default_factory=InitialState)
    pushes: list[Push] = field(default_factory=list)
    outputs: Outputs = field(default_factory=Outputs)
    # State estimation (issue 4). The estimator always runs and is logged;
    # state_source says what a controller that needs the floating-base state
    # reads: 'estimator' (as on hardware) or 'ground_truth' (simulation only).
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    state_source: str = "estimator"

    def validate(self) -> None:
        """Raises ConfigError naming the key of the first bad value."""
        positive = {"duration": self.duration}
        if isinstance(self.robot, Sim):
            r = self.robot
            positive.update({"robot.time_step": r.time_step, "robot.friction": r.friction,
                             "robot.penetration_allowance": r.penetration_allowance,
                             "robot.motor_torque_limit": r.motor_torque_limit,
                             "robot.imu.rate_hz": r.imu.rate_hz,
                             "robot.model.body_mass_scale": r.model.body_mass_scale})
            if r.discrete_contact_approximation not in ("lagged", "sap", "similar"):
                raise ConfigError("robot.discrete_contact_approximation: expected 'lagged', 'sap' or "
                                  f"'similar', got '{r.discrete_contact_approximation}'")
            if r.contact_switch.debounce_samples < 1:
                raise ConfigError("robot.contact_switch.debounce_samples: must be >= 1")
            for key, message in (r.scene.validate() if hasattr(r.scene, "validate") else []):
                raise ConfigError(f"robot.scene.{key}: {message}")
            for key, vec in (("robot.imu.accel_bias", r.imu.accel_bias), ("robot.imu.gyro_bias", r.imu.gyro_bias)):
                if len(vec) != 3:
                    raise ConfigError(f"{key}: expected 3 values, got {len(vec)}")
        if isinstance(self.robot, Hardware):
            self.robot.validate()
        if self.controller_model is not None:
            positive["controller_model.body_mass_scale"] = self.controller_model.body_mass_scale
        if hasattr(self.controller, "rate_hz"):
            positive["controller.rate_hz"] = self.controller.rate_hz
        if hasattr(self.controller, "validate"):  # controller configs check their own values
            for key, message in self.controller.validate():
                raise ConfigError(f"controller.{key}: {message}")
        positive["outputs.recording_fps"] = self.outputs.recording_fps
        positive["outputs.log_period"] = self.outputs.log_period
        for key, value in positive.items():
            if not value > 0:
                raise ConfigError(f"{key}: must be > 0, got {value}")
        if self.state_source not in STATE_SOURCES:
            raise ConfigError(f"state_source: expected one of {', '.join(STATE_SOURCES)}, got '{self.state_source}'")
        if self.state_source == "ground_truth" and not isinstance(self.robot, Sim):
            raise ConfigError("state_source: 'ground_truth' exists only in simulation (robot: !Sim)")
        try:
            self.estimator.validate("estimator")
        except ValueError as e:
            raise ConfigError(str(e)) from None
        if self.realtime_rate < 0:
            raise ConfigError(f"realtime_rate: must be >= 0, got {self.realtime_rate}")
        if self.initial_state.drop_height < 0:
            raise ConfigError("initial_state.drop_height: must be >= 0")
        for i, push in enumerate(self.pushes):
            try:
                push.force_vector()
            except ValueError as e:
                raise ConfigError(f"pushes[{i}]: {e}") from None
            if push.time < 0:
                raise ConfigError(f"pushes[{i}].time: must be >= 0")


class _TaggedLoader(yaml.SafeLoader):
    """Reads tags such as !Sim into ``{"_tag": "Sim", ...}`` for checking."""


def _construct_tagged(loader, suffix, node):
    data = loader.construct_mapping(node, deep=True) if isinstance(node, yaml.MappingNode) else {}
    return {"_tag": suffix, **data}


_TaggedLoader.add_multi_constructor("!", _construct_tagged)


def _type_name(t) -> str:
    return getattr(t, "__name__", str(t))


def check_schema(data, schema, path: str = "") -> None:
    """Walks raw YAML data against a dataclass schema; raises ConfigError with
    the key path of the first unknown key or value of the wrong type."""
    import typing

    where = path or "<top level>"
    origin = typing.get_origin(schema)
    if origin is Union:
        options = [a for a in typing.get_args(schema) if a is not type(None)]
        if data is None and type(None) in typing.get_args(schema):
            return
        # As in Drake: an untagged value is the first alternative.
        if isinstance(data, dict) and "_tag" in data:
            match = [o for o in options if _type_name(o) == data["_tag"]]
            if not match:
                names = ", ".join("!" + _type_name(o) for o in options)
                raise ConfigError(f"{where}: unknown type !{data['_tag']}; expected one of {names}")
            return check_schema({k: v for k, v in data.items() if k != "_tag"}, match[0], path)
        return check_schema(data, options[0], path)
    if dataclasses.is_dataclass(schema):
        if data is None:
            return
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping of {_type_name(schema)} keys, got '{data}'")
        hints = typing.get_type_hints(schema)
        for key, value in data.items():
            if key == "_tag":
                continue
            if key not in hints:
                known = ", ".join(hints)
                raise ConfigError(f"{path + '.' if path else ''}{key}: unknown key (known here: {known})")
            check_schema(value, hints[key], f"{path + '.' if path else ''}{key}")
        return
    if origin is list:
        if not isinstance(data, list):
            raise ConfigError(f"{where}: expected a list, got '{data}'")
        (item,) = typing.get_args(schema) or (typing.Any,)
        for i, value in enumerate(data):
            check_schema(value, item, f"{path}[{i}]")
        return
    if schema is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise ConfigError(f"{where}: expected a number, got '{data}'")
    elif schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise ConfigError(f"{where}: expected an integer, got '{data}'")
    elif schema is bool:
        if not isinstance(data, bool):
            raise ConfigError(f"{where}: expected true or false, got '{data}'")
    elif schema is str:
        if not isinstance(data, str):
            raise ConfigError(f"{where}: expected a string, got '{data}'")


def _parse_checked(text: str, source: str) -> None:
    try:
        raw = yaml.load(text, Loader=_TaggedLoader)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {e}") from None
    try:
        check_schema(raw, Scenario)
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def controller_model_config(scenario: "Scenario") -> ModelConfig:
    """The controller's model: as configured, else the simulated robot's."""
    if scenario.controller_model is not None:
        return scenario.controller_model
    if isinstance(scenario.robot, (Sim, Hardware)):
        return scenario.robot.model
    return ModelConfig()


def _drake_message(e: Exception) -> str:
    return str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Loads and validates a scenario; raises ConfigError naming file and key."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"scenario file not found: {path}")
    _parse_checked(path.read_text(), str(path))
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as e:
        raise ConfigError(f"{path}: {_drake_message(e)}") from None
    for item in overrides or []:
        apply_override(scenario, item)
    scenario.validate()
    return scenario


def loads_scenario(text: str, source: str = "<scenario>") -> Scenario:
    _parse_checked(text, source)
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as e:
        raise ConfigError(_drake_message(e)) from None
    scenario.validate()
    return scenario


def apply_override(scenario: Scenario, item: str) -> None:
    """Applies one ``key.path=value`` (list items by index: ``pushes.0.time``).

    The value is parsed as YAML and must fit the type of the key it replaces.
    """
    if "=" not in item:
        raise ConfigError(f"--set '{item}': expected key.path=value")
    key, text = item.split("=", 1)
    parts = [p for p in re.split(r"\.", key.strip()) if p]
    if not parts:
        raise ConfigError(f"--set '{item}': empty key")
    obj = scenario
    for depth, part in enumerate(parts[:-1]):
        obj = _child(obj, part, ".".join(parts[: depth + 1]))
    leaf = parts[-1]
    old = _child(obj, leaf, key)
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ConfigError(f"--set {key}: value '{text}' is not valid YAML ({e})") from None
    value = _coerce(old, value, key)
    if isinstance(obj, list):
        obj[int(leaf)] = value
    else:
        setattr(obj, leaf, value)


def _child(obj, part, key):
    if isinstance(obj, list):
        try:
            return obj[int(part)]
        except (ValueError, IndexError):
            raise ConfigError(f"--set {key}: no list item '{part}'") from None
    if not dataclasses.is_dataclass(obj) or part not in {f.name for f in dataclasses.fields(obj)}:
        known = ", ".join(f.name for f in dataclasses.fields(obj)) if dataclasses.is_dataclass(obj) else "none"
        raise ConfigError(f"--set {key}: unknown key '{part}' (known here: {known})")
    value = getattr(obj, part)
    if value is None:  # an unset optional section: setting one of its keys creates it
        import typing

        options = [a for a in typing.get_args(typing.get_type_hints(type(obj))[part]) if dataclasses.is_dataclass(a)]
        if len(options) == 1:
            value = options[0]()
            setattr(obj, part, value)
    return value


def _coerce(old, value, key):
    if dataclasses.is_dataclass(old):
        raise ConfigError(f"--set {key}: is a section; set one of its keys instead")
    if isinstance(old, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"--set {key}: expected true/false, got '{value}'")
        return value
    if isinstance(old, float) and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(old, int) and isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(old, str) and isinstance(value, (str, int, float)):
        return str(value)
    if isinstance(old, list) and isinstance(value, list):
        return value
    if old is None:
        return value
    raise ConfigError(f"--set {key}: expected a value like '{old}', got '{value}'")


def dump_scenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario, schema=Scenario)
