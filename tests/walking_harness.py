"""A walking diagram built as the station builds one (robot block,
estimator, the walking side, the same logs), without the station: it has
what :mod:`fresh_context` reads of a station (scenario, diagram, robot,
loggers) and the side itself."""

from dataclasses import dataclass

from pydrake.systems.framework import Diagram, DiagramBuilder

from bruce_drake import ports
from bruce_drake.config import Scenario, controller_model_config
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.sides import ControllerSide, SideInputs
from bruce_drake.station import add_estimator
from bruce_drake.systems.sim_bruce import SimBruce, resolve_params
from bruce_drake.systems.walking.side import add_walk_side


@dataclass
class WalkDiagram:
    scenario: Scenario
    diagram: Diagram
    robot: SimBruce
    side: ControllerSide
    loggers: dict


def build_walk(scenario: Scenario) -> WalkDiagram:
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("robot", SimBruce(scenario.robot, scenario.pushes))
    model = make_bruce_plant(resolve_params(controller_model_config(scenario)))
    estimator = add_estimator(builder, scenario, robot, model)
    if scenario.state_source == "ground_truth":
        state = robot.GetOutputPort(ports.TRUE_STATE)
    else:
        state = estimator.GetOutputPort("estimated_state")
    inputs = SideInputs(builder, robot, model, state, scenario.state_source, scenario.outputs.log_period)
    side = add_walk_side(inputs, scenario.controller)
    builder.Connect(side.command, robot.GetInputPort(ports.COMMAND))
    loggers = {name: inputs.log(robot.GetOutputPort(name))
               for name in list(ports.ROBOT_OUTPUTS) + list(ports.GROUND_TRUTH_OUTPUTS)}
    loggers[ports.COMMAND] = inputs.log(side.command)
    loggers["estimated_state"] = inputs.log(estimator.GetOutputPort("estimated_state"))
    if side.diagnostics is not None:
        loggers["diagnostics"] = inputs.log(side.diagnostics)
    loggers.update(side.loggers)
    return WalkDiagram(scenario, builder.Build(), robot, side, loggers)
