"""Cost of the walking systems (prints figures; asserts nothing).

  python benchmarks/walking_rate.py [--variant paper] [--ticks 2000]

Times (1) the planner's tick: with an MPC replan (formulation of references
and support rows, the OSQP workspace set up and solved) and without, and (2)
the open-loop tracker's tick (IK at three instants, CoM offset,
planned-contact feed-forward), by stepping the WalkingPlanner and the
OpenLoopTracker alone with fixed inputs. In ms, as the mean and the 95th
percentile. Closed loop runs the planner and the MHPC (benchmarks/mhpc_rate.py),
not the tracker.
"""

import argparse
import time

import numpy as np

from bruce_drake import ports
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.systems.walking.config import WalkingParams
from bruce_drake.systems.walking.planner import WalkingPlanner
from bruce_drake.systems.walking.tracker import OpenLoopTracker


def _summary(name, v):
    v = np.array(v)
    print(f"{name:30s} {len(v):5d} ticks  mean {v.mean():6.2f} ms  p95 {np.percentile(v, 95):6.2f} ms")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--variant", default="paper")
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    model = make_bruce_plant(args.variant)
    planner = WalkingPlanner(model, WalkingParams(walk_duration=10.0))
    tracker = OpenLoopTracker(model, planner.params, planner.initial_plan)
    p_ctx, t_ctx = planner.CreateDefaultContext(), tracker.CreateDefaultContext()
    tracker.GetInputPort(ports.JOINT_STATE).FixValue(t_ctx, np.r_[model.q_nominal_joints, np.zeros(10)])
    plan_port = planner.GetOutputPort("plan")
    period = 1.0 / planner.params.rate_hz
    replan, hold, track = [], [], []
    for k in range(1, args.ticks + 1):
        t = k * period
        p_ctx.SetTime(t)
        t_ctx.SetTime(t)
        held = p_ctx.get_abstract_state(0).get_value()
        t0 = time.perf_counter()
        plan = plan_port.Eval(p_ctx)
        planner.CalcForcedUnrestrictedUpdate(p_ctx, p_ctx.get_mutable_state())
        (replan if plan.solution.t0 != held.solution.t0 else hold).append(1e3 * (time.perf_counter() - t0))
        tracker.GetInputPort("plan").FixValue(t_ctx, plan)
        t0 = time.perf_counter()
        tracker.CalcForcedDiscreteVariableUpdate(t_ctx, t_ctx.get_mutable_state().get_mutable_discrete_state())
        track.append(1e3 * (time.perf_counter() - t0))
    _summary("planner tick with an MPC replan", replan)
    _summary("planner tick without a replan", hold)
    _summary("open-loop tracker tick", track)
    mpc = planner.mpc
    print(f"MPC: N = {mpc.N} samples of {mpc.dt} s, {4 * mpc.N} variables; "
          f"last solve {1e3 * plan_port.Eval(p_ctx).solution.solve_time_s:.2f} ms")
    print(f"walking rate {planner.params.rate_hz:.0f} Hz: budget {1e3 * period:.1f} ms per tick")


if __name__ == "__main__":
    main()
