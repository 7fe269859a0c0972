"""The simulated robot block: its port contract and what its sensors say."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bruce_drake import ports
from bruce_drake.config import Sim
from bruce_drake.systems.pushes import Push, PushSchedule
from bruce_drake.systems.sim_bruce import SimBruce


@pytest.fixture(scope="module")
def standing():
    """SimBruce holding the nominal posture with a joint PD for 0.5 s."""
    robot = SimBruce(Sim())
    ctx = robot.CreateDefaultContext()
    robot.set_standing_state(ctx, drop_height=0.0)
    m = robot.model
    robot.GetInputPort(ports.COMMAND).FixValue(ctx, ports.pack_command(m.q_nominal_joints, 0, 0, 40, 0.8))
    Simulator(robot, ctx).AdvanceTo(0.5)
    return robot, ctx


def test_exports_exactly_the_contract():
    robot = SimBruce(Sim())
    inputs = {robot.get_input_port(i).get_name(): robot.get_input_port(i).size()
              for i in range(robot.num_input_ports())}
    assert inputs == ports.ROBOT_INPUTS
    outputs = {robot.get_output_port(i).get_name(): robot.get_output_port(i)
               for i in range(robot.num_output_ports())}
    for name, size in {**ports.ROBOT_OUTPUTS, **ports.GROUND_TRUTH_OUTPUTS}.items():
        assert outputs[name].size() == size, name
    assert set(outputs) == set(ports.ROBOT_OUTPUTS) | set(ports.GROUND_TRUTH_OUTPUTS) | set(ports.VIEWER_OUTPUTS)


def test_standing_robot_sensors(standing):
    robot, ctx = standing
    m = robot.model
    weight = m.mass * 9.81
    forces = robot.GetOutputPort(ports.TRUE_CONTACT_FORCES).Eval(ctx).reshape(4, 3)
    assert forces[:, 2].sum() == pytest.approx(weight, rel=0.02)
    assert np.all(forces[:, 2] > 2.0)
    np.testing.assert_array_equal(robot.GetOutputPort(ports.CONTACTS).Eval(ctx), np.ones(4))
    imu = robot.GetOutputPort(ports.IMU).Eval(ctx)
    assert imu[2] == pytest.approx(9.81, abs=0.05)  # the accelerometer reads +g when at rest
    assert np.linalg.norm(imu[3:]) < 0.01
    js = robot.GetOutputPort(ports.JOINT_STATE).Eval(ctx)
    np.testing.assert_allclose(js[:10], m.q_nominal_joints, atol=0.03)
    x = robot.GetOutputPort(ports.TRUE_STATE).Eval(ctx)
    np.testing.assert_allclose(js[:10], x[m.joint_q_index], atol=1e-12)
    com = robot.GetOutputPort(ports.TRUE_COM).Eval(ctx)
    np.testing.assert_allclose(com[:3], m.com_position(x[:17]), atol=1e-12)
    assert np.linalg.norm(com[3:]) < 0.02


def test_feet_in_the_air_open_the_switches():
    robot = SimBruce(Sim())
    ctx = robot.CreateDefaultContext()
    robot.set_standing_state(ctx, drop_height=0.2)
    robot.GetInputPort(ports.COMMAND).FixValue(ctx, ports.pack_command(0, 0, 0, 0, 0))
    Simulator(robot, ctx).AdvanceTo(0.05)
    np.testing.assert_array_equal(robot.GetOutputPort(ports.CONTACTS).Eval(ctx), np.zeros(4))
    assert np.abs(robot.GetOutputPort(ports.TRUE_CONTACT_FORCES).Eval(ctx)).max() == 0.0
    # In free fall the accelerometer reads (almost) nothing.
    assert np.linalg.norm(robot.GetOutputPort(ports.IMU).Eval(ctx)[:3]) < 0.5


def test_push_schedule_applies_force_in_its_window():
    robot = SimBruce(Sim())
    push = Push(time=0.1, duration=0.05, impulse=[0.5, 0, 0])
    schedule = PushSchedule(robot.plant, [push])
    ctx = schedule.CreateDefaultContext()
    assert schedule.get_output_port().Eval(ctx) == []
    ctx.SetTime(0.12)
    (f,) = schedule.get_output_port().Eval(ctx)
    np.testing.assert_allclose(f.F_Bq_W.translational(), [10.0, 0, 0])
    assert f.body_index == robot.plant.GetBodyByName("base").index()
    ctx.SetTime(0.151)
    assert schedule.get_output_port().Eval(ctx) == []
    with pytest.raises(ValueError, match="exactly one"):
        Push(time=0.0, force=[1, 0, 0], impulse=[1, 0, 0]).force_vector()


def test_a_push_moves_the_robot():
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimBruce(Sim(), [Push(time=0.02, duration=0.05, impulse=[0.4, 0, 0])]))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    rctx = robot.GetMyMutableContextFromRoot(ctx)
    robot.set_standing_state(rctx)
    m = robot.model
    robot.GetInputPort(ports.COMMAND).FixValue(rctx, ports.pack_command(m.q_nominal_joints, 0, 0, 40, 0.8))
    Simulator(diagram, ctx).AdvanceTo(0.08)
    assert robot.GetOutputPort(ports.TRUE_COM).Eval(rctx)[3] > 0.03  # pushed forward
