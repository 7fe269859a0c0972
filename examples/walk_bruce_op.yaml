# BRUCE-OP (the production robot: heavier body, longer legs) walks 2 m forward
# at 0.1 m/s, open loop, as examples/walk.yaml does for the paper prototype:
# footsteps from the velocity command, LIPM CoM MPC planned with the legs'
# CoP offset, cycloidal swing, leg IK, joint targets tracked by the
# actuators' PD with the inverse-dynamics feed-forward of the planned motion.
# The feet are 0.14 m apart, about under the hips (0.152 m apart): at the
# paper's 0.10 m, BRUCE-OP rolls over its stance foot's heel-toe line a bit
# more every step from about 2.5 s on and falls at 4.8 s (5.2 s with the
# plain LIPM plan, 3.6 s with the statics-only feed-forward). A longer double
# support (0.12 s) also kept it up over an 8 s run (6 s of walking).
# Measured (this file as is, 22 s): no fall, the CoM moves 2.074 m of the
# 2.016 m planned (0.103 m/s over the steady part), step placement 0.8 mm
# mean / 0.9 mm max (each step ~0.8 mm long: the feet drift 5.9 cm ahead of
# the plan over 73 steps), tilt below 0.3 deg, 73/73 touchdowns seen.
# The simulator runs at 0.5 ms (see examples/walk.yaml).
name: walk_bruce_op
robot: !Sim
  time_step: 0.0005
  model: {params: bruce_op}
controller_model: {params: bruce_op}
controller: !Walk
  mode: open_loop
  velocity: [0.1, 0.0, 0.0]
  walk_duration: 20.2  # 72 steps of 0.28 s, 2.016 m planned
  step_width: 0.14
duration: 22.0
outputs:
  recording_fps: 16.0
