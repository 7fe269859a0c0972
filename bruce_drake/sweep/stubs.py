"""Sample functions that simulate nothing, for testing the sweep engine:
each takes (scenario_yaml, seed) as :func:`bruce_drake.sweep.sample.run_sample`
does and reads the scenario with PyYAML alone (no Drake), so it is quick."""

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import yaml

from bruce_drake.config_schema import TaggedLoader


def _scenario(scenario_yaml: str) -> dict:
    return yaml.load(scenario_yaml, Loader=TaggedLoader) or {}


def threshold_of(angle_rad: float) -> float:
    """The stub robot's recoverable impulse [N s] per push direction: 1 + 0.5 cos(angle)."""
    return 1.0 + 0.5 * math.cos(angle_rad)


def threshold(scenario_yaml: str, seed: int) -> dict:
    """Recovers every push below :func:`threshold_of` its direction, and
    scales it by ``robot.friction`` (when set) so a grid changes it."""
    s = _scenario(scenario_yaml)
    friction = float((s.get("robot") or {}).get("friction", 0.8))
    recovered = True
    for push in s.get("pushes") or []:
        jx, jy = (push.get("impulse") or [0, 0, 0])[:2]
        limit = threshold_of(math.atan2(jy, jx)) * friction / 0.8
        recovered = recovered and math.hypot(jx, jy) < limit
    return {"fell": not recovered, "all_pushes_recovered": recovered, "seed_seen": seed,
            "friction": friction}


def failing(scenario_yaml: str, seed: int) -> dict:
    """Raises when ``robot.friction`` is below 0.5; else as :func:`threshold`."""
    s = _scenario(scenario_yaml)
    if float((s.get("robot") or {}).get("friction", 0.8)) < 0.5:
        raise RuntimeError("the stub refuses friction below 0.5")
    return threshold(scenario_yaml, seed)


def slow(scenario_yaml: str, seed: int) -> dict:
    """Sleeps for ``duration`` seconds of the scenario (a stand-in for a long sample)."""
    time.sleep(float(_scenario(scenario_yaml).get("duration", 2.0)))
    return threshold(scenario_yaml, seed)


def spawning(scenario_yaml: str, seed: int) -> dict:
    """Starts a child process of its own (as an MHPC worker is), writes its
    pid and its own to the file the scenario's ``name`` names, then sleeps
    as :func:`slow`."""
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    Path(_scenario(scenario_yaml)["name"]).write_text(f"{child.pid} {os.getpid()}")
    return slow(scenario_yaml, seed)
