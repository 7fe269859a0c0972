"""Walking: footstep plan, LIPM CoM MPC, cycloidal swing, and its trackers.

config       the Walk config (``controller: !Walk``) and WalkingParams
gait         footsteps from a velocity command within step limits; contact schedule
lipm_mpc     the CoM MPC, a QP on the CoP over the footsteps (OSQP)
swing        cycloidal swing-foot trajectories
planner      the WalkingPlanner LeafSystem and its WalkingPlan
whole_body   joint targets of a plan (leg IK: bruce_drake.models.leg_kinematics)
             and the planned motion's inverse dynamics
tracker      the OpenLoopTracker LeafSystem (open loop: joint targets + feed-forward)
closed_loop  the MHPC's reference from the plan, the stance-foot anchor
evaluation   the walk's figures and plots (WalkReport)
side         add_walk_side: the controller side, open or closed loop
"""
