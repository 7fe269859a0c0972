"""Shared set-up of the hardware tests: driver and emulator on one virtual bus, one manual clock."""

import itertools

import numpy as np

from bruce_drake import ports
from bruce_drake.hardware import protocol as P
from bruce_drake.hardware.clock import ManualClock
from bruce_drake.hardware.driver import BruceCanDriver, DriverSettings
from bruce_drake.hardware.emulator import BruceEmulator, HeldPhysics
from bruce_drake.hardware.transport import ALL_BUS_NODES, CanTransport, FaultyBus, open_bus

_channels = itertools.count()
PERIOD = 0.002
Q_STAND = np.array([0.0, 0.0, 0.45, -0.9, 0.45] * 2)


class Rig:
    """Driver + emulator on a private virtual channel; ``tick()`` runs one cycle
    and advances the clock by one period."""

    def __init__(self, two_buses=False, **settings):
        self.clock = ManualClock(100.0)
        n = next(_channels)
        names = [f"rig{n}a", f"rig{n}b"] if two_buses else [f"rig{n}a"]
        if two_buses:
            node_bus = {k: (0 if k <= 5 or k == P.SENSE_NODE else 1) for k in ALL_BUS_NODES}
        else:
            node_bus = {k: 0 for k in ALL_BUS_NODES}
        self.host_buses = [FaultyBus(open_bus("virtual", c)) for c in names]
        self.device_buses = [open_bus("virtual", c) for c in names]
        self.physics = HeldPhysics(Q_STAND)
        self.emulator = BruceEmulator(CanTransport(self.device_buses, node_bus), self.physics, self.clock,
                                      record=True)
        self.settings = DriverSettings(period_s=PERIOD, **settings)
        self.driver = BruceCanDriver(CanTransport(self.host_buses, node_bus), self.settings, self.clock,
                                     service=self.emulator.service)
        self.status = None

    def tick(self, n=1, command=None):
        for _ in range(n):
            if command is not None:
                self.driver.set_command(command)
            self.status = self.driver.cycle()
            self.clock.advance(PERIOD)
        return self.status

    def enable(self, guard_ticks=None):
        self.tick(2)
        self.driver.enable()
        ticks = guard_ticks if guard_ticks is not None else int(np.ceil(self.settings.start_guard_s / PERIOD)) + 1
        self.tick(ticks, command=hold_command())
        return self.status

    def sent_since(self, start):
        """JOINT_CMD values the emulator received from log index ``start`` on."""
        return [(t, node, v) for t, kind, node, v in self.emulator.log[start:] if kind is P.FrameKind.JOINT_CMD]

    def close(self):
        self.driver.close()
        self.emulator.close()


def hold_command(q=Q_STAND, kp=40.0, kd=1.0, tau=0.0):
    return ports.pack_command(q, 0.0, tau, kp, kd)


def assert_nothing_unsafe(entries, limit=10.5):
    """Every command either damps, or is finite with |tau_ff| <= limit and gain_scale in [0, 1]."""
    for _t, _node, cmd in entries:
        assert np.isfinite([cmd.q_des, cmd.qd_des, cmd.tau_ff]).all()
        assert abs(cmd.tau_ff) <= limit + 1e-3
        assert 0.0 <= cmd.gain_scale <= 1.0


def assert_damping_after(rig, start):
    """Everything the actuators received from ``start`` on is DAMP mode."""
    cmds = rig.sent_since(start)
    assert cmds, "nothing was sent"
    assert all(v.mode == P.Mode.DAMP for _, _, v in cmds), {v.mode for _, _, v in cmds}
