"""The real-time loop skips (and counts) overrun ticks, never replays a backlog."""

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import EventStatus, LeafSystem

from bruce_drake.hardware.clock import ManualClock, Ticker
from bruce_drake.hardware.realtime import run_realtime


class TickRecorder(LeafSystem):
    def __init__(self, period):
        super().__init__()
        self.times = []
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state):
        self.times.append(round(context.get_time(), 9))
        return EventStatus.Succeeded()


def stalling_sleep(clock, stalls):
    """A sleep on the manual clock; call number k additionally stalls stalls[k] seconds."""
    calls = [0]

    def sleep(dt):
        clock.advance(dt)
        calls[0] += 1
        clock.advance(stalls.get(calls[0], 0.0))
    return sleep


def test_ticker_sleeps_to_the_tick_and_skips_after_an_overrun():
    clock = ManualClock(5.0)
    ticker = Ticker(0.002, clock, clock.advance)
    assert ticker.wait() == 0 and clock() == pytest.approx(5.002)
    clock.advance(0.0101)  # a 10 ms stall: ticks 2..6 are due; 6 runs, 2..5 are skipped
    assert ticker.wait() == 4
    assert ticker.tick == 6 and ticker.skipped == 4
    assert ticker.wait() == 0 and clock() == pytest.approx(5.0 + 7 * 0.002)


def test_ticker_counts_a_tick_begun_more_than_half_a_period_late():
    clock = ManualClock(0.0)
    ticker = Ticker(0.002, clock, stalling_sleep(clock, {2: 0.0011, 3: 0.0009}))
    ticker.wait()  # tick 1 at 0.002, on time
    ticker.wait()  # tick 2 overslept by 1.1 ms: late
    ticker.wait()  # tick 3 overslept by 0.9 ms: within half a period
    assert (ticker.late, ticker.skipped) == (1, 0)
    clock.advance(0.0022)  # an overrun: tick 4 (due at 0.008) begins at 0.0091, 1.1 ms late
    assert ticker.wait() == 0 and (ticker.late, ticker.skipped) == (2, 0)
    clock.advance(0.0030)  # a longer one: tick 5 is skipped, tick 6 (0.012) begins 0.1 ms late
    assert ticker.wait() == 1 and ticker.tick == 6
    assert (ticker.late, ticker.skipped) == (2, 1)


def test_run_realtime_runs_each_tick_once_and_jumps_over_missed_ones():
    period = 0.002
    recorder = TickRecorder(period)
    simulator = Simulator(recorder)
    clock = ManualClock(0.0)
    stats = run_realtime(simulator, 1.0 / period, 0.1, clock, stalling_sleep(clock, {10: 0.05}))
    times = recorder.times
    assert stats.skipped == 24
    assert stats.ticks + stats.skipped == 50
    assert len(times) == len(set(times)) == stats.ticks  # no tick twice, no backlog burst
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert max(gaps) == pytest.approx(0.05, abs=period)  # one jump, over the stall
    assert sum(g > 1.5 * period for g in gaps) == 1
    assert stats.max_gap_s == pytest.approx(0.05 + period, abs=period)
