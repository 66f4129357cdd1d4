"""One absurd sensor frame cannot take the controller out: values outside what the FMU accepts (the
pitch's 89 deg limit, or a configured inputs[].range) are rejected like NaN (the input goes stale),
and an FMU that did fail is loaded afresh at the next disarm, so the vehicle can be armed again.
(Found by benchmarks/fuzz_gateway.py: pitch ~1e17 rad made the FMU refuse its step for good.)"""

from __future__ import annotations

import math

import pytest

from gateway import mavlink as gm
from gateway.config import DEFAULT_RANGES, load_config
from gateway.safety import State
from gateway_rig import Rig, write_config
from uvms_fmu.errors import ConfigError
from uvms_fmu.fmu.testing import build_once


@pytest.fixture(scope="module")
def dialect():
    return gm.load_dialect()


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")["UVMSController", 2]


def test_ranges_in_the_config(tmp_path, fmu):
    cfg = load_config(write_config(tmp_path, fmu))
    pitch = next(i for i in cfg.inputs if i.fmu == "eta[5]")
    assert (pitch.lo, pitch.hi) == DEFAULT_RANGES["eta[5]"] and pitch.hi < math.radians(89.0)
    depth = next(i for i in cfg.inputs if i.fmu == "eta[3]")
    assert (depth.lo, depth.hi) == (-math.inf, math.inf)
    text = write_config(tmp_path, fmu).read_text().replace(
        'source = "LOCAL_POSITION_NED.z"', 'source = "LOCAL_POSITION_NED.z"\nrange = [-1.0, 300.0]')
    p = tmp_path / "ranged.toml"
    p.write_text(text)
    depth = next(i for i in load_config(p).inputs if i.fmu == "eta[3]")
    assert (depth.lo, depth.hi) == (-1.0, 300.0)
    for bad in ("[3.0, 1.0]", "[1.0]", '["a", 2]'):
        p.write_text(text.replace("range = [-1.0, 300.0]", f"range = {bad}"))
        with pytest.raises(ConfigError, match=r"inputs\[2\]\.range.*lo < hi"):
            load_config(p)


def test_an_absurd_pitch_is_rejected_and_the_gateway_stays_armed(tmp_path, fmu, dialect):
    rig = Rig(write_config(tmp_path, fmu), dialect)
    try:
        rig.gw.configure()
        for _ in range(3):
            rig.cycle()
        rig.command(True)
        for _ in range(5):
            rig.cycle()
        assert rig.gw.state is State.ARMED
        before = rig.gw.stats["sensor_rejected"]
        rig.gcs.mav.send(dialect.MAVLink_attitude_message(int(rig.now * 1000), 0.0, 1e17, 0.1, 0, 0, 0))
        for _ in range(5):
            rig.cycle()
        assert rig.gw.stats["sensor_rejected"] == before + 1
        assert rig.gw.fmu_failed is None and rig.gw.state is State.ARMED
        assert abs(rig.gw.values["eta[5]"]) < 0.1  # the good frames' pitch
    finally:
        rig.close()


def test_a_failed_fmu_is_reloaded_at_disarm_and_can_be_armed_again(tmp_path, fmu, dialect):
    rig = Rig(write_config(tmp_path, fmu), dialect)
    try:
        rig.gw.configure()
        for _ in range(3):
            rig.cycle()
        rig.command(True)
        rig.cycle()
        assert rig.gw.state is State.ARMED
        # a value past the bus checks (set directly): the FMU itself refuses the step
        rig.gw.values["eta[5]"] = math.radians(89.5)
        rig.gw.cycle(rig.now)
        assert rig.gw.fmu_failed and "FMU error" in rig.gw.fmu_failed
        assert rig.gw.state is State.FAILSAFE and all(c == 0.0 for c in rig.gw.commands)
        rig.command(True)  # refused while the FMU is in error
        rig.cycle()
        assert rig.gw.state is not State.ARMED
        rig.command(False)
        rig.cycle()
        assert rig.gw.fmu_failed is None
        assert any("FMU reloaded" in e for e in rig.gw.errors)
        rig.command(True)
        for _ in range(3):
            rig.cycle()
        assert rig.gw.state is State.ARMED and rig.gw.stats["fmu_steps"] > 2
    finally:
        rig.close()
