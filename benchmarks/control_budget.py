"""Per-tick cost of each behaviour's controller side against its period (prints figures; asserts nothing).

  python benchmarks/control_budget.py [--only NAME ...] [--repeats 1]

For each behaviour a shortened example is first simulated in closed loop
(the station as ``bruce-drake run`` builds it, every robot output logged at
the simulator's time step). Then the controller side alone is rebuilt --
the estimator, the behaviour's planner, references, anchors and MHPC, its
loggers: everything of the station except the robot block -- on a stand-in
robot block that plays the logged robot outputs back (Drake
TrajectorySources, zero-order hold: the value logged at t is the value the
controller side read at t). The replay is advanced one controller period at
a time and each period's wall time is the tick's cost: all the events of the
side in that period (estimator ticks and IMU reads, planner, MHPC, anchor).
A side whose MHPC solves in its worker process (``worker_process``) is
timed as it runs, the wait for the worker included.

Every figure is printed as median / p99 / max in ms, as a fraction of the
behaviour's period, and as a ratio to the standing MHPC's median measured
in the same run (the machine's speed drifts 2-3x; compare ratios). The
standing reference is replayed again after every replay of a behaviour,
each replay's ratio is to the mean of the two standing medians measured on
either side of it (a machine whose speed changes during the run moves both
alike), and with ``--repeats`` a behaviour's ratio is the median of its
replays'. Beside the
wall time, the tick's CPU time (the main thread's, ``time.thread_time``:
what the side computes, without the time the scheduler gave to other
processes; a worker process's solve is not in it) and its ratio to the
standing CPU median.
"""

import argparse
import dataclasses
import os
import time
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from bruce_drake import ports
from bruce_drake.config import Sim, Walk, controller_model_config, load_scenario
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.sides import SideInputs
from bruce_drake.station import CONTROLLER_FACTORIES, add_estimator, build_station, state_port
from bruce_drake.systems.sim_bruce import resolve_params

# The outputs of the robot block a controller side may read.
REPLAYED = (ports.JOINT_STATE, ports.IMU, ports.CONTACTS, ports.TRUE_STATE)
WALK_SHORT = ["controller.walk_duration=1.68", "duration=2.6"]  # six steps of 0.28 s after 0.6 s standing


@dataclass
class Behaviour:
    name: str
    example: str
    overrides: list[str] = field(default_factory=list)


BEHAVIOURS = (
    Behaviour("standing MHPC (reference)", "examples/push_recovery.yaml",
              ["pushes=[]", "duration=2.0", "controller.compute_delay=0.0", "controller.worker_process=false"]),
    Behaviour("push recovery (worker)", "examples/push_recovery.yaml",
              ["duration=2.0"]),
    Behaviour("push recovery 1 kHz (worker)", "examples/push_recovery_1khz.yaml",
              ["duration=2.0"]),
    Behaviour("walk closed, forward", "examples/walk_closed.yaml", WALK_SHORT),
    Behaviour("walk closed, turn", "examples/walk_closed_turn.yaml", WALK_SHORT),
    Behaviour("walk closed, side", "examples/walk_closed_side.yaml", WALK_SHORT),
    Behaviour("walk open loop", "examples/walk.yaml", WALK_SHORT),
    Behaviour("jump", "examples/jump.yaml", []),
    Behaviour("seesaw", "examples/seesaw.yaml", ["duration=2.0"]),
)


def controller_period(scenario) -> float:
    """The period of the side's main tick [s]: the MHPC's in closed-loop walking."""
    c = scenario.controller
    if isinstance(c, Walk) and c.mode == "closed_loop":
        return 1.0 / c.mhpc.rate_hz
    return 1.0 / c.rate_hz


def record(scenario) -> dict:
    """Simulates the scenario's station; every robot output at every simulator step."""
    scenario = dataclasses.replace(scenario, outputs=dataclasses.replace(
        scenario.outputs, log_period=scenario.robot.time_step, recording=False, plots=False))
    station = build_station(scenario)
    try:
        simulator = Simulator(station.diagram)
        context = simulator.get_mutable_context()
        station.set_initial_state(context)
        simulator.Initialize()
        t0 = time.perf_counter()
        simulator.AdvanceTo(scenario.duration)
        wall = time.perf_counter() - t0
        logs = {name: station.loggers[name].FindLog(context) for name in REPLAYED}
        return {"wall": wall, "logs": {n: (log.sample_times().copy(), log.data().copy()) for n, log in logs.items()}}
    finally:
        station.close()


class ReplayRobot(Diagram):
    """A stand-in robot block: the logged outputs, by the contract's port names."""

    def __init__(self, logs: dict):
        super().__init__()
        builder = DiagramBuilder()
        for name, (t, data) in logs.items():
            source = builder.AddNamedSystem(name, TrajectorySource(PiecewisePolynomial.ZeroOrderHold(t, data)))
            builder.ExportOutput(source.get_output_port(), name)
        builder.BuildInto(self)


def replay(scenario, logs: dict, period: float) -> tuple[np.ndarray, np.ndarray]:
    """The wall time and the main thread's CPU time [s] of each controller
    period of the side alone on the logged robot outputs."""
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("robot", ReplayRobot(logs))
    model = make_bruce_plant(resolve_params(controller_model_config(scenario)))
    estimator = add_estimator(builder, scenario, robot, model)
    state = state_port(scenario, robot, estimator)
    inputs = SideInputs(builder, robot, model, state, scenario.state_source, scenario.outputs.log_period)
    side = CONTROLLER_FACTORIES[type(scenario.controller)](inputs, scenario.controller)
    diagram = builder.Build()
    try:
        simulator = Simulator(diagram)
        simulator.Initialize()
        end = logs[ports.JOINT_STATE][0][-1]
        n = int(end / period)
        wall, cpu = np.zeros(n), np.zeros(n)
        for k in range(1, n + 1):
            t0, c0 = time.perf_counter(), time.thread_time()
            simulator.AdvanceTo(k * period)
            wall[k - 1], cpu[k - 1] = time.perf_counter() - t0, time.thread_time() - c0
        return wall[5:], cpu[5:]  # the first ticks warm caches (and the worker's first reply)
    finally:
        for close in side.close:
            close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", help="behaviours whose name contains one of these words "
                                                  "(the standing reference always runs)")
    parser.add_argument("--repeats", type=int, default=1, help="replays per behaviour, each between two of the "
                                                                   "standing reference (ticks pooled, ratios: median)")
    args = parser.parse_args()
    chosen = [b for i, b in enumerate(BEHAVIOURS)
              if i == 0 or not args.only or any(w in b.name for w in args.only)]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; ticks are wall time per controller "
          "period of the side alone on a logged closed-loop run")

    reference = chosen[0]
    ref_scenario = load_scenario(reference.example, reference.overrides)
    ref_period = controller_period(ref_scenario)
    ref_rec = record(ref_scenario)

    def standing():
        return replay(ref_scenario, ref_rec["logs"], ref_period)

    # The standing reference before the first behaviour, then after every
    # replay of a behaviour: each replay's ratio is to the mean of the
    # standing medians on either side of it, and a behaviour's ratio is the
    # median over its replays (the machine's speed drifts within minutes).
    refs = [standing()]
    rows = []
    for b in chosen[1:]:
        scenario = load_scenario(b.example, b.overrides)
        assert isinstance(scenario.robot, Sim)
        period = controller_period(scenario)
        rec = record(scenario)
        walls, cpus, ratios = [], [], []
        for _ in range(args.repeats):
            wall, cpu = replay(scenario, rec["logs"], period)
            refs.append(standing())
            (w0, c0), (w1, c1) = refs[-2:]
            ratios.append((np.median(wall) / np.mean([np.median(w0), np.median(w1)]),
                           np.median(cpu) / np.mean([np.median(c0), np.median(c1)])))
            walls.append(wall)
            cpus.append(cpu)
        ratio_wall, ratio_cpu = np.median(ratios, axis=0)
        rows.append((b, period, np.concatenate(walls), np.concatenate(cpus), scenario.duration / rec["wall"],
                     ratio_wall, ratio_cpu))
    ref_wall, ref_cpu = np.concatenate([w for w, _ in refs]), np.concatenate([c for _, c in refs])
    rows.insert(0, (reference, ref_period, ref_wall, ref_cpu, ref_scenario.duration / ref_rec["wall"], 1.0, 1.0))
    print(f"\n{'behaviour':28s} {'period':>7s} {'median':>7s} {'p99':>7s} {'max':>7s}   "
          f"{'median':>6s} {'p99':>6s} {'max':>6s}   {'median /':>9s}   {'CPU':>6s} {'CPU':>6s} {'median /':>9s}"
          f"  {'closed loop':>11s}")
    print(f"{'':28s} {'[ms]':>7s} {'[ms]':>7s} {'[ms]':>7s} {'[ms]':>7s}   {'(fraction of period)':>20s}   "
          f"{'standing':>9s}   {'median':>6s} {'p99':>6s} {'standing':>9s}  {'RTF':>11s}")
    for b, period, wall, cpu, rtf, ratio_wall, ratio_cpu in rows:
        med, p99, mx = np.median(wall), np.percentile(wall, 99), wall.max()
        print(f"{b.name:28s} {1e3 * period:7.2f} {1e3 * med:7.3f} {1e3 * p99:7.3f} {1e3 * mx:7.2f}   "
              f"{med / period:6.2f} {p99 / period:6.2f} {mx / period:6.2f}   {ratio_wall:9.2f}   "
              f"{1e3 * np.median(cpu):6.3f} {1e3 * np.percentile(cpu, 99):6.3f} {ratio_cpu:9.2f}  {rtf:11.2f}")
    meds = ", ".join(f"{1e3 * np.median(w):.3f}" for w, _ in refs)
    print(f"\n(reference: the standing MHPC tick, replayed before the first replay of a behaviour and after each, "
          f"medians {meds} ms in this run; a ratio is the median over a behaviour's replays of its median over the "
          "mean of the standing medians on either side; CPU: the main thread's CPU time per tick [ms]; "
          "'closed loop RTF': the recording run's real-time factor, robot block included)")


if __name__ == "__main__":
    main()
