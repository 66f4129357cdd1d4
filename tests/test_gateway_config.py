"""Gateway TOML configuration: the example loads; every error names the file and the field."""

import copy
import tomllib
from pathlib import Path

import pytest

from gateway.config import load_config, parse_config
from uvms_fmu.errors import ConfigError
from uvms_fmu.fmu.testing import build_once

EXAMPLE = Path(__file__).resolve().parents[1] / "gateway" / "example.toml"
BASE = tomllib.loads(EXAMPLE.read_text())


def test_example_loads():
    c = load_config(EXAMPLE)
    assert c.source == str(EXAMPLE)
    assert c.fmu.path == EXAMPLE.parent / "../build/fmus/fmi2/UVMSController.fmu"
    assert c.fmu.parameters == {"controller_type": 0, "h": 0.001}
    assert c.fmu.inputs == {"xi_d[3]": 0.5}
    assert c.can.bus_kwargs() == {"interface": "socketcan", "channel": "can0", "bitrate": 1000000}
    assert c.mavlink.gcs_system_ids == {255}
    assert c.esc_count == 8 and [o.thruster for o in c.outputs] == list(range(1, 9))
    assert c.outputs[1].reverse and not c.outputs[0].reverse
    assert {i.source for i in c.inputs} >= {"ATTITUDE.roll", "LOCAL_POSITION_NED.z", "JOINT_STATE.position[3]"}
    assert c.rates.period == pytest.approx(0.01)


@pytest.fixture(scope="session")
def gateway_fmu(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")["UVMSController", 2]


def mutate(path, value, base=None):
    """BASE (or base) with path (tuple of keys / indices) set to value (or deleted for ...)."""
    d = copy.deepcopy(BASE if base is None else base)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is ...:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


CASES = [
    (("fmu", "path"), ..., "fmu.path", "missing"),
    (("fmu", "path"), 3, "fmu.path", "3"),
    (("fmu", "parameters", "h"), "fast", "fmu.parameters.h", "'fast'"),
    (("fmu", "inputs", "xi_d"), 1.0, "fmu.inputs.xi_d", "'xi_d'"),
    (("can",), ..., "can", "missing"),
    (("can", "node_id"), 0, "can.node_id", "0"),
    (("can", "node_id"), 128, "can.node_id", "128"),
    (("can", "bitrate"), "1M", "can.bitrate", "'1M'"),
    (("can", "extra"), 1, "can.extra", "unknown key"),
    (("mavlink", "connections"), [], "mavlink.connections", "[]"),
    (("mavlink", "system_id"), 256, "mavlink.system_id", "256"),
    (("mavlink", "gcs_system_ids"), [0], "mavlink.gcs_system_ids", "[0]"),
    (("mavlink", "gcs_system_ids"), [1], "mavlink.gcs_system_ids", "own system_id"),
    (("rates", "loop_hz"), 0, "rates.loop_hz", "0"),
    (("rates", "loop_hz"), 300, "rates.loop_hz", "multiple of fmu.parameters.h"),
    (("safety", "max_command"), 1.5, "safety.max_command", "1.5"),
    (("safety", "slew_rate"), 0, "safety.slew_rate", "0"),
    (("safety", "esc_timeout"), 0.001, "safety.esc_timeout", "one loop period"),
    (("outputs", 0, "fmu"), "thrust[1]", "outputs[0].fmu", "thrust[1]"),
    (("outputs", 1, "esc_index"), 0, "outputs[1].esc_index", "used already"),
    (("outputs", 1, "esc_index"), 20, "outputs[1].esc_index", "20"),
    (("outputs", 2, "reverse"), "yes", "outputs[2].reverse", "true or false"),
    (("outputs", 2, "scale"), -1.0, "outputs[2].scale", "-1.0"),
    (("outputs",), [], "outputs", "non-empty"),
    (("inputs", 0, "source"), "ATTITUDE.speed", "inputs[0].source", "ATTITUDE.speed"),
    (("inputs", 0, "source"), "GPS.lat", "inputs[0].source", "GPS.lat"),
    (("inputs", 0, "source"), "JOINT_STATE.position", "inputs[0].source", "JOINT_STATE.position"),
    (("inputs", 0, "source"), "JOINT_STATE.position[8]", "inputs[0].source", "[8]"),
    (("inputs", 0, "source"), "ATTITUDE.roll[0]", "inputs[0].source", "ATTITUDE.roll[0]"),
    (("inputs", 1, "timeout"), ..., "inputs[1].timeout", "missing"),
    (("inputs", 1, "timeout"), float("nan"), "inputs[1].timeout", "nan"),
    (("inputs", 1, "fmu"), "eta[1]", "inputs[1].fmu", "fed already"),
    (("inputs", 1, "fmu"), "xi_d[3]", "inputs[1].fmu", "constant"),
    (("bogus",), 1, "bogus", "unknown key"),
]


@pytest.mark.parametrize("path,value,field,actual", CASES, ids=[c[2] + ":" + str(c[1]) for c in CASES])
def test_errors_name_the_field(path, value, field, actual):
    with pytest.raises(ConfigError) as ei:
        parse_config(mutate(path, value), "vehicle.toml")
    e = ei.value
    assert e.source == "vehicle.toml"
    assert e.field == field
    assert str(e).startswith(f"vehicle.toml: field '{field}': expected ")
    assert actual in str(e)


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="readable file"):
        load_config(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[fmu\npath = 1")
    with pytest.raises(ConfigError) as ei:
        load_config(bad)
    assert ei.value.source == str(bad) and "valid TOML" in str(ei.value)


def test_fmu_names_are_checked_against_the_fmu(tmp_path, gateway_fmu):
    """Names the FMU does not have are ConfigErrors naming the configuration field."""
    from gateway.fmu_host import FmuHost

    for path, value, field in [(("fmu", "parameters", "gain"), 1.0, "fmu.parameters.gain"),
                               (("fmu", "inputs", "esc[1]"), 0.0, "fmu.inputs.esc[1]"),
                               (("outputs", 0, "fmu"), "esc[9]", "outputs[0].fmu"),
                               (("inputs", 0, "fmu"), "eta[7]", "inputs[0].fmu"),
                               (("inputs", 0, "fmu"), "thruster_enabled[1]", "inputs[0].fmu")]:
        d = mutate(path, value)
        d["fmu"]["path"] = str(gateway_fmu)
        with pytest.raises(ConfigError) as ei:
            FmuHost(parse_config(d, "v.toml")).load()
        assert ei.value.field == field, str(ei.value)
    d = mutate(("fmu", "path"), str(tmp_path / "missing.fmu"))
    with pytest.raises(ConfigError, match="existing .fmu"):
        FmuHost(parse_config(d, "v.toml")).load()


def test_docs_show_the_complete_example():
    doc = (EXAMPLE.parents[1] / "docs" / "gateway.md").read_text()
    assert "```toml\n" + EXAMPLE.read_text() + "```" in doc
