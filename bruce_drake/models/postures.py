"""Postures other than the nominal standing one (BruceModel.q_nominal)."""

import numpy as np

from bruce_drake.models.description import BruceModel
from bruce_drake.models.leg_kinematics import LegKinematics


def lowered_posture(model: BruceModel, base_height: float) -> np.ndarray:
    """The ten joint angles of the standing posture lowered to ``base_height``
    [m]: each sole where it is in the standing posture, seen from the base,
    raised by the difference; feet level; the base moved fore or aft (the
    soles seen from it) until the CoM is over the middle of the feet."""
    legs = LegKinematics(model.params)
    q0 = model.q_nominal_joints
    drop = model.params.standing_base_height - base_height
    soles = {s: legs.sole_position(s, q0[5 * i : 5 * i + 5]) + [0.0, 0.0, drop] for i, s in enumerate("rl")}
    q_plant = model.q_nominal.copy()
    q_plant[model.base_q_start + 6] = base_height
    shift = 0.0
    for _ in range(4):
        q = np.concatenate([legs.inverse_sole(s, soles[s] + [shift, 0.0, 0.0]).q for s in "rl"])
        q_plant[model.joint_q_index] = q
        feet = model.contact_positions(q_plant)
        com = model.com_position(q_plant)
        shift += com[0] - feet[:, 0].mean()
    return q


def crouched_state_q(model: BruceModel, base_height: float) -> np.ndarray:
    """The plant q of the standing posture lowered to ``base_height``
    (:func:`lowered_posture`), its feet where the standing posture
    (``model.q_nominal``) has them on the ground: the base upright at that
    height, moved fore or aft with the soles."""
    q = model.q_nominal.copy()
    q[model.joint_q_index] = lowered_posture(model, base_height)
    q[model.base_q_start + 6] = base_height
    q[model.base_q_start + 4] -= (model.contact_positions(q)[:, 0].mean()
                                  - model.contact_positions(model.q_nominal)[:, 0].mean())
    return q
