import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from bruce_drake import ports
from bruce_drake.models.transmission import Transmission
from bruce_drake.systems.baseline import DampingController, ImpedanceController, StandingGravityCompensation


def test_gravity_compensation_balances_the_standing_robot(paper_model):
    m = paper_model
    tau = StandingGravityCompensation(m).torques(m.q_nominal_joints)
    # Static balance: the base rows are met by some contact forces, the joint rows by tau.
    plant = m.plant
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, m.q_nominal)
    tau_g = plant.CalcGravityGeneralizedForces(ctx)
    J = np.vstack([m.contact_jacobian(ctx, s) for s in ("r", "l")])
    F = -np.linalg.lstsq(J[:, :6].T, tau_g[:6], rcond=None)[0]
    residual = tau_g + J.T @ F
    residual[m.joint_v_index] += tau
    assert np.abs(residual).max() < 1e-9
    assert F.reshape(4, 3)[:, 2].sum() == pytest.approx(m.mass * 9.81, rel=1e-6)
    assert tau[3] != 0 and tau[8] != 0  # the knees carry load
    A, lb, ub = Transmission().torque_constraint(10.5)
    assert np.all(A @ tau <= ub) and np.all(A @ tau >= lb)


def test_impedance_controller_commands_the_posture_with_feedforward(paper_model):
    m = paper_model
    c = ImpedanceController(m, rate_hz=500.0, kp=40.0, kd=0.8)
    ctx = c.CreateDefaultContext()
    q = m.q_nominal_joints + 0.01
    c.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.concatenate([q, np.zeros(10)]))
    Simulator(c, ctx).AdvanceTo(0.001)
    cmd = c.GetOutputPort(ports.COMMAND).Eval(ctx)
    np.testing.assert_allclose(cmd[ports.Q_DES], m.q_nominal_joints)
    np.testing.assert_allclose(cmd[ports.V_DES], 0)
    np.testing.assert_allclose(cmd[ports.KP], 40.0)
    np.testing.assert_allclose(cmd[ports.KD], 0.8)
    np.testing.assert_allclose(cmd[ports.TAU_FF], StandingGravityCompensation(m).torques(q), atol=1e-12)


def test_impedance_controller_survives_a_nan_reading(paper_model):
    c = ImpedanceController(paper_model)
    ctx = c.CreateDefaultContext()
    c.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.full(20, np.nan))
    Simulator(c, ctx).AdvanceTo(0.003)
    cmd = c.GetOutputPort(ports.COMMAND).Eval(ctx)
    assert np.all(np.isfinite(cmd))
    np.testing.assert_allclose(cmd[ports.TAU_FF], 0.0)


def test_damping_controller_is_passive():
    c = DampingController(kd=0.3)
    ctx = c.CreateDefaultContext()
    c.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.zeros(20))
    cmd = c.GetOutputPort(ports.COMMAND).Eval(ctx)
    np.testing.assert_allclose(cmd[ports.KP], 0.0)
    np.testing.assert_allclose(cmd[ports.TAU_FF], 0.0)
    np.testing.assert_allclose(cmd[ports.KD], 0.3)
