"""uvms MAVLink dialect (gateway.mavlink): generation, ids, packing, UDP loopback and signing."""

from __future__ import annotations

import math
import socket
import struct
import time

import pytest

from gateway import mavlink as gm

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))
T0 = 500_000_000_000  # a fixed signing timestamp (10 us units since 2015), for determinism


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("mavlink_cache")


@pytest.fixture(scope="module")
def mod(cache):
    return gm.load_dialect(cache_dir=cache)


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def same(a, b) -> bool:
    return all((math.isnan(x) and math.isnan(y)) or x == y for x, y in zip(a, b, strict=True))


# --------------------------------------------------------------------------- generation and ids
def test_generation_is_cached_and_loaded_explicitly(mod, cache):
    path = gm.generate(cache_dir=cache)
    assert path.parent == cache and path.name == f"uvms_{gm.dialect_key()}.py"
    mtime = path.stat().st_mtime_ns
    assert gm.load_dialect(cache_dir=cache) is mod
    assert path.stat().st_mtime_ns == mtime  # not regenerated
    assert mod.__name__.startswith("gateway._mavlink_uvms_")
    assert mod.WIRE_PROTOCOL_VERSION == "2.0"
    assert mod.MAVLINK_IGNORE_CRC == 0
    for name, msg_id in gm.MESSAGE_IDS.items():
        assert getattr(mod, f"MAVLINK_MSG_ID_{name}") == msg_id
        assert mod.mavlink_map[msg_id].msgname == name


def test_our_ids_are_unused_by_common_and_every_shipped_dialect(mod):
    from pymavlink.dialects.v20 import all as all_dialects
    from pymavlink.dialects.v20 import common

    ours = set(gm.MESSAGE_IDS.values())
    assert not ours & set(common.mavlink_map)
    assert not ours & set(all_dialects.mavlink_map)
    assert set(mod.mavlink_map) == set(common.mavlink_map) | ours  # common is included whole


def test_mavgen_rejects_a_duplicate_id(tmp_path):
    xml = gm.DIALECT_XML.read_text().replace('id="61001"', 'id="30"')  # ATTITUDE's id
    bad = tmp_path / "dup.xml"
    bad.write_text(xml)
    with pytest.raises(gm.DialectError, match="Duplicate message id 30"):
        gm.generate(bad, cache_dir=tmp_path / "cache")


def test_mavgen_rejects_a_schema_violation(tmp_path):
    xml = gm.DIALECT_XML.read_text().replace('units="ms"', 'units="fortnights"', 1)
    bad = tmp_path / "units.xml"
    bad.write_text(xml)
    with pytest.raises(gm.DialectError):
        gm.generate(bad, cache_dir=tmp_path / "cache")


# --------------------------------------------------------------------------- pack / parse
def test_joint_state_packed_by_one_instance_parses_in_another(mod):
    a, b = gm.new_mavlink(mod, 1, 1), gm.new_mavlink(mod, 255, 190)
    pos, vel, eff = [0.1, -1.2, 2.5, 0.0, 3.1], [0.01, 0.02, -0.03, 0.0, 1e-6], [1.5, -2.0, 0.0, 4.0, 9.0]
    msgs = gm.parse(b, gm.pack(a, gm.joint_state_message(mod, 123456, pos, vel, eff)))
    assert [m.get_type() for m in msgs] == ["JOINT_STATE"]
    m = msgs[0]
    assert (m.get_srcSystem(), m.get_srcComponent(), m.count) == (1, 1, 5)
    assert all(math.isnan(x) for x in m.position[5:])  # unused entries are NaN
    js = gm.read_joint_state(m)
    assert js.time_boot_ms == 123456
    assert same(js.position, [f32(x) for x in pos])
    assert same(js.velocity, [f32(x) for x in vel])
    assert same(js.effort, [f32(x) for x in eff])


def test_joint_command_and_controller_status_round_trip(mod):
    a, b = gm.new_mavlink(mod, 255, 190), gm.new_mavlink(mod, 1, 1)
    cmd = gm.joint_command_message(mod, 42, 1, 1, gm.MODE_VELOCITY, [0.5, -0.25, 0.125])
    st = gm.controller_status_message(mod, 43, mod.UVMS_CONTROLLER_TYPE_DOB,
                                      mod.UVMS_FAILSAFE_STATE_DEGRADED,
                                      [1.0, 2.0, -3.0, 0.5, 0.25, -0.125], [0.01, 0.0, -0.02, 0.1, 0.0, 3.0],
                                      0b1000_0001)
    got = gm.parse(b, gm.pack(a, cmd) + gm.pack(a, st))
    assert [m.get_type() for m in got] == ["JOINT_COMMAND", "UVMS_CONTROLLER_STATUS"]
    assert [m.get_seq() for m in got] == [0, 1]
    assert gm.read_joint_command(got[0]) == gm.JointCommand(42, 1, 1, gm.MODE_VELOCITY, (0.5, -0.25, 0.125))
    s = gm.read_controller_status(got[1])
    assert (s.time_boot_ms, s.controller_type, s.failsafe_state, s.thruster_failed) == (43, 1, 1, 0x81)
    assert same(s.d_hat, [1.0, 2.0, -3.0, 0.5, 0.25, -0.125])
    assert same(s.e, [f32(x) for x in (0.01, 0.0, -0.02, 0.1, 0.0, 3.0)])


def test_helpers_check_counts_and_modes(mod):
    with pytest.raises(gm.MessageError, match="JOINT_STATE.count: expected 0..8, got 9"):
        gm.joint_state_message(mod, 0, [0.0] * 9)
    with pytest.raises(gm.MessageError, match="JOINT_STATE.velocity: expected 2 values"):
        gm.joint_state_message(mod, 0, [0.0, 1.0], [0.0])
    with pytest.raises(gm.MessageError, match="JOINT_COMMAND.mode"):
        gm.joint_command_message(mod, 0, 1, 1, 0, [0.0])
    with pytest.raises(gm.MessageError, match="UVMS_CONTROLLER_STATUS.d_hat: expected 6 values"):
        gm.controller_status_message(mod, 0, 0, 0, [0.0] * 5, [0.0] * 6, 0)


def test_readers_reject_what_the_dialect_does_not_allow(mod):
    a, b = gm.new_mavlink(mod, 255, 190), gm.new_mavlink(mod, 1, 1)
    zero_mode = mod.MAVLink_joint_command_message(0, 1, 1, 1, 0, [0.0] * 8)
    too_many = mod.MAVLink_joint_state_message(0, 9, [0.0] * 8, [0.0] * 8, [0.0] * 8)
    m1, m2 = gm.parse(b, gm.pack(a, zero_mode) + gm.pack(a, too_many))
    with pytest.raises(gm.MessageError, match="JOINT_COMMAND.mode"):
        gm.read_joint_command(m1)
    with pytest.raises(gm.MessageError, match="JOINT_STATE.count"):
        gm.read_joint_state(m2)


# --------------------------------------------------------------------------- UDP loopback
def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_joint_state_and_attitude_over_loopback_udp(mod):
    port = free_udp_port()
    rx = gm.connect(f"udpin:127.0.0.1:{port}", mod, source_system=255, source_component=190)
    tx = gm.connect(f"udpout:127.0.0.1:{port}", mod, source_system=1, source_component=1)
    try:
        pos = [0.25, -0.5, 1.0, 1.5]
        tx.mav.send(gm.joint_state_message(mod, 1000, pos, [0.0] * 4, [2.0] * 4))
        tx.mav.attitude_send(1001, 0.1, -0.2, 3.0, 0.01, 0.02, 0.03)
        got = {}
        deadline = time.monotonic() + 5.0
        while len(got) < 2 and time.monotonic() < deadline:
            m = rx.recv_match(type=["JOINT_STATE", "ATTITUDE"], blocking=True, timeout=0.5)
            if m is not None:
                got[m.get_type()] = m
        assert set(got) == {"JOINT_STATE", "ATTITUDE"}
        js = gm.read_joint_state(got["JOINT_STATE"])
        assert js.time_boot_ms == 1000 and same(js.position, pos) and same(js.effort, [2.0] * 4)
        att = got["ATTITUDE"]
        assert att.time_boot_ms == 1001
        assert (att.roll, att.pitch, att.yaw) == (f32(0.1), f32(-0.2), f32(3.0))
        assert got["ATTITUDE"].get_srcSystem() == 1
        assert rx.mav is not None and type(rx.mav).__module__ == mod.__name__  # still our dialect
    finally:
        tx.close()
        rx.close()


# --------------------------------------------------------------------------- signing
def signed_pair(mod, **rx_kwargs):
    tx, rx = gm.new_mavlink(mod, 255, 190), gm.new_mavlink(mod, 1, 1)
    gm.enable_signing(tx, KEY, link_id=3, timestamp=T0)
    gm.enable_signing(rx, KEY, timestamp=T0, **rx_kwargs)
    return tx, rx


def command(mod):
    return gm.joint_command_message(mod, 7, 1, 1, gm.MODE_POSITION, [0.1, 0.2])


def test_signed_message_is_accepted(mod):
    tx, rx = signed_pair(mod)
    (m,) = gm.parse(rx, gm.pack(tx, command(mod)))
    assert m.get_type() == "JOINT_COMMAND" and m.get_signed() and m.get_link_id() == 3
    assert rx.signing.goodsig_count == 1 and rx.signing.reject_count == 0


def test_unsigned_message_is_rejected(mod):
    _, rx = signed_pair(mod)
    plain = gm.new_mavlink(mod, 255, 190)
    (m,) = gm.parse(rx, gm.pack(plain, command(mod)))
    assert m.get_type() == "BAD_DATA"
    assert rx.signing.reject_count == 1


def test_wrongly_signed_message_is_rejected(mod):
    _, rx = signed_pair(mod)
    intruder = gm.new_mavlink(mod, 255, 190)
    gm.enable_signing(intruder, OTHER_KEY, link_id=3, timestamp=T0 + 10)
    (m,) = gm.parse(rx, gm.pack(intruder, command(mod)))
    assert m.get_type() == "BAD_DATA"
    assert rx.signing.badsig_count == 1 and rx.signing.reject_count == 1


def test_replayed_message_is_rejected(mod):
    tx, rx = signed_pair(mod)
    buf = gm.pack(tx, command(mod))
    assert gm.parse(rx, buf)[0].get_type() == "JOINT_COMMAND"
    assert gm.parse(rx, buf)[0].get_type() == "BAD_DATA"  # same timestamp: a replay


def test_allow_unsigned_only_for_listed_ids(mod):
    _, rx = signed_pair(mod, allow_unsigned={mod.MAVLINK_MSG_ID_RADIO_STATUS})
    plain = gm.new_mavlink(mod, 255, 190)
    radio = mod.MAVLink_radio_status_message(200, 190, 0, 50, 40, 0, 0)
    got = gm.parse(rx, gm.pack(plain, radio) + gm.pack(plain, command(mod)))
    assert [m.get_type() for m in got] == ["RADIO_STATUS", "BAD_DATA"]


def test_signing_arguments_are_checked(mod):
    mav = gm.new_mavlink(mod, 1, 1)
    with pytest.raises(ValueError, match="secret_key: expected 32 bytes, got 16"):
        gm.enable_signing(mav, bytes(16))
    with pytest.raises(ValueError, match="link_id"):
        gm.enable_signing(mav, KEY, link_id=256)
    assert gm.signing_timestamp(gm.SIGNING_EPOCH_UNIX + 1.0) == 100_000
