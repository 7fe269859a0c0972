"""Jump: the trajectory generator, the posture map and the controller's phases."""

import numpy as np
import pytest
from fresh_context import assert_same_runs, runs_from_fresh_contexts
from pydrake.systems.analysis import Simulator

from bruce_drake import ports
from bruce_drake.config import ConfigError, load_scenario
from bruce_drake.models.leg_kinematics import LegKinematics
from bruce_drake.run import run_scenario
from bruce_drake.station import build_station
from bruce_drake.systems.jump import (
    CROUCH,
    FLIGHT,
    LAND,
    PHASE_BALANCE,
    PHASE_HANDOVER_TIME,
    PHASE_ID,
    PUSH,
    STAND,
    Jump,
    JumpController,
    JumpPlan,
    JumpPosture,
    eval_poly,
    quintic,
    settle_time,
)
from bruce_drake.systems.jump_landing import CommandSelector


def test_quintic_meets_its_boundary_conditions():
    c = quintic(0.1, -0.2, 0.3, -0.4, 1.0, -2.0, 0.25)
    assert eval_poly(c, 0.0) == pytest.approx((0.1, -0.2, 0.3))
    assert eval_poly(c, 0.25) == pytest.approx((-0.4, 1.0, -2.0))


def test_plan_is_continuous_through_its_phases():
    cfg = Jump()
    plan = JumpPlan(cfg)
    assert plan.stance(0.0)[0] == STAND and plan.stance(plan.t_crouch + 0.01)[0] == CROUCH
    assert plan.stance(plan.t_push + 0.01)[0] == PUSH
    _, dz, dzd, _, pitch, _ = plan.stance(plan.t_push - 1e-9)
    assert dz == pytest.approx(-cfg.crouch_depth) and dzd == pytest.approx(0.0, abs=1e-6) and pitch == 0.0
    _, dz, dzd, _, _, _ = plan.stance(plan.t_push_end)
    assert dz == pytest.approx(cfg.push_extension) and dzd == pytest.approx(cfg.takeoff_velocity)
    assert plan.flight(0.0)[:2] == pytest.approx((cfg.push_extension, cfg.takeoff_velocity))
    assert plan.flight(cfg.tuck_time)[0] == pytest.approx(-cfg.tuck_height)
    assert plan.flight(10.0)[0] == pytest.approx(cfg.landing_extension)
    assert plan.landing(0.0)[0] == pytest.approx(cfg.landing_extension)
    assert plan.landing(10.0) == pytest.approx((0.0,) * 5, abs=1e-12)
    # Sampled finely, the profile has no jumps within the stance phases.
    t = np.linspace(0.0, plan.t_push_end, 2000)
    dz = np.array([plan.stance(x)[1] for x in t])
    assert np.abs(np.diff(dz)).max() < 1e-3


def test_posture_keeps_feet_flat_and_com_over_the_feet(paper_model):
    m = paper_model
    posture = JumpPosture(m, -0.08, 0.02)
    legs = LegKinematics(m.params)
    q0, clipped = posture.joints(0.0)
    assert not clipped
    np.testing.assert_allclose(q0, m.q_nominal_joints, atol=2e-3)
    for dz in (-0.07, -0.03, 0.015):
        q, clipped = posture.joints(dz)
        assert not clipped
        for R in legs.foot_rotations(q).values():
            np.testing.assert_allclose(R, np.eye(3), atol=1e-5)
        ankles = legs.ankle_positions(q)
        q0a = legs.ankle_positions(m.q_nominal_joints)
        assert ankles["r"][2] - q0a["r"][2] == pytest.approx(-dz, abs=1e-9)
        base = m.base_pose(m.q_nominal)
        com = m.com_position(m.make_q(base, q))
        mid = np.mean([base.multiply(ankles[s] + 0.25 * sum(c.p_FC for c in m.contacts)) for s in "rl"], axis=0)
        assert abs(com[0] - mid[0]) < 1e-3


def _standing_state(model):
    return np.concatenate([model.q_nominal, np.zeros(model.plant.num_velocities())])


def test_controller_crouches_then_flies_when_the_switches_open(paper_model):
    cfg = Jump()
    c = JumpController(paper_model, cfg)
    ctx = c.CreateDefaultContext()
    c.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.concatenate([paper_model.q_nominal_joints, np.zeros(10)]))
    c.GetInputPort("estimated_state").FixValue(ctx, _standing_state(paper_model))
    contacts = c.GetInputPort(ports.CONTACTS).FixValue(ctx, np.ones(4))
    sim = Simulator(c, ctx)
    sim.AdvanceTo(cfg.stand_time + 0.5 * cfg.crouch_time)
    diag = c.GetOutputPort("diagnostics").Eval(ctx)
    cmd = c.GetOutputPort(ports.COMMAND).Eval(ctx)
    assert diag[0] == CROUCH and -cfg.crouch_depth < diag[1] < 0
    assert cmd[ports.TAU_FF][3] != 0.0  # feed-forward on the knee
    sim.AdvanceTo(cfg.stand_time + cfg.crouch_time + 0.5 * JumpPlan(cfg).push_time)
    assert c.GetOutputPort("diagnostics").Eval(ctx)[0] == PUSH
    np.testing.assert_allclose(c.GetOutputPort(ports.COMMAND).Eval(ctx)[ports.KP], cfg.kp_push)
    contacts.GetMutableData().set_value(np.zeros(4))
    sim.AdvanceTo(ctx.get_time() + 0.01)
    diag = c.GetOutputPort("diagnostics").Eval(ctx)
    assert diag[0] == FLIGHT and diag[4] > 0
    contacts.GetMutableData().set_value(np.ones(4))
    sim.AdvanceTo(ctx.get_time() + 0.005)
    assert c.GetOutputPort("diagnostics").Eval(ctx)[0] == FLIGHT  # a bounce, too soon after liftoff
    sim.AdvanceTo(ctx.get_time() + cfg.min_flight_time)
    diag = c.GetOutputPort("diagnostics").Eval(ctx)
    cmd = c.GetOutputPort(ports.COMMAND).Eval(ctx)
    assert diag[0] == LAND and diag[5] > diag[4]
    np.testing.assert_allclose(cmd[ports.KP], cfg.kp_land, rtol=1e-6)


def test_pitch_profile_reaches_the_takeoff_rate_and_stops_in_flight():
    cfg = Jump()
    plan = JumpPlan(cfg, takeoff_pitch_rate=-3.0)
    *_, pitch, rate = plan.stance(plan.t_push_end)
    assert rate == pytest.approx(-3.0) and pitch == pytest.approx(plan.takeoff_pitch)
    assert plan.flight(0.0)[3:] == pytest.approx((plan.takeoff_pitch, -3.0))
    assert plan.flight(cfg.tuck_time)[3:] == pytest.approx((plan.flight_pitch, 0.0), abs=1e-9)
    assert plan.landing(10.0)[3] == pytest.approx(0.0, abs=1e-12)


def test_takeoff_momentum_of_the_upright_push_is_what_flips_the_prototype(paper_model):
    """The thighs carry the angular momentum: per m/s of extension rate the
    feet-fixed push has ~0.1-0.3 N m s about the CoM, and a body pitch rate
    hardly changes it (the body is light)."""
    posture = JumpPosture(paper_model, -0.08, 0.02)
    a, b = posture.angular_momentum_rates(-0.01)
    assert 0.1 < a < 0.3
    assert 0.0 < b < 0.05


def test_knee_tuck_goes_out_and_back_within_the_flight_profile():
    cfg = Jump(knee_tuck=0.5, tuck_time=0.03, extend_time=0.04)
    plan = JumpPlan(cfg)
    assert plan.knee_offset(0.0) == pytest.approx((0.0, 0.0))
    assert plan.knee_offset(cfg.tuck_time)[0] == pytest.approx(-0.5)  # flexed (knee negative)
    assert plan.knee_offset(cfg.tuck_time + cfg.extend_time) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert plan.knee_offset(1.0) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_push_accelerates_to_the_takeoff_rate_without_a_hump():
    cfg = Jump()
    plan = JumpPlan(cfg)
    rates = [plan.stance(plan.t_push + x)[2] for x in np.linspace(0, plan.push_time, 50)]
    assert np.all(np.diff(rates) > 0)  # the feet leave at the planned rate, not at an earlier peak
    assert rates[-1] == pytest.approx(cfg.takeoff_velocity)
    assert plan.stance(plan.t_push_end)[1] == pytest.approx(cfg.push_extension)


def test_jump_config_rejects_a_push_without_stroke():
    with pytest.raises(ConfigError, match=r"controller\.push_extension: must be above -crouch_depth"):
        Jump(crouch_depth=0.02, push_extension=-0.03).validate("controller")


@pytest.mark.parametrize("variant", ["paper", "bruce_op"])
def test_jump_run_clears_the_ground_lands_and_stands(tmp_path, variant):
    """Shortened examples/jump.yaml landed on the joint PD alone: the issue's
    pass condition (both feet leave the ground by >= 2 cm, the robot lands
    and stands again), for both model variants. The MHPC landing (the
    example's default) is tested in test_jump_landing.py."""
    scenario = load_scenario("examples/jump.yaml", [
        "duration=2.2", "controller.stand_time=0.2", "outputs.recording=false", "controller.landing_balance=joint_pd",
        f"robot.model.params={variant}", f"controller_model.params={variant}"])
    summary = run_scenario(scenario, tmp_path, progress=False)
    assert summary["jump_liftoff"] is True
    assert summary["jump_foot_clearance_m"] >= 0.02
    assert summary["jump_stands_again"] is True
    assert summary["fell"] is False
    assert (tmp_path / "jump_height.png").stat().st_size > 10_000


def _jump_on_fixed_inputs(model, cfg, contacts):
    c = JumpController(model, cfg)
    ctx = c.CreateDefaultContext()
    c.GetInputPort(ports.JOINT_STATE).FixValue(ctx, np.concatenate([model.q_nominal_joints, np.zeros(10)]))
    c.GetInputPort("estimated_state").FixValue(ctx, _standing_state(model))
    switches = c.GetInputPort(ports.CONTACTS).FixValue(ctx, contacts)
    return c, ctx, switches, Simulator(c, ctx)


def _tick_until(sim, c, ctx, index, dt):
    while c.GetOutputPort("diagnostics").Eval(ctx)[index] < 0:
        sim.AdvanceTo(ctx.get_time() + dt)


def test_balance_flag_is_set_two_ticks_after_the_handover(paper_model):
    """The MHPC's plug: once landed with the feet flat (all four switches),
    the phase output marks the handover, and two ticks later its balance
    flag (the landing reference sees the handover a tick later, and the
    MHPC's command of that tick is the first one to use); the controller's
    own command stays its landing on the lowered gains."""
    cfg = Jump(stand_time=0.0, crouch_time=0.01, no_liftoff_timeout=0.01)
    c, ctx, _, sim = _jump_on_fixed_inputs(paper_model, cfg, np.ones(4))  # never leaves
    sim.AdvanceTo(0.02)
    phase = c.GetOutputPort("phase").Eval(ctx)
    assert phase[PHASE_ID] == PUSH and phase[PHASE_BALANCE] == 0.0 and phase[PHASE_HANDOVER_TIME] == -1.0
    dt = 1.0 / cfg.rate_hz
    _tick_until(sim, c, ctx, 8, dt)
    diag = c.GetOutputPort("diagnostics").Eval(ctx)
    phase = c.GetOutputPort("phase").Eval(ctx)
    # Landed where it stands, feet flat: the handover is the touchdown tick.
    assert diag[0] == LAND and diag[8] == pytest.approx(ctx.get_time()) and diag[8] == diag[5]
    assert phase[PHASE_ID] == LAND and phase[PHASE_HANDOVER_TIME] == diag[8]
    for _ in range(2):
        assert c.GetOutputPort("phase").Eval(ctx)[PHASE_BALANCE] == 0.0
        sim.AdvanceTo(ctx.get_time() + dt)
    assert ctx.get_time() == pytest.approx(diag[8] + 2 * dt)
    assert c.GetOutputPort("phase").Eval(ctx)[PHASE_BALANCE] == 1.0
    np.testing.assert_allclose(c.GetOutputPort(ports.COMMAND).Eval(ctx)[ports.KP], cfg.kp_land, rtol=1e-6)
    sim.AdvanceTo(ctx.get_time() + cfg.land_time + cfg.recover_time)  # and on in stand-again
    assert c.GetOutputPort("phase").Eval(ctx)[PHASE_BALANCE] == 1.0


def test_command_selector_passes_the_jump_command_until_the_balance_flag():
    selector = CommandSelector()
    ctx = selector.CreateDefaultContext()
    jump = ports.pack_command(np.full(10, 0.1), 0.0, 0.2, 40.0, 0.8)
    balance = ports.pack_command(np.full(10, -0.1), 0.0, 0.3, 0.0, 0.05)
    selector.GetInputPort("jump_command").FixValue(ctx, jump)
    selector.GetInputPort("balance_command").FixValue(ctx, balance)
    phase = selector.GetInputPort("phase").FixValue(ctx, [LAND, 0.0, 1.3])  # handed over, not yet balancing
    np.testing.assert_array_equal(selector.GetOutputPort(ports.COMMAND).Eval(ctx), jump)
    phase.GetMutableData().set_value([LAND, 1.0, 1.3])
    np.testing.assert_array_equal(selector.GetOutputPort(ports.COMMAND).Eval(ctx), balance)


def test_handover_waits_for_the_feet_to_be_flat(paper_model):
    cfg = Jump(stand_time=0.0, crouch_time=0.01, no_liftoff_timeout=0.01, mhpc_handover_timeout=0.2)
    c, ctx, switches, sim = _jump_on_fixed_inputs(paper_model, cfg, [1.0, 0.0, 1.0, 0.0])  # on toes
    dt = 1.0 / cfg.rate_hz
    _tick_until(sim, c, ctx, 5, dt)
    touchdown = ctx.get_time()
    sim.AdvanceTo(touchdown + 0.1)
    diag = c.GetOutputPort("diagnostics").Eval(ctx)
    assert diag[0] == LAND and diag[8] == -1.0  # not flat yet: the joint PD lands
    assert c.GetOutputPort("phase").Eval(ctx)[PHASE_BALANCE] == 0.0
    switches.GetMutableData().set_value(np.ones(4))  # the heels come down
    sim.AdvanceTo(ctx.get_time() + 3 * dt)
    phase = c.GetOutputPort("phase").Eval(ctx)
    assert phase[PHASE_HANDOVER_TIME] == pytest.approx(touchdown + 0.1 + dt, abs=1.01 * dt)
    assert phase[PHASE_BALANCE] == 1.0
    # With a flat time, the four switches must stay closed that long without a break.
    cfg_flat = Jump(stand_time=0.0, crouch_time=0.01, no_liftoff_timeout=0.01, mhpc_handover_timeout=0.5,
                    mhpc_handover_flat_time=0.05)
    c, ctx, switches, sim = _jump_on_fixed_inputs(paper_model, cfg_flat, [1.0, 0.0, 1.0, 0.0])  # on toes
    _tick_until(sim, c, ctx, 5, dt)
    sim.AdvanceTo(ctx.get_time() + 0.03)
    switches.GetMutableData().set_value(np.ones(4))  # flat for a moment
    sim.AdvanceTo(ctx.get_time() + 0.02)
    switches.GetMutableData().set_value([1.0, 0.0, 1.0, 0.0])  # rocks onto the toes again
    sim.AdvanceTo(ctx.get_time() + 2 * dt)
    assert c.GetOutputPort("phase").Eval(ctx)[PHASE_HANDOVER_TIME] == -1.0
    switches.GetMutableData().set_value(np.ones(4))
    t_flat = ctx.get_time()
    _tick_until(sim, c, ctx, 8, dt)
    assert c.GetOutputPort("phase").Eval(ctx)[PHASE_HANDOVER_TIME] == pytest.approx(t_flat + 0.05, abs=2.01 * dt)
    # Never flat: the handover comes at the timeout.
    c, ctx, _, sim = _jump_on_fixed_inputs(paper_model, cfg, [1.0, 0.0, 1.0, 0.0])
    _tick_until(sim, c, ctx, 8, dt)
    diag = c.GetOutputPort("diagnostics").Eval(ctx)
    assert diag[8] - diag[5] == pytest.approx(cfg.mhpc_handover_timeout, abs=1.01 * dt)


def test_pitch_estimate_is_the_state_ports(paper_model):
    """The diagnostics' base pitch is the estimated state's (no filter of its own)."""
    c, ctx, _, sim = _jump_on_fixed_inputs(paper_model, Jump(), np.ones(4))
    x = _standing_state(paper_model)
    q0 = paper_model.base_q_start
    x[q0 : q0 + 4] = [np.cos(0.05), 0.0, np.sin(0.05), 0.0]  # pitched 0.1 rad
    c.GetInputPort("estimated_state").FixValue(ctx, x)
    sim.AdvanceTo(0.01)
    assert c.GetOutputPort("diagnostics").Eval(ctx)[6] == pytest.approx(0.1, abs=1e-12)


# A jump that lifts off at about 0.55 s and hands over to the MHPC at about 1 s.
_SHORT_JUMP = ["controller.stand_time=0.05", "controller.crouch_time=0.25", "outputs.recording=false"]


@pytest.mark.slow
@pytest.mark.parametrize("landing", ["joint_pd", "mhpc"])
def test_jump_runs_alike_from_fresh_contexts(landing):
    """One jump diagram, three runs through the landing (two fresh contexts,
    then the first re-initialized): the same logs."""
    scenario = load_scenario("examples/jump.yaml", [*_SHORT_JUMP, f"controller.landing_balance={landing}"])
    station = build_station(scenario)
    try:
        runs = runs_from_fresh_contexts(station, 1.2 if landing == "mhpc" else 0.7)
    finally:
        station.close()
    _, diag = runs[0]["diagnostics"]
    assert diag[4, -1] > 0 and diag[5, -1] > diag[4, -1]  # lifted off and landed
    if landing == "mhpc":
        assert diag[8, -1] > diag[5, -1]  # and handed over to the MHPC
    assert_same_runs(runs)


def test_settle_time_is_from_touchdown_to_staying_at_rest():
    t = np.arange(0.0, 2.0, 0.01)
    com = np.zeros((len(t), 6))
    moving = t < 1.3
    com[moving, 0] = 0.01 * (1.3 - t[moving])  # slowly (10 mm/s) to its final place at 1.3 s
    com[moving, 3] = -0.01
    com[t < 0.5, 3] = -0.5  # fast before touchdown at 0.5 s
    # within 5 mm of the final place from 0.8 s: 0.3 s after touchdown
    assert settle_time(t, com, touchdown=0.5) == pytest.approx(0.3, abs=0.011)
    assert settle_time(t, com, touchdown=-1.0) == -1.0
    com[-1, 3] = 0.1  # still moving at the end: not settled
    assert settle_time(t, com, touchdown=0.5) == -1.0


def _connections(diagram) -> dict:
    """{(system, input port name): (system, output port name)} of a diagram."""
    return {(dst.get_name(), dst.get_input_port(i).get_name()): (src.get_name(), src.get_output_port(o).get_name())
            for (dst, i), (src, o) in diagram.connection_map().items()}


def test_mhpc_landing_is_wired_behind_the_jump_controller():
    scenario = load_scenario("examples/jump.yaml", ["controller.landing_balance=mhpc", "state_source=ground_truth",
                                                    "outputs.recording=false"])
    station = build_station(scenario, log=True)
    assert station.side.name == "jump" and "mhpc_diagnostics" in station.loggers
    connections = _connections(station.diagram)
    # The robot is driven by the selector: the jump's command, then the MHPC's.
    assert connections[("robot", ports.COMMAND)] == ("command_selector", ports.COMMAND)
    assert connections[("command_selector", "jump_command")] == ("controller", ports.COMMAND)
    assert connections[("command_selector", "balance_command")] == ("landing_mhpc", ports.COMMAND)
    assert connections[("command_selector", "phase")] == ("controller", "phase")
    assert connections[("landing_reference", "phase")] == ("controller", "phase")
    # Everything that reads the floating-base state reads the state port given.
    for system in ("controller", "landing_reference", "landing_mhpc"):
        assert connections[(system, "estimated_state")] == ("robot", ports.TRUE_STATE)


def test_jump_side_reads_the_estimator_by_default():
    for landing, command in (("mhpc", "command_selector"), ("joint_pd", "controller")):
        scenario = load_scenario("examples/jump.yaml", [f"controller.landing_balance={landing}",
                                                        "outputs.recording=false"])
        station = build_station(scenario, log=True)
        connections = _connections(station.diagram)
        assert connections[("robot", ports.COMMAND)] == (command, ports.COMMAND)
        readers = ("controller", "landing_reference", "landing_mhpc") if landing == "mhpc" else ("controller",)
        for system in readers:
            assert connections[(system, "estimated_state")] == ("estimator", "estimated_state")
        assert ("mhpc_diagnostics" in station.loggers) == (landing == "mhpc")


def test_bad_landing_mhpc_value_names_its_key():
    from bruce_drake.config import ConfigError

    with pytest.raises(ConfigError, match="controller.mhpc.horizon_steps"):
        load_scenario("examples/jump.yaml", ["controller.mhpc.horizon_steps=1"])
    with pytest.raises(ConfigError, match="controller.landing_settle_time"):
        load_scenario("examples/jump.yaml", ["controller.landing_settle_time=0"])
