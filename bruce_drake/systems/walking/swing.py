"""Cycloidal swing-foot trajectory.

With phase s = (t - t_liftoff) / T in [0, 1] and theta = 2 pi s, the foot
moves horizontally (and in yaw) along the cycloid
``start + (target - start) (theta - sin theta) / (2 pi)`` and vertically as
``apex (1 - cos theta) / 2``: position, velocity and (horizontally) the
acceleration are continuous at liftoff and touchdown, velocity is zero at
both ends, and the foot is at ``apex`` above the ground at mid-swing.
"""

import math

import numpy as np


def cycloid(s: float):
    """Horizontal progress h(s) in [0, 1] and its derivative dh/ds."""
    s = min(max(s, 0.0), 1.0)
    th = 2.0 * np.pi * s
    return (th - np.sin(th)) / (2.0 * np.pi), 1.0 - np.cos(th)


def swing_pose(start, target, apex: float, t: float, t_liftoff: float, t_touchdown: float):
    """Foot pose and velocity at t: ((x, y, z, yaw), (xd, yd, zd, yawd)).

    ``start``/``target`` are (x, y, yaw) on the ground (z = 0). Before
    liftoff the foot is at ``start``; after touchdown at ``target``.
    """
    start, target = np.asarray(start, float), np.asarray(target, float)
    T = t_touchdown - t_liftoff
    s = (t - t_liftoff) / T
    h, dh = cycloid(s)
    inside = 0.0 < s < 1.0
    d = target - start
    xy_yaw = start + h * d
    rate = (dh / T if inside else 0.0) * d
    th = 2.0 * np.pi * min(max(s, 0.0), 1.0)
    z = 0.5 * apex * (1.0 - np.cos(th))
    zd = (0.5 * apex * np.sin(th) * 2.0 * np.pi / T) if inside else 0.0
    pose = np.array([xy_yaw[0], xy_yaw[1], z, xy_yaw[2]])
    vel = np.array([rate[0], rate[1], zd, rate[2]])
    return pose, vel


def swing_floats(start, target, apex: float, t: float, t_liftoff: float, t_touchdown: float):
    """:func:`swing_pose` in plain floats: ((x, y, z, yaw), (xd, yd, zd, yawd))
    as tuples (a tick samples it a few times: numpy's per-call overhead on
    4-vectors is most of its cost)."""
    T = t_touchdown - t_liftoff
    s = (t - t_liftoff) / T
    inside = 0.0 < s < 1.0
    th = 2.0 * math.pi * min(max(s, 0.0), 1.0)
    sin_th, cos_th = math.sin(th), math.cos(th)
    h = (th - sin_th) / (2.0 * math.pi)
    rate = (1.0 - cos_th) / T if inside else 0.0
    x0, y0, yaw0 = float(start[0]), float(start[1]), float(start[2])
    dx, dy, dyaw = float(target[0]) - x0, float(target[1]) - y0, float(target[2]) - yaw0
    zd = 0.5 * apex * sin_th * 2.0 * math.pi / T if inside else 0.0
    return ((x0 + h * dx, y0 + h * dy, 0.5 * apex * (1.0 - cos_th), yaw0 + h * dyaw),
            (rate * dx, rate * dy, zd, rate * dyaw))
