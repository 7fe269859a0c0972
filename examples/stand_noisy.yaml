# The stand scenario with realistic sensors: the state estimator sees IMU
# white noise (gyro 0.01 rad/s, accelerometer 0.1 m/s^2 per sample) and
# constant biases it does not know, and 14-bit joint encoders. Its figures
# (orientation error, velocity RMSE, position drift) are in summary.json and
# estimator.png.
name: stand_noisy
robot: !Sim
  model: {params: paper}
  imu:
    accel_noise_std: 0.1
    gyro_noise_std: 0.01
    accel_bias: [0.08, -0.06, 0.10]
    gyro_bias: [0.005, -0.004, 0.003]
  encoder:
    resolution_rad: 0.000383495  # 2 pi / 2^14
controller: !Impedance
  kp: 40.0
  kd: 0.8
duration: 10.0
initial_state:
  drop_height: 0.005
state_source: estimator
