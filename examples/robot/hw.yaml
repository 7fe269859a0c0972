# The robot: two SocketCAN buses (one per leg, the sense board on the right
# one), the node map, the gain registers, the clamps and the calibration.
# Bring-up, step by step: docs/bringup.md. Start the driver with
#   bruce-drake driver --config examples/robot/hw.yaml
# (DISABLED, reading only) and enable deliberately: bruce-drake operator enable.
name: robot
robot: !Hardware
  mode: lcm
  lcm_url: "udpm://239.255.76.67:7667?ttl=0"  # this computer only; ttl=1 to reach a second one
  buses:
    - {interface: socketcan, channel: can0, bitrate: 1000000, nodes: [1, 2, 3, 4, 5, 20]}
    - {interface: socketcan, channel: can1, bitrate: 1000000, nodes: [6, 7, 8, 9, 10]}
  rate_hz: 500.0
  reply_deadline_s: 0.0015
  clock: monotonic
  model: {params: paper}
  # Motor-side encoder zero from the calibration jig (docs/bringup.md, Calibration):
  # all zero until measured; the driver refuses nothing for it, so measure first.
  homing_offsets: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  # The gains written into the actuators' registers (motor side); the controller's.
  kp_register: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
  kd_register: [0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
  host_residual_gains: true
  motor_torque_limit: 5.0  # N m per motor: below the peak for the first power-ons
  max_joint_velocity: 20.0
  max_reply_age_s: 0.010
  command_timeout_s: 0.050
  start_guard_s: 0.25
  auto_enable: false
controller: !Impedance
  kp: 40.0
  kd: 0.8
duration: 3600.0
