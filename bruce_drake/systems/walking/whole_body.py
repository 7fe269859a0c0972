"""Whole-body kinematics and dynamics of a walking plan.

:class:`PlannedMotion`: the joint targets that realize a plan at an instant
(the leg IK, the base placed so that the whole-body CoM of the commanded
posture is on the CoM plan) and, by finite differences of the targets a few
ms apart, the planned motion's rates and accelerations.
:class:`PlannedContactFeedforward`: the joint torques that carry the planned
motion and contact forces (inverse dynamics), and the whole-body CoP the
planned motion needs.

The open-loop tracker uses both every tick; the planner uses them once, at
construction, to measure how far the whole-body CoP of its plan lies from
the LIPM's (``whole_body_cop_passes``).
"""

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_JOINTS
from bruce_drake.models.leg_kinematics import LegKinematics
from bruce_drake.models.transmission import Transmission
from bruce_drake.rotations import yaw as yaw_of
from bruce_drake.systems.walking.gait import SIDES, wrap_angle

N = NUM_JOINTS
MOTION_STEP_S = 0.002  # forward-difference step of the planned motion (rates, accelerations)


class PlannedMotion:
    """Joint targets of a plan (see the module docstring). Keeps a plant
    context and the IK as calculators only: every call is a function of
    its arguments."""

    def __init__(self, model: BruceModel):
        self._model = model
        self._ctx = model.plant.CreateDefaultContext()
        self._ik = LegKinematics(model.params)
        self._legs = {"r": slice(0, 5), "l": slice(5, 10)}

    def com_offset(self, q_joints) -> np.ndarray:
        """CoM of the posture q_joints in the base frame."""
        m = self._model
        m.plant.SetPositions(self._ctx, m.make_q(RigidTransform(), q_joints))
        return m.plant.CalcCenterOfMassPositionInWorld(self._ctx, [m.instance])

    def targets(self, plan, t: float, q_guess: np.ndarray, iterations: int = 1):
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
            X_WB = RigidTransform(R_WB, c - R_WB.multiply(self.com_offset(q)))
            X_BW = X_WB.inverse()
            q = np.zeros(N)
            reachable = True
            for s in SIDES:
                pose = poses[s]
                sol = self._ik.inverse_sole(s, X_BW.multiply(pose[:3]), pose[3] - yaw)
                q[self._legs[s]] = sol.q
                reachable &= not sol.reach_clipped
        return q, X_WB, poses, reachable

    def motion(self, plan, t: float, q_prev: np.ndarray):
        """The planned motion at t by second-order forward differences of the
        targets at t, t + h, t + 2h (h = ``MOTION_STEP_S``; forward, since a
        plan starts at its own replan instant): joint targets, rates and
        accelerations; the base pose, spatial velocity and acceleration
        (angular then translational, world); the feet; IK reachability."""
        h = MOTION_STEP_S
        (q0, X0, feet, reachable), (q1, X1, _, _), (q2, X2, _, _) = (
            self.targets(plan, t + k * h, q_prev, iterations=2) for k in range(3))
        v = (-3.0 * q0 + 4.0 * q1 - q2) / (2 * h)
        vd = (q0 - 2.0 * q1 + q2) / (h * h)
        p0, p1, p2 = X0.translation(), X1.translation(), X2.translation()
        y0, y1, y2 = (yaw_of(T.rotation().matrix()) for T in (X0, X1, X2))
        d1, d2 = float(wrap_angle(y1 - y0)), float(wrap_angle(y2 - y0))
        V = np.r_[0.0, 0.0, (4.0 * d1 - d2) / (2 * h), (-3.0 * p0 + 4.0 * p1 - p2) / (2 * h)]
        A = np.r_[0.0, 0.0, (d2 - 2.0 * d1) / (h * h), (p0 - 2.0 * p1 + p2) / (h * h)]
        return q0, v, vd, X0, V, A, feet, reachable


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

    def __init__(self, model: BruceModel, transmission: Transmission | None = None):
        self._m = model
        self._ctx = model.plant.CreateDefaultContext()
        self._tx = transmission or Transmission()
        self._limit = model.params.motor_torque_peak  # per motor, N m
        p = model.params
        self._toe_x, self._heel_x = p.toe[0], p.heel[0]

    def forces(self, feet: dict, contact: dict, zmp, acc) -> dict:
        """Force on each contact point (name -> 3-vector, world) of the plan."""
        m = self._m
        total = m.mass * np.array([acc[0], acc[1], m.gravity])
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
        fz = max(float(force[2]), 1e-6 * m.mass * m.gravity)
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
