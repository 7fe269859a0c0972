# CoM tracking (paper Fig. 9): the MHPC's CoM reference is a 0.5 Hz sinusoid
# in y of 2 cm amplitude. summary.json reports the RMS tracking error (goal
# <= 3 mm) and the phase lag at 0.5 Hz (the horizon sees the reference ahead).
# The controller computes as on the robot, during its period: the QP of the
# state sampled at t is solved in a worker process while the simulation runs
# on, and its command applies at the next sample instant t + 2 ms (the
# one-sample computation delay). compute_delay: 0 solves it in-process at t.
name: com_tracking
robot: !Sim
  model: {params: paper}
controller: !Mhpc
  compute_delay: 0.002
  worker_process: true
  reference: {sway_amplitude: 0.02, sway_frequency: 0.5, sway_axis: 1, sway_start: 0.5}
duration: 8.5
