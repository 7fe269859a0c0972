"""LCM messages: round trips, memq:// publish/subscribe, and committed bindings equal to lcm-gen's output."""

import filecmp
from pathlib import Path

import pytest

from bruce_drake.hardware import protocol
from bruce_drake.hardware.lcmtypes import lcmt_bruce_command, lcmt_bruce_operator, lcmt_bruce_status, regenerate
from bruce_drake.models import joints


def _command():
    msg = lcmt_bruce_command()
    msg.utime = 1_234_567_890
    msg.seq = 42
    msg.mode = [lcmt_bruce_command.MODE_IMPEDANCE] * 9 + [lcmt_bruce_command.MODE_DAMP]
    msg.q_des = [0.1 * i for i in range(10)]
    msg.v_des = [-0.2 * i for i in range(10)]
    msg.tau_ff = [0.5 - 0.1 * i for i in range(10)]
    msg.kp_motor = [30.0 + i for i in range(10)]
    msg.kd_motor = [1.0 + 0.01 * i for i in range(10)]
    return msg


def _status():
    msg = lcmt_bruce_status()
    msg.utime = 9_876_543_210
    msg.seq = 7
    msg.command_seq = 42
    msg.q = [0.01 * i for i in range(10)]
    msg.v = [-0.03 * i for i in range(10)]
    msg.tau = [0.2 * i for i in range(10)]
    msg.fault = [0] * 9 + [int(protocol.Fault.OVERHEAT | protocol.Fault.INITIALIZATION)]
    msg.reply_age = [1e-3 * (i + 1) for i in range(10)]
    msg.driver_state = lcmt_bruce_status.STATE_DAMPING
    msg.frames_sent, msg.frames_received, msg.replies_stale = 2**40, 2**40 - 3, 5
    msg.frames_rejected, msg.bus_errors, msg.ticks_skipped = 1, 0, 12
    msg.imu_accel = [0.1, -0.2, 9.81]
    msg.imu_gyro = [0.01, 0.02, -0.03]
    msg.imu_samples, msg.imu_flags = 255, int(protocol.ImuFlag.OUT_OF_RANGE | protocol.ImuFlag.RESTARTED)
    msg.contacts = [True, False, False, True]
    msg.contacts_valid = True
    msg.reason, msg.reason_text, msg.closed = lcmt_bruce_status.REASON_REPLY_TIMEOUT, "node 4: newest reply", True
    msg.node_age = [1e-3 * i for i in range(11)]
    msg.operator_seq, msg.operator_reply = 1_797_000_000_000, "clear: DISABLED"
    msg.replies_missing, msg.commands_stale, msg.commands_rejected = 3, 2, 1
    return msg


def _operator():
    msg = lcmt_bruce_operator()
    msg.utime, msg.seq = 5, 1_797_000_000_001
    msg.request, msg.sender = lcmt_bruce_operator.REQUEST_ESTOP, "op@bench"
    return msg


def _fields(msg):
    """Field values, arrays as lists (decode gives tuples, construction lists)."""
    return {name: list(v) if isinstance(v, (list, tuple)) else v for name in msg.__slots__ for v in [getattr(msg, name)]}


@pytest.mark.parametrize("make", [_command, _status, _operator])
def test_encode_decode_round_trip(make):
    msg = make()
    decoded = type(msg).decode(msg.encode())
    assert _fields(decoded) == _fields(msg)


def test_arrays_follow_joint_and_contact_naming():
    assert lcmt_bruce_command.NUM_JOINTS == lcmt_bruce_status.NUM_JOINTS == joints.NUM_JOINTS
    for msg in (lcmt_bruce_command(), lcmt_bruce_status()):
        for name, dims in zip(msg.__slots__, msg.__dimensions__):
            if dims is not None and name not in ("imu_accel", "imu_gyro", "contacts", "node_age"):
                assert dims == [joints.NUM_JOINTS], name
    assert lcmt_bruce_status.__dimensions__[lcmt_bruce_status.__slots__.index("contacts")] == [joints.NUM_CONTACTS]
    # Every BRUCE-CAN node: the actuators, then the sense board.
    assert lcmt_bruce_status.__dimensions__[lcmt_bruce_status.__slots__.index("node_age")] == [
        lcmt_bruce_status.NUM_NODES] == [len(protocol.ACTUATOR_NODES) + 1]


def test_reason_and_state_constants_match_the_driver():
    from bruce_drake.hardware.driver import DriverState, Reason

    for reason in Reason:
        assert getattr(lcmt_bruce_status, f"REASON_{reason.name}") == reason
    assert lcmt_bruce_status.STATE_DAMPING == DriverState.DAMP
    assert lcmt_bruce_status.STATE_ENABLED == DriverState.ENABLED


def test_mode_constants_match_the_can_protocol():
    assert lcmt_bruce_command.MODE_DAMP == protocol.Mode.DAMP
    assert lcmt_bruce_command.MODE_IMPEDANCE == protocol.Mode.IMPEDANCE
    assert lcmt_bruce_command.MODE_TORQUE_ONLY == protocol.Mode.TORQUE_ONLY


def test_imu_flag_values_match_the_can_protocol():
    # The .lcm file documents IMU_META's bits by value (lcm has no enums).
    assert (protocol.ImuFlag.OUT_OF_RANGE, protocol.ImuFlag.MISSED, protocol.ImuFlag.RESTARTED) == (1, 2, 4)


def test_decode_refuses_the_other_type():
    with pytest.raises(ValueError):
        lcmt_bruce_status.decode(_command().encode())


def test_publish_subscribe_through_memq():
    lcm = pytest.importorskip("lcm")
    lc = lcm.LCM("memq://")
    received = {}

    def on(channel, data):
        received[channel] = data

    lc.subscribe("BRUCE_COMMAND", on)
    lc.subscribe("BRUCE_STATUS", on)
    lc.publish("BRUCE_COMMAND", _command().encode())
    lc.publish("BRUCE_STATUS", _status().encode())
    for _ in range(2):
        assert lc.handle_timeout(1000) > 0
    assert _fields(lcmt_bruce_command.decode(received["BRUCE_COMMAND"])) == _fields(_command())
    assert _fields(lcmt_bruce_status.decode(received["BRUCE_STATUS"])) == _fields(_status())


def test_committed_bindings_equal_fresh_lcm_gen_output(tmp_path):
    lcm_gen = regenerate.find_lcm_gen()
    if lcm_gen is None:
        pytest.skip("lcm-gen not installed")
    fresh = regenerate.generate(tmp_path, lcm_gen)
    committed = Path(regenerate.__file__).parent / regenerate.PACKAGE
    fresh_files = sorted(f.name for f in fresh.glob("*.py"))
    assert fresh_files == sorted(f.name for f in committed.glob("*.py"))
    _, mismatch, errors = filecmp.cmpfiles(fresh, committed, fresh_files, shallow=False)
    assert not mismatch and not errors, (
        f"{mismatch + errors} differ from lcm-gen's output; run bruce_drake/hardware/lcmtypes/regenerate.sh and commit"
    )
