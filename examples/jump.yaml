# Vertical jump of the paper's prototype: a kinematically designed
# crouch -> push-off -> flight -> landing trajectory tracked by the actuator
# PD, landing on lowered gains (landing_balance: joint_pd, open loop as in
# the paper). See bruce_drake/systems/jump.py. The same jump landed on the
# MHPC is examples/jump_mhpc.yaml; it is not the default here: it needs the
# ground-truth state (on the estimator the paper variant falls after
# landing) and its heel strike is harder, though it settles sooner and ends
# with the CoM over the feet (figures in the closing note).
name: jump
robot: !Sim
  model: {params: paper}
controller: !Jump
  landing_balance: joint_pd
duration: 3.0
outputs:
  # Logged every simulation step: the landing's peak contact force is the
  # force of the first contact step, which a coarser log can miss.
  log_period: 0.001
