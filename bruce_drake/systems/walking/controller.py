"""WalkingController: the walking pattern generator as a sampled LeafSystem.

Open-loop mode (the paper's): footsteps from the velocity command, the LIPM
MPC for the CoM, cycloidal swing feet, and the leg IK give joint targets
that the actuators' PD tracks. The IK places the base so that the
whole-body CoM of the commanded posture is on the CoM plan; the commanded
joint rates come from the same targets a few ms ahead. A feed-forward torque
(on by default) carries the planned motion: the inverse dynamics of the
whole body moving as planned (base, legs), with the contact forces on the
planned stance feet that balance it (:class:`PlannedContactFeedforward`).
Without it the PD had to supply the torques that a swinging leg's inertia
and its reaction through the stance leg need, lagging by a few mrad: every
step landed ~2.5 mm short of the plan and a 2 m walk covered 1.79 m; with it
the walk covers the plan (figures in examples/walk.yaml). The CoM plan
itself takes the legs into account: before the walk, passes over the plan
(``whole_body_cop_passes``) measure how far the CoP the whole robot needs
lies from the LIPM's (1.4-1.8 cm at most per MPC sample, sideways, with a leg
swinging) and the MPC keeps that CoP, not the LIPM's, on the line foot
(:meth:`LipmMpc.set_cop_offset`); without it a side step rolled the robot
over its stance foot's heel-toe line (no roll moment there) and fell. Nothing is fed
back into the plan: the MPC replans every sample from its own predicted
state (so the CoM plan stays smooth and deterministic), and the robot's
joint encoders are read only for the feed-forward's configuration.

Closed-loop mode (not built here): the MHPC (issue 3) tracks the CoM plan,
the swing-foot targets and the contact schedule. For it the controller
exports ``reference`` (the instantaneous targets, layout ``REFERENCE_FIELDS``)
and ``plan`` (a :class:`WalkingPlan` that samples the same quantities at any
future time of the MPC horizon, for a horizon of N_s steps).

@system{ WalkingController,
    @input_port{joint_state} @input_port{com_state (optional)},
    @output_port{command} @output_port{reference} @output_port{plan}
    @output_port{diagnostics} }

command (50) is the robot-block command of :mod:`bruce_drake.ports`;
diagnostics (``DIAGNOSTIC_FIELDS``) is what the run log records per tick.
com_state (6, optional: CoM position and velocity in world, from an
estimator): when connected, the MPC replans every sample from it (the CoM
feedback of a closed-loop mode); unconnected, from its own prediction.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import LeafSystem

from bruce_drake import ports
from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_JOINTS
from bruce_drake.models.leg_kinematics import LegKinematics
from bruce_drake.models.transmission import Transmission
from bruce_drake.systems.walking.gait import SIDES, GaitPlan, GaitTiming, StepLimits, plan_footsteps, wrap_angle
from bruce_drake.systems.walking.lipm_mpc import LipmMpc, MpcSolution, MpcWeights, SoleGeometry
from bruce_drake.systems.walking.swing import swing_pose

N = NUM_JOINTS
GRAVITY = 9.81
MOTION_STEP_S = 0.002  # central-difference step of the planned motion (rates, accelerations)


def _layout(fields):
    out, i = {}, 0
    for name, size in fields:
        out[name] = slice(i, i + size)
        i += size
    return out, i


# Instantaneous reference for a closed-loop tracker (world frame, SI).
REFERENCE_FIELDS, REFERENCE_SIZE = _layout([
    ("com", 3), ("com_velocity", 3), ("com_acceleration", 3), ("zmp", 2),
    ("base_yaw", 1), ("base_yaw_rate", 1),
    ("contacts", 4),  # planned contact of r_toe, r_heel, l_toe, l_heel (1/0)
    ("r_foot", 4), ("r_foot_velocity", 4),  # sole point (x, y, z) and yaw
    ("l_foot", 4), ("l_foot_velocity", 4),
])
DIAGNOSTIC_FIELDS, DIAGNOSTIC_SIZE = _layout([
    ("com_plan", 3), ("com_velocity_plan", 3), ("zmp_plan", 2),
    ("contact_plan", 2),  # r, l
    ("step_index", 1),  # index of the step swinging (or about to), -1 before the first
    ("swing_side", 1),  # +1 left, -1 right, 0 double support
    ("r_foot_plan", 4), ("l_foot_plan", 4),
    ("base_yaw_plan", 1), ("mpc_solve_time_ms", 1), ("mpc_ok", 1), ("ik_reachable", 1),
])


@dataclass
class WalkingParams:
    """What the controller needs; built from the scenario's ``Walk`` config."""

    velocity: tuple = (0.1, 0.0, 0.0)  # vx, vy [m/s] (body frame), yaw rate [rad/s]
    walk_duration: float = 20.0  # s of stepping
    timing: GaitTiming = None
    limits: StepLimits = None
    step_width: float = 0.10  # lateral foot spacing [m]; 0: as the robot stands
    swing_apex: float = 0.035  # m
    com_height: float = 0.0  # LIPM height [m]; 0: the standing CoM height
    mpc_horizon: float = 1.2  # s
    mpc_weights: MpcWeights = None
    zmp_margin: float = 0.005  # m, kept from toe and heel
    zmp_half_width: float = 0.002  # m, lateral tolerance of the line foot
    kp: float = 80.0  # motor-side N m/rad
    kd: float = 1.0  # motor-side N m s/rad
    feedforward: bool = True
    feedforward_dynamics: bool = True  # inverse dynamics of the planned motion; False: statics only
    whole_body_cop_passes: int = 1  # plan the CoP with the legs' dynamics: passes (0: plain LIPM)
    rate_hz: float = 500.0

    def __post_init__(self):
        self.timing = self.timing or GaitTiming()
        self.limits = self.limits or StepLimits()
        self.mpc_weights = self.mpc_weights or MpcWeights()


class PlannedContactFeedforward:
    """Joint torques that carry the planned motion and contact forces:
    :meth:`dynamic_torques` (the walk's default, inverse dynamics) or
    :meth:`torques` (statics only).

    The LIPM plan fixes the total ground force, m (c''_x, c''_y, g), and its
    centre of pressure, the planned CoP. The force is split over the planned
    contact points so that their pressure centre is that CoP (between the
    feet along the segment joining them, then along each foot's heel-toe
    line) (:meth:`forces`). :meth:`torques` takes the joint rows of static
    balance, tau = -tau_g(q) - J_c(q)^T F, with the measured joint angles and
    the base upright at the planned yaw; :meth:`dynamic_torques` those of the
    planned motion's dynamics, with these forces as its prior. Saturated per
    motor as the actuators would. Still open loop: the plan is not corrected.
    """

    def __init__(self, model: BruceModel, limit_nm: float = 10.5):
        self._m = model
        self._ctx = model.plant.CreateDefaultContext()
        self._tx = Transmission()
        self._limit = limit_nm
        p = model.params
        self._toe_x, self._heel_x = p.toe[0], p.heel[0]

    def forces(self, feet: dict, contact: dict, zmp, acc) -> dict:
        """Force on each contact point (name -> 3-vector, world) of the plan."""
        m = self._m
        total = m.mass * np.array([acc[0], acc[1], GRAVITY])
        lines = {}
        for s in SIDES:
            f = feet[s]
            u = np.array([np.cos(f[3]), np.sin(f[3])])
            lines[s] = (f[:2] + self._heel_x * u, f[:2] + self._toe_x * u)
        down = [s for s in SIDES if contact[s]]
        share = {s: 0.0 for s in SIDES}
        if len(down) == 1:
            share[down[0]] = 1.0
        elif len(down) == 2:
            cr, cl = (0.5 * (lines[s][0] + lines[s][1]) for s in SIDES)
            d = cl - cr
            a = float(np.clip((np.asarray(zmp) - cr) @ d / max(d @ d, 1e-12), 0.0, 1.0))
            share["r"], share["l"] = 1.0 - a, a
        out = {}
        for s in SIDES:
            heel, toe = lines[s]
            e = toe - heel
            b = float(np.clip((np.asarray(zmp) - heel) @ e / max(e @ e, 1e-12), 0.0, 1.0))
            out[f"{s}_toe"] = share[s] * b * total
            out[f"{s}_heel"] = share[s] * (1.0 - b) * total
        return out

    def torques(self, q_joints, yaw: float, feet: dict, contact: dict, zmp, acc) -> np.ndarray:
        m = self._m
        q = m.make_q(RigidTransform(RotationMatrix.MakeZRotation(yaw), [0.0, 0.0, 0.0]), q_joints)
        m.plant.SetPositions(self._ctx, q)
        tau_g = m.plant.CalcGravityGeneralizedForces(self._ctx)
        F = self.forces(feet, contact, zmp, acc)
        tau = -tau_g[m.joint_v_index]
        for s in SIDES:
            if not contact[s]:
                continue
            J = m.contact_jacobian(self._ctx, s)  # toe then heel
            f = np.concatenate([F[f"{s}_toe"], F[f"{s}_heel"]])
            tau -= J[:, m.joint_v_index].T @ f
        tau_m = np.clip(self._tx.M_inv_T @ tau, -self._limit, self._limit)
        return self._tx.M.T @ tau_m

    def whole_body_cop(self, q_joints, v_joints, vd_joints, X_WB: RigidTransform, V_WB, A_WB) -> np.ndarray:
        """The CoP on flat ground (z = 0) of the contact wrench that the
        whole robot needs to move as given (same arguments as
        :meth:`dynamic_torques`): where the ground would have to push."""
        m, ctx = self._m, self._ctx
        w, a = np.asarray(V_WB, float), np.asarray(A_WB, float)
        m.plant.SetPositions(ctx, m.make_q(X_WB, q_joints))
        m.plant.SetVelocities(ctx, m.make_v(w[:3], w[3:], v_joints))
        vd = m.make_v(a[:3], a[3:], vd_joints)
        rhs = m.plant.CalcMassMatrix(ctx) @ vd + m.plant.CalcBiasTerm(ctx) - m.plant.CalcGravityGeneralizedForces(ctx)
        base = slice(m.base_v_start, m.base_v_start + 6)
        moment, force = rhs[base][:3], rhs[base][3:]  # about the base origin, world frame
        p = X_WB.translation()
        fz = max(float(force[2]), 1e-6 * m.mass * GRAVITY)
        # (c - p) x force = moment with c = (x, y, 0): solve for x, y.
        return np.array([p[0] - (moment[1] + p[2] * force[0]) / fz, p[1] + (moment[0] - p[2] * force[1]) / fz])

    def dynamic_torques(self, q_joints, v_joints, vd_joints, X_WB: RigidTransform, V_WB, A_WB, feet: dict,
                        contact: dict, zmp, acc, regularization: float = 1e-3,
                        min_load_fraction: float = 0.2) -> np.ndarray:
        """Joint torques of the planned whole-body motion (inverse dynamics).

        The plan fixes the motion: the base pose X_WB, its spatial velocity
        V_WB and acceleration A_WB (angular, then translational, in world),
        the joint angles (measured), rates and accelerations (of the IK
        targets). With M(q) v' + C(q, v) v = tau_g(q) + B tau + J_c^T F,
        the base rows fix the contact forces F on the planned stance feet
        -- least squares, pulled toward the LIPM forces of :meth:`forces`
        by ``regularization`` (the null space: how the load splits between
        the feet, and a line foot's roll moment) -- and the joint rows give
        tau. Unlike :meth:`torques` this carries the inertia of the legs
        (BRUCE's thighs are a quarter of its mass each side, and a swinging
        leg's reaction has to go through the stance leg) and the angular
        momentum the LIPM leaves out. Still open loop: nothing measured but
        the joint angles. Saturated per motor.
        """
        m, ctx = self._m, self._ctx
        w = np.asarray(V_WB, float)
        a = np.asarray(A_WB, float)
        m.plant.SetPositions(ctx, m.make_q(X_WB, q_joints))
        m.plant.SetVelocities(ctx, m.make_v(w[:3], w[3:], v_joints))
        vd = m.make_v(a[:3], a[3:], vd_joints)
        rhs = m.plant.CalcMassMatrix(ctx) @ vd + m.plant.CalcBiasTerm(ctx) - m.plant.CalcGravityGeneralizedForces(ctx)
        down = [s for s in SIDES if contact[s]]
        jv = m.joint_v_index
        tau = rhs[jv].copy()
        if down:
            F0 = self.forces(feet, contact, zmp, acc)
            J = np.vstack([m.contact_jacobian(ctx, s) for s in down])  # toe then heel per foot
            f0 = np.concatenate([np.r_[F0[f"{s}_toe"], F0[f"{s}_heel"]] for s in down])
            base = np.arange(m.base_v_start, m.base_v_start + 6)
            Jb = J[:, base].T  # 6 x 3k
            # min |Jb f - rhs_b|^2 + r |f - f0|^2 with every point's normal
            # force at least min_load_fraction of its LIPM share: a point
            # that would push less is held at that bound and the rest solved
            # again (the foot does not tip; what is left over of the base
            # wrench is left to the PD).
            n = len(f0)
            fz_min = min_load_fraction * np.maximum(f0[2::3], 0.0)
            fixed = np.zeros(n // 3, bool)
            for _ in range(n // 3 + 1):
                free = np.ones(n, bool)
                free[2::3] = ~fixed
                f = np.zeros(n)
                f[2::3][fixed] = fz_min[fixed]
                A = Jb[:, free]
                b = rhs[base] - Jb[:, ~free] @ f[~free]
                f[free] = np.linalg.solve(A.T @ A + regularization * np.eye(A.shape[1]),
                                          A.T @ b + regularization * f0[free])
                low = ~fixed & (f[2::3] < fz_min - 1e-9)
                if not low.any():
                    break
                fixed |= low
            tau -= J[:, jv].T @ f
        if not np.all(np.isfinite(tau)):
            return np.zeros(len(jv))
        tau_m = np.clip(self._tx.M_inv_T @ tau, -self._limit, self._limit)
        return self._tx.M.T @ tau_m


class WalkingPlan:
    """The walk's plan at one instant: footsteps, contact schedule and the
    CoM plan of the current MPC solution; samples any time of the horizon.
    Immutable; a new one is made every replan."""

    def __init__(self, gait: GaitPlan, solution: MpcSolution, com_height: float, apex: float):
        self.gait, self.solution = gait, solution
        self.com_height, self.apex = com_height, apex

    def __deepcopy__(self, memo):
        # Immutable: Drake copies abstract state values; sharing is safe and
        # avoids deep-copying the whole footstep plan every tick.
        return self

    @property
    def horizon_end(self) -> float:
        return self.solution.horizon_end

    def com(self, t: float):
        """CoM position, velocity, acceleration (3 each) and the CoP (2) at t."""
        c, cd, a, p = self.solution.state_at(t)
        return np.r_[c, self.com_height], np.r_[cd, 0.0], np.r_[a, 0.0], p

    def contacts(self, t: float) -> dict:
        return self.gait.contact(t)

    def foot(self, side: str, t: float):
        """Sole point (x, y, z) and yaw of a foot, and their rates, at t."""
        step = self.gait.step_at(t)
        if step is not None and step.side == side:
            return swing_pose(step.start, step.target, self.apex, t, step.t_liftoff, step.t_touchdown)
        f = self.gait.feet_at(t)[side]
        return np.array([f[0], f[1], 0.0, f[2]]), np.zeros(4)

    def base_yaw(self, t: float):
        (pr, vr), (pl, vl) = self.foot("r", t), self.foot("l", t)
        return 0.5 * (pr[3] + pl[3]), 0.5 * (vr[3] + vl[3])


class WalkingController(LeafSystem):
    """See the module docstring for ports and modes."""

    name = "walk"

    def __init__(self, model: BruceModel, params: WalkingParams | None = None):
        super().__init__()
        self._model = m = model
        self.params = p = params or WalkingParams()
        self._ctx = m.plant.CreateDefaultContext()
        self._ik = LegKinematics(m.params)
        self._legs = {"r": slice(0, 5), "l": slice(5, 10)}
        q0 = m.q_nominal
        self._q0_joints = m.q_nominal_joints.copy()
        # The plan's world: the robot standing in its nominal posture at the origin.
        m.plant.SetPositions(self._ctx, q0)
        feet = {}
        for s in SIDES:
            X = m.foot_frames[s].CalcPoseInWorld(self._ctx)
            sole = X.multiply([0.0, 0.0, -m.params.foot_height])
            yaw = np.arctan2(X.rotation().matrix()[1, 0], X.rotation().matrix()[0, 0])
            feet[s] = np.array([sole[0], sole[1], yaw])
        com0 = m.com_position(q0, self._ctx)
        self.com_height = p.com_height if p.com_height > 0 else float(com0[2])
        width = p.step_width if p.step_width > 0 else None
        timing = p.timing.rounded() if p.timing.quantum > 0 else p.timing
        self.gait = plan_footsteps(feet, p.velocity, p.walk_duration, timing, p.limits, width)
        heel_x, toe_x = m.params.heel[0], m.params.toe[0]
        self.sole = SoleGeometry(toe_x, heel_x, p.zmp_margin, p.zmp_half_width)
        self.mpc = LipmMpc(self.gait, self.sole, self.com_height, dt=timing.quantum, horizon=p.mpc_horizon,
                           weights=p.mpc_weights)
        x0 = np.column_stack([com0[:2], np.zeros(2)])
        first = self.mpc.solve(0.0, x0, com0[:2])
        self._dynamics = PlannedContactFeedforward(m)
        self._feedforward = self._dynamics if p.feedforward else None
        self._period = 1.0 / p.rate_hz
        self.cop_offset_max = 0.0
        for _ in range(p.whole_body_cop_passes):
            self._set_whole_body_cop_offset(WalkingPlan(self.gait, first, self.com_height, p.swing_apex))
            first = self.mpc.solve(0.0, x0, com0[:2])

        self._joint_state = self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * N)
        # Optional: [CoM position (3), velocity (3)] from an estimator; when
        # connected, the MPC replans from it instead of its own prediction.
        self._com_state = self.DeclareVectorInputPort("com_state", 6)
        plan0 = WalkingPlan(self.gait, first, self.com_height, p.swing_apex)
        command0, ref0, diag0 = self._tick(plan0, 0.0, self._q0_joints, self._q0_joints)
        self._plan_index = self.DeclareAbstractState(AbstractValue.Make(plan0))
        self._cmd_index = self.DeclareDiscreteState(command0)
        self._ref_index = self.DeclareDiscreteState(ref0)
        self._diag_index = self.DeclareDiscreteState(diag0)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0, self._update)
        self.DeclareForcedUnrestrictedUpdateEvent(self._update)  # one tick on demand (tests, tools)
        self.DeclareStateOutputPort(ports.COMMAND, self._cmd_index)
        self.DeclareStateOutputPort("reference", self._ref_index)
        self.DeclareStateOutputPort("plan", self._plan_index)
        self.DeclareStateOutputPort("diagnostics", self._diag_index)

    # --- targets ---------------------------------------------------------
    def _com_offset(self, q_joints) -> np.ndarray:
        """CoM of the posture q_joints in the base frame."""
        m = self._model
        m.plant.SetPositions(self._ctx, m.make_q(RigidTransform(), q_joints))
        return m.plant.CalcCenterOfMassPositionInWorld(self._ctx, [m.instance])

    def _targets(self, plan: WalkingPlan, t: float, q_guess: np.ndarray, iterations: int = 1):
        """Joint targets at t: (q (10), base pose X_WB, feet, reachable).

        The base is placed so that the whole-body CoM of the commanded
        posture is on the plan: the CoM offset in the base frame depends on
        the posture, so it is a fixed point, iterated from ``q_guess``
        (BRUCE's legs are heavy: a swinging leg moves the offset by about a
        centimetre, and that moves the base)."""
        c, _, _, _ = plan.com(t)
        yaw, _ = plan.base_yaw(t)
        R_WB = RotationMatrix.MakeZRotation(yaw)
        poses = {s: plan.foot(s, t)[0] for s in SIDES}
        q = np.asarray(q_guess, float)
        for _ in range(max(1, iterations)):
            X_WB = RigidTransform(R_WB, c - R_WB.multiply(self._com_offset(q)))
            X_BW = X_WB.inverse()
            q = np.zeros(N)
            reachable = True
            for s in SIDES:
                pose = poses[s]
                sol = self._ik.inverse_sole(s, X_BW.multiply(pose[:3]), pose[3] - yaw)
                q[self._legs[s]] = sol.q
                reachable &= not sol.reach_clipped
        return q, X_WB, poses, reachable

    def _planned_motion(self, plan: WalkingPlan, t: float, q_prev: np.ndarray):
        """The planned motion at t by second-order forward differences of the
        targets at t, t + h, t + 2h (h = ``MOTION_STEP_S``; forward, since a
        plan starts at its own replan instant): joint targets, rates and
        accelerations; the base pose, spatial velocity and acceleration
        (angular then translational, world); the feet; IK reachability."""
        h = MOTION_STEP_S
        (q0, X0, feet, reachable), (q1, X1, _, _), (q2, X2, _, _) = (
            self._targets(plan, t + k * h, q_prev, iterations=2) for k in range(3))
        v = (-3.0 * q0 + 4.0 * q1 - q2) / (2 * h)
        vd = (q0 - 2.0 * q1 + q2) / (h * h)
        p0, p1, p2 = X0.translation(), X1.translation(), X2.translation()
        y0, y1, y2 = (np.arctan2(T.rotation().matrix()[1, 0], T.rotation().matrix()[0, 0]) for T in (X0, X1, X2))
        d1, d2 = float(wrap_angle(y1 - y0)), float(wrap_angle(y2 - y0))
        V = np.r_[0.0, 0.0, (4.0 * d1 - d2) / (2 * h), (-3.0 * p0 + 4.0 * p1 - p2) / (2 * h)]
        A = np.r_[0.0, 0.0, (d2 - 2.0 * d1) / (h * h), (p0 - 2.0 * p1 + p2) / (h * h)]
        return q0, v, vd, X0, V, A, feet, reachable

    def _set_whole_body_cop_offset(self, plan: WalkingPlan) -> None:
        """Runs the plan as the controller will (the MPC replanning from its
        own prediction every sample) and gives the MPC, per sample, the mean
        offset of the whole-body CoP of the planned motion from the LIPM's
        CoP (:meth:`PlannedContactFeedforward.whole_body_cop`), at four
        instants in the sample. BRUCE's legs are heavy: a swinging leg moves
        the CoP the robot needs by up to 3 cm sideways, which a line foot
        (no roll moment) cannot give; planned with the offset, the LIPM's
        CoP moves instead."""
        dt = self.mpc.dt
        n = int(np.ceil((self.gait.end_time + 0.5) / dt))
        q = self._q0_joints
        times, offsets = [], []
        for k in range(n):
            t0 = k * dt
            plan = self._replan(plan, t0, None)
            d = np.zeros(2)
            for frac in (0.125, 0.375, 0.625, 0.875):
                t = t0 + frac * dt
                q, v, vd, X, V, A, _, _ = self._planned_motion(plan, t, q)
                d += self._dynamics.whole_body_cop(q, v, vd, X, V, A) - plan.com(t)[3]
            times.append(t0 + 0.5 * dt)
            offsets.append(0.25 * d)
        offsets = np.array(offsets)
        self.cop_offset_max = float(np.abs(offsets).max()) if len(offsets) else 0.0
        self.mpc.set_cop_offset(times, offsets)

    def _replan(self, plan: WalkingPlan, t: float, com_state) -> WalkingPlan:
        """A new plan if t reached the next MPC sample, else ``plan``."""
        sol = plan.solution
        if t < sol.t0 + sol.dt - 1e-9:
            return plan
        t0 = sol.t0 + sol.dt * np.floor((t - sol.t0) / sol.dt + 1e-9)
        k = int(round((t0 - sol.t0) / sol.dt))
        zmp_prev = sol.zmp[min(k - 1, len(sol.zmp) - 1)]
        if com_state is None:  # open loop: from the plan's own prediction
            c, cd, _, _ = sol.state_at(t0)
        else:  # from the estimated CoM (its horizontal part)
            c, cd = np.asarray(com_state[:2], float), np.asarray(com_state[3:5], float)
        sol = self.mpc.solve(t0, np.column_stack([c, cd]), zmp_prev)
        return WalkingPlan(self.gait, sol, self.com_height, self.params.swing_apex)

    def _tick(self, plan: WalkingPlan, t: float, q_prev, q_meas):
        """Command, reference and diagnostics at t (pure, given the plan)."""
        p = self.params
        q_des, v_des, vd_des, X_WB, V_WB, A_WB, feet, reachable = self._planned_motion(plan, t, q_prev)
        contact = plan.contacts(t)
        c, cd, a, zmp = plan.com(t)
        yaw, yaw_rate = plan.base_yaw(t)
        tau = np.zeros(N)
        if self._feedforward is not None and np.all(np.isfinite(q_meas)):
            if p.feedforward_dynamics:
                tau = self._feedforward.dynamic_torques(q_meas, v_des, vd_des, X_WB, V_WB, A_WB, feet, contact,
                                                        zmp, a)
            else:
                tau = self._feedforward.torques(q_meas, yaw, feet, contact, zmp, a)
        command = ports.pack_command(q_des, v_des, tau, p.kp, p.kd)

        ref = np.zeros(REFERENCE_SIZE)
        F = REFERENCE_FIELDS
        ref[F["com"]], ref[F["com_velocity"]], ref[F["com_acceleration"]], ref[F["zmp"]] = c, cd, a, zmp
        ref[F["base_yaw"]], ref[F["base_yaw_rate"]] = yaw, yaw_rate
        ref[F["contacts"]] = [contact["r"], contact["r"], contact["l"], contact["l"]]
        for s in SIDES:
            pose, vel = plan.foot(s, t)
            ref[F[f"{s}_foot"]], ref[F[f"{s}_foot_velocity"]] = pose, vel

        step = self.gait.step_at(t)
        nxt = self.gait.next_step_after(t)
        d = np.zeros(DIAGNOSTIC_SIZE)
        D = DIAGNOSTIC_FIELDS
        d[D["com_plan"]], d[D["com_velocity_plan"]], d[D["zmp_plan"]] = c, cd, zmp
        d[D["contact_plan"]] = [contact["r"], contact["l"]]
        d[D["step_index"]] = nxt.index if nxt is not None else len(self.gait.steps)
        d[D["swing_side"]] = 0.0 if step is None else (1.0 if step.side == "l" else -1.0)
        d[D["r_foot_plan"]], d[D["l_foot_plan"]] = feet["r"], feet["l"]
        d[D["base_yaw_plan"]] = yaw
        d[D["mpc_solve_time_ms"]] = 1e3 * plan.solution.solve_time_s
        d[D["mpc_ok"]] = float(plan.solution.status == "solved")
        d[D["ik_reachable"]] = float(reachable)
        return command, ref, d

    def _update(self, context, state):
        t = context.get_time()
        plan: WalkingPlan = context.get_abstract_state(self._plan_index).get_value()
        com_state = self._com_state.Eval(context) if self._com_state.HasValue(context) else None
        new_plan = self._replan(plan, t, com_state)
        if new_plan is not plan:
            state.get_mutable_abstract_state(self._plan_index).set_value(new_plan)
        q_prev = context.get_discrete_state(self._cmd_index).get_value()[ports.Q_DES]
        q_meas = self._joint_state.Eval(context)[:N]
        command, ref, diag = self._tick(new_plan, t, q_prev, q_meas)
        state.get_mutable_discrete_state(self._cmd_index).set_value(command)
        state.get_mutable_discrete_state(self._ref_index).set_value(ref)
        state.get_mutable_discrete_state(self._diag_index).set_value(diag)

    # --- run hooks (bruce_drake.run) ---------------------------------------
    def summarize_logs(self, logs: dict, robot_model: BruceModel) -> dict:
        from bruce_drake.systems.walking.evaluation import evaluate_walk

        self.last_evaluation = evaluate_walk(self, logs, robot_model)
        return self.last_evaluation.summary

    def save_plots(self, logs: dict, out) -> list[str]:
        from bruce_drake.systems.walking.evaluation import plot_walk

        return plot_walk(self, logs, out)
