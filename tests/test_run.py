"""Whole-diagram runs: the stand scenario, the run directory, the CLI."""

import json
import math
import subprocess
from pathlib import Path

import meshcat_recording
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


def test_recording_shows_the_controllers_view(stand_run):
    out, _ = stand_run
    rec = meshcat_recording.read((out / "recording.html").read_text())
    animated = set(rec.tracks)
    for path in ("/markers/com/position", "/markers/com/projection", "/markers/support/edge_0",
                 "/markers/mode/impedance"):
        assert path in animated, path
    assert any(p.startswith("/markers/contact_forces/") for p in animated)  # Drake's contact arrows
    # Standing: both feet down, the estimator sees all four contacts: a quadrilateral.
    t = 1.5
    assert all(rec.value(f"/markers/support/edge_{k}", "visible", t) for k in range(4))
    assert rec.value("/markers/mode/impedance", "visible", t) is True
    com = np.load(out / "log.npz")["true_com"]
    drawn = np.array(rec.value("/markers/com/position", "position", t))
    assert np.linalg.norm(drawn[:2] - com[-1, :2]) < 0.01  # the estimate's CoM, close to the true one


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
    from bruce_drake.snapshots import chromium

    return chromium()


@pytest.mark.skipif(_chromium() is None, reason="no Chromium on this machine (.ci/run installs it)")
def test_recording_renders_in_a_real_browser(stand_run, tmp_path):
    out, _ = stand_run
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
           "--disable-background-networking", "--disable-component-update", "--disable-sync",
           f"--user-data-dir={tmp_path / 'profile'}", "--use-gl=swiftshader", "--enable-unsafe-swiftshader",
           "--virtual-time-budget=5000", "--dump-dom", (out / "recording.html").resolve().as_uri()]
    dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
    assert 'data-engine="three.js' in dom  # the viewer started and made its WebGL canvas, offline
    assert "Animations" in dom  # the recorded animation has its player controls


def _browser(tmp_path, *args, timeout=120):
    from bruce_drake.snapshots import browser_command, chromium

    cmd = browser_command(chromium(), tmp_path / "profile", "--virtual-time-budget=5000", *args)
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout).stdout


@pytest.mark.skipif(_chromium() is None, reason="no Chromium on this machine (.ci/run installs it)")
def test_index_page_shows_the_figures_plots_and_recording(stand_run, tmp_path):
    """index.html, opened from file:// offline, shows the summary as a
    table, every plot (loaded: its natural width in the DOM) and the
    recording in a frame."""
    import html as html_lib
    import re

    out, summary = stand_run
    dom = _browser(tmp_path, "--dump-dom", (out / "index.html").resolve().as_uri())
    rows = dict(re.findall(r"<tr><th>([^<]+)</th><td[^>]*>([^<]*)</td></tr>", dom))
    assert rows["scenario"] == "stand" and rows["fell"] == "no"
    assert float(rows["max_tilt_deg"]) == pytest.approx(summary["max_tilt_deg"], rel=1e-3)
    assert html_lib.unescape(rows["com_final_m"]).startswith("[")
    loaded = dict(re.findall(r'<img class="plot" src="([^"]+)"[^>]*data-loaded="(\d+)"', dom))
    for png in summary["plots"]:
        assert int(loaded.get(png, 0)) > 100, png
    assert re.search(r'<iframe src="recording.html"[^>]*data-loaded="1"', dom)


@pytest.mark.skipif(_chromium() is None, reason="no Chromium on this machine (.ci/run installs it)")
def test_snapshot_pauses_the_recording_at_a_time(stand_run, tmp_path):
    from bruce_drake.snapshots import seek_page, snapshot

    out, _ = stand_run
    page = tmp_path / "seek.html"
    page.write_text(seek_page((out / "recording.html").read_text(), 1.25, (0.7, -0.75, 0.65), (0, 0, 0.22)))
    dom = _browser(tmp_path, "--dump-dom", page.as_uri())
    assert "<title>seeked 1.25</title>" in dom  # the script found the animation and seeked it
    png = snapshot(out / "recording.html", 1.25, tmp_path / "still.png", size=(400, 300))
    from bruce_drake.plotting import pyplot

    image = pyplot().imread(png)
    assert image.shape[:2] == (300, 400) and image[..., :3].std() > 0.02  # a scene, not a blank page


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
