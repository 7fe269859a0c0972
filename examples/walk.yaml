# BRUCE (paper prototype) walks 2 m forward at 0.1 m/s, open loop: footsteps
# from the velocity command, LIPM CoM MPC, cycloidal swing, leg IK, joint
# targets tracked by the actuators' PD (the paper's walking mode), with a
# feed-forward torque from the inverse dynamics of the planned whole-body
# motion (controller.feedforward_dynamics; the controller reads the joint
# encoders only, never the base state).
# The CoM plan keeps the CoP the whole robot needs (legs swinging) on the
# line foot, not the LIPM's (controller.whole_body_cop_passes).
# Measured (this file as is, 22 s): no fall, the CoM moves 1.998 m of the
# 2.016 m planned (0.099 m/s over the steady part), step placement relative
# to the stance foot 0.4 mm mean / 0.8 mm max, world drift of the feet 2.3 cm
# after 73 steps, final yaw 0.008 rad off, CoM tracking 1.4 cm RMS in the
# world (1.6 mm relative to the feet), tilt below 0.6 deg, 73/73 touchdowns
# seen by the switches.
# With the statics-only feed-forward (controller.feedforward_dynamics=false)
# and the plain LIPM (controller.whole_body_cop_passes=0) the stance leg's PD
# lags ~8 mrad at hip pitch and ankle, every step lands ~2.5 mm short and the
# robot covers 1.79 m of 1.99 m (20 cm drift).
# bruce_op with these feet 0.10 m apart falls (see examples/walk_bruce_op.yaml,
# which walks it with the feet 0.14 m apart).
#   turn:      --set controller.velocity=[0.0,0.0,0.3]   (examples/walk_turn.yaml)
#   side step: --set controller.velocity=[0.0,0.05,0.0]  (examples/walk_side.yaml)
# The simulator runs at 0.5 ms: with a swinging (unloaded) foot, the explicit
# actuator PD at 1 ms chatters for motor-side kd above about 0.5 (the ankle's
# reflected rotor inertia is 4e-4 kg m^2), and open-loop walking needs kd ~ 1.
name: walk
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: open_loop
  velocity: [0.1, 0.0, 0.0]
  walk_duration: 20.2  # 72 steps of 0.28 s, 2.016 m planned (20.0 s: 71 steps, 1.988 m)
duration: 22.0
outputs:
  recording_fps: 16.0
