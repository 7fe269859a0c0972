"""The driver process, ``bruce-drake driver --config hw.yaml``.

Runs the CAN cycle at ``rate_hz`` on a :class:`~bruce_drake.hardware.clock.Ticker`
(overrun ticks are skipped and counted, never replayed) and publishes
``lcmt_bruce_status`` every tick. Damping goes out on every way out: the end
of the run, an exception, Ctrl-C (KeyboardInterrupt) and SIGTERM.

Command intake, each tick: every queued ``lcmt_bruce_command`` is read (the
LCM queue is drained, so the newest wins whatever the URL's transport
delivers per call) and only the one with the highest sequence number goes
to the driver, which ignores and counts one that does not advance (see
:meth:`BruceCanDriver.set_command`). A message that does not decode is
counted ``commands_rejected``.

Operator requests (``lcmt_bruce_operator`` on ``operator_channel``, from
``bruce-drake operator ...``) are acted on at run time, each seq once:
enable arms the driver (it enables when every node answers fresh and
fault-free and an advancing command has arrived, so either start order of
driver and controller works), disable, damp, e-stop, clear. The answer goes
out in every status (``operator_seq``, ``operator_reply``), with the driver
state and the reason of its last transition. After closing, one more status
goes out with ``closed`` set, so a log that ends in DAMP says why.

The LCM end is python-lcm's ``lcm.LCM`` (``handle_timeout`` dispatches one
message per call and returns 0 when none is queued); a DrakeLcm shared with
an in-process diagram (``memq://`` in tests) goes through :class:`DrakeLcmLink`.

The configuration is a scenario file with ``robot: !Hardware {...}`` or a
bare Hardware mapping. With ``emulator.enabled`` the emulated robot runs in
this process too, serviced from the driver's cycle.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path
from typing import Callable, Optional

from bruce_drake.config_schema import ConfigError, read_checked, read_config_file, read_yaml
from bruce_drake.hardware.clock import Ticker
from bruce_drake.hardware.config import Hardware
from bruce_drake.hardware.driver import BruceCanDriver, DriverError, DriverState, Reason

# Bounds one tick's intake: a flood of messages cannot hold the cycle.
_MAX_MESSAGES_PER_TICK = 256
_CONFIG_RETRY_S = 1.0  # between ENABLE attempts refused by the configuration check


class DrakeLcmLink:
    """python-lcm's calls (subscribe, publish, handle_timeout) over a DrakeLcm."""

    def __init__(self, lcm):
        self._lcm = lcm

    def subscribe(self, channel: str, handler: Callable[[str, bytes], None]) -> None:
        self._lcm.Subscribe(channel, lambda data: handler(channel, data))

    def publish(self, channel: str, data: bytes) -> None:
        self._lcm.Publish(channel, data)

    def handle_timeout(self, timeout_ms: int) -> int:
        return self._lcm.HandleSubscriptions(timeout_ms)


class DriverProcess:
    """One driver over LCM: ``step()`` is one tick, ``run()`` the real-time loop.

    Args:
        hw: the Hardware configuration (channels, rate, auto_enable).
        driver: a BruceCanDriver (see ``open_driver``).
        lcm: an ``lcm.LCM`` (or a :class:`DrakeLcmLink`).
    """

    def __init__(self, hw: Hardware, driver: BruceCanDriver, lcm, emulator=None):
        from bruce_drake.hardware.lcmtypes import lcmt_bruce_command, lcmt_bruce_operator

        self.hw, self.driver, self.lcm, self.emulator = hw, driver, lcm, emulator
        self._command_type = lcmt_bruce_command
        self._newest = None  # the decoded command with the highest seq of this tick's intake
        self._seq = 0
        self.commands_received = 0
        self.ticks = 0
        self.skipped = 0
        self.late = 0  # ticks that ran more than half a period late (clock.Ticker)
        self._auto_enable = hw.auto_enable
        self._config_retry_at = -float("inf")
        self.enable_refusal = ""  # why the last armed enable waited ('' : it did not)
        self._operator_type = lcmt_bruce_operator
        self._requests: list = []  # operator requests read this tick, in arrival order
        self.operator_seq = 0
        self.operator_reply = ""
        self._closed = False
        self.live: Optional[Callable] = None  # called with every status published (the live line)
        lcm.subscribe(hw.command_channel, self._on_command)
        lcm.subscribe(hw.operator_channel, self._on_operator)

    def _on_command(self, channel: str, data: bytes) -> None:
        self.commands_received += 1
        try:
            msg = self._command_type.decode(data)
        except ValueError:
            self.driver.counters.commands_rejected += 1
            return
        if self._newest is None or msg.seq > self._newest.seq:
            superseded, self._newest = self._newest, msg
        else:
            superseded = msg
        # Superseded within a tick is normal (the controller ran faster than
        # this tick); not above the driver's last accepted seq is a repeat or replay.
        if superseded is not None and superseded.seq <= self.driver.command_seq:
            self.driver.counters.commands_stale += 1

    def _on_operator(self, channel: str, data: bytes) -> None:
        try:
            msg = self._operator_type.decode(data)
        except ValueError:
            self.operator_reply = "an operator message that does not decode was ignored"
            return
        latest = self._requests[-1].seq if self._requests else self.operator_seq
        if msg.seq > latest:  # the same request again (sent a few times) or an older one: done already
            self._requests.append(msg)

    def _act(self, msg) -> None:
        """One operator request; its answer in ``operator_reply``."""
        d, op = self.driver, self._operator_type
        who = f" ({msg.sender})" if msg.sender else ""
        self.operator_seq = msg.seq
        if msg.request == op.REQUEST_ENABLE:
            if d.state == DriverState.DISABLED:
                self._auto_enable = True
                self.operator_reply = "enable armed: enabling when every node answers and commands arrive"
            elif d.state == DriverState.ENABLED:
                self.operator_reply = "enable: already ENABLED"
            else:
                self.operator_reply = f"enable refused: DAMP is latched ({d.damp_reason}); clear first"
        elif msg.request == op.REQUEST_DISABLE:
            self._auto_enable = False
            d.disable()
            self.operator_reply = f"disable: {d.state.name}"
        elif msg.request in (op.REQUEST_DAMP, op.REQUEST_ESTOP):
            self._auto_enable = False
            estop = msg.request == op.REQUEST_ESTOP
            d.damp(f"operator {'e-stop' if estop else 'damp'}{who}", Reason.ESTOP if estop else Reason.OPERATOR)
            self.operator_reply = f"{'e-stop' if estop else 'damp'}: DAMP ({d.damp_reason})"
        elif msg.request == op.REQUEST_CLEAR:
            if d.state == DriverState.DAMP:
                d.clear()
                self.operator_reply = "clear: DISABLED (enable to move again)"
            else:
                self.operator_reply = f"clear: nothing latched ({d.state.name})"
        else:
            self.operator_reply = f"unknown operator request {msg.request} ignored"

    def _drain(self) -> None:
        for _ in range(_MAX_MESSAGES_PER_TICK):
            if self.lcm.handle_timeout(0) <= 0:
                return

    def step(self) -> None:
        from bruce_drake.hardware.lcm_bridge import command_from_lcm

        self._drain()
        d = self.driver
        for msg in self._requests:
            self._act(msg)
        self._requests.clear()
        # Enable on the commands of earlier ticks, then take this tick's: enable()
        # drops any command older than itself.
        if self._auto_enable and d.state == DriverState.DISABLED:
            refusal = d.enable_refusal() or ("" if d.has_fresh_command() else "no advancing command yet")
            if not refusal and time.monotonic() >= self._config_retry_at:
                try:
                    d.enable()
                except DriverError as e:
                    # The registers are checked inside enable(); a reply that
                    # missed its deadline heals on a retry, a mismatch does not,
                    # so retry but not every tick (each try costs up to eight
                    # reply deadlines).
                    refusal = str(e)
                    self._config_retry_at = time.monotonic() + _CONFIG_RETRY_S
                    if d.state == DriverState.DAMP:
                        self._auto_enable = False
                else:
                    self._auto_enable = False
                    if self.operator_seq:
                        self.operator_reply = "enable: ENABLED"
            if refusal:
                self.enable_refusal = refusal
                if self.operator_seq:
                    self.operator_reply = f"enable armed, waiting: {refusal}"
        if self._newest is not None:
            command, modes, seq = command_from_lcm(self._newest)
            self._newest = None
            d.set_command(command, seq=seq, modes=modes)
        status = d.cycle()
        self._publish(status)
        self.ticks += 1

    def _publish(self, status, final: bool = False) -> None:
        from bruce_drake.hardware.lcm_bridge import status_to_lcm

        status.counters.ticks_skipped = self.skipped
        self._seq += 1
        msg = status_to_lcm(status, int(time.time() * 1e6), self._seq, self.operator_seq, self.operator_reply, final)
        self.lcm.publish(self.hw.status_channel, msg.encode())
        if self.live is not None:
            self.live(msg)

    def run(self, duration: float = float("inf"), clock: Callable[[], float] = time.monotonic,
            sleep: Callable[[float], None] = time.sleep) -> None:
        """Ticks until ``duration`` [s] has passed; damping on every way out."""
        ticker = Ticker(1.0 / self.hw.rate_hz, clock, sleep)
        try:
            while ticker.time < duration:
                self.step()
                ticker.wait()
                self.skipped, self.late = ticker.skipped, ticker.late
        finally:
            self.close()

    def close(self) -> None:
        """Damping, then the final status (``closed`` set, the reason in it); once."""
        if self._closed:
            return
        self._closed = True
        try:
            self.driver.close()
            if self.emulator is not None:
                self.emulator.service()
                self.emulator.close()
        finally:
            self._publish(self.driver.status(), final=True)


class LiveLine:
    """Rewrites one terminal line with :func:`~bruce_drake.hardware.live.status_line`
    a few times a second; the rate is statuses per second over that interval."""

    def __init__(self, write: Callable[[str], object], every_s: float = 0.25, clock=time.monotonic):
        self._write, self._every, self._clock = write, every_s, clock
        self._t0, self._n = clock(), 0

    def __call__(self, msg) -> None:
        from bruce_drake.hardware.live import status_line

        self._n += 1
        now = self._clock()
        if now - self._t0 >= self._every:
            self._write("\r\x1b[K" + status_line(msg, self._n / (now - self._t0)))
            self._t0, self._n = now, 0


def load_hardware(path: str | Path) -> Hardware:
    """A Hardware config from a scenario file (its ``robot``) or a bare Hardware file.

    A bare file gets a scenario's checks (config.py's loader): the raw-YAML
    pre-check (unknown keys, wrong types, duplicate keys, named before Drake's
    loader sees them), Drake's own errors as a ConfigError, every number
    finite, then the section's rules. Its keys are top level, so messages
    name them as written in the file (``rate_hz``, not ``robot.rate_hz``)."""
    from pydrake.common.yaml import yaml_load_typed

    from bruce_drake.config import _drake_message

    path = Path(path)
    text = read_config_file(path, "config")
    raw = read_yaml(text, str(path))
    if isinstance(raw, dict) and "robot" in raw:
        from bruce_drake.config import load_scenario  # a whole scenario: its robot section

        robot = load_scenario(path).robot
        if not isinstance(robot, Hardware):
            raise ConfigError(f"{path}: robot: the driver needs !Hardware, got !{type(robot).__name__}")
        return robot
    read_checked(text, str(path), Hardware)
    try:
        hw = yaml_load_typed(schema=Hardware, data=text, defaults=Hardware())
    except Exception as e:  # what the pre-check let through is still the user's input: no traceback
        raise ConfigError(f"{path}: {_drake_message(e)}") from None
    try:
        hw.validate(_BARE)
    except ConfigError as e:
        raise ConfigError(*(f"{path}: {p.replace(_BARE + '.', '', 1)}" for p in e.problems)) from None
    return hw


# The prefix Hardware.validate is given for a bare file, taken off its
# messages again (validate names keys as <prefix>.<key>).
_BARE = "<hardware>"


def main(config: str, duration: float = float("inf"), enable: bool = False, clear: bool = False) -> int:
    """Entry point of ``bruce-drake driver``; returns the exit status.

    ``clear``: the actuators may still be latched in DAMP from a previous run;
    send DAMP then CLEAR_FAULT first (DISABLED, faults cleared), so that
    ``enable`` can succeed. Both are deliberate operator choices."""
    import lcm as lcm_module

    from bruce_drake.hardware.bruce_hardware import open_driver
    from bruce_drake.hardware.realtime import set_realtime_priority

    hw = load_hardware(config)
    if enable:
        hw.auto_enable = True
    priority = set_realtime_priority(hw.realtime_priority)  # before LCM starts its receive thread
    driver, emulator = open_driver(hw)
    if clear:
        driver.damp("clear requested at start")
        driver.clear()
    process = DriverProcess(hw, driver, lcm_module.LCM(hw.lcm_url), emulator)

    def on_sigterm(signum, frame):
        raise KeyboardInterrupt  # the same way out as Ctrl-C: damping in finally

    signal.signal(signal.SIGTERM, on_sigterm)
    if sys.stdout.isatty():
        process.live = LiveLine(sys.stdout.write)
    print(f"bruce-drake driver: {len(hw.buses)} bus(es), {hw.rate_hz:g} Hz, status on {hw.status_channel}, "
          f"commands from {hw.command_channel} ({hw.lcm_url}); "
          + ("enabling when every node answers and commands arrive" if hw.auto_enable
             else "DISABLED (pass --enable to enable)") + (f"; {priority}" if priority else ""), flush=True)
    try:
        process.run(duration)
    except KeyboardInterrupt:
        pass
    except DriverError as e:
        print(f"bruce-drake driver: {e}")
        return 1
    c = driver.counters
    if process.live is not None:
        print()
    print(f"stopped in {driver.state.name}{' (' + driver.damp_reason + ')' if driver.damp_reason else ''}: "
          f"{process.ticks} ticks, {process.skipped} skipped, {process.late} late, sent {c.sent}, received {c.received}, "
          f"stale {c.stale}, rejected {c.rejected}, bus errors {c.bus_errors}, missing {c.missing}, "
          f"commands stale {c.commands_stale}", flush=True)
    return 0
