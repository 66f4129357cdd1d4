"""DroneCAN codec (gateway.dronecan), checked against the `dronecan` package as independent codec.

`dronecan` (pydronecan 1.0.27) is used only as a DSDL oracle: `Transfer(...).to_frames()` encodes
and `Transfer().from_frames(frames)` decodes, with its own bit packer, CRC and DSDL parser.
"""

from __future__ import annotations

import math
import struct
import time

import dronecan
import pytest
from dronecan.transport import Frame as DcFrame
from dronecan.transport import Transfer as DcTransfer
from hypothesis import given, settings
from hypothesis import strategies as st

from gateway import dronecan as dc

# database=None: no .hypothesis/ directory in the work tree
SETTINGS = settings(max_examples=150, deadline=None, database=None)

node_ids = st.integers(1, 127)
transfer_ids = st.integers(0, 31)
priorities = st.integers(0, 31)
int14 = st.integers(dc.RAW_COMMAND_MIN, dc.RAW_COMMAND_MAX)
any_float = st.floats(allow_nan=True, allow_infinity=True)
esc_status = st.builds(
    dc.EscStatus,
    error_count=st.integers(0, 2**32 - 1),
    voltage=any_float, current=any_float, temperature=any_float,
    rpm=st.integers(-(2**17), 2**17 - 1),
    power_rating_pct=st.integers(0, 127),
    esc_index=st.integers(0, 31),
)
node_status = st.builds(
    dc.NodeStatus,
    uptime_sec=st.integers(0, 2**32 - 1), health=st.integers(0, 3), mode=st.integers(0, 7),
    sub_mode=st.integers(0, 7), vendor_specific_status_code=st.integers(0, 2**16 - 1),
)

RawCommandMsg = dronecan.uavcan.equipment.esc.RawCommand
StatusMsg = dronecan.uavcan.equipment.esc.Status
NodeStatusMsg = dronecan.uavcan.protocol.NodeStatus


# --------------------------------------------------------------------------- helpers
def dc_decode(frames):
    """Decode our frames with the dronecan package."""
    t = DcTransfer()
    t.from_frames([DcFrame(can_id, data) for can_id, data in frames])
    return t


def dc_encode(msg, src, tid, prio):
    """Frames of a message encoded by the dronecan package, as (can_id, bytes)."""
    t = DcTransfer(transfer_id=tid, source_node_id=src, payload=msg, transfer_priority=prio)
    return [(f.message_id, bytes(f.bytes)) for f in t.to_frames()]


def reassemble(frames, r=None, t0=0.0):
    r = r or dc.Reassembler()
    out = None
    for i, (can_id, data) in enumerate(frames):
        out = r.feed(can_id, data, t0 + 1e-4 * i)
        if i < len(frames) - 1:
            assert out is None, out
    return out


def same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def f16(x: float) -> float:
    """The float16 value the dronecan package sends for x (its own converter)."""
    return dronecan.transport.f32_from_f16(dronecan.transport.f16_from_f32(
        max(-65504.0, min(65504.0, x)) if not math.isnan(x) else x))


# --------------------------------------------------------------------------- types and ids
@pytest.mark.parametrize("dtype", list(dc.DATA_TYPES.values()), ids=lambda t: t.name)
def test_ids_and_signatures_match_the_dronecan_dsdl(dtype):
    ref = dronecan.TYPENAMES[dtype.name]
    assert ref.default_dtid == dtype.data_type_id
    assert ref.get_data_type_signature() == dtype.signature
    assert ref.base_crc == dtype.crc_seed  # CRC of the signature, the seed of the transfer CRC


def test_crc16_ccitt_false_check_value():
    assert dc.crc16_ccitt_false(b"123456789") == 0x29B1
    assert dc.crc16_ccitt_false(b"56789", dc.crc16_ccitt_false(b"1234")) == 0x29B1


@SETTINGS
@given(st.binary(max_size=64), st.integers(0, 2**64 - 1))
def test_transfer_crc_matches_dronecan(payload, signature):
    seed = dronecan.dsdl.common.crc16_from_bytes(signature.to_bytes(8, "little"))
    assert dc.transfer_crc(signature, payload) == dronecan.dsdl.common.crc16_from_bytes(payload, seed)


@SETTINGS
@given(priorities, st.integers(0, 0xFFFF), node_ids)
def test_message_can_id_matches_dronecan(prio, dtid, src):
    t = DcTransfer(transfer_id=0, source_node_id=src, transfer_priority=prio)
    t.data_type_id = dtid
    can_id = dc.message_can_id(prio, dtid, src)
    assert can_id == t.message_id
    assert can_id <= dc.CAN_EXT_ID_MASK
    assert dc.parse_can_id(can_id) == dc.CanId(prio, dtid, False, src)


@SETTINGS
@given(st.integers(0, dc.CAN_EXT_ID_MASK))
def test_parse_can_id_agrees_with_dronecan_on_any_id(can_id):
    t = DcTransfer()
    t.message_id = can_id
    ours = dc.parse_can_id(can_id)
    assert ours.priority == t.transfer_priority
    assert ours.service == t.service_not_message
    assert ours.source_node_id == t.source_node_id
    assert ours.data_type_id == t.data_type_id
    if ours.service:
        assert (ours.dest_node_id, ours.request) == (t.dest_node_id, t.request_not_response)
    elif ours.source_node_id == 0:
        assert ours.discriminator == t.discriminator


@pytest.mark.parametrize("bad", [dict(priority=32), dict(data_type_id=0x10000), dict(source_node_id=0),
                                 dict(source_node_id=128)])
def test_message_can_id_rejects_out_of_range_fields(bad):
    args = dict(priority=7, data_type_id=1030, source_node_id=10) | bad
    with pytest.raises(ValueError, match=next(iter(bad))):
        dc.message_can_id(**args)


@SETTINGS
@given(st.booleans(), st.booleans(), st.booleans(), transfer_ids)
def test_tail_byte_round_trip_and_layout(start, end, toggle, tid):
    b = dc.tail_byte(start, end, toggle, tid)
    assert dc.parse_tail(b) == (start, end, toggle, tid)
    f = DcFrame(0, bytes([b]))
    assert (f.start_of_transfer, f.end_of_transfer, f.toggle, f.transfer_key[1]) == (start, end, toggle, tid)


# --------------------------------------------------------------------------- RawCommand
def test_eight_esc_raw_command_is_14_bytes_in_3_frames():
    cmd = [8191, -8192, 0, 1, -1, 4000, -4000, 123]
    frames = dc.encode_raw_command(cmd, source_node_id=10, transfer_id=3)
    assert len(dc.pack_raw_command(cmd)) == 14
    assert len(frames) == 3 == dc.frame_count(14)
    assert [len(d) for _, d in frames] == [8, 8, 3]  # 2 CRC + 14 payload bytes + 3 tail bytes
    assert frames == dc_encode(RawCommandMsg(cmd=cmd), 10, 3, dc.PRIORITY_ESC_COMMAND)
    assert reassemble(frames).decode() == tuple(cmd)


@pytest.mark.parametrize("n, nbytes, nframes", [(0, 0, 1), (1, 2, 1), (4, 7, 1), (5, 9, 2), (8, 14, 3),
                                                 (20, 35, 6)])
def test_raw_command_sizes(n, nbytes, nframes):
    payload = dc.pack_raw_command([100] * n)
    assert len(payload) == nbytes == dc.raw_command_payload_len(n)
    assert len(dc.encode_raw_command([100] * n, source_node_id=1, transfer_id=0)) == nframes


@SETTINGS
@given(st.lists(int14, max_size=20), node_ids, transfer_ids, priorities)
def test_raw_command_ours_decoded_by_dronecan(cmd, src, tid, prio):
    frames = dc.encode_raw_command(cmd, source_node_id=src, transfer_id=tid, priority=prio)
    t = dc_decode(frames)
    assert list(t.payload.cmd) == cmd
    assert (t.source_node_id, t.transfer_id, t.transfer_priority, t.data_type_id) == (src, tid, prio, 1030)


@SETTINGS
@given(st.lists(int14, max_size=20), node_ids, transfer_ids, priorities)
def test_raw_command_dronecan_frames_decoded_by_ours(cmd, src, tid, prio):
    frames = dc_encode(RawCommandMsg(cmd=cmd), src, tid, prio)
    assert dc.encode_raw_command(cmd, source_node_id=src, transfer_id=tid, priority=prio) == frames
    got = reassemble(frames)
    assert isinstance(got, dc.Transfer)
    assert (got.source_node_id, got.transfer_id, got.priority) == (src, tid, prio)
    assert got.decode() == tuple(cmd)


@SETTINGS
@given(st.lists(st.integers(-(2**20), 2**20), max_size=20))
def test_raw_command_saturates_like_dronecan(cmd):
    ours = dc.pack_raw_command(cmd)
    assert ours == DcTransfer(payload=RawCommandMsg(cmd=cmd), source_node_id=1).payload
    assert dc.unpack_raw_command(ours) == tuple(max(-8192, min(8191, c)) for c in cmd)


def test_raw_command_more_than_20_is_an_error():
    with pytest.raises(ValueError, match="RawCommand.cmd: expected at most 20"):
        dc.pack_raw_command([0] * 21)


def test_raw_command_payload_lengths_that_fit_no_count():
    valid = {dc.raw_command_payload_len(n) for n in range(21)}
    for n in range(0, 40):
        assert (dc.unpack_raw_command(bytes(n)) is not None) == (n in valid)


# --------------------------------------------------------------------------- Status
@SETTINGS
@given(esc_status, node_ids, transfer_ids, priorities)
def test_esc_status_ours_decoded_by_dronecan(s, src, tid, prio):
    frames = dc.encode_esc_status(s, source_node_id=src, transfer_id=tid, priority=prio)
    assert len(frames) == 3
    p = dc_decode(frames).payload
    assert (p.error_count, p.rpm, p.power_rating_pct, p.esc_index) == \
        (s.error_count, s.rpm, s.power_rating_pct, s.esc_index)
    for name in ("voltage", "current", "temperature"):
        assert same_float(getattr(p, name), f16(getattr(s, name))), name


@SETTINGS
@given(esc_status, node_ids, transfer_ids, priorities)
def test_esc_status_dronecan_frames_decoded_by_ours(s, src, tid, prio):
    msg = StatusMsg(error_count=s.error_count, voltage=s.voltage, current=s.current,
                    temperature=s.temperature, rpm=s.rpm, power_rating_pct=s.power_rating_pct,
                    esc_index=s.esc_index)
    frames = dc_encode(msg, src, tid, prio)
    assert dc.encode_esc_status(s, source_node_id=src, transfer_id=tid, priority=prio) == frames
    got = reassemble(frames).decode()
    assert isinstance(got, dc.EscStatus)
    assert (got.error_count, got.rpm, got.power_rating_pct, got.esc_index) == \
        (s.error_count, s.rpm, s.power_rating_pct, s.esc_index)
    for name in ("voltage", "current", "temperature"):
        assert same_float(getattr(got, name), getattr(msg, name)), name


@SETTINGS
@given(esc_status)
def test_esc_status_round_trip_is_exact_after_float16_quantisation(s):
    once = dc.unpack_esc_status(dc.pack_esc_status(s))
    twice = dc.unpack_esc_status(dc.pack_esc_status(once))
    assert dc.pack_esc_status(once) == dc.pack_esc_status(s)
    assert (once.error_count, once.rpm, once.power_rating_pct, once.esc_index) == \
        (s.error_count, s.rpm, s.power_rating_pct, s.esc_index)
    for name in ("voltage", "current", "temperature"):
        assert same_float(getattr(once, name), getattr(twice, name))


@SETTINGS
@given(st.floats(-65504.0, 65504.0))
def test_float16_is_within_half_an_ulp(x):
    """Within range, the wire value is the nearest half (ties away from zero: libcanard's rule)."""
    y = dc.float_from_float16_bits(dc.float16_bits(x))
    x32 = struct.unpack("<f", struct.pack("<f", x))[0]  # the converter works on float32
    nearest = struct.unpack("<e", struct.pack("<e", x32))[0]  # IEEE ties-to-even
    assert y == nearest or abs(y - x32) == abs(nearest - x32)


def test_float16_special_values_match_dronecan():
    for x in (0.0, -0.0, 1.0, -2.0, 65504.0, 65519.0, 1e6, -1e6, math.inf, -math.inf, math.nan,
              6e-8, 2.0**-24, 2.0**-25, 1.0 + 2.0**-11):
        clamped = x if math.isnan(x) else max(-65504.0, min(65504.0, x))
        assert dc.float16_bits(x) == dronecan.transport.f16_from_f32(clamped), x
    assert dc.float16_bits(math.inf) == 0x7BFF  # saturated to 65504, as DSDL "saturated" says
    assert dc.float16_bits(math.nan) == 0x7FFF


def test_esc_status_fields_saturate_like_dronecan():
    s = dc.EscStatus(2**40, 1e9, -1e9, math.inf, 10**9, 500, 99)
    msg = StatusMsg(error_count=2**40, voltage=1e9, current=-1e9, temperature=math.inf, rpm=10**9,
                    power_rating_pct=500, esc_index=99)
    assert dc.pack_esc_status(s) == DcTransfer(payload=msg, source_node_id=1).payload
    got = dc.unpack_esc_status(dc.pack_esc_status(s))
    assert got == dc.EscStatus(2**32 - 1, 65504.0, -65504.0, 65504.0, 2**17 - 1, 127, 31)


# --------------------------------------------------------------------------- NodeStatus
@SETTINGS
@given(node_status, node_ids, transfer_ids, priorities)
def test_node_status_both_directions(s, src, tid, prio):
    frames = dc.encode_node_status(s, source_node_id=src, transfer_id=tid, priority=prio)
    assert len(frames) == 1 and len(frames[0][1]) == 8
    p = dc_decode(frames).payload
    assert (p.uptime_sec, p.health, p.mode, p.sub_mode, p.vendor_specific_status_code) == \
        (s.uptime_sec, s.health, s.mode, s.sub_mode, s.vendor_specific_status_code)
    theirs = dc_encode(NodeStatusMsg(uptime_sec=s.uptime_sec, health=s.health, mode=s.mode,
                                     sub_mode=s.sub_mode,
                                     vendor_specific_status_code=s.vendor_specific_status_code),
                       src, tid, prio)
    assert theirs == frames
    assert reassemble(theirs).decode() == s


# --------------------------------------------------------------------------- scaling
def test_commands_from_normalised_fixed_points():
    f = dc.commands_from_normalised
    assert (f(1.0), f(-1.0), f(0.0), f(-0.0)) == (8191, -8191, 0, 0)
    assert (f(0.5), f(-0.5)) == (4095, -4095)  # 4095.5 truncated toward zero
    assert (f(1.0 / 8191), f(0.99 / 8191), f(-0.99 / 8191)) == (1, 0, 0)
    assert (f(2.0), f(-7.0)) == (8191, -8191)  # clamped
    assert (f(math.nan), f(math.inf), f(-math.inf)) == (0, 0, 0)


def test_normalised_from_commands_inverts_exactly_and_handles_the_asymmetric_end():
    for n in range(-8191, 8192):
        c = dc.normalised_from_commands(n)
        assert -1.0 <= c <= 1.0
        assert dc.commands_from_normalised(c) == n
    assert dc.normalised_from_commands(-8192) == -1.0
    assert dc.commands_from_normalised(dc.normalised_from_commands(-8192)) == -8191


@SETTINGS
@given(st.floats(-1.0, 1.0))
def test_commands_from_normalised_truncates_toward_zero(c):
    n = dc.commands_from_normalised(c)
    assert -8191 <= n <= 8191
    assert abs(n) <= abs(c) * 8191 < abs(n) + 1
    assert n == 0 or (n > 0) == (c > 0)
    assert abs(dc.normalised_from_commands(n) - c) < 1.0 / 8191


# --------------------------------------------------------------------------- reassembler rejects
CMD8 = [1000, -1000, 2000, -2000, 3000, -3000, 4000, -4000]


def raw8(tid=0, src=10):
    return dc.encode_raw_command(CMD8, source_node_id=src, transfer_id=tid)


def with_tail(frame, tail):
    can_id, data = frame
    return can_id, data[:-1] + bytes([tail])


def feed_all(r, frames, t0=0.0, dt=1e-4):
    return [r.feed(can_id, data, t0 + dt * i) for i, (can_id, data) in enumerate(frames)]


def assert_rejected(result, reason, r):
    assert isinstance(result, dc.Rejected), result
    assert result.reason is reason
    assert r.rejected[reason] >= 1
    assert r.recent[-1] == result


def test_missing_first_frame():
    r = dc.Reassembler()
    out = feed_all(r, raw8()[1:])
    assert_rejected(out[0], dc.RejectReason.MISSING_FRAME, r)
    assert_rejected(out[1], dc.RejectReason.MISSING_FRAME, r)
    assert r.rejected[dc.RejectReason.MISSING_FRAME] == 2 and r.completed == 0


def test_missing_middle_frame_is_a_toggle_error():
    r = dc.Reassembler()
    f = raw8()
    out = feed_all(r, [f[0], f[2]])
    assert out[0] is None
    assert_rejected(out[1], dc.RejectReason.TOGGLE_ERROR, r)
    assert (r.pending, r.completed) == (0, 0)


def test_missing_last_frame_times_out():
    r = dc.Reassembler(timeout=0.1)
    f = raw8()
    assert feed_all(r, f[:2]) == [None, None]
    assert r.pending == 1
    assert r.expire(0.05) == []
    expired = r.expire(1.0)
    assert [x.reason for x in expired] == [dc.RejectReason.TIMEOUT]
    assert (expired[0].source_node_id, expired[0].data_type_id, expired[0].transfer_id) == (10, 1030, 0)
    assert r.pending == 0 and r.rejected[dc.RejectReason.TIMEOUT] == 1


def test_frame_after_the_timeout_is_rejected():
    r = dc.Reassembler(timeout=0.1)
    f = raw8()
    assert r.feed(*f[0], 0.0) is None
    assert_rejected(r.feed(*f[1], 0.5), dc.RejectReason.TIMEOUT, r)
    assert_rejected(r.feed(*f[2], 0.5001), dc.RejectReason.MISSING_FRAME, r)


def test_stale_partial_is_swept_by_later_traffic():
    r = dc.Reassembler(timeout=0.1)
    f = raw8(tid=1)
    assert r.feed(*f[0], 0.0) is None
    out = feed_all(r, raw8(tid=2), t0=1.0)
    assert out[-1].decode() == tuple(CMD8)
    assert r.pending == 0 and r.rejected[dc.RejectReason.TIMEOUT] == 1


def test_restart_before_the_end_drops_the_old_transfer():
    r = dc.Reassembler()
    f = raw8()
    out = feed_all(r, [f[0], f[1], f[0], f[1], f[2]])
    assert out[:4] == [None] * 4
    assert out[4].decode() == tuple(CMD8)
    assert r.rejected[dc.RejectReason.MISSING_FRAME] == 1  # the abandoned first attempt
    assert r.recent[-1].reason is dc.RejectReason.MISSING_FRAME


def test_toggle_errors():
    r = dc.Reassembler()
    f = raw8()
    flipped = with_tail(f[1], f[1][1][-1] ^ dc.TAIL_TOGGLE)
    out = feed_all(r, [f[0], flipped])
    assert_rejected(out[1], dc.RejectReason.TOGGLE_ERROR, r)
    first_toggled = with_tail(f[0], f[0][1][-1] | dc.TAIL_TOGGLE)
    assert_rejected(r.feed(*first_toggled, 1.0), dc.RejectReason.TOGGLE_ERROR, r)
    duplicated = feed_all(r, [f[0], f[1], f[1]], t0=2.0)
    assert_rejected(duplicated[2], dc.RejectReason.TOGGLE_ERROR, r)
    assert r.rejected[dc.RejectReason.TOGGLE_ERROR] == 3


@pytest.mark.parametrize("frame, index", [(0, 0), (0, 1), (0, 2), (1, 3), (2, 0)],
                         ids=["crc-lo", "crc-hi", "payload0", "payload-mid", "payload-last"])
def test_crc_error(frame, index):
    r = dc.Reassembler()
    f = raw8()
    can_id, data = f[frame]
    bad = bytearray(data)
    bad[index] ^= 0x01
    f[frame] = (can_id, bytes(bad))
    out = feed_all(r, f)
    assert_rejected(out[-1], dc.RejectReason.CRC_ERROR, r)
    assert r.completed == 0


def _multi_frame(payload, dtype, src=10, tid=0):
    """A multi-frame transfer with a valid CRC, even for a payload that would fit one frame."""
    can_id = dc.message_can_id(16, dtype.data_type_id, src)
    if len(payload) > 7:
        return dc.frames_from_payload(payload, can_id, tid, dtype.crc_seed)
    crc = dc.transfer_crc(dtype.signature, payload)
    buf = bytes([crc & 0xFF, crc >> 8]) + payload
    return [(can_id, buf[:7] + bytes([0x80 | tid])), (can_id, buf[7:] + bytes([0x60 | tid]))]


def _shorten(frames, index):
    """Drop one payload byte of frames[index]."""
    return [(cid, d[:-2] + d[-1:]) if i == index else (cid, d) for i, (cid, d) in enumerate(frames)]


@pytest.mark.parametrize("frames, why", [
    (lambda: [(dc.message_can_id(16, 1034, 3), bytes(7) + bytes([0xC0]))], "single-frame Status"),
    (lambda: _multi_frame(bytes(15), dc.ESC_STATUS), "15-byte Status, valid CRC"),
    (lambda: _multi_frame(bytes(13), dc.ESC_STATUS), "13-byte Status, valid CRC"),
    (lambda: [(dc.message_can_id(31, 341, 3), bytes(6) + bytes([0xC0]))], "6-byte NodeStatus"),
    (lambda: _multi_frame(bytes(7), dc.NODE_STATUS), "NodeStatus sent as two frames"),
    (lambda: [(dc.message_can_id(7, 1030, 3), bytes(3) + bytes([0xC0]))], "3-byte RawCommand"),
    (lambda: _multi_frame(bytes(10), dc.RAW_COMMAND), "10-byte RawCommand"),
    (lambda: _multi_frame(bytes(36), dc.RAW_COMMAND), "36 bytes > 20 commands"),
    (lambda: _multi_frame(bytes(6), dc.RAW_COMMAND), "3 commands (6 bytes) sent as two frames"),
    (lambda: [(dc.message_can_id(7, 1030, 3), b"")], "empty frame"),
    (lambda: [(dc.message_can_id(7, 1030, 3), bytes(9))], "9-byte frame"),
    (lambda: _shorten(raw8(), 1)[:2], "short non-final middle frame"),
])
def test_bad_length(frames, why):
    r = dc.Reassembler()
    out = [x for x in feed_all(r, frames()) if x is not None]
    assert len(out) == 1, why
    assert_rejected(out[0], dc.RejectReason.BAD_LENGTH, r)
    assert r.completed == 0 and r.pending == 0


def test_bad_length_first_frame_orphans_the_rest():
    r = dc.Reassembler()
    out = feed_all(r, _shorten(raw8(), 0))
    assert [x.reason for x in out] == [dc.RejectReason.BAD_LENGTH] + [dc.RejectReason.MISSING_FRAME] * 2
    out = feed_all(r, _shorten(raw8(), 1), t0=1.0)
    assert out[0] is None
    assert [x.reason for x in out[1:]] == [dc.RejectReason.BAD_LENGTH, dc.RejectReason.MISSING_FRAME]


def test_frames_that_are_not_ours_are_ignored_and_counted():
    r = dc.Reassembler()
    service = (1 << 24) | (1 << 16) | (1 << 15) | (5 << 8) | 0x80 | 10  # GetNodeInfo request
    anonymous = (1 << 24) | (0x1234 << 10) | (1 << 8) | 0
    unknown = dc.message_can_id(16, 1063, 10)  # uavcan.equipment.gnss.Fix2: not ours
    vesc = (3 << 8) | 7  # a VESC SET_RPM frame on the same bus
    for can_id in (service, anonymous, unknown, vesc, -1, 1 << 29):
        assert r.feed(can_id, b"\x00\xc0", 0.0) is None
    assert r.ignored[dc.Ignored.SERVICE] == 1
    assert r.ignored[dc.Ignored.ANONYMOUS] == 1
    assert r.ignored[dc.Ignored.UNKNOWN_TYPE] == 2
    assert r.ignored[dc.Ignored.NOT_DRONECAN] == 2
    assert sum(r.rejected.values()) == 0


def test_interleaved_transfers_from_two_nodes_and_two_transfer_ids():
    r = dc.Reassembler()
    a, b, c = raw8(tid=4, src=10), raw8(tid=4, src=11), raw8(tid=5, src=10)
    order = [a[0], b[0], c[0], a[1], c[1], b[1], b[2], a[2], c[2]]
    done = [x for x in feed_all(r, order) if x is not None]
    assert [(x.source_node_id, x.transfer_id) for x in done] == [(11, 4), (10, 4), (10, 5)]
    assert all(x.decode() == tuple(CMD8) for x in done)
    assert r.completed == 3 and sum(r.rejected.values()) == 0


@settings(max_examples=300, deadline=None, database=None)
@given(st.lists(st.tuples(st.one_of(st.integers(-5, 2**30), st.sampled_from(
    [dc.message_can_id(7, 1030, 10), dc.message_can_id(16, 1034, 10), dc.message_can_id(31, 341, 10)])),
    st.binary(max_size=10)), max_size=30))
def test_feed_never_raises_on_random_frames(frames):
    r = dc.Reassembler()
    for i, (can_id, data) in enumerate(frames):
        out = r.feed(can_id, data, i * 1e-3)
        assert out is None or isinstance(out, (dc.Transfer, dc.Rejected))
        if isinstance(out, dc.Transfer):
            out.decode()


def test_feed_never_raises_on_garbage_arguments():
    r = dc.Reassembler()
    cid = dc.message_can_id(7, 1030, 10)
    for args in [(None, b"\xc0", 0.0), ("x", b"\xc0", 0.0), (cid, None, 0.0), (cid, "abc", 0.0),
                 (cid, b"\xc0", "now"), (1.5, b"\xc0", 0.0), (cid, [300, 0xC0], 0.0)]:
        assert r.feed(*args) is None
    assert r.ignored[dc.Ignored.MALFORMED] + r.ignored[dc.Ignored.NOT_DRONECAN] == 7
    assert r.completed == 0 and r.pending == 0


def test_encode_and_reassemble_are_fast_enough_for_1_khz():
    """8-ESC RawCommand out and back well under a millisecond (measured about 25 us)."""
    r = dc.Reassembler()
    cmd = [dc.commands_from_normalised(0.1 * i - 0.35) for i in range(8)]
    n = 2000
    t0 = time.perf_counter()
    for i in range(n):
        out = None
        for can_id, data in dc.encode_raw_command(cmd, source_node_id=10, transfer_id=i & 31):
            out = r.feed(can_id, data, i * 1e-3)
        assert out.decode() == tuple(cmd)
    per_iter = (time.perf_counter() - t0) / n
    assert per_iter < 250e-6, f"{per_iter * 1e6:.0f} us per RawCommand round trip"
