"""MAVLink 2 signing in the gateway: the key in the configuration (hex or file), and over real
pymavlink UDP loopback a signed ground station, an unsigned sender and a wrong-key sender, all
claiming the ground station's system id: with signing on only the signed one arms and sets goals
(the others are rejected and counted); with signing off the same messages are obeyed."""

from __future__ import annotations

import time

import pytest

from gateway import mavlink as gm
from gateway.config import parse_config
from gateway.safety import State
from uvms_fmu.errors import ConfigError

from gateway_rig import GCS, Rig, drain, example_dict

KEY = bytes(range(100, 132))
WRONG = bytes(range(1, 33))


def make_config(fmu_path, signing=None):
    d = example_dict(fmu_path)
    d["planner"] = {"mode": "vehicle", "duration": 1.0}
    if signing is not None:
        d["mavlink"]["signing"] = signing
    return parse_config(d, "signed.toml")


# --------------------------------------------------------------------------- configuration
def test_key_from_hex_or_file(fmu, tmp_path):
    c = make_config(fmu, {"key": KEY.hex()})
    assert c.mavlink.signing.key == KEY and c.mavlink.signing.link_id == 0
    assert not c.mavlink.signing.unsigned_sensors
    assert KEY.hex() not in repr(c)  # the key is never printed
    raw = tmp_path / "raw.key"
    raw.write_bytes(KEY)
    hexf = tmp_path / "hex.key"
    hexf.write_text(KEY.hex().upper() + "\n")
    for f in (raw, hexf):
        assert make_config(fmu, {"key_file": str(f), "link_id": 3}).mavlink.signing.key == KEY
    short = tmp_path / "short.key"
    short.write_bytes(KEY[:31])
    secret = "zz" + KEY.hex()[2:]
    for signing, field, text in [({"key": KEY.hex()[:-2]}, "mavlink.signing.key", "62 characters"),
                                 ({"key": secret}, "mavlink.signing.key", "64 characters"),
                                 ({"key": 5}, "mavlink.signing.key", "a int"),
                                 ({}, "mavlink.signing.key", "neither"),
                                 ({"key": KEY.hex(), "key_file": str(raw)}, "mavlink.signing.key", "both"),
                                 ({"key_file": str(short)}, "mavlink.signing.key_file", "31 bytes"),
                                 ({"key_file": str(tmp_path / "none")}, "mavlink.signing.key_file", "readable"),
                                 ({"key": KEY.hex(), "link_id": 256}, "mavlink.signing.link_id", "256"),
                                 ({"key": KEY.hex(), "extra": 1}, "mavlink.signing.extra", "unknown")]:
        with pytest.raises(ConfigError) as ei:
            make_config(fmu, signing)
        assert ei.value.field == field and text in str(ei.value), str(ei.value)
        assert secret not in str(ei.value) and KEY.hex() not in str(ei.value)


# --------------------------------------------------------------------------- over UDP
class Senders:
    """Three connections to the gateway that all claim to be the ground station (system 255)."""

    def __init__(self, rig, dialect):
        port = rig.gw_mav.port.getsockname()[1]
        mk = lambda: gm.connect(f"udpout:127.0.0.1:{port}", dialect, source_system=GCS,  # noqa: E731
                                source_component=191)
        self.rig, self.unsigned, self.wrong = rig, mk(), mk()
        gm.enable_signing(self.wrong.mav, WRONG)

    def close(self):
        self.unsigned.close()
        self.wrong.close()

    def goal(self, conn, x):
        conn.mav.send(self.rig.dialect.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0, x, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0.0, 0))
        time.sleep(0.002)


def rig_with(fmu, dialect, signing, gcs_signed):
    r = Rig(make_config(fmu, signing), dialect)
    if gcs_signed:
        gm.enable_signing(r.gcs.mav, KEY)
    r.gw.configure()
    return r, Senders(r, dialect)


def test_signing_on_only_the_signed_ground_station_commands(fmu, dialect):
    r, s = rig_with(fmu, dialect, {"key": KEY.hex()}, gcs_signed=True)
    try:
        gw = r.gw
        for _ in range(3):
            r.cycle()
        assert gw.values["eta[4]"] == pytest.approx(0.01)  # signed sensors are read
        for conn in (s.unsigned, s.wrong):
            r.command(True, conn)
            s.goal(conn, 2.0)
            r.cycle()
            assert gw.state is State.DISARMED
        assert gw.stats["signing_rejected_commands"] == 2 and gw.stats["signing_rejected_goals"] == 2
        assert gw.stats["goals"] == 0 and gw.trajectory is None
        assert any("rejected: unsigned or wrongly signed" in e for e in gw.errors)
        # unsigned sensors are not read either (unsigned_sensors = false)
        before = gw.values["eta[4]"]
        s.unsigned.mav.send(dialect.MAVLink_attitude_message(0, 0.3, 0, 0, 0, 0, 0))
        time.sleep(0.002)
        r.cycle(sensors=False)
        assert gw.values["eta[4]"] == before and gw.stats["signing_rejected_other"] >= 1
        # a correct signature from a system that is not a ground station does not command either
        gm.enable_signing(r.rogue.mav, KEY)
        r.command(True, r.rogue)
        s.goal(r.rogue, 2.0)
        r.cycle()
        assert gw.state is State.DISARMED and gw.stats["arm_denied"] == 1 and gw.stats["goal_denied"] == 1
        # the signed ground station
        r.command(True)
        r.cycle()
        assert gw.state is State.ARMED
        acks = drain(r.gcs, "COMMAND_ACK")
        assert acks and acks[-1].result == 0 and acks[-1].get_signed()  # we sign what we send
        s.goal(r.gcs, 1.5)
        r.cycle()
        assert gw.stats["goals"] == 1 and gw.trajectory is not None
        assert gw.stats["signing_rejected_commands"] == 2 and gw.stats["signing_rejected_goals"] == 2
    finally:
        s.close()
        r.close()


def test_unsigned_sensors_accepted_when_configured(fmu, dialect):
    r, s = rig_with(fmu, dialect, {"key": KEY.hex(), "unsigned_sensors": True}, gcs_signed=False)
    try:
        gw = r.gw
        for _ in range(3):
            r.cycle()  # the sensors come unsigned from r.gcs
        assert gw.values["eta[4]"] == pytest.approx(0.01) and gw.stats["sensor_rejected"] == 0
        r.command(True)  # but its unsigned arm is not obeyed
        s.goal(s.unsigned, 1.0)
        r.cycle()
        assert gw.state is State.DISARMED
        assert gw.stats["signing_rejected_commands"] == 1 and gw.stats["signing_rejected_goals"] == 1
    finally:
        s.close()
        r.close()


def test_signing_off_accepts_the_same_messages(fmu, dialect):
    r, s = rig_with(fmu, dialect, None, gcs_signed=False)
    try:
        gw = r.gw
        for _ in range(3):
            r.cycle()
        r.command(True, s.unsigned)
        r.cycle()
        assert gw.state is State.ARMED
        s.goal(s.unsigned, 1.0)
        r.cycle()
        s.goal(s.wrong, 2.0)  # a signature nobody checks: accepted too
        r.cycle()
        assert gw.stats["goals"] == 2
        assert sum(v for k, v in gw.stats.items() if k.startswith("signing_")) == 0
    finally:
        s.close()
        r.close()
