"""Turns a :class:`RobotParams` into the SDFormat model Drake loads.

The model: a floating base; per leg five revolute joints (hip yaw +z, hip
roll +x, hip pitch / knee / ankle -y, all intersecting hip axes at the hip
origin) with limits, a little damping, rotor inertia and gear ratio
(``drake:rotor_inertia``, ``drake:gear_ratio``) and an actuator each; a
collision sphere at toe and heel of each foot whose lowest point is the
contact point on the sole; simple visuals sized from the parameters; and an
``imu`` frame on the base.

Actuator effort limits are the joint-space outer bounds of the motor limits
(a joint driven by two motors reaches twice the motor torque); the real,
coupled limit is enforced in motor space by the actuator model.
"""

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from bruce_drake.models.joints import FOOT_BODY, IMU_FRAME, LEG_JOINTS, SIDES
from bruce_drake.models.params import RobotParams

MODEL_NAME = "bruce"

_AXES = {"hip_yaw": (0, 0, 1), "hip_roll": (1, 0, 0), "hip_pitch": (0, -1, 0), "knee": (0, -1, 0), "ankle": (0, -1, 0)}
_CHILD = {"hip_yaw": "hip_yaw_link", "hip_roll": "hip_roll_link", "hip_pitch": "thigh", "knee": "calf", "ankle": "foot"}
# Motors per joint in the transmission (hip roll/pitch: the cable
# differential; knee: knee and ankle motors through the linkage).
_MOTORS_PER_JOINT = {"hip_yaw": 1, "hip_roll": 2, "hip_pitch": 2, "knee": 2, "ankle": 1}


def link_name(side: str, part: str) -> str:
    """Body name of a leg part ('hip_yaw_link', 'hip_roll_link', 'thigh', 'calf', 'foot')."""
    return f"{side}_{part}"


def body_names() -> list[str]:
    """The names of BRUCE's bodies in a plant built by :func:`add_bruce`."""
    return ["base"] + [link_name(side, _CHILD[joint]) for side in SIDES for joint in LEG_JOINTS]


def _mirror(v, side):
    v = list(v)
    if side == "l":
        v[1] = -v[1]
    return v


def _fmt(v):
    return " ".join(f"{x:.9g}" for x in v)


def _inertial(link, side):
    com = _mirror(link.com, side)
    ixx, iyy, izz, ixy, ixz, iyz = link.inertia
    if side == "l":  # reflection y -> -y flips the products involving y
        ixy, iyz = -ixy, -iyz
    return (
        f"<inertial><pose>{_fmt(com)} 0 0 0</pose><mass>{link.mass:.9g}</mass><inertia>"
        f"<ixx>{ixx:.9g}</ixx><iyy>{iyy:.9g}</iyy><izz>{izz:.9g}</izz>"
        f"<ixy>{ixy:.9g}</ixy><ixz>{ixz:.9g}</ixz><iyz>{iyz:.9g}</iyz></inertia></inertial>"
    )


def _visual(name, pose, geometry, rgba):
    return (
        f'<visual name="{name}"><pose>{_fmt(pose)} 0 0 0</pose><geometry>{geometry}</geometry>'
        f"<material><diffuse>{rgba}</diffuse></material></visual>"
    )


def _cylinder(r, length):
    return f"<cylinder><radius>{r}</radius><length>{length:.9g}</length></cylinder>"


def _box(size):
    return f"<box><size>{_fmt(size)}</size></box>"


def _collision(name, pose, geometry, friction):
    return (
        f'<collision name="{name}"><pose>{_fmt(pose)} 0 0 0</pose><geometry>{geometry}</geometry>'
        f"<drake:proximity_properties><drake:mu_dynamic>{friction}</drake:mu_dynamic>"
        f"<drake:mu_static>{friction}</drake:mu_static></drake:proximity_properties></collision>"
    )


def joint_origins(params: RobotParams, side: str) -> dict:
    """Origin of each joint of one leg in the base frame at the zero pose."""
    hip = np.array(_mirror(params.hip_origin, side))
    knee = hip - [0, 0, params.thigh_length]
    ankle = knee - [0, 0, params.calf_length]
    return {"hip_yaw": hip, "hip_roll": hip, "hip_pitch": hip, "knee": knee, "ankle": ankle}


def build_sdf(params: RobotParams, friction: float = 0.8) -> str:
    """SDFormat text of the robot, ready for ``Parser.AddModelsFromString``."""
    params.validate()
    grey, dark, orange = "0.75 0.75 0.78 1", "0.25 0.25 0.28 1", "0.95 0.55 0.15 1"
    parts = [
        '<?xml version="1.0"?>',
        '<sdf version="1.9" xmlns:drake="http://drake.mit.edu">',
        f'<model name="{MODEL_NAME}">',
        '<link name="base">',
        _inertial(params.body, "r"),
        _visual("body", [0, 0, params.body_visual_size[2] / 2], _box(params.body_visual_size), grey),
        # Body and legs collide too (boxes: Drake's point contact has no
        # cylinder against the ground), so that a crouch, a knee on the
        # ground or a fall rest on them; the feet touch only at toe and heel.
        _collision("body_collision", [0, 0, params.body_visual_size[2] / 2], _box(params.body_visual_size), friction),
        _visual("pelvis", [params.hip_origin[0], 0, params.hip_origin[2] / 2],
                _box([0.05, 2 * abs(params.hip_origin[1]) + 0.04, abs(params.hip_origin[2])]), dark),
        "</link>",
        f'<frame name="{IMU_FRAME}" attached_to="base"><pose>{_fmt(params.imu_position)} 0 0 0</pose></frame>',
    ]
    r = params.contact_sphere_radius
    sole_z = params.toe[2]
    for side in SIDES:
        origins = joint_origins(params, side)
        parent = "base"
        for joint in LEG_JOINTS:
            part = _CHILD[joint]
            name = link_name(side, part)
            lp = params.links()[part]
            body = [f'<link name="{name}"><pose>{_fmt(origins[joint])} 0 0 0</pose>', _inertial(lp, side)]
            if part == "hip_yaw_link":
                body.append(_visual("motor", [0, 0, 0.01], _cylinder(0.03, 0.03), dark))
            elif part == "thigh":
                body.append(_visual("thigh", [0, 0, -params.thigh_length / 2], _cylinder(0.022, params.thigh_length), orange))
                body.append(_collision(f"{side}_thigh_collision", [0, 0, -params.thigh_length / 2],
                                       _box([0.044, 0.044, params.thigh_length]), friction))
            elif part == "calf":
                body.append(_visual("calf", [0, 0, -params.calf_length / 2], _cylinder(0.012, params.calf_length), grey))
                # Shortened at the ankle end so that it never reaches the ground before the sole.
                body.append(_collision(f"{side}_calf_collision", [0, 0, -0.4 * params.calf_length],
                                       _box([0.024, 0.024, 0.8 * params.calf_length]), friction))
            elif part == "foot":
                length = params.toe[0] - params.heel[0]
                mid = (params.toe[0] + params.heel[0]) / 2
                body.append(_visual("sole", [mid, 0, sole_z / 2], _box([length, 0.02, abs(sole_z)]), dark))
                for point in ("toe", "heel"):
                    c = np.array(getattr(params, point)) + [0, 0, r]
                    body.append(
                        f'<collision name="{side}_{point}"><pose>{_fmt(c)} 0 0 0</pose>'
                        f"<geometry><sphere><radius>{r}</radius></sphere></geometry>"
                        f"<drake:proximity_properties><drake:mu_dynamic>{friction}</drake:mu_dynamic>"
                        f"<drake:mu_static>{friction}</drake:mu_static></drake:proximity_properties></collision>"
                    )
            body.append("</link>")
            parts += body
            lo, hi = getattr(params.limits, joint)
            effort = params.motor_torque_peak * _MOTORS_PER_JOINT[joint]
            parts.append(
                f'<joint name="{side}_{joint}" type="revolute"><parent>{parent}</parent><child>{name}</child>'
                f"<axis><xyz>{_fmt(_AXES[joint])}</xyz><limit><lower>{lo:.9g}</lower><upper>{hi:.9g}</upper>"
                f"<effort>{effort:.9g}</effort><velocity>30</velocity></limit>"
                f"<dynamics><damping>{params.joint_damping:.9g}</damping></dynamics></axis>"
                f"<drake:rotor_inertia>{params.rotor_inertia:.9g}</drake:rotor_inertia>"
                f"<drake:gear_ratio>{params.gear_ratio:.9g}</drake:gear_ratio></joint>"
            )
            parent = name
    # No contact between two of the robot's own geometries (Drake filters only
    # bodies joined by a joint; a crouch brings thigh and body together).
    parts.append('<drake:collision_filter_group name="bruce_self">')
    parts += [f"<drake:member>{name}</drake:member>" for name in body_names()]
    parts += ["<drake:ignored_collision_filter_group>bruce_self</drake:ignored_collision_filter_group>",
              "</drake:collision_filter_group>"]
    parts += ["</model>", "</sdf>"]
    return "\n".join(parts)


def add_bruce(plant: MultibodyPlant, params: RobotParams, friction: float = 0.8):
    """Adds BRUCE to ``plant`` (not finalized) and returns its model instance."""
    parser = Parser(plant)
    (instance,) = parser.AddModelsFromString(build_sdf(params, friction), "sdf")
    return instance



def foot_body_name(side: str) -> str:
    return FOOT_BODY[side]
