"""The hardware diagram's real-time loop: fixed rate, overrun ticks skipped and counted.

Drake's real-time Simulator catches up after a stall by running the missed
periodic events back to back; on hardware that would send a burst of stale
commands. :func:`run_realtime` instead waits for each tick of a
:class:`~bruce_drake.hardware.clock.Ticker`; after an overrun it moves the
diagram's time forward to the tick that is due (re-initializing the event
schedule without initialization events) so the missed ticks never run.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable

from pydrake.systems.analysis import InitializeParams

from bruce_drake.hardware.clock import Ticker


@dataclass
class RealtimeStats:
    ticks: int  # ticks that ran
    skipped: int  # ticks skipped after overruns
    wall_s: float
    achieved_hz: float  # ticks that ran per wall second
    max_gap_s: float = 0.0  # longest wall time between two ticks that ran

    def __str__(self) -> str:
        return (f"{self.ticks} ticks in {self.wall_s:.3f} s wall = {self.achieved_hz:.1f} Hz, "
                f"{self.skipped} skipped, longest gap {1e3 * self.max_gap_s:.1f} ms")


def set_realtime_priority(priority: int, key: str = "robot.realtime_priority") -> str:
    """Puts every thread of this process in SCHED_FIFO at ``priority`` (1..99);
    0 leaves the scheduling alone. Returns what happened, to print ('' for 0).

    On a machine shared with other work, a 500 Hz loop under the normal
    scheduler wakes more than a millisecond late in several percent of its
    cycles; SCHED_FIFO takes that to a fraction of a percent (see
    docs/bringup.md). Every thread: the LCM library receives in a thread of
    its own. Not permitted (no root, CAP_SYS_NICE or rtprio limit): the
    process runs normally and the returned line says so.
    """
    if priority == 0:
        return ""
    if not 1 <= priority <= 99:
        from bruce_drake.config_schema import ConfigError

        raise ConfigError(f"{key}: expected 0 (normal scheduling) or 1..99 (SCHED_FIFO), got {priority}")
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    try:
        for tid in threads:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as e:
        return (f"{key} {priority} not permitted here ({e}): normal scheduling "
                "(needs root, CAP_SYS_NICE or an rtprio limit)")
    return f"SCHED_FIFO priority {priority} ({len(threads)} thread(s))"


def run_realtime(simulator, rate_hz: float, duration: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep, initialize: bool = True,
                 realtime_priority: int = 0) -> RealtimeStats:
    """Advances ``simulator`` one period per wall tick until ``duration`` [s] of ticks.

    The diagram's periodic events at ``rate_hz`` (the CAN driver, the
    controller) run once per tick that is not skipped. Returns the counts.
    ``initialize=False`` when the caller has already initialized the simulator.
    ``realtime_priority``: see :func:`set_realtime_priority` (said on stderr).
    """
    said = set_realtime_priority(realtime_priority)
    if said:
        import sys

        sys.stderr.write(f"bruce-drake run: {said}\n")
    period = 1.0 / rate_hz
    context = simulator.get_mutable_context()
    start_time = context.get_time()
    if initialize:
        simulator.Initialize()
    ticker = Ticker(period, clock, sleep)
    ran = 0
    n_ticks = int(round(duration / period))
    t_wall0 = clock()
    t_prev, max_gap = t_wall0, 0.0
    while ticker.tick < n_ticks:
        missed = ticker.wait()
        if ticker.tick > n_ticks:
            break  # stalled past the end: the remaining ticks are skipped
        t_now = clock()
        max_gap, t_prev = max(max_gap, t_now - t_prev), t_now
        target = start_time + ticker.time
        if missed:
            # Jump over the missed ticks: their events are never run. Half a
            # period before the due tick's event, so rounding cannot lose it.
            context.SetTime(target - 1.5 * period)
            simulator.Initialize(InitializeParams(suppress_initialization_events=True))
        simulator.AdvanceTo(target)
        ran += 1
    wall = clock() - t_wall0
    # Every tick 1..n_ticks either ran or was skipped.
    return RealtimeStats(ran, n_ticks - ran, wall, ran / wall if wall > 0 else float("nan"), max_gap)
