"""BRUCE-CAN v1.1 end to end on the virtual bus: IMU means with their sample
count, and the configuration registers written and read back before ENABLE."""

import can
import numpy as np
import pytest
from hw_harness import PERIOD, Q_STAND, Rig, hold_command

from bruce_drake.hardware import protocol as P
from bruce_drake.hardware.driver import DriverError, DriverState, Reason
from bruce_drake.hardware.emulator import HeldPhysics


class VibratingPhysics(HeldPhysics):
    """A held robot whose accelerometer x alternates +-a from sample to sample:
    one sample per SYNC would alias it, the mean of two is exactly zero."""

    def __init__(self, a=1.0):
        super().__init__(Q_STAND)
        self.a, self._sign = a, 1.0

    def read_imu(self):
        self._sign = -self._sign
        x = super().read_imu()
        x[0] = self._sign * self.a
        return x


@pytest.fixture
def rig():
    r = Rig()
    yield r
    r.close()


def test_imu_frames_carry_the_mean_since_the_previous_sync_and_its_count():
    rig = Rig()
    try:
        rig.emulator.physics = VibratingPhysics(a=1.0)
        s = rig.tick(5)
        assert s.imu_samples == 2  # 1 kHz samples, 500 Hz cycle
        assert s.imu[0] == 0.0 and s.imu[2] == pytest.approx(9.81, abs=0.01)
        assert s.imu_flags == 0 and s.counters.missing == 0
    finally:
        rig.close()


def test_imu_out_of_range_sample_is_left_out_and_flagged():
    rig = Rig()
    try:
        rig.emulator.physics = VibratingPhysics(a=100.0)  # beyond what IMU_ACCEL carries (65.5 m/s^2)
        s = rig.tick(3)
        assert s.imu_samples == 0 and s.imu_flags & P.ImuFlag.OUT_OF_RANGE
    finally:
        rig.close()


def test_an_imu_that_takes_no_sample_damps(rig):
    rig.enable()
    rig.emulator.faults.imu_stalled = True
    s = rig.tick(1, command=hold_command())
    assert s.imu_samples == 0 and s.imu_flags & P.ImuFlag.MISSED
    s = rig.tick(int(rig.settings.max_reply_age_s / PERIOD) + 1, command=hold_command())
    assert s.state == DriverState.DAMP and s.reason == Reason.SENSE_TIMEOUT
    assert "no sample" in s.reason_text


def test_enable_writes_the_configured_registers(rig):
    emu = rig.emulator
    emu.kp_register[:] = 10.0  # power-on values that differ from the configuration
    emu.watchdog_register[:] = 0.1
    emu.torque_limit_register[:] = 1.0
    s = rig.enable()
    assert s.state == DriverState.ENABLED
    np.testing.assert_array_equal(emu.kp_register, rig.settings.kp_register)
    np.testing.assert_allclose(emu.watchdog_register, rig.settings.actuator_watchdog_s, rtol=1e-6)
    np.testing.assert_allclose(emu.torque_limit_register, rig.settings.motor_torque_limit, rtol=1e-6)


def test_a_register_that_does_not_read_back_refuses_enable_naming_node_and_register(rig):
    rig.emulator.kd_register[3] = 0.25
    rig.emulator.faults.config_ignored = {(4, P.Register.KD)}
    rig.tick(2)
    with pytest.raises(DriverError, match=r"node 4 register kd: configured 1, reads back 0.25"):
        rig.driver.enable()
    assert rig.driver.state == DriverState.DISABLED
    rig.emulator.faults.config_ignored = set()
    rig.driver.enable()  # the register written again, now it holds
    assert rig.driver.state == DriverState.ENABLED


def test_a_register_out_of_range_refuses_enable():
    rig = Rig(actuator_watchdog_s=5.0)  # the register holds 1..1000 ms
    try:
        rig.tick(2)
        with pytest.raises(DriverError, match="register watchdog: write answered OUT_OF_RANGE"):
            rig.driver.enable()
    finally:
        rig.close()


def test_actuator_refuses_a_config_write_unless_disabled(rig):
    rig.enable()
    frame = P.encode_config_write(2, P.ConfigWrite(P.Register.KP, False, 5.0))
    rig.host_buses[0].send(can.Message(arbitration_id=frame.arbitration_id, data=frame.data, is_extended_id=False))
    rig.emulator.service()
    assert rig.emulator.kp_register[1] == rig.settings.kp_register[1]
    assert rig.emulator.fault[1] & P.Fault.INITIALIZATION
