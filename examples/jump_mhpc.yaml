# The vertical jump of examples/jump.yaml (paper prototype) landed on the
# convex MHPC: the jump controller's joint PD until touchdown, then, from
# the tick after touchdown, the MHPC's command (torque control: kp_motor 0,
# kd_motor 0.05, far below the joint-PD landing gains) with all four
# contacts closed and a CoM reference that brings the CoM from its
# touchdown state to rest over the middle of the feet at the standing
# height over landing_settle_time. See bruce_drake/systems/jump_landing.py.
# The MHPC reads the ground-truth state here: on the estimator (the
# default state_source) the estimate of the base velocity is off by
# 0.2-0.5 m/s from the push to well after landing, and the paper variant
# falls over after landing (the production variant, bruce_op, stands).
name: jump_mhpc
robot: !Sim
  model: {params: paper}
controller: !Jump
  landing_balance: mhpc
  landing_settle_time: 0.8
duration: 3.0
state_source: ground_truth
outputs:
  log_period: 0.001  # see examples/jump.yaml
