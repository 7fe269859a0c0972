"""What a run directory says about the state estimator: summary figures and
a plot of estimated against true base orientation, velocity and position.

Used by :mod:`bruce_drake.run` when the station logged the estimator's
outputs; figures need the simulation's ground truth.
"""

import numpy as np

from bruce_drake import ports
from bruce_drake.models.joints import CONTACT_NAMES
from bruce_drake.plotting import pyplot, save_figure
from bruce_drake.systems.estimator import estimation_figures


def _aligned(logs, a: str, b: str):
    """Samples of two loggers at their common times (they share a period)."""
    ta, tb = logs[a].sample_times(), logs[b].sample_times()
    n = min(len(ta), len(tb))
    return ta[:n], logs[a].data().T[:n], logs[b].data().T[:n]


def summarize(logs: dict, model) -> dict:
    """The estimator's figures (empty without ground truth or estimator logs)."""
    if ports.TRUE_STATE not in logs or "estimated_state" not in logs:
        return {}
    t, true, est = _aligned(logs, ports.TRUE_STATE, "estimated_state")
    health = logs["health"].data().T[: len(t)] if "health" in logs else None
    return estimation_figures(t, true, est, model, health)


def _rpy_deg(q_wxyz: np.ndarray) -> np.ndarray:
    w, x, y, z = (q_wxyz / np.linalg.norm(q_wxyz, axis=1, keepdims=True)).T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.degrees(np.column_stack([roll, pitch, yaw]))


def save_plots(logs: dict, model, out, title: str) -> list[str]:
    """estimator.png: base orientation (roll, pitch, yaw), velocity and
    position, estimated (dashed) against true; the contacts the filter used."""
    if ports.TRUE_STATE not in logs or "estimated_state" not in logs:
        return []
    plt = pyplot()

    t, true, est = _aligned(logs, ports.TRUE_STATE, "estimated_state")
    qs, nq, vs = model.base_q_start, model.plant.num_positions(), model.base_v_start
    rows = [
        ("orientation [deg]", ("roll", "pitch", "yaw"), _rpy_deg(true[:, qs : qs + 4]), _rpy_deg(est[:, qs : qs + 4])),
        ("base velocity [m/s]", "xyz", true[:, nq + vs + 3 : nq + vs + 6], est[:, nq + vs + 3 : nq + vs + 6]),
        ("base position - start [mm]", "xyz", 1e3 * (true[:, qs + 4 : qs + 7] - true[0, qs + 4 : qs + 7]),
         1e3 * (est[:, qs + 4 : qs + 7] - true[0, qs + 4 : qs + 7])),
    ]
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(9, 10))
    for ax, (label, names, a, b) in zip(axes, rows):
        for i, name in enumerate(names):
            line, = ax.plot(t, a[:, i], label=f"{name} true")
            ax.plot(t, b[:, i], "--", color=line.get_color(), label=f"{name} estimated")
        ax.set_ylabel(label)
        ax.grid(True)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    if "contact_state" in logs:
        c = logs["contact_state"]
        for i, name in enumerate(CONTACT_NAMES):
            axes[3].step(c.sample_times(), c.data()[i] + 1.2 * i, where="post", label=name)
        axes[3].set_yticks([1.2 * i + 0.5 for i in range(4)], CONTACT_NAMES)
        axes[3].set_ylabel("contacts used")
    axes[3].set_xlabel("time [s]")
    save_figure(fig, out / "estimator.png", f"{title}: state estimate (dashed) against ground truth")
    return ["estimator.png"]
