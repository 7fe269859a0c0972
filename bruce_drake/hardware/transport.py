"""CAN transport under the driver: one or two python-can buses and a node -> bus map.

The driver never touches python-can directly; it hands :class:`Frame` values
to a :class:`CanTransport` and gets ``can.Message`` objects back. The bus is
chosen by configuration (``socketcan`` on the robot, ``virtual`` in tests,
``udp_multicast`` between processes on one machine, any python-can
interface). ``udp_multicast`` hears its own frames back (the multicast loop);
:class:`OwnFrameFilter` drops them, so the driver does not count its own
commands as rejected nor latch DAMP on its own NMT frame. Frames addressed to a node go to that node's bus;
NMT goes to every bus; SYNC goes to the sense board's bus (actuators ignore
it, and the bus budget is tight).

Faults are injected by wrappers, not by sleeping: :class:`RecordingBus`
records what was sent, :class:`FaultyBus` raises on send (bus off).
:class:`LoggingBus` writes every frame to a python-can log file
(``buses[*].log`` in the configuration).
"""

from __future__ import annotations

import itertools
import os
import select
import time
from typing import Iterable, Sequence

import can

from bruce_drake.hardware.protocol import ACTUATOR_NODES, NMT_ID, SENSE_NODE, SYNC_ID, Frame

ALL_BUS_NODES = (*ACTUATOR_NODES, SENSE_NODE)


UDP_MULTICAST_PORT = 43113  # python-can's default
_tokens = itertools.count()


def open_bus(interface: str, channel: str, bitrate: int = 1_000_000) -> can.BusABC:
    """A python-can bus that does not give back the frames it sent.

    ``udp_multicast``: ``channel`` is ``GROUP`` or ``GROUP:PORT`` (an IPv4
    multicast group, e.g. ``239.74.163.2:43113``), classic CAN frames only.
    Raises ``can.CanError`` or ``OSError`` when the interface cannot be opened.
    """
    if interface == "virtual":
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    if interface == "udp_multicast":
        group, _, port = channel.partition(":")
        bus = can.Bus(interface="udp_multicast", channel=group, port=int(port or UDP_MULTICAST_PORT),
                      hop_limit=0, fd=False)
        return OwnFrameFilter(bus)
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate)


class OwnFrameFilter(can.BusABC):
    """Wraps a bus that loops our own frames back (udp_multicast) and drops them.

    Each frame sent carries this bus's token in ``Message.channel`` (the
    udp_multicast interface transmits that field; CAN itself has no sender),
    and a received frame with the same token is ours.
    """

    def __init__(self, bus: can.BusABC):
        self._bus = bus
        self._token = f"bruce-{os.getpid()}-{next(_tokens)}"
        self.echoes_dropped = 0
        self.channel_info = f"own-frame-filter({getattr(bus, 'channel_info', '')})"
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._bus.send(can.Message(arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=msg.is_extended_id,
                                   is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame,
                                   channel=self._token, check=False), timeout)

    def _recv_internal(self, timeout):
        msg = self._bus.recv(timeout)
        if msg is not None and msg.channel == self._token:
            self.echoes_dropped += 1
            return None, False
        return msg, False

    def fileno(self) -> int:
        return self._bus.fileno()

    def shutdown(self) -> None:
        self._bus.shutdown()
        super().shutdown()


class CanTransport:
    """Sends frames to the bus of their node; receives from all buses.

    Args:
        buses: one or two python-can buses (owned: :meth:`close` shuts them down).
        node_bus: node -> index into ``buses`` for every actuator and the sense board.
    """

    def __init__(self, buses: Sequence[can.BusABC], node_bus: dict[int, int]):
        if not 1 <= len(buses) <= 2:
            raise ValueError(f"expected one or two buses, got {len(buses)}")
        missing = [n for n in ALL_BUS_NODES if n not in node_bus]
        if missing:
            raise ValueError(f"nodes {missing} are on no bus")
        if any(not 0 <= i < len(buses) for i in node_bus.values()):
            raise ValueError(f"node -> bus map {node_bus} names a bus that does not exist")
        self.buses = list(buses)
        self.node_bus = dict(node_bus)
        self._by_id: dict[int, can.BusABC] = {}
        for node in ACTUATOR_NODES:  # the host's frames and the devices' replies
            self._by_id[0x100 + node] = self.buses[node_bus[node]]
            self._by_id[0x180 + node] = self.buses[node_bus[node]]
            self._by_id[0x200 + node] = self.buses[node_bus[node]]
            self._by_id[0x400 + node] = self.buses[node_bus[node]]  # CONFIG_WRITE
            self._by_id[0x480 + node] = self.buses[node_bus[node]]  # CONFIG_REPLY
        for frame_id in (SYNC_ID, 0x300, 0x301, 0x302):
            self._by_id[frame_id] = self.buses[node_bus[SENSE_NODE]]
        self._next = 0  # round-robin start for receiving from two buses
        self._fds = _filenos(self.buses)  # for select() over both; None where a bus has none (virtual)

    @classmethod
    def from_config(cls, bus_configs: Iterable, wrap=None, prefix: str = "robot.buses") -> "CanTransport":
        """From ``config.CanBus`` entries (interface, channel, bitrate, nodes);
        ``wrap(bus)`` optionally wraps each bus (recording, fault injection).

        A bus that cannot be opened (no such interface on this host, no such
        device) is a ConfigError naming its key (``prefix[i]``); the buses
        already opened are shut down."""
        from bruce_drake.config_schema import ConfigError

        buses, node_bus = [], {}
        for i, cfg in enumerate(bus_configs):
            try:
                bus = open_bus(cfg.interface, cfg.channel, cfg.bitrate)
            except (can.CanError, OSError, ImportError, ValueError) as e:
                for opened in buses:
                    opened.shutdown()
                raise ConfigError(f"{prefix}[{i}].interface: cannot open {cfg.interface} channel "
                                  f"'{cfg.channel}' on this host: {e}") from e
            if getattr(cfg, "log", ""):
                bus = LoggingBus(bus, cfg.log)
            buses.append(wrap(bus) if wrap else bus)
            node_bus.update({n: i for n in cfg.nodes})
        return cls(buses, node_bus)

    def send(self, frame: Frame) -> None:
        """Sends one frame; raises ``can.CanError`` when a bus refuses it."""
        msg = can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False, check=False)
        if frame.arbitration_id == NMT_ID:
            for bus in self.buses:
                bus.send(msg)
        else:
            self._by_id.get(frame.arbitration_id, self.buses[0]).send(msg)

    def recv(self, timeout: float) -> can.Message | None:
        """The next frame from any bus, waiting at most ``timeout`` seconds."""
        if len(self.buses) == 1:
            return self.buses[0].recv(max(timeout, 0.0))
        n = len(self.buses)
        for k in range(n):
            msg = self.buses[(self._next + k) % n].recv(0.0)
            if msg is not None:
                self._next = (self._next + k + 1) % n
                return msg
        if self._fds is not None:
            # Nothing waiting: sleep in the kernel until either bus has a frame
            # (one a filter drops, e.g. our own echo, does not end the wait).
            deadline = time.monotonic() + max(timeout, 0.0)
            while True:
                ready, _, _ = select.select(self._fds, [], [], max(deadline - time.monotonic(), 0.0))
                for k, fd in enumerate(self._fds):
                    if fd in ready:
                        msg = self.buses[k].recv(0.0)
                        if msg is not None:
                            return msg
                if not ready or time.monotonic() >= deadline:
                    return None
        # Nothing waiting: block briefly on one bus, alternating, so neither starves.
        bus = self.buses[self._next]
        self._next = (self._next + 1) % n
        return bus.recv(min(max(timeout, 0.0), 2e-4))

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()


def _filenos(buses) -> list[int] | None:
    fds = []
    for bus in buses:
        try:
            fd = bus.fileno()
        except NotImplementedError:
            return None
        if not isinstance(fd, int) or fd < 0:
            return None
        fds.append(fd)
    return fds


class RecordingBus(can.BusABC):
    """Wraps a bus and records every message sent through it (for tests)."""

    def __init__(self, bus: can.BusABC):
        self._bus = bus
        self.sent: list[can.Message] = []
        self.channel_info = f"recording({getattr(bus, 'channel_info', '')})"
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._bus.send(msg, timeout)
        self.sent.append(msg)

    def _recv_internal(self, timeout):
        return self._bus.recv(timeout), False

    def shutdown(self) -> None:
        self._bus.shutdown()
        super().shutdown()


class LoggingBus(can.BusABC):
    """Wraps a bus and writes every frame sent and received to a python-can log
    file (the extension picks the format: .log candump, .asc, .blf, .csv), for
    bring-up and post-mortems; ``can.LogReader`` (or candump tools) reads it back."""

    def __init__(self, bus: can.BusABC, path: str):
        import time

        self._bus = bus
        self._time = time.time
        self._writer = can.Logger(path)
        self.channel_info = f"logging({getattr(bus, 'channel_info', '')}) -> {path}"
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self._bus.send(msg, timeout)
        self._writer.on_message_received(can.Message(
            timestamp=self._time(), arbitration_id=msg.arbitration_id, data=msg.data, is_extended_id=False,
            is_rx=False, check=False))

    def _recv_internal(self, timeout):
        msg = self._bus.recv(timeout)
        if msg is not None:
            self._writer.on_message_received(msg)
        return msg, False

    def shutdown(self) -> None:
        try:
            self._writer.stop()
        finally:
            self._bus.shutdown()
            super().shutdown()


class FaultyBus(RecordingBus):
    """A recording bus whose sends fail while ``bus_off`` is set, as a CAN
    controller in bus-off state refuses to transmit."""

    def __init__(self, bus: can.BusABC):
        super().__init__(bus)
        self.bus_off = False
        self.refused = 0

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if self.bus_off:
            self.refused += 1
            raise can.CanOperationError("bus off")
        super().send(msg, timeout)
