"""bruce-drake monitor: the driver's live line from its LCM status.

The display logic with given times, then the command itself as a process
over real UDP-multicast LCM (ttl=0) on the loopback: it shows the line a few
times a second, says when no status arrives, and ends cleanly after
--duration and on Ctrl-C. Every process started is stopped by its id.
"""

import signal
import subprocess
import sys
import textwrap
import threading
import time

import lcm
from lcm_loopback import channel, udpm_url

from bruce_drake.hardware.lcmtypes import lcmt_bruce_status
from bruce_drake.hardware.monitor import Monitor


def _status(state=lcmt_bruce_status.STATE_ENABLED, final=False, seq=1):
    msg = lcmt_bruce_status()
    msg.utime, msg.seq, msg.driver_state, msg.closed = int(time.time() * 1e6), seq, state, final
    msg.node_age = [0.002] * 11
    if state != lcmt_bruce_status.STATE_ENABLED:
        msg.reason_text = "operator damp"
    return msg


def test_lines_for_no_status_a_rate_a_silence_and_the_final_status():
    mon = Monitor("STATUS", "udpm://x", start=0.0)
    assert mon.line(0.5).startswith("no status on STATUS (udpm://x) for 0.5 s")
    for k in range(100):  # 0.5 s at 200 Hz
        mon.on_message(_status(seq=k).encode(), 0.5 + 0.005 * k)
    assert "200.0 Hz  ENABLED" in mon.line(1.0)
    assert mon.line(1.5).startswith("   0.0 Hz  ENABLED")  # quiet, not yet silent
    assert mon.line(2.6).startswith("no status for 1.6 s on STATUS; its last status:")
    mon.on_message(_status(lcmt_bruce_status.STATE_DAMPING, final=True).encode(), 2.7)
    line = mon.line(2.8)
    assert "DAMP (operator damp)" in line and line.endswith("[final: the driver has closed]")
    mon.on_message(b"not a status", 2.9)
    assert "DAMP" in mon.line(3.0) and mon.rejected == 1  # the last good status stays shown


def _config(tmp_path, url):
    path = tmp_path / "hw.yaml"  # a bare Hardware file, as the driver takes
    path.write_text(textwrap.dedent(f"""\
        mode: lcm
        lcm_url: "{url}"
        status_channel: {channel("STATUS")}
        command_channel: {channel("CMD")}
        operator_channel: {channel("OPERATOR")}
    """))
    return path, path.read_text().split("status_channel: ")[1].split("\n")[0]


class Process:
    """bruce-drake monitor as a process; its stdout lines collected by a thread."""

    def __init__(self, *args):
        self.proc = subprocess.Popen([sys.executable, "-m", "bruce_drake.cli", "monitor", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")))
        self._reader.start()

    def wait(self, timeout):
        try:
            rc = self.proc.wait(timeout)
        finally:
            self.stop()
        return rc, "".join(self.lines), self.proc.stderr.read()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.kill()  # by its id (Popen), only if a test's bound ran out
            self.proc.wait(5)
        self._reader.join(5)


def _publish_until(url, status_channel, done, limit_s, state=lcmt_bruce_status.STATE_ENABLED):
    """Statuses at about 200 Hz until ``done()`` or ``limit_s``; returns how many."""
    lc, seq = lcm.LCM(url), 0
    deadline = time.monotonic() + limit_s
    while not done() and time.monotonic() < deadline:
        seq += 1
        lc.publish(status_channel, _status(state, seq=seq).encode())
        time.sleep(0.005)
    return seq


def test_monitor_shows_the_live_line_and_ends_after_duration(tmp_path):
    url = udpm_url()
    path, status_channel = _config(tmp_path, url)
    p = Process("--config", str(path), "--duration", "8")
    try:
        # Until it has shown a few lines with a rate (the process's start, Drake's import included, comes first).
        sent = _publish_until(url, status_channel, lambda: sum("Hz  ENABLED" in s for s in p.lines) >= 3, 7.0)
        rc, out, err = p.wait(15)
    finally:
        p.stop()
    assert rc == 0, err
    assert "Traceback" not in out + err
    lines = [s for s in out.splitlines() if s.split("Hz  ENABLED")[0].strip().replace(".", "").isdigit()]
    assert len(lines) >= 3, out
    # Not a tty: one line per interval, a rate near the 200 Hz published (a loaded machine's sleep is longer).
    # (the first interval may hold the start of publishing; after the third the publisher stopped)
    rates = [float(s.split("Hz")[0]) for s in lines[1:3]]
    assert all(20 < r < 260 for r in rates), lines
    assert "worst reply 2.0 ms" in lines[-1]
    # After the publisher stopped, the monitor says so until its duration ends.
    assert "no status for" in out.splitlines()[-2], out
    assert out.splitlines()[-1].startswith("bruce-drake monitor: ") and "statuses in" in out, out
    assert sent > 0


def test_monitor_says_when_no_status_arrives(tmp_path):
    url = udpm_url()
    path, status_channel = _config(tmp_path, url)
    p = Process("--config", str(path), "--duration", "1.2")
    rc, out, err = p.wait(60)
    assert rc == 1, err
    assert f"no status on {status_channel} ({url})" in out
    assert f"bruce-drake monitor: no status arrived on {status_channel}" in out
    assert "Traceback" not in out + err


def test_monitor_ends_cleanly_on_ctrl_c(tmp_path):
    url = udpm_url()
    path, status_channel = _config(tmp_path, url)
    p = Process("--config", str(path))  # no --duration: only the signal ends it
    try:
        _publish_until(url, status_channel, lambda: any("Hz  DAMP" in s for s in p.lines), 60.0,
                       state=lcmt_bruce_status.STATE_DAMPING)
        assert any("Hz  DAMP (operator damp)" in s for s in p.lines), p.lines
        p.proc.send_signal(signal.SIGINT)
        rc, out, err = p.wait(10)
    finally:
        p.stop()
    assert rc == 0, err
    assert "Traceback" not in out + err and "interrupted" not in err
    assert "statuses in" in out.splitlines()[-1]


def test_monitor_ends_cleanly_on_sigterm(tmp_path):
    url = udpm_url()
    path, _ = _config(tmp_path, url)
    p = Process("--config", str(path))
    try:
        deadline = time.monotonic() + 60
        while not p.lines and time.monotonic() < deadline:  # its first line: past the imports, in the loop
            time.sleep(0.05)
        p.proc.send_signal(signal.SIGTERM)
        rc, out, err = p.wait(10)
    finally:
        p.stop()
    assert rc == 1 and "no status arrived" in out and "Traceback" not in err, (out, err)
