"""The command line as a user meets it: bad files and --set values end with
exit status 2 and a message naming the key, never a traceback; a run of any
length writes a valid summary."""

import json
import subprocess
import sys

import pytest

GOOD = "robot: !Sim {}\ncontroller: !Impedance {}\nduration: 0.01\noutputs: {recording: false, plots: false}\n"

CASES = [
    # (file text, extra arguments, fragment of the message)
    ("robot: !Sim {friction: .inf}\n", [], "robot.friction: must be a finite number, got inf"),
    (GOOD, ["--set", "controller.kp=nan"], "controller.kp: must be a finite number, got nan"),
    ("pushes: [{time: 0.1, impulse: [1, 0, 0], body: torso}]\n", [], "pushes[0].body: no body 'torso'"),
    ("robot: !Sim {model: {params: missing.yaml}}\n", [], "robot.model.params: robot model 'missing.yaml'"),
    ("duration: 1\nduration: 2\n", [], "key 'duration' is given twice"),
    ("robot: !Sim {frction: 1}\n", [], "robot.frction: unknown key"),
    ("controller: !Stand {}\n", [], "controller: unknown type !Stand"),
    ("robot: !Hardware {buses: [{interface: vcan}]}\n", [], "robot.buses[0].interface: python-can has no interface"),
    (": : :\n", [], "not valid YAML"),
    ("", [], "expected a mapping of Scenario keys"),
    (GOOD, ["--set", "duration=-1"], "duration: must be > 0 s, got -1.0"),
    (GOOD, ["--set", "nonsense"], "expected key.path=value"),
    (GOOD, ["--set", "robot.imu.seed=x"], "--set robot.imu.seed: expected an integer, got 'x'"),
    (GOOD, ["--duration", "inf"], "duration: must be a finite number, got inf"),
    (None, [], "scenario file not found"),
]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "bruce_drake.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


# show-config on every case; run (the same validation, so fewer) on every third.
COMMAND_CASES = [("show-config", *c) for c in CASES] + [("run", *c) for c in CASES[::3]]


@pytest.mark.parametrize("command,text,extra,message", COMMAND_CASES)
def test_bad_input_exits_2_with_the_key_and_no_traceback(tmp_path, command, text, extra, message):
    path = tmp_path / "s.yaml"
    if text is not None:
        path.write_text(text)
    result = _cli(command, str(path), *extra, cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "runs").exists()  # nothing ran


# A file with mistakes in several sections, of both kinds (keys and types;
# values), and a bad --set: each problem on a line of its own.
SEVERAL = ("duration: -1\n"
           "robot: !Sim {frction: 1, friction: 3, imu: {seed: x, rate_hz: -5}}\n"
           "controller: !Walk {swing_apex: 2, kd: -1, mhpc: {mu: 9, osqp: {rho: abc}}}\n"
           "pushes: [{time: -1, force: [1, 0, 0], body: torso}]\n"
           "estimator: {rate_hz: 0}\n")
SEVERAL_PROBLEMS = [
    "robot.frction: unknown key",
    "robot.imu.seed: expected an integer, got 'x'",
    "controller.mhpc.osqp.rho: expected a number, got 'abc'",
    "duration: must be > 0 s, got -1.0",
    "robot.friction: must be in (0, 2] (a Coulomb coefficient), got 3.0",
    "robot.imu.rate_hz: must be in (0, 6667] Hz, got -5.0",
    "controller.swing_apex: must be in (0, 0.15] m, got 2.0",
    "controller.kd: must be >= 0 (a gain), got -1.0",
    "controller.mhpc.mu: must be in (0, 2] (a Coulomb coefficient), got 9.0",
    "pushes[0].time: must be >= 0 s, got -1.0",
    "pushes[0].body: no body 'torso'",
    "estimator.rate_hz: must be in (0, 2000] Hz, got 0.0",
    "--set outputs.log_period: expected a number, got 'x'",
    "realtime_rate: must be >= 0 (0: as fast as possible), got -2.0",
]


@pytest.mark.parametrize("command", ["run", "show-config"])
def test_every_problem_of_a_file_is_listed_at_once(tmp_path, command):
    path = tmp_path / "s.yaml"
    path.write_text(SEVERAL)
    result = _cli(command, str(path), "--set", "outputs.log_period=x", "--set", "realtime_rate=-2", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    lines = result.stderr.splitlines()
    assert lines[0] == f"bruce-drake: configuration error ({len(SEVERAL_PROBLEMS)} problems):"
    for problem in SEVERAL_PROBLEMS:
        assert sum(problem in line for line in lines[1:]) == 1, (problem, result.stderr)
    assert len(lines) == 1 + len(SEVERAL_PROBLEMS)
    assert not (tmp_path / "runs").exists()


def test_debug_shows_the_traceback(tmp_path):
    (tmp_path / "s.yaml").write_text("duration: .nan\n")
    result = _cli("show-config", str(tmp_path / "s.yaml"), "--debug", cwd=tmp_path)
    assert result.returncode != 0 and "Traceback" in result.stderr and "duration" in result.stderr


def test_out_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "s.yaml").write_text(GOOD)
    (tmp_path / "taken").write_text("")
    result = _cli("run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "taken"), cwd=tmp_path)
    assert result.returncode == 2 and "--out" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("duration", [0.001, 0.01])
def test_a_run_of_any_length_writes_a_valid_summary(tmp_path, duration):
    (tmp_path / "s.yaml").write_text(GOOD.replace("plots: false", "plots: true"))
    result = _cli("run", str(tmp_path / "s.yaml"), "--duration", str(duration), "--out", str(tmp_path / "out"),
                  "--quiet", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["duration_s"] == pytest.approx(duration)
    assert "estimator" in summary["absent_figures"]  # it needs samples after its 0.1 s of initialization
    assert "com_max_deviation_m" in summary


def test_a_bus_the_host_lacks_ends_the_run_before_its_first_step(tmp_path):
    # A name python-can knows but this host cannot open (no SocketCAN here, or
    # no such device on a robot): found when the bus is opened, as the
    # diagram is built, and named like any other configuration error.
    (tmp_path / "s.yaml").write_text("robot: !Hardware {buses: [{interface: socketcan, channel: nosuchdev9}]}\n"
                                     "duration: 0.01\noutputs: {recording: false, plots: false}\n")
    result = _cli("run", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert "robot.buses[0].interface: cannot open socketcan channel 'nosuchdev9'" in result.stderr
    assert "Traceback" not in result.stderr + result.stdout
    assert not (tmp_path / "out" / "summary.json").exists()
