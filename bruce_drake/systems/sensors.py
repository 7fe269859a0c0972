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
from bruce_drake.config_schema import Rules
from bruce_drake.models.joints import CONTACT_NAMES, JOINT_NAMES, NUM_CONTACTS, NUM_JOINTS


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
        r = Rules(self, prefix)
        r.range("rate_hz", 0, MAX_SENSE_RATE_HZ, lo_open=True, unit="Hz")
        r.range("accel_noise_std", 0, IMU_FULL_SCALE[0], unit="m/s^2", what="up to the full scale")
        r.range("gyro_noise_std", 0, IMU_FULL_SCALE[1], unit="rad/s", what="up to the full scale")
        for key, full_scale, unit in (("accel_bias", IMU_FULL_SCALE[0], "m/s^2"),
                                      ("gyro_bias", IMU_FULL_SCALE[1], "rad/s")):
            r.length(key, 3, "x, y, z")
            r.range(key, -full_scale, full_scale, unit=unit, what="within the full scale")
        r.nonnegative("seed", what="numpy's seeds")
        r.done()


# The sense board's IMU samples at most this fast (the ISM330DHCX's highest
# output rate is 6.7 kHz).
MAX_SENSE_RATE_HZ = 6667.0


@dataclass
class ContactSwitchConfig:
    """Foot switch: closed above a normal force, after ``debounce_samples``
    consecutive samples agree. Sampled with the IMU, at ``imu.rate_hz``."""

    threshold_n: float = 2.0
    debounce_samples: int = 2

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        # Above the robot's weight (about 50 N for either variant) no switch ever closes.
        r.range("threshold_n", 0, 100, unit="N")
        r.range("debounce_samples", 1, 1000)
        r.done()


@dataclass
class EncoderConfig:
    """Joint encoder quantization (0 = ideal) and velocity noise."""

    resolution_rad: float = 0.0
    velocity_noise_std: float = 0.0  # rad/s
    seed: int = 1

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.range("resolution_rad", 0, 0.1, unit="rad", what="0: ideal")
        r.range("velocity_noise_std", 0, 10, unit="rad/s")
        r.nonnegative("seed", what="numpy's seeds")
        r.done()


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


def contact_point_normal_forces(results: ContactResults, geometry_index: dict) -> list:
    """Normal force [N] (4) on each contact point: the contact force's
    component along the contact normal, whatever the surface's tilt.
    ``geometry_index`` maps a collision geometry id's integer value
    (``GeometryId.get_value()``) to its contact index."""
    # Runs every sense-board sample, so it makes as few binding calls as it
    # can: hashing a GeometryId costs more than fetching its integer, and
    # the foot is A in a pair as Drake orders a sphere against the ground.
    f = [0.0] * NUM_CONTACTS
    for k in range(results.num_point_pair_contacts()):
        info = results.point_pair_contact_info(k)
        pair = info.point_pair()
        i = geometry_index.get(pair.id_A.get_value())
        if i is None:
            i = geometry_index.get(pair.id_B.get_value())
            if i is None:
                continue
        fx, fy, fz = info.contact_force().tolist()
        nx, ny, nz = pair.nhat_BA_W.tolist()
        # nhat_BA_W points from B into A and the force is the one on B, so the
        # force pressing on either body along the normal is -(f . nhat).
        f[i] -= fx * nx + fy * ny + fz * nz
    return f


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
        self._threshold, self._debounce = float(switches.threshold_n), float(switches.debounce_samples)
        self._geometry_index = {gid.get_value(): i for i, gid in enumerate(contact_geometry_ids)}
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

    def normal_forces(self, context):
        """Normal force [N] on each contact point (4), along the contact normal
        (so a tilted surface, such as a seesaw board, reads right too)."""
        return contact_point_normal_forces(self._results.Eval(context), self._geometry_index)

    def _sample(self, context, discrete_state):
        # Runs every sample (1 kHz, every plant step): the update starts as a
        # copy of the current state, so only what changed is written, and the
        # four switches are plain Python (cheaper than numpy on arrays this small).
        next_state = discrete_state.get_mutable_vector().get_mutable_value()
        imu = np.concatenate((self._accel.Eval(context), self._gyro.Eval(context)))
        imu += self._bias
        if self._noisy:
            imu += self._noise.sample(round(context.get_time() * self._rate))
        next_state[:6] = imu
        normal = self.normal_forces(context)
        switches = next_state[6:].tolist()  # state (4), then disagreeing samples (4)
        changed = False
        for i in range(NUM_CONTACTS):
            raw = 1.0 if normal[i] > self._threshold else 0.0
            if raw != switches[i]:
                count = switches[4 + i] + 1.0
                if count >= self._debounce:
                    switches[i], count = raw, 0.0
                switches[4 + i], changed = count, True
            elif switches[4 + i] != 0.0:
                switches[4 + i], changed = 0.0, True
        if changed:
            next_state[6:] = switches

    def _output_imu(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state_vector().get_value()[:6])

    def _output_contacts(self, context, output: BasicVector):
        output.SetFromVector(context.get_discrete_state_vector().get_value()[6 : 6 + NUM_CONTACTS])


class EncoderModel:
    """What the joint encoders report for a true joint state (q, v of the 10
    joints) at time t: positions rounded to ``resolution_rad`` (0 = ideal),
    velocities with white noise of ``velocity_noise_std`` drawn anew every
    ``period`` s (the plant step: the encoders are read every step) as a
    function of the seed and the step (:class:`WhiteNoise`). A pure function
    of (x, t); shared by :class:`JointEncoders` and the actuators, which
    report their encoders' readings (``BruceActuators(encoder=...)``)."""

    def __init__(self, config: EncoderConfig, period: float = 0.001):
        config.validate("encoder")
        if not period > 0:
            raise ValueError(f"JointEncoders: period must be > 0, got {period}")
        self._resolution = config.resolution_rad
        self._noisy = config.velocity_noise_std > 0
        self._period = period
        self._noise = WhiteNoise(config.seed, np.full(NUM_JOINTS, config.velocity_noise_std))

    @staticmethod
    def needed(config: EncoderConfig) -> bool:
        """Whether ``config`` changes anything (else the true state is the reading)."""
        return config.resolution_rad > 0 or config.velocity_noise_std > 0

    def read(self, x: np.ndarray, t: float) -> np.ndarray:
        """The reading of true joint state ``x`` (20) at time ``t`` (a new array)."""
        x = x.copy()
        r = self._resolution
        if r > 0:
            x[:NUM_JOINTS] = np.round(x[:NUM_JOINTS] / r) * r
        if self._noisy:
            x[NUM_JOINTS:] += self._noise.sample(round(t / self._period))
        return x


class JointEncoders(LeafSystem):
    """Joint positions and velocities as the encoders report them
    (:class:`EncoderModel`). Direct feedthrough.

    @system{ JointEncoders,
        @input_port{true_joint_state},
        @output_port{joint_state} }
    """

    def __init__(self, config: EncoderConfig, period: float = 0.001):
        super().__init__()
        self._model = EncoderModel(config, period)
        self._in = self.DeclareVectorInputPort("true_joint_state", 2 * NUM_JOINTS)
        self.DeclareVectorOutputPort(ports.JOINT_STATE, 2 * NUM_JOINTS, self._calc)

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self._model.read(self._in.Eval(context), context.get_time()))


# ---------------------------------------------------------------- fault injection
SWITCH_FAULTS = ("switch_open", "switch_closed", "switch_chatter")
IMU_FAULTS = ("imu_frozen", "imu_saturated")
ENCODER_FAULTS = ("encoder_frozen", "encoder_jump")
FAULT_KINDS = SWITCH_FAULTS + IMU_FAULTS + ENCODER_FAULTS
# Full scale of the ISM330DHCX as the sense board configures it (+-4 g,
# +-500 deg/s): where a saturated IMU's readings sit.
IMU_FULL_SCALE = (4 * 9.80665, 8.7266)


@dataclass
class SensorFault:
    """A sensor fault injected from ``start_time`` [s] on (``robot.faults``).

    ``kind``: 'switch_open' (the switches of ``contacts`` read open: dead),
    'switch_closed' (stuck closed), 'switch_chatter' (they toggle every
    ``period`` s), 'imu_frozen' (the last sample before the fault repeated),
    'imu_saturated' (every axis at full scale), 'encoder_frozen' (``joint``'s
    position and velocity held), 'encoder_jump' (``joint``'s position offset
    by ``jump_rad``)."""

    kind: str = "switch_open"
    start_time: float = 0.0
    contacts: list[str] = field(default_factory=lambda: list(CONTACT_NAMES))
    joint: str = ""
    period: float = 0.02
    jump_rad: float = 0.1

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.one_of("kind", FAULT_KINDS)
        r.nonnegative("start_time", unit="s")
        r.positive("period", unit="s")
        r.range("jump_rad", -np.pi, np.pi, unit="rad")
        if self.kind in SWITCH_FAULTS:
            unknown = [c for c in self.contacts if c not in CONTACT_NAMES]
            r.require(not unknown and bool(self.contacts), "contacts",
                      f"expected some of {', '.join(CONTACT_NAMES)}, got {self.contacts}")
        if self.kind in ENCODER_FAULTS:
            r.one_of("joint", JOINT_NAMES)
        r.done()


class SensorFaults(LeafSystem):
    """Applies :class:`SensorFault` s to the simulated sensors' readings.

    @system{ SensorFaults,
        @input_port{imu_in} @input_port{contacts_in} @input_port{joint_state_in},
        @output_port{imu} @output_port{contacts} @output_port{joint_state} }

    A frozen sensor repeats what it read last before its fault: that reading
    is kept in discrete state, sampled every ``period`` s (the sense rate)
    until the fault starts.
    """

    def __init__(self, faults: list[SensorFault], period: float):
        super().__init__()
        for i, fault in enumerate(faults):
            fault.validate(f"faults[{i}]")
        self._faults = list(faults)
        self._imu = self.DeclareVectorInputPort("imu_in", 6)
        self._contacts = self.DeclareVectorInputPort("contacts_in", NUM_CONTACTS)
        self._joints = self.DeclareVectorInputPort("joint_state_in", 2 * NUM_JOINTS)
        self._held = self.DeclareDiscreteState(6 + 2 * NUM_JOINTS)  # the last healthy imu, joint state
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._hold)
        self.DeclareVectorOutputPort(ports.IMU, 6, self._output_imu)
        self.DeclareVectorOutputPort(ports.CONTACTS, NUM_CONTACTS, self._output_contacts)
        self.DeclareVectorOutputPort(ports.JOINT_STATE, 2 * NUM_JOINTS, self._output_joints)

    def _active(self, context, kinds):
        t = context.get_time()
        return [f for f in self._faults if f.kind in kinds and t >= f.start_time]

    def _hold(self, context, discrete_state):
        held = discrete_state.get_mutable_vector(self._held).get_mutable_value()
        t = context.get_time()
        # Held until a freeze starts; the sample at the start time itself is the fault's.
        if not any(f.kind == "imu_frozen" and t >= f.start_time for f in self._faults):
            held[:6] = self._imu.Eval(context)
        if not any(f.kind == "encoder_frozen" and t >= f.start_time for f in self._faults):
            held[6:] = self._joints.Eval(context)

    def _output_imu(self, context, output: BasicVector):
        y = self._imu.Eval(context).copy()
        for fault in self._active(context, IMU_FAULTS):
            if fault.kind == "imu_frozen":
                y = context.get_discrete_state(self._held).get_value()[:6].copy()
            else:
                y = np.repeat(IMU_FULL_SCALE, 3)
        output.SetFromVector(y)

    def _output_contacts(self, context, output: BasicVector):
        y = self._contacts.Eval(context).copy()
        for fault in self._active(context, SWITCH_FAULTS):
            if fault.kind == "switch_chatter":
                value = float(int((context.get_time() - fault.start_time) / fault.period) % 2 == 0)
            else:
                value = 1.0 if fault.kind == "switch_closed" else 0.0
            for name in fault.contacts:
                y[CONTACT_NAMES.index(name)] = value
        output.SetFromVector(y)

    def _output_joints(self, context, output: BasicVector):
        y = self._joints.Eval(context).copy()
        held = context.get_discrete_state(self._held).get_value()[6:]
        for fault in self._active(context, ENCODER_FAULTS):
            j = JOINT_NAMES.index(fault.joint)
            if fault.kind == "encoder_frozen":
                y[j], y[NUM_JOINTS + j] = held[j], held[NUM_JOINTS + j]
            else:
                y[j] += fault.jump_rad
        output.SetFromVector(y)
