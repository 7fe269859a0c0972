"""The driver process: its loop, damping on every way out, its configuration, the CLI."""

import itertools
import textwrap

import numpy as np
import pytest
from pydrake.lcm import DrakeLcm

from bruce_drake import ports
from bruce_drake.cli import main as cli_main
from bruce_drake.config import CanBus, ConfigError, Hardware, HardwareEmulator, loads_scenario
from bruce_drake.hardware.bruce_hardware import open_driver
from bruce_drake.hardware.clock import ManualClock
from bruce_drake.hardware.driver import DriverState
from bruce_drake.hardware.driver_process import DrakeLcmLink, DriverProcess, load_hardware
from bruce_drake.hardware.emulator import ActuatorState, HeldPhysics
from bruce_drake.hardware.lcm_bridge import command_to_lcm

_channel = itertools.count()
Q = np.array([0.0, 0.0, 0.45, -0.9, 0.45] * 2)


def make_process(**kw):
    hw = Hardware(buses=[CanBus(interface="virtual", channel=f"proc{next(_channel)}")], auto_enable=True,
                  emulator=HardwareEmulator(enabled=True), **kw)
    clock = ManualClock(50.0)
    lcm = DrakeLcm("memq://")
    driver, emulator = open_driver(hw, clock, emulator_physics=HeldPhysics(Q))
    return DriverProcess(hw, driver, DrakeLcmLink(lcm), emulator), clock, lcm


def test_run_publishes_status_takes_the_latest_command_and_damps_at_the_end():
    process, clock, lcm = make_process()
    statuses = []
    lcm.Subscribe(process.hw.status_channel, statuses.append)
    command = ports.pack_command(Q, 0.0, 0.0, 40.0, 1.0)

    seq = [0]

    def sleep(dt):  # a controller answering every tick, twice: only the newest counts
        clock.advance(dt)
        for _ in range(2):
            seq[0] += 1
            lcm.Publish(process.hw.command_channel, command_to_lcm(command, 0, seq[0]).encode())
        lcm.HandleSubscriptions(0)

    process.run(duration=0.4, clock=clock, sleep=sleep)
    assert process.ticks == 200 and process.skipped == 0
    assert len(statuses) == 200
    assert process.driver.status().command_seq == seq[0] - 2  # the newest of the last tick (its sleep read two more)
    assert process.driver.counters.missing == 0
    assert process.driver.state == DriverState.DAMP and process.driver.damp_reason == "driver closed"
    assert all(s == ActuatorState.DAMP for s in process.emulator.state)


@pytest.mark.parametrize("exc", [RuntimeError("boom"), KeyboardInterrupt()])
def test_damping_on_exception_and_ctrl_c_in_the_loop(exc):
    process, clock, lcm = make_process(start_guard_s=0.0)
    calls = [0]

    def sleep(dt):
        clock.advance(dt)
        lcm.Publish(process.hw.command_channel,
                    command_to_lcm(ports.pack_command(Q, 0.0, 0.0, 40.0, 1.0), 0, calls[0] + 1).encode())
        calls[0] += 1
        if calls[0] == 20:
            raise exc

    with pytest.raises(type(exc)):
        process.run(duration=1.0, clock=clock, sleep=sleep)
    assert process.driver.state == DriverState.DAMP
    assert all(s == ActuatorState.DAMP for s in process.emulator.state)


def test_load_hardware_from_a_scenario_or_a_bare_file(tmp_path):
    bare = tmp_path / "hw.yaml"
    bare.write_text("rate_hz: 400.0\nbuses: [{interface: virtual, channel: x}]\n")
    assert load_hardware(bare).rate_hz == 400.0
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("robot: !Hardware {rate_hz: 300.0}\n")
    assert load_hardware(scenario).rate_hz == 300.0
    sim = tmp_path / "sim.yaml"
    sim.write_text("robot: !Sim {}\n")
    with pytest.raises(ConfigError, match="needs !Hardware"):
        load_hardware(sim)
    bad = tmp_path / "bad.yaml"
    bad.write_text("rate_hz: 400.0\nwatchdog: 3\n")
    with pytest.raises(ConfigError, match="watchdog: unknown key"):
        load_hardware(bad)


def test_cli_driver_runs_and_stops_in_damping(tmp_path, capsys):
    cfg = tmp_path / "hw.yaml"
    cfg.write_text(textwrap.dedent("""\
        mode: lcm
        lcm_url: "memq://"
        buses: [{interface: virtual, channel: cli_driver}]
        emulator: {enabled: true}
    """))
    assert cli_main(["driver", "--config", str(cfg), "--duration", "0.2", "--clear", "--enable"]) == 0
    out = capsys.readouterr().out
    assert "stopped in DAMP" in out


@pytest.mark.parametrize("text, key", [
    ("robot: !Hardware {mode: can}", "robot.mode"),
    ("robot: !Hardware {buses: [{nodes: [1, 2, 3]}]}", "robot.buses: nodes"),
    ("robot: !Hardware {buses: [{nodes: [1,2,3,4,5,6,7,8,9,10,20]}, {nodes: [5]}]}", "node 5 is already on bus 0"),
    ("robot: !Hardware {reply_deadline_s: 0.01}", "robot.reply_deadline_s"),
    ("robot: !Hardware {homing_offsets: [0.0]}", "robot.homing_offsets"),
    ("robot: !Hardware {kd_register: [1, 1, 1, 1, 1, 1, 1, 1, 1, -1]}", "robot.kd_register"),
    ("robot: !Hardware {clock: sim}", "robot.clock"),
    ("robot: !Hardware {emulator: {enabled: true}}", r"robot.buses\[0\].interface"),
])
def test_hardware_config_errors_name_the_key(text, key):
    with pytest.raises(ConfigError, match=key):
        loads_scenario(text)


def test_status_message_ors_motor_faults_per_joint():
    from bruce_drake.hardware import protocol as P
    from bruce_drake.hardware.lcm_bridge import status_to_lcm

    process, clock, lcm = make_process()
    status = process.driver.cycle()
    status.fault[3] = int(P.Fault.OVERHEAT)  # right knee motor: the knee and the ankle joint
    status.fault[6] = int(P.Fault.JOINT_LIMIT)  # left hip2: left roll and pitch
    msg = status_to_lcm(status, 0, 1)
    assert msg.fault == [0, 0, 0, 2, 2, 0, 16, 16, 0, 0]
    process.close()


def test_a_bus_log_records_every_frame_both_ways(tmp_path):
    import can

    from bruce_drake.hardware import protocol as P

    path = tmp_path / "bus.log"
    hw = Hardware(buses=[CanBus(interface="virtual", channel=f"proc{next(_channel)}", log=str(path))],
                  emulator=HardwareEmulator(enabled=True))
    clock = ManualClock(1.0)
    driver, emulator = open_driver(hw, clock, emulator_physics=HeldPhysics(Q))
    for _ in range(3):
        driver.cycle()
        clock.advance(0.002)
    driver.close()
    emulator.close()
    frames = list(can.LogReader(str(path)))
    kinds = [P.decode_frame(m.arbitration_id, m.data).kind for m in frames]
    # Sent: SYNC and 10 JOINT_CMD per cycle, then NMT DAMP (twice) and 10 DAMP commands on close.
    assert kinds.count(P.FrameKind.SYNC) == 3 and kinds.count(P.FrameKind.JOINT_CMD) == 40
    assert kinds.count(P.FrameKind.NMT) == 2
    # Received: 10 JOINT_STATE and 2 IMU frames per cycle (and JOINT_HEALTH).
    assert kinds.count(P.FrameKind.JOINT_STATE) == 30
    assert kinds.count(P.FrameKind.IMU_ACCEL) == kinds.count(P.FrameKind.IMU_GYRO) == 3
