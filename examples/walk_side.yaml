# BRUCE (paper prototype) side-steps left at 0.05 m/s for 4 s, open loop: footsteps
# from the velocity command, LIPM CoM MPC, cycloidal swing, leg IK, joint
# targets tracked by the actuators' PD with the inverse-dynamics feed-forward
# of the planned motion (the paper's walking mode; see examples/walk.yaml).
# NOT MET: open loop this falls at 3.9 s. The first 8 steps land within 3 mm of the
# plan until then, but the whole robot rolls about the stance foot's heel-toe
# line (a line foot carries no roll moment; open loop nothing corrects it)
# and the roll grows from step to step until it tips to the right. Slower
# (0.03 m/s), wider or narrower steps, longer double support, a lower apex,
# and the statics-only feed-forward all fell as well (2.6-5.0 s); the
# controller before the feed-forward change stayed up over these 6 s, at up
# to 3.6 deg of tilt.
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
