"""A CAN bus that goes away under the running gateway: counted, logged, survived, reopened with
capped exponential backoff, and traffic flows again. On python-can's virtual bus (shut down under
the gateway) and on udp_multicast inside a private network namespace whose route is removed and
restored (a real socket error)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import textwrap
import uuid
from pathlib import Path

import can
import pytest

from gateway.busio import ReopenConfig, ResilientBus, backoff_delay, parse_reopen
from gateway.config import load_config
from gateway.loop import Gateway
from gateway_rig import MovingRig, write_config
from uvms_fmu.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_backoff_is_exponential_and_capped():
    cfg = ReopenConfig(True, 0.1, 1.0, 2.0)
    assert [backoff_delay(cfg, n) for n in range(6)] == pytest.approx([0.1, 0.2, 0.4, 0.8, 1.0, 1.0])
    assert backoff_delay(ReopenConfig(True, 0.5, 0.5, 1.0), 10_000) == 0.5


def test_reopen_config_errors():
    assert parse_reopen({}, "f.toml") == ReopenConfig()
    assert parse_reopen({"reopen": {"initial": 0.05, "max": 2, "factor": 3}}, "f.toml") == \
        ReopenConfig(True, 0.05, 2.0, 3.0)
    for table, field in (({"initial": 0}, "can.reopen.initial"), ({"factor": 0.5}, "can.reopen.factor"),
                         ({"initial": 1.0, "max": 0.5}, "can.reopen.max"), ({"enabled": 1}, "can.reopen.enabled"),
                         ({"retries": 3}, "can.reopen.retries")):
        with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
            parse_reopen({"reopen": table}, "f.toml")


def test_configure_wraps_the_configured_bus(tmp_path, fmu):
    p = write_config(tmp_path, fmu, channel=f"c_{uuid.uuid4().hex}", extra="[can.reopen]\ninitial = 0.2\nmax = 3.0\n")
    gw = Gateway(load_config(p))
    gw.configure()
    try:
        assert isinstance(gw.bus, ResilientBus) and gw.bus.reopen_config == ReopenConfig(True, 0.2, 3.0, 2.0)
        assert gw.bus.is_up
    finally:
        gw.shutdown()
    assert gw.bus.bus is None  # shut down with the gateway


def test_virtual_bus_shut_down_under_the_gateway_is_reopened(tmp_path, fmu, dialect, caplog):
    channel = f"uvms_reopen_{uuid.uuid4().hex}"
    available = {"ok": True}
    opened: list[float] = []
    attempts: list[float] = []
    rig_box = {}

    def open_bus():
        attempts.append(rig_box["rig"].now if "rig" in rig_box else 0.0)
        if not available["ok"]:
            raise can.CanInitializationError(f"virtual channel {channel} is gone")
        opened.append(attempts[-1])
        return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)

    cfg_path = write_config(tmp_path, fmu)
    reopen = ReopenConfig(True, 0.02, 0.08, 2.0)
    bus = ResilientBus(open_bus, reopen, name="CAN test", clock=lambda: rig_box["rig"].now)
    rig = MovingRig(cfg_path, dialect, gw_bus=bus)
    rig_box["rig"] = rig
    rig.esc_bus.shutdown()
    rig.esc_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    gw = rig.gw
    try:
        gw.configure()
        for _ in range(6):
            rig.cycle()
        assert gw.stats["esc_status"] > 0 and len(rig.raw_commands) == 6
        # the bus goes away and does not come back at once
        available["ok"] = False
        bus.bus.shutdown()
        t_down = rig.now
        errors_before = gw.stats["can_errors"]
        for _ in range(30):
            rig.cycle()  # never raises
        assert bus.outages == 1 and not bus.is_up and bus.errors == 1
        assert gw.stats["can_errors"] > errors_before  # counted by the gateway too (frames not sent)
        assert bus.dropped > 0 and len(rig.raw_commands) == 6
        gaps = [round(b - a, 6) for a, b in zip([t_down] + attempts[1:], attempts[1:])]
        expected = [backoff_delay(reopen, n) for n in range(len(gaps))]
        assert len(gaps) >= 4
        dt = rig.dt
        for g, e in zip(gaps, expected):  # each attempt at the first cycle after its delay
            assert e - 1e-9 <= g < e + dt + 1e-9, (gaps, expected)
        assert gaps[-1] < reopen.max + dt + 1e-9  # capped
        assert bus.reopen_failures == len(attempts) - 1
        # it comes back: reopened at the next attempt, traffic flows both ways again
        available["ok"] = True
        status_before = gw.stats["esc_status"]
        for _ in range(12):
            rig.cycle()
        assert bus.is_up and bus.reopens == 1 and len(opened) == 2
        assert len(rig.raw_commands) > 6 and gw.stats["esc_status"] > status_before
        msgs = [r.getMessage() for r in caplog.records if r.name == "uvms.gateway.bus"]
        assert any("bus down" in m for m in msgs) and any("reopened" in m for m in msgs)
    finally:
        rig.close()


def test_no_reopen_when_disabled():
    channel = f"uvms_noreopen_{uuid.uuid4().hex}"
    bus = ResilientBus(lambda: can.Bus(interface="virtual", channel=channel), ReopenConfig(enabled=False))
    bus.bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.recv(0.0)
    assert bus.recv(0.0) is None and not bus.is_up
    with pytest.raises(can.CanOperationError, match="not reopened"):
        bus.send(can.Message(arbitration_id=1, data=b"\x00"))
    bus.shutdown()


NETNS_SCRIPT = textwrap.dedent("""
    import subprocess, time, can
    from gateway.busio import ReopenConfig, ResilientBus
    sh = lambda c: subprocess.run(c, shell=True, check=True)
    sh("ip link set lo up"); sh("ip route add 224.0.0.0/4 dev lo")
    CH = "239.74.163.2"
    opens = []
    def open_bus():
        opens.append(time.monotonic())
        return can.Bus(interface="udp_multicast", channel=CH, port=43113, receive_own_messages=False)
    bus = ResilientBus(open_bus, ReopenConfig(True, 0.05, 0.2, 2.0), name="udp")
    peer = can.Bus(interface="udp_multicast", channel=CH, port=43113, receive_own_messages=False)
    def roundtrip(n):
        bus.send(can.Message(arbitration_id=0x123, data=bytes([n]), is_extended_id=False))
        end = time.monotonic() + 1
        while time.monotonic() < end:
            m = peer.recv(0.05)
            if m is not None and m.data[0] == n:
                return True
        return False
    assert roundtrip(1)
    sh("ip route del 224.0.0.0/4 dev lo")
    failed = 0
    for n in range(5):
        try:
            bus.send(can.Message(arbitration_id=0x123, data=bytes([2]), is_extended_id=False))
        except can.CanOperationError:
            failed += 1
        time.sleep(0.02)
    assert failed == 5 and bus.outages == 1 and not bus.is_up, (failed, bus.counters())
    sh("ip route add 224.0.0.0/4 dev lo")
    end = time.monotonic() + 5
    while not bus.is_up and time.monotonic() < end:
        bus.recv(0.0)
        time.sleep(0.01)
    assert bus.is_up and bus.reopens == 1, bus.counters()
    assert roundtrip(3)
    print("OK", bus.counters())
    bus.shutdown(); peer.shutdown()
""")


@pytest.mark.skipif(shutil.which("unshare") is None or shutil.which("ip") is None,
                    reason="needs unshare (util-linux) and ip (iproute2)")
def test_udp_multicast_bus_losing_its_route_in_a_private_netns(tmp_path):
    probe = subprocess.run(["unshare", "--net", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a network namespace: {probe.stderr.decode().strip()}")
    script = tmp_path / "netns_reopen.py"
    script.write_text(NETNS_SCRIPT)
    r = subprocess.run(["unshare", "--net", sys.executable, str(script)], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout + r.stderr


def test_a_flapping_bus_keeps_backing_off():
    channel = f"uvms_flap_{uuid.uuid4().hex}"
    t = [0.0]
    cfg = ReopenConfig(True, 0.1, 1.0, 2.0)
    bus = ResilientBus(lambda: can.Bus(interface="virtual", channel=channel), cfg, clock=lambda: t[0])
    delays = []
    for _ in range(5):
        bus.bus.shutdown()  # fails right after each reopen
        with pytest.raises(can.CanOperationError):
            bus.recv(0.0)
        delays.append(round(bus.next_attempt - t[0], 9))
        t[0] = bus.next_attempt
        assert bus.recv(0.0) is None and bus.is_up  # reopened
    assert delays == [0.1, 0.2, 0.4, 0.8, 1.0]
    t[0] += 5.0  # up for longer than max: the next outage starts from initial again
    bus.bus.shutdown()
    with pytest.raises(can.CanOperationError):
        bus.recv(0.0)
    assert round(bus.next_attempt - t[0], 9) == 0.1
    assert bus.outages == 6 and bus.reopens == 5
    bus.shutdown()
