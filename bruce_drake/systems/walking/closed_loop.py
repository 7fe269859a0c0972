"""Closed-loop walking: the MHPC tracks the walking plan.

:class:`MhpcWalkingReference` turns the WalkingController's ``plan`` into
the MHPC's ``reference`` vector (:class:`bruce_drake.systems.mhpc.ReferenceLayout`):
per horizon step k = 0 .. N_s the planned CoM and linear momentum m c' at
t + k dt (angular momentum zero), the planned contact schedule at t + k dt,
the base upright at the planned yaw, and the planned sole-centre positions
of both feet (the MHPC's swing-foot task uses the swinging one).

@system{ MhpcWalkingReference, @input_port{plan}, @output_port{reference} }

:func:`add_closed_loop_walk` wires WalkingController -> MhpcWalkingReference
-> MhpcController; the MHPC's command drives the robot. Optionally
(``swing_leg_pd``, off by default) a leg in swing follows the open-loop
mode's joint targets instead (:class:`SwingLegJointPd`): the MHPC's own
swing-foot task (a position PD without velocity reference) lets the feet
land 2-3 cm off, but handing the swing leg to the joint PD made the 2 m
walk worse overall (CoM tracking 2 cm RMS, body tilt up to 10 deg). The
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

    def __init__(self, controller: WalkingController, config: Mhpc, swing_lead: float | None = None):
        super().__init__()
        self.layout = ReferenceLayout(config.horizon_steps)
        self.ns, self.dt = config.horizon_steps, config.horizon_dt
        m = controller._model
        self.mass = m.plant.CalcTotalMass(m.plant.CreateDefaultContext())
        p = m.params
        self._centre_x = 0.5 * (p.toe[0] + p.heel[0])  # sole centre ahead of the sole point
        # The MHPC's swing task is a PD on position only; on a target moving at
        # v it lags by (kd / kp) v. Giving it the target that far ahead in
        # time cancels that lag (the target still ends on the footstep).
        g = config.gains
        self.swing_lead = g.swing_foot_kd / g.swing_foot_kp if swing_lead is None else swing_lead
        plan0 = controller.GetOutputPort("plan").Allocate().get_value()
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(plan0))
        self.DeclareVectorOutputPort("reference", self.layout.size, self._calc)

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
        feet = []
        for side in ("r", "l"):
            pose, _ = plan.foot(side, t + self.swing_lead)
            feet.append(pose[:3] + self._centre_x * np.array([np.cos(pose[3]), np.sin(pose[3]), 0.0]))
        return self.layout.pack(x_d, contact, (0.0, 0.0, yaw), np.array(feet))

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
                         state_port=None):
    """Adds the walking plan source, the reference adapter and the MHPC;
    returns the MHPC (whose ``command`` the caller connects to the robot)."""
    walker = builder.AddNamedSystem("walking_plan", walker)
    builder.Connect(robot.GetOutputPort(ports.JOINT_STATE), walker.GetInputPort(ports.JOINT_STATE))
    adapter = builder.AddNamedSystem("walking_reference", MhpcWalkingReference(walker, config))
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
