# BRUCE (paper prototype) turns on the spot at 0.3 rad/s for 8 s, closed loop:
# as examples/walk_closed.yaml (the MHPC tracks the walking plan, its CoM,
# contact schedule and swing feet, the swinging sole steered to the planned
# yaw), with the velocity command of examples/walk_turn.yaml.
# Measured (summary.json): no fall, 2.436 rad turned (planned 2.436), footstep
# placement error 1.1 mm mean / 1.5 mm max, CoM tracking 1.7 mm RMS, all 30
# touchdowns seen, no MHPC fallbacks (ground-truth state, --set state_source=ground_truth).
# On the estimator's state (this file; the reference anchored to the stance
# foot, see examples/walk_closed.yaml): no fall, heading 0.009 rad off the
# plan at the end, placement 1.1 mm mean / 1.8 mm max, CoM tracking 2.0 mm RMS.
name: walk_closed_turn
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: closed_loop
  plan_worker: true  # the next LIPM plan solved ahead in a worker process (the same plans, off the tick)
  velocity: [0.0, 0.0, 0.3]
  walk_duration: 8.0
duration: 10.0
state_source: estimator  # the default; ground_truth: the simulator's own state
outputs:
  recording_fps: 16.0
