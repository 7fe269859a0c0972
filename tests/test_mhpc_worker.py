"""The MHPC's compute delay and its worker process (systems/mhpc_worker.py)."""

import os
import signal

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource, VectorLogSink
from pydrake.trajectories import PiecewisePolynomial

from bruce_drake import ports
from bruce_drake.config import ConfigError, loads_scenario
from bruce_drake.models.description import make_bruce_plant
from bruce_drake.models.joints import NUM_JOINTS
from bruce_drake.systems.mhpc import (
    DIAG,
    DIAGNOSTICS,
    STATUS_SOLVED,
    STATUS_WORKER_LOST,
    CentroidalReference,
    Mhpc,
    MhpcController,
)

PERIOD = 0.002  # 500 Hz
DELAY = 0.001


@pytest.fixture(scope="module")
def model():
    return make_bruce_plant("paper")


@pytest.fixture(scope="module")
def reference(model):
    source = CentroidalReference(model, Mhpc())
    return source.get_output_port().Eval(source.CreateDefaultContext())


def state(model, joint_velocity=0.0):
    v = model.make_v(np.zeros(3), np.zeros(3), np.full(NUM_JOINTS, joint_velocity))
    return np.concatenate([model.q_nominal, v])


def loop(model, reference, config, x_source, duration, log_period=0.0005):
    """The controller alone, on a state source; returns the command and
    diagnostics logs (sample times, values) and the controller."""
    builder = DiagramBuilder()
    ctrl = builder.AddSystem(MhpcController(model, config))
    ref = builder.AddSystem(ConstantVectorSource(reference))
    builder.Connect(ref.get_output_port(), ctrl.GetInputPort("reference"))
    src = builder.AddSystem(x_source)
    builder.Connect(src.get_output_port(), ctrl.GetInputPort("estimated_state"))
    cmd_log = builder.AddSystem(VectorLogSink(5 * NUM_JOINTS, log_period))
    builder.Connect(ctrl.GetOutputPort(ports.COMMAND), cmd_log.get_input_port())
    diag_log = builder.AddSystem(VectorLogSink(len(DIAGNOSTICS), log_period))
    builder.Connect(ctrl.GetOutputPort("diagnostics"), diag_log.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    ctx = simulator.get_context()
    c, d = cmd_log.FindLog(ctx), diag_log.FindLog(ctx)
    return c.sample_times(), c.data().T, d.data().T, ctrl


def step_source(model, t_step=0.004):
    """The state jumps (joint velocities 0 -> 0.5 rad/s) at t_step."""
    x0, x1 = state(model), state(model, 0.5)
    return TrajectorySource(PiecewisePolynomial.ZeroOrderHold([0.0, t_step, 1.0], np.column_stack([x0, x1, x1])))


@pytest.mark.parametrize("delay", [DELAY, PERIOD])
def test_command_is_applied_compute_delay_after_its_sample(model, reference, delay):
    """A tick samples at t and its command appears at t + compute_delay (a
    whole period: at the next sample instant); q_des leads q by
    compute_delay + period / 2 of the sampled velocity."""
    t_step = 0.004  # a sample instant (500 Hz)
    t, cmd, _, _ = loop(model, reference, Mhpc(compute_delay=delay), step_source(model, t_step), 0.0075)
    q_nominal = model.q_nominal_joints
    lead = cmd[:, ports.Q_DES] - q_nominal  # = lead time * sampled joint velocity
    # (A log at an event's instant sees the state before that event's update.)
    before = (t > t_step + 1e-9) & (t < t_step + delay + 1e-9)  # new state sampled, command not applied yet
    after = t > t_step + delay + 1e-9
    assert before.any() and after.any()
    np.testing.assert_allclose(lead[before], 0.0, atol=1e-12)
    np.testing.assert_allclose(lead[after], (delay + 0.5 * PERIOD) * 0.5, atol=1e-12)
    # without a delay the command changes at the sample itself
    t0, cmd0, _, _ = loop(model, reference, Mhpc(), step_source(model, t_step), 0.0075)
    at = t0 > t_step + 1e-9
    np.testing.assert_allclose(cmd0[at][:, ports.Q_DES] - q_nominal, 0.5 * PERIOD * 0.5, atol=1e-12)


@pytest.mark.parametrize("delay", [DELAY, PERIOD])
def test_worker_gives_the_in_process_commands(model, reference, delay):
    """The same ticks solved in the worker process and in-process (same
    delay) give the same commands, bit for bit up to round-off."""
    x = step_source(model)
    cfg = dict(compute_delay=delay)
    _, local, local_diag, _ = loop(model, reference, Mhpc(**cfg), x, 0.03)
    _, remote, remote_diag, ctrl = loop(model, reference, Mhpc(worker_process=True, **cfg), step_source(model), 0.03)
    try:
        assert ctrl.worker is not None and ctrl.worker.alive
        assert np.all(remote_diag[:, DIAG["status"]] == STATUS_SOLVED)
        assert np.abs(remote[:, ports.TAU_FF]).max() > 0.1
        np.testing.assert_allclose(remote, local, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(remote_diag[:, DIAG["iterations"]], local_diag[:, DIAG["iterations"]])
    finally:
        ctrl.close()


def _controller_in_simulator(model, reference, config):
    builder = DiagramBuilder()
    ctrl = builder.AddSystem(MhpcController(model, config))
    ref = builder.AddSystem(ConstantVectorSource(reference))
    src = builder.AddSystem(ConstantVectorSource(state(model)))
    builder.Connect(ref.get_output_port(), ctrl.GetInputPort("reference"))
    builder.Connect(src.get_output_port(), ctrl.GetInputPort("estimated_state"))
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    return simulator, ctrl


def _outputs(simulator, ctrl):
    c = ctrl.GetMyContextFromRoot(simulator.get_context())
    return ctrl.GetOutputPort(ports.COMMAND).Eval(c).copy(), ctrl.GetOutputPort("diagnostics").Eval(c).copy()


@pytest.mark.parametrize("how", ["killed", "hung"])
def test_lost_worker_gives_the_fallback(model, reference, how):
    """A worker that dies, or stops answering within worker_timeout, is a
    failed tick: flagged (status 3), counted, the previous command held once,
    then damping toward the nominal posture; never a NaN."""
    simulator, ctrl = _controller_in_simulator(
        model, reference, Mhpc(compute_delay=DELAY, worker_process=True, worker_timeout=0.5))
    try:
        simulator.AdvanceTo(0.01)
        good, diag = _outputs(simulator, ctrl)
        assert diag[DIAG["status"]] == STATUS_SOLVED and diag[DIAG["fallback_count"]] == 0
        pid = ctrl.worker.process.pid
        if how == "killed":
            os.kill(pid, signal.SIGKILL)
            ctrl.worker.process.wait(timeout=10)
        else:
            os.kill(pid, signal.SIGSTOP)  # alive but silent: the timeout must catch it
        simulator.AdvanceTo(0.01 + PERIOD)  # one more tick: previous command held
        held, diag = _outputs(simulator, ctrl)
        assert diag[DIAG["status"]] == STATUS_WORKER_LOST and diag[DIAG["fallback"]] == 1
        np.testing.assert_array_equal(held, good)
        simulator.AdvanceTo(0.02)
        damped, diag = _outputs(simulator, ctrl)
        assert diag[DIAG["status"]] == STATUS_WORKER_LOST and diag[DIAG["fallback_count"]] >= 2
        assert np.all(np.isfinite(damped))
        np.testing.assert_array_equal(damped[ports.TAU_FF], 0.0)
        np.testing.assert_allclose(damped[ports.Q_DES], model.q_nominal_joints)
        assert not ctrl.worker.alive
        assert ctrl.worker.process.poll() is not None  # a hung worker is killed, not left behind
    finally:
        ctrl.close()


def test_delay_and_worker_keys_are_checked():
    for text, key in (("controller: !Mhpc {compute_delay: 0.0025}", "controller.compute_delay"),
                      ("controller: !Mhpc {compute_delay: -0.001}", "controller.compute_delay"),
                      ("controller: !Mhpc {worker_process: true}", "controller.worker_process"),
                      ("controller: !Mhpc {compute_delay: 0.001, worker_timeout: 0}", "controller.worker_timeout")):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            loads_scenario(text)
    with pytest.raises(ValueError, match="compute_delay"):
        MhpcController(make_bruce_plant("paper"), Mhpc(rate_hz=1000.0, compute_delay=0.0015))


def test_worker_that_raises_is_reported(model, reference):
    """An exception in the worker (here: building a QP from a bad config)
    comes back as WorkerLost with the worker's traceback, and the worker is
    gone for good."""
    from bruce_drake.systems.mhpc_worker import MhpcWorker, WorkerLost

    worker = MhpcWorker(model.params, Mhpc(horizon_steps=1))
    try:
        with pytest.raises(WorkerLost, match="horizon_steps must be >= 2"):
            worker.submit(state(model), reference, np.zeros(0))
        assert not worker.alive
        with pytest.raises(WorkerLost):
            worker.submit(state(model), reference, np.zeros(0))
        assert worker.process.wait(timeout=10) is not None
    finally:
        worker.close()


def test_reinitialized_simulation_keeps_working(model, reference):
    """Initializing the simulation again with a tick in the worker (as a
    new run on the same diagram does) drops that tick and goes on."""
    simulator, ctrl = _controller_in_simulator(model, reference, Mhpc(compute_delay=PERIOD, worker_process=True))
    try:
        simulator.AdvanceTo(0.005)  # a tick is in flight now (sampled at 4 ms, due at 6 ms)
        simulator.get_mutable_context().SetTime(0.0)
        simulator.Initialize()
        simulator.AdvanceTo(0.01)
        cmd, diag = _outputs(simulator, ctrl)
        assert diag[DIAG["status"]] == STATUS_SOLVED and diag[DIAG["fallback_count"]] == 0
        assert np.all(np.isfinite(cmd)) and ctrl.worker.alive
    finally:
        ctrl.close()


def test_worker_ignores_modules_in_the_users_directory(model, reference, tmp_path, monkeypatch):
    """A script of the user's named like a standard-library module, in the
    directory bruce-drake runs from, is not imported into the worker: the
    worker solves, within its usual time, and stops when closed."""
    from bruce_drake.systems.mhpc_worker import MhpcWorker

    marker = tmp_path / "imported"
    for name in ("bisect", "random", "queue"):
        (tmp_path / f"{name}.py").write_text(f"open({str(marker)!r}, 'a').write('{name}\\n')\n"
                                             "raise SystemExit('shadowing module imported')\n")
    monkeypatch.chdir(tmp_path)
    nw = MhpcController(model, Mhpc()).qp.warm_size
    worker = MhpcWorker(model.params, Mhpc(), timeout=30.0, startup_timeout=60.0, warm_size=nw)
    try:
        worker.submit(state(model), reference, np.zeros(nw))
        solution = worker.result()
        assert worker.alive and np.all(np.isfinite(solution))
    finally:
        worker.close()
    assert worker.process.wait(timeout=10) is not None
    assert not marker.exists(), marker.read_text()
