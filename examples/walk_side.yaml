# BRUCE (paper prototype) side-steps left at 0.05 m/s for 4 s, open loop: footsteps
# from the velocity command, LIPM CoM MPC, cycloidal swing, leg IK, joint
# targets tracked by the actuators' PD with the inverse-dynamics feed-forward
# of the planned motion (the paper's walking mode; see examples/walk.yaml).
# Measured (this file as is): no fall, the CoM moves 0.194 m left of 0.196 m
# planned, step placement 1.1 mm mean / 3.2 mm max, world drift 5 mm, but the
# body rolls up to 3.7 deg in the last steps and the closing step lands
# 0.12 s late: 14/15 touchdowns seen by the switches in their window.
# Marginal: in single support the line foot carries no roll moment, and open
# loop nothing corrects a roll; whatever the double supports do not take out
# grows step by step. Neighbouring settings fall (2.7-4.5 s): two CoP passes,
# feet 0.14 m apart, 0.08 s double support, a 0.02 s MPC sample; without the
# CoP-offset plan this file fell at 3.9 s. The earlier controller (statics-only
# feed-forward, plain LIPM) stayed up over these 6 s at up to 3.6 deg of tilt.
#   turn:      --set controller.velocity=[0.0,0.0,0.3]   (examples/walk_turn.yaml)
#   side step: --set controller.velocity=[0.0,0.05,0.0]  (examples/walk_side.yaml)
# The simulator runs at 0.5 ms: with a swinging (unloaded) foot, the explicit
# actuator PD at 1 ms chatters for motor-side kd above about 0.5 (the ankle's
# reflected rotor inertia is 4e-4 kg m^2), and open-loop walking needs kd ~ 1.
name: walk_side
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: open_loop
  velocity: [0.0, 0.05, 0.0]
  step_width: 0.12  # a side step needs room: the narrow step is 0.12 - 0.05 * 0.28
  walk_duration: 4.0
duration: 6.0
outputs:
  recording_fps: 16.0
