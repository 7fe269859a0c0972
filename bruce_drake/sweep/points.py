"""A sweep's samples: each a resolved scenario (YAML) and a seed.

The grid's cartesian product times the Monte Carlo's draws gives the
sweep's *points* (each a set of overrides of the base scenario); without
``max_push`` every point is one sample, with it every point, direction and
push time is one bisection (:class:`PushSearch`), each step a sample.
Every override is checked against the base scenario here, before anything
runs: a key the scenario does not have, or a value out of its range, is a
ConfigError naming the sweep file's key that gave it.
"""

import copy
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from bruce_drake.config import ConfigError, Push, Scenario, Sim, apply_override, dump_scenario, load_scenario
from bruce_drake.sweep.spec import LoadedSweep, MaxPush, RandomAxis

# The scenario's own sensor-noise seeds, each a stream of its own.
NOISE_SEED_KEYS = ("robot.imu.seed", "robot.encoder.seed")


@dataclass(frozen=True)
class Point:
    """One combination of the sweep's inputs: ``inputs`` (column -> value,
    for the table), ``overrides`` (origin in the sweep file, key=value)."""

    index: int
    inputs: tuple
    overrides: tuple
    seed: int = 0


@dataclass
class Sample:
    """One simulation: the resolved scenario and the seed (with the table's inputs)."""

    scenario_yaml: str
    seed: int
    inputs: dict = field(default_factory=dict)


def _draw(axis: RandomAxis, rng: np.random.Generator):
    if axis.distribution == "uniform":
        return float(rng.uniform(axis.low, axis.high))
    if axis.distribution == "normal":
        return float(rng.normal(axis.mean, axis.std))
    return axis.choices[int(rng.integers(len(axis.choices)))]


def _number_or_text(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def points(loaded: LoadedSweep) -> list[Point]:
    sweep = loaded.sweep
    grid_values = [[(i, j, v) for j, v in enumerate(axis.values)] for i, axis in enumerate(sweep.grid)]
    draws = [None]
    mc = sweep.monte_carlo
    if mc is not None:
        draws = []
        for k in range(mc.samples):
            rng = np.random.default_rng([mc.seed, k])
            values = [_draw(axis, rng) for axis in mc.random]
            draws.append((k, values, int(rng.integers(0, 2**31 - 1))))
    out = []
    for combo in itertools.product(*grid_values):
        for draw in draws:
            inputs, overrides = [], []
            for i, j, value in combo:
                key = sweep.grid[i].key
                inputs.append((key, _number_or_text(value)))
                overrides.append((f"grid[{i}].values[{j}]", f"{key}={value}"))
            seed = 0
            if draw is not None:
                k, values, seed = draw
                inputs.append(("mc_sample", k))
                for a, (axis, value) in enumerate(zip(mc.random, values)):
                    inputs.append((axis.column, _number_or_text(value) if isinstance(value, str) else value))
                    for b, key in enumerate(axis.keys):
                        if isinstance(value, str):  # a choice, as written
                            overrides.append((f"monte_carlo.random[{a}].choices", f"{key}={value}"))
                        else:
                            scaled = value * (axis.scale[b] if axis.scale else 1.0)
                            overrides.append((f"monte_carlo.random[{a}].keys[{b}]", f"{key}={scaled!r}"))
                if mc.noise_seeds:
                    for s, key in enumerate(NOISE_SEED_KEYS):
                        overrides.append(("monte_carlo.noise_seeds", f"{key}={2 * seed + s}"))
            out.append(Point(len(out), tuple(inputs), tuple(overrides), seed))
    return out


def base_scenario(loaded: LoadedSweep) -> Scenario:
    """The base scenario with the sweep's ``set``; a problem names the sweep file's key."""
    try:
        scenario = load_scenario(loaded.scenario_path, loaded.sweep.set)
    except ConfigError as e:
        raise ConfigError(*(f"{loaded.path}: scenario {loaded.scenario_path.name} (with set): {p}"
                            for p in e.problems)) from None
    if not isinstance(scenario.robot, Sim):
        raise ConfigError(f"{loaded.path}: scenario: a sweep simulates (robot: !Sim), "
                          f"{loaded.scenario_path.name} has robot: !{type(scenario.robot).__name__}")
    return scenario


def resolve(loaded: LoadedSweep, base: Scenario, point: Point, push: Push | None = None) -> Scenario:
    """The scenario of ``point`` (and an extra ``push``), validated."""
    scenario = copy.deepcopy(base)
    problems = []
    for origin, item in point.overrides:
        try:
            apply_override(scenario, item)
        except ConfigError as e:
            problems += [f"{loaded.path}: {origin}: {p}" for p in e.problems]
    if push is not None:
        scenario.pushes.append(push)
    if not problems:
        try:
            scenario.validate()
        except ConfigError as e:
            what = ", ".join(o for o, _ in point.overrides) or "the base scenario"
            problems += [f"{loaded.path}: the sample of {what}: {p}" for p in e.problems]
    if problems:
        raise ConfigError(*problems)
    return scenario


def direction_unit(k: int, n: int) -> tuple[float, np.ndarray]:
    """Direction k of n, counter-clockwise from +x: (degrees, horizontal unit vector)."""
    angle = 2 * math.pi * k / n
    return math.degrees(angle), np.array([math.cos(angle), math.sin(angle), 0.0])


def make_push(study: MaxPush, time: float, unit: np.ndarray, impulse: float) -> Push:
    return Push(time=time, duration=study.duration, impulse=[float(x) for x in impulse * unit],
                point=list(study.point), body=study.body)


class PushSearch:
    """The bisection of one (point, direction, push time): the largest
    impulse in [0, max_impulse] that passes, to ``resolution``.

    First the upper end is tried (passing there, the answer is 'at least
    max_impulse'); then the bracket [passed, failed] is halved until it is
    no wider than the resolution. An impulse of 0 is taken as passing (the
    unpushed scenario): a robot that falls unpushed gives 0 with a
    bracket [0, the smallest impulse tried].
    """

    def __init__(self, study: MaxPush, point: Point, direction: int, time: float):
        self.study, self.point, self.direction, self.time = study, point, direction, time
        self.angle_deg, self.unit = direction_unit(direction, study.directions)
        self.passed, self.failed = 0.0, None  # the bracket; failed None: the upper end not tried yet
        self.steps = 0
        self.done = False
        self._max_steps = study.bisection_steps()

    def expected_steps(self) -> int:
        """Its samples: those fed, and at most those still to come."""
        return self.steps if self.done else max(self._max_steps, self.steps + 1)

    def next_impulse(self) -> float | None:
        if self.done:
            return None
        if self.failed is None:
            return self.study.max_impulse
        return 0.5 * (self.passed + self.failed)

    def feed(self, impulse: float, passed: bool) -> None:
        self.steps += 1
        if passed:
            self.passed = max(self.passed, impulse)
        else:
            self.failed = impulse if self.failed is None else min(self.failed, impulse)
        if self.failed is None:  # the upper end passed
            self.done = True
        elif self.failed - self.passed <= self.study.resolution:
            self.done = True

    def result(self) -> dict:
        return {
            "point": self.point.index, "direction_deg": self.angle_deg, "push_time_s": self.time,
            "max_recovered_impulse_ns": self.passed,
            # None: even max_impulse was recovered
            "first_failed_impulse_ns": self.failed,
            "searches_samples": self.steps,
        }


def push_searches(loaded: LoadedSweep, pts: list[Point]) -> list[PushSearch]:
    study = loaded.sweep.max_push
    return [PushSearch(study, p, k, t) for p in pts for k in range(study.directions) for t in study.times]


def check_push_window(loaded: LoadedSweep, scenario: Scenario) -> None:
    """A max_push study needs the recovery window of its latest push inside the run."""
    from bruce_drake.evaluation import PUSH_WINDOW_S

    study = loaded.sweep.max_push
    need = max(study.times) + study.duration + PUSH_WINDOW_S
    if scenario.duration < need:
        raise ConfigError(f"{loaded.path}: max_push.times: the scenario's duration ({scenario.duration} s) "
                          f"must cover the latest push's recovery window: >= {need:g} s (push at "
                          f"{max(study.times)} s + {study.duration} s + {PUSH_WINDOW_S} s)")


def scenario_text(scenario: Scenario) -> str:
    return dump_scenario(scenario)
