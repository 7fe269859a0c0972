"""Seesaw balancing: ground orientation from IMU and legs, body kept level by IK.

Each tick (``rate_hz``):

1. Base attitude R_WB from the IMU
   (:class:`~bruce_drake.systems.attitude.AttitudeObserver`, its own
   system before the controller: the estimator's foot points move with the
   board, which puts its orientation degrees off). A low accelerometer
   gain, since an IMU 0.4 m above a board that swings reads the swing's
   accelerations as tilt; started level: the robot is put down upright.
   (Levelling it on the first accelerometer samples is worse: they carry
   the settling jolt, and an IMU 0.4 m above the feet of a robot that is
   starting to tip reads the tipping as tilt.)
2. Ground orientation. With the feet flat on the board, the board's
   attitude is the base attitude composed with the leg kinematics:
   its pitch from R_WB R_BF(q) (both feet averaged on SO(3)), its roll
   from the line through the two ankles, R_WB (p_BA_l - p_BA_r) (the feet
   touch along a line and roll freely about it, so their own roll is not
   the board's: using it closed a roll loop that rocked the production
   variant off the board). The estimate R^_WG
   follows it through an integral law on SO(3) (:class:`So3Observer`:
   proportional ``k_ground`` and integral ``ki_ground`` on e = Log(R^^T R_WG),
   the integral being the board's rate): it never leaves SO(3) and follows
   the swinging board with little lag (about 0.5 deg at +-10 deg, 0.25 Hz).
   The loop closes through the feet: their contact compliance lets them
   roll a little on the board as the centre of pressure moves, which reads
   as ground motion and comes back as foot targets; with the joint PD's
   default damping (kd 0.8) a first-order filter fast enough to follow the
   board made the robot rock heel-to-toe at ~2 Hz and fall, hence kd 2.0
   here (1.5 is enough for the paper variant; the heavier production
   variant wants 2).
   It integrates only while all four foot switches are closed: a foot
   rolling onto its toe or heel breaks the feet-flat assumption, and
   following it would feed the tipping back into the foot targets.
3. Body leveling: the tilt error e = Log(tilt(R_WB)) (yaw removed) drives
   a PID on SO(3); its output is the commanded body attitude
   R_WB* = Exp(-(kp e + ki integral(e) + kd w_W)), which is identity when the
   body is level and the integral is empty. The integral is what removes
   the steady error of the joint PD's sag and of the estimate's lag.
4. IK: feet flat on the estimated board, base held straight above the
   middle of the feet at the standing height (world vertical), body at
   R_WB*: each ankle's position and each foot's orientation in the base
   frame go through the closed-form leg IK
   (:class:`~bruce_drake.models.leg_kinematics.LegKinematics`); the
   actuators' PD tracks the result, gravity compensated.

The ground observer's estimate and rate and the leveling integral are
discrete state of the controller, beside its command.

@system{ SeesawController,
    @input_port{joint_state} @input_port{imu} @input_port{contacts}
    @input_port{orientation},
    @output_port{command} @output_port{diagnostics} }

``orientation`` (4): R_WB as a quaternion [w, x, y, z], from the
AttitudeObserver; ``imu`` gives the body rate for ``kd_level``.

diagnostics (10): [ground roll, ground pitch (estimate) rad, body roll,
body pitch (IMU estimate) rad, integral of the roll and pitch error rad s,
commanded body roll and pitch rad, leg IK clipped (0/1), raw ground pitch
(R_WB R_BF before the filter) rad].

:func:`add_seesaw_side` builds the side: the AttitudeObserver (named
``attitude``) and the controller (named ``controller``).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.framework import LeafSystem

from bruce_drake import ports
from bruce_drake.config_schema import MAX_CONTROL_RATE_HZ, Rules
from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_JOINTS, SIDES
from bruce_drake.models.leg_kinematics import LegKinematics, rot_x, rot_y
from bruce_drake.plotting import pyplot, save_figure
from bruce_drake.rotations import quat_to_R, roll_pitch, so3_exp, so3_log, tilt_only
from bruce_drake.sides import ABSENT, ControllerSide, Logs, Report, SideInputs
from bruce_drake.systems.attitude import AttitudeObserver
from bruce_drake.systems.baseline import StandingGravityCompensation

N = NUM_JOINTS


@dataclass
class Seesaw:
    """Seesaw balancing controller (see bruce_drake/systems/seesaw.py).
    Gains kp/kd are motor-side (N m/rad, N m s/rad); the SO(3) law's gains
    are in 1/s (k_ground, kp_level), 1/s^2 (ki_level) and 1 (kd_level)."""

    rate_hz: float = 500.0
    kp: float = 40.0
    kd: float = 2.0
    gravity_compensation: bool = True
    attitude_k_accel: float = 0.3
    attitude_k_bias: float = 0.1  # gyro-bias integral of the attitude filter (1/s^2)
    k_ground: float = 16.0
    ki_ground: float = 64.0  # with k_ground: critically damped, 8 rad/s
    kp_level: float = 0.0
    ki_level: float = 4.0
    kd_level: float = 0.0
    integral_limit_deg: float = 10.0  # anti-windup: |ki * integral| at most this

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.range("rate_hz", 0, MAX_CONTROL_RATE_HZ, lo_open=True, unit="Hz")
        r.positive("kp", what="a stiffness")
        r.gain("kd", "attitude_k_bias", "ki_ground", "kp_level", "ki_level", "kd_level")
        # The observers' proportional gains correct at most the whole error
        # in one tick (k dt <= 1): beyond, the discrete update overshoots.
        r.range("attitude_k_accel", 0, MAX_CONTROL_RATE_HZ, unit="1/s")
        r.range("k_ground", 0, MAX_CONTROL_RATE_HZ, lo_open=True, unit="1/s")
        for key in ("attitude_k_accel", "k_ground"):
            if r.ok("rate_hz", key):
                r.require(getattr(self, key) <= self.rate_hz, key,
                          f"must be at most rate_hz = {self.rate_hz} 1/s, got {getattr(self, key)}")
        r.range("integral_limit_deg", 0, 45, lo_open=True, unit="deg")
        r.done()


def average_rotation(Rs) -> np.ndarray:
    """Chordal mean of rotation matrices (projection of their sum on SO(3))."""
    u, _, vt = np.linalg.svd(sum(Rs))
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


class So3Observer:
    """Tracks a measured rotation with the integral law on SO(3)

        w <- w + ki dt e,   R <- R Exp((w + kp e) dt),   e = Log(R^T R_measured)

    (a second-order, type-2 loop: a board turning at a constant rate is
    followed without lag; w is the board's angular velocity estimate, in
    its own frame). Without a measurement (None) it coasts on w. The gains
    only: the estimate (R, w) is the caller's state."""

    def __init__(self, kp: float, ki: float):
        self.kp, self.ki = kp, ki

    def step(self, R, w, R_measured, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, w) after ``dt``."""
        e = np.zeros(3) if R_measured is None else so3_log(R.T @ R_measured)
        w = w + self.ki * dt * e
        return R @ so3_exp((w + self.kp * e) * dt), w


class So3Pid:
    """PID on SO(3) for a tilt: from the measured attitude R (yaw ignored)
    to the commanded attitude Exp(-(kp e + ki z + kd w)), e = Log(tilt(R)),
    z the integral of e (clamped so |ki z| <= limit). The gains only: the
    integral is the caller's state."""

    def __init__(self, kp: float, ki: float, kd: float, limit_rad: float):
        self.kp, self.ki, self.kd = kp, ki, kd
        self.limit = limit_rad

    def step(self, integral, R_WB, w_W, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(commanded attitude, integral after ``dt``)."""
        e = so3_log(tilt_only(R_WB))
        e[2] = 0.0  # tilt only: no yaw error
        integral = integral + e * dt
        if self.ki > 0:
            norm = np.linalg.norm(self.ki * integral)
            if norm > self.limit:
                integral = integral * (self.limit / norm)
        u = self.kp * e + self.ki * integral + self.kd * np.asarray(w_W, float) * [1.0, 1.0, 0.0]
        return so3_exp(-u), integral


class SeesawPosture:
    """Joint targets with the feet flat on a ground of attitude R_WG, the base
    straight above the middle of the feet at the standing height, the body at
    R_WB (both tilt-only)."""

    def __init__(self, model: BruceModel):
        self._legs = LegKinematics(model.params)
        ankles = self._legs.ankle_positions(model.q_nominal_joints)
        mid = 0.5 * (ankles["r"] + ankles["l"])
        self._half = {s: ankles[s] - mid for s in SIDES}  # ankle offsets from their middle, level stance
        self._o = -mid  # base from the middle of the ankles, level stance (base frame = world)

    def joints(self, R_WG, R_WB):
        """(q (10), reach_clipped)."""
        p_BA, R_BF = {}, {}
        for s in SIDES:
            p_BA[s] = R_WB.T @ (R_WG @ self._half[s] - self._o)
            R_BF[s] = R_WB.T @ R_WG
        return self._legs.inverse_both(p_BA, R_BF)

    def ground_from_feet(self, R_WB, q) -> np.ndarray:
        """The ground's attitude (tilt only) seen through feet standing flat on
        it: its pitch from the feet's orientation (toe and heel on the ground
        fix it), its roll from the line through the two ankles (BRUCE's feet
        touch along a line and roll freely about it, so their own roll says
        nothing about the ground's)."""
        feet = self._legs.foot_rotations(q)
        _, pitch = roll_pitch(R_WB @ average_rotation([feet[s] for s in SIDES]))
        ankles = self._legs.ankle_positions(q)
        d_W = R_WB @ (ankles["l"] - ankles["r"])
        # The ankle line is the ground's y axis, Ry(pitch) Rx(roll) e_y, whose z is cos(pitch) sin(roll).
        roll = np.arcsin(np.clip(d_W[2] / np.linalg.norm(d_W) / np.cos(pitch), -1.0, 1.0))
        return rot_y(pitch) @ rot_x(roll)


class SeesawController(LeafSystem):
    """See the module docstring for the law and the ports."""

    def __init__(self, model: BruceModel, cfg: Seesaw):
        super().__init__()
        self._cfg = cfg
        self._dt = 1.0 / cfg.rate_hz
        self._posture = SeesawPosture(model)
        self._gravity = StandingGravityCompensation(model) if cfg.gravity_compensation else None
        self._pid = So3Pid(cfg.kp_level, cfg.ki_level, cfg.kd_level, np.radians(cfg.integral_limit_deg))
        self._observer = So3Observer(cfg.k_ground, cfg.ki_ground)
        self._joint_state = self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * N)
        self._imu = self.DeclareVectorInputPort(ports.IMU, 6)
        self._contacts = self.DeclareVectorInputPort(ports.CONTACTS, 4)
        self._orientation = self.DeclareVectorInputPort("orientation", 4)
        q0 = model.q_nominal_joints
        self._command = self.DeclareDiscreteState(ports.pack_command(q0, 0, 0, cfg.kp, cfg.kd))
        self._diag = self.DeclareDiscreteState(10)
        # The ground estimate R^_WG (row-major) and its rate w (ground frame).
        self._ground = self.DeclareDiscreteState(np.concatenate([np.eye(3).ravel(), np.zeros(3)]))
        self._integral = self.DeclareDiscreteState(3)  # of the leveling error, rad s
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort(ports.COMMAND, self._command)
        self.DeclareStateOutputPort("diagnostics", self._diag)

    def _update(self, context, discrete_state):
        cfg, dt = self._cfg, self._dt
        x = self._joint_state.Eval(context)
        imu = self._imu.Eval(context)
        q = x[:N]
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(imu))):
            return  # hold the last command (a broken reading)
        if np.linalg.norm(imu[:3]) == 0.0:
            return  # the sense board's first sample is not in yet
        R_WB = quat_to_R(*self._orientation.Eval(context))
        # Ground from IMU and legs: feet flat on the board.
        R_WG_raw = self._posture.ground_from_feet(R_WB, q)
        flat = bool(np.all(self._contacts.Eval(context) > 0.5))
        ground = context.get_discrete_state(self._ground).get_value()
        R_WG, w_G = self._observer.step(ground[:9].reshape(3, 3), ground[9:], R_WG_raw if flat else None, dt)
        integral = context.get_discrete_state(self._integral).get_value()
        R_WB_cmd, integral = self._pid.step(integral, R_WB, R_WB @ imu[3:], dt)
        q_des, clipped = self._posture.joints(R_WG, R_WB_cmd)
        tau = self._gravity.torques(q_des) if self._gravity is not None else np.zeros(N)
        discrete_state.set_value(self._command, ports.pack_command(q_des, 0.0, tau, cfg.kp, cfg.kd))
        discrete_state.set_value(self._ground, np.concatenate([R_WG.ravel(), w_G]))
        discrete_state.set_value(self._integral, integral)
        ground, body, cmd = roll_pitch(R_WG), roll_pitch(R_WB), roll_pitch(R_WB_cmd)
        discrete_state.set_value(self._diag, np.array([*ground, *body, *integral[:2], *cmd,
                                                       float(clipped), roll_pitch(R_WG_raw)[1]]))


def _body_roll_pitch(state: np.ndarray, model: BruceModel) -> np.ndarray:
    """(n, 2) roll and pitch [rad] of the base in logged plant states."""
    q0 = model.base_q_start
    return np.array([roll_pitch(quat_to_R(*(x[q0 : q0 + 4] / np.linalg.norm(x[q0 : q0 + 4])))) for x in state])


class SeesawReport(Report):
    """The seesaw's figures (ground truth, evaluation only) and its plot."""

    def __init__(self, settle_s: float = 1.0):
        self.settle_s = settle_s

    def summarize(self, logs: Logs, robot_model: BruceModel) -> dict:
        """The IK clipping, and from ``settle_s`` on the body pitch and roll
        error from level, the board swing, the ground-estimate error."""
        diag = logs["diagnostics"]
        out = {"seesaw_ik_clipped_fraction": float(diag.data()[8].mean())}
        state = logs[ports.TRUE_STATE].data().T
        t = logs[ports.TRUE_STATE].sample_times()
        angles = _body_roll_pitch(state, robot_model)
        after = t >= self.settle_s
        if not after.any():
            out[ABSENT] = {"seesaw": f"the run ends before the {self.settle_s} s the balance is given to settle"}
            return out
        out.update({
            "seesaw_body_pitch_error_max_deg": float(np.degrees(np.abs(angles[after, 1]).max())),
            "seesaw_body_pitch_error_rms_deg": float(np.degrees(np.sqrt(np.mean(angles[after, 1] ** 2)))),
            "seesaw_body_roll_error_max_deg": float(np.degrees(np.abs(angles[after, 0]).max())),
            "seesaw_body_roll_error_rms_deg": float(np.degrees(np.sqrt(np.mean(angles[after, 0] ** 2)))),
        })
        if "true_board" in logs:
            board = logs["true_board"].data().T[:, 0]
            out["seesaw_board_swing_deg"] = float(np.degrees(board.max() - board.min()) / 2)
            est = np.interp(logs["true_board"].sample_times(), diag.sample_times(), diag.data()[1])
            sel = logs["true_board"].sample_times() >= self.settle_s
            out["seesaw_ground_estimate_error_max_deg"] = float(np.degrees(np.abs(est - board)[sel].max()))
        return out

    def save_plots(self, logs: Logs, out: Path) -> list[str]:
        plt = pyplot()
        state = logs[ports.TRUE_STATE]
        # The floating base comes first in the plant's q (quaternion [w, x, y, z]).
        angles = np.degrees([roll_pitch(quat_to_R(*(s[:4] / np.linalg.norm(s[:4])))) for s in state.data().T])
        diag = logs["diagnostics"]
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 6))
        if "true_board" in logs:
            axes[0].plot(logs["true_board"].sample_times(), np.degrees(logs["true_board"].data()[0]),
                         label="board (true)")
        axes[0].plot(diag.sample_times(), np.degrees(diag.data()[1]), "--", label="board (estimate)")
        axes[0].plot(state.sample_times(), angles[:, 1], label="body pitch (true)")
        axes[0].set_ylabel("pitch [deg]")
        axes[1].plot(state.sample_times(), angles[:, 1], label="body pitch (true)")
        axes[1].plot(state.sample_times(), angles[:, 0], label="body roll (true)")
        axes[1].plot(diag.sample_times(), np.degrees(diag.data()[7]), ":", label="commanded body pitch")
        axes[1].axhline(2.0, color="grey", lw=0.8)
        axes[1].axhline(-2.0, color="grey", lw=0.8)
        axes[1].set_ylabel("body angle [deg]")
        axes[1].set_xlabel("time [s]")
        for ax in axes:
            ax.grid(True)
            ax.legend(loc="upper right", fontsize=8)
        save_figure(fig, out / "seesaw_angles.png", "seesaw: board and body angles")
        return ["seesaw_angles.png"]


def add_seesaw_side(inputs: SideInputs, config: Seesaw) -> ControllerSide:
    """The seesaw side: the AttitudeObserver (``attitude``) on the robot's
    IMU, and the SeesawController (``controller``) on the robot's joint
    state, IMU and switches and the observer's orientation. It reads no
    floating-base state port (see the module docstring)."""
    builder, robot, model = inputs.builder, inputs.robot, inputs.model
    attitude = builder.AddNamedSystem("attitude", AttitudeObserver(model, config.rate_hz, config.attitude_k_accel,
                                                                   config.attitude_k_bias))
    builder.Connect(robot.GetOutputPort(ports.IMU), attitude.GetInputPort(ports.IMU))
    controller = builder.AddNamedSystem("controller", SeesawController(model, config))
    for name in (ports.JOINT_STATE, ports.IMU, ports.CONTACTS):
        builder.Connect(robot.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(attitude.GetOutputPort("orientation"), controller.GetInputPort("orientation"))
    return ControllerSide("seesaw", controller.GetOutputPort(ports.COMMAND), controller.GetOutputPort("diagnostics"),
                          report=SeesawReport())
