# The push map of standing BRUCE: in each of 16 horizontal directions the
# largest impulse it recovers from (the scenario's own figures: every push
# recovered within 2 s, no fall), by bisection in [0, 3] N s to 0.05 N s
# (7 samples per direction, 112 in all). index.html draws it beside the
# LIPM capture bound of the standing posture (capture_bound.json).
#   bruce-drake sweep examples/sweeps/push_map.yaml --out runs/push_map
name: push_map
scenario: scenarios/stand_mhpc.yaml
max_push:
  directions: 16
  times: [0.5]
  duration: 0.02
  max_impulse: 3.0
  resolution: 0.05
time_limit: 300
