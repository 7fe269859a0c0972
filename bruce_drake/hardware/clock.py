"""Clocks for the hardware path: an injectable manual clock and a real-time ticker.

Every timing decision of the driver and the emulator (reply ages, watchdogs,
deadlines, the start guard) reads a clock passed in as a callable returning
seconds, ``time.monotonic`` on the robot. Tests pass a :class:`ManualClock`
and advance it by hand, so nothing depends on thread scheduling or on how
loaded the machine is.
"""

from __future__ import annotations

import math
import time
from typing import Callable


class ManualClock:
    """A clock that moves only when told: ``clock()`` reads it, ``advance(dt)`` moves it."""

    def __init__(self, t: float = 0.0):
        self.t = float(t)

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> float:
        if dt < 0:
            raise ValueError("a monotonic clock does not go back")
        self.t += dt
        return self.t

    def set(self, t: float) -> None:
        if t < self.t:
            raise ValueError(f"a monotonic clock does not go back ({t} < {self.t})")
        self.t = float(t)


class Ticker:
    """Fixed-rate ticks on a monotonic clock that skip, never replay, missed ticks.

    ``wait()`` sleeps until the next tick and returns how many ticks were
    skipped because the caller overran (counted in ``skipped``). After a 50 ms
    stall at 500 Hz the loop runs the tick that is due now, not 25 ticks back
    to back: on hardware a late command is worse than a missing one.

    ``late`` counts the ticks that ran but began more than half a period
    after their time (a sleep that overslept, an overrun shorter than a
    period): with ``skipped``, every tick that was not on time.
    """

    def __init__(self, period: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        if not period > 0:
            raise ValueError("period must be > 0")
        self.period = period
        self._clock, self._sleep = clock, sleep
        self.t0 = clock()
        self.tick = 0  # index of the tick last returned
        self.skipped = 0
        self.late = 0

    def wait(self) -> int:
        target = self.t0 + (self.tick + 1) * self.period
        now = self._clock()
        missed = 0
        if now < target:
            self._sleep(target - now)
            now = self._clock()
        else:
            missed = int(math.floor((now - target) / self.period))
            target += missed * self.period
        if now - target > 0.5 * self.period:
            self.late += 1
        self.tick += 1 + missed
        self.skipped += missed
        return missed

    @property
    def time(self) -> float:
        """Nominal time of the current tick since the start [s]."""
        return self.tick * self.period
