"""CAN transport under the driver: one or two python-can buses and a node -> bus map.

The driver never touches python-can directly; it hands :class:`Frame` values
to a :class:`CanTransport` and gets ``can.Message`` objects back. The bus is
chosen by configuration (``socketcan`` on the robot, ``virtual`` in tests,
``udp_multicast`` between processes on one machine, any python-can
interface). ``udp_multicast`` hears its own frames back (the multicast loop);
:class:`UdpMulticastBus` drops them, so the driver does not count its own
commands as rejected nor latch DAMP on its own NMT frame, and it is
python-can's wire format at a fraction of python-can's cost per frame (a
500 Hz cycle moves about 25 frames each way). Frames addressed to a node go to that node's bus;
NMT goes to every bus; SYNC goes to the sense board's bus (actuators ignore
it, and the bus budget is tight).

Faults are injected by wrappers, not by sleeping: :class:`RecordingBus`
records what was sent, :class:`FaultyBus` raises on send (bus off).
:class:`LoggingBus` writes every frame to a python-can log file
(``buses[*].log`` in the configuration).
"""

from __future__ import annotations

import select
import struct
import time
from typing import Iterable, Sequence

import can

from bruce_drake.hardware.protocol import ACTUATOR_NODES, NMT_ID, SENSE_NODE, SYNC_ID, Frame

ALL_BUS_NODES = (*ACTUATOR_NODES, SENSE_NODE)


UDP_MULTICAST_PORT = 43113  # python-can's default


def open_bus(interface: str, channel: str, bitrate: int = 1_000_000) -> can.BusABC:
    """A python-can bus that does not give back the frames it sent.

    ``udp_multicast``: ``channel`` is ``GROUP`` or ``GROUP:PORT`` (an IPv4
    multicast group, e.g. ``239.74.163.2:43113``), classic CAN frames only,
    on this machine only (hop limit 0); a :class:`UdpMulticastBus`.
    Raises ``can.CanError`` or ``OSError`` when the interface cannot be opened.
    """
    if interface == "virtual":
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    if interface == "udp_multicast":
        group, _, port = channel.partition(":")
        return UdpMulticastBus(group, int(port or UDP_MULTICAST_PORT))
    return can.Bus(interface=interface, channel=channel, bitrate=bitrate)


class RxFrame:
    """A received classic CAN frame: the attributes of ``can.Message`` the
    driver and the emulator read, without its construction cost."""

    __slots__ = ("arbitration_id", "data", "timestamp", "channel")
    is_extended_id = False
    is_remote_frame = False
    is_error_frame = False
    is_fd = False

    def __init__(self, arbitration_id: int, data: bytes, timestamp: float = 0.0, channel=None):
        self.arbitration_id, self.data, self.timestamp, self.channel = arbitration_id, data, timestamp, channel

    @property
    def dlc(self) -> int:
        return len(self.data)


# python-can's udp_multicast datagram (can/interfaces/udp_multicast/utils.py,
# pack_message): a msgpack map of these keys in this order. A classic frame
# with a standard id and no channel is packed and parsed by hand below; any
# other datagram goes through msgpack.
_KEY_TS = b"\x8b\xa9timestamp\xcb"  # map of 11, "timestamp", float64 follows
_KEY_ID = b"\xaearbitration_id"
_FLAGS = b"\xaeis_extended_id\xc2\xafis_remote_frame\xc2\xaeis_error_frame\xc2\xa7channel\xc0\xa3dlc"
_KEY_DATA = b"\xa4data\xc4"  # bin 8 follows: length byte, then the bytes
_TAIL = b"\xa5is_fd\xc2\xaebitrate_switch\xc2\xb5error_state_indicator\xc2"
_NFLAGS = len(_FLAGS)
_ZERO_TS = _KEY_TS + bytes(8)
_F64 = struct.Struct(">d")


def _msgpack_uint(v: int) -> bytes:
    if v < 0x80:
        return bytes((v,))
    if v < 0x100:
        return bytes((0xCC, v))
    return bytes((0xCD, v >> 8, v & 0xFF))


# Per standard id: the datagram up to the data length byte (timestamp 0.0: python-can puts its
# own receive time in, as it does for its own frames).
_HEADERS = {i: _ZERO_TS + _KEY_ID + _msgpack_uint(i) + _FLAGS for i in range(0x800)}


def pack_frame(arbitration_id: int, data: bytes) -> bytes:
    """The udp_multicast datagram of a classic frame (as python-can's pack_message
    packs it with timestamp 0.0 and no channel)."""
    n = len(data)
    return b"".join((_HEADERS[arbitration_id], bytes((n,)), _KEY_DATA, bytes((n,)), data, _TAIL))


def parse_frame(raw: bytes) -> RxFrame | can.Message | None:
    """A udp_multicast datagram as a frame: an :class:`RxFrame` for a classic
    standard-id frame without channel, a ``can.Message`` for anything else
    python-can packs (an error frame, an extended id, ...); None for CAN FD."""
    if len(raw) > 38 and raw[:12] == _KEY_TS and raw[20:35] == _KEY_ID:
        b = raw[35]
        if b < 0x80:
            fid, k = b, 36
        elif b == 0xCC:
            fid, k = raw[36], 37
        elif b == 0xCD:
            fid, k = raw[36] << 8 | raw[37], 38
        else:
            fid, k = -1, 0
        if fid >= 0 and raw[k:k + _NFLAGS] == _FLAGS:
            k += _NFLAGS
            n = raw[k]
            if raw[k + 1:k + 7] == _KEY_DATA and raw[k + 7] == n and raw[k + 8 + n:] == _TAIL and n <= 8:
                return RxFrame(fid, raw[k + 8:k + 8 + n], _F64.unpack_from(raw, 12)[0])
    import msgpack

    fields = msgpack.unpackb(raw, raw=False)
    if fields.get("is_fd"):
        return None
    return can.Message(check=True, **fields)


class UdpMulticastBus(can.BusABC):
    """python-can's ``udp_multicast`` interface on the wire (one datagram per
    frame, python-can's msgpack map, so python-can's own bus and tools on the
    same group see the same frames) with the costs of a 500 Hz cycle taken out:

    * it sends from a socket of its own (an ephemeral port) and receives on
      one bound to the group's port: its own frames, which the multicast loop
      delivers back, are known by their source port and dropped unparsed
      (``echoes_dropped``);
    * frames are packed and parsed by hand (:func:`pack_frame`,
      :func:`parse_frame`), no ``can.Message`` in between;
    * :meth:`recv_batch` drains everything queued without a select per frame,
      :meth:`send_batch` sends a cycle's frames in one call.

    Hop limit 0: nothing leaves this machine (the source-port test relies on it).
    """

    def __init__(self, group: str, port: int = UDP_MULTICAST_PORT):
        import socket

        try:
            socket.inet_aton(group)
            if not 224 <= int(group.split(".")[0]) <= 239:
                raise OSError
        except OSError:
            raise can.CanInitializationError(f"udp_multicast: {group!r} is not an IPv4 multicast group") from None
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if hasattr(socket, "SO_REUSEPORT"):
                rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
            rx.bind(("", port))
            rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                          socket.inet_aton(group) + struct.pack("@I", socket.INADDR_ANY))
            rx.setblocking(False)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, struct.pack("@I", 0))
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            tx.bind(("", 0))
        except OSError as e:
            rx.close()
            tx.close()
            raise can.CanInitializationError(f"udp_multicast {group}:{port}: {e}") from e
        self._rx, self._tx = rx, tx
        self._dest = (group, port)
        self._own_port = tx.getsockname()[1]
        self._recvfrom = rx.recvfrom
        self._sendto = tx.sendto
        self.echoes_dropped = 0
        self.undecodable = 0  # datagrams that are no python-can frame, handed on as error frames
        self.channel_info = f"udp_multicast {group}:{port}"
        super().__init__(channel=f"{group}:{port}")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame or msg.is_fd or msg.channel is not None:
            from can.interfaces.udp_multicast.utils import pack_message

            self._send_raw(pack_message(msg))
        else:
            self._send_raw(pack_frame(msg.arbitration_id, bytes(msg.data)))

    def send_frame(self, arbitration_id: int, data: bytes) -> None:
        """Sends a classic frame with a standard id (no can.Message needed)."""
        self._send_raw(pack_frame(arbitration_id, data))

    def _send_raw(self, datagram: bytes) -> None:
        try:
            self._sendto(datagram, self._dest)
        except OSError as e:
            raise can.CanOperationError(f"udp_multicast send failed: {e}") from e

    def _next(self):
        """The next frame queued from another sender, or None when nothing is queued."""
        recvfrom, own = self._recvfrom, self._own_port
        while True:
            try:
                raw, source = recvfrom(4096)
            except BlockingIOError:
                return None
            except OSError as e:
                raise can.CanOperationError(f"udp_multicast receive failed: {e}") from e
            if source[1] == own:
                self.echoes_dropped += 1
                continue
            try:
                frame = parse_frame(raw)
            except Exception:  # not python-can's format: someone else's datagram on our group
                self.undecodable += 1
                return can.Message(is_error_frame=True, check=False)  # counted where frames are (bus errors)
            if frame is not None:
                return frame

    def _wait(self, timeout: float) -> bool:
        ready, _, _ = select.select([self._rx], [], [], max(timeout, 0.0))
        return bool(ready)

    def _recv_internal(self, timeout):
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            frame = self._next()
            if frame is not None:
                return frame, False
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                return None, False
            select.select([self._rx], [], [], remaining)

    def recv_batch(self, timeout: float, limit: int = 256) -> list:
        """The frames queued now (at most ``limit``); if none, waits up to
        ``timeout`` [s] for the first and takes the frames queued by then."""
        out = []
        nxt = self._next
        frame = nxt()
        if frame is None:
            deadline = time.monotonic() + max(timeout, 0.0)
            while frame is None:
                remaining = deadline - time.monotonic()
                if remaining <= 0 or not self._wait(remaining):
                    return out
                frame = nxt()
        while frame is not None:
            out.append(frame)
            if len(out) >= limit:
                break
            frame = nxt()
        return out

    def fileno(self) -> int:
        return self._rx.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._rx.close()
        self._tx.close()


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
        # Per frame id, the send calls of its bus(es): a UdpMulticastBus takes id and data as they are.
        self._senders = {fid: [_sender(bus)] for fid, bus in self._by_id.items()}
        self._senders[NMT_ID] = [_sender(bus) for bus in self.buses]
        self._senders_default = [_sender(self.buses[0])]
        self._batch = [isinstance(b, UdpMulticastBus) for b in self.buses]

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
        fid = frame.arbitration_id
        for send in self._senders.get(fid) or self._senders_default:
            send(fid, frame.data)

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

    def recv_batch(self, timeout: float, limit: int = 256) -> list:
        """The frames queued now on any bus (at most ``limit`` per bus); if none, waits
        up to ``timeout`` [s] for the first and takes the frames queued by then."""
        if len(self.buses) == 1 and self._batch[0]:
            return self.buses[0].recv_batch(timeout, limit)
        if all(self._batch):
            deadline = time.monotonic() + max(timeout, 0.0)
            while True:
                out = [f for bus in self.buses for f in bus.recv_batch(0.0, limit)]
                remaining = deadline - time.monotonic()
                if out or remaining <= 0 or not select.select(self._fds, [], [], remaining)[0]:
                    return out
        first = self.recv(timeout)
        if first is None:
            return []
        out = [first]
        while len(out) < limit:
            msg = self.recv(0.0)
            if msg is None:
                break
            out.append(msg)
        return out

    def close(self) -> None:
        for bus in self.buses:
            bus.shutdown()


def _sender(bus: can.BusABC):
    if isinstance(bus, UdpMulticastBus):
        return bus.send_frame

    def send(fid: int, data: bytes) -> None:
        bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False, check=False))
    return send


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
