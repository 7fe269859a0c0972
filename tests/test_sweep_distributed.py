"""A real sweep (short standing simulations) through an existing Dask
cluster: a ``dask scheduler`` and two ``dask worker`` processes on the
loopback, started here and stopped by their pids; the table equals the
one of a local run."""

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bruce_drake.cli import main
from bruce_drake.sweep.report import read_table

pytestmark = pytest.mark.slow

BASE = """\
name: short_stand
robot: !Sim
  model: {params: paper}
controller: !Impedance {kp: 40.0, kd: 0.8}
duration: 0.3
initial_state: {drop_height: 0.005}
"""
SWEEP = """\
name: short
scenario: base.yaml
grid:
  - {key: robot.friction, values: [0.6, 0.9]}
  - {key: controller.kp, values: [30.0, 40.0]}
pass_figures: [not fell]
"""
# Figures of the machine, not of the sample.
TIMING = {"sample_time_s", "process_time_s", "cached", "wall_time_s", "realtime_factor"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dask_command() -> list[str]:
    exe = Path(sys.executable).with_name("dask")
    return [str(exe)] if exe.exists() else [shutil.which("dask") or "dask"]


def stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=15)


@pytest.fixture
def cluster(tmp_path):
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = open(tmp_path / "dask.log", "w")
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    processes = [subprocess.Popen([*dask_command(), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                   "--no-dashboard"], stdout=log, stderr=log, env=env)]
    try:
        for _ in range(2):
            processes.append(subprocess.Popen([*dask_command(), "worker", address, "--nthreads", "1", "--no-nanny",
                                               "--no-dashboard", "--host", "127.0.0.1"],
                                              stdout=log, stderr=log, env=env))
        from distributed import Client

        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in reversed(processes):
            stop(p)
        log.close()


def _rows(path: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMING} for row in read_table(path)]


def test_scheduler_run_gives_the_local_table(tmp_path, cluster):
    (tmp_path / "base.yaml").write_text(BASE)
    (tmp_path / "sweep.yaml").write_text(SWEEP)
    t0 = time.perf_counter()
    assert main(["sweep", str(tmp_path / "sweep.yaml"), "--out", str(tmp_path / "remote"), "--scheduler", cluster,
                 "--quiet"]) == 0
    assert main(["sweep", str(tmp_path / "sweep.yaml"), "--out", str(tmp_path / "local"), "--workers", "2",
                 "--quiet"]) == 0
    assert time.perf_counter() - t0 < 120
    remote, local = _rows(tmp_path / "remote" / "results.parquet"), _rows(tmp_path / "local" / "results.parquet")
    assert len(remote) == 4 and all(r["status"] == "ok" for r in remote)
    assert remote == local
    assert {r["robot.friction"] for r in remote} == {0.6, 0.9}
    assert all(isinstance(r["max_tilt_deg"], float) for r in remote)


def test_record_failed_writes_a_run_directory_for_the_samples_that_did_not_pass(tmp_path):
    (tmp_path / "base.yaml").write_text(BASE)
    # 'fell' as the pass figure: a robot that stands does not pass, so it is recorded.
    (tmp_path / "sweep.yaml").write_text(SWEEP.replace("[0.6, 0.9]", "[0.8]").replace("[30.0, 40.0]", "[40.0]")
                                         .replace("[not fell]", "[fell]"))
    assert main(["sweep", str(tmp_path / "sweep.yaml"), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--record", "failed", "--quiet"]) == 0
    runs = list((tmp_path / "out" / "runs").iterdir())
    assert len(runs) == 1 and (runs[0] / "summary.json").is_file() and (runs[0] / "recording.html").is_file()
    assert f"runs/{runs[0].name}/index.html" in (tmp_path / "out" / "index.html").read_text()
