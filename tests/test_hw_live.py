"""The driver's live status line: its content, and that it is written a few times a second, not every tick."""

from bruce_drake.hardware.clock import ManualClock
from bruce_drake.hardware.driver_process import LiveLine
from bruce_drake.hardware.lcmtypes import lcmt_bruce_status
from bruce_drake.hardware.live import status_line


def _status():
    msg = lcmt_bruce_status()
    msg.driver_state, msg.reason_text = 2, "node 4: newest reply 0.0112 s old"
    msg.node_age = [0.001] * 11
    msg.node_age[3] = 0.0112
    msg.replies_stale, msg.replies_missing = 3, 7
    return msg


def test_status_line_names_rate_state_reason_counters_and_worst_reply():
    line = status_line(_status(), 498.7)
    assert "498.7 Hz" in line and "DAMP (node 4: newest reply 0.0112 s old)" in line
    assert "stale 3" in line and "missing 7" in line and "worst reply 11.2 ms (node 4)" in line


def test_live_line_is_written_every_quarter_second():
    out, clock = [], ManualClock(0.0)
    live = LiveLine(out.append, 0.25, clock)
    for _ in range(500):  # 1 s at 500 Hz
        clock.advance(0.002)
        live(_status())
    assert len(out) == 4 and all(s.startswith("\r") for s in out)
    assert "500.0 Hz" in out[-1]
