"""robot.faults on the estimator in the closed loop: the MHPC standing, one
sensor fault from 1 s. Each fault is flagged in health within its bound, the
estimate stays within its bound of the truth, and the MHPC either stays up
or goes to its damping fallback on a health flag it cannot work with (never
acting on a diverged state, never a NaN)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from bruce_drake.config import loads_scenario
from bruce_drake.station import build_station
from bruce_drake.systems.estimator import FLAG, NX, estimation_figures
from bruce_drake.systems.mhpc import DIAG, STATUS_UNHEALTHY

START, DURATION = 1.0, 3.5
ALL = ("r_toe", "r_heel", "l_toe", "l_heel")

# fault -> (flags expected, s after the start to raise them (None: not
# observable standing), orientation error bound [deg], position error bound [m])
CASES = {
    "switch_open all": ("{kind: switch_open}", [f"stuck_open_{n}" for n in ALL], 0.15, 0.5, 0.01),
    "switch_closed all": ("{kind: switch_closed}", [], None, 0.5, 0.01),
    "switch_open r_foot": ("{kind: switch_open, contacts: [r_toe, r_heel]}",
                           ["stuck_open_r_toe", "stuck_open_r_heel"], 2.1, 0.5, 0.01),
    "switch_closed r_foot": ("{kind: switch_closed, contacts: [r_toe, r_heel]}", [], None, 0.5, 0.01),
    "switch_chatter r_toe": ("{kind: switch_chatter, contacts: [r_toe], period: 0.02}", ["chatter_r_toe"],
                             0.3, 0.5, 0.01),
    "imu_frozen": ("{kind: imu_frozen}", ["imu_frozen"], 0.15, 0.5, 0.01),
    "imu_saturated": ("{kind: imu_saturated}", ["imu_out_of_range"], 0.01, 0.5, 0.01),
    "encoder_frozen r_knee": ("{kind: encoder_frozen, joint: r_knee}", ["joint_frozen"], 0.1, 1.0, 0.02),
    "encoder_jump r_knee": ("{kind: encoder_jump, joint: r_knee, jump_rad: 0.1}", ["joint_jump"], 0.01, 0.5, 0.01),
}


def run(fault: str, estimator: str = "{}"):
    text = (f"name: fault\nduration: {DURATION}\noutputs: {{recording: false}}\ncontroller: !Mhpc {{}}\n"
            f"estimator: {estimator}\n"
            "robot: !Sim\n  imu: {accel_noise_std: 0.1, gyro_noise_std: 0.01, accel_bias: [0.08, -0.06, 0.10], "
            "gyro_bias: [0.005, -0.004, 0.003]}\n  encoder: {resolution_rad: 0.000383495}\n"
            f"  faults: [{fault[:-1]}, start_time: {START}}}]\n")
    station = build_station(loads_scenario(text))
    simulator = Simulator(station.diagram)
    context = simulator.get_mutable_context()
    station.robot.set_standing_state(station.robot.GetMyMutableContextFromRoot(context), 0.0)
    simulator.AdvanceTo(DURATION)
    logs = {k: v.FindLog(context) for k, v in station.loggers.items()}
    station.close()
    return station, logs


def first_raised(logs, flag):
    t, h = logs["health"].sample_times(), logs["health"].data().T
    raised = np.flatnonzero((h[:, NX + FLAG[flag]] > 0.5) & (t >= START))
    return t[raised[0]] - START if len(raised) else None


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_fault_is_flagged_and_the_estimate_bounded(case):
    fault, flags, within, ori_bound, pos_bound = CASES[case]
    station, logs = run(fault)
    m = station.controller_model
    t = logs["health"].sample_times()
    true, est = logs["true_state"].data().T, logs["estimated_state"].data().T
    assert np.all(np.isfinite(est)) and np.all(np.isfinite(logs["command"].data()))
    for flag in flags:
        delay = first_raised(logs, flag)
        assert delay is not None and delay <= within, (flag, delay)
    f = estimation_figures(t, true, est, m)
    assert f["estimator_orientation_error_max_deg"] <= ori_bound
    qs = m.base_q_start
    assert np.linalg.norm(est[:, qs + 4 : qs + 7] - true[:, qs + 4 : qs + 7], axis=1).max() <= pos_bound
    diag = logs["diagnostics"].data().T
    unhealthy = diag[:, DIAG["status"]] == STATUS_UNHEALTHY
    if not unhealthy.any():  # stayed on the MHPC: it stood
        assert true[-1, qs + 6] > 0.9 * true[0, qs + 6]


@pytest.mark.slow
def test_mhpc_goes_to_damping_on_a_flag_it_cannot_work_with():
    """All switches dead with the estimator's fast stuck-open check off (as
    before it): no contact is used, no_contact is raised after 0.5 s, and
    the MHPC goes to its damping fallback (status 4) from the next tick on,
    before the IMU-only estimate has diverged; never a NaN."""
    station, logs = run("{kind: switch_open}", estimator="{all_open_s: 100.0}")
    delay = first_raised(logs, "no_contact")
    assert delay is not None and delay <= 0.51
    diag, td = logs["diagnostics"].data().T, logs["diagnostics"].sample_times()
    assert np.all(np.isfinite(logs["command"].data()))
    stopped = td >= START + delay + 0.004
    assert np.all(diag[stopped, DIAG["status"]] == STATUS_UNHEALTHY)
    assert np.all(diag[stopped, DIAG["health_flag"]] == FLAG["no_contact"] + 1)
    assert not np.any(diag[td < START, DIAG["status"]] == STATUS_UNHEALTHY)
    cmd, tc = logs["command"].data().T, logs["command"].sample_times()
    from bruce_drake import ports

    after = cmd[tc >= START + delay + 0.004]
    np.testing.assert_array_equal(after[:, ports.TAU_FF], 0.0)  # damping: no feed-forward
