"""rates.wait: "sleep" (default) or "spin" between cycles; both keep the loop's schedule."""

from __future__ import annotations

import contextlib
import time
import uuid

import can
import pytest

from gateway.config import load_config
from gateway.loop import Gateway
from uvms_fmu.errors import ConfigError

from gateway_rig import write_config


def _with_rates(text: str, line: str) -> str:
    """The config text with `line` added to its [rates] table."""
    return text.replace("[rates]\n", f"[rates]\n{line}\n", 1)


@contextlib.contextmanager
def _configured(tmp_path, fmu, rates_line: str | None = None, cls=Gateway, **kw):
    """A configured gateway of class `cls` at 200 Hz on its own virtual CAN bus (rates_line added to
    [rates]), shut down afterwards."""
    p = write_config(tmp_path, fmu, loop_hz=200)
    if rates_line is not None:
        p.write_text(_with_rates(p.read_text(), rates_line))
    bus = can.Bus(interface="virtual", channel=f"wait_{uuid.uuid4().hex}")
    gw = cls(load_config(p), bus=bus, **kw)
    gw.configure()
    try:
        yield gw
    finally:
        gw.shutdown()
        bus.shutdown()


def test_wait_defaults_to_sleep_and_refuses_unknown_modes(tmp_path, fmu):
    p = write_config(tmp_path, fmu)
    assert load_config(p).rates.wait == "sleep"
    p.write_text(_with_rates(p.read_text(), 'wait = "spin"'))
    assert load_config(p).rates.wait == "spin"
    p.write_text(p.read_text().replace('wait = "spin"', 'wait = "yield"'))
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert "rates.wait" in str(ei.value) and "'sleep', 'spin'" in str(ei.value) and "yield" in str(ei.value)


@pytest.mark.parametrize("wait", ("sleep", "spin"))
def test_run_keeps_the_schedule_in_both_modes(tmp_path, fmu, wait):
    with _configured(tmp_path, fmu, f'wait = "{wait}"') as gw:
        t0 = time.monotonic()
        gw.run(cycles=40)
        elapsed = time.monotonic() - t0
        # 40 cycles at 200 Hz: the 40th starts 39 periods after the first and ends one period later
        assert gw.stats["cycles"] == 40 and elapsed >= 39 * 0.005


class _Stalling(Gateway):
    """The real gateway; one cycle (number `at`) takes `stall` s longer, as a descheduled process
    would. Records when each cycle starts."""

    def __init__(self, *a, at: int, stall: float, **kw):
        super().__init__(*a, **kw)
        self._stall_at, self._stall_s, self.starts = at, stall, []

    def cycle(self, now):
        self.starts.append(now)
        out = super().cycle(now)
        if len(self.starts) == self._stall_at:
            time.sleep(self._stall_s)
        return out


def _stalled_run(tmp_path, fmu, max_catch_up: int):
    with _configured(tmp_path, fmu, f"max_catch_up = {max_catch_up}", _Stalling,
                     at=10, stall=0.040) as gw:  # 8 periods of 5 ms
        gw.run(cycles=60)
        return gw.stats, gw.starts


def test_max_catch_up_defaults_to_5_and_is_checked(tmp_path, fmu):
    p = write_config(tmp_path, fmu)
    assert load_config(p).rates.max_catch_up == 5
    p.write_text(_with_rates(p.read_text(), "max_catch_up = -1"))
    with pytest.raises(ConfigError) as ei:
        load_config(p)
    assert "rates.max_catch_up" in str(ei.value) and "-1" in str(ei.value)


def test_a_stall_is_caught_up_on_the_same_schedule(tmp_path, fmu):
    """A cycle 40 ms late at 200 Hz: the 8 missed ticks run back to back, then the loop is back on
    t0 + k / loop_hz: the FMU's time keeps up with the clock."""
    stats, starts = _stalled_run(tmp_path, fmu, max_catch_up=10)
    period = 0.005
    assert stats["cycles"] == 60 and stats["ticks_dropped"] == 0 and stats["overruns"] >= 1
    burst = [b - a for a, b in zip(starts[10:17], starts[11:18])]
    assert max(burst) < period / 2, burst  # back to back
    late = starts[40] - (starts[0] + 40 * period)
    assert abs(late) < period, late  # on the original schedule


def test_a_stall_longer_than_max_catch_up_drops_the_rest(tmp_path, fmu):
    stats, starts = _stalled_run(tmp_path, fmu, max_catch_up=2)
    period = 0.005
    # 40 ms late: ~7 ticks missed after the next one, 2 of them caught up, the rest dropped
    assert stats["ticks_dropped"] >= 4, stats
    assert starts[-1] - starts[0] >= (59 + stats["ticks_dropped"]) * period - period / 2
    burst = [b - a for a, b in zip(starts[10:12], starts[11:13])]
    assert max(burst) < period / 2, burst  # the caught-up ticks: back to back


def test_run_freezes_what_exists_out_of_the_garbage_collector(tmp_path, fmu):
    """run() moves every object alive before the loop to the collector's permanent generation, so a
    full collection during the loop scans only what the loop allocated (not the modules, the FMU
    host, pymavlink's dialect...): 17-45 ms stalls before (docs/gateway.md)."""
    import gc

    gc.unfreeze()
    try:
        with _configured(tmp_path, fmu) as gw:
            probe = [gw]  # alive before the loop
            assert gc.get_freeze_count() == 0 and any(o is probe for o in gc.get_objects())
            gw.run(cycles=2)
            assert gc.get_freeze_count() > 1000
            assert not any(o is probe for o in gc.get_objects())  # frozen: no collection scans it
    finally:
        gc.unfreeze()  # the rest of the test session collects as usual
