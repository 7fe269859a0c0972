"""Closed-form inverse kinematics of one BRUCE leg, foot kept level in pitch.

The leg (bruce_facts.md section 2): hip yaw (+z), hip roll (+x), hip pitch,
knee and ankle (all -y), with the yaw, roll and pitch axes meeting at the hip
origin. The foot orientation in the base frame is
R_BF = Rz(yaw) Rx(roll) Ry(-(pitch + knee + ankle)); with five joints and no
ankle roll the foot cannot be fully flat unless roll is zero. But BRUCE's
foot touches the ground along a line (toe and heel on the sole's centre
line), and a rotation about that line keeps both points on it. So the IK
fixes the foot's yaw and keeps its pitch zero (ankle = -(pitch + knee)),
puts the *sole point* (foot frame (0, 0, -h_f), under the ankle) on its
target, and lets the foot roll equal the hip roll. Then, in the frame after
the yaw joint, the sole point is Rx(roll) (a, 0, b - h_f), where (a, b) is
the ankle in the sagittal plane of the pitch-knee chain:

    roll = atan2(d_y, -d_z),  b - h_f = -sqrt(d_y^2 + d_z^2),  a = d_x
    knee = -acos((a^2 + b^2 - L1^2 - L2^2) / (2 L1 L2))      (knee forward)
    pitch = atan2(a, -b) - atan2(L2 sin knee, L1 + L2 cos knee)

with d the sole point relative to the hip origin, rotated by -yaw. Targets
out of reach are pulled in to ``max_extension`` of the full leg length.
"""

import numpy as np

from bruce_drake.models.params import RobotParams


class LegIK:
    """Joint angles [yaw, roll, pitch, knee, ankle] of one leg from the sole
    point and the foot yaw, both in the base frame."""

    def __init__(self, params: RobotParams, side: str, max_extension: float = 0.995):
        self.side = side
        hip = np.array(params.hip_origin, float)
        if side == "l":
            hip[1] = -hip[1]
        self.p_BH = hip
        self.L1, self.L2, self.h_f = params.thigh_length, params.calf_length, params.foot_height
        self.max_extension = max_extension

    def solve(self, p_BS, yaw_BF: float) -> tuple[np.ndarray, bool]:
        """(q5, reachable): q5 in the stack order, reachable False if the
        target had to be pulled in."""
        c, s = np.cos(yaw_BF), np.sin(yaw_BF)
        r = np.asarray(p_BS, float) - self.p_BH
        d = np.array([c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2]])  # Rz(-yaw) r
        roll = np.arctan2(d[1], -d[2])
        a = d[0]
        b = -np.hypot(d[1], d[2]) + self.h_f
        L1, L2 = self.L1, self.L2
        D = np.hypot(a, b)
        reach = self.max_extension * (L1 + L2)
        reachable = D <= reach
        if not reachable:
            a, b = a * reach / D, b * reach / D
            D = reach
        cos_k = np.clip((D * D - L1 * L1 - L2 * L2) / (2.0 * L1 * L2), -1.0, 1.0)
        knee = -np.arccos(cos_k)
        pitch = np.arctan2(a, -b) - np.arctan2(L2 * np.sin(knee), L1 + L2 * np.cos(knee))
        ankle = -(pitch + knee)
        return np.array([yaw_BF, roll, pitch, knee, ankle]), bool(reachable)


def forward_sole(params: RobotParams, side: str, q5) -> tuple[np.ndarray, float]:
    """Sole point in the base frame and the foot yaw, from the closed-form
    chain (the inverse of :meth:`LegIK.solve` when the foot is level)."""
    yaw, roll, pitch, knee, ankle = q5
    hip = np.array(params.hip_origin, float)
    if side == "l":
        hip[1] = -hip[1]
    L1, L2, h = params.thigh_length, params.calf_length, params.foot_height
    a = L1 * np.sin(pitch) + L2 * np.sin(pitch + knee)
    b = -L1 * np.cos(pitch) - L2 * np.cos(pitch + knee)
    foot_pitch = pitch + knee + ankle
    a, w = a + h * np.sin(foot_pitch), b - h * np.cos(foot_pitch)
    v = np.array([a, -np.sin(roll) * w, np.cos(roll) * w])
    c, s = np.cos(yaw), np.sin(yaw)
    return hip + np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]), yaw
