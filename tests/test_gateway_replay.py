"""`uvms replay`: a run recorded with real traffic (virtual CAN bus, pymavlink over loopback UDP, the
real controller FMU) replays to the same commands bit for bit; a tampered input is reported with
its cycle and ESC."""

from __future__ import annotations

import shutil
import struct
from pathlib import Path

import pytest

from gateway import mavlink as gm
from gateway.recording import CYCLES_FILE, TLOG_FILE, Recorder, read_cycles, read_recording, split_tlog
from gateway.replay import compare_can, raw_commands, replay
from gateway_rig import MovingRig, write_config
from uvms_fmu.cli import main
from uvms_fmu.errors import UVMSError


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, fmu, dialect):
    """One recorded run: (recording dir, what the ESC side of the bus saw)."""
    tmp = tmp_path_factory.mktemp("replay")
    rig = MovingRig(write_config(tmp, fmu), dialect)
    rec = None
    try:
        rig.gw.configure()
        rec = Recorder.for_gateway(tmp / "rec", "log", rig.config, rig.config_path)
        rec.attach(rig.gw)
        rig.scripted_run(armed_cycles=60)
        assert rig.gw.stats["fmu_steps"] >= 50, rig.gw.errors
    finally:
        rig.close()
        if rec is not None:
            rec.close()
    return tmp / "rec", [tuple(c) for c in rig.raw_commands]


def test_a_recorded_run_replays_bit_for_bit(recorded, capsys):
    path, on_bus = recorded
    rec = read_recording(path)
    recorded_cmds = [c for cyc in rec.cycles for c in raw_commands(cyc.can_tx)]
    # the recording holds exactly what went over the bus (decoded by the dronecan package)
    assert recorded_cmds == on_bus
    assert any(any(x != 0 for x in c) for c in recorded_cmds), "the run never commanded thrust"
    assert rec.cycles[-1].k is None and raw_commands(rec.cycles[-1].can_tx) == [(0,) * 8]  # shut down
    res = replay(path)
    assert res.ok, res.summary()
    assert res.cycles == len(rec.loop_cycles) == 67
    assert res.raw_commands == len(recorded_cmds)
    assert res.mav_messages > 0  # HEARTBEAT, UVMS_CONTROLLER_STATUS, COMMAND_ACK compared too
    assert main(["replay", str(path)]) == 0
    out = capsys.readouterr().out
    assert "identical" in out and "67 cycles replayed" in out


def _tamper_attitude(path: Path, dialect, delta: float) -> int:
    """Add delta to the roll of one received ATTITUDE in the armed phase; returns its cycle k."""
    lines = read_cycles(path / CYCLES_FILE)
    codes = [(line["k"], code) for line in lines for code in line["mav"]]
    data = (path / TLOG_FILE).read_bytes()
    entries, _ = split_tlog(data)
    assert len(entries) == len(codes)
    parser = gm.new_mavlink(dialect, 255, 0)
    for n, ((k, code), (ts, buf)) in enumerate(zip(codes, entries)):
        if code < 0 or k is None or k < 30:
            continue
        (msg,) = gm.parse(parser, buf)
        if msg.get_type() != "ATTITUDE":
            continue
        msg.roll += delta
        mav = dialect.MAVLink(None, srcSystem=msg.get_srcSystem(), srcComponent=msg.get_srcComponent())
        mav.seq = msg.get_seq()
        entries[n] = (ts, bytes(msg.pack(mav)))
        (path / TLOG_FILE).write_bytes(b"".join(struct.pack(">Q", t) + b for t, b in entries))
        return k
    raise AssertionError("no ATTITUDE to tamper with")


def test_a_tampered_input_is_reported_with_cycle_and_esc(recorded, dialect, tmp_path, capsys):
    path = tmp_path / "tampered"
    shutil.copytree(recorded[0], path)
    k = _tamper_attitude(path, dialect, 0.5)
    res = replay(path)
    assert not res.ok
    first = res.mismatches[0]
    assert first.cycle == k  # the controller reacts in the cycle that read the input
    assert "RawCommand" in first.what and "ESC" in first.what, first.what
    assert main(["replay", str(path)]) == 1
    out = capsys.readouterr().out
    assert "MISMATCH" in out and f"cycle {k} " in out and "ESC" in out


def test_compare_can_names_the_esc():
    from gateway import dronecan as dc
    import can

    def frames(cmd):
        return [can.Message(arbitration_id=i, data=d, is_extended_id=True)
                for i, d in dc.encode_raw_command(cmd, source_node_id=10, transfer_id=3)]

    assert compare_can(5, 0.05, frames([0, 10, 20]), frames([0, 10, 20])) == []
    (m,) = compare_can(5, 0.05, frames([0, 10, 20]), frames([0, 11, 20]))
    assert str(m) == "cycle 5 (t = 0.05 s): RawCommand 0: ESC 1: recorded 10, replayed 11"


def test_replay_refuses_a_changed_fmu_and_a_non_recording(recorded, tmp_path, fmu):
    path = tmp_path / "moved"
    shutil.copytree(recorded[0], path)
    meta = (path / "meta.json").read_text()
    other = tmp_path / "other.fmu"
    other.write_bytes(fmu.read_bytes() + b"\0")
    (path / "meta.json").write_text(meta.replace(str(fmu), str(other)))
    with pytest.raises(UVMSError, match="expected the recorded FMU"):
        replay(path)
    with pytest.raises(UVMSError, match="expected a recording directory"):
        replay(tmp_path)


def test_a_signed_run_replays_and_the_key_is_not_recorded(tmp_path, fmu, dialect):
    key = bytes(range(32))
    cfg_path = write_config(tmp_path, fmu)
    text = cfg_path.read_text().replace("gcs_system_ids = [255]",
                                        f'gcs_system_ids = [255]\nsigning = {{ key = "{key.hex()}" }}')
    assert "signing = {" in text
    cfg_path.write_text(text)
    rig = MovingRig(cfg_path, dialect)
    rec = None
    try:
        rig.gw.configure()
        gm.enable_signing(rig.gcs.mav, key, link_id=1)
        rec = Recorder.for_gateway(tmp_path / "rec", "log", rig.config, rig.config_path)
        rec.attach(rig.gw)
        rig.scripted_run(armed_cycles=20)
        assert rig.gw.stats["fmu_steps"] >= 15  # signed arming and sensors were accepted
    finally:
        rig.close()
        if rec is not None:
            rec.close()
    assert key.hex() not in (tmp_path / "rec" / "meta.json").read_text()
    res = replay(tmp_path / "rec")
    assert res.ok and res.cycles == 27, res.summary()
