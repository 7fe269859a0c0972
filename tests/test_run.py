"""Whole-diagram runs: the stand scenario, the run directory, the CLI."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from bruce_drake import cli, ports
from bruce_drake.config import load_scenario
from bruce_drake.run import run_scenario
from bruce_drake.station import build_station

EXAMPLES = sorted((Path(__file__).parent.parent / "examples").glob("*.yaml"))


@pytest.fixture(scope="module")
def stand_run(tmp_path_factory, meshcat):
    out = tmp_path_factory.mktemp("stand")
    scenario = load_scenario("examples/stand.yaml", ["duration=2.0"])
    summary = run_scenario(scenario, out, meshcat=meshcat, progress=False)
    return out, summary


def test_stand_does_not_fall(stand_run):
    _, summary = stand_run
    assert summary["fell"] is False
    assert summary["max_tilt_deg"] < 5.0
    assert summary["com_max_horizontal_deviation_m"] < 0.005


def test_summary_fields_exist_and_are_finite(stand_run):
    out, summary = stand_run
    written = json.loads((out / "summary.json").read_text())
    assert written["controller"] == "impedance"
    for key in ("duration_s", "realtime_factor", "com_max_deviation_m", "max_tilt_deg", "min_base_height_m"):
        assert math.isfinite(written[key]), key
    assert written["duration_s"] == pytest.approx(2.0)
    assert isinstance(written["fell"], bool)


def test_recording_is_a_self_contained_meshcat_page(stand_run):
    out, _ = stand_run
    html = (out / "recording.html").read_text()
    assert "MeshCat.Viewer" in html  # the viewer itself is inlined
    assert "animation" in html  # and the recorded animation
    assert "<script src=\"http" not in html  # no network needed to open it
    assert len(html) > 1_000_000


def test_log_and_plots(stand_run):
    out, _ = stand_run
    log = np.load(out / "log.npz")
    for name in (ports.TRUE_STATE, ports.TRUE_COM, ports.COMMAND, ports.JOINT_STATE, ports.IMU, ports.CONTACTS,
                 ports.APPLIED_TORQUE, ports.TRUE_CONTACT_FORCES):
        assert log[name].shape[0] == log[f"t_{name}"].shape[0] > 100, name
    assert log[ports.TRUE_STATE].shape[1] == 33
    for png in ("com.png", "torques.png", "contact_forces.png"):
        assert (out / png).stat().st_size > 10_000
    assert (out / "scenario.yaml").exists()


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_every_example_builds(path):
    scenario = load_scenario(path)
    station = build_station(scenario, log=False)
    assert station.diagram.HasInputPort(ports.COMMAND) is False  # closed loop: nothing left open
    station.diagram.CreateDefaultContext()


def test_damping_controller_lets_the_robot_sink(tmp_path):
    scenario = load_scenario("examples/stand.yaml", ["duration=1.0", "outputs.recording=false",
                                                     "outputs.plots=false"])
    from bruce_drake.config import Damping

    scenario.controller = Damping(kd=0.3)
    summary = run_scenario(scenario, None, progress=False)
    assert summary["fell"] is True  # no stiffness: it cannot hold its weight


def test_cli_show_config_and_errors(capsys, tmp_path):
    assert cli.main(["show-config", "examples/stand.yaml", "--set", "robot.friction=0.5"]) == 0
    out = capsys.readouterr().out
    assert "friction: 0.5" in out
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: !Sim {frction: 1}\n")
    assert cli.main(["run", str(bad)]) == 2
    assert "robot.frction" in capsys.readouterr().err
    assert cli.main(["show-config", "examples/stand.yaml", "--set", "robot.nope=1"]) == 2


def test_cli_run_writes_the_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    code = cli.main(["run", "examples/stand.yaml", "--duration", "0.3", "--out", str(out), "--quiet",
                     "--set", "outputs.recording=false"])
    assert code == 0
    assert (out / "summary.json").exists() and (out / "log.npz").exists()
    assert "summary:" in capsys.readouterr().out


def _chromium():
    import shutil

    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


@pytest.mark.skipif(_chromium() is None, reason="no Chromium on this machine (.ci/run installs it)")
def test_recording_renders_in_a_real_browser(stand_run, tmp_path):
    import subprocess

    out, _ = stand_run
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
           "--virtual-time-budget=5000", "--dump-dom", (out / "recording.html").resolve().as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    assert 'data-engine="three.js' in dom  # the viewer started and made its WebGL canvas, offline
    assert "Animations" in dom  # the recorded animation has its player controls


@pytest.mark.parametrize("example, mhpc", [("push_recovery", "controller"), ("walk_closed", "controller"),
                                           ("jump", "landing_mhpc")])
def test_every_mhpc_reads_the_estimators_health(example, mhpc):
    """On the estimator, every MHPC reads its health (and falls back to
    damping on a flag it cannot work with); on ground truth there is none."""
    def health_source(scenario):
        station = build_station(scenario, log=False)
        station.close()  # a worker process, if any: only the wiring is looked at
        for (dst, i), (src, o) in station.diagram.connection_map().items():
            if dst.get_name() == mhpc and dst.get_input_port(i).get_name() == "health":
                return src.get_name(), src.get_output_port(o).get_name()
        return None

    overrides = ["outputs.recording=false"]
    assert health_source(load_scenario(f"examples/{example}.yaml", overrides)) == ("estimator", "health")
    truth = load_scenario(f"examples/{example}.yaml", [*overrides, "state_source=ground_truth"])
    assert health_source(truth) is None
