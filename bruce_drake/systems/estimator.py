"""ContactSwitchEstimator: floating-base state from IMU, leg kinematics and foot switches.

The filter follows the structure of Bloesch et al., "State Estimation for
Legged Robots -- Consistent Fusion of Leg Kinematics and IMU" (RSS 2012): an
extended Kalman filter whose state holds the IMU's pose and velocity, the
world positions of the four foot contact points (footholds), and the
accelerometer and gyro biases. It predicts with the IMU (specific force
rotated to world, gravity added back; gyro integrated on SO(3)) and corrects
with the leg kinematics: each foot point in contact must sit, seen from the
IMU, where the joint encoders put it. A foothold is re-anchored (its state
reset to where the kinematics put it, its covariance re-derived) at each
touchdown. Contact comes from the foot switches, debounced here.

Error state (27), the layout of the covariance: [dp (3) IMU position in
world, dv (3) IMU velocity in world, dtheta (3) orientation error in world
(R_true = Exp(dtheta) R), dd (12) footholds r_toe, r_heel, l_toe, l_heel in
world, dba (3) accelerometer bias, dbg (3) gyro bias (both IMU frame)].

What is observable (Bloesch et al. §IV, and what it means here):

* Roll and pitch are observable through gravity as soon as the robot moves;
  standing still, a horizontal accelerometer bias and a tilt explain the same
  reading. The flat-ground measurement (``ground_std_m > 0``: a foot point in
  contact is at ``ground_height_m``) breaks that tie: it pins the tilt to the
  foothold plane and lets the filter estimate the horizontal bias. Turn it off
  on uneven or moving ground (the seesaw); standing still the tilt then
  carries the bias, about ``bias / 9.81`` rad.
* Yaw is not observable without a magnetometer. While footholds stay
  anchored, yaw is held relative to them (the toe-heel and left-right
  baselines fix it), so standing the yaw does not drift and the gyro's yaw
  bias is estimated. Each re-anchoring carries the current yaw error into the
  new foothold, so over many steps yaw random-walks with the gyro noise and
  the residual bias -- unbounded in principle, a fraction of a degree per
  minute of walking with the noise figures of the ISM330DHCX.
* Absolute position is not observable: it drifts with the footholds'
  random-walk (``foothold_walk``) and at each step by the kinematic error.

Robustness (each flagged in ``health``; the output stays finite):

* IMU sample with NaN/Inf, or beyond the sensor's range (``accel_range``,
  ``gyro_range``): that sample is not used.
* Frozen IMU: ``frozen_ticks`` identical consecutive samples. A real sensor
  never repeats a sample exactly (noise), the sense board resets it.
* While the IMU is not used, the filter predicts "no acceleration, no
  rotation" with inflated process noise, and the leg kinematics carry the
  state (the orientation too: four footholds fix it).
* Joint state with NaN/Inf or beyond the joint limits: the last valid joint
  state is held and no kinematic correction is made.
* A switch reading closed while its point is high or moving
  (``stuck_closed_*``), or open while its point rests on the ground
  (``stuck_open_*``), for long enough, is flagged; the filter then takes that
  point's contact from the kinematics until the switch changes state.
* Kinematic corrections whose innovation fails a chi-squared gate are
  rejected (flagged); a foothold rejected ``reanchor_ticks`` in a row is
  re-anchored (the foot slipped).
* A covariance or state that became non-finite resets the filter (flagged).

@system{ ContactSwitchEstimator,
    @input_port{joint_state} @input_port{imu} @input_port{contacts},
    @output_port{estimated_state} @output_port{contact_state} @output_port{health} }

Outputs (held in discrete state, updated at ``rate_hz``):

* ``estimated_state`` (33): the plant's [q (17), v (16)]: base quaternion
  (wxyz, R_WB), base origin position in world, joints; base angular velocity
  in world, base origin velocity in world, joint velocities (joint entries
  at the plant's joint indices; see BruceModel).
* ``contact_state`` (4): the contacts the filter used this tick (1.0 / 0.0),
  contact order: debounced switches, with flagged switches replaced by the
  kinematic contact guess.
* ``health`` (27 + len(HEALTH_FLAGS)): the error-state covariance diagonal in
  the layout above (m^2, (m/s)^2, rad^2, m^2, (m/s^2)^2, (rad/s)^2), then the
  flags of :data:`HEALTH_FLAGS`, 1.0 raised.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

from bruce_drake import ports
from bruce_drake.models.description import BruceModel, make_bruce_plant
from bruce_drake.models.joints import CONTACT_NAMES, NUM_CONTACTS, NUM_JOINTS

GRAVITY = 9.81
NX = 27  # error-state dimension
EP, EV, ETH, ED, EBA, EBG = (slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 21), slice(21, 24), slice(24, 27))

HEALTH_FLAGS = (
    "initializing",  # no valid IMU sample yet; the output is the default posture
    "imu_invalid",  # NaN/Inf in the IMU sample
    "imu_out_of_range",  # a reading beyond the sensor's range
    "imu_frozen",  # frozen_ticks identical samples
    "joint_state_invalid",  # NaN/Inf or beyond the joint limits
    "contacts_invalid",  # NaN/Inf in the switch readings
    "no_contact",  # no contact used for no_contact_ticks
    "filter_reset",  # covariance or state became non-finite; re-initialized
    *(f"stuck_closed_{n}" for n in CONTACT_NAMES),
    *(f"stuck_open_{n}" for n in CONTACT_NAMES),
    *(f"rejected_{n}" for n in CONTACT_NAMES),  # kinematic correction gated out this tick
)
FLAG = {name: i for i, name in enumerate(HEALTH_FLAGS)}
HEALTH_SIZE = NX + len(HEALTH_FLAGS)
_STUCK_CLOSED = FLAG[f"stuck_closed_{CONTACT_NAMES[0]}"]
_STUCK_OPEN = FLAG[f"stuck_open_{CONTACT_NAMES[0]}"]
_REJECTED = FLAG[f"rejected_{CONTACT_NAMES[0]}"]


@dataclass
class EstimatorConfig:
    """ContactSwitchEstimator settings. Noise figures are per IMU sample
    (standard deviations); random walks per sqrt(second)."""

    rate_hz: float = 500.0  # the control rate
    params: str = "paper"  # the estimator's own model (variant or parameter file)
    debounce_ticks: int = 2  # a switch flips after this many ticks disagreeing
    # Process noise.
    accel_noise_std: float = 0.1  # m/s^2
    gyro_noise_std: float = 0.01  # rad/s
    accel_bias_walk: float = 1e-3  # m/s^2 / sqrt(s)
    gyro_bias_walk: float = 1e-4  # rad/s / sqrt(s)
    foothold_walk: float = 1e-3  # m / sqrt(s), a foothold in contact (slip)
    # Measurement noise.
    kinematic_std_m: float = 0.002  # foot point seen from the IMU (model error, compliance)
    ground_height_m: float = 0.0
    ground_std_m: float = 0.002  # flat-ground measurement on footholds; 0 turns it off
    # Calibrated biases (the sense board stores them) and prior uncertainty.
    accel_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    gyro_bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    accel_bias_std: float = 0.1
    gyro_bias_std: float = 0.01
    # Initial pose: tilt from the first accelerometer sample, yaw and xy given,
    # height from the kinematics (the lowest foot point at ground height plus
    # initial_height_above_ground_m).
    initial_yaw: float = 0.0
    initial_base_xy: list[float] = field(default_factory=lambda: [0.0, 0.0])
    initial_height_above_ground_m: float = 0.0
    init_ticks: int = 25  # quiet accelerometer samples averaged for the initial tilt
    initial_tilt_std: float = 0.05  # rad
    initial_yaw_std: float = 1e-3  # rad; yaw is a convention at start
    initial_velocity_std: float = 0.05  # m/s
    # Fault detection.
    accel_range: float = 4 * 9.80665  # ISM330DHCX at +-4 g
    gyro_range: float = np.deg2rad(500.0)  # +-500 deg/s
    frozen_ticks: int = 20
    degraded_accel_std: float = 3.0  # m/s^2, prediction noise without the IMU
    degraded_gyro_std: float = 0.5  # rad/s
    joint_limit_margin: float = 0.2  # rad beyond the model's limits
    joint_speed_limit: float = 60.0  # rad/s
    innovation_gate: float = 40.0  # chi-squared, 3 dof
    reanchor_ticks: int = 10
    stuck_closed_height_m: float = 0.03  # above the lowest foot point
    stuck_closed_speed: float = 0.5  # m/s, filtered foot point speed
    stuck_closed_ticks: int = 25
    stuck_open_height_m: float = 0.004
    stuck_open_speed: float = 0.05
    stuck_open_ticks: int = 250
    no_contact_ticks: int = 250

    def validate(self, prefix: str = "estimator") -> None:
        positive = ("rate_hz", "accel_noise_std", "gyro_noise_std", "kinematic_std_m", "accel_bias_std",
                    "gyro_bias_std", "initial_tilt_std", "initial_yaw_std", "initial_velocity_std",
                    "accel_range", "gyro_range", "innovation_gate", "degraded_accel_std", "degraded_gyro_std")
        for key in positive:
            if not getattr(self, key) > 0:
                raise ValueError(f"{prefix}.{key}: must be > 0, got {getattr(self, key)}")
        for key in ("debounce_ticks", "init_ticks", "frozen_ticks", "reanchor_ticks", "stuck_closed_ticks",
                    "stuck_open_ticks", "no_contact_ticks"):
            if getattr(self, key) < 1:
                raise ValueError(f"{prefix}.{key}: must be >= 1, got {getattr(self, key)}")
        for key in ("accel_bias_walk", "gyro_bias_walk", "foothold_walk", "ground_std_m"):
            if getattr(self, key) < 0:
                raise ValueError(f"{prefix}.{key}: must be >= 0, got {getattr(self, key)}")
        for key, n in (("accel_bias", 3), ("gyro_bias", 3), ("initial_base_xy", 2)):
            if len(getattr(self, key)) != n:
                raise ValueError(f"{prefix}.{key}: expected {n} values, got {len(getattr(self, key))}")


# --- SO(3) helpers (small, allocation-light) ------------------------------

def skew(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(phi) -> np.ndarray:
    theta2 = phi @ phi
    K = skew(phi)
    if theta2 < 1e-12:
        return np.eye(3) + K + 0.5 * (K @ K)
    theta = np.sqrt(theta2)
    return np.eye(3) + (np.sin(theta) / theta) * K + ((1.0 - np.cos(theta)) / theta2) * (K @ K)


def quaternion_wxyz(R) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    if q[0] < 0:
        q = -q
    return q / np.linalg.norm(q)


def rotation_from_gravity(f_I, yaw: float) -> np.ndarray:
    """R_WI whose tilt puts the measured specific force f_I (standing: -g seen
    in I, i.e. pointing up) along world +z, with the given yaw."""
    z = f_I / np.linalg.norm(f_I)  # world z expressed in I
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z  # world x: the IMU's x, levelled
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 1.0, 0.0]) - z[1] * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R_IW = np.column_stack([x, y, z])  # columns: world axes in I (zero yaw)
    R_WI = R_IW.T
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ R_WI


class _Layout:
    """Offsets of the named blocks of a flat state vector."""

    def __init__(self, blocks):
        self.size = 0
        for name, n in blocks:
            setattr(self, name, slice(self.size, self.size + n))
            self.size += n


_FILTER = _Layout([
    ("p", 3), ("v", 3), ("R", 9), ("d", 3 * NUM_CONTACTS), ("ba", 3), ("bg", 3),
    ("P", NX * NX),
    ("closed", NUM_CONTACTS), ("debounce", NUM_CONTACTS),  # debounced switches, disagreeing ticks
    ("used", NUM_CONTACTS),  # contacts used last tick (touchdown detection)
    ("suspect_closed", NUM_CONTACTS), ("suspect_open", NUM_CONTACTS), ("rejects", NUM_CONTACTS),
    ("stuck_closed", NUM_CONTACTS), ("stuck_open", NUM_CONTACTS),
    ("c_prev", 3 * NUM_CONTACTS), ("c_speed", NUM_CONTACTS),  # foot points in world, filtered speed
    ("imu_prev", 6), ("frozen", 1), ("no_contact", 1),
    ("joints", 2 * NUM_JOINTS),  # last valid joint state
    ("initialized", 1), ("init_sum", 3), ("init_count", 1),
])


class ContactSwitchEstimator(LeafSystem):
    """Bloesch-style EKF on IMU, leg kinematics and debounced foot switches.

    See the module docstring for the filter, its observability and its
    fault handling, and for the port layouts.

    @system{ ContactSwitchEstimator,
        @input_port{joint_state} @input_port{imu} @input_port{contacts},
        @output_port{estimated_state} @output_port{contact_state} @output_port{health} }

    ``model``: the estimator's own BruceModel (built from ``config.params`` if
    not given); it is never the simulation's plant. Set ``record_tick_times``
    to True to collect the wall time of each update in ``tick_times`` (s).
    """

    def __init__(self, config: EstimatorConfig | None = None, model: BruceModel | None = None):
        super().__init__()
        self.config = config = config or EstimatorConfig()
        config.validate()
        self.model = model or make_bruce_plant(config.params)
        m = self.model
        self._dt = 1.0 / config.rate_hz
        self._plant = m.plant
        self._ctx = m.plant.CreateDefaultContext()
        self._q = m.q_nominal.copy()  # kinematics context: base at identity, joints varied
        self._q[m.base_q_start : m.base_q_start + 7] = [1, 0, 0, 0, 0, 0, 0]
        self._plant.SetPositions(self._ctx, self._q)
        X_BI = m.imu_frame.CalcPoseInBodyFrame(self._ctx)
        self._R_BI = X_BI.rotation().matrix()
        self._p_BI = X_BI.translation().copy()
        self._sides = ("r", "l")
        self._foot_points = {s: np.column_stack([c.p_FC for c in m.contacts if c.name[0] == s]) for s in self._sides}
        self._base_frame = m.base_frame
        self._joint_lo = m.lower - config.joint_limit_margin
        self._joint_hi = m.upper + config.joint_limit_margin
        self._g = np.array([0.0, 0.0, -GRAVITY])
        dt = self._dt
        self._Q_nominal = np.zeros(NX)
        self._Q_nominal[EV] = (config.accel_noise_std * dt) ** 2
        self._Q_nominal[ETH] = (config.gyro_noise_std * dt) ** 2
        self._Q_nominal[EBA] = config.accel_bias_walk**2 * dt
        self._Q_nominal[EBG] = config.gyro_bias_walk**2 * dt
        self._Q_degraded = self._Q_nominal.copy()
        self._Q_degraded[EV] = (config.degraded_accel_std * dt) ** 2
        self._Q_degraded[ETH] = (config.degraded_gyro_std * dt) ** 2
        self._q_foothold = config.foothold_walk**2 * dt
        self._r_kin = config.kinematic_std_m**2
        self._r_ground = config.ground_std_m**2
        self._eye = np.eye(NX)
        self.record_tick_times = False
        self.tick_times: list[float] = []

        self._joint_state = self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * NUM_JOINTS)
        self._imu = self.DeclareVectorInputPort(ports.IMU, 6)
        self._contacts = self.DeclareVectorInputPort(ports.CONTACTS, NUM_CONTACTS)

        x0 = np.zeros(_FILTER.size)
        x0[_FILTER.R] = np.eye(3).ravel()
        x0[_FILTER.joints] = np.concatenate([m.q_nominal_joints, np.zeros(NUM_JOINTS)])
        self._filter_index = self.DeclareDiscreteState(x0)
        self._default_estimate = np.concatenate([m.q_nominal, np.zeros(m.plant.num_velocities())])
        self._estimate_index = self.DeclareDiscreteState(self._default_estimate)
        self._contact_index = self.DeclareDiscreteState(NUM_CONTACTS)
        h0 = np.zeros(HEALTH_SIZE)
        h0[NX + FLAG["initializing"]] = 1.0
        self._health_index = self.DeclareDiscreteState(h0)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("estimated_state", self._estimate_index)
        self.DeclareStateOutputPort("contact_state", self._contact_index)
        self.DeclareStateOutputPort("health", self._health_index)

    # --- kinematics -------------------------------------------------------
    def foot_points_in_imu(self, q_joints) -> np.ndarray:
        """Contact points (4 x 3) in the IMU frame, from the joint angles."""
        self._q[self.model.joint_q_index] = q_joints
        self._plant.SetPositions(self._ctx, self._q)
        p_BC = np.vstack([
            self._plant.CalcPointsPositions(self._ctx, self.model.foot_frames[s], self._foot_points[s],
                                            self._base_frame).T
            for s in self._sides
        ])
        return (p_BC - self._p_BI) @ self._R_BI  # rows: R_IB (p_BC - p_BI)

    # --- the update -------------------------------------------------------
    def _update(self, context, discrete_state):
        if self.record_tick_times:
            import time

            t0 = time.perf_counter()
            self._tick(context, discrete_state)
            self.tick_times.append(time.perf_counter() - t0)
        else:
            self._tick(context, discrete_state)

    def _tick(self, context, discrete_state):
        cfg, L = self.config, _FILTER
        x = context.get_discrete_state(self._filter_index).get_value().copy()
        flags = np.zeros(len(HEALTH_FLAGS))
        js = self._joint_state.Eval(context)
        imu = self._imu.Eval(context)
        sw = self._contacts.Eval(context)

        # Joint state: hold the last valid one.
        q_j, v_j = js[:NUM_JOINTS], js[NUM_JOINTS:]
        joints_ok = bool(np.all(np.isfinite(js)) and np.all(q_j >= self._joint_lo) and np.all(q_j <= self._joint_hi)
                         and np.all(np.abs(v_j) <= cfg.joint_speed_limit))
        if joints_ok:
            x[L.joints] = js
        else:
            flags[FLAG["joint_state_invalid"]] = 1.0

        # IMU: validity, range, frozen.
        imu_ok = True
        if not np.all(np.isfinite(imu)):
            flags[FLAG["imu_invalid"]] = 1.0
            imu_ok = False
        else:
            if np.any(np.abs(imu[:3]) >= cfg.accel_range) or np.any(np.abs(imu[3:]) >= cfg.gyro_range):
                flags[FLAG["imu_out_of_range"]] = 1.0
                imu_ok = False
            x[L.frozen] = x[L.frozen] + 1 if np.array_equal(imu, x[L.imu_prev]) else 0.0
            x[L.imu_prev] = imu
            if x[L.frozen][0] >= cfg.frozen_ticks:
                flags[FLAG["imu_frozen"]] = 1.0
                imu_ok = False

        # Switches, debounced.
        if np.all(np.isfinite(sw)):
            raw = (sw > 0.5).astype(float)
            closed = x[L.closed]
            count = np.where(raw != closed, x[L.debounce] + 1.0, 0.0)
            flip = count >= cfg.debounce_ticks
            x[L.closed] = np.where(flip, raw, closed)
            x[L.debounce] = np.where(flip, 0.0, count)
        else:
            flags[FLAG["contacts_invalid"]] = 1.0

        s_I = self.foot_points_in_imu(x[L.joints][:NUM_JOINTS])

        if not x[L.initialized][0]:
            R0 = self._initial_orientation(x, imu, imu_ok, joints_ok, s_I)
            if R0 is None:
                flags[FLAG["initializing"]] = 1.0
                self._publish(discrete_state, x, flags, None, np.zeros(4), np.zeros(3), initialized=False)
                return
            self._initialize(x, R0, s_I)

        p, v = x[L.p].copy(), x[L.v].copy()
        R = x[L.R].reshape(3, 3).copy()
        d = x[L.d].reshape(NUM_CONTACTS, 3).copy()
        ba, bg = x[L.ba].copy(), x[L.bg].copy()
        P = x[L.P].reshape(NX, NX).copy()
        dt = self._dt

        # --- predict --------------------------------------------------------
        if imu_ok:
            f_I = imu[:3] - ba
            w_I = imu[3:] - bg
            a_W = R @ f_I + self._g
            Rf = R @ f_I
            Q = self._Q_nominal.copy()
        else:  # no IMU: assume no acceleration, no rotation; kinematics carry the state
            f_I = R.T @ -self._g
            w_I = np.zeros(3)
            a_W = np.zeros(3)
            Rf = -self._g
            Q = self._Q_degraded.copy()
        F = self._eye.copy()
        F[EP, EV] = dt * np.eye(3)
        F[EV, ETH] = -dt * skew(Rf)
        F[EV, EBA] = -dt * R
        F[EP, ETH] = -0.5 * dt * dt * skew(Rf)
        F[EP, EBA] = -0.5 * dt * dt * R
        F[ETH, EBG] = -dt * R
        p = p + v * dt + 0.5 * dt * dt * a_W
        v = v + a_W * dt
        R = R @ so3_exp(w_I * dt)
        R = 0.5 * R @ (3.0 * np.eye(3) - R.T @ R)  # re-orthonormalize (one polar step)
        used_prev = x[L.used] > 0.5
        Qd = np.zeros(NUM_CONTACTS * 3)
        Qd[np.repeat(used_prev, 3)] = self._q_foothold
        Q[ED] += Qd
        P = F @ P @ F.T
        P[np.diag_indices(NX)] += Q

        # --- contact decisions ----------------------------------------------
        c_W = p + s_I @ R.T  # foot points in world (4 x 3)
        speed = np.linalg.norm(c_W - x[L.c_prev].reshape(NUM_CONTACTS, 3), axis=1) / dt
        c_speed = x[L.c_speed] + 0.2 * (np.minimum(speed, 10.0) - x[L.c_speed])  # about 10 ms low-pass
        x[L.c_prev] = c_W.ravel()
        x[L.c_speed] = c_speed
        height = c_W[:, 2] - np.min(c_W[:, 2])
        closed = x[L.closed] > 0.5
        kin_contact = (height < cfg.stuck_open_height_m) & (c_speed < cfg.stuck_open_speed)
        suspicious_closed = closed & ((height > cfg.stuck_closed_height_m) | (c_speed > cfg.stuck_closed_speed))
        if not (closed & ~suspicious_closed).any():
            # Every closed switch looks wrong: the estimate is more likely off than all of them.
            suspicious_closed[:] = False
        x[L.suspect_closed] = np.where(suspicious_closed, x[L.suspect_closed] + 1.0, 0.0)
        x[L.suspect_open] = np.where(~closed & kin_contact, x[L.suspect_open] + 1.0, 0.0)
        stuck_closed = (x[L.stuck_closed] > 0.5) & closed | (x[L.suspect_closed] >= cfg.stuck_closed_ticks)
        stuck_open = (x[L.stuck_open] > 0.5) & ~closed | (x[L.suspect_open] >= cfg.stuck_open_ticks)
        x[L.stuck_closed] = stuck_closed
        x[L.stuck_open] = stuck_open
        flags[_STUCK_CLOSED : _STUCK_CLOSED + 4] = stuck_closed
        flags[_STUCK_OPEN : _STUCK_OPEN + 4] = stuck_open
        use = np.where(stuck_closed | stuck_open, kin_contact, closed)
        if not joints_ok:
            use = np.zeros(NUM_CONTACTS, bool)  # no kinematics to correct with

        # Touchdown (and repeatedly rejected footholds): re-anchor.
        anchor = use & (~used_prev | (x[L.rejects] >= cfg.reanchor_ticks))
        if anchor.any():
            T = self._eye.copy()
            noise = np.zeros(NX)
            for i in np.flatnonzero(anchor):
                rows = slice(9 + 3 * i, 12 + 3 * i)
                T[rows, :] = 0.0
                T[rows, EP] = np.eye(3)
                T[rows, ETH] = -skew(R @ s_I[i])
                noise[rows] = self._r_kin
                d[i] = c_W[i]
                x[L.rejects][i] = 0.0
            P = T @ P @ T.T
            P[np.diag_indices(NX)] += noise

        # --- correct with the kinematics of the feet in contact -------------
        idx = np.flatnonzero(use)
        if idx.size:
            k = idx.size
            RT = R.T
            H = np.zeros((3 * k, NX))
            y = np.empty(3 * k)
            for j, i in enumerate(idx):
                r = slice(3 * j, 3 * j + 3)
                H[r, EP] = -RT
                H[r, 9 + 3 * i : 12 + 3 * i] = RT
                H[r, ETH] = RT @ skew(d[i] - p)
                y[r] = s_I[i] - RT @ (d[i] - p)
            S = H @ P @ H.T
            S[np.diag_indices(3 * k)] += self._r_kin
            blocks = np.stack([S[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] for j in range(k)])
            yk = y.reshape(k, 3)
            chi2 = np.einsum("ij,ij->i", yk, np.linalg.solve(blocks, yk[..., None])[..., 0])
            accept = chi2 <= cfg.innovation_gate
            rejected = idx[~accept]
            x[L.rejects][idx] = np.where(accept, 0.0, x[L.rejects][idx] + 1.0)
            flags[_REJECTED + rejected] = 1.0
            acc = idx[accept]
            rows = np.concatenate([np.arange(3 * j, 3 * j + 3) for j in np.flatnonzero(accept)]) if acc.size else []
            H, y = H[rows], y[rows]
            if acc.size and self._r_ground > 0:
                Hg = np.zeros((acc.size, NX))
                Hg[np.arange(acc.size), 9 + 3 * acc + 2] = 1.0
                H = np.vstack([H, Hg])
                y = np.concatenate([y, cfg.ground_height_m - d[acc, 2]])
                r_diag = np.concatenate([np.full(3 * acc.size, self._r_kin), np.full(acc.size, self._r_ground)])
            else:
                r_diag = np.full(3 * acc.size, self._r_kin)
            if acc.size:
                PHt = P @ H.T
                S = H @ PHt
                S[np.diag_indices(len(y))] += r_diag
                K = np.linalg.solve(S, PHt.T).T
                dx = K @ y
                P = P - K @ PHt.T
                p += dx[EP]
                v += dx[EV]
                R = so3_exp(dx[ETH]) @ R
                d += dx[ED].reshape(NUM_CONTACTS, 3)
                ba += dx[EBA]
                bg += dx[EBG]
        P = 0.5 * (P + P.T)
        x[L.used] = use
        x[L.no_contact] = 0.0 if use.any() else x[L.no_contact] + 1.0
        if x[L.no_contact][0] >= cfg.no_contact_ticks:
            flags[FLAG["no_contact"]] = 1.0

        if not (np.all(np.isfinite(P)) and np.all(np.isfinite(p)) and np.all(np.isfinite(v))
                and np.all(np.isfinite(R)) and np.all(np.isfinite(d))):
            flags[FLAG["filter_reset"]] = 1.0
            x[L.initialized] = 0.0
            self._publish(discrete_state, x, flags, None, use, np.zeros(3), initialized=False)
            return
        x[L.p], x[L.v], x[L.R], x[L.d], x[L.ba], x[L.bg] = p, v, R.ravel(), d.ravel(), ba, bg
        x[L.P] = P.ravel()
        w_W = R @ (imu[3:] - bg) if imu_ok else np.zeros(3)
        self._publish(discrete_state, x, flags, P, use, w_W, initialized=True)

    def _initial_orientation(self, x, imu, imu_ok, joints_ok, s_I):
        """R_WI to start from, or None to wait. With the flat-ground
        measurement on and all four switches closed, the tilt is the sole
        plane's (exact standing flat, whatever the robot is doing); otherwise
        the mean accelerometer reading over ``init_ticks`` quiet samples."""
        cfg, L = self.config, _FILTER
        if cfg.ground_std_m > 0 and joints_ok and np.all(x[L.closed] > 0.5):
            centred = s_I - s_I.mean(axis=0)
            n = np.linalg.svd(centred)[2][2]  # sole-plane normal in I
            if n @ s_I.mean(axis=0) > 0:  # point from the feet towards the IMU
                n = -n
            return rotation_from_gravity(n, cfg.initial_yaw)
        f = imu[:3] - np.asarray(cfg.accel_bias, float)
        quiet = imu_ok and abs(np.linalg.norm(f) - GRAVITY) < 0.5 and np.linalg.norm(imu[3:]) < 0.2
        if not quiet:
            x[L.init_count] = 0.0
            return None
        n = x[L.init_count][0]
        x[L.init_sum] = (x[L.init_sum] * n + f) / (n + 1)  # running mean
        x[L.init_count] = n + 1
        if n + 1 < cfg.init_ticks:
            return None
        return rotation_from_gravity(x[L.init_sum], cfg.initial_yaw)

    def _initialize(self, x, R, s_I):
        cfg, L = self.config, _FILTER
        c_rel = s_I @ R.T  # foot points relative to the IMU, world axes
        p = np.zeros(3)
        p[:2] = cfg.initial_base_xy - (R @ self._R_BI.T @ -self._p_BI)[:2]  # IMU xy from base xy
        p[2] = cfg.ground_height_m + cfg.initial_height_above_ground_m - np.min(c_rel[:, 2])
        x[L.p] = p
        x[L.v] = 0.0
        x[L.R] = R.ravel()
        x[L.d] = (p + c_rel).ravel()
        x[L.ba] = cfg.accel_bias
        x[L.bg] = cfg.gyro_bias
        P0 = np.zeros(NX)
        P0[EP] = 1e-6
        P0[EV] = cfg.initial_velocity_std**2
        P0[ETH] = [cfg.initial_tilt_std**2, cfg.initial_tilt_std**2, cfg.initial_yaw_std**2]
        P0[ED] = 1.0  # re-anchored before use
        P0[EBA] = cfg.accel_bias_std**2
        P0[EBG] = cfg.gyro_bias_std**2
        x[L.P] = np.diag(P0).ravel()
        x[L.used] = 0.0
        x[L.c_prev] = (p + c_rel).ravel()
        x[L.c_speed] = 0.0
        x[L.initialized] = 1.0

    def _publish(self, discrete_state, x, flags, P, use, w_W, initialized):
        m, L = self.model, _FILTER
        discrete_state.get_mutable_vector(self._filter_index).set_value(x)
        discrete_state.get_mutable_vector(self._contact_index).set_value(np.asarray(use, float))
        health = np.zeros(HEALTH_SIZE)
        if P is not None:
            health[:NX] = np.diag(P)
        health[NX:] = flags
        discrete_state.get_mutable_vector(self._health_index).set_value(health)
        est = self._default_estimate.copy()
        nq = m.plant.num_positions()
        est[nq + m.joint_v_index] = x[L.joints][NUM_JOINTS:]
        est[m.joint_q_index] = x[L.joints][:NUM_JOINTS]
        if initialized:
            R_WI = x[L.R].reshape(3, 3)
            R_WB = R_WI @ self._R_BI.T
            r_W = R_WB @ self._p_BI  # base origin -> IMU, world axes
            qb = m.base_q_start
            est[qb : qb + 4] = quaternion_wxyz(R_WB)
            est[qb + 4 : qb + 7] = x[L.p] - r_W
            vb = nq + m.base_v_start
            est[vb : vb + 3] = w_W
            est[vb + 3 : vb + 6] = x[L.v] - np.cross(w_W, r_W)
        discrete_state.get_mutable_vector(self._estimate_index).set_value(est)
