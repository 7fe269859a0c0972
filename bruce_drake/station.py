"""Builds the diagram of a scenario: robot block, controller, logging, viewer.

The controller side connects to the robot block by port name only (the
contract of :mod:`bruce_drake.ports`), so a ``!Sim`` and a ``!Hardware``
robot give the same controller side. Controllers are made by the factory
registered for their config type in ``CONTROLLER_FACTORIES``; a factory adds
the controller (and whatever it needs, such as a reference source) to the
builder, connects it, and returns it.
"""

import dataclasses
from dataclasses import dataclass, field

from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from bruce_drake import ports
from bruce_drake.config import Damping, Hardware, Impedance, Mhpc, Scenario, Sim, Walk, controller_model_config
from bruce_drake.models.description import BruceModel, make_bruce_plant
from bruce_drake.systems.baseline import DampingController, ImpedanceController
from bruce_drake.systems.estimator import ContactSwitchEstimator
from bruce_drake.systems.jump import Jump, JumpController
from bruce_drake.systems.seesaw import Seesaw, SeesawController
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
    estimator: object = None  # ContactSwitchEstimator
    state_port: object = None  # what controllers read as the floating-base state (see state_source)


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

    controller, _ = add_mhpc(builder, robot, model, scenario.controller, state_port=state_port(builder, scenario, robot),
                             connect_command=False, name="controller")
    return controller


def _walk(builder, scenario, robot, model):
    from bruce_drake.systems.walking.factory import make_walking_controller

    if scenario.controller.mode == "closed_loop":
        from bruce_drake.systems.walking.closed_loop import add_closed_loop_walk
        from bruce_drake.systems.walking.controller import WalkingController
        from bruce_drake.systems.walking.factory import walking_params

        walker = WalkingController(model, walking_params(scenario.controller))
        return add_closed_loop_walk(builder, robot, model, walker, scenario.controller.mhpc,
                                    scenario.outputs.log_period, scenario.controller.swing_leg_pd,
                                    state_port=state_port(builder, scenario, robot),
                                    touchdown_depth=scenario.controller.touchdown_depth,
                                    anchor=anchor_to_stance_foot(scenario))
    controller = builder.AddNamedSystem("controller", make_walking_controller(scenario.controller, model))
    builder.Connect(robot.GetOutputPort(ports.JOINT_STATE), controller.GetInputPort(ports.JOINT_STATE))
    return controller


def _jump(builder, scenario, robot, model):
    controller = builder.AddNamedSystem("controller", JumpController(model, scenario.controller))
    for name in (ports.JOINT_STATE, ports.CONTACTS, ports.IMU):
        builder.Connect(robot.GetOutputPort(name), controller.GetInputPort(name))
    if scenario.controller.landing_balance == "mhpc":
        # The MHPC balances the landing: it reads the state port (estimator
        # or ground truth) and its command goes to balance_command.
        from bruce_drake.systems.jump_landing import add_jump_mhpc_landing

        add_jump_mhpc_landing(builder, robot, model, controller, scenario.controller,
                              state_port(builder, scenario, robot), scenario.outputs.log_period)
    return controller


def _seesaw(builder, scenario, robot, model):
    controller = builder.AddNamedSystem("controller", SeesawController(model, scenario.controller))
    for name in (ports.JOINT_STATE, ports.IMU, ports.CONTACTS):
        builder.Connect(robot.GetOutputPort(name), controller.GetInputPort(name))
    return controller


CONTROLLER_FACTORIES = {Impedance: _impedance, Damping: _damping, Mhpc: _mhpc, Jump: _jump, Seesaw: _seesaw,
                        Walk: _walk}


ESTIMATOR_OUTPUTS = ("estimated_state", "contact_state", "health")


def add_estimator(builder, scenario: Scenario, robot, model: BruceModel) -> ContactSwitchEstimator:
    """The state estimator on the robot block's sensor ports, named 'estimator'.
    In simulation its initial xy is the scenario's base offset (on hardware,
    the configured convention)."""
    config = scenario.estimator
    if isinstance(scenario.robot, Sim):
        offset = scenario.initial_state.base_offset
        xy = [config.initial_base_xy[0] + offset[0], config.initial_base_xy[1] + offset[1]]
        config = dataclasses.replace(config, initial_base_xy=xy)
    estimator = builder.AddNamedSystem("estimator", ContactSwitchEstimator(config, model))
    for name in (ports.JOINT_STATE, ports.IMU, ports.CONTACTS):
        builder.Connect(robot.GetOutputPort(name), estimator.GetInputPort(name))
    return estimator


def anchor_to_stance_foot(scenario: Scenario) -> bool:
    """Closed-loop walking: whether the MHPC tracks the plan relative to the
    stance foot (as configured; unset, when it reads the estimator)."""
    c = scenario.controller
    if c.anchor_to_stance_foot is not None:
        return bool(c.anchor_to_stance_foot)
    return scenario.state_source != "ground_truth"


def state_port(builder, scenario: Scenario, robot):
    """The floating-base state (plant q, v: 33) a controller factory connects
    to: the estimator's estimate, or with ``state_source: ground_truth`` the
    simulation's true state."""
    if scenario.state_source == "ground_truth":
        return robot.GetOutputPort(ports.TRUE_STATE)
    return builder.GetSubsystemByName("estimator").GetOutputPort("estimated_state")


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
    estimator = add_estimator(builder, scenario, robot, model)
    state = state_port(builder, scenario, robot)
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
        if robot.HasOutputPort("true_board"):  # seesaw scene
            names.append("true_board")
        for name in names:
            loggers[name] = LogVectorOutput(robot.GetOutputPort(name), builder, period)
        loggers[ports.COMMAND] = LogVectorOutput(command_source.GetOutputPort(ports.COMMAND), builder, period)
        for name in ESTIMATOR_OUTPUTS:
            loggers[name] = LogVectorOutput(estimator.GetOutputPort(name), builder, period)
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
    return Station(scenario, diagram, robot, controller, model, loggers, visualizer, meshcat,
                   estimator, state)

