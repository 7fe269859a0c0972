"""Closed-form leg kinematics against MultibodyPlant, and IK round trips."""

import numpy as np
import pytest

from bruce_drake.models.joints import SIDES
from bruce_drake.models.leg_kinematics import LegKinematics, rot_y


@pytest.mark.parametrize("variant", ["paper_model", "op_model"])
def test_forward_matches_the_plant(variant, request):
    m = request.getfixturevalue(variant)
    legs = LegKinematics(m.params)
    ctx = m.plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    for _ in range(20):
        qj = rng.uniform(np.maximum(m.lower, -1.2), np.minimum(m.upper, 1.2))
        q = m.q_nominal.copy()
        q[m.joint_q_index] = qj
        m.plant.SetPositions(ctx, q)
        for i, side in enumerate(SIDES):
            X_BF = m.plant.CalcRelativeTransform(ctx, m.base_frame, m.foot_frames[side])
            R, p = legs.forward(side, qj[5 * i : 5 * i + 5])
            np.testing.assert_allclose(p, X_BF.translation(), atol=1e-9)
            np.testing.assert_allclose(R, X_BF.rotation().matrix(), atol=1e-9)


def test_inverse_reproduces_the_nominal_posture(paper_model):
    m = paper_model
    legs = LegKinematics(m.params)
    qn = m.q_nominal_joints
    q, clipped = legs.inverse_both(legs.ankle_positions(qn), legs.foot_rotations(qn))
    assert not clipped
    np.testing.assert_allclose(q, qn, atol=1e-6)


def test_inverse_round_trip_with_yaw_roll_and_foot_pitch(op_model):
    legs = LegKinematics(op_model.params)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q5 = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), rng.uniform(-0.2, 1.2),
                       rng.uniform(-2.0, -0.2), rng.uniform(-1.0, 1.0)])
        side = SIDES[rng.integers(2)]
        R, p = legs.forward(side, q5)
        sol = legs.inverse(side, p, R, yaw=q5[0])
        assert not sol.reach_clipped
        assert abs(sol.foot_roll_residual) < 1e-9
        np.testing.assert_allclose(sol.q, q5, atol=1e-8)


def test_foot_kept_flat_on_a_pitched_board(paper_model):
    legs = LegKinematics(paper_model.params)
    p = legs.ankle_positions(paper_model.q_nominal_joints)["r"]
    sol = legs.inverse("r", p, rot_y(np.radians(10.0)))
    R, p_back = legs.forward("r", sol.q)
    np.testing.assert_allclose(R, rot_y(np.radians(10.0)), atol=1e-5)  # nominal roll ~1e-6
    np.testing.assert_allclose(p_back, p, atol=1e-9)


def test_out_of_reach_is_clipped_and_flagged(paper_model):
    legs = LegKinematics(paper_model.params)
    sol = legs.inverse("l", legs.p_BH["l"] + [0.0, 0.0, -1.0])
    assert sol.reach_clipped
    assert np.all(np.isfinite(sol.q))
    assert -0.25 < sol.q[3] < 0.0  # nearly straight, still flexed
