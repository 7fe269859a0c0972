# Vertical jump of the paper's prototype: a kinematically designed
# crouch -> push-off -> flight -> landing trajectory tracked by the actuator
# PD, landing on lowered gains. See bruce_drake/systems/jump.py.
name: jump
robot: !Sim
  model: {params: paper}
controller: !Jump {}
duration: 3.0
