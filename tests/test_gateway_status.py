"""The operator view: the status line (in place on a terminal, plain lines otherwise), the loop
statistics, and the log of transitions and rate-limited errors, on a real gateway."""

from __future__ import annotations

import io
import logging
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gateway import mavlink as gm
from gateway.status import (LoopMonitor, OperatorView, StatusLine, error_kind, format_status,
                            percentile, status_fields)
from gateway_rig import MovingRig, write_config

ROOT = Path(__file__).resolve().parents[1]


def test_percentile_and_monitor():
    assert percentile([], 50) != percentile([], 50)  # nan
    assert percentile([3.0, 1.0, 2.0, 4.0], 50) == 2.0 and percentile([3.0, 1.0, 2.0, 4.0], 100) == 4.0
    t = [0.0]
    m = LoopMonitor(window=100, clock=lambda: t[0])
    for k in range(11):
        t[0] = k * 0.01
        m.begin_cycle(t[0])
        t[0] += 0.002 if k != 5 else 0.007
        m.end_cycle()
    assert m.rate() == pytest.approx(100.0)
    assert m.loop_p50() == pytest.approx(0.002) and m.loop_max() == pytest.approx(0.007)


def _fields(**kw):
    f = {"rate": 99.5, "target": 100.0, "p50": 0.00021, "max": 0.00093, "state": "ARMED", "reasons": [],
         "can_rx": 12, "can_rej": 1, "can_err": 0, "mav_rx": 40, "mav_err": 2, "overruns": 3,
         "failed_escs": [], "bus": "up", "outages": 0, "recorded": None}
    f.update(kw)
    return f


def test_format_status():
    line = format_status(_fields())
    assert line == ("gateway 99.5/100 Hz | loop p50 0.21 ms max 0.93 ms | ARMED | CAN rx 12 rej 1 err 0 up"
                    " | MAV rx 40 err 2 | overruns 3")
    line = format_status(_fields(state="FAILSAFE", reasons=["stale input eta[4]: last received 0.3 s ago"],
                                 bus="down", outages=2, failed_escs=[3], recorded=17))
    assert "FAILSAFE (stale input eta[4]" in line and "DOWN (outages 2)" in line
    assert "ESC failed 3" in line and line.endswith("rec 17")
    assert "| overruns 3 (dropped 5) |" in format_status(_fields(dropped=5, recorded=1))
    assert len(format_status(_fields(), width=40)) <= 40
    assert error_kind("CAN send: BusDown('x')") == "CAN send"


def test_status_line_in_place_on_a_terminal_and_plain_otherwise():
    t = [0.0]
    tty = io.StringIO()
    s = StatusLine(lambda w: "state A", tty, tty=True, clock=lambda: t[0])
    for k in range(10):
        t[0] = k * 0.1
        s.maybe_show()
    s.finish()
    out = tty.getvalue()
    assert out.count("\rstate A\x1b[K") == 4 + 1 and out.endswith("\n") and out.count("\n") == 1
    plain = io.StringIO()
    s = StatusLine(lambda w: "state B", plain, tty=False, interval=0.25, clock=lambda: t[0])
    for k in range(10):
        t[0] = k * 0.1
        s.maybe_show()
    assert plain.getvalue() == "state B\n" * 4 and "\r" not in plain.getvalue()


def test_event_log_transitions_and_rate_limited_errors(tmp_path, fmu, dialect, caplog):
    caplog.set_level(logging.INFO, logger="uvms.gateway")
    rig = MovingRig(write_config(tmp_path, fmu), dialect)
    try:
        gw = rig.gw
        gw.configure()
        view = OperatorView(gw, io.StringIO(), tty=False, interval=1e9)
        gw.recorder = view
        rig.scripted_run(armed_cycles=5)
        bad = gm.joint_state_message(dialect, 0, [0.0] * 4)
        bad.count = 9  # rejected by the gateway: 40 times in one cycle -> one log line
        for _ in range(40):
            rig.gcs.mav.send(bad)
        rig.cycle()
        assert gw.stats["mav_errors"] >= 40
        # arm again, then lose every sensor: failsafe, and why
        rig.command(True)
        rig.cycle()
        for _ in range(40):
            rig.cycle(sensors=False)
        f = status_fields(gw, view.monitor)
        assert f["state"] == "FAILSAFE" and f["mav_err"] >= 40 and f["p50"] > 0
        assert "FAILSAFE (stale input" in view.render(None)
        view.finish()
    finally:
        rig.close()
    msgs = [r.getMessage() for r in caplog.records if r.name == "uvms.gateway"]
    assert msgs.count("armed") == 2
    assert any(m.startswith("disarmed: disarmed by system 255") for m in msgs)
    fs = [m for m in msgs if m.startswith("FAILSAFE: ")]
    assert len(fs) == 1 and "stale input" in fs[0] and "zero thrust" in fs[0]
    js = [m for m in msgs if m.startswith("MAVLink JOINT_STATE")]
    assert len(js) == 1  # rate-limited
    assert view.events.suppressed_total >= 39
    assert "suppressed: 39 more 'MAVLink JOINT_STATE' errors" in msgs


def test_cli_plain_status_lines_and_quiet(tmp_path, fmu, capsys):
    from uvms_fmu.cli import main

    cfg = write_config(tmp_path, fmu)
    assert main(["gateway", "--config", str(cfg), "--cycles", "30", "--status-interval", "0.1"]) == 0
    out = capsys.readouterr().out
    status = [line for line in out.splitlines() if line.startswith("gateway ")]
    assert len(status) >= 2 and "\r" not in out
    assert "loop p50" in status[0] and "DISARMED (disarmed)" in status[0] and "CAN rx 0 rej 0 err 0 up" in status[0]
    assert "DISARMED (shut down)" in status[-1] and " closed " in status[-1]  # the final line
    assert main(["gateway", "--config", str(cfg), "--cycles", "10", "--quiet"]) == 0
    assert capsys.readouterr().out == ""


def test_cli_refreshes_in_place_on_a_terminal(tmp_path, fmu):
    cfg = write_config(tmp_path, fmu)
    master, slave = pty.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "uvms_fmu.cli", "gateway", "--config", str(cfg),
                             "--cycles", "120", "--log-level", "warning"], cwd=ROOT, stdin=slave,
                            stdout=slave, stderr=subprocess.PIPE)
    os.close(slave)
    out = b""
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                try:
                    chunk = os.read(master, 65536)
                except OSError:
                    break
                if not chunk:
                    break
                out += chunk
            elif proc.poll() is not None:
                break
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    assert proc.returncode == 0, proc.stderr.read()
    text = out.decode(errors="replace")
    assert text.count("\rgateway ") >= 3 and "\x1b[K" in text  # refreshed in place
    assert "stopped" in text
