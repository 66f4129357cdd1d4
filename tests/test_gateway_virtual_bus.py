"""RawCommand and esc.Status over python-can's in-process `virtual` bus (no hardware, no SocketCAN)."""

from __future__ import annotations

import itertools
import uuid

import can
import pytest

from gateway import dronecan as dc

GATEWAY_NODE = 10
ESC_NODES = (20, 21)


@pytest.fixture
def buses():
    channel = f"uvms_test_{uuid.uuid4().hex}"  # private channel: parallel tests do not mix
    tx = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    rx = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        yield tx, rx
    finally:
        tx.shutdown()
        rx.shutdown()


def send(bus: can.BusABC, frames):
    for can_id, data in frames:
        bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=True))


def receive_all(bus: can.BusABC, r: dc.Reassembler, n_frames: int):
    out = []
    for _ in range(n_frames):
        msg = bus.recv(timeout=1.0)
        assert msg is not None, "frame lost on the virtual bus"
        res = r.feed_message(msg)
        if res is not None:
            out.append(res)
    assert bus.recv(timeout=0.0) is None
    return out


def test_raw_command_round_trip_over_the_virtual_bus(buses):
    tx, rx = buses
    r = dc.Reassembler()
    sent, n_frames = [], 0
    for i in range(40):  # more than 32: the transfer id wraps
        cmd = [dc.commands_from_normalised(((i + k) % 17 - 8) / 8.0) for k in range(8)]
        frames = dc.encode_raw_command(cmd, source_node_id=GATEWAY_NODE, transfer_id=i & 31)
        assert len(frames) == 3
        send(tx, frames)
        sent.append(tuple(cmd))
        n_frames += len(frames)
    got = receive_all(rx, r, n_frames)
    assert all(isinstance(x, dc.Transfer) for x in got), r.recent
    assert [x.decode() for x in got] == sent
    assert [x.transfer_id for x in got] == [i & 31 for i in range(40)]
    assert {(x.source_node_id, x.priority, x.data_type_id) for x in got} == \
        {(GATEWAY_NODE, dc.PRIORITY_ESC_COMMAND, dc.RAW_COMMAND_ID)}
    assert r.completed == 40 and sum(r.rejected.values()) == 0 and r.pending == 0


def test_interleaved_commands_and_esc_status_with_a_lost_frame(buses):
    tx, rx = buses
    r = dc.Reassembler()
    cmd = [dc.commands_from_normalised(0.25)] * 8
    raw = dc.encode_raw_command(cmd, source_node_id=GATEWAY_NODE, transfer_id=1)
    status = [dc.encode_esc_status(dc.EscStatus(0, 15.5, 2.25, 300.0, 1200 + k, 20, k),
                                   source_node_id=node, transfer_id=5)
              for k, node in enumerate(ESC_NODES)]
    # Frame by frame, the three transfers interleaved as on a busy bus; the last RawCommand frame
    # of a second transfer is lost.
    frames = [f for trio in itertools.zip_longest(raw, *status) for f in trio if f is not None]
    lost = dc.encode_raw_command(cmd, source_node_id=GATEWAY_NODE, transfer_id=2)[:-1]
    send(tx, frames + lost)
    got = receive_all(rx, r, len(frames) + len(lost))
    assert [x.decode() for x in got if x.data_type_id == dc.RAW_COMMAND_ID] == [tuple(cmd)]
    esc = sorted((x.decode() for x in got if x.data_type_id == dc.ESC_STATUS_ID), key=lambda s: s.esc_index)
    assert [(s.esc_index, s.rpm, s.voltage, s.current) for s in esc] == \
        [(0, 1200, 15.5, 2.25), (1, 1201, 15.5, 2.25)]
    assert r.pending == 1
    expired = r.expire(max(x.timestamp for x in got) + 1.0)  # virtual bus stamps with time.time()
    assert [(e.reason, e.transfer_id) for e in expired] == [(dc.RejectReason.TIMEOUT, 2)]
