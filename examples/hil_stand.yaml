# The stand scenario (examples/stand.yaml) through the whole hardware path:
# the baseline controller -> BruceHardware -> BRUCE-CAN driver -> python-can
# virtual bus -> emulated actuators and sense board -> a simulated BRUCE.
# The clock is the simulation's, so the run is deterministic and its result
# matches `bruce-drake run examples/stand.yaml` closely (tests/test_hw_hil.py).
# On the robot: interface socketcan, clock monotonic, emulator disabled,
# auto_enable false (enable deliberately, see docs/bringup.md) and the
# default start guard.
name: hil_stand
robot: !Hardware
  mode: in_process
  buses:
    - {interface: virtual, channel: bruce_hil_right, nodes: [1, 2, 3, 4, 5, 20]}
    - {interface: virtual, channel: bruce_hil_left, nodes: [6, 7, 8, 9, 10]}
  rate_hz: 500.0
  clock: sim
  # The actuators' gain registers, configured to the controller's gains so
  # that gain_scale is 1 and nothing is left for the host to add.
  kp_register: [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0]
  kd_register: [0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
  auto_enable: true
  start_guard_s: 0.0  # the emulated robot starts in the controller's pose
  emulator:
    enabled: true
    sim:
      model: {params: paper}
controller: !Impedance
  kp: 40.0
  kd: 0.8
duration: 10.0
initial_state:
  drop_height: 0.005
