"""Fuzz the gateway's input paths: random and mutated CAN frames and MAVLink bytes, through the real
Gateway (controller FMU, python-can virtual bus, a real pymavlink parser of our dialect), with no
exception allowed out of ``Gateway.cycle``.

Each hypothesis example is one loop cycle's worth of input, drawn from:

* random CAN frames: any identifier (11 or 29 bit), 0..8 data bytes, remote and error frames;
* valid DroneCAN transfers (esc.Status, RawCommand, NodeStatus with random field values and
  source nodes, single- and multi-frame) and mutations of them: a frame dropped, duplicated,
  reordered, truncated or extended, a bit flipped in the data (tail byte, transfer CRC, payload)
  or in the identifier;
* every cycle first a valid sensor set (and every 5 cycles an arm command from the ground
  station), so that most cycles run armed and the fuzzed values that follow reach the FMU step;
* MAVLink bytes: valid messages of our dialect (ATTITUDE, LOCAL_POSITION_NED, ODOMETRY,
  JOINT_STATE, COMMAND_LONG arm / disarm from the ground station or another system,
  SET_POSITION_TARGET_LOCAL_NED, HEARTBEAT) with random values (NaN, inf, huge), MAVLink 1 and 2,
  and mutations of them (bit flips, truncation, random bytes spliced in, two frames glued), and
  pure garbage. The bytes go through ``MAVLink.parse_buffer`` of the dialect (the parser pymavlink
  connections use) and the parsed messages, BAD_DATA included, into the gateway's receive path.

Run:  .venv/bin/python benchmarks/fuzz_gateway.py [--inputs 100000] [--seed 1]
Prints the number of inputs of each kind, what the gateway counted (frames, rejections, errors)
and the time taken. tests/test_gateway_fuzz.py runs the same with a few thousand inputs.
"""

from __future__ import annotations

import argparse
import math
import random
import sys
import time
import tomllib
import uuid
from pathlib import Path

import can
from hypothesis import HealthCheck, Phase, given, seed as hyp_seed, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gateway import dronecan as dc  # noqa: E402
from gateway import mavlink as gm  # noqa: E402
from gateway.config import parse_config  # noqa: E402
from gateway.loop import Gateway  # noqa: E402
from gateway.replay import ReplayLink  # noqa: E402

EXAMPLE = ROOT / "gateway" / "example.toml"
GCS = 255

# --------------------------------------------------------------------------- strategies
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=32),
                   st.sampled_from([0.0, -0.0, 1e30, -1e30, math.nan, math.inf, 0.5]))
u8 = st.integers(0, 255)

random_frame = st.builds(
    lambda ext, ident, data, rtr, err: (ident & (0x1FFFFFFF if ext else 0x7FF), ext, data, rtr, err),
    st.booleans(), st.integers(0, 0x1FFFFFFF), st.binary(max_size=8),
    st.sampled_from([False] * 9 + [True]), st.sampled_from([False] * 9 + [True]))


@st.composite
def dronecan_frames(draw):
    """A valid transfer as frames (can_id, data)."""
    kind = draw(st.sampled_from(["status", "raw", "node"]))
    src = draw(st.integers(1, 127))
    tid = draw(st.integers(0, 31))
    if kind == "status":
        s = dc.EscStatus(draw(st.integers(0, 2**32 - 1)), draw(floats), draw(floats), draw(floats),
                         draw(st.integers(-2**17, 2**17 - 1)), draw(st.integers(0, 127)), draw(st.integers(0, 31)))
        return dc.encode_esc_status(s, source_node_id=src, transfer_id=tid)
    if kind == "raw":
        cmd = draw(st.lists(st.integers(-8192, 8191), min_size=1, max_size=20))
        return dc.encode_raw_command(cmd, source_node_id=src, transfer_id=tid)
    ns = dc.NodeStatus(draw(st.integers(0, 2**32 - 1)), draw(st.integers(0, 3)), draw(st.integers(0, 7)),
                       draw(st.integers(0, 7)), draw(st.integers(0, 65535)))
    return dc.encode_node_status(ns, source_node_id=src, transfer_id=tid)


_DRONECAN = dronecan_frames()


@st.composite
def mutated_transfer(draw):
    """A valid transfer (values drawn by hypothesis) with 0..3 mutations (chosen by a drawn seed)."""
    frames = [(i, bytearray(d)) for i, d in draw(_DRONECAN)]
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    for _ in range(rnd.randint(0, 3)):
        if not frames:
            break
        op = rnd.choice(["drop", "dup", "swap", "trunc", "extend", "flip", "flip_id", "none"])
        n = rnd.randrange(len(frames))
        if op == "drop":
            frames.pop(n)
        elif op == "dup":
            frames.insert(n, (frames[n][0], bytearray(frames[n][1])))
        elif op == "swap" and len(frames) > 1:
            m = rnd.randrange(len(frames))
            frames[n], frames[m] = frames[m], frames[n]
        elif op == "trunc":
            frames[n] = (frames[n][0], frames[n][1][:rnd.randint(0, len(frames[n][1]))])
        elif op == "extend" and len(frames[n][1]) < 8:
            frames[n][1].extend(rnd.randbytes(rnd.randint(1, 8 - len(frames[n][1]))))
        elif op == "flip" and frames[n][1]:
            frames[n][1][rnd.randrange(len(frames[n][1]))] ^= 1 << rnd.randrange(8)
        elif op == "flip_id":
            frames[n] = (frames[n][0] ^ (1 << rnd.randrange(29)), frames[n][1])
    return [(i, True, bytes(d), False, False) for i, d in frames]


_MSG_STRATEGIES: dict = {}


def mavlink_messages(d):
    """(cached per dialect)"""
    s = _MSG_STRATEGIES.get(id(d))
    if s is None:
        s = _MSG_STRATEGIES[id(d)] = _mavlink_messages(d)
    return s


def _mavlink_messages(d):
    """A strategy of (message, force_mavlink1) of our dialect with random values."""
    att = st.builds(d.MAVLink_attitude_message, st.integers(0, 2**32 - 1), floats, floats, floats, floats,
                    floats, floats)
    pos = st.builds(d.MAVLink_local_position_ned_message, st.integers(0, 2**32 - 1), floats, floats, floats,
                    floats, floats, floats)
    odo = st.builds(lambda t, x, q, v: d.MAVLink_odometry_message(t, 1, 12, x, x, x, q, v, v, v, v, v, v,
                                                                  [math.nan] * 21, [math.nan] * 21, 0, 0, 0),
                    st.integers(0, 2**63), floats, st.lists(floats, min_size=4, max_size=4), floats)
    js = st.builds(lambda t, n, p, v, e: _joint_state(d, t, n, p, v, e), st.integers(0, 2**32 - 1),
                   st.integers(0, 255), st.lists(floats, min_size=8, max_size=8),
                   st.lists(floats, min_size=8, max_size=8), st.lists(floats, min_size=8, max_size=8))
    cmd = st.builds(lambda ts, tc, c, p1: d.MAVLink_command_long_message(ts, tc, c, 0, p1, 0, 0, 0, 0, 0, 0),
                    st.sampled_from([1, 1, 1, 0, 7]), st.sampled_from([1, 0, 3]),
                    st.sampled_from([400, 400, 400, 176, 0, 65535]), st.sampled_from([1.0, 0.0, 0.5, math.nan]))
    spt = st.builds(lambda t, mask, x: d.MAVLink_set_position_target_local_ned_message(
        t, 1, 1, 1, mask, x, x, x, x, x, x, x, x, x, x, x), st.integers(0, 2**32 - 1), st.integers(0, 65535), floats)
    hb = st.builds(lambda a, b: d.MAVLink_heartbeat_message(a, b, 0, 0, 0, 3), u8, u8)
    return st.tuples(st.one_of(att, pos, odo, js, cmd, spt, hb), st.sampled_from([False] * 7 + [True]),
                     st.sampled_from([GCS, GCS, GCS, 42, 1]))


def _joint_state(d, t, n, p, v, e):
    m = gm.joint_state_message(d, t, [0.0] * 4)
    m.count, m.position, m.velocity, m.effort = n, p, v, e
    return m


def pack(d, msg, v1: bool, src: int) -> bytes:
    mav = d.MAVLink(None, srcSystem=src, srcComponent=190)
    try:
        return bytes(msg.pack(mav, force_mavlink1=v1))
    except Exception:  # a value the packer itself refuses (e.g. count > 255): garbage instead
        return b"\xfd\x00"


@st.composite
def mavlink_bytes(draw, d):
    """Valid messages (values drawn by hypothesis), mutated (by a drawn seed), glued, or garbage."""
    kind = draw(st.sampled_from(["valid", "valid", "mutated", "mutated", "garbage", "glued"]))
    if kind == "garbage":
        return draw(st.binary(max_size=300)), kind
    msg, v1, src = draw(mavlink_messages(d))
    buf = bytearray(pack(d, msg, v1, src))
    rnd = random.Random(draw(st.integers(0, 2**32 - 1)))
    if kind == "glued":
        msg2, v1b, src2 = draw(mavlink_messages(d))
        buf += pack(d, msg2, v1b, src2)
        buf = buf[:rnd.randint(0, len(buf))] + buf
    if kind == "mutated":
        for _ in range(rnd.randint(1, 4)):
            op = rnd.choice(["flip", "trunc", "splice", "len"])
            if op == "flip" and buf:
                buf[rnd.randrange(len(buf))] ^= 1 << rnd.randrange(8)
            elif op == "trunc":
                buf = buf[:rnd.randint(0, len(buf))]
            elif op == "splice":
                i = rnd.randint(0, len(buf))
                buf[i:i] = rnd.randbytes(rnd.randint(1, 16))
            elif op == "len" and len(buf) > 1:
                buf[1] = rnd.randrange(256)
    return bytes(buf), kind


# --------------------------------------------------------------------------- the target
class FuzzTarget:
    """The real Gateway with its CAN input on a virtual bus and its MAVLink input on a
    :class:`gateway.replay.ReplayLink` (our dialect's parser, no socket)."""

    def __init__(self, fmu: Path, keep_armed: bool = True):
        d = tomllib.loads(EXAMPLE.read_text())
        d["fmu"]["path"] = str(fmu)
        d["can"]["interface"], d["can"]["channel"] = "virtual", f"uvms_fuzz_{uuid.uuid4().hex}"
        d["safety"]["esc_timeout"] = 0.05
        self.config = parse_config(d, "fuzz.toml")
        self.dialect = gm.load_dialect()
        ch = self.config.can.channel
        self.bus = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
        self.feeder = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
        self.link = ReplayLink(self.dialect, 1, 1)
        self.gw = Gateway(self.config, bus=self.bus, mavlinks=[self.link], dialect=self.dialect)
        self.gw.configure()
        self.now = 0.0
        self.keep_armed = keep_armed
        self._gcs = gm.new_mavlink(self.dialect, GCS, 190)
        self.counts = {"examples": 0, "can_random": 0, "can_mutated_transfer_frames": 0, "mav_chunks": 0,
                       "mav_bytes": 0, "mav_valid": 0, "mav_mutated": 0, "mav_garbage": 0, "mav_glued": 0,
                       "cycles": 0, "armed_cycles": 0, "fmu_failures": 0}
        self.fmu_failure_examples: list[str] = []
        self.rebuild_every = 50

    def baseline(self) -> bytes:
        """Valid sensors (and every 5 cycles an arm command) so that the fuzzed values also meet
        an armed gateway and its FMU step; the fuzzed input of the cycle comes after them."""
        d, ms, g = self.dialect, int(self.now * 1000), self._gcs
        out = [gm.pack(g, d.MAVLink_attitude_message(ms, 0.01, -0.02, 0.1, 0.0, 0.0, 0.0)),
               gm.pack(g, d.MAVLink_local_position_ned_message(ms, 0.0, 0.0, 0.3, 0.0, 0.0, 0.0)),
               gm.pack(g, gm.joint_state_message(d, ms, [0.0, 0.5, 0.5, 0.0], [0.0] * 4))]
        if self.counts["cycles"] % 5 == 0:
            out.append(gm.pack(g, d.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0)))
        return b"".join(out)

    def feed(self, can_frames, mav_chunks) -> None:
        if self.keep_armed:
            self.link.feed(self.baseline())
        for (ident, ext, data, rtr, err), random_kind in can_frames:
            self.feeder.send(can.Message(arbitration_id=ident, is_extended_id=ext, data=data,
                                         is_remote_frame=rtr, is_error_frame=err, check=False))
            self.counts["can_random" if random_kind else "can_mutated_transfer_frames"] += 1
        for buf, kind in mav_chunks:
            self.link.feed(buf)
            self.counts["mav_chunks"] += 1
            self.counts["mav_bytes"] += len(buf)
            self.counts[f"mav_{kind}"] += 1
        self.gw.cycle(self.now)  # must not raise
        self.counts["armed_cycles"] += getattr(self.gw.state, "name", "") == "ARMED"
        if self.gw.fmu_failed and self.keep_armed and self.counts["cycles"] % self.rebuild_every == 0:
            self.rebuild()
        while self.feeder.recv(timeout=0.0) is not None:  # what the gateway sent
            pass
        self.link.take_sent()
        self.now = round(self.now + self.config.rates.period, 9)
        self.counts["cycles"] += 1
        self.counts["examples"] += 1

    def rebuild(self) -> None:
        """The FMU refused a step (it is then in its Error state for good): count it, and start a new
        gateway (new FMU instance) on the same buses so that the armed path keeps being fuzzed."""
        self.counts["fmu_failures"] += 1
        if len(self.fmu_failure_examples) < 3:
            self.fmu_failure_examples.append(self.gw.fmu_failed)
        old = self.gw
        old.shutdown()
        self.gw = Gateway(self.config, bus=self.bus, mavlinks=[self.link], dialect=self.dialect)
        self.gw.configure()
        for k, v in old.stats.items():  # keep the totals
            self.gw.stats[k] = self.gw.stats.get(k, 0) + v
        self.gw.reassembler.rejected = {k: v + self.gw.reassembler.rejected[k]
                                        for k, v in old.reassembler.rejected.items()}
        self.gw.reassembler.ignored = {k: v + self.gw.reassembler.ignored[k]
                                       for k, v in old.reassembler.ignored.items()}

    @property
    def inputs(self) -> int:
        c = self.counts
        return c["can_random"] + c["can_mutated_transfer_frames"] + c["mav_chunks"]

    def close(self) -> None:
        self.gw.shutdown()
        self.bus.shutdown()
        self.feeder.shutdown()


def example_strategy(d):
    can_part = st.lists(st.one_of(random_frame.map(lambda f: [(f, True)]),
                                  mutated_transfer().map(lambda fs: [(f, False) for f in fs])),
                        max_size=8).map(lambda xs: [f for x in xs for f in x])
    mav_part = st.lists(mavlink_bytes(d), max_size=8)
    return st.tuples(can_part, mav_part)


def run(target: FuzzTarget, inputs: int, seed: int | None = 1) -> dict:
    """Hypothesis examples until at least ``inputs`` inputs went in; returns counts and stats."""
    strat = example_strategy(target.dialect)
    t0 = time.perf_counter()
    while target.inputs < inputs:
        remaining = inputs - target.inputs
        n = max(50, min(20_000, remaining // 6))  # about 8 inputs per example

        @settings(max_examples=n, deadline=None, database=None, phases=[Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(strat)
        def one(ex):
            target.feed(*ex)

        if seed is not None:
            one = hyp_seed(seed + target.counts["examples"])(one)
        one()
    elapsed = time.perf_counter() - t0
    gw = target.gw
    r = gw.reassembler
    return {"inputs": target.inputs, **target.counts, "seconds": round(elapsed, 1),
            "gateway_stats": dict(gw.stats), "dronecan_rejected": {k.value: v for k, v in r.rejected.items() if v},
            "dronecan_ignored": {k.value: v for k, v in r.ignored.items() if v},
            "state": getattr(gw.state, "name", str(gw.state)), "errors_kept": len(gw.errors),
            "fmu_failure_examples": list(target.fmu_failure_examples)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--inputs", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--fmus", type=Path, default=ROOT / "build" / "fmus")
    args = ap.parse_args(argv)
    fmu = args.fmus / "fmi2" / "UVMSController.fmu"
    if not fmu.exists():
        from uvms_fmu.fmu.build import build

        build("2", "bluerov2_heavy", "alpha5", args.fmus)
    target = FuzzTarget(fmu)
    try:
        res = run(target, args.inputs, args.seed)
    finally:
        target.close()
    print(f"fuzz_gateway: {res['inputs']} inputs in {res['examples']} hypothesis examples "
          f"({res['cycles']} gateway cycles), {res['seconds']} s, no exception")
    for k in ("can_random", "can_mutated_transfer_frames", "mav_chunks", "mav_valid", "mav_mutated",
              "mav_garbage", "mav_glued", "mav_bytes", "armed_cycles", "fmu_failures"):
        print(f"  {k:28s} {res[k]:>9d}")
    print("  gateway counted:")
    for k, v in res["gateway_stats"].items():
        print(f"    {k:26s} {v:>9d}")
    print(f"  DroneCAN rejected: {res['dronecan_rejected']}")
    print(f"  DroneCAN ignored:  {res['dronecan_ignored']}")
    print(f"  final state: {res['state']}")
    print(f"  FMU failures (FMU refused a step; gateway rebuilt, at most every {target.rebuild_every} "
          f"cycles): {res['fmu_failures']}")
    for e in res["fmu_failure_examples"]:
        print(f"    e.g. {e[:160]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
