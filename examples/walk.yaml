# BRUCE (paper prototype) walks 2 m forward at 0.1 m/s, open loop: footsteps
# from the velocity command, LIPM CoM MPC, cycloidal swing, leg IK, joint
# targets tracked by the actuators' PD (the paper's walking mode).
# Variants: --set controller.velocity=[0,0,0.3] (turn), [0,0.05,0] (side step).
name: walk
robot: !Sim
  model: {params: paper}
controller: !Walk
  mode: open_loop
  velocity: [0.1, 0.0, 0.0]
  walk_duration: 20.0
duration: 22.0
outputs:
  recording_fps: 16.0
