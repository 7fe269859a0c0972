"""examples/hil_stand.yaml: the stand scenario through the whole CAN path
(controller -> BruceHardware -> driver -> virtual buses -> emulator -> plant)
builds the same controller side as examples/stand.yaml and ends where the pure
simulation ends."""

from pathlib import Path

import numpy as np
import pytest

from bruce_drake import ports
from bruce_drake.config import Hardware, Sim, load_scenario
from bruce_drake.run import run_scenario
from bruce_drake.station import build_station

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
OVERRIDES = ["duration=1.0", "outputs.recording=false", "outputs.plots=false"]


def _ports(system):
    return ([system.get_input_port(i).get_name() for i in range(system.num_input_ports())],
            [system.get_output_port(i).get_name() for i in range(system.num_output_ports())])


def test_hil_scenario_loads_as_hardware_with_the_emulator():
    scenario = load_scenario(EXAMPLES / "hil_stand.yaml")
    assert isinstance(scenario.robot, Hardware)
    assert scenario.robot.emulator.enabled and len(scenario.robot.buses) == 2


@pytest.mark.slow
def test_hil_stand_matches_the_simulated_stand(tmp_path):
    sim = load_scenario(EXAMPLES / "stand.yaml", OVERRIDES)
    hil = load_scenario(EXAMPLES / "hil_stand.yaml", OVERRIDES)
    assert isinstance(sim.robot, Sim) and isinstance(hil.robot, Hardware)
    # The controller side is the same: same controller, same ports, same connections.
    s_sim, s_hil = build_station(sim, log=False), build_station(hil, log=False)
    c_sim, c_hil = (s.diagram.GetSubsystemByName("controller") for s in (s_sim, s_hil))
    assert _ports(c_sim) == _ports(c_hil)
    assert type(c_sim) is type(c_hil)
    assert s_sim.side.name == s_hil.side.name
    s_hil.robot.close()
    result_sim = run_scenario(sim, tmp_path / "sim", progress=False)
    result_hil = run_scenario(hil, tmp_path / "hil", progress=False)
    assert not result_sim["fell"] and not result_hil["fell"]
    assert result_hil["driver_state"] == "ENABLED"
    c = result_hil["driver_counters"]
    assert c["missing"] == c["stale"] == c["rejected"] == c["bus_errors"] == 0
    np.testing.assert_allclose(result_hil["com_final_m"], result_sim["com_final_m"], atol=1e-3)
    log = np.load(tmp_path / "hil" / "log.npz")
    assert set(ports.ROBOT_OUTPUTS) <= set(log.files)


@pytest.mark.slow
def test_hil_on_the_monotonic_clock_reports_rate_and_skipped_ticks(tmp_path):
    hil = load_scenario(EXAMPLES / "hil_stand.yaml",
                        ["duration=0.2", "outputs.recording=false", "outputs.plots=false", "robot.clock=monotonic"])
    summary = run_scenario(hil, tmp_path, progress=False)
    assert summary["ticks"] + summary["ticks_skipped"] == 100
    assert summary["achieved_hz"] > 0 and "driver_counters" in summary


@pytest.mark.slow
def test_pushes_of_a_hardware_scenario_act_on_the_emulated_robot(tmp_path):
    overrides = ["duration=0.4", "outputs.recording=false", "outputs.plots=false"]
    calm = run_scenario(load_scenario(EXAMPLES / "hil_stand.yaml", overrides), None, progress=False)
    pushed = load_scenario(EXAMPLES / "hil_stand.yaml", overrides)
    from bruce_drake.systems.pushes import Push

    pushed.pushes = [Push(time=0.1, duration=0.05, force=[15.0, 0.0, 0.0])]
    result = run_scenario(pushed, None, progress=False)
    assert result["com_final_m"][0] > calm["com_final_m"][0] + 1e-3
