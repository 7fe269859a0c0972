"""Seesaw: SO(3) helpers, attitude observer, ground observer, leveling law, IK
posture, the board scene, and a shortened run asserting the pass condition."""

import numpy as np
import pytest
from fresh_context import assert_same_runs, runs_from_fresh_contexts
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from bruce_drake import ports
from bruce_drake.config import Sim, load_scenario
from bruce_drake.models.leg_kinematics import LegKinematics, rot_x, rot_y, rot_z
from bruce_drake.rotations import quat_to_R, roll_pitch, so3_exp, so3_log, tilt_only
from bruce_drake.run import run_scenario
from bruce_drake.station import build_station
from bruce_drake.systems.attitude import AttitudeObserver
from bruce_drake.systems.scene import SeesawBoard
from bruce_drake.systems.seesaw import SeesawPosture, So3Observer, So3Pid, average_rotation
from bruce_drake.systems.sim_bruce import SimBruce


def test_exp_log_round_trip_and_tilt():
    rng = np.random.default_rng(0)
    for _ in range(50):
        w = rng.normal(size=3)
        w *= rng.uniform(0.0, 3.0) / np.linalg.norm(w)
        np.testing.assert_allclose(so3_log(so3_exp(w)), w, atol=1e-9)
    R = rot_z(0.7) @ rot_y(0.1) @ rot_x(-0.05)
    np.testing.assert_allclose(roll_pitch(tilt_only(R)), (-0.05, 0.1), atol=1e-12)
    np.testing.assert_allclose(average_rotation([rot_y(0.1), rot_y(0.3)]), rot_y(0.2), atol=1e-12)


class _TurningImu(LeafSystem):
    """What the IMU of a base turning about y at a constant ``rate`` from
    pitch ``pitch0`` reads at rest otherwise: gravity's specific force in the
    base frame, and the rate."""

    def __init__(self, rate: float, pitch0: float, gravity: float):
        super().__init__()
        self.rate, self.pitch0, self.g = rate, pitch0, gravity
        self.DeclareVectorOutputPort(ports.IMU, 6, self._calc)

    def pitch(self, t: float) -> float:
        return self.pitch0 + self.rate * t

    def _calc(self, context, output: BasicVector):
        R = rot_y(self.pitch(context.get_time()))
        output.SetFromVector([*(R.T @ [0.0, 0.0, self.g]), 0.0, self.rate, 0.0])


def _observer_pitch(observer, context) -> float:
    return roll_pitch(quat_to_R(*observer.GetOutputPort("orientation").Eval(context)))[1]


def test_attitude_observer_tracks_a_constant_rotation_rate_alike_from_fresh_contexts(paper_model):
    builder = DiagramBuilder()
    imu = builder.AddSystem(_TurningImu(rate=0.1, pitch0=0.05, gravity=paper_model.gravity))
    observer = builder.AddSystem(AttitudeObserver(paper_model, rate_hz=500.0, k_accel=0.3))
    builder.Connect(imu.get_output_port(), observer.GetInputPort(ports.IMU))
    diagram = builder.Build()
    pitches = []
    for _ in range(2):
        context = diagram.CreateDefaultContext()
        Simulator(diagram, context).AdvanceTo(10.0)
        pitches.append(_observer_pitch(observer, observer.GetMyContextFromRoot(context)))
    assert pitches[0] == pitches[1]
    # Started level, 0.05 rad off: the accelerometer pulls the error away
    # (exp(-0.3 * 10) of it is left) while the gyro carries the turn.
    assert pitches[0] == pytest.approx(imu.pitch(10.0), abs=0.05 * np.exp(-3.0) + 1e-3)


def test_attitude_observer_coasts_on_the_gyro_in_free_fall_and_waits_for_the_first_sample(paper_model):
    observer = AttitudeObserver(paper_model, rate_hz=500.0, k_accel=2.0)
    context = observer.CreateDefaultContext()
    reading = observer.GetInputPort(ports.IMU).FixValue(context, np.zeros(6))
    simulator = Simulator(observer, context)
    simulator.AdvanceTo(0.1)  # no sample yet: level, no turn
    assert _observer_pitch(observer, context) == 0.0
    reading.GetMutableData().set_value([0.0, 0.0, 1e-3, 0.0, 1.0, 0.0])  # free fall while turning
    simulator.AdvanceTo(0.3)
    assert _observer_pitch(observer, context) == pytest.approx(0.2, abs=2.01 * 0.002)


def test_attitude_observer_learns_a_gyro_bias(paper_model):
    observer = AttitudeObserver(paper_model, rate_hz=500.0, k_accel=0.3, k_bias=0.1)
    context = observer.CreateDefaultContext()
    # Standing still, the gyro off by 0.01 rad/s in pitch.
    observer.GetInputPort(ports.IMU).FixValue(context, [0.0, 0.0, paper_model.gravity, 0.0, 0.01, 0.0])
    Simulator(observer, context).AdvanceTo(40.0)
    assert observer.gyro_bias(context)[1] == pytest.approx(0.01, rel=0.05)
    assert abs(np.degrees(_observer_pitch(observer, context))) < 0.1


def test_ground_observer_converges_and_follows_a_turning_board_without_lag():
    obs = So3Observer(16.0, 64.0)
    R, w = np.eye(3), np.zeros(3)
    for _ in range(1000):
        R, w = obs.step(R, w, rot_y(0.15), 0.002)
    np.testing.assert_allclose(R, rot_y(0.15), atol=1e-6)
    rate = 0.3
    for k in range(2000):
        R, w = obs.step(R, w, rot_y(0.15 + rate * 0.002 * k), 0.002)
    assert abs(roll_pitch(R)[1] - (0.15 + rate * 0.002 * 1999)) < 1e-3  # type 2: no ramp lag
    assert w[1] == pytest.approx(rate, rel=1e-2)
    R_coast, _ = obs.step(R, w, None, 0.1)  # no measurement: coasts on the rate
    assert roll_pitch(R_coast)[1] == pytest.approx(roll_pitch(R)[1] + rate * 0.1, abs=1e-3)


def test_integral_law_levels_a_body_whose_posture_sags():
    """The body's attitude is the command composed with an unknown sag (the
    joint PD under load, the estimate's error); the integral removes it."""
    pid = So3Pid(kp=0.0, ki=4.0, kd=0.0, limit_rad=np.radians(10.0))
    sag = rot_y(np.radians(3.0)) @ rot_x(np.radians(-1.0))
    R_cmd, integral = np.eye(3), np.zeros(3)
    for _ in range(3000):
        R_body = rot_z(0.4) @ R_cmd @ sag  # yaw is ignored by the law
        R_cmd, integral = pid.step(integral, R_body, np.zeros(3), 0.002)
    roll, pitch = roll_pitch(rot_z(0.4) @ R_cmd @ sag)
    assert abs(roll) < 1e-3 and abs(pitch) < 1e-3


def test_integral_is_clamped():
    pid = So3Pid(kp=0.0, ki=4.0, kd=0.0, limit_rad=np.radians(5.0))
    integral = np.zeros(3)
    for _ in range(5000):
        R_cmd, integral = pid.step(integral, rot_y(0.5), np.zeros(3), 0.002)
    assert np.degrees(abs(roll_pitch(R_cmd)[1])) == pytest.approx(5.0, abs=1e-6)


def test_posture_puts_feet_flat_on_the_board_and_base_over_them(paper_model):
    m = paper_model
    posture = SeesawPosture(m)
    legs = LegKinematics(m.params)
    q0 = legs.ankle_positions(m.q_nominal_joints)
    for board in (-0.17, 0.0, 0.12):
        R_WG = rot_y(board)
        q, clipped = posture.joints(R_WG, np.eye(3))
        assert not clipped
        for _s, R_BF in legs.foot_rotations(q).items():
            np.testing.assert_allclose(R_BF, R_WG, atol=1e-5)  # body level: world = base frame
        ankles = legs.ankle_positions(q)
        mid0, mid = 0.5 * (q0["r"] + q0["l"]), 0.5 * (ankles["r"] + ankles["l"])
        np.testing.assert_allclose(mid, mid0, atol=1e-9)  # base straight above the middle of the ankles
        np.testing.assert_allclose(ankles["l"] - ankles["r"], R_WG @ (q0["l"] - q0["r"]), atol=1e-9)
    # Body commanded pitched: the feet stay on the ground, in world.
    R_WB = rot_y(np.radians(3.0))
    q, _ = posture.joints(rot_y(0.1), R_WB)
    for R_BF in legs.foot_rotations(q).values():
        np.testing.assert_allclose(R_WB @ R_BF, rot_y(0.1), atol=1e-5)


@pytest.fixture(scope="module")
def seesaw_robot():
    board = SeesawBoard(amplitude_deg=10.0, frequency_hz=0.25)
    return SimBruce(Sim(scene=board)), board


def test_seesaw_scene_keeps_the_robot_ports_and_adds_true_board(seesaw_robot):
    robot, board = seesaw_robot
    for name, size in {**ports.ROBOT_OUTPUTS, **ports.GROUND_TRUTH_OUTPUTS}.items():
        assert robot.GetOutputPort(name).size() == size, name
    assert robot.GetOutputPort("true_board").size() == 2
    ctx = robot.CreateDefaultContext()
    robot.set_standing_state(ctx)
    x = robot.GetOutputPort(ports.TRUE_STATE).Eval(ctx)
    sm = robot.state_model
    assert x[sm.base_q_start + 6] == pytest.approx(robot.model.params.standing_base_height + board.top_height)
    # Feet on the board, their middle over the pivot.
    q = robot.plant.GetPositions(robot.GetSubsystemContext(robot.plant, ctx))
    feet = robot.model.contact_positions(q)
    np.testing.assert_allclose(feet[:, 2], board.top_height, atol=1e-6)
    assert abs(feet[:, 0].mean()) < 1e-9


def test_board_drive_tracks_its_sinusoid(seesaw_robot):
    from pydrake.systems.analysis import Simulator

    robot, board = seesaw_robot
    ctx = robot.CreateDefaultContext()
    robot.set_standing_state(ctx)
    m = robot.model
    robot.GetInputPort(ports.COMMAND).FixValue(ctx, ports.pack_command(m.q_nominal_joints, 0, 0, 40.0, 1.0))
    sim = Simulator(robot, ctx)
    sim.AdvanceTo(0.3)  # (a fixed posture falls off soon after: that is the controller's job)
    angle = robot.GetOutputPort("true_board").Eval(ctx)[0]
    assert np.degrees(angle) == pytest.approx(10.0 * np.sin(2 * np.pi * 0.25 * 0.3), abs=0.2)
    # The switches read the normal force on the tilted board.
    contacts = robot.GetOutputPort(ports.CONTACTS).Eval(ctx)
    assert contacts.sum() >= 2


@pytest.mark.parametrize("variant", ["paper", "bruce_op"])
def test_seesaw_run_keeps_the_body_level(tmp_path, variant):
    """Shortened examples/seesaw.yaml (3 s of the 0.25 Hz, +-10 deg swing):
    the pass condition of the issue, body pitch error <= 2 deg."""
    scenario = load_scenario("examples/seesaw.yaml", ["duration=3.0", "outputs.recording=false",
                                                       f"robot.model.params={variant}", f"controller_model.params={variant}"])
    summary = run_scenario(scenario, tmp_path, progress=False)
    assert summary["fell"] is False
    assert summary["seesaw_board_swing_deg"] > 9.0
    assert summary["seesaw_body_pitch_error_max_deg"] <= 2.0
    assert summary["seesaw_body_roll_error_max_deg"] <= 2.0
    assert (tmp_path / "seesaw_angles.png").stat().st_size > 10_000


def test_ground_from_feet_reads_pitch_from_the_soles_and_roll_from_the_ankle_line(paper_model):
    posture = SeesawPosture(paper_model)
    for pitch, roll in ((0.1, 0.0), (-0.15, 0.04), (0.0, -0.06)):
        R_WG = rot_y(pitch) @ rot_x(roll)
        q, _ = posture.joints(R_WG, np.eye(3))
        est_roll, est_pitch = roll_pitch(posture.ground_from_feet(np.eye(3), q))
        assert est_pitch == pytest.approx(pitch, abs=2e-3)
        assert est_roll == pytest.approx(roll, abs=1e-6)
        # Seen from a tilted body the same ground reads the same.
        R_WB = rot_y(0.05)
        q, _ = posture.joints(R_WG, R_WB)
        est_roll, est_pitch = roll_pitch(posture.ground_from_feet(R_WB, q))
        assert est_pitch == pytest.approx(pitch, abs=2e-3)
        assert est_roll == pytest.approx(roll, abs=2e-3)


def test_scene_config_is_checked_by_key():
    from bruce_drake.config import ConfigError, loads_scenario

    text = "robot: !Sim\n  scene: !SeesawBoard {amplitude_deg: 40.0}\ncontroller: !Seesaw {}\n"
    with pytest.raises(ConfigError, match="robot.scene.amplitude_deg"):
        loads_scenario(text)
    with pytest.raises(ConfigError, match="lenght"):
        loads_scenario("robot: !Sim\n  scene: !SeesawBoard {lenght: 1.0}\n")
    with pytest.raises(ConfigError, match="controller.k_ground"):
        loads_scenario("controller: !Seesaw {k_ground: 0.0}\n")
    flat = loads_scenario("robot: !Sim\n  scene: !FlatGround {}\n")
    assert type(flat.robot.scene).__name__ == "FlatGround"


def test_the_station_puts_the_attitude_observer_before_the_seesaw_controller():
    station = build_station(load_scenario("examples/seesaw.yaml", ["outputs.recording=false"]), log=False)
    connections = {(dst.get_name(), dst.get_input_port(i).get_name()): (src.get_name(),
                                                                       src.get_output_port(o).get_name())
                   for (dst, i), (src, o) in station.diagram.connection_map().items()}
    assert connections[("attitude", ports.IMU)] == ("robot", ports.IMU)
    assert connections[("controller", "orientation")] == ("attitude", "orientation")
    assert connections[("robot", ports.COMMAND)] == ("controller", ports.COMMAND)


@pytest.mark.slow
def test_seesaw_runs_alike_from_fresh_contexts():
    """One seesaw diagram, three runs of 1 s (two fresh contexts, then the
    first re-initialized): the same logs, the attitude observer's, the
    ground observer's and the integral's state being in the context."""
    station = build_station(load_scenario("examples/seesaw.yaml", ["outputs.recording=false"]))
    runs = runs_from_fresh_contexts(station, 1.0)
    _, diag = runs[0]["diagnostics"]
    assert np.abs(diag[1]).max() > np.radians(2.0)  # the board estimate moved
    assert_same_runs(runs)
