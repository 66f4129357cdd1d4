"""VESC CAN codec (gateway.vesc) against the VESC firmware's documentation and source.

References (github.com/vedderb/bldc, checked at commit b9d287b3):
* documentation/comm_can.md, "Single-Frame (simple) Commands": "the command CAN_PACKET_SET_CURRENT
  has command id 1 and scaling 1000. The CAN-frame for setting the current to 51 A on VESC ID 23
  would look like: ID 0x0117, B0..B3 = 0x00 0x00 0xC7 0x38".
* comm/comm_can.c: comm_can_set_current() sends (int32_t)(current * 1000.0),
  comm_can_set_rpm() sends (int32_t)rpm, comm_can_send_status1() sends
  int32 rpm, int16 (current * 1e1), int16 (duty * 1e3), all big-endian (buffer_append_int32/16);
  decode_msg() reads them back with buffer_get_float32(data8, 1e3 / 1e0, ...).
The other byte strings below are worked out by hand from those C expressions.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway import vesc

# database=None: no .hypothesis/ directory in the work tree
SETTINGS = settings(max_examples=200, deadline=None, database=None)
ids = st.integers(0, 255)


def test_comm_can_md_example_51_amps_on_vesc_23():
    assert vesc.encode_set_current(23, 51.0) == (0x0117, bytes([0x00, 0x00, 0xC7, 0x38]))
    assert vesc.decode(0x0117, bytes([0x00, 0x00, 0xC7, 0x38])) == vesc.SetCurrent(23, 51.0)


@pytest.mark.parametrize("frame, expected", [
    # (int32_t)(-2.5 * 1000.0) = -2500 = 0xFFFFF63C
    (vesc.encode_set_current(1, -2.5), (0x0101, bytes.fromhex("FFFFF63C"))),
    # (int32_t)(0.0009 * 1000.0) = 0: the cast truncates toward zero
    (vesc.encode_set_current(2, 0.0009), (0x0102, bytes(4))),
    (vesc.encode_set_current(2, -0.0009), (0x0102, bytes(4))),
    # (int32_t)rpm: SET_RPM is in ERPM with scale 1 (the .md table's "1000" is not what the code does)
    (vesc.encode_set_rpm(5, -12000.0), (0x0305, bytes.fromhex("FFFFD120"))),
    (vesc.encode_set_rpm(255, 5000.7), (0x03FF, bytes.fromhex("00001388"))),
    # STATUS: 25000 ERPM, (int16_t)(-12.34 * 1e1) = -123, (int16_t)(0.456 * 1e3) = 456
    (vesc.encode_status(7, 25000, -12.34, 0.456), (0x0907, bytes.fromhex("000061A8FF8501C8"))),
])
def test_frames_worked_out_from_comm_can_c(frame, expected):
    assert frame == expected


def test_decode_status_scales_back():
    s = vesc.decode(0x0907, bytes.fromhex("000061A8FF8501C8"))
    assert s == vesc.Status(7, 25000, -12.3, 0.456)


def test_can_id_layout():
    assert vesc.can_id(vesc.STATUS, 0x42) == 0x0942
    assert vesc.parse_can_id(0x0942) == (9, 0x42)
    assert vesc.parse_can_id(0x10942) is None  # bits 28..16 are unused
    with pytest.raises(ValueError, match="controller_id"):
        vesc.can_id(1, 256)
    with pytest.raises(ValueError, match="command"):
        vesc.can_id(-1, 1)


def test_saturation_and_nan():
    assert vesc.encode_set_current(1, 1e12)[1] == bytes.fromhex("7FFFFFFF")
    assert vesc.encode_status(1, 0, -1e6, 50.0)[1] == bytes.fromhex("000000008000" "7FFF")
    with pytest.raises(ValueError, match="current"):
        vesc.encode_set_current(1, float("nan"))


@pytest.mark.parametrize("can_id, data", [
    (0x0117, bytes(6)),  # SET_CURRENT with off-delay: the firmware's sender and receiver disagree
    (0x0117, bytes(3)),
    (0x0317, bytes(5)),
    (0x0917, bytes(7)),
    (0x0217, bytes(4)),  # SET_CURRENT_BRAKE: not ours
    (0x1_0117, bytes(4)),
    (-1, bytes(4)),
])
def test_decode_returns_none_for_what_it_does_not_know(can_id, data):
    assert vesc.decode(can_id, data) is None


@SETTINGS
@given(ids, st.floats(-2e6, 2e6))
def test_set_current_round_trip_within_a_milliamp(cid, current):
    out = vesc.decode(*vesc.encode_set_current(cid, current))
    assert out.controller_id == cid
    assert abs(out.current - current) < 1e-3
    assert abs(out.current) <= abs(current)  # truncation toward zero


@SETTINGS
@given(ids, st.integers(-(2**31), 2**31 - 1))
def test_set_rpm_round_trip(cid, erpm):
    assert vesc.decode(*vesc.encode_set_rpm(cid, erpm)) == vesc.SetRpm(cid, erpm)


@SETTINGS
@given(ids, st.integers(-(2**31), 2**31 - 1), st.floats(-3276.7, 3276.7), st.floats(-1.0, 1.0))
def test_status_round_trip_within_resolution(cid, erpm, current, duty):
    out = vesc.decode(*vesc.encode_status(cid, erpm, current, duty))
    assert (out.controller_id, out.erpm) == (cid, erpm)
    assert abs(out.current - current) < 0.1 + 1e-9
    assert abs(out.duty - duty) < 1e-3 + 1e-12


@SETTINGS
@given(st.integers(-10, 2**30), st.binary(max_size=9))
def test_decode_never_raises(can_id, data):
    out = vesc.decode(can_id, data)
    assert out is None or isinstance(out, (vesc.SetCurrent, vesc.SetRpm, vesc.Status))
