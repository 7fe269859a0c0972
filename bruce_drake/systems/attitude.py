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

from bruce_drake.rotations import so3_exp

GRAVITY = 9.81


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
        self.R = self.R @ so3_exp(w * dt)
        u, _, vt = np.linalg.svd(self.R)  # back onto SO(3) against round-off
        self.R = u @ vt
        return self.R
