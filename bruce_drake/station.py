"""Builds the diagram of a scenario: robot block, controller, logging, viewer.

The controller side connects to the robot block by port name only (the
contract of :mod:`bruce_drake.ports`), so a ``!Sim`` and a ``!Hardware``
robot give the same controller side. Controllers are made by the factory
registered for their config type in ``CONTROLLER_FACTORIES``; a factory adds
the controller (and whatever it needs, such as a reference source) to the
builder, connects it, and returns it.
"""

from dataclasses import dataclass, field

from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from bruce_drake import ports
from bruce_drake.config import Damping, Hardware, Impedance, Mhpc, Scenario, Sim, Walk, controller_model_config
from bruce_drake.models.description import BruceModel, make_bruce_plant
from bruce_drake.systems.baseline import DampingController, ImpedanceController
from bruce_drake.systems.sim_bruce import SimBruce, resolve_params


@dataclass
class Station:
    scenario: Scenario
    diagram: object
    robot: object  # SimBruce (or the hardware block)
    controller: object
    controller_model: BruceModel
    loggers: dict = field(default_factory=dict)
    visualizer: object = None
    meshcat: object = None


def _impedance(builder, scenario, robot, model):
    c = scenario.controller
    controller = builder.AddNamedSystem(
        "controller", ImpedanceController(model, c.rate_hz, c.kp, c.kd, c.gravity_compensation))
    builder.Connect(robot.GetOutputPort(ports.JOINT_STATE), controller.GetInputPort(ports.JOINT_STATE))
    return controller


def _damping(builder, scenario, robot, model):
    controller = builder.AddNamedSystem("controller", DampingController(scenario.controller.kd))
    builder.Connect(robot.GetOutputPort(ports.JOINT_STATE), controller.GetInputPort(ports.JOINT_STATE))
    return controller


def _mhpc(builder, scenario, robot, model):
    from bruce_drake.systems.mhpc import add_mhpc

    # Ground-truth state until the estimator lands (estimator issue).
    if not robot.HasOutputPort(ports.TRUE_STATE):
        raise NotImplementedError("controller: !Mhpc needs an estimated state; on this robot block that is the "
                                  "estimator's, which is not wired yet (estimator issue)")
    controller, _ = add_mhpc(builder, robot, model, scenario.controller, connect_command=False, name="controller")
    return controller


def _walk(builder, scenario, robot, model):
    from bruce_drake.systems.walking.factory import make_walking_controller

    if scenario.controller.mode == "closed_loop":
        from bruce_drake.systems.walking.closed_loop import add_closed_loop_walk
        from bruce_drake.systems.walking.controller import WalkingController
        from bruce_drake.systems.walking.factory import walking_params

        if not robot.HasOutputPort(ports.TRUE_STATE):
            raise NotImplementedError("controller: !Walk mode closed_loop needs an estimated state (estimator issue)")
        walker = WalkingController(model, walking_params(scenario.controller))
        return add_closed_loop_walk(builder, robot, model, walker, scenario.controller.mhpc,
                                    scenario.outputs.log_period, scenario.controller.swing_leg_pd)
    controller = builder.AddNamedSystem("controller", make_walking_controller(scenario.controller, model))
    builder.Connect(robot.GetOutputPort(ports.JOINT_STATE), controller.GetInputPort(ports.JOINT_STATE))
    return controller


CONTROLLER_FACTORIES = {Impedance: _impedance, Damping: _damping, Mhpc: _mhpc, Walk: _walk}


def make_robot_block(scenario: Scenario):
    if isinstance(scenario.robot, Sim):
        return SimBruce(scenario.robot, scenario.pushes)
    if isinstance(scenario.robot, Hardware):
        # The real robot over BRUCE-CAN (or its emulator): the same contract
        # ports, no ground truth. Pushes act on the emulated robot only.
        from bruce_drake.hardware.bruce_hardware import BruceHardware

        return BruceHardware(scenario.robot, pushes=scenario.pushes)
    raise NotImplementedError(f"no robot block for {type(scenario.robot).__name__}")


def build_station(scenario: Scenario, meshcat: Meshcat | None = None, log: bool = True) -> Station:
    """The whole diagram of a scenario. With ``meshcat``, a visualizer is
    added (recording is started by the runner)."""
    builder = DiagramBuilder()
    robot = builder.AddNamedSystem("robot", make_robot_block(scenario))
    model = make_bruce_plant(resolve_params(controller_model_config(scenario)))
    factory = CONTROLLER_FACTORIES.get(type(scenario.controller))
    if factory is None:
        raise NotImplementedError(f"no controller factory for {type(scenario.controller).__name__}")
    controller = factory(builder, scenario, robot, model)
    # A factory may put a system after its controller (closed-loop walking does).
    command_source = getattr(controller, "command_source", controller)
    builder.Connect(command_source.GetOutputPort(ports.COMMAND), robot.GetInputPort(ports.COMMAND))

    loggers = {}
    if log:
        period = scenario.outputs.log_period
        names = list(ports.ROBOT_OUTPUTS)
        if isinstance(scenario.robot, Sim):
            names += list(ports.GROUND_TRUTH_OUTPUTS)
        for name in names:
            loggers[name] = LogVectorOutput(robot.GetOutputPort(name), builder, period)
        loggers[ports.COMMAND] = LogVectorOutput(command_source.GetOutputPort(ports.COMMAND), builder, period)
        if controller.HasOutputPort("diagnostics"):
            loggers["diagnostics"] = LogVectorOutput(controller.GetOutputPort("diagnostics"), builder, period)
        loggers.update(getattr(controller, "extra_loggers", {}))  # a factory's own, e.g. closed-loop walking

    visualizer = None
    if meshcat is not None and isinstance(robot, SimBruce):
        params = MeshcatVisualizerParams(publish_period=1.0 / scenario.outputs.recording_fps)
        # The scene graph lives inside the robot block, which exports its query port.
        visualizer = MeshcatVisualizer.AddToBuilder(builder, robot.GetOutputPort("query_object"), meshcat, params)
    diagram = builder.Build()
    diagram.set_name(scenario.name)
    return Station(scenario, diagram, robot, controller, model, loggers, visualizer, meshcat)

