# BRUCE (paper prototype) dropped 5 mm onto its feet, standing on the
# baseline joint-impedance controller with gravity compensation.
name: stand
robot: !Sim
  model: {params: paper}
controller: !Impedance
  kp: 40.0
  kd: 0.8
duration: 10.0
initial_state:
  drop_height: 0.005
