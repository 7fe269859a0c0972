"""``bruce-drake teleop``: the key map, and the program in a real terminal
(a pseudo-terminal) publishing over UDP-multicast LCM on the loopback."""

import os
import pty
import signal
import subprocess
import sys
import time

import pytest

from bruce_drake.teleop import DOWN, LEFT, UP, Teleop


def test_keys_change_the_velocity_within_limits_and_ask_for_modes():
    t = Teleop(step=0.1, yaw_step=0.2, limits=(0.3, 0.15, 0.6), seq=100)
    assert t.key("w").velocity == [0.1, 0.0, 0.0]
    assert t.key(UP).velocity == [0.2, 0.0, 0.0]
    for _ in range(5):
        t.key("W")
    assert t.velocity[0] == 0.3  # clipped
    t.key(DOWN)
    t.key("a")
    t.key("a")
    t.key(LEFT)
    assert t.velocity == [0.2, 0.15, 0.2]
    msg = t.key("3")
    assert msg.mode == "walk" and list(msg.velocity) == [0.2, 0.15, 0.2]
    assert t.key(" ").velocity == [0.0, 0.0, 0.0]
    assert t.key("x") is None
    assert msg.seq < t.seq  # every request a new seq


def test_teleop_in_a_terminal_publishes_requests():
    import lcm
    from lcm_loopback import channel, udpm_url

    from bruce_drake.hardware.lcmtypes import lcmt_bruce_behaviour_command

    url, ch = udpm_url(), channel("TELEOP")
    got = []
    lc = lcm.LCM(url)
    lc.subscribe(ch, lambda c, d: got.append(lcmt_bruce_behaviour_command.decode(d)))
    leader, follower = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "bruce_drake.cli", "teleop", "--lcm-url", url, "--channel", ch,
                             "--step", "0.05"], stdin=follower, stdout=follower, stderr=subprocess.PIPE,
                            start_new_session=True)
    os.close(follower)
    try:
        out = b""
        deadline = time.monotonic() + 20.0
        while b"Q quits" not in out and time.monotonic() < deadline:  # started (imports done)
            import select

            if select.select([leader], [], [], 0.1)[0]:
                out += os.read(leader, 1024)
        assert b"Q quits" in out, proc.stderr.read() if proc.poll() is not None else out
        for key in (b"w", b"w", b"2", b"q"):
            os.write(leader, key)
            time.sleep(0.05)
        assert proc.wait(timeout=10) == 0
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            lc.handle_timeout(20)
        seqs = sorted({m.seq for m in got})
        by_seq = {m.seq: m for m in got}
        assert len(seqs) == 3
        first, second, third = (by_seq[s] for s in seqs)
        assert first.mode == "" and list(first.velocity) == pytest.approx([0.05, 0.0, 0.0])
        assert list(second.velocity) == pytest.approx([0.1, 0.0, 0.0])
        assert third.mode == "balance"
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        os.close(leader)
