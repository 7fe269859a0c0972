"""Joint and contact naming, defined once for the whole stack.

Joint order everywhere above the robot block (joint-state ports, commands,
logs, plots) is the right leg then the left leg, each proximal to distal:
hip yaw, hip roll, hip pitch, knee, ankle. It matches the BRUCE-CAN actuator
node numbering (nodes 1-5 right, 6-10 left).

Sign convention (production URDF convention, bruce_facts.md §2): joint zero is
legs straight down; yaw about +z, roll about +x, pitch/knee/ankle about -y, so
positive hip pitch swings the leg forward and a flexed knee is negative.
"""

SIDES = ("r", "l")
LEG_JOINTS = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle")
JOINT_NAMES = tuple(f"{s}_{j}" for s in SIDES for j in LEG_JOINTS)
NUM_JOINTS = len(JOINT_NAMES)  # 10

# Contact points, in the order of the four foot switches (active low on the
# sense board): right toe, right heel, left toe, left heel.
CONTACT_NAMES = ("r_toe", "r_heel", "l_toe", "l_heel")
NUM_CONTACTS = len(CONTACT_NAMES)

BODY_NAME = "base"
FOOT_BODY = {"r": "r_foot", "l": "l_foot"}
IMU_FRAME = "imu"


def joint_index(name: str) -> int:
    """Index of a joint in the stack's joint order; a clear error if unknown."""
    try:
        return JOINT_NAMES.index(name)
    except ValueError:
        raise KeyError(f"unknown joint '{name}'; known: {', '.join(JOINT_NAMES)}") from None
