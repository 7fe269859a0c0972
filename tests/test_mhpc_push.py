"""Integration: the MHPC recovers a push that gives the CoM about 0.1 m/s."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from bruce_drake import ports
from bruce_drake.config import Sim
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.sides import SideInputs
from bruce_drake.systems.mhpc import DIAG, DIAGNOSTICS, Mhpc, add_mhpc_side
from bruce_drake.systems.pushes import Push
from bruce_drake.systems.sim_bruce import SimBruce

PUSH_TIME = 0.2


@pytest.mark.slow
@pytest.mark.parametrize("timing", [{}, {"compute_delay": 0.002, "worker_process": True}],
                         ids=["in-process", "worker, one-period delay"])
def test_push_recovered(timing):
    builder = DiagramBuilder()
    push = Push(time=PUSH_TIME, duration=0.02, impulse=[0.36, 0.0, 0.0], point=[0.0, 0.0, 0.0])
    robot = builder.AddNamedSystem("robot", SimBruce(Sim(), [push]))
    side = add_mhpc_side(SideInputs(builder, robot, make_bruce_plant("paper"), robot.GetOutputPort(ports.TRUE_STATE)),
                         Mhpc(**timing))
    builder.Connect(side.command, robot.GetInputPort(ports.COMMAND))
    controller = builder.GetSubsystemByName("controller")
    com_log = builder.AddNamedSystem("com_log", VectorLogSink(6, publish_period=0.01))
    builder.Connect(robot.GetOutputPort(ports.TRUE_COM), com_log.get_input_port())
    diag_log = builder.AddNamedSystem("diag_log", VectorLogSink(len(DIAGNOSTICS), publish_period=0.01))
    builder.Connect(controller.GetOutputPort("diagnostics"), diag_log.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    robot.set_standing_state(robot.GetMyMutableContextFromRoot(context))
    simulator.AdvanceTo(PUSH_TIME + 2.0)
    controller.close()
    log = com_log.FindLog(context)
    t, com = log.sample_times(), log.data()
    before = com[:3, np.searchsorted(t, PUSH_TIME) - 1]
    peak_speed = np.linalg.norm(com[3:], axis=0).max()
    assert 0.07 < peak_speed < 0.15  # the push is about the paper's 0.1 m/s
    assert np.linalg.norm(com[:3, -1] - before) < 0.005
    assert np.linalg.norm(com[3:, -1]) < 0.01
    assert com[2].min() > before[2] - 0.02  # never fell
    assert diag_log.FindLog(context).data()[DIAG["fallback_count"], -1] == 0
