"""Runs one built station from fresh contexts and compares what it logged.

All run state of a diagram must live in its Context: two simulations of the
same diagram from two new contexts, and a third after re-initializing the
first, must log the same (wall-clock timing fields excepted).
"""

import numpy as np
from pydrake.systems.analysis import Simulator

from bruce_drake.station import set_initial_state
from bruce_drake.systems.mhpc import DIAG

# Log columns that hold wall-clock times, not behaviour.
TIMING_COLUMNS = {
    "diagnostics": [DIAG[k] for k in ("tick_time", "solve_time", "time_dynamics", "time_assembly", "time_update")],
    "mhpc_diagnostics": [DIAG[k] for k in ("tick_time", "solve_time", "time_dynamics", "time_assembly",
                                           "time_update")],
}


def simulate(station, context, duration: float) -> dict:
    """Simulates ``station`` in ``context`` from the scenario's initial state
    for ``duration`` s; returns {log name: (times, data)}."""
    set_initial_state(station.scenario, station.robot, context)
    simulator = Simulator(station.diagram, context)
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    return {name: (logger.FindLog(context).sample_times().copy(), logger.FindLog(context).data().copy())
            for name, logger in station.loggers.items()}


def reinitialize(station, context) -> None:
    """Puts a used ``context`` back as a new one is (time, state and
    parameters of a new default context), logs cleared."""
    context.SetTimeStateAndParametersFrom(station.diagram.CreateDefaultContext())
    for logger in station.loggers.values():
        logger.FindMutableLog(context).Clear()


def runs_from_fresh_contexts(station, duration: float, timing_columns=None) -> list[dict]:
    """Three runs: two fresh contexts, then the first re-initialized."""
    first = station.diagram.CreateDefaultContext()
    runs = [simulate(station, first, duration), simulate(station, station.diagram.CreateDefaultContext(), duration)]
    reinitialize(station, first)
    runs.append(simulate(station, first, duration))
    return runs


def assert_same_runs(runs: list[dict], timing_columns: dict | None = None) -> None:
    """Every log of every run equals the first run's, timing columns aside."""
    timing = TIMING_COLUMNS if timing_columns is None else timing_columns
    reference = runs[0]
    for k, run in enumerate(runs[1:], start=1):
        assert run.keys() == reference.keys()
        for name, (t, data) in run.items():
            t0, data0 = reference[name]
            np.testing.assert_array_equal(t, t0, err_msg=f"run {k}: log '{name}' sample times differ")
            keep = np.setdiff1d(np.arange(data.shape[0]), timing.get(name, []))
            np.testing.assert_array_equal(data[keep], data0[keep], err_msg=f"run {k}: log '{name}' differs")
