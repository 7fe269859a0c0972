"""The hardware side: BRUCE-CAN codec and driver, LCM messages, robot block, emulator.

Modules
  config          Hardware, CanBus, HardwareEmulator: the ``robot: !Hardware`` configuration
  protocol        struct codec of every BRUCE-CAN v1 frame (DBC: bruce_can_v1.dbc)
  transport       python-can buses by configuration, node -> bus map, own-frame filter, test wrappers
  driver          the host driver: I/O cycle, safety state machine, watchdogs, clamps
  clock           injectable manual clock; fixed-rate ticker that skips overruns
  emulator        actuators + sense board on a virtual bus over a simulated robot
  bruce_hardware  BruceHardware, the robot block (in-process driver or LCM)
  driver_process  ``bruce-drake driver``: the CAN cycle behind LCM status/command/operator
  emulate_process ``bruce-drake emulate``: the emulator as its own process (the bench)
  operator        ``bruce-drake operator enable|disable|damp|clear|estop``
  lcm_bridge      driver values <-> lcmt_bruce_command / lcmt_bruce_status
  realtime        the hardware diagram's real-time loop (skips, never replays)

Bring-up: docs/bringup.md.
"""
