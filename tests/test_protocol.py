"""BRUCE-CAN v1.1 codec: golden bytes, agreement with the DBC, and refusal of bad frames."""

import math
import random
import struct
from pathlib import Path

import pytest

from bruce_drake.hardware import protocol as p
from bruce_drake.hardware.protocol import (
    ConfigReply,
    ConfigResult,
    ConfigWrite,
    Fault,
    FrameError,
    FrameKind,
    ImuAccel,
    ImuFlag,
    ImuGyro,
    ImuMeta,
    JointCommand,
    JointHealth,
    JointState,
    Mode,
    Nmt,
    NmtCommand,
    Register,
    Sync,
    UnknownFrameId,
)

DBC_PATH = Path(p.__file__).with_name("bruce_can_v1.dbc")

# --- hand-written golden frames (independent of any second implementation) --

GOLDEN = [
    # JOINT_CMD node 3: IMPEDANCE, seq 5; 0.5 rad = 2500, -1 rad/s = -500, 0.25 Nm = 250, full gains.
    (p.encode_joint_command, (3, JointCommand(Mode.IMPEDANCE, 5, 0.5, -1.0, 0.25, 1.0)),
     0x103, "51 c4 09 0c fe fa 00 ff"),
    # JOINT_STATE node 7: TORQUE_ONLY, seq 15; -1 rad, 3 rad/s, -0.5 Nm; overheat + watchdog.
    (p.encode_joint_state, (7, JointState(Mode.TORQUE_ONLY, 15, -1.0, 3.0, -0.5, Fault.OVERHEAT | Fault.WATCHDOG)),
     0x187, "f2 78 ec dc 05 0c fe 0a"),
    # JOINT_HEALTH node 10: 60 degC, 45 degC, 24 V, no fault, warning 1, 3 rx errors, 200 s.
    (p.encode_joint_health, (10, JointHealth(60.0, 45.0, 24.0, Fault.NONE, 0x01, 3, 200)),
     0x20A, "64 55 60 09 00 01 03 c8"),
    # IMU_ACCEL: (0, -0.5, 9.81) m/s^2; right toe + left heel, valid; status 1, seq 6.
    (p.encode_imu_accel, (ImuAccel((0.0, -0.5, 9.81), (True, False, False, True), True, 1, 6),),
     0x300, "00 00 06 ff 29 13 89 61"),
    # IMU_GYRO: (1, 0, -0.25) rad/s, 25 degC, status 0, seq 15.
    (p.encode_imu_gyro, (ImuGyro((1.0, 0.0, -0.25), 25.0, 0, 15),),
     0x301, "d0 07 00 00 0c fe 41 f0"),
    # IMU_META: 2 samples averaged, one left out (out of range) and one missed; clock 0x12345678 us; seq 10.
    (p.encode_imu_meta, (ImuMeta(2, ImuFlag.OUT_OF_RANGE | ImuFlag.MISSED, 0x12345678, 10),),
     0x302, "02 03 78 56 34 12 00 a0"),
    # CONFIG_WRITE node 4: Kd := 1.5 (float32 0x3fc00000).
    (p.encode_config_write, (4, ConfigWrite(Register.KD, False, 1.5)), 0x404, "01 00 00 00 c0 3f 00 00"),
    # CONFIG_WRITE node 10: read the watchdog back (the value goes as 0).
    (p.encode_config_write, (10, ConfigWrite(Register.WATCHDOG, True, 0.0)), 0x40A, "03 01 00 00 00 00 00 00"),
    # CONFIG_REPLY node 1: torque limit out of range, 12 N m held (float32 0x41400000).
    (p.encode_config_reply, (1, ConfigReply(Register.TORQUE_LIMIT, ConfigResult.OUT_OF_RANGE, 12.0)),
     0x481, "02 02 00 00 40 41 00 00"),
    (p.encode_nmt, (Nmt(NmtCommand.ENABLE, 4),), 0x000, "02 04"),
    (p.encode_nmt, (Nmt(NmtCommand.DAMP),), 0x000, "00 00"),
    (p.encode_sync, (Sync(9),), 0x080, "09"),
]


@pytest.mark.parametrize("encode, args, frame_id, hex_data", GOLDEN)
def test_golden_bytes(encode, args, frame_id, hex_data):
    frame = encode(*args)
    assert frame.arbitration_id == frame_id
    assert frame.data == bytes.fromhex(hex_data)
    kind, node, value = p.decode_frame(frame_id, bytes.fromhex(hex_data))
    expected_node = args[0] if len(args) == 2 else (p.SENSE_NODE if frame_id >= 0x300 else 0)
    assert node == expected_node
    _assert_close(value, args[-1])


def test_decode_frame_kinds_and_nodes():
    assert p.decode_frame(0x105, bytes(8)).kind is FrameKind.JOINT_CMD
    assert p.decode_frame(0x18A, bytes(8))[:2] == (FrameKind.JOINT_STATE, 10)
    assert p.decode_frame(0x201, bytes(8))[:2] == (FrameKind.JOINT_HEALTH, 1)
    assert p.decode_frame(0x301, bytes(8))[:2] == (FrameKind.IMU_GYRO, p.SENSE_NODE)
    assert p.decode_frame(0x080, b"\x00") == (FrameKind.SYNC, 0, Sync(0))


def test_python_can_message_data_decodes():
    can = pytest.importorskip("can")
    frame = p.encode_joint_state(2, JointState(Mode.DAMP, 3, 0.1, 0.0, 0.0, Fault.NONE))
    msg = can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False)
    assert p.decode_frame(msg.arbitration_id, msg.data).value.seq == 3  # msg.data is a bytearray


# --- zero, rounding, saturation --------------------------------------------


def test_zero_encodes_exactly_as_zero():
    for q in (0.0, -0.0, 1e-12, -1e-12):
        data = p.encode_joint_command(1, JointCommand(Mode.DAMP, 0, q, q, q, 0.0)).data
        assert data == bytes(8)
    assert p.encode_imu_accel(ImuAccel((0.0, -0.0, 0.0), (False,) * 4, False, 0, 0)).data == bytes(8)
    assert p.encode_imu_gyro(ImuGyro((0.0, 0.0, -0.0), -40.0, 0, 0)).data == bytes(8)


def test_rounding_is_to_nearest_and_sign_symmetric():
    def raw_q(q):
        return struct.unpack_from("<h", p.encode_joint_command(1, JointCommand(Mode.DAMP, 0, q, 0, 0, 0)).data, 1)[0]

    assert raw_q(0.49 * p.Q_SCALE) == 0
    assert raw_q(0.51 * p.Q_SCALE) == 1
    assert raw_q(1.49 * p.Q_SCALE) == 1
    assert raw_q(-1.51 * p.Q_SCALE) == -2
    rng = random.Random(1)
    for _ in range(200):
        q = rng.uniform(-6.5, 6.5)
        assert raw_q(-q) == -raw_q(q)


def _cmd_raw(**kw):
    base = dict(mode=Mode.IMPEDANCE, seq=0, q_des=0.0, qd_des=0.0, tau_ff=0.0, gain_scale=0.0)
    base.update(kw)
    return struct.unpack("<BhhhB", p.encode_joint_command(1, JointCommand(**base)).data)


@pytest.mark.parametrize("field, index", [("q_des", 1), ("qd_des", 2), ("tau_ff", 3)])
def test_int16_fields_saturate_at_both_ends(field, index):
    assert _cmd_raw(**{field: 1e6})[index] == 32767
    assert _cmd_raw(**{field: -1e6})[index] == -32768
    assert _cmd_raw(**{field: 1e300})[index] == 32767
    assert _cmd_raw(**{field: -1e300})[index] == -32768


def test_unsigned_fields_saturate_at_both_ends():
    assert _cmd_raw(gain_scale=2.0)[4] == 255
    assert _cmd_raw(gain_scale=-0.5)[4] == 0
    hot = p.encode_joint_health(1, JointHealth(1000.0, -100.0, 1e4, Fault.NONE, 0, 10_000, 0)).data
    assert struct.unpack("<BBHBBBB", hot)[:3] == (255, 0, 0xFFFF)
    assert hot[6] == 255  # rx error counter saturates
    cold = p.encode_joint_health(1, JointHealth(-100.0, 1000.0, -5.0, Fault.NONE, 0, 0, 0)).data
    assert struct.unpack("<BBHBBBB", cold)[:3] == (0, 255, 0)
    assert p.encode_imu_accel(ImuAccel((1e3, -1e3, 0), (False,) * 4, False, 0, 0)).data[:4] == bytes.fromhex("ff7f0080")
    assert p.encode_imu_gyro(ImuGyro((0, 0, 0), 500.0, 0, 0)).data[6] == 255


def test_uptime_wraps_modulo_256():
    assert p.encode_joint_health(1, JointHealth(0, 0, 0, Fault.NONE, 0, 0, 256 + 7)).data[7] == 7


# --- refusals on encode -----------------------------------------------------

NON_FINITE = [math.nan, math.inf, -math.inf]


@pytest.mark.parametrize("bad", NON_FINITE)
@pytest.mark.parametrize("field", ["q_des", "qd_des", "tau_ff", "gain_scale"])
def test_non_finite_command_refused(field, bad):
    with pytest.raises(FrameError, match=field):
        _cmd_raw(**{field: bad})


@pytest.mark.parametrize("bad", NON_FINITE)
def test_non_finite_refused_in_every_encoder(bad):
    with pytest.raises(FrameError):
        p.encode_joint_state(1, JointState(Mode.DAMP, 0, 0.0, bad, 0.0, Fault.NONE))
    with pytest.raises(FrameError):
        p.encode_joint_health(1, JointHealth(20.0, 20.0, bad, Fault.NONE, 0, 0, 0))
    with pytest.raises(FrameError):
        p.encode_joint_health(1, JointHealth(bad, 20.0, 24.0, Fault.NONE, 0, 0, 0))
    with pytest.raises(FrameError):
        p.encode_imu_accel(ImuAccel((0.0, 0.0, bad), (False,) * 4, False, 0, 0))
    with pytest.raises(FrameError):
        p.encode_imu_gyro(ImuGyro((bad, 0.0, 0.0), 20.0, 0, 0))
    with pytest.raises(FrameError):
        p.encode_imu_gyro(ImuGyro((0.0, 0.0, 0.0), bad, 0, 0))


def test_non_numeric_refused():
    with pytest.raises(FrameError):
        _cmd_raw(q_des="1.0")
    with pytest.raises(FrameError):
        _cmd_raw(q_des=None)


@pytest.mark.parametrize("seq", [-1, 16, 255, 1.0])
def test_seq_outside_four_bits_refused(seq):
    with pytest.raises(FrameError, match="seq"):
        _cmd_raw(seq=seq)
    with pytest.raises(FrameError):
        p.encode_sync(Sync(seq))
    with pytest.raises(FrameError):
        p.encode_imu_accel(ImuAccel((0, 0, 0), (False,) * 4, False, 0, seq))


def test_next_seq_wraps():
    assert p.next_seq(0) == 1
    assert p.next_seq(15) == 0


@pytest.mark.parametrize("mode", [3, 15, -1, None])
def test_bad_mode_refused_on_encode(mode):
    with pytest.raises(FrameError):
        _cmd_raw(mode=mode)


@pytest.mark.parametrize("node", [0, 11, 20, -1])
def test_bad_actuator_node_refused(node):
    with pytest.raises(FrameError, match="node"):
        p.encode_joint_command(node, JointCommand(Mode.DAMP, 0, 0, 0, 0, 0))


def test_bad_nmt_refused_on_encode():
    with pytest.raises(FrameError):
        p.encode_nmt(Nmt(4, 0))
    with pytest.raises(FrameError):
        p.encode_nmt(Nmt(NmtCommand.DAMP, 11))
    assert p.encode_nmt(Nmt(NmtCommand.CLEAR_FAULT, p.SENSE_NODE)).data == bytes([3, 20])


def test_reserved_fault_bit_refused_on_encode():
    with pytest.raises(FrameError, match="reserved"):
        p.encode_joint_state(1, JointState(Mode.DAMP, 0, 0, 0, 0, 0x80))


def test_contacts_and_vectors_need_right_length():
    with pytest.raises(FrameError):
        p.encode_imu_accel(ImuAccel((0, 0, 0), (False,) * 3, False, 0, 0))
    with pytest.raises(FrameError):
        p.encode_imu_gyro(ImuGyro((0, 0), 20.0, 0, 0))


# --- refusals on decode -----------------------------------------------------

FRAME_LENGTHS = {0x000: 2, 0x080: 1, 0x103: 8, 0x185: 8, 0x209: 8, 0x300: 8, 0x301: 8, 0x302: 8, 0x405: 8, 0x486: 8}


@pytest.mark.parametrize("frame_id, length", sorted(FRAME_LENGTHS.items()))
def test_short_and_long_payloads_refused(frame_id, length):
    for n in {0, length - 1, length + 1, 64}:
        with pytest.raises(FrameError, match="bytes"):
            p.decode_frame(frame_id, bytes(n))
    p.decode_frame(frame_id, bytes(length))  # the right length decodes


def test_every_actuator_id_checks_length():
    for base in (p.JOINT_CMD_BASE, p.JOINT_STATE_BASE, p.JOINT_HEALTH_BASE):
        for n in p.ACTUATOR_NODES:
            with pytest.raises(FrameError):
                p.decode_frame(base + n, bytes(7))


@pytest.mark.parametrize("frame_id", [0x001, 0x081, 0x100, 0x10B, 0x17F, 0x180, 0x18B, 0x200, 0x20B, 0x303, 0x400, 0x40B, 0x480, 0x48B, 0x7FF, 0x800, -1, None])
def test_unknown_ids_refused(frame_id):
    with pytest.raises(UnknownFrameId):
        p.decode_frame(frame_id, bytes(8))
    assert issubclass(UnknownFrameId, FrameError) and issubclass(FrameError, ValueError)


@pytest.mark.parametrize("frame_id", [0x101, 0x181])
@pytest.mark.parametrize("nibble", [3, 7, 15])
def test_bad_mode_nibble_refused(frame_id, nibble):
    data = bytes([0x50 | nibble]) + bytes(7)
    with pytest.raises(FrameError, match="mode"):
        p.decode_frame(frame_id, data)


def test_reserved_bits_refused_on_decode():
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x181, bytes(7) + b"\x80")  # fault bit 7
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x201, bytes(4) + b"\x80" + bytes(3))
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x080, b"\x10")
    for bit in (4, 5, 6):
        with pytest.raises(FrameError, match="reserved"):
            p.decode_frame(0x300, bytes(6) + bytes([1 << bit]) + b"\x00")


def test_v1_1_reserved_bits_and_bad_values_refused_on_decode():
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x302, bytes([1, 0x08]) + bytes(6))  # flag bit 3
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x302, bytes(6) + b"\x01\x00")
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x302, bytes(7) + b"\x01")  # low nibble of byte 7
    with pytest.raises(FrameError, match="reserved"):
        p.decode_frame(0x401, bytes(7) + b"\x01")
    with pytest.raises(FrameError, match="byte 1"):
        p.decode_frame(0x401, b"\x00\x02" + bytes(6))
    with pytest.raises(FrameError, match="result"):
        p.decode_frame(0x481, b"\x00\x04" + bytes(6))
    nan = struct.pack("<f", math.nan)
    with pytest.raises(FrameError, match="non-finite"):
        p.decode_frame(0x481, b"\x00\x00" + nan + b"\x00\x00")
    # An unknown register decodes: answering it (UNKNOWN_REGISTER) is the actuator's part.
    assert p.decode_frame(0x401, b"\x09\x00" + bytes(6)).value == ConfigWrite(9, False, 0.0)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e39])
def test_config_value_float32_cannot_hold_is_refused(bad):
    with pytest.raises(FrameError, match="config value"):
        p.encode_config_write(1, ConfigWrite(Register.KP, False, bad))
    with pytest.raises(FrameError, match="config value"):
        p.encode_config_reply(1, ConfigReply(Register.KP, ConfigResult.OK, bad))
    p.encode_config_write(1, ConfigWrite(Register.KP, True, bad))  # a read sends no value


def test_imu_meta_refusals_and_clock_wrap():
    with pytest.raises(FrameError, match="samples"):
        p.encode_imu_meta(ImuMeta(256, ImuFlag.NONE, 0, 0))
    with pytest.raises(FrameError, match="reserved"):
        p.encode_imu_meta(ImuMeta(1, 0x08, 0, 0))
    with pytest.raises(FrameError, match="seq"):
        p.encode_imu_meta(ImuMeta(1, ImuFlag.NONE, 0, 16))
    assert p.decode_frame(*p.encode_imu_meta(ImuMeta(1, ImuFlag.NONE, 2**32 + 5, 0))).value.clock_us == 5


def test_bad_nmt_refused_on_decode():
    with pytest.raises(FrameError, match="command"):
        p.decode_frame(0x000, b"\x04\x00")
    with pytest.raises(FrameError, match="target"):
        p.decode_frame(0x000, b"\x00\x0b")


def test_error_names_the_frame_id():
    with pytest.raises(FrameError, match="0x183"):
        p.decode_frame(0x183, bytes(3))


# --- round trip -------------------------------------------------------------


def _random_values(rng):
    """Representative in-range values of every frame, as (encode args, tolerances)."""
    n = rng.choice(p.ACTUATOR_NODES)
    u = rng.uniform
    return [
        ((n, JointCommand(Mode(rng.randrange(3)), rng.randrange(16), u(-6.5, 6.5), u(-65, 65), u(-32, 32), u(0, 1))),
         dict(q_des=p.Q_SCALE, qd_des=p.QD_SCALE, tau_ff=p.TAU_SCALE, gain_scale=1 / 255)),
        ((n, JointState(Mode(rng.randrange(3)), rng.randrange(16), u(-6.5, 6.5), u(-65, 65), u(-32, 32), Fault(rng.randrange(128)))),
         dict(q=p.Q_SCALE, qd=p.QD_SCALE, tau=p.TAU_SCALE)),
        ((n, JointHealth(u(-40, 215), u(-40, 215), u(0, 655), Fault(rng.randrange(128)), rng.randrange(256), rng.randrange(256), rng.randrange(256))),
         dict(winding_temp=1.0, driver_temp=1.0, bus_voltage=p.VOLTAGE_SCALE)),
        ((ImuAccel(tuple(u(-65, 65) for _ in range(3)), tuple(rng.random() < 0.5 for _ in range(4)), rng.random() < 0.5, rng.randrange(16), rng.randrange(16)),),
         dict(accel=p.ACCEL_SCALE)),
        ((ImuGyro(tuple(u(-16.3, 16.3) for _ in range(3)), u(-40, 215), rng.randrange(16), rng.randrange(16)),),
         dict(gyro=p.GYRO_SCALE, temperature=1.0)),
        ((n, ConfigWrite(rng.randrange(256), False, _float32(u(-1e4, 1e4)))), {}),
        ((n, ConfigWrite(rng.randrange(4), True, 0.0)), {}),
        ((n, ConfigReply(rng.randrange(256), ConfigResult(rng.randrange(4)), _float32(u(-1e4, 1e4)))), {}),
        ((ImuMeta(rng.randrange(256), ImuFlag(rng.randrange(8)), rng.randrange(2**32), rng.randrange(16)),), {}),
        ((Nmt(NmtCommand(rng.randrange(4)), rng.choice(p.NMT_TARGETS)),), {}),
        ((Sync(rng.randrange(16)),), {}),
    ]


def _float32(x):
    """x rounded to float32 (what a config frame carries), so round trips are exact."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


_ENCODERS = {
    ImuMeta: p.encode_imu_meta, ConfigWrite: p.encode_config_write, ConfigReply: p.encode_config_reply,
    JointCommand: p.encode_joint_command, JointState: p.encode_joint_state, JointHealth: p.encode_joint_health,
    ImuAccel: p.encode_imu_accel, ImuGyro: p.encode_imu_gyro, Nmt: p.encode_nmt, Sync: p.encode_sync,
}


def _encode(args):
    return _ENCODERS[type(args[-1])](*args)


def _assert_close(decoded, original, tolerances=None):
    """Fields equal, floats within half an LSB (plus float noise) when a tolerance is given."""
    assert type(decoded) is type(original)
    for field in original.__dataclass_fields__:
        a, b = getattr(decoded, field), getattr(original, field)
        tol = (tolerances or {}).get(field)
        if tol is None and isinstance(b, float):
            tol = 1e-9
        if tol is not None:
            if isinstance(b, tuple):
                assert all(abs(x - y) <= tol / 2 * (1 + 1e-9) for x, y in zip(a, b)), field
            else:
                assert abs(a - b) <= tol / 2 * (1 + 1e-9), field
        else:
            assert a == b, field


def test_round_trip_within_half_an_lsb():
    rng = random.Random(20240601)
    for _ in range(300):
        for args, tol in _random_values(rng):
            frame = _encode(args)
            decoded = p.decode_frame(*frame)
            _assert_close(decoded.value, args[-1], tol)
            assert _encode((*args[:-1], decoded.value)) == frame  # decode then encode is exact


# --- agreement with the DBC (the single source of the layout) ---------------


@pytest.fixture(scope="module")
def dbc():
    cantools = pytest.importorskip("cantools")
    return cantools.database.load_file(str(DBC_PATH))


FAULT_SIGNALS = ["communication", "overheat", "absolute_position", "watchdog", "joint_limit", "hardware", "initialization"]
CONTACT_SIGNALS = ["r_toe", "r_heel", "l_toe", "l_heel"]


def _message_name(frame_id):
    kind, node, _ = p._DISPATCH[frame_id]
    return kind.value if node in (0, p.SENSE_NODE) else f"{kind.value}_{node}"


def _signals(value):
    """Our value object as the DBC's physical signal dictionary."""
    if isinstance(value, JointCommand):
        return dict(mode=int(value.mode), seq=value.seq, q_des=value.q_des, qd_des=value.qd_des,
                    tau_ff=value.tau_ff, gain_scale=value.gain_scale)
    faults = {f"fault_{name}": int(bool(getattr(value, "fault", 0) & (1 << i))) for i, name in enumerate(FAULT_SIGNALS)}
    if isinstance(value, JointState):
        return dict(mode=int(value.mode), seq=value.seq, q=value.q, qd=value.qd, tau=value.tau, **faults)
    if isinstance(value, JointHealth):
        return dict(winding_temp=value.winding_temp, driver_temp=value.driver_temp, bus_voltage=value.bus_voltage,
                    warning=value.warning, rx_error_count=value.rx_error_count, uptime=value.uptime, **faults)
    if isinstance(value, ImuAccel):
        return dict(accel_x=value.accel[0], accel_y=value.accel[1], accel_z=value.accel[2],
                    contacts_valid=int(value.contacts_valid), status=value.status, seq=value.seq,
                    **{f"contact_{c}": int(v) for c, v in zip(CONTACT_SIGNALS, value.contacts)})
    if isinstance(value, ImuGyro):
        return dict(gyro_x=value.gyro[0], gyro_y=value.gyro[1], gyro_z=value.gyro[2],
                    imu_temp=value.temperature, status=value.status, seq=value.seq)
    if isinstance(value, ImuMeta):
        return dict(samples=value.samples, flag_out_of_range=int(bool(value.flags & ImuFlag.OUT_OF_RANGE)),
                    flag_missed=int(bool(value.flags & ImuFlag.MISSED)),
                    flag_restarted=int(bool(value.flags & ImuFlag.RESTARTED)), clock_us=value.clock_us, seq=value.seq)
    if isinstance(value, ConfigWrite):
        return dict(register=int(value.register), read_only=int(value.read_only), value=value.value)
    if isinstance(value, ConfigReply):
        return dict(register=int(value.register), result=int(value.result), value=value.value)
    if isinstance(value, Nmt):
        return dict(command=int(value.command), target_node=value.target_node)
    if isinstance(value, Sync):
        return dict(seq=value.seq)
    raise TypeError(value)


def test_dbc_defines_exactly_our_frames(dbc):
    assert {m.frame_id for m in dbc.messages} == p.KNOWN_IDS
    for m in dbc.messages:
        assert not m.is_extended_frame
        assert m.length == {p.NMT_ID: 2, p.SYNC_ID: 1}.get(m.frame_id, 8), m.name
        assert m.name == _message_name(m.frame_id)
        assert all(s.byte_order == "little_endian" for s in m.signals), m.name


def test_dbc_scales_match_codec_constants(dbc):
    expected = {"q_des": p.Q_SCALE, "q": p.Q_SCALE, "qd_des": p.QD_SCALE, "qd": p.QD_SCALE,
                "tau_ff": p.TAU_SCALE, "tau": p.TAU_SCALE, "gain_scale": 1 / p.GAIN_SCALE_STEPS,
                "bus_voltage": p.VOLTAGE_SCALE, "accel_x": p.ACCEL_SCALE, "gyro_x": p.GYRO_SCALE}
    for m in dbc.messages:
        for s in m.signals:
            if s.name in expected:
                assert s.scale == expected[s.name], (m.name, s.name)
                assert s.is_signed == (s.name != "gain_scale" and s.name != "bus_voltage"), (m.name, s.name)
            if s.name.endswith("temp"):
                assert (s.scale, s.offset) == (1, p.TEMP_OFFSET), (m.name, s.name)


def test_codec_matches_dbc_bytes_and_values(dbc):
    rng = random.Random(7)
    checked = set()
    for _ in range(300):
        for args, _tol in _random_values(rng):
            ours = _encode(args)
            message = dbc.get_message_by_frame_id(ours.arbitration_id)
            theirs = message.encode(_signals(args[-1]), scaling=True, strict=True)
            assert ours.data == theirs, (message.name, args[-1])
            # Decoding both ways gives the same physical values.
            from_dbc = message.decode(ours.data, decode_choices=False)
            from_ours = _signals(p.decode_frame(*ours).value)
            assert from_dbc.keys() == from_ours.keys()
            for name, v in from_dbc.items():
                assert v == pytest.approx(from_ours[name], abs=1e-9), (message.name, name)
            checked.add(message.name)
    per_actuator = {p.JOINT_CMD_BASE: 0, p.JOINT_STATE_BASE: 1, p.JOINT_HEALTH_BASE: 2,
                    p.CONFIG_WRITE_BASE: 5, p.CONFIG_REPLY_BASE: 7}  # base -> index in _random_values
    for base, i in per_actuator.items():
        for n in p.ACTUATOR_NODES:  # every node's frame, not only the random ones
            (_, value), _ = _random_values(rng)[i]
            args = (n, value)
            assert _encode(args).data == dbc.get_message_by_frame_id(base + n).encode(_signals(args[1]))
            checked.add(dbc.get_message_by_frame_id(base + n).name)
    assert checked == {m.name for m in dbc.messages}


@pytest.mark.parametrize("encode, args, frame_id, hex_data", GOLDEN)
def test_golden_bytes_agree_with_dbc(dbc, encode, args, frame_id, hex_data):
    message = dbc.get_message_by_frame_id(frame_id)
    assert message.encode(_signals(args[-1]), strict=True) == bytes.fromhex(hex_data)


def test_saturated_extremes_agree_with_dbc_range(dbc):
    """The codec's saturation ends are exactly the DBC's representable min and max."""
    frame = p.encode_joint_command(4, JointCommand(Mode.DAMP, 0, 1e9, -1e9, 1e9, 5.0))
    decoded = dbc.get_message_by_frame_id(0x104).decode(frame.data, decode_choices=False)
    sig = {s.name: s for s in dbc.get_message_by_frame_id(0x104).signals}
    assert decoded["q_des"] == pytest.approx(sig["q_des"].maximum)
    assert decoded["qd_des"] == pytest.approx(sig["qd_des"].minimum)
    assert decoded["tau_ff"] == pytest.approx(sig["tau_ff"].maximum)
    assert decoded["gain_scale"] == pytest.approx(sig["gain_scale"].maximum)


def test_batch_joint_command_encoder_equals_the_per_frame_encoder():
    import numpy as np

    rng = np.random.default_rng(3)
    for trial in range(200):
        modes = rng.integers(0, 3, 10)
        q = rng.uniform(-8, 8, 10)  # beyond +-6.55 rad saturates
        qd = rng.uniform(-80, 80, 10)
        tau = rng.uniform(-40, 40, 10)
        gain = rng.uniform(-0.2, 1.2, 10)
        if trial % 3 == 0:  # exact ties and steps
            q = np.round(q / p.Q_SCALE * 2) / 2 * p.Q_SCALE
            gain = rng.integers(0, 256, 10) / 255.0
        seq = int(trial % 16)
        batch = p.encode_joint_commands(seq, modes, q, qd, tau, gain)
        single = [p.encode_joint_command(n, p.JointCommand(p.Mode(int(modes[n - 1])), seq,
                                                                          q[n - 1], qd[n - 1], tau[n - 1], gain[n - 1]))
                  for n in p.ACTUATOR_NODES]
        assert batch == single


def test_batch_joint_command_encoder_refuses_non_finite_values():
    import numpy as np

    ok = np.zeros(10)
    bad = ok.copy()
    bad[4] = np.nan
    with pytest.raises(p.FrameError, match="tau_ff"):
        p.encode_joint_commands(0, [1] * 10, ok, ok, bad, ok)
    with pytest.raises(p.FrameError, match="seq"):
        p.encode_joint_commands(16, [1] * 10, ok, ok, ok, ok)
