"""Cost of the walking controller (prints figures; asserts nothing).

  python benchmarks/walking_rate.py [--variant paper] [--ticks 2000]

Times (1) one LIPM MPC replan (formulation of references and support rows
plus the OSQP solve) over a walk, and (2) one controller tick without a
replan (IK at three instants, CoM offset, planned-contact feed-forward), by
stepping the WalkingController alone with fixed inputs. Both in ms, as the
mean and the 95th percentile.
"""

import argparse
import time

import numpy as np

from bruce_drake import ports
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.systems.walking.controller import WalkingController, WalkingParams


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--variant", default="paper")
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    model = make_bruce_plant(args.variant)
    c = WalkingController(model, WalkingParams(walk_duration=10.0))
    ctx = c.CreateDefaultContext()
    c.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.r_[model.q_nominal_joints, np.zeros(10)])
    period = 1.0 / c.params.rate_hz
    replan, tick = [], []
    for k in range(1, args.ticks + 1):
        t = k * period
        ctx.SetTime(t)
        plan = c.GetOutputPort("plan").Eval(ctx)
        t0 = time.perf_counter()
        c.CalcForcedUnrestrictedUpdate(ctx, ctx.get_mutable_state())
        dt = 1e3 * (time.perf_counter() - t0)
        (replan if c.GetOutputPort("plan").Eval(ctx) is not plan else tick).append(dt)
    mpc = [1e3 * c.GetOutputPort("plan").Eval(ctx).solution.solve_time_s]
    for name, v in (("tick with an MPC replan", replan), ("tick without a replan", tick)):
        v = np.array(v)
        print(f"{name:26s} {len(v):5d} ticks  mean {v.mean():6.2f} ms  p95 {np.percentile(v, 95):6.2f} ms")
    print(f"MPC: N = {c.mpc.N} samples of {c.mpc.dt} s, {4 * c.mpc.N} variables; last solve {mpc[0]:.2f} ms")
    print(f"controller rate {c.params.rate_hz:.0f} Hz: budget {1e3 * period:.1f} ms per tick")


if __name__ == "__main__":
    main()
