# The push map of standing BRUCE: in each of 16 horizontal directions the
# largest impulse it recovers from (the scenario's own figures: every push
# recovered within 2 s, no fall), by bisection in [0, 3] N s to 0.05 N s
# (7 samples per direction, 112 in all). index.html draws it beside the
# LIPM capture bound of the standing posture (capture_bound.json).
#   bruce-drake sweep examples/sweeps/push_map.yaml --out runs/push_map
# Measured (112 samples, 224 s on 2 local workers): recovered 0.66 N s
# (0.18 m/s) at +x, 0.70 (0.20) at -x, 1.27 (0.36) at +-y, 1.41 N s at
# most (247.5 deg); 0.75-0.87 of the LIPM capture bound in every direction
# (bound: 0.875 N s = 0.245 m/s along x, 1.544 N s = 0.433 m/s along y;
# mass 3.567 kg, z_c 0.2945 m, omega 5.77 1/s, support polygon
# x 0.0064..0.0914 m, y +-0.075 m, standing CoM x 0.0489 m). The bar of
# >= 1.0 everywhere is not reached.
name: push_map
scenario: scenarios/stand_mhpc.yaml
max_push:
  directions: 16
  times: [0.5]
  duration: 0.02
  max_impulse: 3.0
  resolution: 0.05
time_limit: 300
