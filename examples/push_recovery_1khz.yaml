# Push recovery (examples/push_recovery.yaml) with the MHPC at 1 kHz, four
# times the paper's 250 Hz: the same robot, sensors and pushes; the estimator
# ticks at 1 kHz as well (its IMU rate), so that every MHPC tick sees a fresh
# estimate. As at 500 Hz the controller computes during its period: the QP
# of the state sampled at t is solved in the worker process while the
# simulation runs on, and its command applies at the next sample instant
# t + 1 ms (the one-sample computation delay). Passes when within 2 s of each
# push the CoM is back within 5 mm of where it started and slower than
# 0.01 m/s (summary.json: pushes, all_pushes_recovered); the worker's tick
# (summary.json: mhpc_tick_ms_*) must fit in the 1 ms period.
name: push_recovery_1khz
robot: !Sim
  model: {params: paper}
  imu:
    accel_noise_std: 0.1
    gyro_noise_std: 0.01
    accel_bias: [0.08, -0.06, 0.10]
    gyro_bias: [0.005, -0.004, 0.003]
  encoder:
    resolution_rad: 0.000383495  # 2 pi / 2^14
controller: !Mhpc {rate_hz: 1000.0, compute_delay: 0.001, worker_process: true}
estimator: {rate_hz: 1000.0}
duration: 9.0
pushes:
  - {time: 1.0, duration: 0.02, impulse: [0.36, 0.0, 0.0]}
  - {time: 3.5, duration: 0.02, impulse: [-0.36, 0.0, 0.0]}
  - {time: 6.0, duration: 1.0, force: [2.0, 0.0, 0.0]}  # lean, released at 7 s
