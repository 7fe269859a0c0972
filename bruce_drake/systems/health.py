"""The layout of the estimator's ``health`` output, apart from the estimator
so that readers of it (the MHPC's configuration, which its worker process
imports) need not load the estimator.

``health`` is the error-state covariance diagonal (NX entries, the layout
of :mod:`bruce_drake.systems.estimator`), then one entry per name of
:data:`HEALTH_FLAGS`, 1.0 raised.
"""

CONTACTS = ("r_toe", "r_heel", "l_toe", "l_heel")  # models.joints.CONTACT_NAMES, without loading the models
NX = 27  # error-state dimension

HEALTH_FLAGS = (
    "initializing",  # no starting attitude yet (see _initial_orientation); the output is the default posture
    "imu_invalid",  # NaN/Inf in the IMU sample
    "imu_out_of_range",  # a reading beyond the sensor's range
    "imu_frozen",  # the same sample repeated for frozen_ticks ticks while the joints move
    "joint_state_invalid",  # NaN/Inf or beyond the joint limits
    "contacts_invalid",  # NaN/Inf in the switch readings
    "no_contact",  # no contact used for no_contact_s
    "filter_reset",  # covariance or state became non-finite; re-initialized
    *(f"stuck_closed_{n}" for n in CONTACTS),
    *(f"stuck_open_{n}" for n in CONTACTS),
    *(f"rejected_{n}" for n in CONTACTS),  # kinematic correction gated out this tick
    *(f"chatter_{n}" for n in CONTACTS),  # the switch toggles faster than any gait (chatter_toggles)
    "joint_jump",  # a joint's position stepped by more than its velocity explains, and stays offset
    "joint_frozen",  # a joint's position and velocity repeated bit for bit while moving (latched)
)
FLAG = {name: i for i, name in enumerate(HEALTH_FLAGS)}
HEALTH_SIZE = NX + len(HEALTH_FLAGS)
