"""Closed-loop walking: the MHPC tracks the walking plan.

:class:`MhpcWalkingReference` turns the WalkingController's ``plan`` into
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

@system{ MhpcWalkingReference, @input_port{plan}, @output_port{reference} }

:func:`add_closed_loop_walk` wires WalkingController -> MhpcWalkingReference
-> MhpcController; the MHPC's command drives the robot. The walking plan
itself stays open loop (its LIPM MPC replans from its own prediction):
replanning it from the measured CoM (its ``com_state`` input) was tried and
let the plan follow the robot's errors instead of correcting them (the
robot fell within 3 s). Optionally (``swing_leg_pd``, off by default) a leg
in swing follows the open-loop mode's joint targets instead
(:class:`SwingLegJointPd`); that was a workaround for the MHPC's earlier
position-only swing task and is not needed with the trajectory task. The
MHPC reads the station's state port (the estimator's estimate by default;
ground truth with ``state_source: ground_truth``, as examples/walk_closed.yaml
sets it).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from bruce_drake import ports
from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_CONTACTS
from bruce_drake.systems.mhpc import Mhpc, MhpcController, ReferenceLayout
from bruce_drake.systems.walking.controller import WalkingController


class MhpcWalkingReference(LeafSystem):
    """See the module docstring."""

    def __init__(self, controller: WalkingController, config: Mhpc, touchdown_depth: float = 0.002,
                 difference_step: float = 1e-3):
        super().__init__()
        self.layout = ReferenceLayout(config.horizon_steps)
        self.ns, self.dt = config.horizon_steps, config.horizon_dt
        m = controller._model
        self.mass = m.plant.CalcTotalMass(m.plant.CreateDefaultContext())
        p = m.params
        self._centre_x = 0.5 * (p.toe[0] + p.heel[0])  # sole centre ahead of the sole point
        if not difference_step > 0:
            raise ValueError(f"MhpcWalkingReference: difference_step must be > 0, got {difference_step}")
        self._h = difference_step
        if not touchdown_depth >= 0:
            raise ValueError(f"MhpcWalkingReference: touchdown_depth must be >= 0, got {touchdown_depth}")
        self.touchdown_depth = touchdown_depth
        plan0 = controller.GetOutputPort("plan").Allocate().get_value()
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(plan0))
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
        step = plan.gait.step_at(t)
        if self.touchdown_depth > 0 and step is not None and step.side == side:
            T = step.t_touchdown - step.t_liftoff
            s = min(max((t - step.t_liftoff) / T, 0.0), 1.0)
            d = self.touchdown_depth
            p[2] -= d * s * s
            v[2] -= 2.0 * d * s / T
            a[2] -= 2.0 * d / (T * T)
        return p, v, a, yaw, yaw_rate

    def reference(self, plan, t: float) -> np.ndarray:
        x_d = np.zeros((self.ns + 1, 9))
        contact = np.zeros((self.ns, NUM_CONTACTS))
        for k in range(self.ns + 1):
            c, cd, _, _ = plan.com(t + k * self.dt)
            x_d[k, 0:3], x_d[k, 3:6] = c, self.mass * cd
            if k < self.ns:
                f = plan.contacts(t + k * self.dt)
                contact[k] = [f["r"], f["r"], f["l"], f["l"]]
        yaw, _ = plan.base_yaw(t)
        p, v, a, fy, fyd = zip(*(self.swing(plan, side, t) for side in ("r", "l")))
        return self.layout.pack(x_d, contact, (0.0, 0.0, yaw), np.array(p), np.array(v), np.array(a), fy, fyd)

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self.reference(self._plan.Eval(context), context.get_time()))


class SwingLegJointPd(LeafSystem):
    """The MHPC's command, with each leg the plan says is swinging handed to
    the open-loop mode's command for that leg instead: its leg-IK joint
    targets (relative to the planned base), PD gains and feed-forward -- a
    joint-space swing-foot task. (IK relative to the measured base pose was
    tried and made the paper robot fall: its light body follows the swing
    leg's reaction, and the loop through the base destabilizes.)

    @system{ SwingLegJointPd, @input_port{mhpc_command} @input_port{walk_command}
        @input_port{plan}, @output_port{command} }
    """

    def __init__(self, walker: WalkingController):
        super().__init__()
        n = ports.N
        self._mhpc = self.DeclareVectorInputPort("mhpc_command", 5 * n)
        self._walk = self.DeclareVectorInputPort("walk_command", 5 * n)
        plan0 = walker.GetOutputPort("plan").Allocate().get_value()
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(plan0))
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


def add_closed_loop_walk(builder, robot, model: BruceModel, walker: WalkingController, config: Mhpc,
                         log_period: float = 0.004, swing_leg_pd: bool = False,
                         state_port=None, touchdown_depth: float = 0.002):
    """Adds the walking plan source, the reference adapter and the MHPC;
    returns the MHPC (whose ``command`` the caller connects to the robot)."""
    walker = builder.AddNamedSystem("walking_plan", walker)
    builder.Connect(robot.GetOutputPort(ports.JOINT_STATE), walker.GetInputPort(ports.JOINT_STATE))
    adapter = builder.AddNamedSystem("walking_reference", MhpcWalkingReference(walker, config, touchdown_depth))
    builder.Connect(walker.GetOutputPort("plan"), adapter.GetInputPort("plan"))
    mhpc = builder.AddNamedSystem("controller", MhpcController(model, config))
    builder.Connect(adapter.get_output_port(), mhpc.GetInputPort("reference"))
    builder.Connect(state_port or robot.GetOutputPort(ports.TRUE_STATE), mhpc.GetInputPort("estimated_state"))
    # The run's logs: the plan's diagnostics as well, so that the walk is
    # judged as in open loop (the MHPC's own diagnostics stay 'diagnostics').
    mhpc.walker = walker
    if swing_leg_pd:
        blend = builder.AddNamedSystem("swing_leg_pd", SwingLegJointPd(walker))
        builder.Connect(mhpc.GetOutputPort(ports.COMMAND), blend.GetInputPort("mhpc_command"))
        builder.Connect(walker.GetOutputPort(ports.COMMAND), blend.GetInputPort("walk_command"))
        builder.Connect(walker.GetOutputPort("plan"), blend.GetInputPort("plan"))
        mhpc.command_source = blend
    mhpc.extra_loggers = {"walk_diagnostics": LogVectorOutput(walker.GetOutputPort("diagnostics"), builder,
                                                              log_period)}
    mhpc_plots = mhpc.save_plots

    def summarize_logs(logs, robot_model):
        return walker.summarize_logs({**logs, "diagnostics": logs["walk_diagnostics"]}, robot_model)

    def save_plots(logs, out):
        return mhpc_plots(logs, out) + walker.save_plots({**logs, "diagnostics": logs["walk_diagnostics"]}, out)

    mhpc.summarize_logs, mhpc.save_plots = summarize_logs, save_plots
    return mhpc
