"""A controller side in a diagram of its own: the simulated robot block, the
estimator and the side's factory, logged the way a run logs them. For the
fresh-context tests, which compare whole runs of one diagram."""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from bruce_drake import ports
from bruce_drake.config import Scenario, controller_model_config
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.sides import SideInputs
from bruce_drake.systems.estimator import ContactSwitchEstimator
from bruce_drake.systems.sim_bruce import SimBruce, resolve_params


class SideDiagram:
    """``factory(inputs, scenario.controller)`` wired to a SimBruce and a
    ContactSwitchEstimator; ``run`` simulates one fresh context."""

    def __init__(self, scenario: Scenario, factory):
        self.scenario = scenario
        builder = DiagramBuilder()
        self.robot = robot = builder.AddNamedSystem("robot", SimBruce(scenario.robot, scenario.pushes))
        self.robot_model = robot.state_model  # the layout of true_state (a report's robot_model)
        model = make_bruce_plant(resolve_params(controller_model_config(scenario)))
        estimator = builder.AddNamedSystem("estimator", ContactSwitchEstimator(scenario.estimator, model))
        for name in (ports.JOINT_STATE, ports.IMU, ports.CONTACTS):
            builder.Connect(robot.GetOutputPort(name), estimator.GetInputPort(name))
        state = (robot.GetOutputPort(ports.TRUE_STATE) if scenario.state_source == "ground_truth"
                 else estimator.GetOutputPort("estimated_state"))
        inputs = SideInputs(builder, robot, model, state, scenario.state_source, scenario.outputs.log_period)
        self.side = side = factory(inputs, scenario.controller)
        builder.Connect(side.command, robot.GetInputPort(ports.COMMAND))
        names = [*ports.ROBOT_OUTPUTS, *ports.GROUND_TRUTH_OUTPUTS]
        if robot.HasOutputPort("true_board"):
            names.append("true_board")
        self.loggers = {name: inputs.log(robot.GetOutputPort(name)) for name in names}
        self.loggers[ports.COMMAND] = inputs.log(side.command)
        self.loggers["estimated_state"] = inputs.log(estimator.GetOutputPort("estimated_state"))
        if side.diagnostics is not None:
            self.loggers["diagnostics"] = inputs.log(side.diagnostics)
        self.loggers.update(side.loggers)
        self.diagram = builder.Build()

    def run(self, duration: float | None = None, context=None) -> dict:
        """Logs (name -> VectorLog) of a run from ``context`` (default: a
        fresh one), the robot put down as the scenario says. A context that
        has run before is re-initialized: its time, state and logs reset."""
        if context is None:
            context = self.diagram.CreateDefaultContext()
        else:
            context.SetTimeStateAndParametersFrom(self.diagram.CreateDefaultContext())
            for logger in self.loggers.values():
                logger.FindMutableLog(context).Clear()
        init = self.scenario.initial_state
        self.robot.set_standing_state(self.robot.GetMyMutableContextFromRoot(context), init.drop_height,
                                      init.base_offset, init.base_velocity)
        simulator = Simulator(self.diagram, context)
        simulator.Initialize()
        simulator.AdvanceTo(self.scenario.duration if duration is None else duration)
        return {name: logger.FindLog(context) for name, logger in self.loggers.items()}


def assert_same_logs(a: dict, b: dict, wall_clock: dict | None = None) -> None:
    """The two runs' logs are identical, sample for sample, but for the rows
    ``wall_clock`` names per log (measured compute times)."""
    assert a.keys() == b.keys()
    for name in a:
        assert np.array_equal(a[name].sample_times(), b[name].sample_times()), name
        rows = np.setdiff1d(np.arange(a[name].data().shape[0]), (wall_clock or {}).get(name, []))
        assert np.array_equal(a[name].data()[rows], b[name].data()[rows]), name


def fresh_context_runs(diagram: SideDiagram, duration: float) -> list[dict]:
    """Copies of the logs of three runs: two fresh contexts, then the first
    context re-initialized and run again."""
    first = diagram.diagram.CreateDefaultContext()
    runs = []
    for context in (first, None, first):
        logs = diagram.run(duration, context)
        runs.append({name: _Copy(log) for name, log in logs.items()})
    return runs


class _Copy:
    """A VectorLog's samples, kept after its context runs on."""

    def __init__(self, log):
        self._t, self._x = log.sample_times().copy(), log.data().copy()

    def sample_times(self):
        return self._t

    def data(self):
        return self._x
