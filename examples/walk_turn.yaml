# BRUCE (paper prototype) turns on the spot at 0.3 rad/s for 8 s, open loop: footsteps
# from the velocity command, LIPM CoM MPC, cycloidal swing, leg IK, joint
# targets tracked by the actuators' PD with the inverse-dynamics feed-forward
# of the planned motion (the paper's walking mode; see examples/walk.yaml).
# Measured (this file as is): no fall, final yaw 2.443 rad of 2.436 planned
# (error 0.007 rad; 0.55 rad with the earlier statics-only feed-forward),
# step placement 0.7 mm mean / 1.2 mm max, world drift 1.2 cm, tilt below
# 0.6 deg, 30/30 touchdowns seen.
#   turn:      --set controller.velocity=[0.0,0.0,0.3]   (examples/walk_turn.yaml)
#   side step: --set controller.velocity=[0.0,0.05,0.0]  (examples/walk_side.yaml)
# The simulator runs at 0.5 ms: with a swinging (unloaded) foot, the explicit
# actuator PD at 1 ms chatters for motor-side kd above about 0.5 (the ankle's
# reflected rotor inertia is 4e-4 kg m^2), and open-loop walking needs kd ~ 1.
name: walk_turn
robot: !Sim
  time_step: 0.0005
  model: {params: paper}
controller: !Walk
  mode: open_loop
  velocity: [0.0, 0.0, 0.3]
  walk_duration: 8.0
duration: 10.0
outputs:
  recording_fps: 16.0
