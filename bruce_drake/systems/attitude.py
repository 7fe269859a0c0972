"""Base attitude from the IMU: a complementary filter on SO(3), and SO(3) helpers.

The gyro is integrated on the group (R <- R Exp(w dt)); the accelerometer's
direction of the specific force, which points up when the base is not
accelerating, pulls the estimate's tilt toward it with gain ``k_accel``
(1/s): e = f_hat x (R^T e_z) added to the rate, a proportional
correction in the style of Mahony's passive filter; with ``k_bias`` its
integral estimates the gyro bias (on the tilt axes), which otherwise
leaves a tilt error of bias / k_accel. When the specific force
is far from 1 g (flight, impacts) the correction is gated off and only the
gyro is used. Yaw is not observable from these sensors; it drifts with the
gyro bias and nothing here depends on it.

Plain classes, no Drake systems: the behaviours call them inside their own
sampled update.
"""

import numpy as np

GRAVITY = 9.81


def hat(w) -> np.ndarray:
    x, y, z = w
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(w) -> np.ndarray:
    """Exp of a rotation vector (Rodrigues)."""
    w = np.asarray(w, float)
    theta = np.linalg.norm(w)
    K = hat(w)
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(theta) / theta * K + (1.0 - np.cos(theta)) / theta**2 * K @ K


def log_so3(R) -> np.ndarray:
    """Rotation vector of R (inverse of :func:`exp_so3`, angle in [0, pi))."""
    R = np.asarray(R, float)
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    theta = np.arccos(c)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if theta < 1e-6:
        return v
    if np.pi - theta < 1e-4:  # near pi: from the symmetric part
        axis = np.sqrt(np.maximum(0.0, (np.diag(R) + 1.0) / 2.0))
        axis = axis * np.sign(np.where(v == 0, 1.0, v))
        return theta * axis / np.linalg.norm(axis)
    return theta / np.sin(theta) * v


def roll_pitch(R) -> tuple[float, float]:
    """Roll and pitch (rad) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    R = np.asarray(R, float)
    return float(np.arctan2(R[2, 1], R[2, 2])), float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))


def tilt_only(R) -> np.ndarray:
    """R with its yaw removed: Ry(pitch) Rx(roll) of R's roll and pitch."""
    roll, pitch = roll_pitch(R)
    c, s = np.cos(pitch), np.sin(pitch)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    c, s = np.cos(roll), np.sin(roll)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return Ry @ Rx


class AttitudeFilter:
    """R_WB from gyro and accelerometer (both in the base/IMU frame; the IMU
    frame is parallel to the base on BRUCE)."""

    def __init__(self, k_accel: float = 2.0, gate: float = 0.25, R0=None, k_bias: float = 0.0):
        self.k_accel = k_accel
        self.k_bias = k_bias  # 1/s^2: integral of the correction, the gyro bias estimate
        self.gate = gate  # accept the accelerometer within (1 +- gate) g
        self.R = np.eye(3) if R0 is None else np.asarray(R0, float).copy()
        self.gyro_bias = np.zeros(3)

    def reset(self, specific_force) -> None:
        """Level the estimate on one accelerometer reading (yaw zero)."""
        f = np.asarray(specific_force, float)
        f = f / np.linalg.norm(f)
        # The rotation taking e_z to f in the base frame is R^T e_z = f.
        roll = np.arctan2(f[1], f[2])
        pitch = np.arctan2(-f[0], np.hypot(f[1], f[2]))
        c, s = np.cos(pitch), np.sin(pitch)
        Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
        c, s = np.cos(roll), np.sin(roll)
        Rx = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
        self.R = Ry @ Rx

    def update(self, specific_force, angular_rate, dt: float) -> np.ndarray:
        w = np.asarray(angular_rate, float) - self.gyro_bias
        f = np.asarray(specific_force, float)
        norm = np.linalg.norm(f)
        if abs(norm - GRAVITY) < self.gate * GRAVITY:
            up_estimated = self.R.T @ np.array([0.0, 0.0, 1.0])
            e = np.cross(f / norm, up_estimated)
            w = w + self.k_accel * e
            self.gyro_bias -= self.k_bias * dt * e  # the tilt axes only: yaw's bias is not observable
        self.R = self.R @ exp_so3(w * dt)
        u, _, vt = np.linalg.svd(self.R)  # back onto SO(3) against round-off
        self.R = u @ vt
        return self.R
