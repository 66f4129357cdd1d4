"""gateway.mavlink.FastParser against pymavlink's own parser (the oracle): for every message of
our dialect (common.xml + the UVMS messages), random payloads, truncated payloads, several frames
per datagram, bad CRCs, signed frames, split frames and random bytes, the messages are the ones
pymavlink's parse_buffer returns from the same bytes."""

from __future__ import annotations

import random

import pytest

from gateway import mavlink as gm


@pytest.fixture(scope="module")
def d():
    return gm.load_dialect()


def frame(d, msg_id: int, payload: bytes, seq=7, sysid=42, compid=190, compat=0) -> bytes:
    """A MAVLink 2 frame as a sender builds it (trailing zeros of the payload truncated)."""
    payload = payload.rstrip(b"\x00") or payload[:1]
    hdr = bytes((0xFD, len(payload), 0, compat, seq, sysid, compid, msg_id & 0xFF, (msg_id >> 8) & 0xFF,
                 msg_id >> 16))
    crc = d.mcrf4xx(bytes((d.mavlink_map[msg_id].crc_extra,)), d.mcrf4xx(hdr[1:] + payload, 0xFFFF))
    return hdr + payload + crc.to_bytes(2, "little")


def fingerprint(m) -> tuple:
    h = m.get_header() if hasattr(m, "get_header") else None
    fields = tuple(repr(getattr(m, f)) for f in getattr(m, "_fieldnames", ()))
    hdr = (h.msgId, h.incompat_flags, h.compat_flags, h.mlen, h.seq, h.srcSystem, h.srcComponent) if h else None
    return (m.get_type(), bytes(m.get_msgbuf()), fields, hdr, bytes(getattr(m, "_payload", b"") or b""),
            getattr(m, "_crc", None), getattr(m, "_signed", None), getattr(m, "reason", None))


def both(d, data: bytes, prepare=None):
    ref, mine = gm.new_mavlink(d, 1, 1), gm.new_mavlink(d, 1, 1)
    fp = gm.FastParser(mine, d)
    if prepare:
        prepare(ref)
        prepare(mine)
    want = [fingerprint(m) for m in (ref.parse_buffer(data) or [])]
    got = [fingerprint(m) for m in fp.parse(data)]
    return want, got, fp


def test_every_message_of_the_dialect_decodes_as_pymavlink_does(d):
    rng = random.Random(1)
    n_fast = 0
    for msg_id, cls in sorted(d.mavlink_map.items()):
        size = cls.unpacker.size
        for _ in range(3):
            payload = bytes(rng.randrange(256) for _ in range(size))
            if rng.random() < 0.5:  # trailing zeros, which MAVLink 2 truncates
                cut = rng.randrange(size + 1)
                payload = payload[:cut] + bytes(size - cut)
            want, got, fp = both(d, frame(d, msg_id, payload, seq=rng.randrange(256)))
            assert got == want, cls.__name__
            assert len(got) == 1 and got[0][0] != "BAD_DATA"
            n_fast += fp.fast
    assert n_fast == 3 * len(d.mavlink_map)  # every one went the fast way


def test_several_frames_in_one_datagram(d):
    rng = random.Random(2)
    ids = [d.MAVLINK_MSG_ID_ATTITUDE, d.MAVLINK_MSG_ID_LOCAL_POSITION_NED, d.MAVLINK_MSG_ID_HEARTBEAT]
    data = b"".join(frame(d, i, bytes(rng.randrange(256) for _ in range(d.mavlink_map[i].unpacker.size)))
                    for i in ids * 3)
    want, got, fp = both(d, data)
    assert got == want and len(got) == 9 and fp.fast == 9 and fp.slow == 0


def test_bad_crc_and_garbage_go_to_pymavlink_with_the_same_result(d):
    rng = random.Random(3)
    good = frame(d, d.MAVLINK_MSG_ID_ATTITUDE, bytes(range(28)))
    bad = bytearray(good)
    bad[-1] ^= 0x55
    for data in (bytes(bad), good + bytes(bad), bytes(bad) + good, b"\x00\x01" + good, good + b"\xfd\x03",
                 good[:-3], b"\xfe" + good[1:]):
        want, got, fp = both(d, data)
        assert got == want
        assert fp.slow >= 1
    for _ in range(3000):  # random bytes, and valid frames with random bytes flipped
        if rng.random() < 0.5:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 80)))
        else:
            b = bytearray(good * rng.randrange(1, 3))
            for _ in range(rng.randrange(1, 4)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            data = bytes(b)
        want, got, _ = both(d, data)
        assert got == want, data.hex()


def test_signed_links_and_split_frames_take_pymavlink_s_path(d):
    key = bytes(range(32))
    sender = gm.new_mavlink(d, 255, 190)
    gm.enable_signing(sender, key)
    signed = gm.pack(sender, d.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0))
    want, got, fp = both(d, signed, prepare=lambda m: gm.enable_signing(m, key, sign_outgoing=False))
    assert got == want and want[0][0] == "ATTITUDE" and want[0][6] is True and fp.fast == 0
    # a signed frame on a link without signing: pymavlink accepts it unverified; so do we, by its path
    want, got, fp = both(d, signed)
    assert got == want and fp.fast == 0
    # a frame split across two datagrams: the second part is parsed with what pymavlink buffered
    f = frame(d, d.MAVLINK_MSG_ID_ATTITUDE, bytes(range(28)))
    ref, mine = gm.new_mavlink(d, 1, 1), gm.new_mavlink(d, 1, 1)
    fp = gm.FastParser(mine, d)
    want = [fingerprint(m) for part in (f[:9], f[9:] + f) for m in (ref.parse_buffer(part) or [])]
    got = [fingerprint(m) for part in (f[:9], f[9:] + f) for m in fp.parse(part)]
    assert got == want and len(got) == 2


def test_receive_keeps_what_came_before_a_failing_read(d):
    """gm.receive returns the messages read before an error together with the error."""
    conn = gm.connect("udpin:127.0.0.1:0", d, source_system=1, source_component=1)
    port = conn.port.getsockname()[1]
    out = gm.connect(f"udpout:127.0.0.1:{port}", d, source_system=255, source_component=190)
    try:
        for k in range(3):
            out.mav.send(d.MAVLink_attitude_message(k, 0.1, 0.2, 0.3, 0, 0, 0))
        import time

        time.sleep(0.05)
        real = conn.recv
        calls = []

        def flaky():
            calls.append(1)
            if len(calls) == 3:
                raise OSError("interface went away")
            return real()

        conn.recv = flaky
        msgs, exc = gm.receive(conn, 100)
        assert [m.time_boot_ms for m in msgs] == [0, 1] and isinstance(exc, OSError)
        assert conn.uvms_parser.fast == 2
    finally:
        conn.close()
        out.close()
