# Vertical jump of the paper's prototype: a kinematically designed
# crouch -> push-off -> flight -> landing trajectory tracked by the actuator
# PD, landing on lowered gains. See bruce_drake/systems/jump.py.
name: jump
robot: !Sim
  model: {params: paper}
controller: !Jump
  crouch_depth: 0.06
  push_extension: 0.035
  takeoff_velocity: 1.0
duration: 3.0
