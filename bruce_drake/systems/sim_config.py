"""The configuration of the simulated robot block, :class:`Sim`.

Apart from :mod:`bruce_drake.systems.sim_bruce` so that the hardware
configuration (whose emulator runs a simulated robot) can name it without
loading the simulator.
"""

from dataclasses import dataclass, field
from typing import Union

from bruce_drake.config_schema import ConfigError, positive
from bruce_drake.models.config import ModelConfig
from bruce_drake.systems.scene import FlatGround, SeesawBoard
from bruce_drake.systems.sensors import ContactSwitchConfig, EncoderConfig, ImuConfig, SensorFault

DISCRETE_CONTACT_APPROXIMATIONS = ("lagged", "sap", "similar")
# Coulomb friction of real contact pairs lies well inside this (rubber on
# concrete is about 1); beyond it the discrete contact solvers misbehave.
FRICTION_RANGE = (0.0, 2.0)
MAX_TIME_STEP = 0.01  # s: coarser steps cannot resolve the 500 Hz control


@dataclass
class Sim:
    """The simulated robot block (MultibodyPlant + actuator and sensor models).

    The motors saturate at the model's ``motor_torque_peak`` (its parameter
    file): a weaker or stronger motor is a parameter file of its own.
    """

    time_step: float = 0.001
    discrete_contact_approximation: str = "lagged"  # 'lagged', 'sap' or 'similar'
    penetration_allowance: float = 0.001
    stiction_tolerance: float = 1e-3
    friction: float = 0.8
    model: ModelConfig = field(default_factory=ModelConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    contact_switch: ContactSwitchConfig = field(default_factory=ContactSwitchConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    # What the robot stands on: !FlatGround {} or !SeesawBoard {...}.
    scene: Union[FlatGround, SeesawBoard] = field(default_factory=FlatGround)
    # Sensor faults injected into the readings the robot block reports (not
    # into the ground truth): [{kind: switch_open, start_time: 1.0}, ...].
    faults: list[SensorFault] = field(default_factory=list)

    def validate(self, prefix: str) -> None:
        positive(self, prefix, ("time_step", "penetration_allowance", "stiction_tolerance"))
        if not 0 < self.time_step <= MAX_TIME_STEP:
            raise ConfigError(f"{prefix}.time_step: must be in (0, {MAX_TIME_STEP}] s, got {self.time_step}")
        lo, hi = FRICTION_RANGE
        if not lo < self.friction <= hi:
            raise ConfigError(f"{prefix}.friction: must be in ({lo}, {hi}] (a Coulomb coefficient), "
                              f"got {self.friction}")
        if self.discrete_contact_approximation not in DISCRETE_CONTACT_APPROXIMATIONS:
            raise ConfigError(f"{prefix}.discrete_contact_approximation: expected 'lagged', 'sap' or "
                              f"'similar', got '{self.discrete_contact_approximation}'")
        self.model.validate(f"{prefix}.model")
        self.imu.validate(f"{prefix}.imu")
        self.contact_switch.validate(f"{prefix}.contact_switch")
        self.encoder.validate(f"{prefix}.encoder")
        self.scene.validate(f"{prefix}.scene")
        for i, fault in enumerate(self.faults):
            fault.validate(f"{prefix}.faults[{i}]")
