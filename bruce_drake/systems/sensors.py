"""Simulated electronics of BRUCE: IMU noise and bias, foot switches, encoders.

The ideal accelerometer and gyro readings come from Drake's
``Accelerometer`` and ``Gyroscope`` systems; the systems here add what the
sense board and the encoders do to them: sampling, white noise, constant
bias, quantization, and the foot-switch threshold with debounce.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import BasicVector, LeafSystem

from bruce_drake import ports
from bruce_drake.config_schema import ConfigError, positive
from bruce_drake.models.joints import NUM_CONTACTS, NUM_JOINTS


@dataclass
class ImuConfig:
    """IMU sampling and error model (white noise std per sample; constant bias).

    ``rate_hz`` is the sense board's sample rate (IMU and foot switches)."""

    rate_hz: float = 1000.0
    accel_noise_std: float = 0.0  # m/s^2
    gyro_noise_std: float = 0.0  # rad/s
    accel_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m/s^2
    gyro_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad/s
    seed: int = 0

    def validate(self, prefix: str) -> None:
        positive(self, prefix, ("rate_hz",))
        for key in ("accel_noise_std", "gyro_noise_std"):
            if getattr(self, key) < 0:
                raise ConfigError(f"{prefix}.{key}: must be >= 0, got {getattr(self, key)}")
        for key in ("accel_bias", "gyro_bias"):
            if len(getattr(self, key)) != 3:
                raise ConfigError(f"{prefix}.{key}: expected 3 values, got {len(getattr(self, key))}")
        _seed(self, prefix)


@dataclass
class ContactSwitchConfig:
    """Foot switch: closed above a normal force, after ``debounce_samples``
    consecutive samples agree. Sampled with the IMU, at ``imu.rate_hz``."""

    threshold_n: float = 2.0
    debounce_samples: int = 2

    def validate(self, prefix: str) -> None:
        if self.threshold_n < 0:
            raise ConfigError(f"{prefix}.threshold_n: must be >= 0, got {self.threshold_n}")
        if self.debounce_samples < 1:
            raise ConfigError(f"{prefix}.debounce_samples: must be >= 1, got {self.debounce_samples}")


@dataclass
class EncoderConfig:
    """Joint encoder quantization (0 = ideal) and velocity noise."""

    resolution_rad: float = 0.0
    velocity_noise_std: float = 0.0  # rad/s
    seed: int = 1

    def validate(self, prefix: str) -> None:
        for key in ("resolution_rad", "velocity_noise_std"):
            if getattr(self, key) < 0:
                raise ConfigError(f"{prefix}.{key}: must be >= 0, got {getattr(self, key)}")
        _seed(self, prefix)


def _seed(section, prefix: str) -> None:
    # numpy's seed sequences take non-negative integers only.
    if section.seed < 0:
        raise ConfigError(f"{prefix}.seed: must be >= 0, got {section.seed}")


class ContactForceReader(LeafSystem):
    """Ground-truth force on each contact point, from the plant's contact results.

    @system{ ContactForceReader,
        @input_port{contact_results},
        @output_port{true_contact_forces} }

    Output (12): for each contact point in contact order, the force the
    ground applies to the foot, in world (N).
    """

    def __init__(self, contact_geometry_ids: list):
        super().__init__()
        self._geometry_index = {gid: i for i, gid in enumerate(contact_geometry_ids)}
        self._results = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareVectorOutputPort(ports.TRUE_CONTACT_FORCES, 3 * NUM_CONTACTS, self._calc)

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(contact_point_forces(self._results.Eval(context), self._geometry_index).ravel())


def contact_point_forces(results: ContactResults, geometry_index: dict) -> np.ndarray:
    """Force (4 x 3, world) from the ground on each contact point, from the
    plant's point-pair contact results; ``geometry_index`` maps a collision
    geometry id to its contact index."""
    f = np.zeros((NUM_CONTACTS, 3))
    for k in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(k)
        pair = info.point_pair()
        # contact_force() is the force on body B, expressed in world.
        i = geometry_index.get(pair.id_B)
        if i is not None:
            f[i] += info.contact_force()
        else:
            i = geometry_index.get(pair.id_A)
            if i is not None:
                f[i] -= info.contact_force()
    return f


def contact_point_normal_forces(results: ContactResults, geometry_index: dict) -> np.ndarray:
    """Normal force [N] (4) on each contact point: the contact force's
    component along the contact normal, whatever the surface's tilt."""
    # Runs every sense-board sample: one lookup per pair when the foot is A
    # (as Drake orders a sphere against the ground half space), and the dot
    # product on Python floats (cheaper than numpy for 3 values).
    f = [0.0] * NUM_CONTACTS
    for k in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(k)
        pair = info.point_pair()
        i = geometry_index.get(pair.id_A)
        if i is None:
            i = geometry_index.get(pair.id_B)
            if i is None:
                continue
        fx, fy, fz = info.contact_force().tolist()
        nx, ny, nz = pair.nhat_BA_W.tolist()
        # nhat_BA_W points from B into A and the force is the one on B, so the
        # force pressing on either body along the normal is -(f . nhat).
        f[i] -= fx * nx + fy * ny + fz * nz
    return np.array(f)


class WhiteNoise:
    """Gaussian white noise whose k-th sample is a function of (seed, k): a
    run, a second context of the same diagram and a re-initialized one all
    see the same noise, however often or in whatever order it is read.
    Samples are drawn in blocks of ``block`` from a generator seeded with
    (seed, k // block); the last block is kept (a memo, not state)."""

    def __init__(self, seed: int, std, block: int = 1000):
        self._seed, self._std, self._block = int(seed), np.asarray(std, float), int(block)
        self._memo_index, self._memo = -1, None

    def sample(self, k: int) -> np.ndarray:
        b, i = divmod(int(k), self._block)
        if b != self._memo_index:
            rng = np.random.default_rng([self._seed, max(b, 0)])
            self._memo, self._memo_index = self._std * rng.standard_normal((self._block, len(self._std))), b
        return self._memo[i]


class SenseBoard(LeafSystem):
    """The sense board: IMU and the four foot switches, sampled together.

    @system{ SenseBoard,
        @input_port{specific_force} @input_port{angular_rate}
        @input_port{contact_results},
        @output_port{imu} @output_port{contacts} }

    Every 1 / ``imu.rate_hz`` seconds it reads the ideal accelerometer and
    gyro (adding white noise and a constant bias; the noise of sample k is
    a function of ``imu.seed`` and k, see :class:`WhiteNoise`, so every run
    and every context repeats it) and the normal force on
    each contact point, and holds both until the next sample (a zero-order
    hold in discrete state). A switch closes above ``threshold_n`` and changes
    state only after ``debounce_samples`` consecutive samples disagree with it.

    ``imu``: [specific force (3) m/s^2, angular rate (3) rad/s] in the IMU
    frame. ``contacts``: 1.0 closed / 0.0 open, in contact order (right toe,
    right heel, left toe, left heel). ``contact_geometry_ids`` lists the
    collision geometry of each contact point, in that order.
    """

    def __init__(self, imu: ImuConfig, switches: ContactSwitchConfig, contact_geometry_ids: list):
        super().__init__()
        imu.validate("imu")
        switches.validate("contact_switch")
        self._switches = switches
        self._geometry_index = {gid: i for i, gid in enumerate(contact_geometry_ids)}
        self._bias = np.concatenate([imu.accel_bias, imu.gyro_bias]).astype(float)
        self._std = np.repeat([imu.accel_noise_std, imu.gyro_noise_std], 3).astype(float)
        self._noisy = bool(self._std.any())
        self._noise = WhiteNoise(imu.seed, self._std)
        self._rate = imu.rate_hz
        self._accel = self.DeclareVectorInputPort("specific_force", 3)
        self._gyro = self.DeclareVectorInputPort("angular_rate", 3)
        self._results = self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        # State: [imu (6), switch state (4), samples disagreeing with it (4)].
        self.DeclareDiscreteState(6 + 2 * NUM_CONTACTS)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / imu.rate_hz, 0.0, self._sample)
        held = {self.xd_ticket()}
        self.DeclareVectorOutputPort(ports.IMU, 6, self._output_imu, prerequisites_of_calc=held)
        self.DeclareVectorOutputPort(ports.CONTACTS, NUM_CONTACTS, self._output_contacts,
                                     prerequisites_of_calc=held)

    def normal_forces(self, context) -> np.ndarray:
        """Normal force [N] on each contact point, along the contact normal
        (so a tilted surface, such as a seesaw board, reads right too)."""
        return contact_point_normal_forces(self._results.Eval(context), self._geometry_index)

    def _sample(self, context, discrete_state):
        # Runs every sample (1 kHz): plain Python on four switches is faster
        # than numpy on arrays this small.
        x = context.get_discrete_state_vector().get_value()
        out = x.copy()
        out[:3] = self._accel.Eval(context)
        out[3:6] = self._gyro.Eval(context)
        out[:6] += self._bias
        if self._noisy:
            out[:6] += self._noise.sample(round(context.get_time() * self._rate))
        normal = self.normal_forces(context)
        threshold, debounce = self._switches.threshold_n, self._switches.debounce_samples
        for i in range(NUM_CONTACTS):
            raw = 1.0 if normal[i] > threshold else 0.0
            count = x[10 + i] + 1.0 if raw != x[6 + i] else 0.0
            if count >= debounce:
                out[6 + i], count = raw, 0.0
            out[10 + i] = count
        discrete_state.set_value(out)

    def _output_imu(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state_vector().get_value()[:6])

    def _output_contacts(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state_vector().get_value()[6 : 6 + NUM_CONTACTS])


class JointEncoders(LeafSystem):
    """Joint positions and velocities as the encoders report them.

    @system{ JointEncoders,
        @input_port{true_joint_state},
        @output_port{joint_state} }

    Positions are rounded to ``resolution_rad`` (0 = ideal); velocities get
    white noise of ``velocity_noise_std``, drawn anew every ``period`` s (the
    plant step: the encoders are read every step) as a function of the seed
    and the step (:class:`WhiteNoise`). Direct feedthrough.
    """

    def __init__(self, config: EncoderConfig, period: float = 0.001):
        super().__init__()
        config.validate("encoder")
        if not period > 0:
            raise ValueError(f"JointEncoders: period must be > 0, got {period}")
        self._config = config
        self._period = period
        self._noise = WhiteNoise(config.seed, np.full(NUM_JOINTS, config.velocity_noise_std))
        self._in = self.DeclareVectorInputPort("true_joint_state", 2 * NUM_JOINTS)
        self.DeclareVectorOutputPort(ports.JOINT_STATE, 2 * NUM_JOINTS, self._calc)

    def _calc(self, context, output: BasicVector):
        x = self._in.Eval(context).copy()
        r = self._config.resolution_rad
        if r > 0:
            x[:NUM_JOINTS] = np.round(x[:NUM_JOINTS] / r) * r
        if self._config.velocity_noise_std > 0:
            x[NUM_JOINTS:] += self._noise.sample(round(context.get_time() / self._period))
        output.SetFromVector(x)
