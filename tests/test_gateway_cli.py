"""`uvms gateway --config FILE`: the gateway as a command, on python-can's virtual bus and loopback
MAVLink; it configures, cycles, sends its NodeStatus heartbeat and shuts down cleanly, and a bad
config is a one-line user error."""

import socket
from pathlib import Path

import can

from gateway import dronecan as dc
from uvms_fmu.cli import main
from uvms_fmu.fmu.testing import build_once

EXAMPLE = Path(__file__).resolve().parents[1] / "gateway" / "example.toml"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _config(tmp_path, fmu: Path, channel: str) -> Path:
    text = EXAMPLE.read_text()
    for old, new in (('interface = "socketcan"', 'interface = "virtual"'),
                     ('channel = "can0"', f'channel = "{channel}"'),
                     ('["udpin:0.0.0.0:14550"]', f'["udpin:127.0.0.1:{_free_port()}"]'),
                     ('path = "../build/fmus/fmi2/UVMSController.fmu"', f'path = "{fmu}"')):
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / "gw.toml"
    p.write_text(text)
    return p


def test_gateway_command_runs_and_heartbeats_on_the_bus(tmp_path, tmp_path_factory, capsys):
    fmu = build_once(tmp_path_factory.getbasetemp() / "fmus")["UVMSController", 2]
    listener = can.Bus(interface="virtual", channel="cli_gw", receive_own_messages=False)
    try:
        rc = main(["gateway", "--config", str(_config(tmp_path, fmu, "cli_gw")), "--cycles", "20"])
        assert rc == 0
        frames = []
        while (msg := listener.recv(timeout=0.05)) is not None:
            frames.append(msg)
        assert frames, "the gateway sent nothing on the bus"
        ids = [dc.parse_can_id(f.arbitration_id) for f in frames]
        assert any(getattr(i, "data_type_id", None) == 341 for i in ids)  # NodeStatus heartbeat
    finally:
        listener.shutdown()
    out = capsys.readouterr().out
    assert "configured" in out and "stopped" in out


def test_gateway_command_with_a_bad_config_is_a_user_error(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(EXAMPLE.read_text().replace("loop_hz = 100", "loop_hz = -5"))
    assert main(["gateway", "--config", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("uvms: error:") and "loop_hz" in err and "Traceback" not in err


def test_gateway_records_and_replay_reproduces_it(tmp_path, tmp_path_factory, capsys):
    fmu = build_once(tmp_path_factory.getbasetemp() / "fmus")["UVMSController", 2]
    cfg = _config(tmp_path, fmu, "cli_rec")
    rec = tmp_path / "rec"
    assert main(["gateway", "--config", str(cfg), "--cycles", "25", "--record", str(rec), "--quiet"]) == 0
    assert {p.name for p in rec.iterdir()} == {"meta.json", "can.log", "mavlink.tlog", "cycles.jsonl"}
    assert main(["replay", str(rec)]) == 0
    out = capsys.readouterr().out
    assert "25 cycles replayed" in out and "identical" in out
    # [recording] in the configuration does the same, here as ASC
    text = cfg.read_text() + '\n[recording]\npath = "rec_cfg"\nformat = "asc"\n'
    cfg.write_text(text)
    assert main(["gateway", "--config", str(cfg), "--cycles", "5", "--quiet"]) == 0
    assert (tmp_path / "rec_cfg" / "can.asc").is_file()
    assert main(["replay", str(rec), str(tmp_path / "rec_cfg")]) == 0
    assert "2 of 2 recordings reproduced exactly" in capsys.readouterr().out
    # recording into a directory that holds a recording already is a user error
    assert main(["gateway", "--config", str(cfg), "--cycles", "5", "--record", str(rec)]) == 2
    assert "holds a recording already" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "nothing")]) == 2
