import pytest

from bruce_drake.config import (
    ConfigError,
    Damping,
    Impedance,
    Sim,
    apply_override,
    dump_scenario,
    load_scenario,
    loads_scenario,
)


def test_defaults_and_tags():
    s = loads_scenario("robot: !Sim {friction: 0.6}\ncontroller: !Damping {kd: 0.2}\n")
    assert isinstance(s.robot, Sim) and s.robot.friction == 0.6
    assert isinstance(s.controller, Damping) and s.controller.kd == 0.2
    assert isinstance(loads_scenario("{}").controller, Impedance)


def test_dump_round_trips():
    s = loads_scenario("robot: !Sim {friction: 0.6}\npushes: [{time: 1.0, impulse: [0.3, 0, 0]}]\n")
    again = loads_scenario(dump_scenario(s))
    assert again == s


@pytest.mark.parametrize("text,key", [
    ("robot: !Sim {frction: 1}", "robot.frction"),
    ("robot: !Sim {imu: {rate_hz: abc}}", "robot.imu.rate_hz"),
    ("robot: !Sim {imu: {accel_bias: [0, 0]}}", "robot.imu.accel_bias"),
    ("controller: !Foo {}", "controller"),
    ("duration: -1", "duration"),
    ("pushes: [{time: 1}]", "pushes[0]"),
    ("pushes: [{time: 1, force: [1, 2, x]}]", "pushes[0].force[2]"),
    ("robot: !Sim {model: {params: 3}}", "robot.model.params"),
    ("robot: !Sim {discrete_contact_approximation: tamsi}", "robot.discrete_contact_approximation"),
    ("controller: !Impedance {rate_hz: 0}", "controller.rate_hz"),
    ("outputs: {recording: maybe}", "outputs.recording"),
    ("outputs: {log_period: 0}", "outputs.log_period"),
    ("controller: !Damping {kd: -1}", "controller.kd"),
    ("controller_model: {body_mass_scale: 0}", "controller_model.body_mass_scale"),
    ("initial_state: {base_offset: [0, 0]}", "initial_state.base_offset"),
    ("pushes: [{time: -1, force: [1, 0, 0]}]", "pushes[0].time"),
    ("robot: !Sim {encoder: {resolution_rad: -0.1}}", "robot.encoder.resolution_rad"),
    ("robot: !Sim {motor_torque_limit: 5.0}", "robot.motor_torque_limit: unknown key"),
    ("robot: !Hardware {motor_torque_limit: 0}", "robot.motor_torque_limit"),
    ("robot: !Hardware {emulator: {sim: {friction: 0}}}", "robot.emulator.sim.friction"),
    ("robot: !Hardware {buses: [{bitrate: 0}]}", "robot.buses[0].bitrate"),
])
def test_bad_values_name_the_key(text, key):
    with pytest.raises(ConfigError) as err:
        loads_scenario(text)
    assert key in str(err.value)


def test_overrides(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("robot: !Sim {}\npushes: [{time: 1.0, impulse: [0.3, 0, 0]}]\n")
    s = load_scenario(path, ["robot.friction=0.5", "duration=3", "pushes.0.time=2.5", "outputs.plots=false"])
    assert s.robot.friction == 0.5 and s.duration == 3.0 and s.pushes[0].time == 2.5 and not s.outputs.plots
    for bad, key in (("robot.frction=1", "frction"), ("duration=abc", "duration"), ("pushes.3.time=1", "3"),
                     ("robot=1", "robot"), ("nonsense", "key.path=value")):
        with pytest.raises(ConfigError, match=key):
            apply_override(load_scenario(path), bad)
    with pytest.raises(ConfigError, match="duration"):
        load_scenario(path, ["duration=-2"])  # validated after overrides


def test_every_section_class_is_importable_from_config():
    from bruce_drake import config
    from bruce_drake.hardware.config import CanBus, Hardware, HardwareEmulator
    from bruce_drake.models.config import ModelConfig
    from bruce_drake.systems.baseline import Damping, Impedance
    from bruce_drake.systems.sim_config import Sim

    for cls in (CanBus, Hardware, HardwareEmulator, ModelConfig, Damping, Impedance, Sim):
        assert getattr(config, cls.__name__) is cls


def test_missing_file_is_named(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml"):
        load_scenario(tmp_path / "nope.yaml")


def test_controller_model_defaults_to_the_robot_model(tmp_path):
    from bruce_drake.config import controller_model_config

    path = tmp_path / "s.yaml"
    path.write_text("robot: !Sim {model: {params: bruce_op}}\n")
    s = load_scenario(path)
    assert s.controller_model is None and controller_model_config(s).params == "bruce_op"
    s = load_scenario(path, ["controller_model.params=paper", "robot.model.body_mass_scale=1.2"])
    assert controller_model_config(s).params == "paper" and s.robot.model.body_mass_scale == 1.2
