import numpy as np
import pytest

from bruce_drake.models.joints import joint_index
from bruce_drake.models.params import load_params
from bruce_drake.models.transmission import Transmission, ankle_range, ankle_within_range

PARAMS = load_params("paper")
PEAK = PARAMS.motor_torque_peak
CONTINUOUS = PARAMS.motor_torque_continuous
RNG = np.random.default_rng(0)


@pytest.fixture
def tr():
    return Transmission()


def _tau(**named):
    """Joint torque vector from joint names, e.g. _tau(r_hip_pitch=3.0)."""
    tau = np.zeros(10)
    for name, value in named.items():
        tau[joint_index(name)] = value
    return tau


def _feasible(tr, tau, limit=PEAK):
    A, lb, ub = tr.torque_constraint(limit)
    y = A @ tau
    return bool(np.all(lb <= y) and np.all(y <= ub))


def test_motor_torques_are_the_papers():
    # Koala BEAR stall torque at the output: 10.5 N m for 1.5 s, 3.5 N m for 15 s (paper Table II).
    for variant in ("paper", "bruce_op"):
        params = load_params(variant)
        assert (params.motor_torque_peak, params.motor_torque_continuous) == (10.5, 3.5)


def test_maps_match_facts_section_3(tr):
    q = RNG.uniform(-1, 1, 10)
    p = tr.joint_to_motor_position(q)
    for leg, s in ((0, 1.0), (5, -1.0)):
        yaw, roll, pitch, knee, ankle = q[leg : leg + 5]
        expected = [np.pi / 2 - yaw, pitch - roll, -pitch - roll, -s * knee, s * (knee + ankle)]
        np.testing.assert_allclose(p[leg : leg + 5], expected, atol=1e-15)
    np.testing.assert_allclose(tr.M_inv_T @ tr.M.T, np.eye(10), atol=1e-15)


@pytest.mark.parametrize("batch", [False, True])
def test_round_trips(tr, batch):
    shape = (7, 10) if batch else (10,)
    x = RNG.uniform(-3, 3, shape)
    np.testing.assert_allclose(tr.motor_to_joint_position(tr.joint_to_motor_position(x)), x, atol=1e-12)
    np.testing.assert_allclose(tr.joint_to_motor_position(tr.motor_to_joint_position(x)), x, atol=1e-12)
    np.testing.assert_allclose(tr.motor_to_joint_velocity(tr.joint_to_motor_velocity(x)), x, atol=1e-12)
    np.testing.assert_allclose(tr.joint_to_motor_velocity(tr.motor_to_joint_velocity(x)), x, atol=1e-12)
    np.testing.assert_allclose(tr.motor_to_joint_torque(tr.joint_to_motor_torque(x)), x, atol=1e-12)
    np.testing.assert_allclose(tr.joint_to_motor_torque(tr.motor_to_joint_torque(x)), x, atol=1e-12)
    assert tr.joint_to_motor_position(x).shape == shape


def test_batch_matches_single(tr):
    x = RNG.uniform(-3, 3, (4, 10))
    batch = tr.joint_to_motor_torque(x)
    for i in range(4):
        np.testing.assert_allclose(batch[i], tr.joint_to_motor_torque(x[i]), atol=0)


def test_power_balance(tr):
    for _ in range(20):
        qd = RNG.normal(size=10)
        tau_j = RNG.normal(size=10)
        pd = tr.joint_to_motor_velocity(qd)
        tau_m = tr.joint_to_motor_torque(tau_j)
        assert np.dot(tau_m, pd) == pytest.approx(np.dot(tau_j, qd), abs=1e-12)


@pytest.mark.parametrize("side", ["r", "l"])
def test_pure_hip_pitch_reaches_21_nm(tr, side):
    assert _feasible(tr, _tau(**{f"{side}_hip_pitch": 21.0}))
    assert _feasible(tr, _tau(**{f"{side}_hip_pitch": -21.0}))
    assert not _feasible(tr, _tau(**{f"{side}_hip_pitch": 21.0 + 1e-9}))
    assert not _feasible(tr, _tau(**{f"{side}_hip_pitch": -21.0 - 1e-9}))


def test_max_joint_torque(tr):
    per_leg = [PEAK, 2 * PEAK, 2 * PEAK, PEAK, PEAK]
    np.testing.assert_allclose(tr.max_joint_torque(PEAK), per_leg * 2)
    np.testing.assert_allclose(tr.max_joint_torque(CONTINUOUS), [x / 3 for x in per_leg] * 2)
    # Per-motor limits: a weaker hip yaw servo only lowers the yaw bound.
    lim = np.full(10, PEAK)
    lim[[0, 5]] = 2.0
    assert tr.max_joint_torque(lim)[joint_index("r_hip_yaw")] == 2.0
    assert tr.max_joint_torque(lim)[joint_index("l_hip_pitch")] == 21.0


@pytest.mark.parametrize("side", ["r", "l"])
def test_hip_roll_pitch_diamond(tr, side):
    for _ in range(200):
        roll, pitch = RNG.uniform(-25, 25, 2)
        tau = _tau(**{f"{side}_hip_roll": roll, f"{side}_hip_pitch": pitch})
        inside = abs(roll) + abs(pitch) <= 2 * PEAK
        assert _feasible(tr, tau) == inside
    # Corners and edges of the diamond are feasible exactly.
    for roll, pitch in ((10.5, 10.5), (-10.5, 10.5), (21.0, 0.0), (5.0, -16.0)):
        assert _feasible(tr, _tau(**{f"{side}_hip_roll": roll, f"{side}_hip_pitch": pitch}))


@pytest.mark.parametrize("side", ["r", "l"])
def test_knee_ankle_constraint(tr, side):
    # Same joint-space constraint on both legs: |tau_ankle| <= 10.5 and
    # |tau_knee - tau_ankle| <= 10.5.
    for _ in range(200):
        knee, ankle = RNG.uniform(-22, 22, 2)
        tau = _tau(**{f"{side}_knee": knee, f"{side}_ankle": ankle})
        inside = abs(ankle) <= PEAK and abs(knee - ankle) <= PEAK
        assert _feasible(tr, tau) == inside
    # Knee 21 Nm is possible only with the ankle helping at 10.5 Nm.
    assert _feasible(tr, _tau(**{f"{side}_knee": 21.0, f"{side}_ankle": 10.5}))
    assert not _feasible(tr, _tau(**{f"{side}_knee": 21.0, f"{side}_ankle": 0.0}))


def test_left_knee_ankle_motor_signs_flip(tr):
    # The motor torques of the left knee/ankle motors are the negatives of the
    # right ones for the same joint torques; the joint constraint is unchanged.
    tau = _tau(r_knee=3.0, r_ankle=1.0, l_knee=3.0, l_ankle=1.0)
    tau_m = tr.joint_to_motor_torque(tau)
    np.testing.assert_allclose(tau_m[3:5], [-2.0, 1.0])  # right: [ankle-knee, ankle]
    np.testing.assert_allclose(tau_m[8:10], [2.0, -1.0])  # left: [knee-ankle, -ankle]


def test_saturate(tr):
    for _ in range(100):
        tau = RNG.uniform(-40, 40, 10)
        sat = tr.saturate_joint_torque(tau, PEAK)
        assert np.all(np.abs(tr.joint_to_motor_torque(sat)) <= PEAK + 1e-12)
    feasible = tr.motor_to_joint_torque(RNG.uniform(-PEAK, PEAK, 10))
    assert np.array_equal(tr.saturate_joint_torque(feasible, PEAK), feasible)
    batch = np.stack([feasible, 5 * feasible + 50])
    out = tr.saturate_joint_torque(batch, PEAK)
    assert np.array_equal(out[0], feasible)
    assert np.all(np.abs(tr.joint_to_motor_torque(out[1])) <= PEAK + 1e-12)


def test_saturate_pitch_only(tr):
    sat = tr.saturate_joint_torque(_tau(r_hip_pitch=30.0), PEAK)
    np.testing.assert_allclose(sat, _tau(r_hip_pitch=21.0), atol=1e-12)


def test_homing_offsets_shift_p_and_round_trip():
    offsets = RNG.uniform(-0.2, 0.2, 10)
    nominal, homed = Transmission(), Transmission(homing_offsets=offsets)
    q = RNG.uniform(-1, 1, 10)
    np.testing.assert_allclose(homed.joint_to_motor_position(q) - nominal.joint_to_motor_position(q), offsets, atol=1e-15)
    np.testing.assert_allclose(homed.motor_to_joint_position(homed.joint_to_motor_position(q)), q, atol=1e-12)
    # Velocities and torques do not see offsets.
    np.testing.assert_array_equal(homed.joint_to_motor_velocity(q), nominal.joint_to_motor_velocity(q))


@pytest.mark.parametrize(
    "bad",
    [np.zeros(9), np.zeros(11), np.zeros((2, 9)), np.zeros((2, 2, 10)), np.array(1.0), [np.nan] + [0.0] * 9, [np.inf] + [0.0] * 9],
)
def test_bad_input_raises(tr, bad):
    for f in (
        tr.joint_to_motor_position,
        tr.motor_to_joint_position,
        tr.joint_to_motor_velocity,
        tr.motor_to_joint_velocity,
        tr.joint_to_motor_torque,
        tr.motor_to_joint_torque,
        lambda tau: tr.saturate_joint_torque(tau, PEAK),
    ):
        with pytest.raises(ValueError):
            f(bad)


def test_bad_limits_and_offsets_raise(tr):
    for bad in (0.0, -1.0, np.nan, np.ones(3)):
        with pytest.raises(ValueError):
            tr.torque_constraint(bad)
        with pytest.raises(ValueError):
            tr.max_joint_torque(bad)
    with pytest.raises(ValueError):
        Transmission(homing_offsets=np.zeros(3))
    with pytest.raises(ValueError):
        Transmission(homing_offsets=np.zeros((2, 10)))


# Paper Table III, paper convention [deg]: knee, ankle min, ankle max.
TABLE3 = [(-30, -25, 77), (0, -60, 72), (30, -58, 50), (60, -58, 28), (90, -58, -3), (120, -58, -32)]


@pytest.mark.parametrize("knee_p, amin_p, amax_p", TABLE3)
def test_table3_points(knee_p, amin_p, amax_p):
    lo, hi = ankle_range(np.deg2rad(-knee_p))
    assert np.rad2deg(lo) == pytest.approx(-amax_p, abs=1e-12)
    assert np.rad2deg(hi) == pytest.approx(-amin_p, abs=1e-12)


def test_ankle_range_interpolates_and_clamps():
    # Midway between paper knee 30 and 60 deg: ankle max_paper 39, min_paper -58.
    lo, hi = ankle_range(np.deg2rad(-45.0))
    assert np.rad2deg(lo) == pytest.approx(-39.0)
    assert np.rad2deg(hi) == pytest.approx(58.0)
    assert ankle_range(np.deg2rad(-170.0)) == ankle_range(np.deg2rad(-120.0))
    assert ankle_range(np.deg2rad(60.0)) == ankle_range(np.deg2rad(30.0))
    lo, hi = ankle_range(np.deg2rad([-45.0, 0.0]))
    assert lo.shape == hi.shape == (2,)


def test_standing_pose_within_ankle_range():
    # bruce_facts.md section 2 standing pose: knee -0.7193, ankle 0.2459 rad.
    assert ankle_within_range(-0.7193, 0.2459)
    assert not ankle_within_range(0.0, np.deg2rad(61.0))
    assert ankle_within_range(0.0, np.deg2rad(61.0), tol_rad=np.deg2rad(2.0))
    np.testing.assert_array_equal(ankle_within_range([0.0, 0.0], [0.0, 2.0]), [True, False])


def test_ankle_range_rejects_nan():
    with pytest.raises(ValueError):
        ankle_range(np.nan)
    with pytest.raises(ValueError):
        ankle_within_range(0.0, np.nan)
