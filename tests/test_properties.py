"""Property tests: random input to the two parsers of untrusted data, the
scenario loader and the CAN decoder. Each property's examples are bounded so
the suite stays fast; the database is off so that a run depends only on
this file."""

import dataclasses
import math

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bruce_drake.config import ConfigError, Scenario, loads_scenario
from bruce_drake.hardware import protocol

FAST = settings(max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])

# Keys as written, misspelt, or from another section; values in the
# spellings YAML and Drake's loader know, and some they do not.
KEYS = ["robot", "controller", "duration", "friction", "time_step", "imu", "rate_hz", "seed", "accel_bias", "kp",
        "kd", "pushes", "time", "force", "impulse", "body", "model", "params", "outputs", "log_period", "mu",
        "gains", "com_kp", "estimator", "stuck_open_s", "initial_state", "drop_height", "frction", "Duration",
        "name", "buses", "interface", "nodes", "realtime_rate", "state_source", "_private"]
SCALARS = st.sampled_from(["1", "0", "-1", "1e6", "1E-3", ".inf", "-.inf", ".nan", "nan", "0x10", "1_000", "1:30",
                           "'0.5'", "true", "no", "~", "''", "abc", "base", "paper", "virtual", "estimator", "[]",
                           "{}", "2.5", "-0.0", "99999999999999999999", "1e400", "'1e6'"])
TAGS = st.sampled_from(["", "", "!Sim ", "!Hardware ", "!Impedance ", "!Damping ", "!Mhpc ", "!Jump ", "!Seesaw ",
                        "!Walk ", "!FlatGround ", "!Nope "])


def _flow(children):
    mapping = st.dictionaries(st.sampled_from(KEYS), children, max_size=4).map(
        lambda d: "{" + ", ".join(f"{k}: {v}" for k, v in d.items()) + "}")
    return st.one_of(st.tuples(TAGS, mapping).map("".join),
                     st.lists(children, max_size=3).map(lambda items: "[" + ", ".join(items) + "]"))


VALUES = st.recursive(SCALARS, _flow, max_leaves=12)
DOCUMENTS = st.lists(st.tuples(st.sampled_from(KEYS), VALUES), max_size=5).map(
    lambda items: "".join(f"{k}: {v}\n" for k, v in items))


@FAST
@given(DOCUMENTS)
def test_loader_gives_a_valid_scenario_or_a_configuration_error(text):
    try:
        scenario = loads_scenario(text)
    except ConfigError as e:
        assert str(e).strip()
        return
    assert isinstance(scenario, Scenario)
    scenario.validate()


NUMBERISH = st.text(alphabet="0123456789+-._eExXoObB:infatyINF ", max_size=8)


@FAST
@given(st.one_of(NUMBERISH, SCALARS), st.sampled_from([float, int, bool, str]))
def test_precheck_agrees_with_drake_on_scalars(text, kind):
    from dataclasses import make_dataclass

    from pydrake.common.yaml import yaml_load_typed

    from bruce_drake.config_schema import check_schema, read_yaml

    schema = make_dataclass("One", [("x", kind, {float: 0.0, int: 0, bool: False, str: ""}[kind])])
    document = f"x: {text}"
    try:
        yaml_load_typed(schema=schema, data=document, defaults=schema())
        drake = True
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError):
        drake = False
    try:
        check_schema(read_yaml(document, "<test>"), schema)
        ours = True
    except ConfigError:
        ours = False
    assert ours == drake


IDS = st.one_of(st.sampled_from(sorted(protocol.KNOWN_IDS)), st.integers(0, 0x7FF), st.integers(-5, 1 << 30))


# Every joint and IMU frame is 8 bytes long: half the payloads have that
# length, so that the content checks are reached, not only the length check.
PAYLOADS = st.one_of(st.binary(max_size=12), st.binary(min_size=8, max_size=8))


@FAST
@given(IDS, PAYLOADS)
def test_can_decoder_decodes_or_rejects_every_frame(arbitration_id, data):
    try:
        decoded = protocol.decode_frame(arbitration_id, memoryview(data))
    except protocol.FrameError as e:
        assert str(e)
        return
    assert arbitration_id in protocol.KNOWN_IDS
    values = [v for f in dataclasses.fields(decoded.value) for v in _flat(getattr(decoded.value, f.name))]
    assert all(math.isfinite(v) for v in values if isinstance(v, float))


def _flat(value):
    return list(value) if isinstance(value, tuple) else [value]
