"""The estimator in the station: scenario keys, wiring, the run directory."""

import json

import pytest

from bruce_drake import ports
from bruce_drake.config import ConfigError, loads_scenario
from bruce_drake.run import run_scenario
from bruce_drake.station import build_station


def test_scenario_estimator_section_and_state_source():
    s = loads_scenario("estimator: {rate_hz: 250.0, debounce_ticks: 3}\nstate_source: ground_truth\n")
    assert s.estimator.rate_hz == 250.0 and s.estimator.debounce_ticks == 3
    assert s.state_source == "ground_truth"
    assert loads_scenario("name: x\n").state_source == "estimator"  # the default, as on hardware
    with pytest.raises(ConfigError, match="state_source"):
        loads_scenario("state_source: oracle\n")
    with pytest.raises(ConfigError, match="estimator.rate_hz"):
        loads_scenario("estimator: {rate_hz: 0.0}\n")
    with pytest.raises(ConfigError, match="estimator.nonsense"):
        loads_scenario("estimator: {nonsense: 1.0}\n")


@pytest.mark.parametrize("source, port", [("estimator", "estimated_state"), ("ground_truth", ports.TRUE_STATE)])
def test_station_wires_the_estimator_and_the_state_source(source, port):
    station = build_station(loads_scenario(f"state_source: {source}\noutputs: {{recording: false}}\n"))
    assert station.estimator is not None
    assert station.state_port.get_name() == port
    for name in ("estimated_state", "contact_state", "health"):
        assert name in station.loggers


def test_run_directory_has_the_estimator_figures_and_plot(tmp_path):
    scenario = loads_scenario("name: est\nduration: 1.0\noutputs: {recording: false}\n"
                              "robot: !Sim {imu: {accel_noise_std: 0.1, gyro_noise_std: 0.01}}\n")
    summary = run_scenario(scenario, tmp_path, progress=False)
    written = json.loads((tmp_path / "summary.json").read_text())
    for key in ("estimator_orientation_error_max_deg", "estimator_velocity_rmse_m_s",
                "estimator_position_drift_max_m"):
        assert key in written and written[key] == summary[key]
    assert written["estimator_orientation_error_max_deg"] < 0.5
    assert (tmp_path / "estimator.png").stat().st_size > 10_000
