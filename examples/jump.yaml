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
# The MHPC reads the state estimator's estimate (as on the robot; the
# joint-PD jump reads it only for its diagnostics). Both variants land and
# stand on it: the paper variant settles in ~0.89 s as on ground truth
# (--set state_source=ground_truth), the estimate's base velocity 0.04 m/s
# off at take-off and just before touchdown, 0.01 m/s at the handover
# (summary: jump_estimator_velocity_*). The one accelerometer sample of the
# impact is beyond the IMU's +-4 g and left out: 0.06 m/s of error for
# ~20 ms after touchdown.
name: jump
robot: !Sim
  model: {params: paper}
controller: !Jump
  landing_balance: mhpc
duration: 3.0
outputs:
  # Logged every simulation step: the landing's peak contact force is the
  # force of the first contact step, which a coarser log can miss.
  log_period: 0.001
