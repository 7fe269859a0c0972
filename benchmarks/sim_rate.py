"""Real-time factor of the simulated robot (prints figures; asserts nothing).

  python benchmarks/sim_rate.py [--duration 10] [--variant paper]

Measures (1) the SimBruce block alone, holding a fixed joint PD command,
beside a bare MultibodyPlant of the same model and time step (the physics
floor, measured in alternating chunks with it: see examples_rtf.py), and
(2) the whole stand scenario (baseline controller, logging, no recording),
each as simulated seconds per wall-clock second.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

from bruce_drake.config import ModelConfig, Sim, load_scenario
from bruce_drake.run import run_scenario

sys.path.insert(0, str(Path(__file__).resolve().parent))
from examples_rtf import robot_and_plant_rtf  # noqa: E402


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--variant", default="paper")
    args = parser.parse_args()
    for dt in (0.001, 0.002):
        robot, plant, ratio = robot_and_plant_rtf(Sim(time_step=dt, model=ModelConfig(params=args.variant)), [],
                                                  args.duration)
        print(f"SimBruce alone, time_step {dt * 1e3:.0f} ms: real-time factor {robot:5.2f}x "
              f"({1e3 * dt / robot:.3f} ms wall per step); bare plant {plant:5.2f}x; robot/plant {ratio:.2f}")
    scenario = load_scenario("examples/stand.yaml", [f"duration={args.duration}", "outputs.recording=false",
                                                     "outputs.plots=false", f"robot.model.params={args.variant}"])
    summary = run_scenario(scenario, None, progress=False)
    print(f"stand scenario (impedance controller at {scenario.controller.rate_hz:.0f} Hz, logging): "
          f"real-time factor {summary['realtime_factor']:5.2f}x, fell={summary['fell']}")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
