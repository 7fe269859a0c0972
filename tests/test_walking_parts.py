"""Walking pattern generator parts: footstep planner, swing, leg IK, LIPM MPC."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from bruce_drake.models.leg_kinematics import LegKinematics
from bruce_drake.systems.walking.gait import GaitTiming, StepLimits, plan_footsteps, rot2
from bruce_drake.systems.walking.lipm_mpc import LipmMpc, SoleGeometry
from bruce_drake.systems.walking.swing import swing_floats, swing_pose

FEET = {"r": np.array([0.041, -0.075, 0.0]), "l": np.array([0.041, 0.075, 0.0])}


def _relative(stance, target):
    d = rot2(stance[2]).T @ (target[:2] - stance[:2])
    return d[0], d[1], target[2] - stance[2]


@pytest.mark.parametrize("command", [(0.1, 0, 0), (1.5, 0, 0), (0, 0.8, 0), (0, -0.8, 0), (0.05, 0.02, 2.0),
                                     (-0.5, 0, -1.0)])
def test_planner_respects_step_limits(command):
    limits = StepLimits()
    plan = plan_footsteps(FEET, command, 3.0, GaitTiming(), limits, step_width=0.10)
    feet = dict(plan.initial_feet)
    for step in plan.steps:
        stance = feet["l" if step.side == "r" else "r"]
        dx, dy, dyaw = _relative(stance, step.target)
        outward = 1.0 if step.side == "l" else -1.0
        assert -limits.max_step_back - 1e-9 <= dx <= limits.max_step_length + 1e-9
        assert limits.min_width - 1e-9 <= outward * dy <= limits.max_width + 1e-9
        assert abs(dyaw) <= limits.max_turn + 1e-9
        np.testing.assert_allclose(step.start, feet[step.side])
        feet[step.side] = step.target
    # Sides alternate, and the walk ends with the feet side by side.
    assert all(a.side != b.side for a, b in zip(plan.steps, plan.steps[1:]))
    last, before = plan.steps[-1], plan.steps[-2]
    dx, dy, dyaw = _relative(before.target if before.side != last.side else feet[before.side], last.target)
    assert abs(dx) < 1e-9 and abs(dyaw) < 1e-9


def test_planner_average_speed_is_the_command():
    timing = GaitTiming()
    plan = plan_footsteps(FEET, (0.1, 0.0, 0.0), 4.0, timing)
    mid0 = 0.5 * (FEET["r"][0] + FEET["l"][0])
    end = plan.feet_at(plan.end_time + 1.0)
    mid1 = 0.5 * (end["r"][0] + end["l"][0])
    walked = plan.steps[-2].t_touchdown - plan.timing.start_time + plan.timing.double_support_duration
    assert (mid1 - mid0) / walked == pytest.approx(0.1, rel=0.05)
    turn = plan_footsteps(FEET, (0.0, 0.0, 0.3), 4.0, timing)
    end = turn.feet_at(turn.end_time + 1.0)
    assert end["r"][2] == pytest.approx(end["l"][2])
    assert end["r"][2] == pytest.approx(0.3 * (len(turn.steps) - 1) * timing.step_period, rel=1e-6)


def test_contact_schedule():
    plan = plan_footsteps(FEET, (0.1, 0, 0), 1.0, GaitTiming())
    s = plan.steps[0]
    assert plan.contact(0.5 * (s.t_liftoff + s.t_touchdown)) == {"r": s.side != "r", "l": s.side != "l"}
    assert plan.contact(s.t_touchdown + 1e-6) == {"r": True, "l": True}
    assert plan.contact(0.0) == {"r": True, "l": True}


def test_swing_endpoints_and_apex():
    start, target, apex = np.array([0.0, -0.05, 0.0]), np.array([0.06, -0.04, 0.2]), 0.035
    p0, v0 = swing_pose(start, target, apex, 1.0, 1.0, 1.24)
    p1, v1 = swing_pose(start, target, apex, 1.24, 1.0, 1.24)
    pm, vm = swing_pose(start, target, apex, 1.12, 1.0, 1.24)
    np.testing.assert_allclose(p0, [0.0, -0.05, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(p1, [0.06, -0.04, 0.0, 0.2], atol=1e-12)
    np.testing.assert_allclose(v0, 0.0, atol=1e-12)
    np.testing.assert_allclose(v1, 0.0, atol=1e-12)
    assert pm[2] == pytest.approx(apex)
    np.testing.assert_allclose(pm[[0, 1, 3]], 0.5 * (np.r_[start[:2], start[2]] + np.r_[target[:2], target[2]]))
    # The velocity is the derivative of the position.
    t, h = 1.07, 1e-6
    pa, va = swing_pose(start, target, apex, t, 1.0, 1.24)
    pb, _ = swing_pose(start, target, apex, t + h, 1.0, 1.24)
    np.testing.assert_allclose((pb - pa) / h, va, rtol=1e-4, atol=1e-6)
    zs = [swing_pose(start, target, apex, t, 1.0, 1.24)[0][2] for t in np.linspace(1.0, 1.24, 49)]
    assert max(zs) == pytest.approx(apex) and min(zs) >= 0.0


def test_swing_in_floats_is_the_swing_pose():
    start, target, apex = np.array([0.0, -0.05, 0.0]), np.array([0.06, -0.04, 0.2]), 0.035
    for t in (0.9, 1.0, 1.001, 1.07, 1.12, 1.239, 1.24, 1.3):  # before, at and after the swing's ends too
        pose, vel = swing_floats(start, target, apex, t, 1.0, 1.24)
        want_pose, want_vel = swing_pose(start, target, apex, t, 1.0, 1.24)
        np.testing.assert_allclose(pose, want_pose, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(vel, want_vel, rtol=1e-14, atol=1e-15)


def test_lipm_states_on_the_sample_grid_are_the_states_at_those_times():
    plan = plan_footsteps(FEET, (0.1, 0.0, 0.0), 1.0, GaitTiming())
    mpc = LipmMpc(plan, SoleGeometry(0.05, -0.03), 0.3, 9.81)
    sol = mpc.solve(0.04, np.array([[0.041, 0.05], [0.0, 0.0]]), np.array([0.041, 0.0]))
    n = 7
    for t in (0.04, 0.0413, 0.0799999, 0.08, 0.5, sol.horizon_end - 0.1):  # the last: clamped at the end
        c, cd = sol.states_every(t, sol.dt, n)
        want_c, want_cd = sol.states_at(t + sol.dt * np.arange(n))
        np.testing.assert_allclose(c, want_c, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(cd, want_cd, rtol=1e-12, atol=1e-12)
    c, _ = sol.states_every(0.05, 0.03, 3)  # another spacing: time by time
    np.testing.assert_allclose(c, sol.states_at(0.05 + 0.03 * np.arange(3))[0])


@pytest.mark.parametrize("variant", ["paper", "bruce_op"])
def test_leg_ik_round_trip_against_the_plant(variant, paper_model, op_model):
    m = paper_model if variant == "paper" else op_model
    rng = np.random.default_rng(1)
    ctx = m.plant.CreateDefaultContext()
    ik = LegKinematics(m.params)
    for side, legs in (("r", slice(0, 5)), ("l", slice(5, 10))):
        for _ in range(10):
            q5 = np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.25, 0.25), rng.uniform(-0.2, 1.0),
                           rng.uniform(-1.6, -0.25), 0.0])
            q5[4] = -(q5[2] + q5[3])  # foot level in pitch
            qj = m.q_nominal_joints.copy()
            qj[legs] = q5
            X_WB = RigidTransform(RollPitchYaw(0.05, -0.03, 0.4), [0.1, 0.2, 0.4])
            m.plant.SetPositions(ctx, m.make_q(X_WB, qj))
            X_WF = m.foot_frames[side].CalcPoseInWorld(ctx)
            p_BS = X_WB.inverse().multiply(X_WF.multiply([0, 0, -m.params.foot_height]))
            sol = ik.inverse_sole(side, p_BS, q5[0])
            assert not sol.reach_clipped
            np.testing.assert_allclose(sol.q, q5, atol=1e-9)
            np.testing.assert_allclose(ik.sole_position(side, sol.q), p_BS, atol=1e-12)
            # The foot's x axis stays horizontal (level in pitch) in the base frame.
            R_BF = X_WB.rotation().inverse().multiply(X_WF.rotation()).matrix()
            assert abs(R_BF[2, 0]) < 1e-9


def test_leg_ik_out_of_reach_is_flagged(paper_model):
    sol = LegKinematics(paper_model.params).inverse_sole("r", [0.03, -0.075, -0.6], 0.0)
    assert sol.reach_clipped and np.all(np.isfinite(sol.q)) and abs(sol.q[3]) < 0.25


@pytest.mark.parametrize("command", [(0.1, 0, 0), (0.0, 0.0, 0.4), (0.0, 0.05, 0.0)])
def test_lipm_mpc_keeps_the_zmp_in_the_support(command):
    timing = GaitTiming()
    plan = plan_footsteps(FEET, command, 1.5, timing, step_width=0.10)
    sole = SoleGeometry(0.05, -0.035)
    mpc = LipmMpc(plan, sole, com_height=0.2945, gravity=9.81)
    x0 = np.array([[0.0485, 0.0], [0.0, 0.0]])
    zmp = x0[:, 0].copy()
    t, worst, states = 0.0, 0.0, []
    while t < plan.end_time + 1.0:
        sol = mpc.solve(t, x0, zmp)
        assert sol.status == "solved"
        worst = max(worst, mpc.support_violation(t + 0.5 * mpc.dt, sol.zmp[0]))
        c, cd, _, _ = sol.state_at(t + mpc.dt)
        x0, zmp = np.column_stack([c, cd]), sol.zmp[0]
        states.append(np.concatenate([c, cd]))
        t = round(t + mpc.dt, 9)
    assert worst < 1e-4  # OSQP tolerance
    states = np.array(states)
    assert np.abs(states[:, 2:]).max() < 0.4  # bounded CoM velocity
    # The robot ends at rest over the middle of its feet.
    end = plan.feet_at(t)
    mid = 0.5 * (sole.centre(end["r"]) + sole.centre(end["l"]))
    np.testing.assert_allclose(states[-1, :2], mid, atol=3e-3)
    np.testing.assert_allclose(states[-1, 2:], 0.0, atol=0.02)


def test_lipm_mpc_keeps_the_offset_cop_in_the_support():
    timing = GaitTiming()
    plan = plan_footsteps(FEET, (0.1, 0, 0), 1.5, timing, step_width=0.10)
    sole = SoleGeometry(0.05, -0.035)
    mpc = LipmMpc(plan, sole, com_height=0.2945, gravity=9.81)
    # A whole-body CoP 8 mm to the side of the LIPM's in every single support
    # (as a swinging leg puts it), alternating with the side that swings.
    times = np.arange(0.0, plan.end_time + 1.0, mpc.dt) + 0.5 * mpc.dt
    offsets = np.zeros((len(times), 2))
    for i, t in enumerate(times):
        step = plan.step_at(t)
        if step is not None:
            offsets[i, 1] = 0.008 if step.side == "l" else -0.008
    mpc.set_cop_offset(times, offsets)
    np.testing.assert_allclose(mpc.cop_offset(times[3]), offsets[3])
    x0 = np.array([[0.0485, 0.0], [0.0, 0.0]])
    zmp = x0[:, 0].copy()
    t, worst, worst_plain = 0.0, 0.0, 0.0
    while t < plan.end_time + 0.5:
        sol = mpc.solve(t, x0, zmp)
        assert sol.status == "solved"
        tk = t + 0.5 * mpc.dt
        worst = max(worst, mpc.support_violation(tk, sol.zmp[0] + mpc.cop_offset(tk)))
        worst_plain = max(worst_plain, mpc.support_violation(tk, sol.zmp[0]))
        c, cd, _, _ = sol.state_at(t + mpc.dt)
        x0, zmp = np.column_stack([c, cd]), sol.zmp[0]
        t = round(t + mpc.dt, 9)
    assert worst < 1e-4  # the real CoP stays on the foot ...
    assert worst_plain > 0.005  # ... so the LIPM's leaves it (by the offset)
    with pytest.raises(ValueError, match="set_cop_offset"):
        mpc.set_cop_offset([0.0, 0.0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="set_cop_offset"):
        mpc.set_cop_offset([0.0, 1.0], np.full((2, 2), np.nan))
    mpc.set_cop_offset(None, None)
    np.testing.assert_allclose(mpc.cop_offset(1.0), 0.0)
