"""Base attitude from the IMU alone: a complementary filter on SO(3).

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

Behaviours read the estimator's orientation; this filter is for the one
that cannot: on a seesaw the estimator's foot points move with the board
and its orientation is off by degrees, while the IMU alone still sees the
tilt.

@system{ AttitudeObserver, @input_port{imu}, @output_port{orientation} }

* ``imu`` (6): [specific force m/s^2, angular rate rad/s] in the base frame
  (the IMU frame is parallel to the base on BRUCE).
* ``orientation`` (4): the estimate of R_WB as a unit quaternion [w, x, y,
  z], a state output (held between ticks). It starts level (identity) and
  holds until the first sample with a non-zero specific force arrives.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from bruce_drake import ports
from bruce_drake.models.description import BruceModel
from bruce_drake.rotations import R_to_quat, so3_exp

_UP = np.array([0.0, 0.0, 1.0])


def attitude_step(R, gyro_bias, specific_force, angular_rate, dt: float, k_accel: float, k_bias: float,
                  gate: float, gravity: float):
    """One filter step: (R_WB, gyro bias) after ``dt`` with this IMU sample.
    The accelerometer corrects only within (1 +- gate) g."""
    w = np.asarray(angular_rate, float) - gyro_bias
    f = np.asarray(specific_force, float)
    norm = np.linalg.norm(f)
    if abs(norm - gravity) < gate * gravity:
        e = np.cross(f / norm, R.T @ _UP)
        w = w + k_accel * e
        gyro_bias = gyro_bias - k_bias * dt * e  # the tilt axes only: yaw's bias is not observable
    R = R @ so3_exp(w * dt)
    u, _, vt = np.linalg.svd(R)  # back onto SO(3) against round-off
    return u @ vt, gyro_bias


class AttitudeObserver(LeafSystem):
    """See the module docstring. State: [R_WB row-major (9), gyro bias (3)]."""

    def __init__(self, model: BruceModel, rate_hz: float, k_accel: float, k_bias: float = 0.0, gate: float = 0.25):
        super().__init__()
        self._dt = 1.0 / rate_hz
        self._k_accel, self._k_bias, self._gate = k_accel, k_bias, gate
        self._gravity = model.gravity
        self._imu = self.DeclareVectorInputPort(ports.IMU, 6)
        self._state = self.DeclareDiscreteState(np.concatenate([np.eye(3).ravel(), np.zeros(3)]))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareVectorOutputPort("orientation", 4, self._calc_orientation,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        imu = self._imu.Eval(context)
        if not np.all(np.isfinite(imu)) or np.linalg.norm(imu[:3]) == 0.0:
            return  # a broken reading, or the sense board's first sample is not in yet
        x = context.get_discrete_state(self._state).get_value()
        R, bias = attitude_step(x[:9].reshape(3, 3), x[9:], imu[:3], imu[3:], self._dt, self._k_accel,
                                self._k_bias, self._gate, self._gravity)
        discrete_state.set_value(self._state, np.concatenate([R.ravel(), bias]))

    def R_WB(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()[:9].reshape(3, 3)

    def gyro_bias(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state).get_value()[9:].copy()

    def _calc_orientation(self, context, output: BasicVector):
        output.SetFromVector(R_to_quat(self.R_WB(context)))
