"""The bench as on the robot: three processes (emulator, driver, diagram) over
UDP-multicast LCM (ttl=0) and python-can udp_multicast CAN on the loopback,
for at most about 10 s, every process stopped by its id.

Checked: at 500 Hz (250 Hz where SCHED_FIFO is not permitted), ENABLED for a steady window of a few seconds: the driver
stays ENABLED, every status of the window fresh (each node answered within
max_reply_age_s) and the commands advancing (no spurious stale count); a
replayed command ignored; the operator's enable -> damp -> clear -> enable
without restarting; a frozen controller (SIGSTOP) -> DAMP; the emulator
killed -> DAMP within 50 ms, the reason in the published status.

The window's loop rate and late cycles (statuses more than 1.5 periods after
the one before, by their sequence numbers; ticks the driver skipped) are
printed (run with -s to see them), not asserted: this machine's two cores are
shared. benchmarks/can_cycle.py measures the same bench for longer.
"""

import os
import signal
import subprocess
import sys
import textwrap
import time

import lcm
import numpy as np
import pytest
from lcm_loopback import channel, udpm_url

from bruce_drake import ports
from bruce_drake.hardware.driver import Reason
from bruce_drake.hardware.lcm_bridge import command_to_lcm
from bruce_drake.hardware.lcmtypes import lcmt_bruce_status
from bruce_drake.hardware.operator import request

pytest.importorskip("msgpack")
# SCHED_FIFO for the three processes: on two cores shared with other work, the normal scheduler
# wakes a 500 Hz loop late in several percent of its cycles (benchmarks/can_cycle.py measures both).
# Where it is not permitted, the bench runs at 250 Hz under the normal scheduler.
PRIORITY = 20


def _fifo_permitted() -> bool:
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0

STEADY_S = 3.0  # ENABLED, measured


def config(tmp_path, url, rate_hz, priority):
    pid = os.getpid()
    text = textwrap.dedent(f"""\
        name: bench_test
        robot: !Hardware
          mode: lcm
          lcm_url: "{url}"
          command_channel: {channel("CMD")}
          status_channel: {channel("STATUS")}
          operator_channel: {channel("OPERATOR")}
          buses:
            - {{interface: udp_multicast, channel: "239.74.{pid % 250}.200:{20000 + pid % 20000}"}}
          rate_hz: {rate_hz}
          reply_deadline_s: 0.0015
          # above a loaded machine's reply jitter, below the 50 ms the emulator-kill case allows
          max_reply_age_s: 0.030
          command_timeout_s: 0.060
          start_guard_s: 0.05
          kp_register: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
          kd_register: [0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
          emulator: {{physics: held}}
          realtime_priority: {priority}
        controller: !Impedance {{kp: 40.0, kd: 0.8}}
        duration: 16.0
        outputs: {{recording: false, plots: false}}
    """)
    path = tmp_path / "bench.yaml"
    path.write_text(text)
    return path


class Watch:
    """The driver's status as it arrives (the test's own LCM end)."""

    def __init__(self, url, status_channel):
        self.lc = lcm.LCM(url)
        self.statuses: list = []
        self.lc.subscribe(status_channel, lambda c, d: self.statuses.append(
            (time.time(), lcmt_bruce_status.decode(d))))

    def until(self, cond, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.lc.handle_timeout(5)
            if self.statuses and cond(self.statuses[-1][1]):
                return self.statuses[-1][1]
        return None

    def latest(self):
        while self.lc.handle_timeout(0) > 0:
            pass
        return self.statuses[-1][1]


def stop(proc):
    """SIGTERM (damping on the way out), then SIGKILL; by the process's id."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGCONT)
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(3.0)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(3.0)


@pytest.mark.slow
def test_three_processes_operator_faults_and_rates(tmp_path):
    url = udpm_url()
    fifo = _fifo_permitted()
    rate_hz = 500.0 if fifo else 250.0  # the robot's rate; 250 on a shared machine without SCHED_FIFO
    cfg = config(tmp_path, url, rate_hz, PRIORITY if fifo else 0)
    text = cfg.read_text()
    status_ch = text.split("status_channel: ")[1].split()[0]
    operator_ch = text.split("operator_channel: ")[1].split()[0]
    command_ch = text.split("command_channel: ")[1].split()[0]
    cli = [sys.executable, "-m", "bruce_drake.cli"]
    procs = {}
    t_start = time.monotonic()
    try:
        # The driver first, then the diagram, then the emulator: any order works.
        procs["driver"] = subprocess.Popen(cli + ["driver", "--config", str(cfg), "--duration", "17"],
                                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs["diagram"] = subprocess.Popen(cli + ["run", str(cfg), "--duration", "16", "--quiet",
                                                   "--out", str(tmp_path / "run")],
                                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs["emulator"] = subprocess.Popen(cli + ["emulate", "--config", str(cfg), "--duration", "17"],
                                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        watch = Watch(url, status_ch)

        def ask(name):
            return request(name, url, operator_ch, status_ch, wait_s=1.0)

        # Commands flow once the diagram has a fresh status (three processes start in seconds).
        first = watch.until(lambda s: s.command_seq > 0 and max(s.node_age) < 0.05, 10.0)
        assert first is not None, f"no commands or no emulator replies: {watch.statuses[-1:] or 'no status'}"
        answered, said = ask("enable")
        assert answered, said
        st = watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_ENABLED, 1.0)
        assert st is not None, watch.latest().operator_reply
        # The steady window: every status read as it comes.
        watch.until(lambda s: False, 0.3)  # the start guard
        n0 = len(watch.statuses)
        watch.until(lambda s: s.driver_state != lcmt_bruce_status.STATE_ENABLED, STEADY_S)
        watch.latest()  # what is still queued for the test belongs to the window too
        window = [s for _, s in watch.statuses[n0:]]
        assert len(window) > 1 and all(s.driver_state == lcmt_bruce_status.STATE_ENABLED for s in window), \
            watch.statuses[-1][1].reason_text
        assert max(max(s.node_age) for s in window) < 0.030  # max_reply_age_s: every node answering
        assert window[-1].command_seq - window[0].command_seq > 0.5 * STEADY_S * rate_hz
        assert window[-1].commands_stale == window[0].commands_stale
        seqs = np.array([s.seq for s in window])
        stamps = np.array([1e-6 * s.utime for s in window])
        consecutive = np.diff(seqs) == 1
        gaps = np.diff(stamps)[consecutive]
        late = int(np.sum(gaps > 1.5 / rate_hz))
        skipped = window[-1].ticks_skipped - window[0].ticks_skipped
        cycles = int(seqs[-1] - seqs[0])
        steady = (f"{'SCHED_FIFO' if fifo else 'normal scheduling (SCHED_FIFO not permitted)'}: "
                  f"{cycles / (stamps[-1] - stamps[0]):.1f} Hz of {rate_hz:g} over {stamps[-1] - stamps[0]:.2f} s "
                  f"ENABLED; late cycles {late} + {skipped} skipped of {cycles} "
                  f"({100.0 * (late + skipped) / cycles:.2f} %), longest gap {1e3 * gaps.max():.1f} ms, "
                  f"{int(np.sum(~consecutive))} statuses not heard by the test")
        st = watch.latest()
        assert st.driver_state == lcmt_bruce_status.STATE_ENABLED, st.reason_text
        seq_then = st.command_seq
        stale_then = st.commands_stale

        # A replayed command (an old seq) is counted and ignored.
        replay = lcm.LCM(url)
        replay.publish(command_ch, command_to_lcm(ports.pack_command(np.zeros(10), 0.0, 0.0, 0.0, 0.0), 0, 1).encode())
        time.sleep(0.1)
        st = watch.latest()
        assert st.commands_stale == stale_then + 1 and st.command_seq > seq_then
        assert st.driver_state == lcmt_bruce_status.STATE_ENABLED, st.reason_text

        # Operator: damp -> clear -> enable, without restarting anything.
        assert ask("damp")[0]
        assert watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_DAMPING, 0.5).reason == Reason.OPERATOR
        assert ask("clear")[0]
        assert watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_DISABLED, 0.5) is not None
        assert ask("enable")[0]
        assert watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_ENABLED, 1.0) is not None

        # A frozen controller: the diagram stopped (SIGSTOP) -> DAMP for lack of commands.
        time.sleep(0.2)
        t_freeze = time.time()
        os.kill(procs["diagram"].pid, signal.SIGSTOP)
        st = watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_DAMPING, 1.0)
        t_frozen_damp = watch.statuses[-1][0] - t_freeze
        os.kill(procs["diagram"].pid, signal.SIGCONT)
        assert st is not None and st.reason == Reason.COMMAND_TIMEOUT, st and st.reason_text
        assert ask("clear")[0] and ask("enable")[0]
        assert watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_ENABLED, 1.5) is not None

        # The emulator killed mid-run -> DAMP within 50 ms, the reason in the status.
        time.sleep(0.2)
        t_kill = time.time()
        os.kill(procs["emulator"].pid, signal.SIGKILL)
        st = watch.until(lambda s: s.driver_state == lcmt_bruce_status.STATE_DAMPING, 1.0)
        assert st is not None
        t_damp = 1e-6 * st.utime - t_kill
        assert st.reason in (Reason.REPLY_TIMEOUT, Reason.SENSE_TIMEOUT), st.reason_text
        assert t_damp < 0.050, f"DAMP {1e3 * t_damp:.1f} ms after the emulator was killed ({st.reason_text})"
        print(f"\nbench: {steady}; frozen controller -> DAMP {1e3 * t_frozen_damp:.0f} ms; "
              f"emulator killed -> DAMP {1e3 * t_damp:.1f} ms ({st.reason_text})")
    finally:
        for name in ("emulator", "diagram", "driver"):
            if name in procs:
                stop(procs[name])
        out = {name: p.stdout.read() for name, p in procs.items() if p.stdout}
        print("\n".join(f"--- {n}:\n{o.strip()[-600:]}" for n, o in out.items()))
    assert time.monotonic() - t_start < 30.0
