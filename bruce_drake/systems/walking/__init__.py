"""Walking: footstep plan, LIPM CoM MPC, cycloidal swing, leg IK, controller.

gait       footsteps from a velocity command within step limits; contact schedule
lipm_mpc   the CoM MPC, a QP on the CoP over the footsteps (OSQP)
swing      cycloidal swing-foot trajectories
(leg IK: bruce_drake.models.leg_kinematics.LegKinematics.inverse_sole)
controller the WalkingController LeafSystem (open-loop mode) and its plan output
"""
