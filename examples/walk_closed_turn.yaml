# BRUCE (paper prototype) turns on the spot at 0.3 rad/s for 8 s, closed loop:
# as examples/walk_closed.yaml (the MHPC tracks the walking plan, its CoM,
# contact schedule and swing feet, the swinging sole steered to the planned
# yaw), with the velocity command of examples/walk_turn.yaml.
name: walk_closed_turn
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: closed_loop
  velocity: [0.0, 0.0, 0.3]
  walk_duration: 8.0
duration: 10.0
state_source: ground_truth
outputs:
  recording_fps: 16.0
