"""robot.faults: each kind of sensor fault, injected from its start time."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from bruce_drake.config import ConfigError, loads_scenario
from bruce_drake.models.joints import CONTACT_NAMES, JOINT_NAMES, NUM_JOINTS
from bruce_drake.systems.sensors import IMU_FULL_SCALE, SensorFault, SensorFaults

IMU = np.arange(1.0, 7.0)
CONTACTS = np.ones(4)
JOINTS = np.linspace(0.1, 2.0, 2 * NUM_JOINTS)


def outputs(fault, t, imu_later=IMU, joints_later=JOINTS):
    """The faulted readings at ``t``, the inputs changing to the ``*_later``
    values at 0.05 s (after a fault starting at 0.04 s)."""
    system = SensorFaults([fault], 0.001)
    simulator = Simulator(system)
    context = simulator.get_mutable_context()
    for name, value in (("imu_in", IMU), ("contacts_in", CONTACTS), ("joint_state_in", JOINTS)):
        system.GetInputPort(name).FixValue(context, value)
    simulator.AdvanceTo(min(t, 0.05))
    if t > 0.05:
        system.GetInputPort("imu_in").FixValue(context, imu_later)
        system.GetInputPort("joint_state_in").FixValue(context, joints_later)
        simulator.AdvanceTo(t)
    return [system.GetOutputPort(n).Eval(context) for n in ("imu", "contacts", "joint_state")]


def test_switch_faults():
    _, c, _ = outputs(SensorFault("switch_open", 0.04), 0.03)
    assert np.all(c == 1.0)  # before the start
    _, c, _ = outputs(SensorFault("switch_open", 0.04), 0.06)
    assert np.all(c == 0.0)  # all four dead
    _, c, _ = outputs(SensorFault("switch_open", 0.04, contacts=["r_toe", "r_heel"]), 0.06)
    assert list(c) == [0.0, 0.0, 1.0, 1.0]  # two on one foot
    fault = SensorFault("switch_closed", 0.04, contacts=["l_heel"])
    assert outputs(fault, 0.06)[1][CONTACT_NAMES.index("l_heel")] == 1.0
    chatter = SensorFault("switch_chatter", 0.04, contacts=["r_toe"], period=0.01)
    readings = [outputs(chatter, t)[1][0] for t in (0.045, 0.055, 0.065)]
    assert readings == [1.0, 0.0, 1.0]


def test_imu_faults():
    imu, _, _ = outputs(SensorFault("imu_frozen", 0.04), 0.07, imu_later=-IMU)
    assert np.allclose(imu, IMU)  # the last sample before the fault, though the input changed
    imu, _, _ = outputs(SensorFault("imu_saturated", 0.04), 0.06)
    assert np.allclose(imu, np.repeat(IMU_FULL_SCALE, 3))


def test_encoder_faults():
    j = JOINT_NAMES.index("l_knee")
    _, _, x = outputs(SensorFault("encoder_frozen", 0.04, joint="l_knee"), 0.07, joints_later=JOINTS + 1.0)
    assert x[j] == JOINTS[j] and x[NUM_JOINTS + j] == JOINTS[NUM_JOINTS + j]
    others = [i for i in range(2 * NUM_JOINTS) if i not in (j, NUM_JOINTS + j)]
    assert np.allclose(x[others], JOINTS[others] + 1.0)
    _, _, x = outputs(SensorFault("encoder_jump", 0.04, joint="l_knee", jump_rad=0.3), 0.06)
    assert x[j] == pytest.approx(JOINTS[j] + 0.3) and np.allclose(np.delete(x, j), np.delete(JOINTS, j))


@pytest.mark.parametrize("text,key", [
    ("robot: !Sim {faults: [{kind: gremlin}]}", "robot.faults[0].kind"),
    ("robot: !Sim {faults: [{kind: switch_open, contacts: [r_knee]}]}", "robot.faults[0].contacts"),
    ("robot: !Sim {faults: [{kind: encoder_jump, joint: knee}]}", "robot.faults[0].joint"),
    ("robot: !Sim {faults: [{kind: imu_frozen, start_time: -1}]}", "robot.faults[0].start_time"),
    ("robot: !Sim {faults: [{kind: switch_chatter, period: 0}]}", "robot.faults[0].period"),
    ("robot: !Sim {faults: [{kind: encoder_jump, joint: r_knee, jump_rad: .inf}]}", "robot.faults[0].jump_rad"),
])
def test_fault_keys_are_checked(text, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        loads_scenario(text)


@pytest.mark.slow
def test_faults_reach_the_robot_blocks_ports():
    from bruce_drake.systems.sim_bruce import SimBruce

    s = loads_scenario("robot: !Sim {faults: [{kind: switch_open, start_time: 0.01}, "
                       "{kind: encoder_jump, joint: r_knee, start_time: 0.0, jump_rad: 0.5}]}")
    robot = SimBruce(s.robot, [])
    context = robot.CreateDefaultContext()
    robot.GetInputPort("command").FixValue(context, np.zeros(robot.GetInputPort("command").size()))
    simulator = Simulator(robot, context)
    simulator.AdvanceTo(0.02)
    assert np.all(robot.GetOutputPort("contacts").Eval(context) == 0.0)
    true_q = robot.GetOutputPort("true_state").Eval(context)
    assert np.all(np.isfinite(true_q))
