"""BRUCE-CAN v1.1 codec: the hot-path packing of every frame of the hardware bus.

The layout is specified in ``shared/design/bruce_can_v1.md``; its machine-readable
copy, the single source, is ``bruce_can_v1.dbc`` next to this module. This
module packs the same bytes with precompiled :class:`struct.Struct` objects (a
few microseconds per frame, no dictionaries); ``tests/test_protocol.py`` checks
it byte for byte against cantools reading the DBC.

Conventions (all frames little-endian, classic CAN, at most 8 bytes):

* Values are SI and motor-side: rad, rad/s, N·m, m/s², V, °C, s.
* Encoding rounds to the nearest step (ties to even, as Python's ``round``
  and cantools do), so zero encodes exactly as ``0x0000`` and
  ``encode(-x) == -encode(x)``. Values out of range saturate at the
  representable end; they never wrap. NaN or ±Inf raises :class:`FrameError`
  before any byte is produced.
* Sequence numbers are 4 bits (0..15); an out-of-range seq raises rather than
  being masked silently (use :func:`next_seq` to count).
* Decoding validates everything the bus does not: the payload length (python-can
  virtual buses do not enforce it), mode and command values, and reserved bits,
  which are sent as 0 and make a frame invalid when set. Every failure raises
  :class:`FrameError` (a :class:`ValueError`) with a message naming the frame.

v1.1 adds IMU_META (0x302: how many IMU samples the sense board averaged
into this SYNC's IMU_ACCEL / IMU_GYRO, flags, its clock) and the actuators'
configuration registers, CONFIG_WRITE (0x400 + node) and CONFIG_REPLY
(0x480 + node), whose value is an IEEE float32.

Nodes: actuators 1-10 (motor index = node - 1: right leg 1-5, left leg 6-10,
proximal to distal), sense board 20; node 0 in an NMT frame means all nodes.

Public API:
  value objects ``JointCommand``, ``JointState``, ``JointHealth``, ``ImuAccel``,
  ``ImuGyro``, ``ImuMeta``, ``ConfigWrite``, ``ConfigReply``, ``Nmt``, ``Sync``;
  enums ``Mode``, ``NmtCommand``, ``Fault``, ``ImuFlag``, ``Register``,
  ``ConfigResult``, ``FrameKind``; ``encode_<frame>(...) -> Frame``, ``decode_<frame>(data)``
  and ``decode_frame(arbitration_id, data) -> DecodedFrame``.
"""

from __future__ import annotations

import enum
import math
import operator
import struct
from dataclasses import dataclass
from typing import Callable, NamedTuple, Union

Bytes = Union[bytes, bytearray, memoryview]

# --- identifiers and nodes -------------------------------------------------

NMT_ID = 0x000
SYNC_ID = 0x080
JOINT_CMD_BASE = 0x100
JOINT_STATE_BASE = 0x180
JOINT_HEALTH_BASE = 0x200
IMU_ACCEL_ID = 0x300
IMU_GYRO_ID = 0x301
IMU_META_ID = 0x302
CONFIG_WRITE_BASE = 0x400
CONFIG_REPLY_BASE = 0x480

ACTUATOR_NODES = tuple(range(1, 11))
SENSE_NODE = 20
ALL_NODES = 0  # NMT target meaning every node
NMT_TARGETS = (ALL_NODES, *ACTUATOR_NODES, SENSE_NODE)

SEQ_MODULUS = 16  # sequence numbers are 4 bits

# --- scales (physical value per LSB) ---------------------------------------

Q_SCALE = 2e-4  # rad
QD_SCALE = 2e-3  # rad/s
TAU_SCALE = 1e-3  # N·m
GAIN_SCALE_STEPS = 255  # gain_scale = raw / 255
ACCEL_SCALE = 2e-3  # m/s²
GYRO_SCALE = 5e-4  # rad/s
VOLTAGE_SCALE = 0.01  # V
TEMP_OFFSET = -40.0  # °C at raw 0, 1 °C per LSB

_I16_MIN, _I16_MAX = -32768, 32767


class FrameError(ValueError):
    """A frame that must not reach (or be accepted from) the bus."""


class UnknownFrameId(FrameError):
    """An arbitration id that BRUCE-CAN v1.1 does not define."""


class Mode(enum.IntEnum):
    """Actuator control mode, low nibble of byte 0 of JOINT_CMD / JOINT_STATE."""

    DAMP = 0
    IMPEDANCE = 1
    TORQUE_ONLY = 2


class NmtCommand(enum.IntEnum):
    """NMT / e-stop command, byte 0 of frame 0x000.

    DAMP is latched until CLEAR_FAULT then ENABLE; ENABLE is accepted only
    from DISABLED (that state machine lives in the actuator, not here).
    """

    DAMP = 0
    DISABLE = 1
    ENABLE = 2
    CLEAR_FAULT = 3


class Fault(enum.IntFlag):
    """Actuator fault byte (JOINT_STATE byte 7, JOINT_HEALTH byte 4). Bit 7 is reserved."""

    NONE = 0
    COMMUNICATION = 1 << 0
    OVERHEAT = 1 << 1
    ABSOLUTE_POSITION = 1 << 2
    WATCHDOG = 1 << 3  # watchdog expired or e-stop (NMT DAMP)
    JOINT_LIMIT = 1 << 4
    HARDWARE = 1 << 5
    INITIALIZATION = 1 << 6


FAULT_MASK = 0x7F


class ImuFlag(enum.IntFlag):
    """IMU_META byte 1. Bits 3-7 are reserved."""

    NONE = 0
    OUT_OF_RANGE = 1 << 0  # a sample beyond the sensor's range was left out of the mean
    MISSED = 1 << 1  # the IMU missed a sample
    RESTARTED = 1 << 2  # the sense board restarted


IMU_FLAG_MASK = 0x07


class Register(enum.IntEnum):
    """Actuator configuration registers (motor side), CONFIG_WRITE byte 0."""

    KP = 0  # N m/rad
    KD = 1  # N m s/rad
    TORQUE_LIMIT = 2  # N m
    WATCHDOG = 3  # command watchdog, ms


class ConfigResult(enum.IntEnum):
    """CONFIG_REPLY byte 1."""

    OK = 0
    REFUSED = 1  # not DISABLED
    OUT_OF_RANGE = 2
    UNKNOWN_REGISTER = 3


class FrameKind(str, enum.Enum):
    """What :func:`decode_frame` found; the value is the DBC message name stem."""

    NMT = "NMT"
    SYNC = "SYNC"
    JOINT_CMD = "JOINT_CMD"
    JOINT_STATE = "JOINT_STATE"
    JOINT_HEALTH = "JOINT_HEALTH"
    IMU_ACCEL = "IMU_ACCEL"
    IMU_GYRO = "IMU_GYRO"
    IMU_META = "IMU_META"
    CONFIG_WRITE = "CONFIG_WRITE"
    CONFIG_REPLY = "CONFIG_REPLY"


# --- value objects ---------------------------------------------------------


class Frame(NamedTuple):
    """An encoded frame: 11-bit arbitration id and payload."""

    arbitration_id: int
    data: bytes


@dataclass(frozen=True, slots=True)
class JointCommand:
    """JOINT_CMD to one actuator (motor side).

    mode: Mode; seq: 0..15; q_des [rad]; qd_des [rad/s]; tau_ff [N·m];
    gain_scale: 0..1, scales the actuator's configured Kp and Kd.
    """

    mode: Mode
    seq: int
    q_des: float
    qd_des: float
    tau_ff: float
    gain_scale: float


@dataclass(frozen=True, slots=True)
class JointState:
    """JOINT_STATE reply of one actuator: mode and seq echo the command.

    q [rad]; qd [rad/s]; tau [N·m]; fault: Fault flags.
    """

    mode: Mode
    seq: int
    q: float
    qd: float
    tau: float
    fault: Fault


@dataclass(frozen=True, slots=True)
class JointHealth:
    """JOINT_HEALTH of one actuator (10-50 Hz).

    winding_temp, driver_temp [°C, 1 °C steps, -40..215]; bus_voltage [V];
    fault: Fault flags; warning: raw bit field 0..255 (bits not yet assigned);
    rx_error_count: 0..255 (saturates); uptime [s] modulo 256.
    """

    winding_temp: float
    driver_temp: float
    bus_voltage: float
    fault: Fault
    warning: int
    rx_error_count: int
    uptime: int


@dataclass(frozen=True, slots=True)
class ImuAccel:
    """IMU_ACCEL from the sense board, the answer to SYNC.

    accel: (ax, ay, az) specific force in the IMU frame [m/s²];
    contacts: foot switches (r_toe, r_heel, l_toe, l_heel), True = contact;
    contacts_valid: the board vouches for ``contacts``; status: board status
    nibble 0..15; seq: low nibble of the SYNC seq answered.
    """

    accel: tuple[float, float, float]
    contacts: tuple[bool, bool, bool, bool]
    contacts_valid: bool
    status: int
    seq: int


@dataclass(frozen=True, slots=True)
class ImuGyro:
    """IMU_GYRO from the sense board, the answer to SYNC.

    gyro: (wx, wy, wz) angular velocity in the IMU frame [rad/s];
    temperature: IMU temperature [°C, 1 °C steps]; status, seq: as in ImuAccel.
    """

    gyro: tuple[float, float, float]
    temperature: float
    status: int
    seq: int


@dataclass(frozen=True, slots=True)
class ImuMeta:
    """IMU_META from the sense board, after IMU_GYRO on each SYNC.

    samples: IMU samples averaged into this SYNC's IMU_ACCEL / IMU_GYRO, 0..255
    (0: none since the previous SYNC; those frames repeat the last mean and
    are not new); flags: ImuFlag; clock_us: sense-board clock of the newest
    sample [us, wraps at 2^32]; seq: low nibble of the SYNC seq answered.
    """

    samples: int
    flags: ImuFlag
    clock_us: int
    seq: int


@dataclass(frozen=True, slots=True)
class ConfigWrite:
    """CONFIG_WRITE to one actuator: ``register`` (a Register, or any 0..255 --
    an actuator answers an unknown one with UNKNOWN_REGISTER); ``read_only``:
    only read the value back (``value`` is then ignored, sent as 0)."""

    register: int
    read_only: bool
    value: float


@dataclass(frozen=True, slots=True)
class ConfigReply:
    """CONFIG_REPLY, one per CONFIG_WRITE: the register, the result and the value
    the actuator holds now (float32)."""

    register: int
    result: ConfigResult
    value: float


@dataclass(frozen=True, slots=True)
class Nmt:
    """NMT / e-stop: command for target_node (0 = all nodes)."""

    command: NmtCommand
    target_node: int = ALL_NODES


@dataclass(frozen=True, slots=True)
class Sync:
    """SYNC: starts a cycle; seq 0..15 comes back in the sense board's frames."""

    seq: int


FrameValue = Union[JointCommand, JointState, JointHealth, ImuAccel, ImuGyro, ImuMeta, ConfigWrite, ConfigReply, Nmt,
                   Sync]


class DecodedFrame(NamedTuple):
    """Result of :func:`decode_frame`.

    node: the actuator for JOINT_* frames, SENSE_NODE for IMU frames,
    ALL_NODES (0) for the host's broadcast frames (NMT, SYNC).
    """

    kind: FrameKind
    node: int
    value: FrameValue


def next_seq(seq: int) -> int:
    """The 4-bit sequence number after ``seq``."""
    return (seq + 1) % SEQ_MODULUS


# --- precompiled layouts ---------------------------------------------------

_NMT = struct.Struct("<BB")
_SYNC = struct.Struct("<B")
_JOINT = struct.Struct("<BhhhB")  # JOINT_CMD and JOINT_STATE
_HEALTH = struct.Struct("<BBHBBBB")
_IMU = struct.Struct("<hhhBB")  # IMU_ACCEL and IMU_GYRO
_IMU_META = struct.Struct("<BBIBB")
_CONFIG = struct.Struct("<BBfH")  # CONFIG_WRITE and CONFIG_REPLY
_F32_MAX = 3.4028234663852886e38

_MODES = tuple(Mode)
_CONFIG_RESULTS = tuple(ConfigResult)
_NMT_COMMANDS = tuple(NmtCommand)
_NMT_TARGETS = frozenset(NMT_TARGETS)
_CONTACT_BITS = 0x0F
_CONTACTS_VALID_BIT = 0x80

# --- encoding helpers ------------------------------------------------------


def _quantize(value: float, scale: float, lo: int, hi: int, name: str, offset: float = 0.0) -> int:
    """Raw integer for ``(value - offset) / scale``: nearest, saturated to [lo, hi]."""
    try:
        finite = math.isfinite(value)
    except TypeError:
        raise FrameError(f"{name} must be a real number, got {value!r}") from None
    if not finite:
        raise FrameError(f"{name} is {value}; refusing to encode a non-finite value")
    x = (value - offset) / scale
    if x <= lo:
        return lo
    if x >= hi:
        return hi
    return round(x)


def _uint(value: int, hi: int, name: str) -> int:
    """An integer field that must already lie in 0..hi (no saturation)."""
    try:
        v = operator.index(value)
    except TypeError:
        raise FrameError(f"{name} must be an integer, got {value!r}") from None
    if not 0 <= v <= hi:
        raise FrameError(f"{name} = {v} is outside 0..{hi}")
    return v


def _mode(mode: int) -> int:
    v = _uint(mode, 15, "mode")
    if v >= len(_MODES):
        raise FrameError(f"mode {mode!r} is not one of {[m.name for m in Mode]}")
    return v


def _fault(fault: int, name: str = "fault") -> int:
    v = _uint(fault, 0xFF, name)
    if v & ~FAULT_MASK:
        raise FrameError(f"{name} 0x{v:02x} sets reserved bit 7")
    return v


def _actuator(node: int) -> int:
    if node not in ACTUATOR_NODES:
        raise FrameError(f"actuator node {node!r} is not in 1..10")
    return node


def _triple(values, scale: float, name: str) -> tuple[int, int, int]:
    if len(values) != 3:
        raise FrameError(f"{name} needs 3 components, got {len(values)}")
    return tuple(_quantize(v, scale, _I16_MIN, _I16_MAX, f"{name}[{i}]") for i, v in enumerate(values))


def _check_length(data: Bytes, expected: int, frame: str) -> None:
    if len(data) != expected:
        raise FrameError(f"{frame} payload has {len(data)} bytes, expected {expected}")


def _decode_mode(nibble: int, frame: str) -> Mode:
    if nibble >= len(_MODES):
        raise FrameError(f"{frame} has unknown mode {nibble}")
    return _MODES[nibble]


# --- encoders --------------------------------------------------------------


def encode_nmt(nmt: Nmt) -> Frame:
    """NMT / e-stop frame 0x000 (2 bytes)."""
    command = _uint(nmt.command, 0xFF, "NMT command")
    if command >= len(_NMT_COMMANDS):
        raise FrameError(f"NMT command {nmt.command!r} is not one of {[c.name for c in NmtCommand]}")
    if nmt.target_node not in _NMT_TARGETS:
        raise FrameError(f"NMT target node {nmt.target_node!r} is not 0 (all), 1..10 or {SENSE_NODE}")
    return Frame(NMT_ID, _NMT.pack(command, nmt.target_node))


def encode_sync(sync: Sync) -> Frame:
    """SYNC frame 0x080 (1 byte; bits 4-7 reserved)."""
    return Frame(SYNC_ID, _SYNC.pack(_uint(sync.seq, 15, "SYNC seq")))


def encode_joint_command(node: int, cmd: JointCommand) -> Frame:
    """JOINT_CMD frame 0x100 + node (8 bytes) for actuator ``node`` (1..10)."""
    return Frame(
        JOINT_CMD_BASE + _actuator(node),
        _JOINT.pack(
            _mode(cmd.mode) | _uint(cmd.seq, 15, "seq") << 4,
            _quantize(cmd.q_des, Q_SCALE, _I16_MIN, _I16_MAX, "q_des"),
            _quantize(cmd.qd_des, QD_SCALE, _I16_MIN, _I16_MAX, "qd_des"),
            _quantize(cmd.tau_ff, TAU_SCALE, _I16_MIN, _I16_MAX, "tau_ff"),
            _quantize(cmd.gain_scale, 1.0 / GAIN_SCALE_STEPS, 0, 255, "gain_scale"),
        ),
    )


_CMD_FIELDS = ("q_des", "qd_des", "tau_ff", "gain_scale")


def _cmd_scaling():
    import numpy as np

    scales = np.array([[Q_SCALE], [QD_SCALE], [TAU_SCALE], [1.0 / GAIN_SCALE_STEPS]])
    lo = np.array([[_I16_MIN], [_I16_MIN], [_I16_MIN], [0]], dtype=float)
    hi = np.array([[_I16_MAX], [_I16_MAX], [_I16_MAX], [255]], dtype=float)
    return scales, lo, hi


_CMD_SCALES, _CMD_LO, _CMD_HI = _cmd_scaling()


def encode_joint_commands(seq: int, modes, q_des, qd_des, tau_ff, gain_scale) -> list[Frame]:
    """JOINT_CMD frames for all actuators 1..10 at once (the driver's hot path).

    Each argument but ``seq`` is a length-10 sequence in node order (``modes``
    of :class:`Mode`). The bytes equal :func:`encode_joint_command` node by
    node (same rounding, saturation and refusal of NaN/Inf; tested), with the
    quantization done once for the ten values.
    """
    import numpy as np

    seq_bits = _uint(seq, 15, "seq") << 4
    n = len(ACTUATOR_NODES)
    try:
        x = np.array([q_des, qd_des, tau_ff, gain_scale], dtype=float)
    except ValueError:
        x = None
    if x is None or x.shape != (4, n):
        for name, values in zip(_CMD_FIELDS, (q_des, qd_des, tau_ff, gain_scale)):
            shape = np.shape(values)
            if shape != (n,):
                raise FrameError(f"{name} needs {n} values, got shape {shape}")
    finite = np.isfinite(x)
    if not finite.all():
        row = int(np.argmin(finite.all(axis=1)))
        raise FrameError(f"{_CMD_FIELDS[row]} holds {x[row][~finite[row]][0]}; refusing to encode a non-finite value")
    # Same as _quantize: divide by the scale, saturate, round half to even (one pass for all four).
    raw = np.minimum(np.maximum(np.rint(x / _CMD_SCALES), _CMD_LO), _CMD_HI).astype(np.int64).tolist()
    pack = _JOINT.pack
    return [
        Frame(JOINT_CMD_BASE + node, pack(_mode(m) | seq_bits, q, qd, tau, g))
        for node, m, q, qd, tau, g in zip(ACTUATOR_NODES, modes, *raw)
    ]


def encode_joint_state(node: int, state: JointState) -> Frame:
    """JOINT_STATE frame 0x180 + node (8 bytes), as an actuator sends it."""
    return Frame(
        JOINT_STATE_BASE + _actuator(node),
        _JOINT.pack(
            _mode(state.mode) | _uint(state.seq, 15, "seq") << 4,
            _quantize(state.q, Q_SCALE, _I16_MIN, _I16_MAX, "q"),
            _quantize(state.qd, QD_SCALE, _I16_MIN, _I16_MAX, "qd"),
            _quantize(state.tau, TAU_SCALE, _I16_MIN, _I16_MAX, "tau"),
            _fault(state.fault),
        ),
    )


def encode_joint_health(node: int, health: JointHealth) -> Frame:
    """JOINT_HEALTH frame 0x200 + node (8 bytes). uptime is taken modulo 256 s."""
    try:
        uptime = operator.index(health.uptime) % 256
    except TypeError:
        raise FrameError(f"uptime must be an integer number of seconds, got {health.uptime!r}") from None
    try:
        rx_errors = min(operator.index(health.rx_error_count), 255)
    except TypeError:
        raise FrameError(f"rx_error_count must be an integer, got {health.rx_error_count!r}") from None
    if rx_errors < 0:
        raise FrameError(f"rx_error_count = {rx_errors} is negative")
    return Frame(
        JOINT_HEALTH_BASE + _actuator(node),
        _HEALTH.pack(
            _quantize(health.winding_temp, 1.0, 0, 255, "winding_temp", TEMP_OFFSET),
            _quantize(health.driver_temp, 1.0, 0, 255, "driver_temp", TEMP_OFFSET),
            _quantize(health.bus_voltage, VOLTAGE_SCALE, 0, 0xFFFF, "bus_voltage"),
            _fault(health.fault),
            _uint(health.warning, 0xFF, "warning"),
            rx_errors,
            uptime,
        ),
    )


def _status_seq(status: int, seq: int) -> int:
    return _uint(status, 15, "status") | _uint(seq, 15, "seq") << 4


def encode_imu_accel(accel: ImuAccel) -> Frame:
    """IMU_ACCEL frame 0x300 (8 bytes), as the sense board sends it."""
    if len(accel.contacts) != 4:
        raise FrameError(f"contacts needs 4 flags, got {len(accel.contacts)}")
    contacts = sum(1 << i for i, c in enumerate(accel.contacts) if c)
    if accel.contacts_valid:
        contacts |= _CONTACTS_VALID_BIT
    return Frame(
        IMU_ACCEL_ID,
        _IMU.pack(*_triple(accel.accel, ACCEL_SCALE, "accel"), contacts, _status_seq(accel.status, accel.seq)),
    )


def encode_imu_gyro(gyro: ImuGyro) -> Frame:
    """IMU_GYRO frame 0x301 (8 bytes), as the sense board sends it."""
    return Frame(
        IMU_GYRO_ID,
        _IMU.pack(
            *_triple(gyro.gyro, GYRO_SCALE, "gyro"),
            _quantize(gyro.temperature, 1.0, 0, 255, "temperature", TEMP_OFFSET),
            _status_seq(gyro.status, gyro.seq),
        ),
    )


def encode_imu_meta(meta: ImuMeta) -> Frame:
    """IMU_META frame 0x302 (8 bytes), as the sense board sends it. clock_us is taken modulo 2^32."""
    try:
        clock = operator.index(meta.clock_us) & 0xFFFFFFFF
    except TypeError:
        raise FrameError(f"clock_us must be an integer number of microseconds, got {meta.clock_us!r}") from None
    flags = _uint(meta.flags, 0xFF, "IMU flags")
    if flags & ~IMU_FLAG_MASK:
        raise FrameError(f"IMU flags 0x{flags:02x} set reserved bits 3-7")
    return Frame(IMU_META_ID, _IMU_META.pack(_uint(meta.samples, 255, "samples"), flags, clock, 0,
                                             _uint(meta.seq, 15, "seq") << 4))


def _f32(value: float, name: str) -> float:
    """``value`` as the float32 the frame carries; NaN, Inf and values beyond float32 refused."""
    try:
        finite = math.isfinite(value)
    except TypeError:
        raise FrameError(f"{name} must be a real number, got {value!r}") from None
    if not finite or abs(value) > _F32_MAX:
        raise FrameError(f"{name} is {value}; refusing to encode a value float32 cannot hold")
    return value


def encode_config_write(node: int, write: ConfigWrite) -> Frame:
    """CONFIG_WRITE frame 0x400 + node (8 bytes) for actuator ``node`` (1..10)."""
    value = 0.0 if write.read_only else _f32(write.value, "config value")
    return Frame(CONFIG_WRITE_BASE + _actuator(node),
                 _CONFIG.pack(_uint(write.register, 255, "register"), int(bool(write.read_only)), value, 0))


def encode_config_reply(node: int, reply: ConfigReply) -> Frame:
    """CONFIG_REPLY frame 0x480 + node (8 bytes), as an actuator sends it."""
    result = _uint(reply.result, 255, "config result")
    if result >= len(_CONFIG_RESULTS):
        raise FrameError(f"config result {reply.result!r} is not one of {[r.name for r in ConfigResult]}")
    return Frame(CONFIG_REPLY_BASE + _actuator(node),
                 _CONFIG.pack(_uint(reply.register, 255, "register"), result, _f32(reply.value, "config value"), 0))


# --- decoders (payload only; the node is in the id, see decode_frame) -------


def decode_nmt(data: Bytes) -> Nmt:
    """Payload of frame 0x000."""
    _check_length(data, _NMT.size, "NMT")
    command, target = _NMT.unpack(data)
    if command >= len(_NMT_COMMANDS):
        raise FrameError(f"NMT has unknown command {command}")
    if target not in _NMT_TARGETS:
        raise FrameError(f"NMT has unknown target node {target}")
    return Nmt(_NMT_COMMANDS[command], target)


def decode_sync(data: Bytes) -> Sync:
    """Payload of frame 0x080."""
    _check_length(data, _SYNC.size, "SYNC")
    (b0,) = _SYNC.unpack(data)
    if b0 & 0xF0:
        raise FrameError(f"SYNC byte 0x{b0:02x} sets reserved bits 4-7")
    return Sync(b0)


def decode_joint_command(data: Bytes) -> JointCommand:
    """Payload of JOINT_CMD (0x100 + node)."""
    _check_length(data, _JOINT.size, "JOINT_CMD")
    b0, q, qd, tau, gain = _JOINT.unpack(data)
    return JointCommand(
        _decode_mode(b0 & 0x0F, "JOINT_CMD"), b0 >> 4, q * Q_SCALE, qd * QD_SCALE, tau * TAU_SCALE, gain / GAIN_SCALE_STEPS
    )


def decode_joint_state(data: Bytes) -> JointState:
    """Payload of JOINT_STATE (0x180 + node)."""
    _check_length(data, _JOINT.size, "JOINT_STATE")
    b0, q, qd, tau, fault = _JOINT.unpack(data)
    if fault & ~FAULT_MASK:
        raise FrameError(f"JOINT_STATE fault 0x{fault:02x} sets reserved bit 7")
    return JointState(_decode_mode(b0 & 0x0F, "JOINT_STATE"), b0 >> 4, q * Q_SCALE, qd * QD_SCALE, tau * TAU_SCALE, Fault(fault))


def decode_joint_health(data: Bytes) -> JointHealth:
    """Payload of JOINT_HEALTH (0x200 + node)."""
    _check_length(data, _HEALTH.size, "JOINT_HEALTH")
    t_wind, t_drv, volts, fault, warning, rx_errors, uptime = _HEALTH.unpack(data)
    if fault & ~FAULT_MASK:
        raise FrameError(f"JOINT_HEALTH fault 0x{fault:02x} sets reserved bit 7")
    return JointHealth(
        t_wind + TEMP_OFFSET, t_drv + TEMP_OFFSET, volts * VOLTAGE_SCALE, Fault(fault), warning, rx_errors, uptime
    )


def decode_imu_accel(data: Bytes) -> ImuAccel:
    """Payload of IMU_ACCEL (0x300)."""
    _check_length(data, _IMU.size, "IMU_ACCEL")
    ax, ay, az, contacts, b7 = _IMU.unpack(data)
    if contacts & 0x70:
        raise FrameError(f"IMU_ACCEL contact byte 0x{contacts:02x} sets reserved bits 4-6")
    return ImuAccel(
        (ax * ACCEL_SCALE, ay * ACCEL_SCALE, az * ACCEL_SCALE),
        (bool(contacts & 1), bool(contacts & 2), bool(contacts & 4), bool(contacts & 8)),
        bool(contacts & _CONTACTS_VALID_BIT),
        b7 & 0x0F,
        b7 >> 4,
    )


def decode_imu_gyro(data: Bytes) -> ImuGyro:
    """Payload of IMU_GYRO (0x301)."""
    _check_length(data, _IMU.size, "IMU_GYRO")
    wx, wy, wz, temp, b7 = _IMU.unpack(data)
    return ImuGyro((wx * GYRO_SCALE, wy * GYRO_SCALE, wz * GYRO_SCALE), temp + TEMP_OFFSET, b7 & 0x0F, b7 >> 4)


def decode_imu_meta(data: Bytes) -> ImuMeta:
    """Payload of IMU_META (0x302)."""
    _check_length(data, _IMU_META.size, "IMU_META")
    samples, flags, clock, b6, b7 = _IMU_META.unpack(data)
    if flags & ~IMU_FLAG_MASK:
        raise FrameError(f"IMU_META flags 0x{flags:02x} set reserved bits 3-7")
    if b6 or b7 & 0x0F:
        raise FrameError("IMU_META sets reserved byte 6 or bits 0-3 of byte 7")
    return ImuMeta(samples, ImuFlag(flags), clock, b7 >> 4)


def _decode_config(data: Bytes, frame: str):
    _check_length(data, _CONFIG.size, frame)
    register, b1, value, reserved = _CONFIG.unpack(data)
    if reserved:
        raise FrameError(f"{frame} sets reserved bytes 6-7")
    if not math.isfinite(value):
        raise FrameError(f"{frame} carries a non-finite value")
    return register, b1, value


def decode_config_write(data: Bytes) -> ConfigWrite:
    """Payload of CONFIG_WRITE (0x400 + node). The register is not checked:
    answering an unknown one is the actuator's part."""
    register, b1, value = _decode_config(data, "CONFIG_WRITE")
    if b1 > 1:
        raise FrameError(f"CONFIG_WRITE byte 1 is {b1}, expected 0 (write) or 1 (read only)")
    return ConfigWrite(register, bool(b1), value)


def decode_config_reply(data: Bytes) -> ConfigReply:
    """Payload of CONFIG_REPLY (0x480 + node)."""
    register, b1, value = _decode_config(data, "CONFIG_REPLY")
    if b1 >= len(_CONFIG_RESULTS):
        raise FrameError(f"CONFIG_REPLY has unknown result {b1}")
    return ConfigReply(register, _CONFIG_RESULTS[b1], value)


# --- dispatcher ------------------------------------------------------------

_DISPATCH: dict[int, tuple[FrameKind, int, Callable[[Bytes], FrameValue]]] = {
    NMT_ID: (FrameKind.NMT, ALL_NODES, decode_nmt),
    SYNC_ID: (FrameKind.SYNC, ALL_NODES, decode_sync),
    IMU_ACCEL_ID: (FrameKind.IMU_ACCEL, SENSE_NODE, decode_imu_accel),
    IMU_GYRO_ID: (FrameKind.IMU_GYRO, SENSE_NODE, decode_imu_gyro),
    IMU_META_ID: (FrameKind.IMU_META, SENSE_NODE, decode_imu_meta),
}
for _n in ACTUATOR_NODES:
    _DISPATCH[JOINT_CMD_BASE + _n] = (FrameKind.JOINT_CMD, _n, decode_joint_command)
    _DISPATCH[JOINT_STATE_BASE + _n] = (FrameKind.JOINT_STATE, _n, decode_joint_state)
    _DISPATCH[JOINT_HEALTH_BASE + _n] = (FrameKind.JOINT_HEALTH, _n, decode_joint_health)
    _DISPATCH[CONFIG_WRITE_BASE + _n] = (FrameKind.CONFIG_WRITE, _n, decode_config_write)
    _DISPATCH[CONFIG_REPLY_BASE + _n] = (FrameKind.CONFIG_REPLY, _n, decode_config_reply)
del _n

KNOWN_IDS = frozenset(_DISPATCH)


def decode_frame(arbitration_id: int, data: Bytes) -> DecodedFrame:
    """Decode any BRUCE-CAN v1.1 frame: (kind, node, value).

    Raises UnknownFrameId for an id the spec does not define, FrameError for
    a payload of the wrong length or with invalid content.
    """
    try:
        kind, node, decode = _DISPATCH[arbitration_id]
    except (KeyError, TypeError):
        raise UnknownFrameId(f"arbitration id {arbitration_id!r} is not a BRUCE-CAN v1.1 frame") from None
    try:
        return DecodedFrame(kind, node, decode(data))
    except FrameError as e:
        raise type(e)(f"id 0x{arbitration_id:03x}: {e}") from None
