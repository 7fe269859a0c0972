"""Real LCM over UDP multicast on this machine only (``ttl=0``), for the hardware tests.

``udpm_url()`` returns the URL after checking that a message published on it
comes back, or skips the test saying what the machine lacks: a multicast
route (``ip route add 224.0.0.0/4 dev lo`` as root; ``.ci/run`` adds it when
none exists). Channel names carry the process id and a counter, so tests of
other checkouts running at the same time on this machine never cross.
"""

import itertools
import os
import time

import pytest

URL = "udpm://239.255.76.67:7667?ttl=0"
_names = itertools.count()
_checked: list[bool] = []


def channel(name: str) -> str:
    return f"{name}_T{os.getpid()}_{next(_names)}"


def udpm_url() -> str:
    import lcm

    if not _checked:
        got = []
        try:
            rx, tx = lcm.LCM(URL), lcm.LCM(URL)
            ch = channel("PROBE")
            rx.subscribe(ch, lambda c, d: got.append(d))
            deadline = time.monotonic() + 1.0
            while not got and time.monotonic() < deadline:
                tx.publish(ch, b"probe")
                rx.handle_timeout(50)
        except (OSError, IOError):
            pass
        _checked.append(bool(got))
    if not _checked[0]:
        pytest.skip(f"LCM over {URL} does not come back on this machine: no multicast route "
                    "(as root: ip route add 224.0.0.0/4 dev lo; .ci/run adds it)")
    return URL
