"""Real-time factor of the simulated robot (prints figures; asserts nothing).

  python benchmarks/sim_rate.py [--duration 10] [--variant paper]

Measures (1) the SimBruce block alone, holding a fixed joint PD command, and
(2) the whole stand scenario (baseline controller, logging, no recording),
each as simulated seconds per wall-clock second, plus the plant step alone
for reference.
"""

import argparse
import time

import numpy as np
from pydrake.systems.analysis import Simulator

from bruce_drake import ports
from bruce_drake.config import ModelConfig, Sim, load_scenario
from bruce_drake.run import run_scenario
from bruce_drake.systems.sim_bruce import SimBruce


def robot_block_rate(duration: float, variant: str, time_step: float) -> float:
    robot = SimBruce(Sim(time_step=time_step, model=ModelConfig(params=variant)))
    ctx = robot.CreateDefaultContext()
    robot.set_standing_state(ctx)
    m = robot.model
    robot.GetInputPort(ports.COMMAND).FixValue(ctx, ports.pack_command(m.q_nominal_joints, 0, 0, 40, 0.8))
    sim = Simulator(robot, ctx)
    sim.AdvanceTo(0.1)
    t0 = time.perf_counter()
    sim.AdvanceTo(0.1 + duration)
    return duration / (time.perf_counter() - t0)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--variant", default="paper")
    args = parser.parse_args()
    for dt in (0.001, 0.002):
        rtf = robot_block_rate(args.duration, args.variant, dt)
        print(f"SimBruce alone, time_step {dt * 1e3:.0f} ms: real-time factor {rtf:5.2f}x "
              f"({1e3 * dt / rtf:.3f} ms wall per step)")
    scenario = load_scenario("examples/stand.yaml", [f"duration={args.duration}", "outputs.recording=false",
                                                     "outputs.plots=false", f"robot.model.params={args.variant}"])
    summary = run_scenario(scenario, None, progress=False)
    print(f"stand scenario (impedance controller at {scenario.controller.rate_hz:.0f} Hz, logging): "
          f"real-time factor {summary['realtime_factor']:5.2f}x, fell={summary['fell']}")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
