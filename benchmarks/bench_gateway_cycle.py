"""One gateway cycle in one process, and what waiting between cycles does to it.

The real Gateway (controller FMU, example.toml at 1 kHz, armed) on a python-can bus and a
pymavlink loopback UDP link; this process also plays the vehicle: before each cycle it sends
ATTITUDE, LOCAL_POSITION_NED and JOINT_STATE, every 20th cycle the 8 ESCs' esc.Status, and drains
what the gateway sent. Then ``gw.cycle(now)`` is timed alone (perf_counter), with simulated time
(now = k ms), so the figures are the gateway's own work per cycle, without the 1 kHz clock and
without a second process.

The same cycles are run after four kinds of wait, side by side:
  none   the next cycle right away (the process never leaves the CPU);
  sleep  time.sleep(0.5 ms) (what rates.wait = "sleep" does between cycles);
  spin   0.5 ms of os.sched_yield() (what rates.wait = "spin" does);
and the per-section split of the cycle (Gateway methods, timed with wrappers) for "none".

CAN: python-can's udp_multicast in a private network namespace (the benchmark re-runs itself under
``unshare --net``, as bench_gateway.py; like it, the bus hands the gateway its own frames back), or
``--can virtual`` (in-process; its send deep-copies each frame).

Run:  .venv/bin/python benchmarks/bench_gateway_cycle.py [--cycles 5000] [--can udp_multicast|virtual]
About 30 s.
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import socket
import sys
import time
import tomllib
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_gateway as bg  # noqa: E402  (its network-namespace re-run and FMU lookup)

MCAST = "239.74.163.9"
MCAST_PORT = 43119
SECTIONS = ("_read_can", "_read_mavlink", "_conditions", "_step_fmu", "_send_raw_command",
            "_send_joint_command", "_send_periodic")


def pct(xs, q):
    s = sorted(xs)
    return s[max(0, min(len(s) - 1, int(math.ceil(q / 100 * len(s))) - 1))]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=5000, help="measured cycles per wait mode")
    ap.add_argument("--can", choices=("udp_multicast", "virtual"), default="udp_multicast")
    ap.add_argument("--fmus", type=Path, default=ROOT / "build" / "fmus")
    args = ap.parse_args(argv)
    if args.can == "udp_multicast" and os.environ.get("UVMS_BENCH_NETNS") != "1":
        rc = bg.rerun_in_netns(__file__, argv)
        if rc is not None:
            return rc
        print("no network namespace available: CAN on the in-process virtual bus")
        args.can = "virtual"

    import can

    from gateway import busio
    from gateway import dronecan as dc
    from gateway import mavlink as gm
    from gateway.config import parse_config
    from gateway.loop import Gateway
    from gateway.safety import State

    fmu = bg.controller_fmu(args.fmus)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    d = tomllib.loads((ROOT / "gateway" / "example.toml").read_text())
    d["fmu"]["path"] = str(fmu)
    d["rates"]["loop_hz"] = 1000
    d["safety"]["esc_timeout"] = 0.5
    d["mavlink"]["connections"] = [f"udpin:127.0.0.1:{port}"]
    channel = f"bench_{uuid.uuid4().hex}"
    d["can"].update(interface="virtual", channel=channel)
    cfg = parse_config(d, "bench.toml")
    kw = ({"interface": "udp_multicast", "channel": MCAST, "port": MCAST_PORT} if args.can == "udp_multicast"
          else {"interface": "virtual", "channel": channel})
    dialect = gm.load_dialect()
    bus = busio.ResilientBus(lambda: can.Bus(**kw), cfg.can.reopen)
    esc = can.Bus(**kw)
    mav = gm.connect(cfg.mavlink.connections[0], dialect, source_system=1, source_component=1)
    gcs = gm.connect(f"udpout:127.0.0.1:{port}", dialect, source_system=255, source_component=190)
    gw = Gateway(cfg, bus=bus, mavlinks=[mav], dialect=dialect)
    gw.configure()
    tid = [0]

    def vehicle(k: int) -> None:
        t = k * 1e-3
        ms = int(t * 1000)
        gcs.mav.send(dialect.MAVLink_attitude_message(ms, 0.01, -0.02, 0.1 + 0.05 * math.sin(t), 0, 0, 0))
        gcs.mav.send(dialect.MAVLink_local_position_ned_message(ms, 0.0, 0.0, 0.3, 0, 0, 0))
        gcs.mav.send(gm.joint_state_message(dialect, ms, [0.0, 0.5, 0.5, 0.0], [0.0] * 4))
        if k % 20 == 0:  # esc.Status at 50 Hz from each of the 8 ESCs
            for i in range(8):
                for cid, data in dc.encode_esc_status(dc.EscStatus(0, 16.0, 1.0, 300.0, 1000, 10, i),
                                                      source_node_id=20, transfer_id=tid[0]):
                    esc.send(can.Message(arbitration_id=cid, data=data, is_extended_id=True))
            tid[0] = dc.next_transfer_id(tid[0])
        if k % 300 == 0:  # the ground station keeps it armed
            gcs.mav.send(dialect.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0))
        while esc.recv(0.0) is not None:
            pass
        while gcs.recv_msg() is not None:
            pass

    def wait(mode: str) -> None:
        if mode == "sleep":
            time.sleep(0.0005)
        elif mode == "spin":
            end = time.perf_counter() + 0.0005
            while time.perf_counter() < end:
                os.sched_yield()

    sections: dict[str, list[int]] = collections.defaultdict(list)
    timing = [False]

    def timed(name):
        f = getattr(Gateway, name)

        def g(self, *a, **k):
            if not timing[0]:
                return f(self, *a, **k)
            t = time.perf_counter_ns()
            r = f(self, *a, **k)
            sections[name].append(time.perf_counter_ns() - t)
            return r
        return g

    for name in SECTIONS:
        setattr(Gateway, name, timed(name))
    k = 0
    t0 = time.monotonic()

    def run(n: int, mode: str) -> list[int]:
        nonlocal k
        out = []
        for _ in range(n):
            vehicle(k)
            wait(mode)
            a = time.perf_counter_ns()
            gw.cycle(t0 + k * 1e-3)
            out.append(time.perf_counter_ns() - a)
            k += 1
        return out

    try:
        run(1000, "none")  # sensors arrive, the ground station arms
        if gw.state is not State.ARMED:
            raise RuntimeError(f"the gateway did not arm: {list(gw.errors)[-3:]}")
        load = os.getloadavg()
        print(f"bench_gateway_cycle: {time.strftime('%Y-%m-%d %H:%M')} UTC, {os.cpu_count()} CPUs, load average "
              f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}; CAN {args.can}; {args.cycles} cycles per row, armed, "
              f"the FMU stepped every cycle")
        print()
        print(f"{'wait before each cycle':32s} {'p50 us':>8s} {'p90 us':>8s} {'p99 us':>8s} {'mean us':>8s}   vs none")
        rows = {}
        for mode, label in (("none", "none (back to back)"), ("sleep", "sleep 0.5 ms (rates.wait sleep)"),
                            ("spin", "sched_yield 0.5 ms (wait spin)")):
            timing[0] = False
            ts = run(args.cycles, mode)
            rows[mode] = ts
            p50 = pct(ts, 50)
            print(f"{label:32s} {p50 / 1e3:8.1f} {pct(ts, 90) / 1e3:8.1f} {pct(ts, 99) / 1e3:8.1f} "
                  f"{sum(ts) / len(ts) / 1e3:8.1f}   {p50 / pct(rows['none'], 50):5.2f}x")
        timing[0] = True
        run(args.cycles, "none")
        timing[0] = False
        print()
        print(f"{'section of the cycle (none)':32s} {'p50 us':>8s} {'p90 us':>8s} {'p99 us':>8s} {'mean us':>8s}")
        for name in SECTIONS:
            v = sections[name]
            if v:
                print(f"{name:32s} {pct(v, 50) / 1e3:8.1f} {pct(v, 90) / 1e3:8.1f} {pct(v, 99) / 1e3:8.1f} "
                      f"{sum(v) / len(v) / 1e3:8.1f}")
        s = gw.stats
        print(f"\nstats: {s['cycles']} cycles, {s['fmu_steps']} FMU steps, {s['esc_status']} esc.Status, "
              f"{s['can_echo']} own frames handed back by the bus, {s['mav_messages']} MAVLink messages, "
              f"{s['can_errors']} CAN errors, {s['mav_errors']} MAVLink errors")
    finally:
        gw.shutdown()
        for b in (bus, esc):
            b.shutdown()
        mav.close()
        gcs.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
