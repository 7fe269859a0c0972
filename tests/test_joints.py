import pytest

from bruce_drake.models import joints


def test_joint_order_is_right_then_left_proximal_to_distal():
    assert joints.JOINT_NAMES[:5] == ("r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ankle")
    assert joints.JOINT_NAMES[5:] == tuple(n.replace("r_", "l_", 1) for n in joints.JOINT_NAMES[:5])
    assert joints.joint_index("l_knee") == 8


def test_unknown_joint_is_named_in_error():
    with pytest.raises(KeyError, match="r_elbow"):
        joints.joint_index("r_elbow")
