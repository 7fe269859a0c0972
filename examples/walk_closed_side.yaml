# BRUCE (paper prototype) side-steps left at 0.05 m/s for 4 s, closed loop:
# as examples/walk_closed.yaml (the MHPC tracks the walking plan), with the
# velocity command and step width of examples/walk_side.yaml.
# Measured (summary.json): no fall, 0.196 m to the left (planned 0.196),
# footstep placement error 0.35 mm mean / 1.3 mm max, CoM tracking 1.8 mm RMS,
# all 15 touchdowns seen, no MHPC fallbacks (ground-truth state, --set state_source=ground_truth).
# On the estimator's state (this file; the reference anchored to
# the stance foot, see examples/walk_closed.yaml): no fall, placement
# 0.63 mm mean / 1.4 mm max, CoM tracking 1.9 mm RMS.
name: walk_closed_side
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: closed_loop
  plan_worker: true  # the next LIPM plan solved ahead in a worker process (the same plans, off the tick)
  velocity: [0.0, 0.05, 0.0]
  step_width: 0.12  # a side step needs room: the narrow step is 0.12 - 0.05 * 0.28
  walk_duration: 4.0
duration: 6.0
state_source: estimator  # the default; ground_truth: the simulator's own state
outputs:
  recording_fps: 16.0
