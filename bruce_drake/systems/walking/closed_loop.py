"""Closed-loop walking: the MHPC tracks the walking plan.

:class:`MhpcWalkingReference` turns the WalkingPlanner's ``plan`` into
the MHPC's ``reference`` vector (:class:`bruce_drake.systems.mhpc.ReferenceLayout`):
per horizon step k = 0 .. N_s the planned CoM and linear momentum m c' at
t + k dt (angular momentum zero), the planned contact schedule at t + k dt,
the base upright at the planned yaw, and for both feet the swing reference:
the planned sole centre's position, velocity and acceleration (the
acceleration by central differences of the plan's velocity) and the foot's
yaw and yaw rate. The MHPC's swing-foot task
is an operational-space PD about that trajectory (feed-forward acceleration
plus position and velocity errors, the sole kept flat and at the planned
yaw; see :meth:`bruce_drake.systems.mhpc.MhpcQp.swing_task`). While a foot
swings its target also sinks, by ``touchdown_depth`` at touchdown, so that
the foot reaches the ground by the planned touchdown instead of hovering a
tracking error above it once the schedule closes its contacts (the MHPC's
stance rows then only stop its acceleration); the swing's phase comes from
the plan's gait (``plan.gait.step_at``).

@system{ MhpcWalkingReference, @input_port{plan} @input_port{anchor}, @output_port{reference} }

The plan lives in its own world frame (the robot standing at the origin).
With ``anchor`` unconnected the reference is the plan as it is, in the
state's world: right for ground truth, whose world is the plan's. The
estimator's world position and yaw are not observable and drift (on the
2 m walk tracked on ground truth, the estimate's yaw error reaches 2 deg and
its lateral position error 43 mm while its CoM relative to the stance foot
stays within 1 mm), so a plan fixed in the estimator's world is a moving
target the robot chases sideways. :class:`StanceFootAnchor` gives the planar
transform (translation, yaw) that puts the stance foot's pose by leg
odometry (the chain of footholds, each placed relative to the last by the
leg kinematics, in the plan's world) where the state says that foot is, and
the rate of that pose; the reference then carries the plan through it, so
that the CoM, the swing foot and the base yaw are tracked relative to the
foot the robot stands on: the estimate's position, velocity and yaw errors
cancel in the difference, what is left depends on the joint encoders, the
gyro and the tilt. The odometry keeps what the plan's world gave on ground
truth: a step that lands off the plan is made up for by the next one
(anchored to the planned stance foot instead, each step's lag at touchdown,
about 2 mm, would be carried on). The walking side adds it per
``Walk.anchor_to_stance_foot`` (:mod:`bruce_drake.systems.walking.side`).

@system{ StanceFootAnchor, @input_port{plan} @input_port{estimated_state}, @output_port{anchor} }

The walking plan itself stays open loop (its LIPM MPC replans from its own
prediction): replanned from the measured CoM, the plan follows the robot's
errors instead of correcting them. Optionally (``Walk.swing_leg_pd``, off by
default) a leg in swing follows the open-loop tracker's joint targets
instead (:class:`SwingLegJointPd`); the MHPC's swing task follows the swing
trajectory itself, so it is not needed.
"""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from bruce_drake import ports
from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_CONTACTS
from bruce_drake.systems.mhpc import Mhpc, ReferenceLayout
from bruce_drake.systems.walking.gait import SIDES
from bruce_drake.systems.walking.planner import WalkingPlan
from bruce_drake.systems.walking.swing import swing_floats

ANCHOR_SIZE = 11  # [odometry point (3), state point (3), yaw offset, point velocity (3), yaw rate]
_CONTACT_COLUMNS = {"r": slice(0, 2), "l": slice(2, 4)}  # toe and heel of a foot in the contact order


class StanceFootAnchor(LeafSystem):
    """Where the state puts the stance foot, against where leg odometry does.

    @system{ StanceFootAnchor, @input_port{plan} @input_port{estimated_state}, @output_port{anchor} }

    ``estimated_state``: the plant's [q, v] (the estimator's estimate).
    ``anchor`` (ANCHOR_SIZE): [p_odo (3), p_state (3), yaw offset, v_state
    (3), yaw rate]: the stance foot's sole centre by leg odometry (see below)
    and in the state's world; the state's foot yaw minus the odometry's; the
    sole centre's velocity and the foot's yaw rate in the state. A plan point
    p maps to R(yaw offset) (p - p_odo) + p_state (see :func:`anchor_point`).

    Leg odometry (discrete state, updated every ``period`` s): the feet's
    poses (sole centre x, y, yaw; on the ground, z = 0) in the plan's world,
    starting where the plan starts them. The stance foot is the one the plan
    keeps down while the other swings; it changes when the other foot's
    swing begins (the plan's liftoff), and the foot that becomes the stance
    foot is then placed by its pose relative to the old one as the state
    sees it (the leg kinematics: exact relative to each other whatever the
    estimate's drift). So the anchor maps the robot's own chain of footholds
    onto the state's world: the estimate's drift cancels, and a step that
    landed off the plan is made up for by the next (as in the plan's world),
    instead of carried on. Across the double support the anchor stays on the
    old stance foot; the switch is continuous (the new foot's odometry pose
    is the old foot's anchor carried to it).
    """

    def __init__(self, model: BruceModel, initial_plan: WalkingPlan, period: float = 0.002):
        super().__init__()
        if not period > 0:
            raise ValueError(f"StanceFootAnchor: period must be > 0, got {period}")
        m = model
        self._model, self._plant = m, m.plant
        self._ctx = m.plant.CreateDefaultContext()
        p = m.params
        self._centre = np.array([0.5 * (p.toe[0] + p.heel[0]), 0.0, 0.5 * (p.toe[2] + p.heel[2])])
        self._centre_x = self._centre[0]
        self._centre_floats = tuple(self._centre.tolist())
        gait = initial_plan.gait
        odo0 = np.zeros(7)  # [r: x, y, yaw, l: x, y, yaw, stance side (0 r, 1 l)]
        for i, side in enumerate(SIDES):
            f = np.asarray(gait.initial_feet[side], float)
            odo0[3 * i:3 * i + 2] = f[:2] + self._centre_x * np.array([math.cos(f[2]), math.sin(f[2])])
            odo0[3 * i + 2] = f[2]
        odo0[6] = SIDES.index(("l" if gait.steps[0].side == "r" else "r") if gait.steps else "r")
        self._odo = self.DeclareDiscreteState(odo0)
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(initial_plan))
        n = m.plant.num_positions() + m.plant.num_velocities()
        self._state = self.DeclareVectorInputPort("estimated_state", n)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort("anchor", ANCHOR_SIZE, self._calc)

    def foot_in_state(self, x, side: str):
        """Sole centre (3), its velocity (3), yaw and yaw rate of a foot in
        the state x."""
        plant, ctx = self._plant, self._ctx
        plant.SetPositionsAndVelocities(ctx, x)
        frame = self._model.foot_frames[side]
        X = frame.CalcPoseInWorld(ctx).GetAsMatrix34()
        wx, wy, wz, vx, vy, vz = frame.CalcSpatialVelocityInWorld(ctx).get_coeffs().tolist()
        (r00, r01, r02, px), (r10, r11, r12, py), (r20, r21, r22, pz) = X.tolist()
        cx, cy, cz = self._centre_floats
        rx, ry, rz = r00 * cx + r01 * cy + r02 * cz, r10 * cx + r11 * cy + r12 * cz, r20 * cx + r21 * cy + r22 * cz
        return (np.array([px + rx, py + ry, pz + rz]),
                np.array([vx + wy * rz - wz * ry, vy + wz * rx - wx * rz, vz + wx * ry - wy * rx]),
                math.atan2(r10, r00), wz)

    def odometry(self, plan, x, t: float, odo) -> np.ndarray:
        """The odometry state after an update at t (see the class docstring)."""
        odo = np.array(odo, float)
        step = plan.gait.step_at(t)
        if step is None:
            return odo
        new = "l" if step.side == "r" else "r"
        old = SIDES[int(round(odo[6]))]
        if new == old:
            return odo
        p_old, _, yaw_old, _ = self.foot_in_state(x, old)
        p_new, _, yaw_new, _ = self.foot_in_state(x, new)
        c, s = math.cos(yaw_old), math.sin(yaw_old)
        d = p_new[:2] - p_old[:2]
        rel = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])  # in the old foot's frame
        i, j = 3 * SIDES.index(old), 3 * SIDES.index(new)
        yaw = odo[i + 2]
        c, s = math.cos(yaw), math.sin(yaw)
        odo[j:j + 2] = odo[i:i + 2] + np.array([c * rel[0] - s * rel[1], s * rel[0] + c * rel[1]])
        odo[j + 2] = yaw + math.remainder(yaw_new - yaw_old, 2.0 * math.pi)
        odo[6] = SIDES.index(new)
        return odo

    def anchor(self, x, odo) -> np.ndarray:
        side = SIDES[int(round(odo[6]))]
        i = 3 * SIDES.index(side)
        p, v, yaw, yaw_rate = self.foot_in_state(x, side)
        out = np.zeros(ANCHOR_SIZE)
        out[0:2] = odo[i:i + 2]
        out[3:6] = p
        out[6] = math.remainder(yaw - odo[i + 2], 2.0 * math.pi)
        out[7:10] = v
        out[10] = yaw_rate
        return out

    def _update(self, context, discrete_state):
        # The update starts from the odometry as it is: a tick on which the
        # stance foot stays (all but one a step) writes nothing.
        old = context.get_discrete_state(self._odo).get_value()
        plan, t = self._plan.Eval(context), context.get_time()
        step = plan.gait.step_at(t)
        if step is None or ("l" if step.side == "r" else "r") == SIDES[int(round(old[6]))]:
            return
        x = self._state.Eval(context)
        if not math.isfinite(x.sum()):  # a non-finite state places no foot: the odometry keeps what it had
            return
        discrete_state.get_mutable_vector(self._odo).SetFromVector(self.odometry(plan, x, t, old))

    def _calc(self, context, output: BasicVector):
        odo = context.get_discrete_state(self._odo).get_value()
        x = self._state.Eval(context)
        out = self.anchor(x, odo) if math.isfinite(x.sum()) else np.full(ANCHOR_SIZE, np.nan)
        if not math.isfinite(out.sum()):  # a non-finite state: the plan's world as it is
            out = np.zeros(ANCHOR_SIZE)
            i = 3 * int(round(odo[6]))
            out[0:2] = out[3:5] = odo[i:i + 2]
        output.SetFromVector(out)


def anchor_point(anchor, p, v=None, lookahead: float = 0.0):
    """A plan point p (3) (and its velocity v) carried into the state's world
    by ``anchor`` (see :class:`StanceFootAnchor`); ``lookahead`` s ahead, the
    anchor point moved on at its velocity."""
    c, s = math.cos(anchor[6]), math.sin(anchor[6])
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    r = R @ (np.asarray(p, float) - anchor[0:3])
    p_out = anchor[3:6] + r + lookahead * anchor[7:10]
    if v is None:
        return p_out
    w_cross_r = anchor[10] * np.array([-r[1], r[0], 0.0])  # (0, 0, yaw rate) x r
    return p_out, R @ np.asarray(v, float) + anchor[7:10] + w_cross_r


class MhpcWalkingReference(LeafSystem):
    """See the module docstring."""

    def __init__(self, model: BruceModel, initial_plan: WalkingPlan, config: Mhpc, touchdown_depth: float = 0.002,
                 difference_step: float = 1e-3):
        super().__init__()
        self.layout = ReferenceLayout(config.horizon_steps)
        self.ns, self.dt = config.horizon_steps, config.horizon_dt
        self._k_dt = self.dt * np.arange(self.ns + 1)
        self._tail_rows = ("foot", "foot_vel", "foot_acc", "foot_yaw", "foot_yaw_rate")
        lay = self.layout
        order = [lay.contact, lay.base_rpy] + [getattr(lay, name) for name in self._tail_rows]
        if any(a.stop != b.start for a, b in zip(order, order[1:])) or order[-1].stop != lay.size:
            raise RuntimeError("MhpcWalkingReference: the reference's rows after x_d are not consecutive")
        m = model
        self.mass = m.plant.CalcTotalMass(m.plant.CreateDefaultContext())
        p = m.params
        self._centre_x = 0.5 * (p.toe[0] + p.heel[0])  # sole centre ahead of the sole point
        if not difference_step > 0:
            raise ValueError(f"MhpcWalkingReference: difference_step must be > 0, got {difference_step}")
        self._h = difference_step
        if not touchdown_depth >= 0:
            raise ValueError(f"MhpcWalkingReference: touchdown_depth must be >= 0, got {touchdown_depth}")
        self.touchdown_depth = touchdown_depth
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(initial_plan))
        self._anchor = self.DeclareVectorInputPort("anchor", ANCHOR_SIZE)
        self.DeclareVectorOutputPort("reference", self.layout.size, self._calc)

    def sole_centre(self, plan, side: str, t: float):
        """Planned sole centre of a foot at t: position (3), velocity (3),
        yaw and yaw rate (plan.foot gives the sole point and its rates)."""
        pose, vel = plan.foot(side, t)
        u = np.array([np.cos(pose[3]), np.sin(pose[3]), 0.0])
        du = np.array([-u[1], u[0], 0.0]) * vel[3]
        return pose[:3] + self._centre_x * u, vel[:3] + self._centre_x * du, pose[3], vel[3]

    def swing(self, plan, side: str, t: float):
        """Swing reference of a foot at t: sole-centre position, velocity and
        acceleration (the velocity's central difference: the plan gives no
        acceleration), yaw and yaw rate.

        While the foot swings, its target also sinks by depth * s^2 (s: the
        swing's phase, depth ``touchdown_depth``): the foot reaches the
        ground moving down at 2 depth / T, so that it makes contact by the
        planned touchdown instead of hovering a tracking error above the
        ground when the schedule closes its contacts."""
        h = self._h
        p, v, yaw, yaw_rate = self.sole_centre(plan, side, t)
        a = (self.sole_centre(plan, side, t + h)[1] - self.sole_centre(plan, side, t - h)[1]) / (2.0 * h)
        self._sink(plan.gait.step_at(t), side, t, p, v, a)
        return p, v, a, yaw, yaw_rate

    def _sink(self, step, side: str, t: float, p, v, a) -> None:
        """Lowers a swinging foot's target (p, v, a in place) by depth s^2
        over the swing's phase s (see :meth:`swing`); ``step``: the gait's
        step at t."""
        if self.touchdown_depth > 0 and step is not None and step.side == side:
            T = step.t_touchdown - step.t_liftoff
            s = min(max((t - step.t_liftoff) / T, 0.0), 1.0)
            d = self.touchdown_depth
            p[2] -= d * s * s
            v[2] -= 2.0 * d * s / T
            a[2] -= 2.0 * d / (T * T)

    def reference(self, plan, t: float, anchor=None) -> np.ndarray:
        """The reference at t; with an ``anchor`` (see :class:`StanceFootAnchor`)
        carried into the state's world relative to the stance foot: each
        horizon step's CoM moved on at the anchor's velocity, velocities with
        the anchor's, yaws and yaw rates offset by its.

        The numbers of :meth:`swing` and ``plan.base_yaw``, computed once per
        tick in plain floats (numpy's per-call overhead on 3-vectors was most
        of this tick's cost): the gait's step at t and t -/+ the difference
        step is looked up once for both feet, and a foot on the ground at all
        three (the stance foot; both in double support) has zero velocity
        and acceleration without sampling it there (a swing lasts far longer
        than two difference steps, so that foot cannot have swung in
        between)."""
        ns, lay, h, dt = self.ns, self.layout, self._h, self.dt
        out = np.zeros(lay.size)
        c, cd = plan.solution.states_every(t, dt, ns + 1)  # (ns + 1) x 2; the plan's CoM height, no vertical rate
        x_d = out[lay.x_d].reshape(ns + 1, 9)
        z = plan.com_height
        if anchor is None:
            x_d[:, 0:2] = c
            x_d[:, 2] = z
            x_d[:, 3:5] = self.mass * cd
            ca, sa, yaw_offset, yaw_rate_offset = 1.0, 0.0, 0.0, 0.0
        else:
            a = anchor = anchor.tolist()  # floats: numpy scalars are slow in the arithmetic below
            yaw_offset, yaw_rate_offset = a[6], a[10]
            ca, sa = math.cos(yaw_offset), math.sin(yaw_offset)
            look = self._k_dt
            R_T = np.array([[ca, sa], [-sa, ca]])
            r = (c - a[0:2]) @ R_T  # R(yaw offset) (c - p_odo) per row
            x_d[:, 0:2] = r + np.outer(look, a[7:9]) + a[3:5]
            x_d[:, 2] = look * a[9] + (a[5] + (z - a[2]))
            v = cd @ R_T + a[7:9]
            v[:, 0] -= yaw_rate_offset * r[:, 1]  # (0, 0, yaw rate) x r
            v[:, 1] += yaw_rate_offset * r[:, 0]
            x_d[:, 3:5] = self.mass * v
            x_d[:, 5] = self.mass * a[9]
        gait = plan.gait
        tail = [1.0] * (NUM_CONTACTS * ns)  # contact, base_rpy, then the feet's rows (consecutive in the layout)
        for k in range(ns):
            step = gait.step_at(t + k * dt)
            if step is not None:  # the swinging foot's toe and heel open
                i = NUM_CONTACTS * k + _CONTACT_COLUMNS[step.side].start
                tail[i] = tail[i + 1] = 0.0
        steps = (gait.step_at(t - h), gait.step_at(t), gait.step_at(t + h))
        feet = gait.feet_at(t)
        rows = {"foot": [], "foot_vel": [], "foot_acc": [], "foot_yaw": [], "foot_yaw_rate": []}
        yaws = 0.0
        for side in SIDES:
            (px, py, pz, yaw), (vx, vy, vz, yaw_rate) = self._sole_floats(plan, side, t, steps[1], feet)
            yaws += yaw
            if any(st is not None and st.side == side for st in steps):
                _, (vx1, vy1, vz1, _) = self._sole_floats(plan, side, t + h, steps[2], None)
                _, (vx0, vy0, vz0, _) = self._sole_floats(plan, side, t - h, steps[0], None)
                ax, ay, az = (vx1 - vx0) / (2.0 * h), (vy1 - vy0) / (2.0 * h), (vz1 - vz0) / (2.0 * h)
            else:  # on the ground at t and t -/+ h: v is zero at both
                ax = ay = az = 0.0
            pz, vz, az = self._sink_z(steps[1], side, t, pz, vz, az)
            if anchor is not None:
                dx, dy = px - a[0], py - a[1]
                rx, ry = ca * dx - sa * dy, sa * dx + ca * dy
                px, py, pz = a[3] + rx, a[4] + ry, a[5] + (pz - a[2])
                vx, vy, vz = (ca * vx - sa * vy + a[7] - yaw_rate_offset * ry,
                              sa * vx + ca * vy + a[8] + yaw_rate_offset * rx, vz + a[9])
                ax, ay = ca * ax - sa * ay, sa * ax + ca * ay
            rows["foot"] += (px, py, pz)
            rows["foot_vel"] += (vx, vy, vz)
            rows["foot_acc"] += (ax, ay, az)
            rows["foot_yaw"].append(yaw + yaw_offset)
            rows["foot_yaw_rate"].append(yaw_rate + yaw_rate_offset)
        tail += [0.0, 0.0, 0.5 * yaws + yaw_offset]  # plan.base_yaw(t): the feet's mean yaw
        for name in self._tail_rows:
            tail += rows[name]
        out[lay.contact.start :] = tail
        return out

    def _sink_z(self, step, side: str, t: float, pz: float, vz: float, az: float):
        """:meth:`_sink` on the vertical components alone (the only ones it moves)."""
        if self.touchdown_depth > 0 and step is not None and step.side == side:
            T = step.t_touchdown - step.t_liftoff
            s = min(max((t - step.t_liftoff) / T, 0.0), 1.0)
            d = self.touchdown_depth
            return pz - d * s * s, vz - 2.0 * d * s / T, az - 2.0 * d / (T * T)
        return pz, vz, az

    def _sole_floats(self, plan, side: str, t: float, step, feet):
        """:meth:`sole_centre` with the gait's step at t given, as floats:
        ((x, y, z, yaw), (xd, yd, zd, yaw rate)) of the sole centre
        (:func:`swing_pose` of a swinging foot; ``feet``: ``gait.feet_at(t)``
        when known)."""
        cx = self._centre_x
        if step is not None and step.side == side:
            (x, y, z, yaw), (xd, yd, zd, yawd) = swing_floats(step.start, step.target, plan.apex, t, step.t_liftoff,
                                                              step.t_touchdown)
        else:
            f = (feet if feet is not None else plan.gait.feet_at(t))[side]
            x, y, z, yaw, xd, yd, zd, yawd = float(f[0]), float(f[1]), 0.0, float(f[2]), 0.0, 0.0, 0.0, 0.0
        c, s = math.cos(yaw), math.sin(yaw)
        return (x + cx * c, y + cx * s, z, yaw), (xd - cx * s * yawd, yd + cx * c * yawd, zd, yawd)

    def _calc(self, context, output: BasicVector):
        anchor = self._anchor.Eval(context) if self._anchor.HasValue(context) else None
        output.SetFromVector(self.reference(self._plan.Eval(context), context.get_time(), anchor))


class SwingLegJointPd(LeafSystem):
    """The MHPC's command, with each leg the plan says is swinging handed to
    the open-loop tracker's command for that leg instead: its leg-IK joint
    targets (relative to the planned base, not the measured one: the paper
    robot's light body follows the swing leg's reaction, and a loop through
    the measured base destabilizes), PD gains and feed-forward -- a
    joint-space swing-foot task.

    @system{ SwingLegJointPd, @input_port{mhpc_command} @input_port{walk_command}
        @input_port{plan}, @output_port{command} }
    """

    def __init__(self, initial_plan: WalkingPlan):
        super().__init__()
        n = ports.N
        self._mhpc = self.DeclareVectorInputPort("mhpc_command", 5 * n)
        self._walk = self.DeclareVectorInputPort("walk_command", 5 * n)
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(initial_plan))
        self._legs = {"r": np.arange(0, 5), "l": np.arange(5, 10)}
        self.DeclareVectorOutputPort(ports.COMMAND, 5 * n, self._calc)

    def _calc(self, context, output: BasicVector):
        cmd = self._mhpc.Eval(context).copy()
        walk = self._walk.Eval(context)
        contact = self._plan.Eval(context).contacts(context.get_time())
        for side in ("r", "l"):
            if not contact[side]:
                idx = np.concatenate([self._legs[side] + j * ports.N for j in range(5)])
                cmd[idx] = walk[idx]
        output.SetFromVector(cmd)
