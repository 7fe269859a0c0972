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
import sys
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=5000)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rate", type=float, default=500.0)
    parser.add_argument("--physics", choices=["held", "plant", "both"], default="both",
                        help="behind the emulator: a held pose (the host's cost alone) and/or SimBruce")
    args = parser.parse_args()
    bench_cycle(args.cycles)
    if args.seconds > 0:
        for kind in (["held", "plant"] if args.physics == "both" else [args.physics]):
            bench_realtime(args.seconds, args.rate, kind)


if __name__ == "__main__":
    main()
