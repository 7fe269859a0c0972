"""python-can's udp_multicast interface on the loopback, the CAN between the
driver and emulator processes of a bench: own frames are not heard back (so
the driver neither counts its commands as rejected nor latches DAMP on its own
NMT frame), and an interface the host lacks is a configuration error naming the key."""

import os
import time

import can
import pytest

from bruce_drake.config import CanBus, ConfigError
from bruce_drake.hardware.clock import ManualClock
from bruce_drake.hardware.driver import BruceCanDriver, DriverSettings, DriverState
from bruce_drake.hardware.emulator import STANDING_Q, BruceEmulator, HeldPhysics
from bruce_drake.hardware.transport import ALL_BUS_NODES, CanTransport, RxFrame, open_bus, pack_frame, parse_frame

pytest.importorskip("msgpack")  # python-can's udp_multicast needs it


def group(k: int) -> str:
    """A group and port of this test process only (other checkouts may run the same tests)."""
    return f"239.74.{os.getpid() % 250}.{k}:{40000 + (os.getpid() * 7 + k) % 20000}"


def test_own_frames_are_dropped_and_the_others_delivered():
    ch = group(1)
    a, b = open_bus("udp_multicast", ch), open_bus("udp_multicast", ch)
    try:
        a.send(can.Message(arbitration_id=0x080, data=b"\x05", is_extended_id=False))
        got = b.recv(0.5)
        assert got is not None and got.arbitration_id == 0x080 and bytes(got.data) == b"\x05"
        assert a.recv(0.05) is None and a.echoes_dropped == 1
    finally:
        a.shutdown()
        b.shutdown()


def test_the_wire_format_is_python_cans_both_ways():
    from can.interfaces.udp_multicast.utils import pack_message

    for fid, data in ((0x080, b"\x05"), (0x10A, bytes(range(8))), (0x07F, b""), (0x7FF, b"\xff" * 8)):
        assert pack_frame(fid, data) == pack_message(can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                                                                 timestamp=0.0))
        got = parse_frame(pack_message(can.Message(arbitration_id=fid, data=data, is_extended_id=False,
                                                   timestamp=12.5)))
        assert isinstance(got, RxFrame) and (got.arbitration_id, bytes(got.data), got.timestamp) == (fid, data, 12.5)
    # Anything else python-can packs is parsed by msgpack: an extended id, an error frame, a channel name.
    ext = parse_frame(pack_message(can.Message(arbitration_id=0x1ABCDE, data=b"\x01", is_extended_id=True)))
    assert isinstance(ext, can.Message) and ext.is_extended_id and ext.arbitration_id == 0x1ABCDE
    err = parse_frame(pack_message(can.Message(is_error_frame=True, arbitration_id=0x080, is_extended_id=False)))
    assert err.is_error_frame
    named = parse_frame(pack_message(can.Message(arbitration_id=0x101, data=b"\x00" * 8, is_extended_id=False,
                                                 channel="x")))
    assert named.arbitration_id == 0x101 and named.channel == "x"


def test_interoperates_with_python_cans_own_bus_and_drains_a_batch():
    ch = group(3)
    address, port = ch.split(":")
    ours = open_bus("udp_multicast", ch)
    theirs = can.Bus(interface="udp_multicast", channel=address, port=int(port), hop_limit=0, fd=False)
    try:
        for k in range(12):
            ours.send(can.Message(arbitration_id=0x101 + k % 10, data=bytes([k] * 8), is_extended_id=False))
        got = [theirs.recv(0.5) for _ in range(12)]
        assert [bytes(m.data)[0] for m in got] == list(range(12))
        theirs.send(can.Message(arbitration_id=0x181, data=b"\x11" * 8, is_extended_id=False))
        theirs.send(can.Message(arbitration_id=0x300, data=b"\x22" * 8, is_extended_id=False))
        time.sleep(0.05)
        batch = ours.recv_batch(0.5)  # both at once; our own twelve frames were dropped as echoes
        assert [(f.arbitration_id, bytes(f.data)) for f in batch] == [(0x181, b"\x11" * 8), (0x300, b"\x22" * 8)]
        assert ours.echoes_dropped == 12
        assert ours.recv_batch(0.01) == []
        # A datagram on the group that is no python-can frame: an error frame (the driver counts bus errors).
        import socket

        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
            raw.sendto(b"not a frame", (address, int(port)))
        (junk,) = ours.recv_batch(0.5)
        assert junk.is_error_frame and ours.undecodable == 1
    finally:
        ours.shutdown()
        theirs.shutdown()


def test_driver_and_emulator_over_udp_multicast_no_rejects_no_damp_from_own_nmt():
    ch = group(2)
    node_bus = {n: 0 for n in ALL_BUS_NODES}
    clock = ManualClock(5.0)
    emulator = BruceEmulator(CanTransport([open_bus("udp_multicast", ch)], node_bus), HeldPhysics(STANDING_Q),
                             clock)
    driver = BruceCanDriver(CanTransport([open_bus("udp_multicast", ch)], node_bus),
                            DriverSettings(reply_deadline_s=0.02), clock, service=lambda: emulator.service(
                                emulator.transport.recv_batch(0.02)))
    try:
        for _ in range(5):
            driver.cycle()
            clock.advance(0.002)
        driver.damp("test")
        driver.clear()  # its own DAMP and CLEAR_FAULT frames come back on the multicast loop
        for _ in range(5):
            status = driver.cycle()
            clock.advance(0.002)
        assert status.state == DriverState.DISABLED, status.damp_reason
        assert status.counters.rejected == 0 and status.counters.received > 0
    finally:
        driver.close()
        emulator.close()


@pytest.mark.parametrize("interface, channel", [("nosuchcan", "can1"), ("socketcan", "nosuchdev9")])
def test_an_interface_the_host_lacks_is_a_configuration_error_naming_the_key(interface, channel):
    # socketcan: no SocketCAN on this kernel, or (on a robot) no such device.
    with pytest.raises(ConfigError, match=rf"robot.buses\[1\].interface: cannot open {interface}"):
        CanTransport.from_config([CanBus(interface="virtual", channel="cfg_ok"),
                                  CanBus(interface=interface, channel=channel)])
