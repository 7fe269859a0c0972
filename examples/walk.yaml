# BRUCE (paper prototype) walks 2 m forward at 0.1 m/s, open loop: footsteps
# from the velocity command, LIPM CoM MPC, cycloidal swing, leg IK, joint
# targets tracked by the actuators' PD (the paper's walking mode).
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
