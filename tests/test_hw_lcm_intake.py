"""The driver process's command intake over real UDP-multicast LCM on the loopback:
the newest command of a tick wins, a sequence number that does not advance is
counted and ignored, a command that stops advancing damps with that reason,
and a message that does not decode is counted."""

import time

import lcm
import numpy as np
import pytest
from lcm_loopback import channel, udpm_url

from bruce_drake import ports
from bruce_drake.config import CanBus, Hardware, HardwareEmulator
from bruce_drake.hardware.bruce_hardware import open_driver
from bruce_drake.hardware.clock import ManualClock
from bruce_drake.hardware.driver import DriverState, Reason
from bruce_drake.hardware.driver_process import DriverProcess
from bruce_drake.hardware.emulator import HeldPhysics
from bruce_drake.hardware.lcm_bridge import command_to_lcm

Q = np.array([0.0, 0.0, 0.45, -0.9, 0.45] * 2)
PERIOD = 0.002


def command(k):
    """A command that says which one it is (the right hip yaw target)."""
    q = Q.copy()
    q[0] = 1e-3 * k
    return ports.pack_command(q, 0.0, 0.0, 40.0, 1.0)


@pytest.fixture
def bench():
    url = udpm_url()
    hw = Hardware(mode="lcm", lcm_url=url, command_channel=channel("CMD"), status_channel=channel("STATUS"),
                  buses=[CanBus(interface="virtual", channel=channel("intake"))], auto_enable=True,
                  start_guard_s=0.0, emulator=HardwareEmulator(enabled=True))
    clock = ManualClock(20.0)
    driver, emulator = open_driver(hw, clock, emulator_physics=HeldPhysics(Q))
    process = DriverProcess(hw, driver, lcm.LCM(url), emulator)
    controller = lcm.LCM(url)
    try:
        yield process, clock, controller
    finally:
        process.close()


def publish(controller, process, seqs):
    for k in seqs:
        controller.publish(process.hw.command_channel, command_to_lcm(command(k), 0, k).encode())
    time.sleep(0.05)  # delivered through the kernel, queued at the driver's socket


def step(process, clock, n=1):
    for _ in range(n):
        process.step()
        clock.advance(PERIOD)


def test_newest_command_wins_and_a_repeated_or_older_one_is_ignored(bench):
    process, clock, controller = bench
    d = process.driver
    publish(controller, process, [1])
    step(process, clock, 2)  # the first command, then ENABLE on it
    assert d.state == DriverState.ENABLED, d.enable_refusal()
    publish(controller, process, range(2, 7))  # five queued since the last tick
    step(process, clock)
    assert process.commands_received == 6
    assert d.command_seq == 6
    np.testing.assert_array_equal(d.command, command(6))
    assert d.counters.commands_stale == 0

    publish(controller, process, [3, 6])  # a replay and a repeat, in one tick
    step(process, clock)
    publish(controller, process, [4])  # a replay alone
    step(process, clock)
    assert d.command_seq == 6 and d.counters.commands_stale == 3
    np.testing.assert_array_equal(d.command, command(6))
    assert d.state == DriverState.ENABLED

    publish(controller, process, [7])
    step(process, clock)
    assert d.command_seq == 7 and d.state == DriverState.ENABLED


def test_a_command_that_stops_advancing_damps_with_that_reason(bench):
    process, clock, controller = bench
    d = process.driver
    publish(controller, process, [1])
    step(process, clock, 2)
    publish(controller, process, [2])
    step(process, clock)
    assert d.state == DriverState.ENABLED
    ticks = 0
    while d.state == DriverState.ENABLED:  # a frozen controller: seq 2 again, every tick
        controller.publish(process.hw.command_channel, command_to_lcm(command(2), 0, 2).encode())
        time.sleep(0.002)
        step(process, clock)
        ticks += 1
        assert ticks < 100
    assert d.reason == Reason.COMMAND_STALLED
    assert "seq 2 has not advanced" in d.reason_text
    assert ticks * PERIOD == pytest.approx(d.settings.command_timeout_s, abs=2 * PERIOD)


def test_a_message_that_does_not_decode_is_counted(bench):
    process, clock, controller = bench
    controller.publish(process.hw.command_channel, b"not a command")
    time.sleep(0.05)
    step(process, clock)
    assert process.driver.counters.commands_rejected == 1
    assert process.driver.state == DriverState.DISABLED
