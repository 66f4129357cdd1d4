"""Fuzzing the gateway's CAN and MAVLink input paths (a smaller run of benchmarks/fuzz_gateway.py):
random frames, mutated DroneCAN transfers, mutated and garbage MAVLink bytes through a real
pymavlink parser into the real Gateway; nothing raises, the bad input is counted, and the gateway
still works afterwards."""

from __future__ import annotations

import sys
from pathlib import Path

from gateway import dronecan as dc

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import fuzz_gateway  # noqa: E402


def test_fuzzed_inputs_never_crash_the_gateway(fmu):
    target = fuzz_gateway.FuzzTarget(fmu)
    try:
        res = fuzz_gateway.run(target, inputs=10_000, seed=7)  # about 1700 examples
        assert res["inputs"] >= 10_000 and res["examples"] >= 1200
        assert res["can_random"] > 300 and res["can_mutated_transfer_frames"] > 300
        assert res["mav_mutated"] > 100 and res["mav_garbage"] > 100 and res["mav_valid"] > 100
        s = res["gateway_stats"]
        assert s["cycles"] == res["cycles"] and s["can_frames"] >= res["can_random"]
        assert s["can_rejected"] > 0 and s["sensor_rejected"] > 0  # broken transfers, NaN sensors
        assert sum(res["dronecan_rejected"].values()) > 0 and "crc_error" in res["dronecan_rejected"]
        assert s["mav_messages"] > res["mav_valid"] // 2
        # fuzzed values met an armed gateway and its FMU step too
        assert res["armed_cycles"] > 100 and s["fmu_steps"] >= res["armed_cycles"]
        # still alive: every further cycle sends its RawCommand
        target.feeder.recv(timeout=0.0)
        before = target.gw.stats["cycles"]
        target.feed([], [])
        frames = []
        target.gw.cycle(target.now)
        while (m := target.feeder.recv(timeout=0.0)) is not None:
            frames.append(m)
        assert target.gw.stats["cycles"] == before + 2
        assert any(dc.parse_can_id(m.arbitration_id).data_type_id == dc.RAW_COMMAND_ID for m in frames)
    finally:
        target.close()
