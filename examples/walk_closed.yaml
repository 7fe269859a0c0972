# BRUCE (paper prototype) walks 2 m forward at 0.1 m/s, closed loop: the
# walking pattern generator (footsteps from the velocity command, LIPM CoM
# MPC, cycloidal swing) makes the plan; the convex MHPC tracks its CoM plan,
# contact schedule and swing-foot trajectories (position, velocity and
# acceleration of each sole, kept flat at the planned yaw), here reading the
# ground-truth state. The MHPC's walking tuning (a 0.04 s horizon step, a
# stiff CoM task) is the Walk config's default (bruce_drake/config.py).
# Measured (summary.json): no fall, 1.99 m walked, footstep placement error
# relative to the stance foot 0.7 mm mean / 1.7 mm max, CoM tracking 2.0 mm
# RMS, every touchdown seen by the switches (about 20 ms before the planned
# touchdown: the swing target sinks below the ground so that the foot
# lands), no MHPC fallbacks.
#   estimator:  --set state_source=estimator
#   turn:       examples/walk_closed_turn.yaml;  side step: examples/walk_closed_side.yaml
# The open-loop mode is examples/walk.yaml.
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
