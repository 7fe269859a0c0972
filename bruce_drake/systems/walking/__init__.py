"""Walking: footstep plan, LIPM CoM MPC, cycloidal swing, leg IK, controller.

gait       footsteps from a velocity command within step limits; contact schedule
lipm_mpc   the CoM MPC, a QP on the CoP over the footsteps (OSQP)
swing      cycloidal swing-foot trajectories
leg_ik     closed-form 5-DoF leg IK (foot level in pitch)
controller the WalkingController LeafSystem (open-loop mode) and its plan output
"""
