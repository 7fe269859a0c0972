"""What the stack needs to know about a BRUCE plant, in one object.

:class:`BruceModel` wraps a finalized MultibodyPlant holding BRUCE and gives
the joint index maps (stack joint order <-> plant q/v/u), the four contact
points (frame and position), and the nominal standing posture, computed once
by inverse kinematics: both soles flat on the ground (all four contact points
at z = 0), the CoM over the middle of the support polygon, the base upright
at the variant's standing height, yaw joints at zero.

Every controller and estimator builds its *own* BruceModel (its own plant
and context), never the simulation's.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.solvers import Solve

from bruce_drake.models.builder import add_bruce
from bruce_drake.models.joints import BODY_NAME, CONTACT_NAMES, FOOT_BODY, IMU_FRAME, JOINT_NAMES
from bruce_drake.models.params import RobotParams, load_params


@dataclass(frozen=True)
class ContactPoint:
    name: str
    body_name: str
    p_FC: np.ndarray  # position on the sole in the foot frame [m]


class BruceModel:
    """A finalized plant of BRUCE plus index maps, contact points and posture.

    Plant layout (floating base first, as Drake orders it): q = [quaternion
    wxyz (4), base position (3), joints (10)], v = [angular velocity (3),
    linear velocity (3) of the base in world, joints (10)]. Use the index
    arrays rather than assuming where the joints sit.
    """

    def __init__(self, params: RobotParams, plant: MultibodyPlant, instance):
        if not plant.is_finalized():
            raise ValueError("BruceModel needs a finalized plant")
        self.params = params
        self.plant = plant
        self.instance = instance
        self.mass = params.total_mass()
        # Gravity's magnitude [m/s^2] as the plant has it: the one source for every controller.
        self.gravity = float(-plant.gravity_field().gravity_vector()[2])
        joints = [plant.GetJointByName(n, instance) for n in JOINT_NAMES]
        self.joint_q_index = np.array([j.position_start() for j in joints])
        self.joint_v_index = np.array([j.velocity_start() for j in joints])
        self.base_body = plant.GetBodyByName(BODY_NAME, instance)
        if not self.base_body.is_floating_base_body():
            raise ValueError("BRUCE's base must be a floating body")
        self.base_q_start = self.base_body.floating_positions_start()
        self.base_v_start = self.base_body.floating_velocities_start_in_v()
        # Actuation: plant actuator k drives joint with stack index u_index[k].
        B = plant.MakeActuationMatrix()  # nv x nu
        self.B = B
        # Map from stack joint torques (10) to plant actuation u.
        self.joint_to_actuation = np.linalg.pinv(B[self.joint_v_index, :])
        self.world_frame = plant.world_frame()
        self.base_frame = self.base_body.body_frame()
        self.imu_frame = plant.GetFrameByName(IMU_FRAME, instance)
        self.foot_frames = {s: plant.GetBodyByName(b, instance).body_frame() for s, b in FOOT_BODY.items()}
        self.contacts = tuple(
            ContactPoint(name, FOOT_BODY[name[0]], np.array(getattr(params, name.split("_")[1]), float))
            for name in CONTACT_NAMES
        )
        self.lower = np.array([getattr(params.limits, n[2:])[0] for n in JOINT_NAMES])
        self.upper = np.array([getattr(params.limits, n[2:])[1] for n in JOINT_NAMES])
        self._context = plant.CreateDefaultContext()
        self.q_nominal = self._solve_nominal_posture()

    # --- layout helpers -------------------------------------------------
    def joints_from_q(self, q: np.ndarray) -> np.ndarray:
        return np.asarray(q)[self.joint_q_index]

    def joints_from_v(self, v: np.ndarray) -> np.ndarray:
        return np.asarray(v)[self.joint_v_index]

    def make_q(self, base_pose: RigidTransform, q_joints: np.ndarray) -> np.ndarray:
        q = np.zeros(self.plant.num_positions())
        quat = base_pose.rotation().ToQuaternion()
        q[self.base_q_start : self.base_q_start + 4] = quat.wxyz()
        q[self.base_q_start + 4 : self.base_q_start + 7] = base_pose.translation()
        q[self.joint_q_index] = q_joints
        return q

    def make_v(self, w_WB, v_WB, v_joints) -> np.ndarray:
        v = np.zeros(self.plant.num_velocities())
        v[self.base_v_start : self.base_v_start + 3] = w_WB
        v[self.base_v_start + 3 : self.base_v_start + 6] = v_WB
        v[self.joint_v_index] = v_joints
        return v

    def base_pose(self, q) -> RigidTransform:
        q = np.asarray(q)
        quat = q[self.base_q_start : self.base_q_start + 4]
        return RigidTransform(Quaternion(quat / np.linalg.norm(quat)), q[self.base_q_start + 4 : self.base_q_start + 7])

    @property
    def q_nominal_joints(self) -> np.ndarray:
        return self.joints_from_q(self.q_nominal)

    # --- kinematics ------------------------------------------------------
    def contact_positions(self, q, context=None) -> np.ndarray:
        """World positions of the four contact points (4 x 3) at q."""
        ctx = context or self._context
        self.plant.SetPositions(ctx, q)
        out = np.zeros((len(self.contacts), 3))
        for i, c in enumerate(self.contacts):
            out[i] = self.plant.CalcPointsPositions(
                ctx, self.foot_frames[c.name[0]], c.p_FC.reshape(3, 1), self.world_frame
            ).ravel()
        return out

    def com_position(self, q, context=None) -> np.ndarray:
        ctx = context or self._context
        self.plant.SetPositions(ctx, q)
        return self.plant.CalcCenterOfMassPositionInWorld(ctx, [self.instance])

    def contact_jacobian(self, context, side: str) -> np.ndarray:
        """Stacked translational Jacobian (6 x nv) of toe and heel of one foot, wrt v."""
        pts = np.column_stack([c.p_FC for c in self.contacts if c.name[0] == side])
        return self.plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, self.foot_frames[side], pts, self.world_frame, self.world_frame
        )

    # --- nominal posture -------------------------------------------------
    def _solve_nominal_posture(self) -> np.ndarray:
        p = self.params
        plant = self.plant
        ik = InverseKinematics(plant, with_joint_limits=True)
        prog, qv = ik.prog(), ik.q()
        h = p.standing_base_height
        base_x = np.zeros(3)
        ik.AddPositionConstraint(self.base_frame, base_x, self.world_frame, [0, 0, h], [0, 0, h])
        ik.AddOrientationConstraint(self.base_frame, RigidTransform().rotation(), self.world_frame,
                                    RigidTransform().rotation(), 0.0)
        for _side, frame in self.foot_frames.items():
            ik.AddOrientationConstraint(frame, RigidTransform().rotation(), self.world_frame,
                                        RigidTransform().rotation(), 0.0)
        for c in self.contacts:
            ik.AddPositionConstraint(self.foot_frames[c.name[0]], c.p_FC, self.world_frame,
                                     [-np.inf, -np.inf, 0.0], [np.inf, np.inf, 0.0])
        yaw = [self.joint_q_index[i] for i, n in enumerate(JOINT_NAMES) if n.endswith("hip_yaw")]
        for i in yaw:
            prog.AddBoundingBoxConstraint(0.0, 0.0, qv[i])
        # CoM over the middle of the support polygon (the four contact points).
        mid = 0.25 * sum(c.p_FC for c in self.contacts)  # foot frame, foot flat
        ad_plant = plant.ToAutoDiffXd()
        ad_context = ad_plant.CreateDefaultContext()
        ad_feet = [ad_plant.GetFrameByName(f.name(), self.instance) for f in self.foot_frames.values()]

        def com_minus_support(q):
            # SNOPT evaluates with AutoDiffXd; the plant's own scalar type must match.
            mbp, ctx, feet_frames = (ad_plant, ad_context, ad_feet) if q.dtype == object else (
                plant, self._context, list(self.foot_frames.values()))
            mbp.SetPositions(ctx, q)
            com = mbp.CalcCenterOfMassPositionInWorld(ctx, [self.instance])
            feet = [mbp.CalcPointsPositions(ctx, f, mid.reshape(3, 1), mbp.world_frame()).ravel()
                    for f in feet_frames]
            return (com - 0.5 * (feet[0] + feet[1]))[:2]
        prog.AddConstraint(com_minus_support, np.zeros(2), np.zeros(2), qv)
        guess = np.zeros(plant.num_positions())
        guess[self.base_q_start] = 1.0
        guess[self.base_q_start + 6] = h
        bend = {"hip_pitch": 0.45, "knee": -0.75, "ankle": 0.30}
        for i, n in enumerate(JOINT_NAMES):
            guess[self.joint_q_index[i]] = bend.get(n[2:], 0.0)
        prog.AddQuadraticErrorCost(1e-2 * np.eye(plant.num_positions()), guess, qv)
        result = Solve(prog, guess)
        if not result.is_success():
            raise RuntimeError(
                f"nominal standing posture: IK failed for '{p.name}' at base height {h} m "
                f"({result.get_solution_result()}); check standing_base_height and the leg lengths"
            )
        q = result.GetSolution(qv)
        q[self.base_q_start : self.base_q_start + 4] /= np.linalg.norm(q[self.base_q_start : self.base_q_start + 4])
        return q


def make_bruce_plant(params: RobotParams | str = "paper", time_step: float = 0.0, friction: float = 0.8):
    """A standalone finalized plant of BRUCE (no scene graph, no ground): the
    kind a controller or estimator owns. Returns a BruceModel."""
    if isinstance(params, str):
        params = load_params(params)
    plant = MultibodyPlant(time_step)
    instance = add_bruce(plant, params, friction)
    plant.Finalize()
    return BruceModel(params, plant, instance)
