"""``bruce-drake monitor --config hw.yaml``: the driver's live status line, from another terminal.

Subscribes to ``lcmt_bruce_status`` on the configuration's status channel and
LCM URL and shows :func:`~bruce_drake.hardware.live.status_line` (the text the
driver prints on its own terminal) a few times a second, so that the driver
can run detached, or on the robot's computer, and still be watched without
Java (``lcm-spy`` shows every field; this shows what matters at a glance).

Only the newest message of each interval is decoded: at 500 Hz decoding
every one would be most of the work and none of the display. The rate shown
is statuses received per second over the interval, i.e. what reaches this
machine, which is what a controller on it sees too.

No status at all, or none for a while, is said in place of the line (with
the channel and URL, the usual cause being a different configuration or no
multicast route). It ends on Ctrl-C, SIGTERM or after ``duration``; the exit
status is 1 when no status arrived at all, so a script can tell.
"""

from __future__ import annotations

import signal
import sys
import time
from typing import Callable

from bruce_drake.hardware.lcmtypes import lcmt_bruce_status
from bruce_drake.hardware.live import status_line

# A status older than this is "no status": the driver publishes every tick
# (2 ms at 500 Hz), so a second without one is no hiccup.
SILENT_S = 1.0


class Monitor:
    """The display logic, apart from LCM and the clock (tests drive it directly).

    ``on_message(data)`` is the LCM handler; ``line(now)`` is what to show
    at ``now`` for the interval since the previous call.
    """

    def __init__(self, status_channel: str, lcm_url: str, start: float, silent_s: float = SILENT_S):
        self.channel, self.url, self.silent_s = status_channel, lcm_url, silent_s
        self._start = self._since = start
        self._data = None  # the newest message's bytes, decoded when shown
        self._n = 0  # messages since the previous line
        self.received = 0
        self.rejected = 0
        self._last_rx = None  # when the newest message arrived
        self._last = None  # the newest decoded status

    def on_message(self, data: bytes, now: float) -> None:
        self._data, self._last_rx = data, now
        self._n += 1
        self.received += 1

    def line(self, now: float) -> str:
        dt, n = now - self._since, self._n
        self._since, self._n = now, 0
        if self._data is not None:
            try:
                self._last = lcmt_bruce_status.decode(self._data)
            except ValueError:  # another type on our channel: say so rather than show garbage
                self.rejected += 1
            self._data = None
        if self._last_rx is None:
            return (f"no status on {self.channel} ({self.url}) for {now - self._start:.1f} s: is the driver "
                    "running with this configuration, and is there a multicast route?")
        if self._last is None:
            return f"messages on {self.channel} do not decode as lcmt_bruce_status ({self.rejected} so far)"
        quiet = now - self._last_rx
        if n == 0 and quiet >= self.silent_s:
            what = "its final status" if self._last.closed else "its last status"
            return f"no status for {quiet:.1f} s on {self.channel}; {what}: " + status_line(self._last, 0.0)
        text = status_line(self._last, n / dt if dt > 0 else 0.0)
        return text + ("  [final: the driver has closed]" if self._last.closed else "")


def monitor(lc, status_channel: str, lcm_url: str, duration: float, write: Callable[[str], object],
            terminal: bool, every_s: float = 0.25, clock: Callable[[], float] = time.monotonic,
            stopped: Callable[[], bool] = lambda: False) -> int:
    """Shows the line every ``every_s`` until ``duration`` [s] has passed or
    ``stopped()``; returns the exit status.

    On a terminal the line is rewritten in place; otherwise (a pipe, a log)
    one line per interval, so the output stays readable as a file."""
    start = clock()
    mon = Monitor(status_channel, lcm_url, start)
    next_line = start + every_s
    end = start + duration
    sub = None
    try:
        sub = lc.subscribe(status_channel, lambda channel, data: mon.on_message(data, clock()))
        while not stopped():
            now = clock()
            if now >= end:
                break
            # Wake at the next line at the latest; a message wakes earlier and
            # the loop drains the queue (one message per handle_timeout call).
            try:
                lc.handle_timeout(max(0, int(1e3 * (min(next_line, end) - now)) + 1))
            except OSError:  # python-lcm's wait interrupted by the signal that stops us
                if not stopped():
                    raise
                break
            now = clock()
            if now >= next_line:
                text = mon.line(now)
                write("\r\x1b[K" + text if terminal else text + "\n")
                next_line = now + every_s
    except KeyboardInterrupt:
        pass
    finally:
        if sub is not None:
            lc.unsubscribe(sub)
    if terminal:
        write("\n")
    elapsed = clock() - start
    if mon.received == 0:
        write(f"bruce-drake monitor: no status arrived on {status_channel} ({lcm_url}) in {elapsed:.1f} s\n")
        return 1
    write(f"bruce-drake monitor: {mon.received} statuses in {elapsed:.1f} s\n")
    return 0


def main(config: str | None, lcm_url: str | None, duration: float = float("inf")) -> int:
    import lcm as lcm_module

    from bruce_drake.hardware.config import Hardware
    from bruce_drake.hardware.driver_process import load_hardware

    hw = load_hardware(config) if config else Hardware()
    url = lcm_url or hw.lcm_url

    # Ctrl-C and SIGTERM set a flag the loop reads, rather than raising: an
    # exception raised from a handler lands wherever Python next checks signals
    # (inside python-lcm's calls too, even in the cleanup), never reliably in
    # one place that could catch it.
    stop: list[int] = []
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda signum, frame: stop.append(signum))
    lc = lcm_module.LCM(url)
    print(f"bruce-drake monitor: status on {hw.status_channel} ({url}); Ctrl-C ends", flush=True)

    def write(text: str) -> None:
        sys.stdout.write(text)
        sys.stdout.flush()

    return monitor(lc, hw.status_channel, url, duration, write, sys.stdout.isatty(), stopped=lambda: bool(stop))
