"""The sweep file: a base scenario, the axes over it and the studies, as dataclasses.

Read like a scenario (Drake's ``yaml_load_typed`` after
:func:`~bruce_drake.config_schema.check_schema`, so an unknown key or a
value of the wrong type names its path) and validated by
:class:`~bruce_drake.config_schema.Rules`. A key of the scenario is named
by the path ``--set`` takes (``robot.friction``, ``pushes.0.time``), and a
value is written as a scenario's YAML value; both are checked against the
base scenario when the samples are resolved (:mod:`bruce_drake.sweep.points`).

::

    name: push_map
    scenario: scenarios/stand_mhpc.yaml   # relative to the sweep file
    set: [duration=2.6]                   # overrides of every sample (as --set)
    grid:                                 # the cartesian product of these
      - {key: robot.friction, values: [0.4, 0.8]}
    monte_carlo:                          # random samples, each with its own seed
      samples: 200
      seed: 1
      random:
        - {keys: [robot.model.body_mass_scale], distribution: uniform, low: 0.8, high: 1.2}
    max_push:                             # the largest impulse recovered, per direction
      directions: 16
      times: [0.5]
      resolution: 0.05
    time_limit: 300                       # s per sample
    pass_figures: [not fell]              # empty (the default): the run's own
"""

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

from pydrake.common.yaml import yaml_load_typed

from bruce_drake.config_schema import (
    ConfigError,
    Rules,
    read_checked,
    read_config_file,
    read_private_stripped,
    read_yaml,
)

DISTRIBUTIONS = ("uniform", "normal", "choice")
# A sample is one simulation: a day is far beyond any of ours.
MAX_TIME_LIMIT = 86400.0  # s
MAX_SAMPLES = 1_000_000
MAX_DIRECTIONS = 360
# The pass figures: a summary figure's name, or 'not ' and one.
_FIGURE = re.compile(r"^(not )?[A-Za-z_][A-Za-z0-9_.]*$")


@dataclass
class GridAxis:
    """One axis of the grid: the scenario key ``key`` takes each of ``values``
    (YAML values, as the scenario file would give them)."""

    key: str = ""
    values: list[str] = field(default_factory=list)

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.require(bool(self.key.strip()), "key", "a scenario key path (as --set takes it), got nothing")
        r.require(len(self.values) > 0, "values", "at least one value")
        r.done()


@dataclass
class RandomAxis:
    """A random input of the Monte Carlo: each sample draws one value and
    sets every key of ``keys`` to it (times that key's ``scale``, when
    given: one draw of a factor can scale several keys, e.g. both noise
    levels of the IMU). ``uniform`` draws in [low, high], ``normal`` from
    N(mean, std), ``choice`` one of ``choices`` (YAML values, unscaled)."""

    keys: list[str] = field(default_factory=list)
    name: str = ""  # the table's column; empty: the first key
    scale: list[float] = field(default_factory=list)
    distribution: str = "uniform"
    low: float = 0.0
    high: float = 1.0
    mean: float = 0.0
    std: float = 1.0
    choices: list[str] = field(default_factory=list)

    @property
    def column(self) -> str:
        return self.name or (self.keys[0] if self.keys else "")

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.require(len(self.keys) > 0 and all(k.strip() for k in self.keys), "keys",
                  f"one or more scenario key paths (as --set takes them), got {self.keys}")
        r.require(not self.scale or len(self.scale) == len(self.keys), "scale",
                  f"one factor per key ({len(self.keys)}) or none, got {self.scale}")
        r.one_of("distribution", DISTRIBUTIONS)
        r.require(self.low <= self.high, "high", f"must be >= low ({self.low}), got {self.high}")
        r.require(self.distribution == "uniform" or (self.low, self.high) == (0.0, 1.0), "low",
                  f"low and high are for distribution 'uniform', got {self.low}, {self.high}")
        r.require(self.distribution == "normal" or (self.mean, self.std) == (0.0, 1.0), "mean",
                  f"mean and std are for distribution 'normal', got {self.mean}, {self.std}")
        r.positive("std")
        r.require(self.distribution != "choice" or len(self.choices) > 0, "choices",
                  "at least one value for distribution 'choice'")
        r.require(self.distribution != "choice" or not self.scale, "scale",
                  "a choice is set as written: no scale")
        r.require(self.distribution == "choice" or not self.choices, "choices",
                  f"only for distribution 'choice', got {self.choices}")
        r.require(bool(re.fullmatch(r"[A-Za-z0-9_.\[\]-]*", self.name)), "name",
                  f"letters, digits, '_', '.' and '-' (a column name), got {self.name!r}")
        r.done()


@dataclass
class MonteCarlo:
    """``samples`` random samples; sample i draws from a generator seeded
    with (seed, i), so a sweep extended to more samples keeps the first
    ones (and their cached results). With ``noise_seeds`` each sample's
    own seed is written into the scenario's sensor-noise seeds
    (``robot.imu.seed``, ``robot.encoder.seed``)."""

    samples: int = 10
    seed: int = 0
    noise_seeds: bool = True
    random: list[RandomAxis] = field(default_factory=list)

    def validate(self, prefix: str) -> None:
        r = Rules(self, prefix)
        r.range("samples", 1, MAX_SAMPLES)
        r.nonnegative("seed", what="numpy's seeds")
        r.each("random")
        columns = [a.column for a in self.random]
        r.require(len(set(columns)) == len(columns), "random",
                  f"each axis its own column name, got {columns}")
        r.done()


@dataclass
class MaxPush:
    """Per horizontal direction (``directions`` of them, evenly spaced
    counter-clockwise from +x) and per push start time of ``times``, the
    largest impulse [N s] the robot recovers from, found by bisection in
    [0, max_impulse] to ``resolution``: a push of ``duration`` on ``body``
    at ``point`` (its frame) is added to the scenario's pushes. The base
    scenario's duration must cover each push's recovery window."""

    directions: int = 16
    times: list[float] = field(default_factory=lambda: [0.5])
    duration: float = 0.02
    body: str = "base"
    point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    max_impulse: float = 3.0
    resolution: float = 0.05

    def validate(self, prefix: str) -> None:
        from bruce_drake.systems.pushes import MAX_IMPULSE

        r = Rules(self, prefix)
        r.range("directions", 1, MAX_DIRECTIONS)
        r.require(len(self.times) > 0, "times", "at least one push time [s]")
        r.nonnegative("times", unit="s")
        r.range("duration", 0, 10, lo_open=True, unit="s")
        r.require(bool(self.body.strip()), "body", "a body's name")
        r.length("point", 3, "body frame")
        r.range("point", -1, 1, unit="m", what="on the robot")
        r.range("max_impulse", 0, MAX_IMPULSE, lo_open=True, unit="N s")
        r.range("resolution", 0, self.max_impulse if r.ok("max_impulse") else None, lo_open=True, unit="N s",
                what="up to max_impulse")
        r.done()

    def bisection_steps(self) -> int:
        """Samples per search: the upper end, then halvings down to the resolution."""
        steps, width = 1, self.max_impulse
        while width > self.resolution:
            width /= 2
            steps += 1
        return steps


@dataclass
class Sweep:
    """A sweep file (see the module's docstring). ``pass_figures``: the
    summary figures that make a sample pass, all of them true ('not fell':
    false); a missing one fails it. Empty: the run's own, no fall and,
    where the sample was pushed, every push recovered."""

    name: str = "sweep"
    scenario: str = ""
    set: list[str] = field(default_factory=list)
    grid: list[GridAxis] = field(default_factory=list)
    monte_carlo: Optional[MonteCarlo] = None
    max_push: Optional[MaxPush] = None
    time_limit: float = 600.0  # s per sample: beyond it the sample is stopped and recorded as a timeout
    pass_figures: list[str] = field(default_factory=list)
    histograms: list[str] = field(default_factory=lambda: [
        "com_max_horizontal_deviation_m", "max_tilt_deg", "estimator_orientation_error_max_deg"])

    def validate(self, prefix: str = "") -> None:
        r = Rules(self, prefix)
        r.require(bool(re.fullmatch(r"[A-Za-z0-9_.-]+", self.name)), "name",
                  f"letters, digits, '_', '.' and '-', got {self.name!r}")
        r.require(bool(self.scenario.strip()), "scenario", "the base scenario's file, got nothing")
        bad = [s for s in self.set if "=" not in s]
        r.require(not bad, "set", f"each item key.path=value, got {bad}")
        r.each("grid")
        r.section("monte_carlo")
        r.section("max_push")
        r.range("time_limit", 0, MAX_TIME_LIMIT, lo_open=True, unit="s")
        bad = [f for f in self.pass_figures if not _FIGURE.match(f)]
        r.require(not bad, "pass_figures", f"each a figure's name or 'not <name>', got {bad}")
        bad = [f for f in self.histograms if not _FIGURE.match(f) or f.startswith("not ")]
        r.require(not bad, "histograms", f"each a figure's name, got {bad}")
        r.done()


def _value_text(value) -> str:
    """A raw YAML value as the text a --set override takes."""
    if isinstance(value, str):
        return value
    return json.dumps(value)


def _texts_of(raw: dict, path: tuple) -> None:
    """Turns the YAML values under ``path`` of ``raw`` (lists of any YAML) into their text."""
    node = raw
    for part in path[:-1]:
        node = node.get(part) if isinstance(node, dict) else None
    items = node if isinstance(node, list) else []
    for item in items:
        if isinstance(item, dict) and isinstance(item.get(path[-1]), list):
            item[path[-1]] = [_value_text(v) for v in item[path[-1]]]


@dataclass
class LoadedSweep:
    sweep: Sweep
    path: Path  # the sweep file
    scenario_path: Path  # the base scenario, resolved
    text: str  # the sweep file as written


def load_sweep(path: str | Path) -> LoadedSweep:
    """Loads and validates a sweep file; raises one ConfigError naming the
    file and the key of every problem."""
    import yaml

    path = Path(path)
    text = read_config_file(path, "sweep")
    raw = read_private_stripped(read_yaml(text, str(path)))
    if isinstance(raw, dict):
        _texts_of(raw, ("grid", "values"))
        _texts_of(raw, ("monte_carlo", "random", "choices"))
    document = yaml.safe_dump(raw, sort_keys=False)
    read_checked(document, str(path), Sweep)
    try:
        sweep = yaml_load_typed(schema=Sweep, data=document, defaults=Sweep())
    except Exception as e:  # what the pre-check let through is still the user's input: no traceback
        raise ConfigError(f"{path}: {str(e).strip().splitlines()[0]}") from None
    try:
        sweep.validate()
    except ConfigError as e:
        raise ConfigError(*(f"{path}: {p}" for p in e.problems)) from None
    scenario_path = (path.parent / sweep.scenario).resolve()
    if not scenario_path.is_file():
        raise ConfigError(f"{path}: scenario: no scenario file {scenario_path}")
    return LoadedSweep(sweep, path, scenario_path, text)
