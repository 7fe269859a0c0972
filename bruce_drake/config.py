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

import copy
import dataclasses
import textwrap
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from bruce_drake.config_schema import (
    ConfigError,
    TaggedLoader,
    check_schema,
    nonfinite,
    positive,
    read_checked,
    read_yaml,
)
from bruce_drake.hardware.config import CanBus, Hardware, HardwareEmulator
from bruce_drake.models.builder import body_names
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
    markers: bool = True  # the controller's view in the recording (CoM, support polygon, plan, ...)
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
        """Raises ConfigError with one message per problem: every number that
        is not finite, then the first bad value of each section."""
        problems = nonfinite(self)
        if problems:  # the sections' rules assume finite numbers
            raise ConfigError(*problems)
        for check in self._section_checks():
            try:
                check()
            except ConfigError as e:
                problems += e.problems
        if problems:
            raise ConfigError(*problems)

    def _section_checks(self):
        bodies = body_names() + (["board"] if isinstance(self.robot, Sim) and isinstance(
            self.robot.scene, SeesawBoard) else [])
        checks = [lambda: self.robot.validate("robot"), self._validate_controller, self._validate_run,
                  lambda: self.estimator.validate("estimator"), lambda: self.initial_state.validate("initial_state"),
                  lambda: self.outputs.validate("outputs")]
        if self.controller_model is not None:
            checks.append(lambda: self.controller_model.validate("controller_model"))
        checks += [lambda i=i, push=push: push.validate(f"pushes[{i}]", bodies) for i, push in enumerate(self.pushes)]
        return checks

    def _validate_controller(self) -> None:
        controller = self.controller
        if isinstance(controller, _PAIR_VALIDATED):
            for key, message in controller.validate():
                raise ConfigError(f"controller.{key}: {message}")
            positive(controller, "controller", ("rate_hz",))
            _gains_nonnegative(controller, "controller")
        else:
            controller.validate("controller")

    def _validate_run(self) -> None:
        if not self.duration > 0:
            raise ConfigError(f"duration: must be > 0 s, got {self.duration}")
        if self.realtime_rate < 0:
            raise ConfigError(f"realtime_rate: must be >= 0 (0: as fast as possible), got {self.realtime_rate}")
        if self.state_source not in STATE_SOURCES:
            raise ConfigError(f"state_source: expected one of {', '.join(STATE_SOURCES)}, got '{self.state_source}'")
        if self.state_source == "ground_truth" and not isinstance(self.robot, Sim):
            raise ConfigError("state_source: 'ground_truth' exists only in simulation (robot: !Sim)")
        if self.pushes and isinstance(self.robot, Hardware) and not self.robot.emulator.enabled:
            raise ConfigError("pushes: only a simulated robot is pushed (robot: !Sim, or the hardware emulator)")


def _gains_nonnegative(section, prefix: str) -> None:
    """The rule for the gains of the controllers validated by (key, message)
    pairs: every key named as a gain (kp, kd, kp_*, kd_*, ki_*, k_*, *_kp,
    *_kd) is >= 0: a negative gain pushes away from its target."""
    for f in dataclasses.fields(section):
        name, value = f.name, getattr(section, f.name)
        gain = name in ("kp", "kd") or name.startswith(("kp_", "kd_", "ki_", "k_")) or name.endswith(("_kp", "_kd"))
        if gain and isinstance(value, (int, float)) and not isinstance(value, bool) and not value >= 0:
            raise ConfigError(f"{prefix}.{name}: a gain, must be >= 0, got {value}")


def controller_model_config(scenario: "Scenario") -> ModelConfig:
    """The controller's model: as configured, else the robot's."""
    if scenario.controller_model is not None:
        return scenario.controller_model
    return scenario.robot.model


def _drake_message(e: Exception) -> str:
    return str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__


def _parse(text: str, source: str) -> Scenario:
    read_checked(text, source, Scenario)
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=Scenario())
    except Exception as e:  # what the pre-check let through is still the user's input: no traceback
        raise ConfigError(f"{source}: {_drake_message(e)}") from None


def load_scenario(path: str | Path, overrides: list[str] | None = None) -> Scenario:
    """Loads and validates a scenario; raises ConfigError naming file and key."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"scenario file not found: {path}")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{path}: cannot be read ({e})") from None
    scenario = _parse(text, str(path))
    for item in overrides or []:
        apply_override(scenario, item)
    scenario.validate()
    return scenario


def loads_scenario(text: str, source: str = "<scenario>") -> Scenario:
    scenario = _parse(text, source)
    scenario.validate()
    return scenario


def apply_override(scenario: Scenario, item: str) -> None:
    """Applies one ``key.path=value`` (list items by index: ``pushes.0.time``).

    The value is YAML, read by the rules of the scenario file (Drake's
    loader, after the same pre-check): ``1e6`` and ``.inf`` are numbers, a
    section takes a mapping (``robot.imu={rate_hz: 500}`` changes only the
    keys given) and a tagged one its tag (``controller=!Damping {kd: 1}``).
    """
    if "=" not in item:
        raise ConfigError(f"--set '{item}': expected key.path=value")
    key, text = item.split("=", 1)
    key = key.strip()
    parts = [p for p in key.split(".") if p]
    if not parts:
        raise ConfigError(f"--set '{item}': empty key")
    obj, hint = scenario, Scenario
    for depth, part in enumerate(parts[:-1]):
        obj, hint = _child(obj, hint, part, ".".join(parts[: depth + 1]))
    leaf = parts[-1]
    old, leaf_hint = _child(obj, hint, leaf, key)
    value = _parse_value(text, leaf_hint, old, key)
    if isinstance(obj, list):
        obj[int(leaf)] = value
    else:
        setattr(obj, leaf, value)


def _child(obj, hint, part, key):
    """The item ``part`` of ``obj`` (a dataclass or a list of type ``hint``) and its type."""
    if isinstance(obj, list):
        try:
            index = int(part)
            if index < 0:
                raise IndexError(index)
            return obj[index], typing.get_args(hint)[0]
        except (ValueError, IndexError):
            raise ConfigError(f"--set {key}: no list item '{part}' (the list has {len(obj)})") from None
    if not dataclasses.is_dataclass(obj) or part not in {f.name for f in dataclasses.fields(obj)}:
        known = ", ".join(f.name for f in dataclasses.fields(obj)) if dataclasses.is_dataclass(obj) else "none"
        raise ConfigError(f"--set {key}: unknown key '{part}' (known here: {known})")
    child_hint = typing.get_type_hints(type(obj))[part]
    value = getattr(obj, part)
    if value is None:  # an unset optional section: setting one of its keys creates it
        options = [a for a in typing.get_args(child_hint) if dataclasses.is_dataclass(a)]
        if len(options) == 1:
            value = options[0]()
            setattr(obj, part, value)
    return value, child_hint


def _parse_value(text: str, hint, old, key: str):
    """``text`` read as the YAML value of a key of type ``hint`` (now ``old``)."""
    if isinstance(old, list) and typing.get_origin(hint) is not list:  # the Optional[list] case
        hint = next(a for a in typing.get_args(hint) if typing.get_origin(a) is list)
    document = "value:\n" + textwrap.indent(text, "  ") if text.strip() else "value: ''"
    raw = read_yaml(document, f"--set {key}")
    try:
        check_schema(raw["value"] if isinstance(raw, dict) else raw, hint, key)
    except ConfigError as e:
        raise ConfigError(f"--set {e}") from None
    leaf = dataclasses.make_dataclass("Override", [("value", hint, dataclasses.field(default=None))])
    try:
        return yaml_load_typed(schema=leaf, data=document, defaults=leaf(copy.deepcopy(old))).value
    except Exception as e:  # as in _parse
        raise ConfigError(f"--set {key}: {_drake_message(e)}") from None


def dump_scenario(scenario: Scenario) -> str:
    return yaml_dump_typed(scenario, schema=Scenario)
