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
from bruce_drake.systems.mhpc import Mhpc, MhpcGains, MhpcWeights
from bruce_drake.systems.pushes import Push
from bruce_drake.systems.scene import FlatGround, SeesawBoard
from bruce_drake.systems.seesaw import Seesaw
from bruce_drake.systems.sensors import ContactSwitchConfig, EncoderConfig, ImuConfig
from bruce_drake.systems.sim_config import Sim

__all__ = [
    "CanBus", "ConfigError", "ContactSwitchConfig", "Damping", "EncoderConfig", "EstimatorConfig", "FlatGround",
    "Hardware", "HardwareEmulator", "Impedance", "ImuConfig", "InitialState", "Jump", "Mhpc", "ModelConfig",
    "Outputs", "Push", "STATE_SOURCES", "Scenario", "Seesaw", "SeesawBoard", "Sim", "TaggedLoader", "Walk",
    "apply_override", "check_schema", "controller_model_config", "dump_scenario", "load_scenario",
    "loads_scenario",
]


@dataclass
class Walk:
    """Walking (issue 6): footsteps from a velocity command, LIPM CoM MPC,
    cycloidal swing, leg IK; see bruce_drake/systems/walking. ``mode``
    'open_loop' (joint targets tracked by the actuator PD, as in the paper)
    or 'closed_loop' (the MHPC tracks the plan; needs the MHPC). Gains are
    motor-side. Times in s, lengths in m, angles in rad."""

    mode: str = "open_loop"
    rate_hz: float = 500.0
    velocity: list[float] = field(default_factory=lambda: [0.1, 0.0, 0.0])  # vx, vy, yaw rate
    walk_duration: float = 20.0  # time spent stepping
    start_time: float = 0.6  # standing (double support) before the first step
    swing_duration: float = 0.24
    double_support_duration: float = 0.04
    step_width: float = 0.10  # lateral foot spacing; 0: as the robot stands
    swing_apex: float = 0.035
    com_height: float = 0.0  # LIPM height; 0: the standing CoM height
    max_step_length: float = 0.20
    min_step_width: float = 0.04
    max_step_width: float = 0.20
    max_turn_per_step: float = 0.35
    mpc_dt: float = 0.04
    mpc_horizon: float = 1.2
    zmp_margin: float = 0.005
    # Stiffer than the standing baseline: a swinging foot is light, so a
    # motor-side kd of 1.0 needs the simulator's time step at 0.5 ms (at
    # 1 ms the explicit PD on the reflected rotor inertia chatters above
    # kd ~ 0.5, see examples/walk.yaml).
    kp: float = 80.0
    kd: float = 1.0
    feedforward: bool = True  # planned contact forces as joint torques
    # the feed-forward from the inverse dynamics of the planned motion (legs'
    # inertia, angular momentum); false: statics of the planned contact forces
    # only (worse: over 4 s of walk.yaml steps up to 17 mm off, 7 cm drift)
    feedforward_dynamics: bool = True
    # plan the CoP with the legs' dynamics: passes over the plan that measure
    # how far the whole robot's CoP lies from the LIPM's (0: the plain LIPM).
    # Unset: 1 in open loop, 0 in closed loop (the MHPC's plan as it was).
    whole_body_cop_passes: Optional[int] = None
    # closed_loop: the MHPC that tracks the plan (its reference is the plan's).
    # Tuned for walking, unlike standing: a horizon step of one gait quantum
    # (mpc_dt, 0.04 s; the standing 0.1 s holds the whole-body step's forces
    # over most of a 0.04 s double support and past liftoff, and the lateral
    # CoM falls behind the plan step after step), a stiff CoM task (kp 900,
    # kd 60, weight 10: in double support it must remove the lateral CoM
    # error the line feet cannot correct in single support; with kp 400,
    # kd 40 that error still grew slowly, by about 30 % a step pair, and the
    # robot fell after 8 s), and a swing-foot task weighing 100 (it follows
    # the cycloid's position, velocity and acceleration). Keep horizon_dt at
    # mpc_dt if that changes.
    mhpc: Mhpc = field(default_factory=lambda: Mhpc(
        horizon_steps=6, horizon_dt=0.04, weights=MhpcWeights(swing_foot=100.0, com=10.0),
        gains=MhpcGains(com_kp=900.0, com_kd=60.0)))
    # closed_loop: a swinging leg follows the walking IK's joint targets with
    # the joint PD (kp, kd above) instead of the MHPC's torques. Off: it was
    # a workaround for the MHPC's earlier position-only swing task (over the
    # 2 m walk it doubled the CoM tracking error and tilted the body by 10
    # deg); the swing task now follows the swing trajectory itself.
    swing_leg_pd: bool = False
    # closed_loop: how far below the ground the swing-foot target ends [m]
    # (it sinks by depth * s^2 over the swing's phase s): the foot lands
    # moving down and makes contact by the planned touchdown.
    touchdown_depth: float = 0.002
    # closed_loop: track the plan relative to the stance foot where the state
    # puts it, the footholds chained by leg odometry (true), or in the state's
    # world as it is (false); see bruce_drake/systems/walking/closed_loop.py
    # StanceFootAnchor. The estimator's world position and yaw drift (tens
    # of mm, degrees over a 2 m walk), the feet relative to its CoM do not.
    # Unset: true when the MHPC reads the estimator, false on ground truth
    # (whose world is the plan's).
    anchor_to_stance_foot: Optional[bool] = None

    def validate(self) -> list[tuple[str, str]]:
        """(key, message) for every bad value; empty when all is well."""
        bad = []
        if self.mode not in ("open_loop", "closed_loop"):
            bad.append(("mode", f"expected 'open_loop' or 'closed_loop', got '{self.mode}'"))
        if len(self.velocity) != 3:
            bad.append(("velocity", f"expected [vx, vy, yaw_rate], got {self.velocity}"))
        for key in ("swing_duration", "double_support_duration", "mpc_dt", "mpc_horizon", "swing_apex",
                    "max_step_length", "max_step_width", "kp"):
            if not getattr(self, key) > 0:
                bad.append((key, f"must be > 0, got {getattr(self, key)}"))
        if not 0 < self.min_step_width < self.max_step_width:
            bad.append(("min_step_width", "must be > 0 and below max_step_width"))
        if self.whole_body_cop_passes is not None and self.whole_body_cop_passes < 0:
            bad.append(("whole_body_cop_passes", f"must be >= 0, got {self.whole_body_cop_passes}"))
        for key in ("walk_duration", "start_time", "touchdown_depth"):
            if getattr(self, key) < 0:
                bad.append((key, f"must be >= 0, got {getattr(self, key)}"))
        bad += [(f"mhpc.{key}", message) for key, message in self.mhpc.validate()]
        return bad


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
