"""Closed-form leg kinematics of BRUCE: ankle pose <-> the five leg joints.

Each leg is hip yaw (+z) -> hip roll (+x) -> hip pitch (-y) -> knee (-y) ->
ankle (-y), the three hip axes meeting at the hip origin, thigh and calf
straight along -z at the zero pose (bruce_facts.md §2; the model builder's
layout). So, with e(phi) = [sin phi, 0, -cos phi]:

    p_BA = p_BH + Rz(yaw) Rx(roll) (L1 e(pitch) + L2 e(pitch + knee))
    R_BF = Rz(yaw) Rx(roll) Ry(-(pitch + knee + ankle))

(B base, H hip origin, A ankle axis = origin of the foot frame F). The
inverse is closed form: yaw is given, roll puts the leg plane through the
ankle, knee and pitch solve the planar two-link problem (knee flexed, i.e.
negative), and the ankle sets the foot pitch. With five joints the foot has
no roll of its own: a requested foot roll that the leg plane does not give
is not reached (:attr:`LegSolution.foot_roll_residual` reports it).

:meth:`LegKinematics.inverse_sole` is the variant walking uses: it places the
*sole point* (foot frame (0, 0, -h_f), under the ankle) with the foot's yaw
given and its pitch zero, and lets the foot roll equal the hip roll. BRUCE's
foot touches the ground along a line (toe and heel on the sole's centre
line), and a rotation about that line keeps both points on it. In the frame
after the yaw joint the sole point is then Rx(roll) (a, 0, b - h_f), with
(a, b) the ankle in the sagittal plane of the pitch-knee chain.

Written for the stack (behaviours need joint targets at control rate without
a solver); the plant-based tests check it against MultibodyPlant.
"""

from dataclasses import dataclass

import numpy as np

from bruce_drake.models.joints import SIDES
from bruce_drake.models.params import RobotParams


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class LegSolution:
    q: np.ndarray  # [hip_yaw, hip_roll, hip_pitch, knee, ankle] rad
    reach_clipped: bool  # the ankle was out of reach; the leg was stretched toward it
    foot_roll_residual: float  # rad of requested foot roll the leg cannot give


class LegKinematics:
    """Forward and inverse kinematics of both legs for one parameter set.

    ``max_reach_fraction`` keeps the knee off the straight-leg singularity:
    the hip-ankle distance is clipped to that fraction of thigh + calf.
    """

    def __init__(self, params: RobotParams, max_reach_fraction: float = 0.995):
        self.l1 = params.thigh_length
        self.l2 = params.calf_length
        self.h_f = params.foot_height
        self.max_reach = max_reach_fraction * (self.l1 + self.l2)
        self.min_reach = abs(self.l1 - self.l2) + 0.02
        hip = np.asarray(params.hip_origin, float)
        self.p_BH = {"r": hip.copy(), "l": hip * [1.0, -1.0, 1.0]}
        self.knee_upper = params.limits.knee[1]

    def forward(self, side: str, q5) -> tuple[np.ndarray, np.ndarray]:
        """(R_BF, p_BA): foot orientation and ankle position in the base frame."""
        yaw, roll, pitch, knee, ankle = q5
        R_BL = rot_z(yaw) @ rot_x(roll)  # L: the leg-plane frame after yaw and roll
        leg = self.l1 * np.array([np.sin(pitch), 0.0, -np.cos(pitch)])
        leg += self.l2 * np.array([np.sin(pitch + knee), 0.0, -np.cos(pitch + knee)])
        return R_BL @ rot_y(-(pitch + knee + ankle)), self.p_BH[side] + R_BL @ leg

    def inverse(self, side: str, p_BA, R_BF=None, yaw: float = 0.0) -> LegSolution:
        """Joints putting the ankle at ``p_BA`` with the foot as close to
        ``R_BF`` (default: parallel to the base) as five joints allow."""
        R_BF = np.eye(3) if R_BF is None else np.asarray(R_BF, float)
        p = rot_z(yaw).T @ (np.asarray(p_BA, float) - self.p_BH[side])
        roll = np.arctan2(p[1], -p[2])
        p_L = rot_x(roll).T @ p  # in the leg plane: p_L[1] == 0
        x, z = p_L[0], p_L[2]
        dist = np.hypot(x, z)
        clipped = not (self.min_reach <= dist <= self.max_reach)
        if clipped:
            scale = np.clip(dist, self.min_reach, self.max_reach) / max(dist, 1e-9)
            x, z, dist = x * scale, z * scale, np.clip(dist, self.min_reach, self.max_reach)
        pitch, knee = self._planar(x, z, dist)
        # Foot pitch in the leg plane: R_LF = Ry(-(pitch + knee + ankle)) ideally.
        R_LF = (rot_z(yaw) @ rot_x(roll)).T @ R_BF
        foot_pitch = -np.arctan2(R_LF[0, 2], R_LF[0, 0])
        residual = float(np.arctan2(R_LF[2, 1], R_LF[1, 1]))  # roll the leg plane leaves over
        ankle = foot_pitch - pitch - knee
        return LegSolution(np.array([yaw, roll, pitch, knee, ankle]), bool(clipped), residual)

    def _planar(self, x: float, z: float, dist: float) -> tuple[float, float]:
        """Hip pitch and knee (flexed, negative) reaching (x, z) in the leg plane."""
        cos_knee = (dist**2 - self.l1**2 - self.l2**2) / (2.0 * self.l1 * self.l2)
        knee = -np.arccos(np.clip(cos_knee, -1.0, 1.0))
        pitch = np.arctan2(x, -z) - np.arctan2(self.l2 * np.sin(knee), self.l1 + self.l2 * np.cos(knee))
        return pitch, knee

    def inverse_sole(self, side: str, p_BS, yaw: float = 0.0) -> LegSolution:
        """Joints putting the sole point at ``p_BS`` (base frame) with the foot
        yawed by ``yaw`` and level in pitch (see the module docstring)."""
        r = rot_z(yaw).T @ (np.asarray(p_BS, float) - self.p_BH[side])
        roll = np.arctan2(r[1], -r[2])
        x, z = r[0], -np.hypot(r[1], r[2]) + self.h_f  # the ankle in the leg plane
        dist = np.hypot(x, z)
        clipped = not (self.min_reach <= dist <= self.max_reach)
        if clipped:
            d = np.clip(dist, self.min_reach, self.max_reach)
            x, z, dist = x * d / max(dist, 1e-9), z * d / max(dist, 1e-9), d
        pitch, knee = self._planar(x, z, dist)
        return LegSolution(np.array([yaw, roll, pitch, knee, -(pitch + knee)]), bool(clipped), 0.0)

    def sole_position(self, side: str, q5) -> np.ndarray:
        """The sole point (foot frame (0, 0, -h_f)) in the base frame."""
        R_BF, p_BA = self.forward(side, q5)
        return p_BA + R_BF @ np.array([0.0, 0.0, -self.h_f])

    def inverse_both(self, p_BA: dict, R_BF: dict | None = None) -> tuple[np.ndarray, bool]:
        """Ten joint targets (stack order, right leg first) and whether any
        ankle target was out of reach."""
        q = np.zeros(2 * 5)
        clipped = False
        for i, side in enumerate(SIDES):
            sol = self.inverse(side, p_BA[side], None if R_BF is None else R_BF[side])
            q[5 * i : 5 * i + 5] = sol.q
            clipped |= sol.reach_clipped
        return q, clipped

    def ankle_positions(self, q10) -> dict:
        """Ankle positions in the base frame for ten joint angles."""
        return {side: self.forward(side, q10[5 * i : 5 * i + 5])[1] for i, side in enumerate(SIDES)}

    def foot_rotations(self, q10) -> dict:
        """Foot orientations R_BF in the base frame for ten joint angles."""
        return {side: self.forward(side, q10[5 * i : 5 * i + 5])[0] for i, side in enumerate(SIDES)}
