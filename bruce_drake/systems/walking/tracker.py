"""OpenLoopTracker: the walking plan as joint targets for the actuators' PD.

The paper's walking mode: the leg IK gives the joint targets of the plan,
the base placed so that the whole-body CoM of the commanded posture is on
the CoM plan; the commanded joint rates come from the same targets a few ms
ahead (:class:`bruce_drake.systems.walking.whole_body.PlannedMotion`). A
feed-forward torque (on by default) carries the planned motion: the
inverse dynamics of the whole body moving as planned (base, legs), with the
contact forces on the planned stance feet that balance it
(:class:`PlannedContactFeedforward`). Without it the PD has to supply the
torques that a swinging leg's inertia and its reaction through the stance
leg need, and lags by a few mrad: every step lands short of the plan.
Nothing is fed back into the plan; the joint encoders are read only for
the feed-forward's configuration.

@system{ OpenLoopTracker, @input_port{plan} @input_port{joint_state},
    @output_port{command} @output_port{diagnostics} }

``plan``: the planner's :class:`WalkingPlan`. ``command`` (50): the
robot-block command of :mod:`bruce_drake.ports`, held between ticks
(``rate_hz``). ``diagnostics`` (``TRACKER_DIAGNOSTIC_FIELDS``):
``ik_reachable`` (1 when the IK reached both feet' targets).
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from bruce_drake import ports
from bruce_drake.models.description import BruceModel
from bruce_drake.models.joints import NUM_JOINTS
from bruce_drake.models.transmission import Transmission
from bruce_drake.systems.walking.config import WalkingParams
from bruce_drake.systems.walking.planner import WalkingPlan
from bruce_drake.systems.walking.whole_body import PlannedContactFeedforward, PlannedMotion

N = NUM_JOINTS
TRACKER_DIAGNOSTIC_FIELDS = {"ik_reachable": slice(0, 1)}
TRACKER_DIAGNOSTIC_SIZE = 1


class OpenLoopTracker(LeafSystem):
    """See the module docstring. ``initial_plan``: the plan the walk starts
    from (the planner's), for the command held before the first tick."""

    def __init__(self, model: BruceModel, params: WalkingParams, initial_plan: WalkingPlan,
                 transmission: Transmission | None = None):
        super().__init__()
        self._model = model
        self.params = params
        self._motion = PlannedMotion(model)
        self._feedforward = PlannedContactFeedforward(model, transmission) if params.feedforward else None
        q0 = model.q_nominal_joints.copy()
        command0, diag0 = self.tick(initial_plan, 0.0, q0, q0)
        self._plan = self.DeclareAbstractInputPort("plan", AbstractValue.Make(initial_plan))
        self._joint_state = self.DeclareVectorInputPort(ports.JOINT_STATE, 2 * N)
        self._cmd_index = self.DeclareDiscreteState(command0)
        self._diag_index = self.DeclareDiscreteState(diag0)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / params.rate_hz, 0.0, self._update)
        self.DeclareForcedDiscreteUpdateEvent(self._update)  # one tick on demand (tests, tools)
        self.DeclareStateOutputPort(ports.COMMAND, self._cmd_index)
        self.DeclareStateOutputPort("diagnostics", self._diag_index)

    def tick(self, plan: WalkingPlan, t: float, q_prev, q_meas):
        """Command and diagnostics at t (a function of its arguments).
        ``q_prev``: the last commanded joint targets (the IK's guess);
        ``q_meas``: the measured joint angles (the feed-forward's configuration)."""
        p = self.params
        q_des, v_des, vd_des, X_WB, V_WB, A_WB, feet, reachable = self._motion.motion(plan, t, q_prev)
        tau = np.zeros(N)
        if self._feedforward is not None and np.all(np.isfinite(q_meas)):
            contact = plan.contacts(t)
            _, _, a, zmp = plan.com(t)
            if p.feedforward_dynamics:
                tau = self._feedforward.dynamic_torques(q_meas, v_des, vd_des, X_WB, V_WB, A_WB, feet, contact,
                                                        zmp, a)
            else:
                tau = self._feedforward.torques(q_meas, plan.base_yaw(t)[0], feet, contact, zmp, a)
        diag = np.zeros(TRACKER_DIAGNOSTIC_SIZE)
        diag[TRACKER_DIAGNOSTIC_FIELDS["ik_reachable"]] = float(reachable)
        return ports.pack_command(q_des, v_des, tau, p.kp, p.kd), diag

    def _update(self, context, discrete_state):
        q_prev = context.get_discrete_state(self._cmd_index).get_value()[ports.Q_DES]
        q_meas = self._joint_state.Eval(context)[:N]
        command, diag = self.tick(self._plan.Eval(context), context.get_time(), q_prev, q_meas)
        discrete_state.get_mutable_vector(self._cmd_index).SetFromVector(command)
        discrete_state.get_mutable_vector(self._diag_index).SetFromVector(diag)
