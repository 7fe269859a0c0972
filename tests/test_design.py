import math

import pytest

from bruce_drake.models import design


def test_pulley_min_radius():
    assert round(design.pulley_min_radius_m() * 1e3, 1) == 16.2
    assert round(design.pulley_min_radius_m(cable_radius_m=2.4e-3) * 1e3, 2) == 4.05
    assert design.PULLEY_RADIUS_USED_M > design.pulley_min_radius_m()


def test_ankle_bar_buckling():
    r = design.ankle_bar_min_radius_m()
    assert round(r * 1e3, 2) == 2.30
    # At r the Euler load equals the safety-factored bar load.
    inertia = math.pi * r**4 / 4
    euler_n = math.pi**2 * design.ANKLE_BAR_MODULUS_PA * inertia / design.ANKLE_BAR_LENGTH_M**2
    assert euler_n == pytest.approx(1.5 * 10.5 / 0.030)
    # The printed I = pi r^2 / 4 would give a meaningless 5.3 um.
    r_misprint = (4 * 1.5 * 10.5 / 0.030 * 0.1695**2 / (math.pi**3 * 69e9)) ** 0.5
    assert round(r_misprint * 1e6, 1) == 5.3
    # The stated 3 mm is the figure rounded up, not the formula's value.
    assert math.ceil(r * 1e3) == design.ANKLE_BAR_MIN_RADIUS_STATED_M * 1e3


def test_stiffness_and_rotation():
    assert round(design.hip_joint_stiffness_nm_per_rad()) == 10397
    k_c = design.cable_stiffness_n_per_m()
    assert k_c * design.PULLEY_RADIUS_USED_M**2 == pytest.approx(design.hip_joint_stiffness_nm_per_rad())
    assert round(math.degrees(design.worst_joint_rotation_rad()), 3) == 0.058


def test_false_contact_accelerations():
    toe = design.false_contact_acceleration_g(switch_force_n=design.TOE_SWITCH_FORCE_INFERRED_N)
    heel = design.false_contact_acceleration_g(switch_force_n=design.HEEL_SWITCH_FORCE_INFERRED_N)
    assert toe == pytest.approx(80.0)
    assert math.floor(heel) == 166  # 166.7, printed truncated
    for a in (80.0, 166.0):
        f = design.implied_switch_force_n(acceleration_g=a)
        assert design.false_contact_acceleration_g(switch_force_n=f) == pytest.approx(a)
    assert round(design.implied_switch_force_n(acceleration_g=80.0), 2) == 1.18
    assert round(design.implied_switch_force_n(acceleration_g=166.0), 2) == 2.44


def test_paper_design_figures():
    fig = design.paper_design_figures()
    assert round(fig["pulley_min_radius_m"] * 1e3, 1) == 16.2
    assert round(fig["pulley_min_radius_printed_rc_m"] * 1e3, 2) == 4.05
    assert fig["pulley_radius_used_m"] == 19e-3
    assert round(fig["ankle_bar_min_radius_m"] * 1e3, 2) == 2.30
    assert fig["ankle_bar_min_radius_stated_m"] == 3e-3
    assert round(fig["hip_joint_stiffness_nm_per_rad"]) == 10397
    assert round(math.degrees(fig["worst_joint_rotation_rad"]), 3) == 0.058
    assert fig["hip_joint_stiffness_if_rc_is_diameter_nm_per_rad"] == pytest.approx(10397 / 4, rel=1e-4)
    assert round(fig["toe_false_contact_accel_g"]) == 80
    assert math.floor(fig["heel_false_contact_accel_g"]) == 166
    assert all(math.isfinite(v) and v > 0 for v in fig.values())
