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
from bruce_drake.systems.sensors import ContactSwitchConfig, EncoderConfig, ImuConfig

DISCRETE_CONTACT_APPROXIMATIONS = ("lagged", "sap", "similar")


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

    def validate(self, prefix: str) -> None:
        positive(self, prefix, ("time_step", "friction", "penetration_allowance", "stiction_tolerance"))
        if self.discrete_contact_approximation not in DISCRETE_CONTACT_APPROXIMATIONS:
            raise ConfigError(f"{prefix}.discrete_contact_approximation: expected 'lagged', 'sap' or "
                              f"'similar', got '{self.discrete_contact_approximation}'")
        self.model.validate(f"{prefix}.model")
        self.imu.validate(f"{prefix}.imu")
        self.contact_switch.validate(f"{prefix}.contact_switch")
        self.encoder.validate(f"{prefix}.encoder")
        self.scene.validate(f"{prefix}.scene")
