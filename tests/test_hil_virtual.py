"""Bench and gateway in one process: python-can's in-process `virtual` bus, MAVLink over loopback UDP
(a free port), the real plant and controller FMUs, real time for a few seconds."""

from __future__ import annotations

import socket
import time
import tomllib

import numpy as np
import pytest

from gateway.config import parse_config
from gateway.loop import Gateway
from hil.bench import Bench
from hil.config import load_bench_config
from hil.gwconfig import gateway_config, to_toml
from hil.runner import hil_result, hold_metrics
from uvms_fmu.errors import UVMSError
from uvms_fmu.scenario import load_scenario


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _pair(tmp_path, fmu_dir, port, channel, faults=()):
    import can

    over = {"bench.scenario": "hil/station_keeping.toml", "bench.duration": 4.0, "bench.realtime": False,
            "autopilot.connection": f"udpout:127.0.0.1:{port}",
            "bench.plant_fmu": str(fmu_dir / "fmi2" / "UVMSPlant.fmu")}
    cfg = load_bench_config("hil/bench_udp.toml", over)
    cfg = cfg.__class__(**{**cfg.__dict__, "can": cfg.can.__class__("virtual", channel), "faults": tuple(faults)})
    sc = load_scenario(cfg.scenario)
    gcfg = parse_config(tomllib.loads(to_toml(gateway_config(sc, "dob", cfg, port=port, fmu_dir=fmu_dir))), "generated")
    gw = Gateway(gcfg, bus=can.Bus(interface="virtual", channel=channel))
    bench = Bench(cfg, tmp_path / "bench", bus=can.Bus(interface="virtual", channel=channel))
    return sc, cfg, gw, bench


def test_bench_and_gateway_on_the_virtual_bus(tmp_path, fmu_dir):
    import dronecan

    sc, cfg, gw, bench = _pair(tmp_path, fmu_dir, _free_port(), "hil_virtual_1")
    gw.configure()
    try:
        bench.setup()
        k = 0
        t_next = time.monotonic()
        t_end = t_next + 30.0
        while time.monotonic() < t_end:
            now = time.monotonic()
            if not bench.iterate(now):
                break
            if k % 2 == 0:  # the gateway at 100 Hz, the bench's I/O at 200 Hz
                gw.cycle(now)
            k += 1
            t_next += 0.005
            time.sleep(max(0.0, t_next - time.monotonic()))
        summary = bench.finish()
    finally:
        bench.close()
        gw.shutdown()
        gw.bus.shutdown()
    assert bench.t_start is not None and bench.sim_t == pytest.approx(4.0, abs=0.011)
    assert gw.stats["esc_status"] > 8 * 20 * 3 and not gw.failed_escs  # all eight ESCs answered
    assert summary["esc_raw_commands"] > 300 and summary["arm_commands"] > 300 and summary["esc_rejected"] == 0
    assert summary["gcs_arm_requests"] >= 1
    r = hil_result(tmp_path / "bench", sc, "dob", fmu_dir=fmu_dir)
    assert hold_metrics(r)["pos_err_max"] < 0.05
    assert np.any(r.esc != 0) and np.any(r.tau_q != 0)  # thrusters and arm driven over the buses
    # the gateway's RawCommand as the bench recorded it, decoded by the dronecan package
    frames = []
    for line in (tmp_path / "bench" / "can.log").read_text().splitlines():
        _, _, fr, _ = line.split()
        cid, data = fr.split("#")
        if int(cid, 16) & 0x7F == 10 and (int(cid, 16) >> 8) & 0xFFFF == 1030:
            frames.append(dronecan.transport.Frame(int(cid, 16), bytearray(bytes.fromhex(data)), True))
        if len(frames) == 3:
            break
    tr = dronecan.transport.Transfer()
    tr.from_frames(frames)
    assert tr.source_node_id == 10 and len(tr.payload.cmd) == 8


def test_udp_multicast_is_refused_outside_a_namespace(tmp_path, fmu_dir):
    cfg = load_bench_config("hil/bench_udp.toml", {"bench.scenario": "hil/station_keeping.toml",
                                                   "bench.plant_fmu": str(fmu_dir / "fmi2" / "UVMSPlant.fmu")})
    bench = Bench(cfg, tmp_path / "b")
    with pytest.raises(UVMSError, match="private network namespace"):
        bench.setup()
    bench.close()
