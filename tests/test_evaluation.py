"""Behaviour figures (bruce_drake/evaluation.py) on synthetic trajectories."""

import numpy as np

from bruce_drake.evaluation import push_recovery, tracking
from bruce_drake.systems.pushes import Push


def test_push_recovery_figures():
    t = np.arange(0.0, 4.0, 0.01)
    com = np.zeros((len(t), 6))
    after = t >= 1.0
    tau = t[after] - 1.0
    com[after, 0] = 0.02 * tau * np.exp(-3.0 * tau)  # out and back, decaying
    com[after, 3] = 0.02 * (1 - 3.0 * tau) * np.exp(-3.0 * tau)
    (fig,) = push_recovery(t, com, [Push(time=1.0, duration=0.02, impulse=[0.3, 0, 0])])
    assert fig["recovered"]
    assert 0.0 < fig["recovery_time_s"] < 2.0
    assert fig["peak_com_speed_m_s"] == np.abs(com[:, 3]).max()
    # a CoM that stays away is not recovered
    com[after, 0] = 0.01
    (fig,) = push_recovery(t, com, [Push(time=1.0, duration=0.02, impulse=[0.3, 0, 0])])
    assert fig["recovered"] is False and fig["recovery_time_s"] is None
    # a run that ends inside the window does not say
    short = t < 2.5
    (fig,) = push_recovery(t[short], com[short], [Push(time=1.0, duration=0.02, impulse=[0.3, 0, 0])])
    assert fig["recovered"] is None


def test_tracking_phase_and_rms():
    t = np.arange(0.0, 6.0, 0.004)
    w = 2 * np.pi * 0.5
    ref = np.zeros((len(t), 3))
    ref[:, 1] = 0.02 * np.sin(w * t)
    com = np.zeros((len(t), 6))
    com[:, 1] = 0.02 * np.sin(w * (t - 0.05))  # 50 ms behind
    out = tracking(t, com, ref, 0.5, axis=1)
    assert abs(out["tracking_phase_lag_s"] - 0.05) < 1e-3
    assert abs(out["tracking_amplitude_ratio"] - 1.0) < 1e-6
    expected = 0.02 * np.sqrt(2) * np.sin(w * 0.05 / 2)  # RMS of the difference of two sinusoids
    assert abs(out["tracking_rms_error_m"][1] - expected) < 2e-4
