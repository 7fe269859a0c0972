"""``bruce-drake teleop``: drive the behaviour supervisor from the keyboard.

Each key that changes something publishes an ``lcmt_bruce_behaviour_command``
(bruce_drake/behave.py) on the supervisor's channel:

=================  ==============================================
W / S, Up / Down   forward velocity +/- ``step`` m/s
A / D              sideways velocity +/- ``step`` m/s (A: left)
Left / Right       yaw rate +/- ``yaw_step`` rad/s (Left: counter-clockwise)
space              velocity to zero
0 1 2 3 4 5        damp, stand_up, balance, walk, jump, crouch
Esc, Q             quit (the robot keeps its mode)
=================  ==============================================

The velocity is clipped to ``limits``. :class:`Teleop` is the key map alone
(no terminal), so that it can be tested and used by other front ends.
"""

from __future__ import annotations

import os
import select
import sys
import time
from dataclasses import dataclass, field

from bruce_drake.behave import DEFAULT_CHANNEL, DEFAULT_URL, make_request, publish
from bruce_drake.systems.supervisor import MODE_NAMES

UP, DOWN, LEFT, RIGHT = "\x1b[A", "\x1b[B", "\x1b[D", "\x1b[C"
QUIT = {"\x1b", "q", "Q", "\x03"}


@dataclass
class Teleop:
    """The key map: :meth:`key` gives the request a key makes (None: no
    request) and updates the velocity it holds."""

    step: float = 0.05
    yaw_step: float = 0.1
    limits: tuple = (0.3, 0.15, 0.6)  # |vx|, |vy| [m/s], |yaw rate| [rad/s]
    velocity: list = field(default_factory=lambda: [0.0, 0.0, 0.0])
    seq: int = field(default_factory=lambda: int(time.time() * 1e3))

    def key(self, k: str):
        change = {"w": (0, self.step), "W": (0, self.step), UP: (0, self.step),
                  "s": (0, -self.step), "S": (0, -self.step), DOWN: (0, -self.step),
                  "a": (1, self.step), "A": (1, self.step), "d": (1, -self.step), "D": (1, -self.step),
                  LEFT: (2, self.yaw_step), RIGHT: (2, -self.yaw_step)}
        mode = ""
        if k in change:
            i, dv = change[k]
            self.velocity[i] = round(max(-self.limits[i], min(self.limits[i], self.velocity[i] + dv)), 6)
        elif k == " ":
            self.velocity = [0.0, 0.0, 0.0]
        elif k in "012345" and len(k) == 1:
            mode = MODE_NAMES[int(k)]
        else:
            return None
        self.seq += 1
        return make_request(mode, self.velocity, seq=self.seq)


def _read_key(fd: int, timeout: float) -> str | None:
    if not select.select([fd], [], [], timeout)[0]:
        return None
    data = os.read(fd, 1).decode(errors="replace")
    if data == "\x1b":  # an arrow key's sequence follows at once; Esc alone does not
        if select.select([fd], [], [], 0.02)[0]:
            data += os.read(fd, 2).decode(errors="replace")
    return data


def main(lcm_url: str = DEFAULT_URL, channel: str = DEFAULT_CHANNEL, step: float = 0.05) -> int:
    import termios
    import tty

    import lcm

    fd = sys.stdin.fileno()
    if not os.isatty(fd):
        print("teleop: needs a terminal (stdin is not one)", file=sys.stderr)
        return 2
    lc = lcm.LCM(lcm_url)
    teleop = Teleop(step=step)
    saved = termios.tcgetattr(fd)
    try:
        tty.setcbreak(fd)  # before the banner: a key pressed once it shows is read at once
        print(f"teleop on {channel} ({lcm_url}): W/S/A/D, arrows, space, 0-5 = "
              f"{', '.join(MODE_NAMES)}; Q quits", flush=True)
        while True:
            k = _read_key(fd, 0.5)
            if k is None:
                continue
            if k in QUIT:
                break
            msg = teleop.key(k)
            if msg is None:
                continue
            publish(msg, lcm=lc, channel=channel, repeats=2)
            v = teleop.velocity
            what = f"mode {msg.mode}" if msg.mode else "velocity"
            sys.stdout.write(f"\r{what:<16} vx {v[0]:+.2f} vy {v[1]:+.2f} wz {v[2]:+.2f}  seq {msg.seq}   \n")
            sys.stdout.flush()
    finally:
        termios.tcsetattr(fd, termios.TCSADRAIN, saved)
    return 0
