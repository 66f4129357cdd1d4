"""rates.wait: "sleep" (default) or "spin" between cycles; both keep the loop's schedule."""

from __future__ import annotations

import time
import uuid

import can
import pytest

from gateway.config import load_config
from gateway.loop import Gateway
from uvms_fmu.errors import ConfigError

from gateway_rig import write_config


def _with_wait(text: str, wait: str) -> str:
    return text.replace("[rates]\n", f'[rates]\nwait = "{wait}"\n', 1)


def test_wait_defaults_to_sleep_and_refuses_unknown_modes(tmp_path, fmu):
    p = write_config(tmp_path, fmu)
    assert load_config(p).rates.wait == "sleep"
    p.write_text(_with_wait(p.read_text(), "spin"))
    assert load_config(p).rates.wait == "spin"
    p.write_text(p.read_text().replace('wait = "spin"', 'wait = "yield"'))
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert "rates.wait" in str(ei.value) and "'sleep', 'spin'" in str(ei.value) and "yield" in str(ei.value)


@pytest.mark.parametrize("wait", ("sleep", "spin"))
def test_run_keeps_the_schedule_in_both_modes(tmp_path, fmu, wait):
    p = write_config(tmp_path, fmu, loop_hz=200)
    p.write_text(_with_wait(p.read_text(), wait))
    bus = can.Bus(interface="virtual", channel=f"wait_{uuid.uuid4().hex}")
    gw = Gateway(load_config(p), bus=bus)
    gw.configure()
    try:
        t0 = time.monotonic()
        gw.run(cycles=40)
        elapsed = time.monotonic() - t0
        # 40 cycles at 200 Hz: the 40th starts 39 periods after the first and ends one period later
        assert gw.stats["cycles"] == 40 and elapsed >= 39 * 0.005
    finally:
        gw.shutdown()
        bus.shutdown()
