# Push recovery (paper Fig. 8): BRUCE (paper prototype) standing on the convex
# MHPC; an impulsive push in +x, one in -x, each giving the CoM about
# 0.1 m/s, then a constant lean force in +x that is released.
# Passes when within 2 s of each push the CoM is back within 5 mm of where it
# started and slower than 0.01 m/s (summary.json: pushes, all_pushes_recovered).
# The MHPC reads the state estimator's output, which sees realistic sensors
# (as on the robot): IMU white noise and biases it does not know, 14-bit
# encoders.
# The controller computes as on the robot, during its period: the QP of the
# state sampled at t is solved in a worker process while the simulation runs
# on, and its command applies at the next sample instant t + 2 ms (the
# one-sample computation delay). compute_delay: 0 solves it in-process at t.
name: push_recovery
robot: !Sim
  model: {params: paper}
  imu:
    accel_noise_std: 0.1
    gyro_noise_std: 0.01
    accel_bias: [0.08, -0.06, 0.10]
    gyro_bias: [0.005, -0.004, 0.003]
  encoder:
    resolution_rad: 0.000383495  # 2 pi / 2^14
controller: !Mhpc {compute_delay: 0.002, worker_process: true}
duration: 9.0
pushes:
  - {time: 1.0, duration: 0.02, impulse: [0.36, 0.0, 0.0]}
  - {time: 3.5, duration: 0.02, impulse: [-0.36, 0.0, 0.0]}
  - {time: 6.0, duration: 1.0, force: [2.0, 0.0, 0.0]}  # lean, released at 7 s
