"""The fault matrix: driver and emulated actuators on a virtual bus, one injected clock.

Each test ends in the expected state with nothing unsafe sent: after a fault
that calls for damping, every frame the actuators receive is DAMP (and they
are latched DAMP themselves); otherwise every command stays finite, within the
torque limit, with gain_scale in [0, 1].
"""

import math

import can
import numpy as np
import pytest
from hw_harness import PERIOD, Q_STAND, Rig, assert_damping_after, assert_nothing_unsafe, hold_command

from bruce_drake.hardware import protocol as P
from bruce_drake.hardware.driver import DriverError, DriverState
from bruce_drake.hardware.emulator import ActuatorState
from bruce_drake.models.transmission import ankle_range


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def enabled(rig):
    s = rig.enable()
    assert s.state == DriverState.ENABLED, s.damp_reason
    assert all(st == ActuatorState.ENABLED for st in rig.emulator.state)
    return len(rig.emulator.log)


def latched_damp(rig):
    assert rig.driver.state == DriverState.DAMP
    assert all(st == ActuatorState.DAMP for st in rig.emulator.state)


def test_normal_operation_follows_the_command(rig):
    start = enabled(rig)
    s = rig.tick(20, command=hold_command())
    assert s.state == DriverState.ENABLED
    np.testing.assert_allclose(s.q, Q_STAND, atol=2e-4)
    c = s.counters
    assert c.stale == c.rejected == c.bus_errors == c.missing == 0
    assert c.received >= 13 * c.cycles  # 10 joint states + 3 sense-board frames per cycle, and JOINT_HEALTH
    cmds = rig.sent_since(start)
    assert {v.mode for _, _, v in cmds} == {P.Mode.IMPEDANCE}
    assert_nothing_unsafe(cmds)


def test_start_guard_holds_the_measured_pose_and_ignores_commands(rig):
    rig.tick(2)
    rig.driver.enable()
    start = len(rig.emulator.log)
    far = hold_command(q=Q_STAND + 0.3, tau=2.0)
    rig.tick(int(rig.settings.start_guard_s / PERIOD) - 1, command=far)
    cmds = rig.sent_since(start)
    p_hold = rig.driver.tx.joint_to_motor_position(Q_STAND)
    for _, node, v in cmds:
        assert v.tau_ff == 0.0 and v.qd_des == 0.0
        assert v.q_des == pytest.approx(p_hold[node - 1], abs=2e-4)
    rig.tick(3, command=far)
    assert rig.sent_since(start)[-1][2].tau_ff != 0.0  # the command is taken after the guard


def test_enable_refused_without_fresh_replies_and_from_damp(rig):
    with pytest.raises(DriverError, match="no fresh reply"):
        rig.driver.enable()  # nothing heard yet
    rig.tick(2)
    rig.driver.damp("test")
    with pytest.raises(DriverError, match="only from DISABLED"):
        rig.driver.enable()


def test_one_reply_dropped_is_tolerated(rig):
    start = enabled(rig)
    rig.emulator.faults.drop = {4}
    s = rig.tick(2, command=hold_command())
    assert s.state == DriverState.ENABLED
    assert s.counters.missing == 2
    assert s.reply_age[3] > PERIOD  # the knee joint depends on motor 4
    rig.emulator.faults.drop = set()
    s = rig.tick(1, command=hold_command())
    assert s.state == DriverState.ENABLED and s.reply_age[3] < PERIOD
    assert_nothing_unsafe(rig.sent_since(start))


def test_one_actuator_silent_beyond_the_reply_age_damps(rig):
    enabled(rig)
    rig.emulator.faults.drop = {7}
    rig.tick(int(rig.settings.max_reply_age_s / PERIOD) + 2, command=hold_command())
    assert rig.driver.state == DriverState.DAMP
    assert "node 7" in rig.driver.damp_reason
    mark = len(rig.emulator.log)
    rig.tick(3, command=hold_command())
    latched_damp(rig)
    assert_damping_after(rig, mark)


def test_all_replies_dropped_damps_within_the_reply_age(rig):
    enabled(rig)
    rig.emulator.faults.drop = set(range(1, 11)) | {P.SENSE_NODE}
    ticks = 0
    while rig.driver.state == DriverState.ENABLED:
        rig.tick(1, command=hold_command())
        ticks += 1
        assert ticks < 20
    assert ticks * PERIOD <= rig.settings.max_reply_age_s + 2 * PERIOD
    mark = len(rig.emulator.log)
    rig.tick(2, command=hold_command())
    latched_damp(rig)
    assert_damping_after(rig, mark)


def test_replies_late_at_the_deadline_are_stale_and_damp(rig):
    enabled(rig)
    rig.emulator.faults.late = True  # every reply arrives after the host's deadline
    rig.tick(3, command=hold_command())
    assert rig.status.counters.stale > 0  # they show up next cycle with the old seq
    rig.tick(int(rig.settings.max_reply_age_s / PERIOD), command=hold_command())
    assert rig.driver.state == DriverState.DAMP
    mark = len(rig.emulator.log)
    rig.tick(2, command=hold_command())
    latched_damp(rig)
    assert_damping_after(rig, mark)


@pytest.mark.parametrize("fault", ["corrupt", "short"])
def test_corrupt_or_short_payload_is_rejected_and_never_used(rig, fault):
    enabled(rig)
    setattr(rig.emulator.faults, fault, {2})
    s = rig.tick(2, command=hold_command())
    assert s.counters.rejected == 2
    assert s.state == DriverState.ENABLED
    rig.tick(int(rig.settings.max_reply_age_s / PERIOD), command=hold_command())
    assert rig.driver.state == DriverState.DAMP and "node 2" in rig.driver.damp_reason


def test_duplicated_reply_counts_stale_and_is_ignored(rig):
    start = enabled(rig)
    rig.emulator.faults.duplicate = {5}
    s = rig.tick(3, command=hold_command())
    assert s.counters.stale == 3
    assert s.state == DriverState.ENABLED
    assert_nothing_unsafe(rig.sent_since(start))


def test_stale_seq_replies_are_never_accepted(rig):
    enabled(rig)
    rig.emulator.faults.stale_seq = {1, 6}
    rig.tick(int(rig.settings.max_reply_age_s / PERIOD) + 2, command=hold_command())
    assert rig.status.counters.stale > 0
    assert rig.driver.state == DriverState.DAMP
    latched_damp(rig)


def test_fault_bits_in_a_reply_latch_damp(rig):
    enabled(rig)
    rig.emulator.faults.fault_bits = {3: P.Fault.OVERHEAT}
    rig.tick(1, command=hold_command())
    assert rig.driver.state == DriverState.DAMP and "OVERHEAT" in rig.driver.damp_reason
    mark = len(rig.emulator.log)
    rig.tick(2, command=hold_command())
    latched_damp(rig)
    assert_damping_after(rig, mark)
    assert rig.status.fault[2] & P.Fault.OVERHEAT


def test_send_error_bus_off_damps_and_actuator_watchdog_catches_it(rig):
    enabled(rig)
    for bus in rig.host_buses:
        bus.bus_off = True
    rig.tick(1, command=hold_command())
    assert rig.driver.state == DriverState.DAMP and "send failed" in rig.driver.damp_reason
    assert rig.status.counters.bus_errors >= 1
    # Nothing reaches the actuators now; their own watchdog damps them.
    rig.tick(int(rig.emulator.watchdog_s / PERIOD) + 2, command=hold_command())
    latched_damp(rig)
    for bus in rig.host_buses:
        bus.bus_off = False
    mark = len(rig.emulator.log)
    rig.tick(2, command=hold_command())
    assert_damping_after(rig, mark)


def test_error_frame_is_counted_and_the_cycle_goes_on(rig):
    start = enabled(rig)
    rig.device_buses[0].send(can.Message(arbitration_id=0, is_error_frame=True, data=b""))
    s = rig.tick(2, command=hold_command())
    assert s.counters.bus_errors == 1
    assert s.state == DriverState.ENABLED
    assert_nothing_unsafe(rig.sent_since(start))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_command_is_refused_and_damps(rig, bad):
    enabled(rig)
    cmd = hold_command()
    cmd[25] = bad
    mark = len(rig.emulator.log)
    assert not rig.driver.set_command(cmd)
    rig.tick(3)
    latched_damp(rig)
    assert rig.status.counters.commands_rejected == 1
    assert_damping_after(rig, mark)


def test_out_of_range_command_is_clamped(rig):
    start = enabled(rig)
    cmd = hold_command(q=Q_STAND + 10.0, tau=500.0)
    cmd[10:20] = 1e3  # v_des
    cmd[30:40] = -5.0  # negative kp
    s = rig.tick(3, command=cmd)
    assert s.state == DriverState.ENABLED
    assert s.counters.clamped == 3
    cmds = rig.sent_since(start)[-10:]
    assert_nothing_unsafe(cmds, limit=rig.settings.motor_torque_limit)
    assert max(abs(v.tau_ff) for _, _, v in cmds) == pytest.approx(rig.settings.motor_torque_limit, abs=1e-3)
    q_clamped = np.clip(Q_STAND + 10.0, rig.settings.q_min, rig.settings.q_max)
    for knee, ankle in ((3, 4), (8, 9)):
        q_clamped[ankle] = np.clip(q_clamped[ankle], *ankle_range(q_clamped[knee]))
    p_clamped = rig.driver.tx.joint_to_motor_position(q_clamped)
    pd_clamped = rig.driver.tx.joint_to_motor_velocity(np.full(10, rig.settings.max_joint_velocity))
    for _, node, v in cmds:
        assert v.gain_scale == 0.0  # kp clamped to 0 allows no actuator stiffness
        assert v.q_des == pytest.approx(p_clamped[node - 1], abs=1e-4)  # q_des at the joint limits
        assert v.qd_des == pytest.approx(pd_clamped[node - 1], abs=1e-3)


def test_command_input_silence_damps(rig):
    enabled(rig)
    rig.tick(1, command=hold_command())
    ticks = 0
    while rig.driver.state == DriverState.ENABLED:
        rig.tick(1)  # no new command
        ticks += 1
        assert ticks < 100
    assert "command input silent" in rig.driver.damp_reason
    assert ticks * PERIOD == pytest.approx(rig.settings.command_timeout_s, abs=2 * PERIOD)
    rig.tick(2)
    latched_damp(rig)


def test_e_stop_frame_on_the_bus_latches_damp(rig):
    enabled(rig)
    button = rig.device_buses[0]  # any other node on the bus
    button.send(can.Message(arbitration_id=P.NMT_ID, data=bytes([P.NmtCommand.DAMP, 0]), is_extended_id=False))
    rig.tick(1, command=hold_command())
    assert rig.driver.state == DriverState.DAMP and "e-stop" in rig.driver.damp_reason
    mark = len(rig.emulator.log)
    rig.tick(2, command=hold_command())
    latched_damp(rig)
    assert_damping_after(rig, mark)


def test_restart_after_clear_and_enable(rig):
    enabled(rig)
    rig.driver.damp("operator")
    rig.tick(3, command=hold_command())
    latched_damp(rig)
    with pytest.raises(DriverError):
        rig.driver.enable()  # DAMP is latched
    rig.driver.clear()
    assert rig.driver.state == DriverState.DISABLED
    rig.tick(1)  # fresh, fault-free replies after CLEAR_FAULT
    assert all(st == ActuatorState.DISABLED for st in rig.emulator.state)
    assert not rig.status.fault.any()
    mark = enabled(rig)
    s = rig.tick(5, command=hold_command())
    assert s.state == DriverState.ENABLED
    assert {v.mode for _, _, v in rig.sent_since(mark)} == {P.Mode.IMPEDANCE}


def test_damping_sent_on_exception_and_keyboard_interrupt():
    for exc in (RuntimeError("controller crashed"), KeyboardInterrupt()):
        rig = Rig()
        rig.enable()
        with pytest.raises(type(exc)):
            with rig.driver:
                rig.tick(1, command=hold_command())
                raise exc
        rig.emulator.service()
        latched_damp(rig)
        sent = rig.host_buses[0].sent
        nmt = [m for m in sent if m.arbitration_id == P.NMT_ID]
        assert bytes(nmt[-1].data) == bytes([P.NmtCommand.DAMP, 0])
        rig.emulator.close()


def test_two_buses_route_nodes_by_the_map():
    rig = Rig(two_buses=True)
    try:
        s = rig.enable()
        assert s.state == DriverState.ENABLED
        ids0 = {m.arbitration_id for m in rig.host_buses[0].sent}
        ids1 = {m.arbitration_id for m in rig.host_buses[1].sent}
        per_node = (P.JOINT_CMD_BASE, P.CONFIG_WRITE_BASE)
        assert ids0 == {P.NMT_ID, P.SYNC_ID, *(b + n for b in per_node for n in range(1, 6))}
        assert ids1 == {P.NMT_ID, *(b + n for b in per_node for n in range(6, 11))}
        assert s.counters.missing == 0
    finally:
        rig.close()


def test_gain_scale_and_host_residual_realize_the_requested_gains(rig):
    enabled(rig)
    kp = np.linspace(0.0, 60.0, 10)  # registers are 40: some below, some above
    kd = np.full(10, 0.5)
    s = rig.tick(1, command=hold_command(kp=kp, kd=kd))
    p_des, pd_des, tau_m, scale = rig.driver.motor_command(hold_command(kp=kp, kd=kd))
    expected = np.floor(np.clip(np.minimum(kp / 40.0, kd / 1.0), 0, 1) * 255) / 255
    np.testing.assert_allclose(scale, expected)
    assert s.state == DriverState.ENABLED


def test_joint_health_arrives_at_its_rate_and_costs_no_reply(rig):
    enabled(rig)
    rig.tick(60, command=hold_command())
    health = rig.driver.health
    assert sorted(health) == list(range(1, 11))
    assert health[1].bus_voltage == pytest.approx(24.0) and health[1].fault == P.Fault.NONE
    c = rig.status.counters
    assert c.missing == c.stale == c.rejected == 0


def test_enable_on_a_bus_that_is_off_ends_in_damp(rig):
    rig.tick(2)
    for bus in rig.host_buses:
        bus.bus_off = True
    with pytest.raises(DriverError, match="could not be sent"):
        rig.driver.enable()
    assert rig.driver.state == DriverState.DAMP
    for bus in rig.host_buses:
        bus.bus_off = False
    rig.tick(2)
    assert all(st != ActuatorState.ENABLED for st in rig.emulator.state)


def test_ankle_command_is_clamped_to_its_knee_dependent_range(rig):
    enabled(rig)
    q = Q_STAND.copy()
    q[4] = q[9] = 1.4  # within the box limit (1.5), beyond the linkage's range at this knee
    p_des, *_ = rig.driver.motor_command(hold_command(q=q))
    q_sent = rig.driver.tx.motor_to_joint_position(p_des)
    assert q_sent[4] == pytest.approx(ankle_range(q[3])[1]) and q_sent[9] == pytest.approx(ankle_range(q[8])[1])
    rig.tick(1, command=hold_command(q=q))
    assert rig.status.counters.clamped == 2  # the call above, and the cycle
