"""The estimator on hardware takes the sense board's IMU means with their
sample counts (BRUCE-CAN v1.1 IMU_META): a mean of the nominal count is the
simulation's filter exactly, a mean of fewer samples is trusted less and of
more trusted more, a mean of no samples is no IMU reading, and the station
wires the count from the hardware robot block."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from bruce_drake import ports
from bruce_drake.systems.estimator import EV, FLAG, NX, ContactSwitchEstimator, EstimatorConfig

G = 9.81


@pytest.fixture(scope="module")
def estimators(paper_model):
    cfg = EstimatorConfig()  # 1 kHz IMU, 500 Hz ticks: two samples a tick nominally
    return ContactSwitchEstimator(cfg, paper_model), ContactSwitchEstimator(cfg, paper_model, imu_means=True)


def standing(est, imu, n=None, ticks=1, ctx=None):
    """``ticks`` ticks of a robot standing still at the nominal posture; ``n``: the IMU
    mean's sample count (None: the simulation's estimator, no such input)."""
    m = est.model
    ctx = ctx or est.CreateDefaultContext()
    est.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.concatenate([m.q_nominal_joints, np.zeros(10)]))
    est.GetInputPort(ports.CONTACTS).FixValue(ctx, np.ones(4))
    est.GetInputPort(ports.IMU).FixValue(ctx, imu)
    if n is not None:
        est.GetInputPort("imu_samples").FixValue(ctx, [float(n)])
    for _ in range(ticks):
        est.step(ctx)
    return ctx


def out(est, ctx):
    return (est.GetOutputPort("estimated_state").Eval(ctx).copy(), est.GetOutputPort("health").Eval(ctx).copy())


IMU = np.array([0.02, -0.01, G + 0.03, 0.001, -0.002, 0.0005])


def test_only_the_hardware_estimator_has_the_count_input(estimators):
    sim, hw = estimators
    assert not sim.HasInputPort("imu_samples")
    assert hw.GetInputPort("imu_samples").size() == 1


def test_a_mean_of_the_nominal_count_is_the_simulations_filter(estimators):
    sim, hw = estimators
    # The simulation's estimator reads the (held) IMU at 1 kHz, two equal samples a tick.
    a, b = standing(sim, IMU, ticks=60), standing(hw, IMU, n=2, ticks=60)
    (xa, ha), (xb, hb) = out(sim, a), out(hw, b)
    np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(ha, hb)


def velocity_variance(est, n):
    ctx = standing(est, IMU, n=2, ticks=40)  # settled on nominal means
    standing(est, IMU, n=n, ticks=1, ctx=ctx)
    return out(est, ctx)[1][EV].sum()


def test_a_mean_weighs_by_its_sample_count(estimators):
    _, hw = estimators
    v0, v1, v2, v4 = (velocity_variance(hw, n) for n in (0, 1, 2, 4))
    assert v4 < v2 < v1 < v0  # more samples: less noise in the prediction; none: no IMU at all


def test_a_mean_of_no_samples_is_not_used_and_not_a_frozen_imu(estimators):
    _, hw = estimators
    a = standing(hw, IMU, n=2, ticks=30)
    b = standing(hw, IMU, n=2, ticks=30)
    standing(hw, IMU, n=0, ticks=1, ctx=a)
    standing(hw, np.array([30.0, -20.0, 5.0, 3.0, -4.0, 2.0]), n=0, ticks=1, ctx=b)  # whatever it repeats
    np.testing.assert_array_equal(out(hw, a)[0], out(hw, b)[0])
    # Held means with no new sample for longer than frozen_ticks, joints moving: not flagged frozen.
    m = hw.model
    ctx = standing(hw, IMU, n=2, ticks=30)
    for k in range(hw.config.frozen_ticks + 5):
        q = m.q_nominal_joints + 1e-4 * np.sin(0.3 * k)
        hw.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.concatenate([q, np.zeros(10)]))
        hw.GetInputPort("imu_samples").FixValue(ctx, [0.0 if k % 2 else 2.0])  # a new mean every other tick
        hw.GetInputPort(ports.IMU).FixValue(ctx, IMU)  # ... which repeats bit for bit: that one is frozen
        hw.step(ctx)
    assert out(hw, ctx)[1][NX + FLAG["imu_frozen"]] == 0.0  # counted on new means only: < frozen_ticks of them
    for k in range(2 * hw.config.frozen_ticks + 2):
        q = m.q_nominal_joints + 1e-4 * np.sin(0.3 * k)
        hw.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.concatenate([q, np.zeros(10)]))
        hw.GetInputPort("imu_samples").FixValue(ctx, [2.0])
        hw.step(ctx)
    assert out(hw, ctx)[1][NX + FLAG["imu_frozen"]] == 1.0  # new means, bit for bit the same, joints moving


def test_the_station_wires_the_count_on_hardware_only():
    from bruce_drake.config import Hardware, Scenario
    from bruce_drake.hardware.config import HardwareEmulator
    from bruce_drake.station import build_station

    sc = Scenario(robot=Hardware(clock="sim", auto_enable=True, emulator=HardwareEmulator(enabled=True,
                                                                                          physics="held")),
                  duration=0.01)
    sc.robot.buses[0].interface, sc.robot.buses[0].channel = "virtual", "est_means"
    station = build_station(sc)
    try:
        est = station.estimator
        # Connected: the input is the robot block's count (2: a 1 kHz IMU, 500 Hz cycles).
        sim = Simulator(station.diagram)
        sim.AdvanceTo(0.01)
        est_ctx = est.GetMyContextFromRoot(sim.get_context())
        assert est.GetInputPort("imu_samples").Eval(est_ctx)[0] == 2.0
    finally:
        station.close()
