# The base of model_error.yaml: standing on the MHPC (as stand_mhpc.yaml),
# pushed four times, each push giving the nominal robot's CoM 0.2 m/s
# (0.713 N s on its 3.567 kg; twice the paper's) in +x, -x, +y, -y, 2.5 s
# apart (the 2 s recovery window of each inside). The controller keeps the
# nominal model (controller_model) while the sweep perturbs the robot's.
name: stand_push_xy
robot: !Sim
  model: {params: paper}
  imu:
    accel_noise_std: 0.1
    gyro_noise_std: 0.01
    accel_bias: [0.08, -0.06, 0.10]
    gyro_bias: [0.005, -0.004, 0.003]
  encoder:
    resolution_rad: 0.000383495  # 2 pi / 2^14
controller_model: {params: paper}
controller: !Mhpc {compute_delay: 0.002, worker_process: true}
duration: 10.1
outputs: {recording: false, plots: false}
pushes:
  - {time: 0.5, duration: 0.02, impulse: [0.713, 0.0, 0.0]}
  - {time: 3.0, duration: 0.02, impulse: [-0.713, 0.0, 0.0]}
  - {time: 5.5, duration: 0.02, impulse: [0.0, 0.713, 0.0]}
  - {time: 8.0, duration: 0.02, impulse: [0.0, -0.713, 0.0]}
