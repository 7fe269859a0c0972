"""``bruce-drake behave MODE``: one request to a running behaviour supervisor.

Publishes an ``lcmt_bruce_behaviour_command`` a few times (UDP may drop one;
the supervisor takes each seq once) on the channel of an ``!Operate``
controller with ``lcm_url`` set, in simulation or on the robot. The seq is
wall-clock milliseconds, so requests from separate invocations increase.
The supervisor's answer (granted, or refused and why) is in its ``status``
log and the run's summary.
"""

from __future__ import annotations

import getpass
import socket
import time

from bruce_drake.systems.supervisor import MODE_NAMES

DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"
DEFAULT_CHANNEL = "BRUCE_BEHAVIOUR"
_REPEATS = 3


def make_request(mode: str, velocity=(0.0, 0.0, 0.0), com_offset=(0.0, 0.0, 0.0), seq: int | None = None):
    """The message of one request (``mode`` empty keeps the mode)."""
    from bruce_drake.hardware.lcmtypes import lcmt_bruce_behaviour_command

    if mode and mode not in MODE_NAMES:
        raise ValueError(f"unknown mode '{mode}' (expected one of {', '.join(MODE_NAMES)})")
    msg = lcmt_bruce_behaviour_command()
    msg.utime = int(time.time() * 1e6)
    msg.seq = int(time.time() * 1e3) if seq is None else int(seq)
    msg.mode = mode
    msg.velocity = [float(x) for x in velocity]
    msg.com_offset = [float(x) for x in com_offset]
    msg.sender = f"{getpass.getuser()}@{socket.gethostname()}"
    return msg


def publish(msg, lcm_url: str = DEFAULT_URL, channel: str = DEFAULT_CHANNEL, lcm=None, repeats: int = _REPEATS):
    import lcm as lcm_module

    lc = lcm if lcm is not None else lcm_module.LCM(lcm_url)
    data = msg.encode()
    for _ in range(repeats):
        lc.publish(channel, data)
        time.sleep(0.005)


def main(mode: str, velocity, com_offset, lcm_url: str, channel: str) -> int:
    msg = make_request("" if mode == "keep" else mode, velocity, com_offset)
    publish(msg, lcm_url, channel)
    print(f"behave: asked for {mode} (velocity {list(msg.velocity)}, CoM offset {list(msg.com_offset)}), "
          f"seq {msg.seq}, on {channel} ({lcm_url})")
    return 0
