import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.analysis import Simulator

from bruce_drake.systems.sensors import ContactSwitchConfig, EncoderConfig, ImuConfig, JointEncoders, SenseBoard


class _Board(SenseBoard):
    """A sense board fed with scripted normal forces instead of contact results."""

    def __init__(self, imu=None, switches=None, forces=lambda t: np.zeros(4)):
        super().__init__(imu or ImuConfig(), switches or ContactSwitchConfig(), [])
        self.script = forces

    def normal_forces(self, context):
        return self.script(context.get_time())


def _context(board, accel=(0, 0, 9.81), gyro=(0, 0, 0)):
    ctx = board.CreateDefaultContext()
    board.GetInputPort("specific_force").FixValue(ctx, list(accel))
    board.GetInputPort("angular_rate").FixValue(ctx, list(gyro))
    board.GetInputPort("contact_results").FixValue(ctx, AbstractValue.Make(ContactResults()))
    return ctx


def test_imu_adds_bias_and_holds_between_samples():
    imu = _Board(ImuConfig(rate_hz=100.0, accel_bias=[0.1, 0, 0], gyro_bias=[0, 0, -0.01]))
    ctx = _context(imu, gyro=(0.5, 0, 0))
    out = imu.GetOutputPort("imu")
    sim = Simulator(imu, ctx)
    sim.AdvanceTo(0.005)
    np.testing.assert_allclose(out.Eval(ctx), [0.1, 0, 9.81, 0.5, 0, -0.01])
    imu.GetInputPort("angular_rate").FixValue(ctx, [0.7, 0, 0])
    sim.AdvanceTo(0.009)  # before the next sample: the old value is held
    assert out.Eval(ctx)[3] == pytest.approx(0.5)
    sim.AdvanceTo(0.0101)
    assert out.Eval(ctx)[3] == pytest.approx(0.7)


def test_imu_noise_has_the_configured_spread_and_repeats_with_seed():
    def samples(seed):
        imu = _Board(ImuConfig(rate_hz=1000.0, accel_noise_std=0.1, gyro_noise_std=0.01, seed=seed))
        ctx = _context(imu)
        sim = Simulator(imu, ctx)
        out = []
        for k in range(1, 1501):
            sim.AdvanceTo(k * 1e-3 + 1e-4)
            out.append(imu.GetOutputPort("imu").Eval(ctx).copy())
        return np.array(out)

    a = samples(3)
    assert a[:, 0].std() == pytest.approx(0.1, rel=0.1)
    assert a[:, 4].std() == pytest.approx(0.01, rel=0.1)
    assert a[:, 2].mean() == pytest.approx(9.81, abs=0.01)
    np.testing.assert_array_equal(a, samples(3))
    assert not np.array_equal(a, samples(4))


def test_bad_imu_rate_is_an_error():
    with pytest.raises(ValueError, match="rate_hz"):
        _Board(ImuConfig(rate_hz=0.0))
    with pytest.raises(ValueError, match="debounce"):
        _Board(switches=ContactSwitchConfig(debounce_samples=0))


def test_switch_debounce_needs_consecutive_samples():
    pressed = {"t": 10.0}

    def forces(t):
        return np.array([5.0 if t >= pressed["t"] else 0.0, 0.0, 1.0, 3.0])

    sw = _Board(ImuConfig(rate_hz=1000.0), ContactSwitchConfig(threshold_n=2.0, debounce_samples=3), forces)
    ctx = _context(sw)
    sim = Simulator(sw, ctx)
    sim.AdvanceTo(0.0105)
    np.testing.assert_array_equal(sw.GetOutputPort("contacts").Eval(ctx), [0, 0, 0, 1])  # 1 N is below threshold
    pressed["t"] = 0.011
    sim.AdvanceTo(0.0125)  # two samples pressed: not yet
    assert sw.GetOutputPort("contacts").Eval(ctx)[0] == 0.0
    sim.AdvanceTo(0.0135)  # the third: closed
    assert sw.GetOutputPort("contacts").Eval(ctx)[0] == 1.0


def test_switch_ignores_a_one_sample_glitch():
    sw = _Board(switches=ContactSwitchConfig(debounce_samples=2),
                forces=lambda t: np.array([5.0 if abs(t - 0.005) < 1e-6 else 0.0, 0, 0, 0]))
    ctx = _context(sw)
    sim = Simulator(sw, ctx)
    for k in range(12):
        sim.AdvanceTo(k * 1e-3 + 5e-4)
        assert sw.GetOutputPort("contacts").Eval(ctx)[0] == 0.0


def test_encoders_quantize_positions():
    enc = JointEncoders(EncoderConfig(resolution_rad=0.01))
    ctx = enc.CreateDefaultContext()
    x = np.concatenate([np.linspace(-0.1234, 0.1234, 10), np.full(10, 0.3)])
    enc.get_input_port().FixValue(ctx, x)
    out = enc.get_output_port().Eval(ctx)
    np.testing.assert_allclose(out[:10], np.round(x[:10] / 0.01) * 0.01)
    assert np.abs(out[:10] - x[:10]).max() <= 0.005 + 1e-12
    np.testing.assert_allclose(out[10:], x[10:])
    with pytest.raises(ValueError):
        JointEncoders(EncoderConfig(resolution_rad=-1))
