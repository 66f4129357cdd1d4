"""Replay: re-run the gateway's FMU on a recording and check that it sends exactly what was recorded.

``replay(directory)`` rebuilds the recorded gateway from the configuration in the recording's
meta.json (the FMU must be the recorded one, same sha256, unless ``fmu=`` names another), on
python-can's in-process ``virtual`` bus and on :class:`ReplayLink` MAVLink connections (a real
pymavlink parser of our dialect fed with the recorded bytes, no socket). Then, cycle by cycle and
with the recorded loop clock, it puts the recorded received CAN frames on the virtual bus and the
recorded received MAVLink bytes into the links, calls ``Gateway.cycle(now)``, collects what the
gateway sent and compares it with what was recorded as sent in that cycle:

* CAN: every frame, identifier and data, bit for bit; a RawCommand that differs is reported per
  ESC index (recorded and replayed value), anything else per frame;
* MAVLink: every message sent, by message id and payload (the header's sequence number and a
  signature, which depends on the signing clock, are not compared).

What the gateway sent after its last cycle (the zero command of the shut down) is compared with
the replayed ``shutdown()``. Nothing here needs a bus, a socket or the wall clock.
"""

from __future__ import annotations

import copy
import dataclasses
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import can

from . import dronecan as dc
from . import mavlink as gm
from .recording import Cycle, Recording, RecordingError, read_recording, sha256_file

MAX_REPORTED = 20


# --------------------------------------------------------------------------- a MAVLink link without a socket
class ReplayLink:
    """Looks like the pymavlink connection the gateway reads: ``recv_msg()``, ``mav`` (a MAVLink
    instance of our dialect whose output is collected in :attr:`sent`), ``close()``."""

    def __init__(self, dialect, source_system: int, source_component: int):
        self.source_system, self.source_component = source_system, source_component
        self.mav = gm.new_mavlink(dialect, source_system, source_component, file=self)
        self._parser = self.mav  # received bytes go through the same (signing-aware) parser
        self._queue: list = []
        self.sent = bytearray()
        self.closed = False

    def feed(self, data: bytes) -> None:
        """Bytes as they arrived; parsed now, returned by recv_msg() in order."""
        self._queue.extend(gm.parse(self._parser, bytes(data)))

    def recv_msg(self):
        return self._queue.pop(0) if self._queue else None

    def write(self, buf) -> None:
        self.sent += bytes(buf)

    def take_sent(self) -> bytes:
        out, self.sent = bytes(self.sent), bytearray()
        return out

    def close(self) -> None:
        self.closed = True


# --------------------------------------------------------------------------- comparison (pure)
@dataclass(frozen=True)
class Mismatch:
    cycle: int | None  # None: after the last cycle (shut down)
    now: float | None
    what: str

    def __str__(self) -> str:
        where = "after the last cycle (shut down)" if self.cycle is None else \
            f"cycle {self.cycle} (t = {self.now!r} s)"
        return f"{where}: {self.what}"


def _frame_key(m: can.Message) -> tuple:
    return (m.arbitration_id, bool(m.is_extended_id), bytes(m.data))


def raw_commands(frames: Sequence[can.Message]) -> list[tuple[int, ...]]:
    """Every complete RawCommand transfer in frames (checked by our reassembler, CRC included)."""
    r = dc.Reassembler()
    out = []
    for m in frames:
        if not m.is_extended_id:
            continue
        res = r.feed(m.arbitration_id, bytes(m.data), 0.0)
        if isinstance(res, dc.Transfer) and res.data_type_id == dc.RAW_COMMAND_ID:
            cmd = res.decode()
            if cmd is not None:
                out.append(tuple(cmd))
    return out


def compare_can(cycle: int | None, now: float | None, recorded: Sequence[can.Message],
                replayed: Sequence[can.Message]) -> list[Mismatch]:
    rec, rep = [_frame_key(m) for m in recorded], [_frame_key(m) for m in replayed]
    if rec == rep:
        return []
    out = []
    rc, pc = raw_commands(recorded), raw_commands(replayed)
    for n, (a, b) in enumerate(zip(rc, pc)):
        if a != b:
            if len(a) != len(b):
                out.append(Mismatch(cycle, now, f"RawCommand {n}: {len(a)} ESCs recorded, {len(b)} replayed"))
            for esc, (x, y) in enumerate(zip(a, b)):
                if x != y:
                    out.append(Mismatch(cycle, now, f"RawCommand {n}: ESC {esc}: recorded {x}, replayed {y}"))
    if len(rc) != len(pc):
        out.append(Mismatch(cycle, now, f"{len(rc)} RawCommand transfers recorded, {len(pc)} replayed"))
    if not out:  # the RawCommands agree: some other frame differs
        for n in range(max(len(rec), len(rep))):
            a = rec[n] if n < len(rec) else None
            b = rep[n] if n < len(rep) else None
            if a != b:
                fmt = lambda k: "nothing" if k is None else f"id 0x{k[0]:08X} data {k[2].hex()}"
                out.append(Mismatch(cycle, now, f"CAN frame {n}: recorded {fmt(a)}, replayed {fmt(b)}"))
                break
    return out


def mavlink_keys(mav, data: bytes) -> list[tuple[str, bytes]]:
    """(message type, payload) of every message in data."""
    return [(m.get_type(), bytes(m.get_payload() or b"")) for m in gm.parse(mav, data)]


def compare_mavlink(cycle: int | None, now: float | None, conn: int, recorded: list, replayed: list) -> list[Mismatch]:
    if recorded == replayed:
        return []
    for n in range(max(len(recorded), len(replayed))):
        a = recorded[n] if n < len(recorded) else None
        b = replayed[n] if n < len(replayed) else None
        if a != b:
            fmt = lambda k: "nothing" if k is None else f"{k[0]} payload {k[1].hex()}"
            return [Mismatch(cycle, now, f"MAVLink connection {conn}, message {n} sent: recorded {fmt(a)}, "
                             f"replayed {fmt(b)}")]
    return []


@dataclass
class ReplayResult:
    path: Path
    cycles: int = 0
    can_frames: int = 0
    raw_commands: int = 0
    mav_messages: int = 0
    mismatches: list[Mismatch] = field(default_factory=list)
    mismatch_count: int = 0
    mismatched_cycles: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.mismatch_count == 0

    def summary(self) -> str:
        head = (f"{self.path}: {self.cycles} cycles replayed; {self.can_frames} CAN frames "
                f"({self.raw_commands} RawCommands) and {self.mav_messages} MAVLink messages compared")
        lines = [head]
        if self.ok:
            lines.append("  identical: every command reproduced bit for bit")
        else:
            lines.append(f"  MISMATCH in {self.mismatched_cycles} cycle(s), {self.mismatch_count} difference(s); "
                         f"first {min(len(self.mismatches), MAX_REPORTED)}:")
            lines += [f"    {m}" for m in self.mismatches[:MAX_REPORTED]]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


# --------------------------------------------------------------------------- replay (I/O at the edge)
def recorded_config(rec: Recording, fmu: str | Path | None = None):
    """The gateway configuration of a recording (its FMU checked against the recorded sha256)."""
    from .config import parse_config

    meta = rec.meta
    text = meta.get("config_text")
    if not text:
        raise RecordingError(f"{rec.path}/meta.json: expected the recorded configuration (config_text), "
                             "found none")
    base = Path(meta["config_dir"]) if meta.get("config_dir") else None
    data = tomllib.loads(text)
    if meta.get("signing_key_redacted"):  # the key stays in the original configuration file
        orig = meta.get("config_path", "?")
        try:
            key = tomllib.loads(Path(orig).read_text())["mavlink"]["signing"]["key"]
        except (OSError, KeyError, TypeError, tomllib.TOMLDecodeError) as exc:
            raise RecordingError(f"{rec.path}: the MAVLink signing key was not recorded; expected it in the "
                                 f"original configuration {orig}, got {exc!r}") from None
        data["mavlink"]["signing"]["key"] = key
    cfg = parse_config(data, meta.get("config_path", str(rec.path)), base_dir=base)
    if fmu is not None:
        cfg = dataclasses.replace(cfg, fmu=dataclasses.replace(cfg.fmu, path=Path(fmu)))
    else:
        want, have = meta.get("fmu_sha256"), sha256_file(cfg.fmu.path)
        if want and have != want:
            raise RecordingError(f"{rec.path}: fmu {cfg.fmu.path}: expected the recorded FMU (sha256 {want[:16]}...), "
                                 f"got {'no file' if have is None else 'sha256 ' + have[:16] + '...'} "
                                 "(pass --fmu FILE to replay on another FMU)")
    if getattr(cfg, "recording", None) is not None:
        cfg = dataclasses.replace(cfg, recording=None)
    return cfg


def replay(directory: str | Path, *, fmu: str | Path | None = None, dialect=None,
           max_reported: int = MAX_REPORTED) -> ReplayResult:
    from .loop import FINALIZED, Gateway

    rec = read_recording(directory)
    cfg = recorded_config(rec, fmu)
    dialect = dialect or gm.load_dialect()
    result = ReplayResult(rec.path)
    if rec.leftover_frames or rec.leftover_messages:
        result.notes.append(f"{rec.leftover_frames} CAN frames and {rec.leftover_messages} MAVLink messages "
                            "after the last complete cycle (a killed run's last cycle) not replayed")
    channel = f"uvms_replay_{uuid.uuid4().hex}"
    gw_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    feeder = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    m = cfg.mavlink
    links = [ReplayLink(dialect, m.system_id, m.component_id) for _ in m.connections]
    parser = gm.new_mavlink(dialect, 255, 0)
    gw = Gateway(cfg, bus=gw_bus, mavlinks=links, dialect=dialect)
    try:
        gw.configure()
        for link, ts in zip(links, rec.meta.get("signing_timestamps") or ()):
            if ts is not None and getattr(link.mav.signing, "secret_key", None) is not None:
                link.mav.signing.timestamp = ts  # the signing clock of the recorded run
        cycles = rec.cycles
        tail: list[Cycle] = []
        while cycles and cycles[-1].k is None:
            tail.insert(0, cycles[-1])
            cycles = cycles[:-1]
        for c in cycles:
            if c.k is None:
                result.notes.append("frames sent between cycles (not by the loop) were skipped")
                continue
            for msg in c.can_rx:
                feeder.send(copy.copy(msg))
            for conn, buf in c.mav_rx:
                if conn < len(links):
                    links[conn].feed(buf)
            gw.cycle(c.now)
            _check(result, c.k, c.now, c, feeder, links, parser, max_reported)
            result.cycles += 1
        if gw.lifecycle != FINALIZED:
            gw.shutdown()
        if tail:
            merged = Cycle(None, None, [], [f for t in tail for f in t.can_tx], [],
                           [x for t in tail for x in t.mav_tx])
            _check(result, None, None, merged, feeder, links, parser, max_reported)
    finally:
        if gw.lifecycle != FINALIZED:
            try:
                gw.shutdown()
            except Exception:
                pass
        gw_bus.shutdown()
        feeder.shutdown()
    return result


def _check(result: ReplayResult, k, now, c: Cycle, feeder, links, parser, max_reported: int) -> None:
    produced = []
    while (msg := feeder.recv(timeout=0.0)) is not None:
        produced.append(msg)
    bad = compare_can(k, now, c.can_tx, produced)
    result.can_frames += len(c.can_tx)
    result.raw_commands += len(raw_commands(c.can_tx))
    for i, link in enumerate(links):
        rec_keys = mavlink_keys(parser, b"".join(buf for conn, buf in c.mav_tx if conn == i))
        rep_keys = mavlink_keys(parser, link.take_sent())
        result.mav_messages += len(rec_keys)
        bad += compare_mavlink(k, now, i, rec_keys, rep_keys)
    if bad:
        result.mismatched_cycles += 1
        result.mismatch_count += len(bad)
        room = max_reported - len(result.mismatches)
        result.mismatches += bad[:max(0, room)]


def replay_all(directories: Sequence[str | Path], *, fmu=None) -> list[ReplayResult]:
    return [replay(d, fmu=fmu) for d in directories]
