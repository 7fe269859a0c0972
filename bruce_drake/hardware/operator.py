"""``bruce-drake operator enable|disable|damp|clear|estop``: one request to a running driver.

Publishes an ``lcmt_bruce_operator`` a few times (UDP may drop one; the
driver acts on each seq once), then waits for a status that answers it
(``operator_seq`` equal to the request's) and prints the answer and the
driver state. The seq is wall-clock milliseconds, so requests from separate
invocations increase.
"""

from __future__ import annotations

import getpass
import socket
import time

REQUESTS = ("enable", "disable", "damp", "clear", "estop")
_REPEATS = 3


def request(name: str, lcm_url: str, operator_channel: str, status_channel: str, wait_s: float = 1.0,
            lcm=None) -> tuple[bool, str]:
    """Sends request ``name``; returns (answered, what to print)."""
    import lcm as lcm_module

    from bruce_drake.hardware.lcmtypes import lcmt_bruce_operator, lcmt_bruce_status

    if name not in REQUESTS:
        raise ValueError(f"unknown operator request '{name}' (expected one of {', '.join(REQUESTS)})")
    lc = lcm if lcm is not None else lcm_module.LCM(lcm_url)
    msg = lcmt_bruce_operator()
    msg.utime = int(time.time() * 1e6)
    msg.seq = int(time.time() * 1e3)
    msg.request = getattr(lcmt_bruce_operator, f"REQUEST_{name.upper()}")
    msg.sender = f"{getpass.getuser()}@{socket.gethostname()}"
    answer: list = []

    def on_status(channel, data):
        status = lcmt_bruce_status.decode(data)
        if status.operator_seq == msg.seq:
            answer.append(status)

    sub = lc.subscribe(status_channel, on_status)
    try:
        data = msg.encode()
        deadline = time.monotonic() + wait_s
        sent = 0
        while not answer and time.monotonic() < deadline:
            if sent < _REPEATS:
                lc.publish(operator_channel, data)
                sent += 1
            lc.handle_timeout(20)
    finally:
        lc.unsubscribe(sub)
    if not answer:
        return False, (f"{name}: no answer within {wait_s:g} s on {status_channel} ({lcm_url}); "
                       "is the driver running there?")
    st = answer[-1]
    states = {lcmt_bruce_status.STATE_DISABLED: "DISABLED", lcmt_bruce_status.STATE_ENABLED: "ENABLED",
              lcmt_bruce_status.STATE_DAMPING: "DAMP"}
    state = states.get(st.driver_state, str(st.driver_state))
    return True, f"{st.operator_reply}; driver {state}" + (f" ({st.reason_text})" if st.reason_text else "")


def main(name: str, config: str | None, lcm_url: str | None, wait_s: float) -> int:
    from bruce_drake.hardware.config import Hardware
    from bruce_drake.hardware.driver_process import load_hardware

    hw = load_hardware(config) if config else Hardware()
    answered, text = request(name, lcm_url or hw.lcm_url, hw.operator_channel, hw.status_channel, wait_s)
    print(f"bruce-drake operator: {text}", flush=True)
    return 0 if answered else 1
