"""The robot model: parameters, builder, description, nominal posture."""

import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JointActuatorIndex

from bruce_drake.models import derive_params
from bruce_drake.models.builder import build_sdf, joint_origins
from bruce_drake.models.joints import JOINT_NAMES
from bruce_drake.models.params import PARAMS_DIR, load_params


@pytest.mark.parametrize("variant,mass", [("paper", 3.567), ("bruce_op", 4.530)])
def test_total_mass_matches_published_figure(variant, mass, request):
    model = request.getfixturevalue("paper_model" if variant == "paper" else "op_model")
    ctx = model.plant.CreateDefaultContext()
    assert model.plant.CalcTotalMass(ctx) == pytest.approx(mass, abs=1e-3)
    assert model.params.total_mass() == pytest.approx(mass, abs=1e-3)


def test_paper_masses_are_table_one_exactly():
    p = load_params("paper")
    assert p.body.mass == pytest.approx(0.315, abs=1e-12)
    assert p.hip_yaw_link.mass + p.hip_roll_link.mass == pytest.approx(0.667, abs=1e-12)
    assert (p.thigh.mass, p.calf.mass, p.foot.mass) == pytest.approx((0.839, 0.096, 0.024), abs=1e-12)


@pytest.mark.parametrize("variant,thigh,calf,hip_y", [("paper", 0.175, 0.1695, 0.075),
                                                      ("bruce_op", 0.204949, 0.199881, 0.075856)])
def test_link_lengths_and_hip_origins(variant, thigh, calf, hip_y, request):
    model = request.getfixturevalue("paper_model" if variant == "paper" else "op_model")
    plant, ctx = model.plant, model.plant.CreateDefaultContext()
    q = model.make_q(model.base_pose(model.q_nominal), np.zeros(10))
    plant.SetPositions(ctx, model.make_q(RigidTransform(), np.zeros(10)))
    for side, sign in (("r", -1), ("l", 1)):
        def origin(joint, side=side):
            frame = plant.GetJointByName(f"{side}_{joint}").frame_on_child()
            return frame.CalcPoseInWorld(ctx).translation()
        np.testing.assert_allclose(origin("hip_yaw"), [0.029216, sign * hip_y, -0.039765], atol=1e-9)
        np.testing.assert_allclose(origin("hip_roll"), origin("hip_yaw"), atol=1e-12)
        np.testing.assert_allclose(origin("hip_pitch"), origin("hip_yaw"), atol=1e-12)
        assert np.linalg.norm(origin("knee") - origin("hip_pitch")) == pytest.approx(thigh, abs=1e-9)
        assert np.linalg.norm(origin("ankle") - origin("knee")) == pytest.approx(calf, abs=1e-9)
    assert q.shape == (17,)


@pytest.mark.parametrize("variant", ["paper", "bruce_op"])
def test_inertias_are_physically_valid(variant, request):
    model = request.getfixturevalue("paper_model" if variant == "paper" else "op_model")
    plant = model.plant
    for index in plant.GetBodyIndices(model.instance):
        body = plant.get_body(index)
        M = body.default_spatial_inertia()
        assert M.IsPhysicallyValid(), body.name()
        assert M.get_mass() > 0


def test_left_leg_mirrors_right(paper_model):
    plant = paper_model.plant
    for part in ("thigh", "calf", "foot"):
        r = plant.GetBodyByName(f"r_{part}").default_spatial_inertia()
        l = plant.GetBodyByName(f"l_{part}").default_spatial_inertia()
        com_r, com_l = r.get_com(), l.get_com()
        np.testing.assert_allclose(com_l, com_r * [1, -1, 1], atol=1e-12)
        Ir = r.CalcRotationalInertia().CopyToFullMatrix3()
        Il = l.CalcRotationalInertia().CopyToFullMatrix3()
        S = np.diag([1, -1, 1])
        np.testing.assert_allclose(Il, S @ Ir @ S, atol=1e-12)


def test_joints_axes_limits_actuators(op_model):
    plant = op_model.plant
    axes = {"hip_yaw": [0, 0, 1], "hip_roll": [1, 0, 0], "hip_pitch": [0, -1, 0], "knee": [0, -1, 0],
            "ankle": [0, -1, 0]}
    for _i, name in enumerate(JOINT_NAMES):
        joint = plant.GetJointByName(name)
        np.testing.assert_allclose(joint.revolute_axis(), axes[name[2:]])
        lo, hi = getattr(op_model.params.limits, name[2:])
        assert joint.position_lower_limits()[0] == pytest.approx(lo)
        assert joint.position_upper_limits()[0] == pytest.approx(hi)
        assert joint.default_damping() > 0
    assert plant.num_actuators() == 10
    for k in range(10):
        actuator = plant.get_joint_actuator(JointActuatorIndex(k))
        assert actuator.default_gear_ratio() == pytest.approx(9.0)
        assert actuator.default_rotor_inertia() > 0
        assert actuator.effort_limit() in (pytest.approx(10.5), pytest.approx(21.0))
    # Stack torques map onto the plant's actuation through joint_to_actuation.
    tau = np.arange(10.0)
    v = op_model.B @ (op_model.joint_to_actuation @ tau)
    np.testing.assert_allclose(v[op_model.joint_v_index], tau, atol=1e-12)


@pytest.mark.parametrize("variant", ["paper", "bruce_op"])
def test_contact_points_at_zero_pose(variant, request):
    model = request.getfixturevalue("paper_model" if variant == "paper" else "op_model")
    p = model.params
    q0 = model.make_q(RigidTransform(), np.zeros(10))
    pts = model.contact_positions(q0)
    sole_z = p.hip_origin[2] - p.thigh_length - p.calf_length - p.foot_height
    for i, name in enumerate(("r_toe", "r_heel", "l_toe", "l_heel")):
        side_y = p.hip_origin[1] * (1 if name[0] == "r" else -1)
        x = p.hip_origin[0] + (0.050 if name.endswith("toe") else -0.035)
        np.testing.assert_allclose(pts[i], [x, side_y, sole_z], atol=1e-9)


@pytest.mark.parametrize("variant", ["paper", "bruce_op"])
def test_nominal_posture_stands_flat_with_com_over_support(variant, request):
    model = request.getfixturevalue("paper_model" if variant == "paper" else "op_model")
    pts = model.contact_positions(model.q_nominal)
    assert np.abs(pts[:, 2]).max() < 1e-4  # all four contact points on the ground within 0.1 mm
    com = model.com_position(model.q_nominal)
    centre = pts.mean(axis=0)
    np.testing.assert_allclose(com[:2], centre[:2], atol=1e-5)
    q = model.q_nominal_joints
    assert np.all(q >= model.lower) and np.all(q <= model.upper)
    # Mirror symmetric up to the body's tiny lateral CoM offset.
    np.testing.assert_allclose(q[[2, 3, 4]], q[[7, 8, 9]], atol=2e-3)
    assert q[3] < -0.3  # knees bent
    assert 0.25 < com[2] < 0.40


def test_bruce_op_standing_height_near_published_pose(op_model):
    # Published: CoM 379 mm above the sole with the body origin at 440 mm.
    com = op_model.com_position(op_model.q_nominal)
    assert com[2] == pytest.approx(0.379, abs=0.005)
    assert op_model.base_pose(op_model.q_nominal).translation()[2] == pytest.approx(0.440, abs=1e-9)


def test_shipped_parameter_files_match_their_derivation(tmp_path, monkeypatch):
    for build in (derive_params.paper_params, derive_params.bruce_op_params):
        expected = build()
        shipped = load_params(expected.name)
        for f in dataclasses.fields(expected):
            a, b = getattr(shipped, f.name), getattr(expected, f.name)
            if dataclasses.is_dataclass(a):
                for g in dataclasses.fields(a):
                    np.testing.assert_allclose(getattr(a, g.name), getattr(b, g.name), rtol=1e-12,
                                               err_msg=f"{expected.name}.{f.name}.{g.name}")
            elif isinstance(a, (int, float, list)):
                np.testing.assert_allclose(a, b, rtol=1e-12, err_msg=f"{expected.name}.{f.name}")
            else:
                assert a == b, f.name


def test_paper_derivation_rules():
    op, paper = derive_params.bruce_op_params(), derive_params.paper_params()
    ratio = 0.175 / 0.204949
    assert paper.thigh.com[2] == pytest.approx(op.thigh.com[2] * ratio)
    k = (0.839 / op.thigh.mass) * ratio**2
    np.testing.assert_allclose(paper.thigh.inertia, np.array(op.thigh.inertia) * k)
    assert paper.hip_origin == pytest.approx([0.029216, -0.075, -0.039765])
    # Body: a uniform 315 g box 100 x 150 x 291.5 mm.
    assert paper.body.inertia[0] == pytest.approx(0.315 / 12 * (0.15**2 + 0.2915**2))


def test_user_parameter_file_with_a_payload(tmp_path):
    text = (PARAMS_DIR / "paper.yaml").read_text().replace("mass: 0.315", "mass: 0.815")
    path = tmp_path / "mine.yaml"
    path.write_text(text)
    p = load_params(str(path))
    assert p.total_mass() == pytest.approx(3.567 + 0.5)


def test_bad_parameter_files_name_the_key(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("name: x\nthigh_lenght: 0.2\n")
    with pytest.raises(ValueError, match="thigh_lenght"):
        load_params(str(path))
    path.write_text("name: x\nbody: {mass: -1.0}\n")
    with pytest.raises(ValueError, match="body.mass"):
        load_params(str(path))
    path.write_text("name: x\nlimits: {knee: [0.3, -0.3]}\n")
    with pytest.raises(ValueError, match="limits.knee"):
        load_params(str(path))
    with pytest.raises(FileNotFoundError, match="no_such"):
        load_params("no_such_variant")


def test_sdf_carries_rotor_inertia_gear_ratio_and_contact_spheres():
    sdf = build_sdf(load_params("paper"))
    assert sdf.count("<drake:rotor_inertia>") == 10 and sdf.count("<drake:gear_ratio>") == 10
    for name in ("r_toe", "r_heel", "l_toe", "l_heel"):
        assert f'<collision name="{name}">' in sdf
    assert '<frame name="imu"' in sdf
    origins = joint_origins(load_params("paper"), "l")
    assert origins["hip_yaw"][1] == pytest.approx(0.075)
