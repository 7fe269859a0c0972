"""One sample of a sweep: a pure function of its resolved scenario and seed.

:func:`run_sample` simulates the scenario (no recording, no plots unless a
run directory is asked for) and returns its summary's figures flattened to
one level (``pushes.0.recovered``, ``com_final_m.2``). :func:`evaluate`
runs any such function in a child process of its own session, with a time
limit, and returns the record the sweep's table holds: status (``ok``,
``failed``, ``timeout``), error text, times and figures. The child's whole
process group is ended afterwards, whatever happened, so that no worker
process a scenario starts (the MHPC's) outlives its sample.
"""

import importlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_FUNCTION = "bruce_drake.sweep.sample:run_sample"
STATUSES = ("ok", "failed", "timeout")
# The tail of a child's stderr kept as the error of a sample that died without a word.
ERROR_TAIL_CHARS = 2000


def flatten(value, prefix: str = "") -> dict:
    """A summary as one level of ``a.b.0``-named scalars (numbers, bools, strings, None)."""
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(value, (list, tuple)):
        out = {}
        for i, v in enumerate(value):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
        return out
    return {prefix: value}


def run_sample(scenario_yaml: str, seed: int, out_dir: str | None = None) -> dict:
    """The flattened summary figures of the scenario's run. ``seed`` is the
    sample's seed as the sweep wrote it into the scenario (its noise
    seeds): part of the input, not used again here. With ``out_dir`` the
    run directory (recording, plots) is written there."""
    from bruce_drake.config import loads_scenario
    from bruce_drake.run import run_scenario

    scenario = loads_scenario(scenario_yaml, "<sample>")
    if out_dir is None:
        scenario.outputs.recording = False
        scenario.outputs.plots = False
    summary = run_scenario(scenario, out_dir, progress=False)
    summary.pop("plots", None)
    return flatten(summary)


def load_function(name: str):
    """``module:function`` imported."""
    module, _, attr = name.partition(":")
    return getattr(importlib.import_module(module), attr)


def passed(figures: dict, pass_figures: list[str]) -> bool:
    """Whether every pass figure holds ('not x': x is false); a missing one does not."""
    for item in pass_figures:
        negate = item.startswith("not ")
        key = item[4:] if negate else item
        value = figures.get(key)
        if not isinstance(value, bool) or value == negate:
            return False
    return True


def _end_group(pgid: int) -> None:
    try:
        os.killpg(pgid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass


def evaluate(function: str, scenario_yaml: str, seed: int, time_limit: float, out_dir: str | None = None) -> dict:
    """The record of one sample: ``function`` (``module:function``) run on
    (scenario_yaml, seed) in a child process (its own session), stopped
    after ``time_limit`` seconds. Never raises for the sample's sake."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bruce-sweep-") as tmp:
        result_path, err_path = Path(tmp) / "result.json", Path(tmp) / "stderr.txt"
        request = json.dumps({"function": function, "scenario_yaml": scenario_yaml, "seed": seed,
                              "out_dir": out_dir, "result": str(result_path)})
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        with open(err_path, "w") as err:
            child = subprocess.Popen([sys.executable, "-m", "bruce_drake.sweep.child"], stdin=subprocess.PIPE,
                                     stdout=err, stderr=err, env=env, start_new_session=True)
            status, error = "ok", ""
            try:
                child.communicate(request.encode(), timeout=time_limit)
            except subprocess.TimeoutExpired:
                status, error = "timeout", f"stopped after the time limit of {time_limit:g} s"
            finally:
                _end_group(child.pid)  # the sample's own children too (an MHPC worker)
                child.wait()
        record = {"status": status, "error": error, "sample_time_s": None, "figures": {}}
        if status == "ok":
            if result_path.is_file():
                record.update(json.loads(result_path.read_text()))
            else:
                tail = err_path.read_text(errors="replace")[-ERROR_TAIL_CHARS:].strip()
                record.update(status="failed", error=f"the sample's process ended with code {child.returncode} "
                                                     f"and no result: {tail}")
    record["process_time_s"] = time.perf_counter() - t0
    return record
