"""Every behaviour keeps its run state in the Context: one diagram, run from
two fresh contexts and once more after re-initializing, logs the same."""

import pytest
from fresh_context import assert_same_runs, runs_from_fresh_contexts

from bruce_drake.config import load_scenario, loads_scenario
from bruce_drake.station import build_station

CASES = {
    "impedance": lambda: load_scenario("examples/stand.yaml"),
    "damping": lambda: loads_scenario("controller: !Damping {}\nduration: 0.4\n"),
    # noisy sensors, the estimator, pushes: the MHPC in-process and in its worker process
    "mhpc": lambda: load_scenario("examples/push_recovery.yaml", ["controller.compute_delay=0.0",
                                                                   "controller.worker_process=false"]),
    "mhpc_worker": lambda: load_scenario("examples/push_recovery.yaml"),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_fresh_contexts_log_the_same(case):
    scenario = CASES[case]()
    scenario.outputs.recording = False
    station = build_station(scenario)
    try:
        runs = runs_from_fresh_contexts(station, 0.4)
    finally:
        station.close()
    assert_same_runs(runs)
