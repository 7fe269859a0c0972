# Vertical jump of the paper's prototype: a kinematically designed
# crouch -> push-off -> flight -> landing trajectory tracked by the actuator
# PD (open loop, as in the paper), landing with lowered gains and the MHPC
# for balance: the joint PD on the lowered kp_land/kd_land takes the impact,
# the convex MHPC takes over once the four foot switches are closed (the
# feet flat) and brings the CoM to rest over the middle of the feet at the
# standing height. See bruce_drake/systems/jump.py and jump_landing.py.
#
# landing_balance: joint_pd lands on the joint PD alone (the paper's way):
# the same impact, but the robot rocks on its feet for longer (settles in
# ~1.3 s instead of ~0.9 s on the paper variant, not within 3 s on bruce_op).
#
# The MHPC reads the ground-truth state here (state_source; the joint-PD
# jump reads no floating-base state at all). On the estimator the paper
# variant falls over at the handover: the estimate of the base velocity is
# off by 0.2-0.45 m/s from the push until the heels are down, and recovers
# within ~0.2 s after that. Waiting for it,
#   --set state_source=estimator --set controller.mhpc_handover_flat_time=0.2
#   --set controller.mhpc_handover_timeout=1.0
# it lands and stands (settles in ~1.7 s, the CoM ~7 mm off the middle of
# the feet). The production variant (bruce_op) lands and stands on the
# estimator with the defaults too.
name: jump
robot: !Sim
  model: {params: paper}
controller: !Jump
  landing_balance: mhpc
duration: 3.0
state_source: ground_truth
outputs:
  # Logged every simulation step: the landing's peak contact force is the
  # force of the first contact step, which a coarser log can miss.
  log_period: 0.001
