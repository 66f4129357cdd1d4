"""MAVLink links that the gateway opened itself (mavlink.connections) are reopened with backoff
when their receive fails ([mavlink.reopen]), over a real loopback UDP link: the failure is counted
and said, nothing is sent on the dead link, and sensor frames flow again after the reopen."""

from __future__ import annotations

import time
import uuid

import can
import pytest

from gateway import mavlink as gm
from gateway.config import load_config
from gateway.loop import Gateway
from uvms_fmu.errors import ConfigError

from gateway_rig import GCS, free_port, write_config


def _gateway(tmp_path, fmu, extra: str = ""):
    port = free_port()
    cfg = load_config(write_config(tmp_path, fmu, port=port, extra=extra))
    bus = can.Bus(interface="virtual", channel=f"reopen_{uuid.uuid4().hex}")
    gw = Gateway(cfg, bus=bus)  # the MAVLink link is the gateway's own: from mavlink.connections
    gw.configure()
    gcs = gm.connect(f"udpout:127.0.0.1:{port}", gw.dialect, source_system=GCS, source_component=190)
    return gw, gcs, bus


def _send_attitude(gcs, d, roll: float):
    gcs.mav.send(d.MAVLink_attitude_message(0, roll, 0.0, 0.0, 0.0, 0.0, 0.0))
    time.sleep(0.02)


def test_a_failed_link_is_reopened_and_sensor_frames_flow_again(tmp_path, fmu):
    gw, gcs, bus = _gateway(tmp_path, fmu, "[mavlink.reopen]\ninitial = 0.05\nmax = 0.2\n")
    d = gw.dialect
    try:
        t = 0.0
        _send_attitude(gcs, d, 0.01)
        gw.cycle(t)
        assert gw.values["eta[4]"] == pytest.approx(0.01)
        first = gw.mavlinks[0]
        first.port.close()  # the link dies under the gateway: its next receive raises
        t += 0.01
        gw.cycle(t)
        assert gw.stats["mav_errors"] == 1 and gw.stats["mav_outages"] == 1
        assert any("down" in e and "reopening in 0.050 s" in e for e in gw.errors)
        t += 0.01
        gw.cycle(t)  # before the backoff delay: still down, no new error
        assert gw.stats["mav_errors"] == 1 and gw.stats["mav_reopens"] == 0
        t += 0.05
        gw.cycle(t)  # reopened (the same udpin port)
        assert gw.stats["mav_reopens"] == 1 and gw.mavlinks[0] is not first
        assert any("reopened (1 attempt)" in e for e in gw.errors)
        _send_attitude(gcs, d, 0.03)
        t += 0.01
        gw.cycle(t)
        assert gw.values["eta[4]"] == pytest.approx(0.03) and gw.stats["mav_errors"] == 1
    finally:
        gw.shutdown()
        gcs.close()
        bus.shutdown()


def test_reopen_disabled_only_counts_the_errors(tmp_path, fmu):
    gw, gcs, bus = _gateway(tmp_path, fmu, "[mavlink.reopen]\nenabled = false\n")
    try:
        gw.mavlinks[0].port.close()
        for k in range(3):
            gw.cycle(0.01 * k)
        assert gw.stats["mav_errors"] == 3 and gw.stats["mav_outages"] == 0 and gw.stats["mav_reopens"] == 0
    finally:
        gw.shutdown()
        gcs.close()
        bus.shutdown()


def test_mavlink_reopen_config_errors_name_the_field(tmp_path, fmu):
    p = write_config(tmp_path, fmu, extra="[mavlink.reopen]\ninitial = 0\n")
    with pytest.raises(ConfigError, match=r"mavlink\.reopen\.initial"):
        load_config(p)
    p = write_config(tmp_path, fmu, extra="[mavlink.reopen]\nbackoff = 1\n")
    with pytest.raises(ConfigError, match=r"mavlink\.reopen\.backoff"):
        load_config(p)
