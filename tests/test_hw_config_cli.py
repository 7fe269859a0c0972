"""A driver configuration file (a bare Hardware mapping) is checked as a
scenario is: ``bruce-drake driver/emulate/monitor/operator --config`` with a
bad one ends with exit status 2, the file and the key named, no traceback,
and nothing started."""

import subprocess
import sys

import pytest

CASES = [
    # (file text, fragment of the message)
    ("rate_hz: .nan\n", "rate_hz: must be a finite number, got nan"),
    ("rate_hz: .inf\n", "rate_hz: must be a finite number, got inf"),
    ("emulator: {damping_kd: -.inf}\n", "emulator.damping_kd: must be a finite number, got -inf"),
    ("buses: [{interface: virtual, channel: x, bitrate: .nan}]\n", "buses[0].bitrate: expected an integer"),
    ("rate_hz: -1\n", "rate_hz: must be in (0, 2000] Hz, got -1.0"),  # the section's rules, named as in the file
    ("watchdog: 3\n", "watchdog: unknown key"),
    ("rate_hz: [500]\n", "rate_hz: expected a number"),
    ("rate_hz: 500\nrate_hz: 400\n", "key 'rate_hz' is given twice"),
    ("buses: [{interface: vcan}]\n", "buses[0].interface: python-can has no interface 'vcan'"),
    ("mode: can\n", "mode: expected 'in_process' or 'lcm'"),
    ("kd_register: [1, 1]\n", "kd_register: expected 10 values"),
    (": : :\n", "not valid YAML"),
    ("", "expected a mapping of Hardware keys"),
    (None, "config file not found"),
]


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "bruce_drake.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=120)


def _check(result, path, message):
    assert result.returncode == 2, result.stdout + result.stderr
    assert "configuration error" in result.stderr and message in result.stderr, result.stderr
    if "not found" not in message:
        assert f"{path}: " in result.stderr  # the file named
    assert "robot." not in result.stderr  # a bare file's keys are top level
    assert "Traceback" not in result.stderr + result.stdout
    assert result.stdout == ""  # nothing started (each command prints a start line first)


@pytest.mark.parametrize("text,message", CASES)
def test_bad_driver_config_exits_2_naming_the_key(tmp_path, text, message):
    path = tmp_path / "hw.yaml"
    if text is not None:
        path.write_text(text)
    _check(_cli("driver", "--config", str(path), "--duration", "0.1", cwd=tmp_path), path, message)


@pytest.mark.parametrize("command", [["emulate"], ["monitor"], ["operator", "enable"]])
def test_every_command_taking_a_driver_config_checks_it(tmp_path, command):
    path = tmp_path / "hw.yaml"
    path.write_text("max_reply_age_s: .inf\nlcm_url: 'udpm://239.255.76.67:7667?ttl=0'\n")
    extra = ["--duration", "0.1"] if command[0] != "operator" else ["--wait", "0.1"]
    _check(_cli(*command, "--config", str(path), *extra, cwd=tmp_path), path,
           "max_reply_age_s: must be a finite number, got inf")


def test_a_scenario_with_a_bad_robot_section_is_named_as_a_scenario(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("robot: !Hardware {rate_hz: .nan}\n")
    result = _cli("driver", "--config", str(path), cwd=tmp_path)
    assert result.returncode == 2 and "robot.rate_hz: must be a finite number, got nan" in result.stderr
    assert "Traceback" not in result.stderr
