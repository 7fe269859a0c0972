"""Rotations in SO(3): the one set of helpers every module uses.

Conventions: rotation matrices act on column vectors (p_W = R_WB p_B);
quaternions are [w, x, y, z] (Drake's order); roll-pitch-yaw is
R = Rz(yaw) Ry(pitch) Rx(roll). Scalar arithmetic where these run in a
control loop on 3-vectors (numpy's per-call cost dominates there).
"""

import math

import numpy as np


def skew(w) -> np.ndarray:
    """[w]x: skew(w) @ v == cross(w, v)."""
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def so3_exp(phi) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (Rodrigues)."""
    x, y, z = float(phi[0]), float(phi[1]), float(phi[2])
    t2 = x * x + y * y + z * z
    if t2 < 1e-12:
        a, b = 1.0 - t2 / 6.0, 0.5 - t2 / 24.0
    else:
        t = math.sqrt(t2)
        a, b = math.sin(t) / t, (1.0 - math.cos(t)) / t2
    return np.array([
        1.0 + b * (x * x - t2), -a * z + b * x * y, a * y + b * x * z,
        a * z + b * x * y, 1.0 + b * (y * y - t2), -a * x + b * y * z,
        -a * y + b * x * z, a * x + b * y * z, 1.0 + b * (z * z - t2),
    ]).reshape(3, 3)


def so3_log(R) -> np.ndarray:
    """Rotation vector of R (inverse of :func:`so3_exp`, angle in [0, pi])."""
    R = np.asarray(R, float)
    c = min(max(0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0), -1.0), 1.0)
    theta = math.acos(c)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return v
    if math.pi - theta < 1e-4:  # near pi the antisymmetric part vanishes: use the diagonal
        axis = np.sqrt(np.maximum(0.0, (np.diag(R) + 1.0) / 2.0))
        axis = axis * np.sign(np.where(v == 0, 1.0, v))
        return theta * axis / np.linalg.norm(axis)
    return theta / math.sin(theta) * v


def quat_to_R(w, x, y, z) -> np.ndarray:
    """Rotation matrix of a unit quaternion [w, x, y, z]."""
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def R_to_quat(R) -> list[float]:
    """Unit quaternion [w, x, y, z], w >= 0, of a rotation matrix (Shepperd)."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = np.asarray(R, float).tolist()
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s]
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q = [(r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s]
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q = [(r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q = [(r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s]
    q0, q1, q2, q3 = q
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3) * (1.0 if q0 >= 0 else -1.0)
    return [q0 / n, q1 / n, q2 / n, q3 / n]


def rpy_to_R(rpy) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) of [roll, pitch, yaw]."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def roll_pitch(R) -> tuple[float, float]:
    """Roll and pitch [rad] of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    R = np.asarray(R, float)
    return float(math.atan2(R[2, 1], R[2, 2])), float(math.asin(min(max(-R[2, 0], -1.0), 1.0)))


def yaw(R) -> float:
    """Yaw [rad] of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    R = np.asarray(R, float)
    return float(math.atan2(R[1, 0], R[0, 0]))


def tilt_only(R) -> np.ndarray:
    """R with its yaw removed: Ry(pitch) Rx(roll) of R's roll and pitch."""
    roll, pitch = roll_pitch(R)
    return rpy_to_R((roll, pitch, 0.0))


def tilt_angle(quat_wxyz) -> np.ndarray:
    """Angle [rad] between the body z axis and world z, for one quaternion
    [w, x, y, z] or an (n, 4) array of them."""
    q = np.asarray(quat_wxyz, float)
    x, y = q[..., 1], q[..., 2]
    return np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))
