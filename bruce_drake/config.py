"""Scenario configuration: one YAML file, loaded into these dataclasses.

The file is read with Drake's ``yaml_load_typed``: the robot block is chosen
by a YAML tag (``robot: !Sim {...}``; ``!Hardware`` for the robot), and so is
the controller (``controller: !Impedance {...}``). Unknown keys and values of
the wrong type fail at load time; :func:`load_scenario` adds the file and
key path to Drake's message, and :meth:`Scenario.validate` checks values.
``--set key.path=value`` overrides single keys after loading.

Each section's class lives beside the system it configures and validates
itself (``validate(prefix)`` raising :class:`ConfigError` with the key's
path); this module composes them into the :class:`Scenario`, and every
section's class can be imported from here.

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

from bruce_drake.config_schema import ConfigError, TaggedLoader, check_schema, positive, read_checked
from bruce_drake.hardware.config import CanBus, Hardware, HardwareEmulator
from bruce_drake.models.config import ModelConfig
from bruce_drake.systems.baseline import Damping, Impedance
from bruce_drake.systems.estimator import EstimatorConfig
from bruce_drake.systems.jump import Jump
from bruce_drake.systems.mhpc import Mhpc
from bruce_drake.systems.pushes import Push
from bruce_drake.systems.scene import FlatGround, SeesawBoard
from bruce_drake.systems.seesaw import Seesaw
from bruce_drake.systems.sensors import ContactSwitchConfig, EncoderConfig, ImuConfig
from bruce_drake.systems.sim_config import Sim
from bruce_drake.systems.walking.config import Walk

__all__ = [
    "CanBus", "ConfigError", "ContactSwitchConfig", "Damping", "EncoderConfig", "EstimatorConfig", "FlatGround",
    "Hardware", "HardwareEmulator", "Impedance", "ImuConfig", "InitialState", "Jump", "Mhpc", "ModelConfig",
    "Outputs", "Push", "STATE_SOURCES", "Scenario", "Seesaw", "SeesawBoard", "Sim", "TaggedLoader", "Walk",
    "apply_override", "check_schema", "controller_model_config", "dump_scenario", "load_scenario",
    "loads_scenario",
]


@dataclass
class InitialState:
    """Initial pose: the nominal standing posture, lifted by ``drop_height``
    [m] (the robot falls onto its feet), shifted by ``base_offset`` [m]."""

    drop_height: float = 0.0
    base_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    base_velocity: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def validate(self, prefix: str) -> None:
        if self.drop_height < 0:
            raise ConfigError(f"{prefix}.drop_height: must be >= 0, got {self.drop_height}")
        for key in ("base_offset", "base_velocity"):
            if len(getattr(self, key)) != 3:
                raise ConfigError(f"{prefix}.{key}: expected 3 values, got {len(getattr(self, key))}")


@dataclass
class Outputs:
    """What a run writes to its directory."""

    recording: bool = True  # Meshcat recording as recording.html
    recording_fps: float = 32.0
    log_period: float = 0.004  # s between logged samples (250 Hz)
    plots: bool = True

    def validate(self, prefix: str) -> None:
        positive(self, prefix, ("recording_fps", "log_period"))


STATE_SOURCES = ("estimator", "ground_truth")
# Controller configs whose validate() returns (key, message) pairs instead of
# raising with a prefix; their rate_hz is checked here.
_PAIR_VALIDATED = (Mhpc, Jump, Seesaw, Walk)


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
    # The estimator always runs and is logged; state_source says what a
    # controller that needs the floating-base state reads: 'estimator' (as on
    # hardware) or 'ground_truth' (simulation only).
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    state_source: str = "estimator"

    def validate(self) -> None:
        """Raises ConfigError naming the key of the first bad value."""
        self.robot.validate("robot")
        if self.controller_model is not None:
            self.controller_model.validate("controller_model")
        controller = self.controller
        if isinstance(controller, _PAIR_VALIDATED):
            for key, message in controller.validate():
                raise ConfigError(f"controller.{key}: {message}")
            positive(controller, "controller", ("rate_hz",))
        else:
            controller.validate("controller")
        if not self.duration > 0:
            raise ConfigError(f"duration: must be > 0, got {self.duration}")
        if self.realtime_rate < 0:
            raise ConfigError(f"realtime_rate: must be >= 0, got {self.realtime_rate}")
        if self.state_source not in STATE_SOURCES:
            raise ConfigError(f"state_source: expected one of {', '.join(STATE_SOURCES)}, got '{self.state_source}'")
        if self.state_source == "ground_truth" and not isinstance(self.robot, Sim):
            raise ConfigError("state_source: 'ground_truth' exists only in simulation (robot: !Sim)")
        self.estimator.validate("estimator")
        self.initial_state.validate("initial_state")
        for i, push in enumerate(self.pushes):
            push.validate(f"pushes[{i}]")
        self.outputs.validate("outputs")


def controller_model_config(scenario: "Scenario") -> ModelConfig:
    """The controller's model: as configured, else the robot's."""
    if scenario.controller_model is not None:
        return scenario.controller_model
    return scenario.robot.model


def _drake_message(e: Exception) -> str:
    return str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Loads and validates a scenario; raises ConfigError naming file and key."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"scenario file not found: {path}")
    read_checked(path.read_text(), str(path), Scenario)
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path), defaults=Scenario())
    except (RuntimeError, ValueError, TypeError) as e:
        raise ConfigError(f"{path}: {_drake_message(e)}") from None
    for item in overrides or []:
        apply_override(scenario, item)
    scenario.validate()
    return scenario


def loads_scenario(text: str, source: str = "<scenario>") -> Scenario:
    read_checked(text, source, Scenario)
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
