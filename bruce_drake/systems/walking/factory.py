"""Builds the WalkingController from the scenario's ``Walk`` config."""

from bruce_drake.models.description import BruceModel
from bruce_drake.systems.walking.controller import WalkingController, WalkingParams
from bruce_drake.systems.walking.gait import GaitTiming, StepLimits


def whole_body_cop_passes(c) -> int:
    """As configured; unset, 1 in open loop and 0 in closed loop."""
    if c.whole_body_cop_passes is not None:
        return int(c.whole_body_cop_passes)
    return 1 if c.mode == "open_loop" else 0


def walking_params(c) -> WalkingParams:
    """WalkingParams from a :class:`bruce_drake.config.Walk`."""
    timing = GaitTiming(c.start_time, c.swing_duration, c.double_support_duration, c.mpc_dt)
    limits = StepLimits(max_step_length=c.max_step_length, min_width=c.min_step_width,
                        max_width=c.max_step_width, max_turn=c.max_turn_per_step)
    return WalkingParams(velocity=tuple(c.velocity), walk_duration=c.walk_duration, timing=timing, limits=limits,
                         step_width=c.step_width, swing_apex=c.swing_apex, com_height=c.com_height,
                         mpc_horizon=c.mpc_horizon, zmp_margin=c.zmp_margin, kp=c.kp, kd=c.kd,
                         feedforward=c.feedforward, feedforward_dynamics=c.feedforward_dynamics,
                         whole_body_cop_passes=whole_body_cop_passes(c),
                         rate_hz=c.rate_hz)


def make_walking_controller(c, model: BruceModel) -> WalkingController:
    """The open-loop controller; closed loop is assembled by
    :func:`bruce_drake.systems.walking.closed_loop.add_closed_loop_walk`."""
    if c.mode != "open_loop":
        raise ValueError(f"make_walking_controller: mode '{c.mode}' is built by add_closed_loop_walk")
    return WalkingController(model, walking_params(c))
