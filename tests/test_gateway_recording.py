"""Recording: every CAN frame and MAVLink message, flushed every cycle. A gateway process killed with
SIGKILL leaves files that parse, hold every cycle but at most the last one, and replay exactly;
the .asc writer and pymavlink's own tlog reader agree with what went over the links; a recorder
that fails stops recording and never stops the loop."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from gateway import mavlink as gm
from gateway.config import load_config
from gateway.recording import (Recorder, RecordingError, mavlink_frame_length, read_recording,
                               split_tlog, tlog_messages)
from gateway.replay import raw_commands, replay
from gateway_rig import GCS, MovingRig, sensor_messages, write_config
from uvms_fmu.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_sigkill_loses_at_most_the_last_cycle(tmp_path, fmu, dialect):
    cfg = write_config(tmp_path, fmu, status_hz=100)  # HEARTBEAT + status every cycle
    rec_dir = tmp_path / "rec"
    port = int(load_config(cfg).mavlink.connections[0].rsplit(":", 1)[1])
    proc = subprocess.Popen([sys.executable, "-m", "uvms_fmu.cli", "gateway", "--config", str(cfg), "--quiet",
                             "--record", str(rec_dir)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    gcs = gm.connect(f"udpout:127.0.0.1:{port}", dialect, source_system=GCS, source_component=190)
    received = 0
    try:
        deadline = time.monotonic() + 60
        while not (rec_dir / "cycles.jsonl").exists() or (rec_dir / "cycles.jsonl").stat().st_size == 0:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the gateway did not start"
            time.sleep(0.05)
        t0 = time.monotonic()
        armed = False
        while time.monotonic() - t0 < 1.5:
            for m in sensor_messages(dialect, time.monotonic() - t0):
                gcs.mav.send(m)
            if not armed and time.monotonic() - t0 > 0.3:
                gcs.mav.send(dialect.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0))
                armed = True
            while (m := gcs.recv_msg()) is not None:
                received += m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:  # datagrams already sent before the kill
            while (m := gcs.recv_msg()) is not None:
                received += m.get_type() != "BAD_DATA" and m.get_srcSystem() == 1
            time.sleep(0.01)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        gcs.close()
    assert proc.returncode == -signal.SIGKILL
    rec = read_recording(rec_dir)  # every file parses, the partial last line is dropped
    cycles = rec.loop_cycles
    assert len(cycles) > 50
    assert [c.k for c in cycles] == list(range(len(cycles)))
    # every complete cycle has its RawCommand, complete and CRC-checked
    assert all(len(raw_commands(c.can_tx)) == 1 for c in cycles)
    per_cycle = max(len(c.mav_tx) for c in cycles)
    recorded_tx = sum(len(c.mav_tx) for c in cycles)
    assert received > 50
    # what left the gateway is recorded, but for at most the cycle in progress at the kill
    assert recorded_tx >= received - per_cycle, (recorded_tx, received, per_cycle)
    assert rec.leftover_frames <= max(len(c.can_rx) + len(c.can_tx) for c in cycles) + 8
    assert any(c.mav_rx for c in cycles)
    res = replay(rec_dir)  # and the killed run replays exactly
    assert res.ok, res.summary()
    assert res.cycles == len(cycles)


def test_asc_recording_and_pymavlink_tlog_reader(tmp_path, fmu, dialect):
    rig = MovingRig(write_config(tmp_path, fmu), dialect)
    try:
        rig.gw.configure()
        rec = Recorder.for_gateway(tmp_path / "rec", "asc", rig.config, rig.config_path)
        rec.attach(rig.gw)
        rig.scripted_run(armed_cycles=20)
    finally:
        rig.close()
        rec.close()
    path = tmp_path / "rec"
    assert (path / "can.asc").read_text().startswith("date ")
    r = read_recording(path)
    assert [c for cyc in r.cycles for c in raw_commands(cyc.can_tx)] == [tuple(c) for c in rig.raw_commands]
    rx = [m for cyc in r.cycles for m in cyc.can_rx]
    assert rx and all(m.is_rx for m in rx) and not any(m.is_rx for cyc in r.cycles for m in cyc.can_tx)
    # pymavlink's own tlog reader (mavlogfile), given our dialect, reads every entry we wrote
    log = gm.attach(mavutil.mavlogfile(str(path / "mavlink.tlog")), dialect)
    theirs = []
    while (m := log.recv_msg()) is not None:
        theirs.append((m.get_type(), int(round(m._timestamp * 1e6))))
    log.close()
    ours = [(m.get_type(), ts) for ts, m in tlog_messages(path / "mavlink.tlog", dialect)]
    assert [t for t, _ in theirs] == [t for t, _ in ours]
    assert all(abs(a[1] - b[1]) <= 1 for a, b in zip(theirs, ours))
    kinds = {t for t, _ in ours}
    assert {"ATTITUDE", "JOINT_STATE", "COMMAND_LONG", "COMMAND_ACK", "HEARTBEAT", "UVMS_CONTROLLER_STATUS"} <= kinds
    assert replay(path).ok


def test_a_failing_recorder_stops_recording_not_the_loop(tmp_path, fmu, dialect, caplog):
    rig = MovingRig(write_config(tmp_path, fmu), dialect)
    try:
        rig.gw.configure()
        rec = Recorder.for_gateway(tmp_path / "rec", "log", rig.config, rig.config_path)
        rec.attach(rig.gw)
        for _ in range(3):
            rig.cycle()
        rec._tlog.close()  # the disk goes away under the recorder
        for _ in range(5):
            rig.cycle()
        assert rec.failed and "tlog" in rec.failed
        assert rig.gw.stats["cycles"] == 8 and len(rig.raw_commands) == 8
        assert any("recording" in r.message and "stopped" in r.message for r in caplog.records)
    finally:
        rig.close()
        rec.close()
    assert len(read_recording(tmp_path / "rec").loop_cycles) >= 3
    with pytest.raises(RecordingError, match="holds a recording already"):
        Recorder(tmp_path / "rec")


def test_recording_config_and_tlog_framing(tmp_path, fmu):
    good = write_config(tmp_path, fmu, extra='[recording]\npath = "recs/run1"\nformat = "asc"\n')
    cfg = load_config(good)
    assert cfg.recording.path == good.parent / "recs" / "run1" and cfg.recording.format == "asc"
    bad = write_config(tmp_path, fmu, extra='[recording]\npath = "r"\nformat = "blf"\n')
    with pytest.raises(ConfigError, match=r"recording.format.*expected one of \['log', 'asc'\].*'blf'"):
        load_config(bad)
    bad = write_config(tmp_path, fmu, extra='[recording]\nformat = "log"\n')
    with pytest.raises(ConfigError, match="recording.path"):
        load_config(bad)
    # tlog framing: MAVLink 1 and 2, signed, truncated, garbage
    assert mavlink_frame_length(bytes([0xFD, 5, 0]) + bytes(20)) == 17
    assert mavlink_frame_length(bytes([0xFD, 5, 1]) + bytes(40)) == 30
    assert mavlink_frame_length(bytes([0xFE, 9]) + bytes(20)) == 17
    with pytest.raises(ValueError, match="expected a MAVLink start byte"):
        split_tlog(bytes(8) + b"\x00" * 20)
    entries, left = split_tlog(bytes(8) + bytes([0xFE, 1]) + bytes(7) + bytes(8) + bytes([0xFD, 9]))
    assert len(entries) == 1 and left == 10
