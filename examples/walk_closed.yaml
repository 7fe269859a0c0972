# BRUCE (paper prototype) walks 2 m forward at 0.1 m/s, closed loop: the
# walking pattern generator (footsteps from the velocity command, LIPM CoM
# MPC, cycloidal swing) makes the plan; the convex MHPC tracks its CoM plan,
# contact schedule and swing feet, here reading the ground-truth state
# (state_source: estimator runs it on the estimated state; not yet measured
# for walking). The open-loop mode is examples/walk.yaml.
name: walk_closed
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: closed_loop
  velocity: [0.1, 0.0, 0.0]
  walk_duration: 20.0
duration: 22.0
state_source: ground_truth
outputs:
  recording_fps: 16.0
