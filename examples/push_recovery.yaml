# Push recovery (paper Fig. 8): BRUCE (paper prototype) standing on the convex
# MHPC; an impulsive push in +x, one in -x, each giving the CoM about
# 0.1 m/s, then a constant lean force in +x that is released.
# Passes when within 2 s of each push the CoM is back within 5 mm of where it
# started and slower than 0.01 m/s (summary.json: pushes, all_pushes_recovered).
name: push_recovery
robot: !Sim
  model: {params: paper}
controller: !Mhpc {}
duration: 9.0
pushes:
  - {time: 1.0, duration: 0.02, impulse: [0.36, 0.0, 0.0]}
  - {time: 3.5, duration: 0.02, impulse: [-0.36, 0.0, 0.0]}
  - {time: 6.0, duration: 1.0, force: [2.0, 0.0, 0.0]}  # lean, released at 7 s
