"""One source for each constant: the motor torque limit is the robot
parameters' ``motor_torque_peak``; edit a parameter file and every user of
the limit follows."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from bruce_drake.models.description import make_bruce_plant
from bruce_drake.models.params import PARAMS_DIR
from bruce_drake.systems.baseline import StandingGravityCompensation
from bruce_drake.systems.mhpc import Mhpc, MhpcQp

LIMIT = 0.8  # below what standing needs (about 1 N m at the nominal posture)


@pytest.fixture(scope="module")
def weak_params(tmp_path_factory) -> Path:
    """paper.yaml with motors that give only LIMIT N m."""
    data = yaml.safe_load((PARAMS_DIR / "paper.yaml").read_text())
    data["motor_torque_peak"] = LIMIT
    path = tmp_path_factory.mktemp("params") / "weak_motors.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def weak_model(weak_params):
    return make_bruce_plant(str(weak_params))


def test_parameter_file_sets_the_limit(weak_model):
    assert weak_model.params.motor_torque_peak == LIMIT


def test_mhpc_constraint_follows_the_parameter_file(weak_model):
    qp = MhpcQp(weak_model, Mhpc())
    np.testing.assert_array_equal(qp.tau_m_ub, LIMIT)
    np.testing.assert_array_equal(qp.tau_m_lb, -LIMIT)
    # an explicit limit in the MHPC's config still wins
    np.testing.assert_array_equal(MhpcQp(weak_model, Mhpc(motor_torque_limit=4.0)).tau_m_ub, 4.0)


def test_gravity_compensation_saturates_at_the_parameter_limit(weak_model):
    from bruce_drake.models.transmission import Transmission

    g = StandingGravityCompensation(weak_model)
    tau_m = Transmission().M_inv_T @ g.torques(weak_model.q_nominal_joints)
    assert np.abs(tau_m).max() == pytest.approx(LIMIT)


def test_walking_feedforward_saturates_at_the_parameter_limit(weak_model):
    """The open-loop walk's inverse-dynamics feed-forward: standing on both
    feet it would need more than the weak motors give; it gets LIMIT."""
    from bruce_drake.models.transmission import Transmission
    from bruce_drake.systems.walking.whole_body import PlannedContactFeedforward

    m = weak_model
    ff = PlannedContactFeedforward(m)
    X_WB = m.base_pose(m.q_nominal)
    com = m.com_position(m.q_nominal)
    ctx = m.plant.CreateDefaultContext()
    m.plant.SetPositions(ctx, m.q_nominal)
    feet = {}
    for s in ("r", "l"):
        X = m.foot_frames[s].CalcPoseInWorld(ctx)
        sole = X.multiply([0.0, 0.0, -m.params.foot_height])
        feet[s] = np.array([sole[0], sole[1], 0.0, 0.0])
    zero = np.zeros(10)
    tau = ff.dynamic_torques(m.q_nominal_joints, zero, zero, X_WB, np.zeros(6), np.zeros(6), feet,
                             {"r": True, "l": True}, com[:2], np.zeros(2))
    tau_m = Transmission().M_inv_T @ tau
    assert np.abs(tau_m).max() == pytest.approx(LIMIT)
