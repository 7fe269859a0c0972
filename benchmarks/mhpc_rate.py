"""Per-tick cost of the MHPC along a simulated push-recovery trajectory.

First a closed-loop push recovery is simulated (SimBruce at 1 ms, MHPC at its
rate; the wall time of that run gives the closed-loop real-time factor),
twice: with the controller solving in-process at the sample instant (no
compute delay), and as the examples run it, solving in its worker process
while the simulation advances by a 1 ms compute delay (Mhpc.compute_delay,
worker_process). The states and references the controller saw are then replayed through a fresh
MhpcQp per backend, tick by tick, timing the whole tick (formulation
included) and its split: dynamics terms (MultibodyPlant calls), assembly
(numpy blocks), update (writing into the QP), solve (OSQP). Prints figures;
asserts nothing about timing.

    python benchmarks/mhpc_rate.py [--backend osqp|mathprog|both] [--duration 2.5] [--no-rtf]
"""

import argparse
import platform
import time

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from bruce_drake import ports
from bruce_drake.config import Sim
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.sides import SideInputs
from bruce_drake.systems.mhpc import DIAG, DIAGNOSTICS, Mhpc, MhpcQp, add_mhpc_side
from bruce_drake.systems.pushes import Push

WORKER = dict(compute_delay=0.002, worker_process=True)  # as examples/push_recovery.yaml runs it


def _add_mhpc(builder, robot, model, config):
    """The standing MHPC side on the robot's true state; (controller, reference)."""
    side = add_mhpc_side(SideInputs(builder, robot, model, robot.GetOutputPort(ports.TRUE_STATE)), config)
    builder.Connect(side.command, robot.GetInputPort(ports.COMMAND))
    return builder.GetSubsystemByName("controller"), builder.GetSubsystemByName("controller_reference")


def simulate(config: Mhpc, duration: float):
    from bruce_drake.systems.sim_bruce import SimBruce

    builder = DiagramBuilder()
    pushes = [Push(time=0.3, duration=0.02, impulse=[0.36, 0, 0]), Push(time=1.3, duration=0.02, impulse=[-0.36, 0, 0])]
    robot = builder.AddNamedSystem("robot", SimBruce(Sim(), pushes))
    model = make_bruce_plant("paper")
    controller, reference = _add_mhpc(builder, robot, model, config)
    period = 1.0 / config.rate_hz
    state_log = builder.AddNamedSystem("state_log", VectorLogSink(ports.NQ_PLANT + ports.NV_PLANT, period))
    builder.Connect(robot.GetOutputPort(ports.TRUE_STATE), state_log.get_input_port())
    ref_log = builder.AddNamedSystem("ref_log", VectorLogSink(controller.ref_layout.size, period))
    builder.Connect(reference.get_output_port(), ref_log.get_input_port())
    diag_log = builder.AddNamedSystem("diag_log", VectorLogSink(len(DIAGNOSTICS), period))
    builder.Connect(controller.GetOutputPort("diagnostics"), diag_log.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    robot.set_standing_state(robot.GetMyMutableContextFromRoot(context))
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    controller.close()
    X = state_log.FindLog(context).data().T
    R = ref_log.FindLog(context).data().T
    D = diag_log.FindLog(context).data()
    return model, X, R, wall, D


def realtime_factors(duration=2.0):
    """Wall-clock and CPU-time real-time factors of standing closed loops: a
    constant command (the robot block alone), the MHPC at 500 and 250 Hz.
    CPU time is this process's, so other load on the machine drops out."""
    from pydrake.systems.primitives import ConstantVectorSource

    from bruce_drake.systems.sim_bruce import SimBruce

    out = {}
    for label, rate, extra in (("robot block alone (constant command)", None, {}), ("MHPC 500 Hz", 500.0, {}),
                               ("MHPC 250 Hz", 250.0, {}), ("MHPC 500 Hz, worker, one-period (2 ms) delay", 500.0, WORKER)):
        builder = DiagramBuilder()
        robot = builder.AddNamedSystem("robot", SimBruce(Sim(), []))
        if rate is None:
            src = builder.AddSystem(ConstantVectorSource(ports.pack_command(robot.model.q_nominal_joints, 0, 0,
                                                                            20.0, 0.5)))
            builder.Connect(src.get_output_port(), robot.GetInputPort(ports.COMMAND))
        else:
            controller, _ = _add_mhpc(builder, robot, make_bruce_plant("paper"), Mhpc(rate_hz=rate, **extra))
        simulator = Simulator(builder.Build())
        context = simulator.get_mutable_context()
        robot.set_standing_state(robot.GetMyMutableContextFromRoot(context))
        simulator.Initialize()
        w0, c0 = time.perf_counter(), time.process_time()
        simulator.AdvanceTo(duration)
        out[label] = (duration / (time.perf_counter() - w0), duration / (time.process_time() - c0))
        if rate is not None:
            controller.close()
    return out


def replay(model, config, X, R):
    qp = MhpcQp(model, config)
    keys = ("time_total", "time_dynamics", "time_assembly", "time_update", "time_solve")
    out = {k: [] for k in keys}
    iters, failures = [], 0
    for x, r in zip(X, R):
        s = qp.solve(x, r)
        for k in keys:
            out[k].append(s[k])
        iters.append(s["iterations"])
        failures += not s["ok"]
    return qp, {k: 1e3 * np.array(v[5:]) for k, v in out.items()}, np.array(iters[5:]), failures


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="both", choices=("osqp", "mathprog", "both"))
    parser.add_argument("--duration", type=float, default=2.5)
    parser.add_argument("--no-rtf", action="store_true", help="skip the real-time-factor runs")
    args = parser.parse_args()
    config = Mhpc()
    model, X, R, wall, D = simulate(config, args.duration)
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"closed loop: push recovery {args.duration:.1f} s simulated in {wall:.2f} s wall, "
          f"real-time factor {args.duration / wall:.2f} (plant 1 ms, MHPC {config.rate_hz:.0f} Hz, "
          f"backend {config.backend}, solved in-process at the sample instant, "
          f"fallbacks {int(D[DIAG['fallback_count'], -1])})")
    tick = 1e3 * D[DIAG["tick_time"], 5:]
    print(f"  in the loop (controller's own diagnostics, includes port evaluation; caches cold between ticks): "
          f"tick median {np.median(tick):.3f}  p99 {np.percentile(tick, 99):.3f}  max {tick.max():.3f} ms")
    _, _, _, wall_w, D_w = simulate(Mhpc(**WORKER), args.duration)
    tick = 1e3 * D_w[DIAG["tick_time"], 5:]
    print(f"closed loop: push recovery, MHPC in its worker process, compute delay "
          f"{1e3 * WORKER['compute_delay']:.0f} ms: {wall_w:.2f} s wall, real-time factor "
          f"{args.duration / wall_w:.2f} (fallbacks {int(D_w[DIAG['fallback_count'], -1])}; worker's tick median "
          f"{np.median(tick):.3f} ms)")
    if not args.no_rtf:
        for label, (wall_rtf, cpu_rtf) in realtime_factors().items():
            print(f"  standing, {label}: real-time factor {wall_rtf:.2f} wall clock, {cpu_rtf:.2f} CPU time"
                  + (" (this process's; the worker's is not counted)" if "worker" in label else ""))
    backends = ("osqp", "mathprog") if args.backend == "both" else (args.backend,)
    for backend in backends:
        cfg = Mhpc(backend=backend)
        qp, t, iters, failures = replay(model, cfg, X, R)
        L = qp.L
        print(f"\nbackend {backend}: {len(X)} ticks replayed, {L.n} variables, N_s {cfg.horizon_steps}, "
              f"dt {cfg.horizon_dt} s, OSQP eps {cfg.osqp.eps_abs:g}, polishing {cfg.osqp.polishing}")
        tot = t["time_total"]
        print(f"  tick [ms] (formulation included): median {np.median(tot):.3f}  p90 {np.percentile(tot, 90):.3f}"
              f"  p99 {np.percentile(tot, 99):.3f}  max {tot.max():.3f}  -> {1e3 / np.median(tot):.0f} Hz median")
        print(f"  OSQP iterations: median {np.median(iters):.0f}  p99 {np.percentile(iters, 99):.0f}  max {iters.max()}"
              f"  failures {failures}")
        split = "  ".join(f"{k[5:]} {np.median(t[k]):.3f}" for k in ("time_dynamics", "time_assembly",
                                                                     "time_update", "time_solve"))
        print(f"  split, median [ms]: {split}")


if __name__ == "__main__":
    main()
