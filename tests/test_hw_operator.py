"""The operator channel over real UDP-multicast LCM on the loopback: enable,
damp, clear, enable again and e-stop on a running driver, each answered in
its status; the reason of every transition in the status; a final status on
close."""

import threading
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
from bruce_drake.hardware.lcmtypes import lcmt_bruce_status
from bruce_drake.hardware.operator import request

Q = np.array([0.0, 0.0, 0.45, -0.9, 0.45] * 2)
PERIOD = 0.002


class Bench:
    """A driver process (in this process, held-pose emulator) and a controller
    publishing an advancing command every tick; the operator asks from a thread."""

    def __init__(self):
        self.url = udpm_url()
        self.hw = Hardware(mode="lcm", lcm_url=self.url, command_channel=channel("CMD"),
                           status_channel=channel("STATUS"), operator_channel=channel("OPERATOR"),
                           buses=[CanBus(interface="virtual", channel=channel("operator"))], start_guard_s=0.0,
                           emulator=HardwareEmulator(enabled=True))
        self.clock = ManualClock(30.0)
        driver, emulator = open_driver(self.hw, self.clock, emulator_physics=HeldPhysics(Q))
        self.process = DriverProcess(self.hw, driver, lcm.LCM(self.url), emulator)
        self.controller = lcm.LCM(self.url)
        self.seq = 0
        self.statuses = []
        self.controller.subscribe(self.hw.status_channel,
                                  lambda c, d: self.statuses.append(lcmt_bruce_status.decode(d)))

    def tick(self):
        self.seq += 1
        self.controller.publish(self.hw.command_channel,
                                command_to_lcm(ports.pack_command(Q, 0.0, 0.0, 40.0, 1.0), 0, self.seq).encode())
        time.sleep(PERIOD)
        self.process.step()
        self.clock.advance(PERIOD)

    def ask(self, name):
        """The operator's request, answered while the driver runs; returns (answered, text)."""
        out = []
        # A separate LCM end, as the CLI has: it only blocks in handle_timeout (GIL released).
        worker = threading.Thread(target=lambda: out.append(request(
            name, self.url, self.hw.operator_channel, self.hw.status_channel, wait_s=2.0)))
        worker.start()
        deadline = time.monotonic() + 3.0
        while worker.is_alive() and time.monotonic() < deadline:
            self.tick()
        worker.join(1.0)
        for _ in range(3):
            self.tick()  # a few more cycles: the state it asked for has settled
        return out[0]


@pytest.fixture
def bench():
    b = Bench()
    try:
        yield b
    finally:
        b.process.close()


def test_enable_damp_clear_enable_estop_without_restarting(bench):
    d = bench.process.driver
    for _ in range(5):
        bench.tick()
    assert d.state == DriverState.DISABLED  # nothing enables it but the operator

    answered, text = bench.ask("enable")
    assert answered and d.state == DriverState.ENABLED, text
    assert "enable: ENABLED" in text

    answered, text = bench.ask("damp")
    assert answered and d.state == DriverState.DAMP, text
    assert d.reason == Reason.OPERATOR and "operator damp" in d.reason_text

    answered, text = bench.ask("enable")
    assert answered and "enable refused: DAMP is latched" in text and d.state == DriverState.DAMP

    answered, text = bench.ask("clear")
    assert answered and d.state == DriverState.DISABLED, text

    answered, text = bench.ask("enable")
    assert answered and d.state == DriverState.ENABLED, text
    for _ in range(10):
        bench.tick()
    assert d.state == DriverState.ENABLED

    answered, text = bench.ask("estop")
    assert answered and d.state == DriverState.DAMP and d.reason == Reason.ESTOP, text


def test_status_carries_state_reason_and_node_ages_and_a_final_status_on_close(bench):
    d = bench.process.driver
    bench.ask("enable")
    for _ in range(5):
        bench.tick()
    bench.controller.handle_timeout(0)
    while bench.controller.handle_timeout(0) > 0:
        pass
    st = bench.statuses[-1]
    assert st.driver_state == lcmt_bruce_status.STATE_ENABLED and st.reason == Reason.OPERATOR
    assert len(st.node_age) == lcmt_bruce_status.NUM_NODES
    assert max(st.node_age) < 0.01  # every node answered within the last cycles (manual clock)
    bench.process.close()
    time.sleep(0.05)
    while bench.controller.handle_timeout(0) > 0:
        pass
    final = bench.statuses[-1]
    assert final.closed and final.driver_state == lcmt_bruce_status.STATE_DAMPING
    assert final.reason == Reason.CLOSED and final.reason_text == "driver closed"
    assert d.state == DriverState.DAMP


def test_no_driver_is_a_clear_answer():
    url = udpm_url()
    answered, text = request("enable", url, channel("OPERATOR"), channel("STATUS"), wait_s=0.2)
    assert not answered and "no answer within 0.2 s" in text


def test_an_enable_refused_by_the_configuration_check_is_answered_naming_node_and_register(bench):
    from bruce_drake.hardware.protocol import Register

    emulator = bench.process.emulator
    emulator.kd_register[2] = 0.5
    emulator.faults.config_ignored = {(3, Register.KD)}  # its writes answer OK and change nothing
    for _ in range(5):
        bench.tick()
    answered, text = bench.ask("enable")
    assert answered and bench.process.driver.state == DriverState.DISABLED, text
    assert text.startswith("enable armed, waiting: ENABLE refused: node 3 register kd: configured 1, reads back 0.5")
    assert text.endswith("; driver DISABLED")
