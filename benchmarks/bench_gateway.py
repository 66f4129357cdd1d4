"""The gateway loop under load: period jitter, sensor-to-ESC latency, CPU, and the CAN bus load.

Setup: the real Gateway (controller FMU, ``Gateway.run()`` at the configured rate) in this process;
a *sender* process playing the vehicle: MAVLink over loopback UDP at the loop rate (TIMESYNC with
its CLOCK_MONOTONIC send time, then ATTITUDE, LOCAL_POSITION_NED, JOINT_STATE; an arm command
from the ground station id) and the ESCs' esc.Status (8 ESCs, ``--esc-hz`` each) on CAN. CAN is
python-can's ``udp_multicast`` bus between the two processes, inside a private network namespace
this script creates for itself (``unshare --net``; multicast never touches the real interfaces);
with ``--can virtual`` (or without unshare) it is the in-process virtual bus and there is no ESC
telemetry. The gateway's bus is the production one (``gateway.busio.open_bus``: ResilientBus).

Measured by a tap on the gateway's hooks (gateway/recording.py protocol), CLOCK_MONOTONIC:

* period: between consecutive cycle starts; jitter = |period - nominal| (p50, p99, max);
* achieved: cycles / measured time; the worst 1 s and 100 ms windows: the fewest cycles that start
  in any window of that length (how "sustained" the rate is, stalls included); overruns: cycles
  that ended after the next tick; dropped: ticks missed beyond rates.max_catch_up;
* loop time: cycle start -> end (read, FMU step, write);
* latency, gateway: the cycle's read of the ATTITUDE -> the last RawCommand frame's send() returned;
* latency, end to end: the sender's send time of that ATTITUDE -> the same; it includes the wait
  for the next cycle of a fixed-rate loop (uniform in [0, period] when the sender is not
  synchronised with it);
* armed: the share of measured cycles that stepped the FMU (armed, no failsafe);
* CPU: this process's process_time / wall time over the measured part;
* CAN bus load: from the frames the gateway sent (and, separately, the ESC telemetry), with the
  bits of each frame computed exactly: ISO 11898 frame layout (extended id: 67 + 8n bits for n
  data bytes incl. SOF, SRR, IDE, RTR, r1/r0, DLC, CRC-15 + delimiter, ACK slot + delimiter, EOF
  and the 3-bit interframe space) plus the stuff bits counted on the actual bit stream (SOF..CRC,
  a complementary bit after five equal ones); the worst case ⌊(54 + 8n - 1) / 4⌋ stuff bits is
  printed beside it.

Run:  .venv/bin/python benchmarks/bench_gateway.py [--seconds 10] [--rates 1000,200] [--record]
      [--can udp_multicast|virtual] [--sched default|fifo]
About 30 s. Goal: 1 kHz sustained with p99 latency under 1 ms (the gateway's latency).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
import tomllib
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MCAST = "239.74.163.7"
MCAST_PORT = 43117
GCS = 255


# --------------------------------------------------------------------------- CAN bits (pure)
def _crc15(bits: list[int]) -> int:
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def can_frame_bits(can_id: int, data: bytes, extended: bool = True) -> tuple[int, int, int]:
    """(bits without stuffing, stuff bits on this frame's bit stream, worst-case stuff bits) of a
    classic CAN data frame, interframe space included."""
    n = len(data)
    bits: list[int] = [0]  # SOF
    if extended:
        bits += [(can_id >> (28 - i)) & 1 for i in range(11)]  # base id
        bits += [1, 1]  # SRR, IDE
        bits += [(can_id >> (17 - i)) & 1 for i in range(18)]  # extension
        bits += [0, 0, 0]  # RTR, r1, r0
    else:
        bits += [(can_id >> (10 - i)) & 1 for i in range(11)]
        bits += [0, 0, 0]  # RTR, IDE, r0
    bits += [(n >> (3 - i)) & 1 for i in range(4)]
    for byte in data:
        bits += [(byte >> (7 - i)) & 1 for i in range(8)]
    crc = _crc15(bits)
    bits += [(crc >> (14 - i)) & 1 for i in range(15)]
    stuff, run, last = 0, 0, None
    for b in bits:
        if b == last:
            run += 1
        else:
            run, last = 1, b
        if run == 5:
            stuff += 1
            last = 1 - b  # the stuff bit starts a new run
            run = 1
    tail = 1 + 2 + 7 + 3  # CRC delimiter, ACK slot + delimiter, EOF, interframe space
    worst = (len(bits) - 1) // 4
    return len(bits) + tail, stuff, worst


def bus_load(frames_per_s: list[tuple[int, bytes, float]], bitrate: int) -> tuple[float, float]:
    """(load with the exact stuffing, worst-case load) of frames (id, data, per second) at bitrate."""
    exact = worst = 0.0
    for can_id, data, rate in frames_per_s:
        b, s, w = can_frame_bits(can_id, data)
        exact += (b + s) * rate
        worst += (b + w) * rate
    return exact / bitrate, worst / bitrate


def pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    return s[max(0, min(len(s) - 1, int(-(-q / 100 * len(s) // 1)) - 1))]


# --------------------------------------------------------------------------- the sender process
SENDER = textwrap.dedent("""
    import math, sys, time
    sys.path.insert(0, {root!r})
    import can
    from gateway import dronecan as dc
    from gateway import mavlink as gm
    port, rate, seconds, can_mode, esc_hz = {port}, {rate}, {seconds}, {can_mode!r}, {esc_hz}
    if {fifo}:
        import os
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(40))
    d = gm.load_dialect()
    gcs = gm.connect(f"udpout:127.0.0.1:{{port}}", d, source_system={gcs}, source_component=190)
    bus = can.Bus(interface="udp_multicast", channel={mcast!r}, port={mcast_port}) if can_mode == "udp_multicast" else None
    period, esc_period = 1.0 / rate, 1.0 / esc_hz
    t0 = time.monotonic(); nxt = t0; esc_next = t0; arm_next = t0 + 0.3; tid = 0; k = 0
    while time.monotonic() - t0 < seconds:
        now = time.monotonic()
        if now >= esc_next and bus is not None:
            for i in range(8):
                for cid, data in dc.encode_esc_status(dc.EscStatus(0, 16.0, 1.0, 300.0, 1000, 10, i),
                                                      source_node_id=20, transfer_id=tid):
                    bus.send(can.Message(arbitration_id=cid, data=data, is_extended_id=True))
            tid = dc.next_transfer_id(tid)
            esc_next += esc_period
        if now >= arm_next:
            gcs.mav.send(d.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0))
            arm_next += 0.5
        t = now - t0; ms = int(t * 1000) & 0xFFFFFFFF
        gcs.mav.send(d.MAVLink_timesync_message(0, time.monotonic_ns()))
        gcs.mav.send(d.MAVLink_attitude_message(ms, 0.01, -0.02, 0.1 + 0.05 * math.sin(t), 0, 0, 0))
        gcs.mav.send(d.MAVLink_local_position_ned_message(ms, 0.0, 0.0, 0.3, 0, 0, 0))
        gcs.mav.send(gm.joint_state_message(d, ms, [0.0, 0.5, 0.5, 0.0], [0.0] * 4))
        while gcs.recv_msg() is not None:
            pass
        k += 1
        nxt += period
        delay = nxt - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -0.05:
            nxt = time.monotonic()
    print("sender sent", k, "sensor sets", flush=True)
""")


# --------------------------------------------------------------------------- the tap
class BenchTap:
    def __init__(self, raw_command_id: int):
        self.raw_id = raw_command_id
        self.starts: list[int] = []
        self.loop: list[int] = []
        self.lat_gw: list[int] = []
        self.lat_e2e: list[int] = []
        self.tx: dict[tuple[int, bytes], int] = {}
        self.tx_frames = 0
        self._sent_ns = None
        self._read_ns = None
        self._cmd_ns = None
        self.measuring = False

    def begin_cycle(self, now):
        t = time.monotonic_ns()
        self._t = t
        self._read_ns = self._cmd_ns = self._pending_sent = None
        if self.measuring:
            self.starts.append(t)

    def can_rx(self, msg):
        pass

    def can_tx(self, msg):
        if not self.measuring:
            return
        self.tx_frames += 1
        key = (msg.arbitration_id, bytes(msg.data))
        self.tx[key] = self.tx.get(key, 0) + 1
        if (msg.arbitration_id >> 8) & 0xFFFF == self.raw_id and msg.data[-1] & 0x40:  # end of transfer
            self._cmd_ns = time.monotonic_ns()

    def mav_rx(self, conn, msg):
        kind = msg.get_type()
        if kind == "TIMESYNC":
            self._pending_sent = msg.ts1
        elif kind == "ATTITUDE":
            self._read_ns = time.monotonic_ns()
            self._sent_ns = self._pending_sent

    def end_cycle(self):
        t = time.monotonic_ns()
        if not self.measuring:
            return
        self.loop.append(t - self._t)
        if self._read_ns is not None and self._cmd_ns is not None:
            self.lat_gw.append(self._cmd_ns - self._read_ns)
            if self._sent_ns:
                self.lat_e2e.append(self._cmd_ns - self._sent_ns)


# --------------------------------------------------------------------------- one run
def worst_window(starts, width_ns: float) -> int:
    """The fewest cycle starts in any window [s, s + width) that begins at a start and ends within
    the run (the run's own length if it is shorter than width)."""
    if not starts:
        return 0
    n, j, worst = len(starts), 0, None
    end = starts[-1]
    for i in range(n):
        if starts[i] + width_ns > end and worst is not None:
            break
        while j < n and starts[j] < starts[i] + width_ns:
            j += 1
        worst = j - i if worst is None else min(worst, j - i)
    return worst


def run_rate(rate: float, seconds: float, can_mode: str, fmu: Path, record: bool, esc_hz: float,
             fifo: bool = False, joint_hz: float | None = None, profile: Path | None = None,
             wait: str = "sleep", max_catch_up: int = 5) -> dict:
    import socket

    from gateway import busio
    from gateway import dronecan as dc
    from gateway import mavlink as gm
    from gateway.config import parse_config
    from gateway.loop import Gateway
    from gateway.recording import Recorder
    from gateway.safety import State

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    d = tomllib.loads((ROOT / "gateway" / "example.toml").read_text())
    d["fmu"]["path"] = str(fmu)
    d["rates"]["loop_hz"] = rate
    d["rates"]["wait"] = wait
    d["rates"]["max_catch_up"] = max_catch_up
    if joint_hz is not None and joint_hz < rate:
        d["joint_command"]["rate_hz"] = joint_hz
    d["safety"]["esc_timeout"] = 0.5
    d["mavlink"]["connections"] = [f"udpin:127.0.0.1:{port}"]
    if can_mode == "udp_multicast":
        d["can"].update(interface="udp_multicast", channel=MCAST)
    else:
        d["can"].update(interface="virtual", channel=f"bench_{uuid.uuid4().hex}")
    cfg = parse_config(d, "bench.toml")
    dialect = gm.load_dialect()
    kwargs = cfg.can.bus_kwargs()
    if can_mode == "udp_multicast":
        kwargs = {"interface": "udp_multicast", "channel": MCAST, "port": MCAST_PORT}
    import can

    bus = busio.ResilientBus(lambda: can.Bus(**kwargs), cfg.can.reopen)
    mav = gm.connect(cfg.mavlink.connections[0], dialect, source_system=1, source_component=1)
    gw = Gateway(cfg, bus=bus, mavlinks=[mav], dialect=dialect)
    gw.configure()
    tap = BenchTap(dc.RAW_COMMAND_ID)
    gw.recorder = tap
    rec_dir = None
    if record:
        rec_dir = Path(tempfile.mkdtemp(prefix="uvms_bench_rec_"))
        rec = Recorder(rec_dir / "rec", "log")
        rec.attach(gw)
    warm = 1.0
    sender = subprocess.Popen([sys.executable, "-c", SENDER.format(
        root=str(ROOT), port=port, rate=rate, seconds=seconds + warm + 1.0, can_mode=can_mode, esc_hz=esc_hz,
        gcs=GCS, mcast=MCAST, mcast_port=MCAST_PORT, fifo=fifo)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        gw.run(cycles=int(warm * rate))  # sensors arrive, the ground station arms
        armed = gw.state is State.ARMED
        tap.measuring = True
        stats0 = dict(gw.stats)
        prof = None
        if profile is not None:
            import cProfile

            prof = cProfile.Profile()
            prof.enable()
        w0, c0 = time.perf_counter(), time.process_time()
        gw.run(cycles=int(seconds * rate))
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        if prof is not None:
            prof.disable()
            prof.dump_stats(str(profile))
        tap.measuring = False
        armed_at_end = gw.state is State.ARMED
    finally:
        out, err = sender.communicate(timeout=seconds + 30)
        gw.shutdown()
        bus.shutdown()
        mav.close()
        if record:
            rec.close()
            shutil.rmtree(rec_dir, ignore_errors=True)
    if sender.returncode != 0:
        raise RuntimeError(f"sender failed: {err}")
    nominal = 1e9 / rate
    periods = [b - a for a, b in zip(tap.starts, tap.starts[1:])]
    jitter = [abs(p - nominal) for p in periods]
    cycles = len(tap.starts)
    worst = {w: worst_window(tap.starts, w * 1e9) for w in (1.0, 0.1)}
    d_stats = {k: gw.stats[k] - stats0.get(k, 0) for k in gw.stats}
    gw_frames = [(cid, data, n / wall) for (cid, data), n in tap.tx.items()]
    esc_frames = []
    if can_mode == "udp_multicast":
        for i in range(8):
            for cid, data in dc.encode_esc_status(dc.EscStatus(0, 16.0, 1.0, 300.0, 1000, 10, i),
                                                  source_node_id=20, transfer_id=0):
                esc_frames.append((cid, data, esc_hz))
    return {"rate": rate, "record": record, "seconds": wall, "cycles": cycles, "achieved_hz": cycles / wall,
            "armed": armed and armed_at_end, "overruns": d_stats.get("overruns", 0),
            "ticks_dropped": d_stats.get("ticks_dropped", 0), "worst_window": worst,
            "fmu_steps": d_stats.get("fmu_steps", 0), "esc_status": d_stats.get("esc_status", 0),
            "can_frames_rx": d_stats.get("can_frames", 0), "can_errors": d_stats.get("can_errors", 0),
            "jitter_us": [pct(jitter, 50) / 1e3, pct(jitter, 99) / 1e3, max(jitter) / 1e3],
            "loop_us": [pct(tap.loop, 50) / 1e3, pct(tap.loop, 99) / 1e3, max(tap.loop) / 1e3],
            "lat_gw_us": [pct(tap.lat_gw, 50) / 1e3, pct(tap.lat_gw, 99) / 1e3, max(tap.lat_gw, default=0) / 1e3],
            "lat_e2e_us": [pct(tap.lat_e2e, 50) / 1e3, pct(tap.lat_e2e, 99) / 1e3,
                           max(tap.lat_e2e, default=0) / 1e3],
            "latency_samples": len(tap.lat_gw), "cpu": cpu / wall, "tx_frames_per_s": tap.tx_frames / wall,
            "load_gw": {br: bus_load(gw_frames, br) for br in (500_000, 1_000_000)},
            "load_esc": {br: bus_load(esc_frames, br) for br in (500_000, 1_000_000)},
            "sender": out.strip()}


def _netns_ready() -> bool:
    return os.environ.get("UVMS_BENCH_NETNS") == "1"


def rerun_in_netns(script: str, argv) -> int | None:
    """Run ``script argv`` again inside a private network namespace (``unshare --net``, loopback up,
    multicast routed to it) and return its exit status; None when already inside one, or when no
    namespace can be made here (the caller then falls back to the in-process virtual bus)."""
    if _netns_ready() or not shutil.which("unshare") or subprocess.run(["unshare", "--net", "true"]).returncode:
        return None
    cmd = ["unshare", "--net", "sh", "-c",
           "ip link set lo up && ip route add 224.0.0.0/4 dev lo && exec \"$@\"", "sh",
           sys.executable, script, *(argv if argv is not None else sys.argv[1:])]
    return subprocess.run(cmd, env=dict(os.environ, UVMS_BENCH_NETNS="1")).returncode


def controller_fmu(fmus: Path) -> Path:
    """The FMI 2 controller FMU under ``fmus`` (built there with the default presets if missing)."""
    fmu = fmus / "fmi2" / "UVMSController.fmu"
    if not fmu.exists():
        from uvms_fmu.fmu.build import build

        build("2", "bluerov2_heavy", "alpha5", fmus)
    return fmu


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rates", default="1000,200")
    ap.add_argument("--record", action="store_true", help="also run 1 kHz with recording on")
    ap.add_argument("--can", choices=("udp_multicast", "virtual"), default="udp_multicast")
    ap.add_argument("--esc-hz", type=float, default=50.0, help="esc.Status rate per ESC (sender)")
    ap.add_argument("--joint-hz", type=float, default=None,
                    help="joint_command.rate_hz (default: JOINT_COMMAND every cycle, as example.toml)")
    ap.add_argument("--fmus", type=Path, default=ROOT / "build" / "fmus")
    ap.add_argument("--sched", choices=("default", "fifo"), default="default",
                    help="fifo: run the gateway (priority 50) and the sender (40) under SCHED_FIFO, as a "
                         "vehicle computer would run its gateway")
    ap.add_argument("--max-catch-up", type=int, default=5,
                    help="rates.max_catch_up of the gateway (0: a late cycle's missed ticks are dropped)")
    ap.add_argument("--wait", choices=("sleep", "spin"), default="sleep",
                    help="rates.wait of the gateway between cycles (spin: busy-wait, one core at 100 %%)")
    ap.add_argument("--profile", type=Path, default=None,
                    help="write a cProfile of the first rate's measured run to this file (the timings are "
                         "then the profiler's, not the gateway's)")
    args = ap.parse_args(argv)
    if args.can == "udp_multicast" and not _netns_ready():
        rc = rerun_in_netns(__file__, argv)
        if rc is not None:
            return rc
        print("no network namespace available: CAN on the in-process virtual bus (no ESC telemetry)")
        args.can = "virtual"
    fmu = controller_fmu(args.fmus)
    load = os.getloadavg()
    print(f"bench_gateway: {time.strftime('%Y-%m-%d %H:%M')} UTC, {os.cpu_count()} CPUs, load average "
          f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min) before the run")
    print(f"CAN: {args.can}{' in a private network namespace' if args.can == 'udp_multicast' else ''}; "
          f"MAVLink: pymavlink over loopback UDP; sender process at the loop rate, esc.Status "
          f"{args.esc_hz:g} Hz x 8 ESCs; JOINT_COMMAND "
          f"{'every cycle' if args.joint_hz is None else f'at most {args.joint_hz:g} Hz'}; "
          f"{args.seconds:g} s measured per row after 1 s of warm-up; "
          f"scheduling: {'SCHED_FIFO (gateway 50, sender 40)' if args.sched == 'fifo' else 'default (SCHED_OTHER, nice 0)'}; "
          f"gateway rates.wait = {args.wait}, rates.max_catch_up = {args.max_catch_up}\n")
    runs = [(float(r), False) for r in args.rates.split(",")]
    if args.record:
        runs.append((1000.0, True))
    fifo = args.sched == "fifo"
    if fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    results = [run_rate(r, args.seconds, args.can, fmu, rec, args.esc_hz, fifo, args.joint_hz,
                        args.profile if i == 0 else None, args.wait, args.max_catch_up)
               for i, (r, rec) in enumerate(runs)]
    hdr = (f"{'rate':>10s} {'achieved':>9s} {'armed':>6s} {'overruns':>8s} {'dropped':>7s} {'CPU':>5s} | "
           f"{'jitter p50/p99/max us':>22s} | {'loop p50/p99/max us':>20s} | "
           f"{'latency gw p50/p99/max us':>26s} | {'end-to-end p50/p99/max us':>26s}")
    print(hdr)
    print("-" * len(hdr))
    f3 = lambda v: "/".join(f"{x:.0f}" for x in v)
    for r in results:
        name = f"{r['rate']:g} Hz" + (" rec" if r["record"] else "")
        armed = r["fmu_steps"] / max(1, r["cycles"])
        print(f"{name:>10s} {r['achieved_hz']:9.1f} {armed:6.1%} {r['overruns']:8d} {r['ticks_dropped']:7d} "
              f"{r['cpu']:5.0%} | {f3(r['jitter_us']):>22s} | {f3(r['loop_us']):>20s} | "
              f"{f3(r['lat_gw_us']):>26s} | {f3(r['lat_e2e_us']):>26s}")
    print()
    for r in results:
        name = f"{r['rate']:g} Hz" + (" rec" if r["record"] else "")
        w1, w01 = r["worst_window"][1.0], r["worst_window"][0.1]
        print(f"{name:>10s} cycles in the worst 1 s window: {w1} ({w1 / r['rate']:.1%} of the rate); "
              f"in the worst 100 ms window: {w01} ({w01 / (0.1 * r['rate']):.1%})")
    print()
    print(f"{'rate':>10s} {'frames/s':>9s} | {'gateway load 500k / 1M':>24s} | {'+ ESC telemetry 500k / 1M':>26s}"
          f" | {'worst-case stuffing 500k / 1M':>30s}")
    for r in results:
        name = f"{r['rate']:g} Hz" + (" rec" if r["record"] else "")
        g5, g1 = r["load_gw"][500_000], r["load_gw"][1_000_000]
        e5, e1 = r["load_esc"][500_000], r["load_esc"][1_000_000]
        print(f"{name:>10s} {r['tx_frames_per_s']:9.0f} | {g5[0]:11.1%} / {g1[0]:9.1%} | "
              f"{g5[0] + e5[0]:12.1%} / {g1[0] + e1[0]:10.1%} | {g5[1] + e5[1]:14.1%} / {g1[1] + e1[1]:12.1%}")
    print()
    for r in results:
        print(f"{r['rate']:g} Hz{' rec' if r['record'] else ''}: {r['cycles']} cycles in {r['seconds']:.2f} s, "
              f"{r['fmu_steps']} FMU steps, {r['latency_samples']} latency samples, {r['esc_status']} esc.Status "
              f"received, {r['can_errors']} CAN errors; {r['sender']}")
    k = next((r for r in results if r["rate"] == 1000 and not r["record"]), None)
    if k is not None:
        w1 = k["worst_window"][1.0]
        ok = k["achieved_hz"] >= 990 and k["lat_gw_us"][1] < 1000
        print(f"\ngoal (1 kHz sustained: >= 990 Hz over the run; p99 gateway latency < 1 ms): "
              f"{'met' if ok else 'NOT met'} - {k['achieved_hz']:.1f} Hz, p99 {k['lat_gw_us'][1]:.0f} us; "
              f"every 1 s window >= 990 cycles (stricter, stalls included): {'yes' if w1 >= 990 else 'no'} "
              f"(worst {w1}); end-to-end p99 "
              f"{k['lat_e2e_us'][1]:.0f} us (includes up to one period of waiting for the next cycle)")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    if os.environ.get("UVMS_BENCH_JSON"):
        Path(os.environ["UVMS_BENCH_JSON"]).write_text(json.dumps(results, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
