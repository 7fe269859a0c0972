# Model error: the simulated robot's body is 20 % heavier than the MHPC's
# model (as on the real robot, the model is not exact). It must still stand
# and recover the pushes; summary.json reports steady_state_com_error_m.
name: push_recovery_heavy
robot: !Sim
  model: {params: paper, body_mass_scale: 1.2}
controller_model: {params: paper}  # the nominal robot: the model error is the point
controller: !Mhpc {compute_delay: 0.002, worker_process: true}  # as push_recovery.yaml
duration: 6.0
pushes:
  - {time: 1.0, duration: 0.02, impulse: [0.36, 0.0, 0.0]}
  - {time: 3.5, duration: 0.02, impulse: [-0.36, 0.0, 0.0]}
