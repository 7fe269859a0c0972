# The robot's three processes on one machine, no robot needed (docs/bringup.md):
#   bruce-drake emulate --config examples/robot/bench.yaml    # the actuators + sense board
#   bruce-drake driver  --config examples/robot/bench.yaml    # BRUCE-CAN <-> LCM, the safety state
#   bruce-drake run examples/robot/bench.yaml                 # the diagram: estimator + controller
#   bruce-drake operator enable                               # then damp, clear, enable, estop
# Any start order works. CAN runs on python-can udp_multicast groups on the
# loopback (hop limit 0), LCM on UDP multicast with ttl=0: nothing leaves
# this machine. The emulator holds the robot still in the standing pose
# (physics: sim puts the simulated robot behind it; it is slower than real
# time on a small machine, so the actuators' 20 ms watchdog may trip).
name: bench
robot: !Hardware
  mode: lcm
  lcm_url: "udpm://239.255.76.67:7667?ttl=0"
  buses:
    - {interface: udp_multicast, channel: "239.74.163.11:43111", nodes: [1, 2, 3, 4, 5, 20]}
    - {interface: udp_multicast, channel: "239.74.163.12:43112", nodes: [6, 7, 8, 9, 10]}
  rate_hz: 500.0
  kp_register: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
  kd_register: [0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
  emulator:
    physics: held
  # SCHED_FIFO for the three processes (root or CAP_SYS_NICE; each says so and
  # runs normally where not permitted): on a shared machine it decides whether
  # 500 Hz holds (docs/bringup.md, Real-time priority).
  realtime_priority: 20
controller: !Impedance
  kp: 40.0
  kd: 0.8
duration: 60.0
