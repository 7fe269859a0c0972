"""BRUCE-CAN cycle cost and the hardware diagram in real time (figures printed, never asserted).

1. One 10-actuator driver cycle on python-can's virtual bus: map the command
   to motor space, encode SYNC + 10 JOINT_CMD, send, receive and decode
   10 JOINT_STATE + 2 IMU frames, map back to joint space. The replies come
   from a minimal responder (pre-encoded frames for the cycle's seq) in the
   driver's service hook; its own time is measured and reported apart, so
   "host" is what the driver costs on the robot.
2. The hardware diagram (BruceHardware in-process, the emulator with a
   SimBruce behind it, a constant standing command) at 500 Hz in real time
   for 10 s on the monotonic clock: achieved rate and skipped ticks. The
   emulator's physics runs in the same process and thread, so this is a
   pessimistic figure for the robot, where the physics is the robot.

Usage: python benchmarks/can_cycle.py [--cycles 5000] [--seconds 10] [--rate 500]
"""

import argparse
import os
import sys
import textwrap
import time
from pathlib import Path

import can
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bruce_drake import ports  # noqa: E402
from bruce_drake.hardware import protocol as P  # noqa: E402
from bruce_drake.hardware.driver import BruceCanDriver, DriverSettings, DriverState  # noqa: E402
from bruce_drake.hardware.transport import ALL_BUS_NODES, CanTransport, open_bus  # noqa: E402

Q = np.array([0.0, 0.0, 0.45, -0.9, 0.45] * 2)


class Responder:
    """Answers each cycle with pre-encoded replies (seq 0..15): nearly free."""

    def __init__(self, bus, p):
        self.bus = bus
        self.replies = {}

        for seq in range(P.SEQ_MODULUS):
            frames = [P.encode_joint_state(n, P.JointState(P.Mode.IMPEDANCE, seq, float(p[n - 1]), 0.0, 0.1, P.Fault.NONE))
                      for n in P.ACTUATOR_NODES]
            frames += [P.encode_imu_accel(P.ImuAccel((0.0, 0.0, 9.81), (True,) * 4, True, 0, seq)),
                       P.encode_imu_gyro(P.ImuGyro((0.0, 0.0, 0.0), 30.0, 0, seq)),
                       P.encode_imu_meta(P.ImuMeta(2, P.ImuFlag.NONE, 0, seq))]
            self.replies[seq] = [can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False)
                                 for f in frames]
        self.elapsed = []
        self._held = {}

    def __call__(self):
        t0 = time.perf_counter()
        seq = None
        config = []
        while (msg := self.bus.recv(0.0)) is not None:
            if msg.arbitration_id == P.SYNC_ID:
                seq = msg.data[0]
            elif P.CONFIG_WRITE_BASE < msg.arbitration_id <= P.CONFIG_WRITE_BASE + 10:
                config.append(msg)  # the registers before ENABLE: held as written
        for msg in config:
            node, w = msg.arbitration_id - P.CONFIG_WRITE_BASE, P.decode_config_write(msg.data)
            self._held[(node, w.register)] = w.value if not w.read_only else self._held.get((node, w.register), 0.0)
            f = P.encode_config_reply(node, P.ConfigReply(w.register, P.ConfigResult.OK, self._held[(node, w.register)]))
            self.bus.send(can.Message(arbitration_id=f.arbitration_id, data=f.data, is_extended_id=False))
        if seq is None:
            return
        for m in self.replies[seq]:
            self.bus.send(m)
        self.elapsed.append(time.perf_counter() - t0)


def bench_cycle(cycles: int) -> None:
    host = open_bus("virtual", "bench_cycle")
    device = open_bus("virtual", "bench_cycle")
    settings = DriverSettings(start_guard_s=0.0, max_reply_age_s=1.0, command_timeout_s=1.0)
    from bruce_drake.models.transmission import Transmission

    responder = Responder(device, Transmission().joint_to_motor_position(Q))
    driver = BruceCanDriver(CanTransport([host], {n: 0 for n in ALL_BUS_NODES}), settings, service=responder)
    command = ports.pack_command(Q, 0.0, 0.5, 40.0, 1.0)
    driver.cycle()
    driver.cycle()
    driver.enable()
    total = []
    for _ in range(cycles):
        t0 = time.perf_counter()
        driver.set_command(command)
        driver.cycle()
        total.append(time.perf_counter() - t0)
    assert driver.state == DriverState.ENABLED, driver.damp_reason
    c = driver.counters
    resp = responder.elapsed[-cycles:]
    host_only = [a - b for a, b in zip(total, resp)]
    ms = lambda xs, q: 1e3 * float(np.quantile(xs, q))  # noqa: E731
    print(f"CAN cycle, 10 actuators + sense board, virtual bus, {cycles} cycles "
          f"(missing {c.missing}, stale {c.stale}, rejected {c.rejected}):")
    print(f"  host (map, encode, send, receive, decode, map): median {ms(host_only, 0.5):.3f} ms, "
          f"p90 {ms(host_only, 0.9):.3f} ms, p99 {ms(host_only, 0.99):.3f} ms  (goal: median <= 0.3 ms)")
    print(f"  with the responder:                          median {ms(total, 0.5):.3f} ms, "
          f"p99 {ms(total, 0.99):.3f} ms")
    driver.close()
    device.shutdown()


def bench_realtime(seconds: float, rate: float, physics_kind: str) -> None:
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from bruce_drake.config import CanBus, Hardware, HardwareEmulator
    from bruce_drake.hardware.bruce_hardware import BruceHardware
    from bruce_drake.hardware.emulator import HeldPhysics, PlantPhysics
    from bruce_drake.hardware.realtime import run_realtime

    hw = Hardware(buses=[CanBus(interface="virtual", channel="bench_rt")], rate_hz=rate, clock="monotonic",
                  auto_enable=True, start_guard_s=0.1, emulator=HardwareEmulator(enabled=True))
    if physics_kind == "plant":
        physics = PlantPhysics(hw.emulator.sim)
        q0 = physics.robot.model.q_nominal_joints
    else:
        q0 = Q
        physics = HeldPhysics(q0)
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("robot", BruceHardware(hw, emulator_physics=physics))
    src = builder.AddNamedSystem("command", ConstantVectorSource(ports.pack_command(q0, 0.0, 0.0, 40.0, 1.0)))
    builder.Connect(src.get_output_port(), robot.GetInputPort(ports.COMMAND))
    simulator = Simulator(builder.Build())
    stats = run_realtime(simulator, rate, seconds)
    status = robot.driver_system.last_status
    c = status.counters
    what = "SimBruce physics" if physics_kind == "plant" else "held-pose physics"
    print(f"hardware diagram at {rate:g} Hz against the emulator ({what}), {seconds:g} s real time: {stats}")
    print(f"  driver {status.state.name}{' (' + status.damp_reason + ')' if status.damp_reason else ''}; "
          f"cycles {c.cycles}, missing replies {c.missing}, stale {c.stale}, rejected {c.rejected}; "
          + (f"emulated plant at t = {physics.context.get_time():.3f} s" if physics_kind == "plant" else ""))
    robot.close()


# --- 3. the three processes ----------------------------------------------------------------

def _bench_config(path: Path, rate: float, physics: str, url: str, tag: str, priority: int = 0) -> dict:
    """A bench scenario as examples/robot/bench.yaml, on private channels and groups."""
    pid = os.getpid()
    ch = {k: f"{k}_B{pid}_{tag}" for k in ("CMD", "STATUS", "OPERATOR")}
    path.write_text(textwrap.dedent(f"""\
        name: bench_processes
        robot: !Hardware
          mode: lcm
          lcm_url: "{url}"
          command_channel: {ch["CMD"]}
          status_channel: {ch["STATUS"]}
          operator_channel: {ch["OPERATOR"]}
          buses:
            - {{interface: udp_multicast, channel: "239.74.{pid % 250}.{201 + len(tag) % 50}:{21000 + pid % 20000}"}}
          rate_hz: {rate}
          # as tests/test_hw_bench.py: above a loaded machine's jitter
          reply_deadline_s: {0.75 / rate:.6f}
          max_reply_age_s: 0.030
          command_timeout_s: 0.060
          kp_register: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
          kd_register: [0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
          emulator: {{physics: {physics}}}
        {"  realtime_priority: " + str(priority) if priority else ""}
        controller: !Impedance {{kp: 40.0, kd: 0.8}}
        duration: 600.0
        outputs: {{recording: false, plots: false}}
    """))
    return ch


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far (/proc, Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wake_reference(seconds: float, rate: float, priority: int) -> str:
    """The machine's own floor, measured now: a lone loop at ``rate`` (this process, at
    ``priority``) that only sleeps to each tick; the share of ticks woken more than half a
    period late."""
    import subprocess

    code = (
        "import os, sys, time\n"
        + (f"os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({priority}))\n" if priority else "")
        +
        f"P = 1.0 / {rate}; n = int({seconds} * {rate}); t0 = time.monotonic(); late = 0\n"
        "for k in range(1, n):\n"
        "    d = t0 + k * P - time.monotonic()\n"
        "    if d > 0: time.sleep(d)\n"
        "    late += time.monotonic() - (t0 + k * P) > 0.5 * P\n"
        "print(100.0 * late / n)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=seconds + 30)
    return f"{float(out.stdout.split()[-1]):.2f} %"


def bench_processes(seconds: float, rate: float, physics: str, profile: str = "", priority: int = 0) -> None:
    """Emulator, driver and diagram as three processes (udpm LCM ttl=0, udp_multicast CAN on the
    loopback), ENABLED, for ``seconds``: status rate, late cycles (a status more than 1.5 periods
    after the one before), ticks the driver skipped, and each process's CPU per cycle."""
    import signal
    import subprocess
    import tempfile

    import lcm

    from bruce_drake.hardware.lcmtypes import lcmt_bruce_status
    from bruce_drake.hardware.operator import request

    url = "udpm://239.255.76.67:7667?ttl=0"
    tmp = Path(tempfile.mkdtemp(prefix="bench_processes_"))
    cfg = tmp / "bench.yaml"
    ch = _bench_config(cfg, rate, physics, url, physics, priority)
    cli = [sys.executable, "-m", "bruce_drake.cli"]
    procs = {}
    statuses: list = []
    lc = lcm.LCM(url)
    lc.subscribe(ch["STATUS"], lambda c, d: statuses.append(lcmt_bruce_status.decode(d)))

    def pump(duration):
        end = time.monotonic() + duration
        while time.monotonic() < end:
            lc.handle_timeout(5)

    try:
        procs["emulator"] = subprocess.Popen(cli + ["emulate", "--config", str(cfg)], stdout=subprocess.PIPE,
                                             stderr=subprocess.STDOUT, text=True)
        procs["driver"] = subprocess.Popen(cli + ["driver", "--config", str(cfg)], stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, text=True)
        procs["diagram"] = subprocess.Popen(cli + ["run", str(cfg), "--quiet", "--out", str(tmp / "run")],
                                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not (statuses and statuses[-1].command_seq > 0
                                                   and max(statuses[-1].node_age) < 0.05):
            pump(0.1)
        answered, said = request("enable", url, ch["OPERATOR"], ch["STATUS"], wait_s=2.0, lcm=lc)
        pump(1.0)  # the start guard, settling
        if not statuses:
            print(f"three processes ({physics}): no status")
            for name, p in procs.items():
                if p.poll() is not None:
                    print(f"  {name} exited {p.returncode}: {p.stdout.read().strip()[-800:]}")
            return
        if statuses[-1].driver_state != lcmt_bruce_status.STATE_ENABLED:
            print(f"three processes ({physics}): not ENABLED a second after enable ({said}); measured anyway")
        profilers = []
        spy = Path(sys.executable).parent / "py-spy"
        if profile and not spy.exists():
            print(f"--profile needs py-spy beside {sys.executable} (pip install py-spy); not profiling")
            profile = ""
        if profile:
            for name, p in procs.items():
                profilers.append(subprocess.Popen(
                    [str(spy), "record", "--pid", str(p.pid), "--duration", str(int(seconds)), "--rate", "200",
                     "--format", "raw", "--nonblocking", "-o", f"{profile}.{physics}.{name}.txt"],
                    stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        cpu0 = {n: _cpu_s(p.pid) for n, p in procs.items()}
        statuses.clear()
        t0 = time.monotonic()
        pump(seconds)
        wall = time.monotonic() - t0
        cpu = {n: _cpu_s(p.pid) - cpu0[n] for n, p in procs.items()}
        for p in profilers:
            p.wait(30)
        ok = [s for s in statuses if not s.closed]
        seqs = np.array([s.seq for s in ok])
        stamps = np.array([1e-6 * s.utime for s in ok])
        consecutive = np.diff(seqs) == 1  # a status this process did not hear is not a late one
        gaps = np.diff(stamps)[consecutive]
        period = 1.0 / rate
        late = int(np.sum(gaps > 1.5 * period))
        cycles = int(seqs[-1] - seqs[0])
        first, last = ok[0], ok[-1]
        skipped = last.ticks_skipped - first.ticks_skipped
        names = {0: "DISABLED", 1: "ENABLED", 2: "DAMP"}
        state = names[last.driver_state]
        print(f"three processes at {rate:g} Hz ({physics} emulator, "
              + (f"SCHED_FIFO {priority}" if priority else "normal scheduling")
              + f"), {wall:.1f} s {'ENABLED' if first.driver_state == 1 else 'from ' + names[first.driver_state]}: "
              f"{cycles / (stamps[-1] - stamps[0]):.1f} Hz; late cycles "
              f"{late} + {skipped} skipped of {cycles + skipped} ({100.0 * (late + skipped) / (cycles + skipped):.2f} %; "
              "late: a "
              f"status > 1.5 periods after the one before), longest gap {1e3 * gaps.max():.1f} ms; "
              f"replies missing {last.replies_missing - first.replies_missing}, "
              f"stale {last.replies_stale - first.replies_stale}; driver {state}"
              + (f" ({last.reason_text})" if last.driver_state == 2 else ""))
        n = max(cycles, 1)
        print("  CPU per cycle: " + ", ".join(f"{name} {1e3 * c / n:.3f} ms ({100 * c / wall:.0f} % of a core)"
                                              for name, c in cpu.items())
              + f"; the period is {1e3 * period:g} ms, the machine has {os.cpu_count()} cores")
    finally:
        for p in procs.values():
            if p.poll() is None:
                os.kill(p.pid, signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(5.0)
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)
                p.wait(5.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=5000)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--physics", choices=["held", "plant", "both"], default="both",
                        help="behind the emulator: a held pose (the host's cost alone) and/or SimBruce")
    parser.add_argument("--parts", default="cycle,diagram,processes",
                        help="which parts: cycle, diagram (in-process), processes (three processes)")
    parser.add_argument("--profile", default="",
                        help="processes: py-spy record each process (collapsed stacks) to PREFIX.<physics>.<process>.txt")
    parser.add_argument("--priority", type=int, default=0,
                        help="processes: robot.realtime_priority (SCHED_FIFO 1-99; 0 normal scheduling)")
    args = parser.parse_args()
    parts = args.parts.split(",")
    kinds = ["held", "plant"] if args.physics == "both" else [args.physics]
    if "cycle" in parts:
        bench_cycle(args.cycles)
    if args.seconds > 0 and "diagram" in parts:
        for kind in kinds:
            bench_realtime(args.seconds, args.rate, kind)
    if args.seconds > 0 and "processes" in parts:
        print(f"reference, a lone {args.rate:g} Hz loop that only sleeps, "
              + (f"SCHED_FIFO {args.priority}" if args.priority else "normal scheduling")
              + f": {wake_reference(min(args.seconds, 5.0), args.rate, args.priority)} of its ticks woken "
              "more than half a period late")
        for kind in kinds:
            bench_processes(args.seconds, args.rate, "sim" if kind == "plant" else "held", args.profile, args.priority)


if __name__ == "__main__":
    main()
