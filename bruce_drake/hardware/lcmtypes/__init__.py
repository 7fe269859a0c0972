"""LCM messages between the controllers and the BRUCE robot block.

The ``.lcm`` files here are the source; ``bruce_lcm/`` is lcm-gen's Python
output, committed (regenerate with ``regenerate.sh``). Channel names and the
driver live elsewhere; this package only defines the messages:

* ``lcmt_bruce_command`` — the port contract's command: joint-space q_des,
  v_des, tau_ff; motor-side kp_motor, kd_motor and mode per motor node;
  utime [us], seq.
* ``lcmt_bruce_status`` — joint-space state, per-joint fault and reply age,
  per-node reply age, driver state with the reason of its last transition,
  the answer to the last operator request, counters, IMU and foot contacts.
* ``lcmt_bruce_operator`` — enable, disable, damp, clear, e-stop; seq, sender.
* ``lcmt_bruce_behaviour_command`` — a request to the behaviour supervisor:
  mode, walking velocity, CoM offset; seq, sender.
"""

from .bruce_lcm import lcmt_bruce_behaviour_command, lcmt_bruce_command, lcmt_bruce_operator, lcmt_bruce_status

__all__ = ["lcmt_bruce_behaviour_command", "lcmt_bruce_command", "lcmt_bruce_operator", "lcmt_bruce_status"]
