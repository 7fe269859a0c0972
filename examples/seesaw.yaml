# BRUCE (paper prototype) on a seesaw board swinging +-10 deg at 0.25 Hz,
# keeping its body level: ground orientation from the IMU and the leg
# kinematics, an integral law on SO(3), leg IK. See bruce_drake/systems/seesaw.py.
name: seesaw
robot: !Sim
  model: {params: paper}
  scene: !SeesawBoard
    amplitude_deg: 10.0
    frequency_hz: 0.25
controller: !Seesaw {}
duration: 8.0
# The estimator runs beside the controller (it is logged and plotted); the
# board tilts, so its flat-ground measurement is off.
estimator: {ground_std_m: 0.0}
