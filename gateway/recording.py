"""Recording: every CAN frame and MAVLink message the gateway receives and sends, cycle by cycle.

A recording is a directory::

    meta.json       what replay needs besides the traffic: the configuration text and where it was
                    read from, the FMU path and its sha256, the formats, versions, start time
    can.log         every CAN frame received (R) and sent (T), python-can's candump -L writer
    (or can.asc)    (``CanutilsLogWriter``) or Vector ASC (``ASCWriter``), chosen by ``format``
    mavlink.tlog    every MAVLink message received and sent, pymavlink's tlog format: for each
                    message an 8-byte big-endian timestamp (microseconds since the Unix epoch)
                    followed by the raw message bytes (signature included)
    cycles.jsonl    one JSON line per loop cycle: ``k`` (cycle number), ``now`` (the loop clock in
                    s, written with repr so that it reads back bit-for-bit), ``wall`` (Unix time),
                    ``can`` (one letter per CAN frame of the cycle in log order: R received,
                    T sent), ``mav`` (one integer per tlog entry of the cycle: i = received on
                    connection i, -1 - i = sent on connection i), ``bad`` (MAVLink bytes the
                    parser rejected, BAD_DATA: counted, not in the tlog). Frames the gateway
                    sends outside a cycle (disarm, shut down) get a line with ``"k": null``.

The files are flushed at the end of every cycle, the two traffic files before the cycle line, so
a cycle line means its frames are in the operating system's hands: a SIGKILL loses at most the
cycle in progress (its frames may be in the traffic files without a cycle line; readers ignore
them). The files are not fsync'ed: a power cut can lose what the kernel had not written yet.

The :class:`Recorder` is a gateway *tap*: an object whose methods ``begin_cycle(now)``,
``end_cycle()``, ``can_rx(msg)``, ``can_tx(msg)`` and ``mav_rx(conn, msg)`` the loop calls
(``Gateway.recorder``); :meth:`Recorder.attach` also sets the MAVLink send callback of every
connection. A recorder never raises into the loop: an I/O error stops the recording, is logged
and is kept in :attr:`Recorder.failed`. :class:`Taps` lets several taps share the one hook.
"""

from __future__ import annotations

import hashlib
import json
import logging
import struct
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import can

from uvms_fmu.errors import ConfigError, UVMSError

log = logging.getLogger("uvms.gateway.recording")

CAN_FORMATS = ("log", "asc")
META_FILE = "meta.json"
TLOG_FILE = "mavlink.tlog"
CYCLES_FILE = "cycles.jsonl"
FORMAT_VERSION = 1
REDACTED = "<redacted>"
_TS = struct.Struct(">Q")


class RecordingError(UVMSError):
    """A recording cannot be written or read (names the file and what is wrong)."""


def can_file(can_format: str) -> str:
    return f"can.{can_format}"


# --------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class RecordingConfig:
    path: Path  # the recording directory (created; must not hold a recording already)
    format: str = "log"  # CAN log: "log" (candump -L) or "asc"


def parse_recording(data: dict, source: str, base_dir: Path | None) -> RecordingConfig | None:
    """The ``[recording]`` table of a gateway TOML (None when absent). Relative paths are
    relative to the TOML file, like ``fmu.path``."""
    if "recording" not in data:
        return None
    t = data["recording"]
    if not isinstance(t, dict):
        raise ConfigError(source, "recording", "a table", t)
    for k in t:
        if k not in ("path", "format"):
            raise ConfigError(source, f"recording.{k}", "one of ['path', 'format']", f"unknown key {k!r}")
    p = t.get("path")
    if not (isinstance(p, str) and p):
        raise ConfigError(source, "recording.path", "a non-empty string (a directory)",
                          p if "path" in t else "nothing (missing)")
    fmt = t.get("format", "log")
    if fmt not in CAN_FORMATS:
        raise ConfigError(source, "recording.format", f"one of {list(CAN_FORMATS)}", fmt)
    path = Path(p)
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    return RecordingConfig(path, fmt)


def sha256_file(path: Path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


# --------------------------------------------------------------------------- taps
class Taps:
    """Several taps behind ``Gateway.recorder``: each call goes to every member that has it."""

    _HOOKS = ("begin_cycle", "end_cycle", "can_rx", "can_tx", "mav_rx")

    def __init__(self, *taps):
        self.taps = [t for t in taps if t is not None]
        for hook in self._HOOKS:
            fns = [getattr(t, hook) for t in self.taps if hasattr(t, hook)]
            setattr(self, hook, _fan_out(fns))


def _fan_out(fns):
    if not fns:
        return lambda *args: None
    if len(fns) == 1:
        return fns[0]

    def call(*args):
        for f in fns:
            f(*args)
    return call


# --------------------------------------------------------------------------- writing
class Recorder:
    """Writes a recording directory (see the module docstring). Use :meth:`attach` once the
    gateway is configured (so that its MAVLink connections exist), :meth:`close` at the end."""

    def __init__(self, directory: str | Path, can_format: str = "log", *, meta: dict | None = None,
                 channel: str | None = None):
        if can_format not in CAN_FORMATS:
            raise RecordingError(f"recording format: expected one of {list(CAN_FORMATS)}, got {can_format!r}")
        self.dir = Path(directory)
        self.format = can_format
        if (self.dir / CYCLES_FILE).exists():
            raise RecordingError(f"{self.dir}: expected a new or empty directory, it holds a recording "
                                 f"already ({CYCLES_FILE})")
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            kw = {"channel": channel} if channel and can_format == "log" else {}
            self._can = can.Logger(str(self.dir / can_file(can_format)), **kw)
            self._tlog = open(self.dir / TLOG_FILE, "wb")
            self._cycles = open(self.dir / CYCLES_FILE, "w")
        except OSError as exc:
            raise RecordingError(f"{self.dir}: cannot create the recording: {exc}") from exc
        self.meta = {"format_version": FORMAT_VERSION, "can_format": can_format,
                     "can_file": can_file(can_format), "tlog_file": TLOG_FILE,
                     "cycles_file": CYCLES_FILE, "started_unix": time.time(),
                     "python_can": can.__version__, **(meta or {})}
        self._write_meta()
        self.failed: str | None = None
        self.closed = False
        self.cycles = 0
        self.frames = 0
        self.messages = 0
        self._conn_index: dict[int, int] = {}
        self._in_cycle = False
        self._k = -1
        self._now = 0.0
        self._can_dirs: list[str] = []
        self._mav: list[int] = []
        self._bad = 0

    @classmethod
    def for_gateway(cls, directory, can_format: str, config, config_path: str | Path | None = None,
                    **extra) -> "Recorder":
        """A recorder whose meta.json holds what replay needs to rebuild ``config``'s gateway."""
        meta: dict[str, Any] = {"config_source": str(config.source), "fmu_path": str(config.fmu.path),
                                "fmu_sha256": sha256_file(config.fmu.path),
                                "mavlink_connections": list(config.mavlink.connections),
                                "loop_hz": config.rates.loop_hz, **extra}
        if config_path is not None:
            p = Path(config_path).resolve()
            meta["config_path"] = str(p)
            meta["config_dir"] = str(p.parent)
            try:
                text = p.read_text()
            except OSError as exc:
                raise RecordingError(f"{p}: cannot read the configuration to record it: {exc}") from exc
            # an inline MAVLink signing key is not copied into the recording (replay reads it from
            # the original configuration file)
            try:
                key = tomllib.loads(text).get("mavlink", {}).get("signing", {}).get("key")
            except (tomllib.TOMLDecodeError, AttributeError):
                key = None
            if isinstance(key, str) and key:
                text = text.replace(key, REDACTED)
                meta["signing_key_redacted"] = True
            meta["config_text"] = text
        try:
            import pymavlink

            from . import mavlink as gm

            meta["pymavlink"] = pymavlink.__version__
            meta["dialect_key"] = gm.dialect_key()
        except Exception:  # informative only
            pass
        return cls(directory, can_format, meta=meta, channel=str(config.can.channel))

    def _write_meta(self) -> None:
        (self.dir / META_FILE).write_text(json.dumps(self.meta, indent=2, sort_keys=True) + "\n")

    # ------------------------------------------------------------------ wiring
    def attach(self, gateway) -> None:
        """Become ``gateway.recorder`` (beside the taps already there) and record what its MAVLink
        connections send."""
        cur = getattr(gateway, "recorder", None)
        gateway.recorder = self if cur is None else Taps(cur, self)
        signing = []
        for i, conn in enumerate(gateway.mavlinks or ()):
            self.attach_connection(conn, i)
            s = getattr(conn.mav, "signing", None)
            signing.append(s.timestamp if s is not None and s.secret_key is not None else None)
        self.meta["signing_timestamps"] = signing  # replay starts the signing clock there
        try:
            self._write_meta()
        except OSError as exc:
            self._fail(f"meta.json: {exc!r}")


    def attach_connection(self, conn, index: int) -> None:
        self._conn_index[id(conn)] = index
        mav = conn.mav
        prev = getattr(mav, "send_callback", None)
        prev_args = getattr(mav, "send_callback_args", None) or ()
        prev_kwargs = getattr(mav, "send_callback_kwargs", None) or {}

        def on_send(msg, *_a, **_k):
            self.mav_tx(index, msg)
            if prev is not None:
                prev(msg, *prev_args, **prev_kwargs)
        mav.set_send_callback(on_send)

    # ------------------------------------------------------------------ the hooks
    def begin_cycle(self, now: float) -> None:
        if self.failed or self.closed:
            return
        if self._can_dirs or self._mav or self._bad:  # sent between cycles (disarm, ...)
            self._write_line(None, None)
        self._in_cycle = True
        self._k += 1
        self._now = now

    def end_cycle(self) -> None:
        if self.failed or self.closed:
            return
        self._write_line(self._k, self._now)
        self._in_cycle = False
        self.cycles += 1

    def can_rx(self, msg: can.Message) -> None:
        self._can_write(msg, True)

    def can_tx(self, msg: can.Message) -> None:
        self._can_write(msg, False)

    def mav_rx(self, conn, msg) -> None:
        if self.failed or self.closed:
            return
        if msg.get_type() == "BAD_DATA":
            self._bad += 1
            return
        ts = getattr(msg, "_timestamp", None) or time.time()
        self._tlog_write(self._conn_index.get(id(conn), 0), msg, ts)

    def mav_tx(self, index: int, msg) -> None:
        if self.failed or self.closed:
            return
        self._tlog_write(-1 - index, msg, time.time())

    # ------------------------------------------------------------------ writing
    def _can_write(self, msg: can.Message, rx: bool) -> None:
        if self.failed or self.closed:
            return
        try:
            ts = msg.timestamp if rx and msg.timestamp else time.time()
            self._can.on_message_received(can.Message(
                timestamp=ts, arbitration_id=msg.arbitration_id, is_extended_id=msg.is_extended_id,
                is_remote_frame=msg.is_remote_frame, is_error_frame=msg.is_error_frame,
                dlc=msg.dlc, data=msg.data, is_fd=msg.is_fd, is_rx=rx, check=False))
            self._can_dirs.append("R" if rx else "T")
            self.frames += 1
        except Exception as exc:
            self._fail(f"CAN log: {exc!r}")

    def _tlog_write(self, code: int, msg, ts: float) -> None:
        try:
            buf = msg.get_msgbuf()
            self._tlog.write(_TS.pack(int(ts * 1e6)) + bytes(buf))
            self._mav.append(code)
            self.messages += 1
        except Exception as exc:
            self._fail(f"tlog: {exc!r}")

    def _write_line(self, k: int | None, now: float | None) -> None:
        try:
            line = {"k": k, "now": now, "wall": time.time(), "can": "".join(self._can_dirs),
                    "mav": self._mav}
            if self._bad:
                line["bad"] = self._bad
            self._can.file.flush()
            self._tlog.flush()
            self._cycles.write(json.dumps(line, separators=(",", ":")) + "\n")
            self._cycles.flush()
        except Exception as exc:
            self._fail(f"flush: {exc!r}")
        self._can_dirs, self._mav, self._bad = [], [], 0

    def _fail(self, why: str) -> None:
        if self.failed is None:
            self.failed = why
            log.error("recording %s stopped: %s", self.dir, why)

    def close(self) -> None:
        if self.closed:
            return
        if not self.failed and (self._can_dirs or self._mav or self._bad):
            self._write_line(None, None)
        self.closed = True
        for f in (lambda: self._can.stop(), self._tlog.close, self._cycles.close):
            try:
                f()
            except Exception:
                pass


# --------------------------------------------------------------------------- reading
def mavlink_frame_length(buf: bytes, offset: int = 0) -> int:
    """Length in bytes of the MAVLink frame starting at ``offset`` (v1 or v2, signature included).

    Raises ValueError if the byte there is not a MAVLink start byte or the frame is truncated.
    """
    if offset + 2 > len(buf):
        raise ValueError(f"truncated MAVLink frame at byte {offset}")
    stx = buf[offset]
    if stx == 0xFD:
        if offset + 3 > len(buf):
            raise ValueError(f"truncated MAVLink 2 header at byte {offset}")
        n = 12 + buf[offset + 1] + (13 if buf[offset + 2] & 0x01 else 0)
    elif stx == 0xFE:
        n = 8 + buf[offset + 1]
    else:
        raise ValueError(f"expected a MAVLink start byte (0xFD or 0xFE) at byte {offset}, got 0x{stx:02X}")
    if offset + n > len(buf):
        raise ValueError(f"truncated MAVLink frame at byte {offset}: {n} bytes expected, "
                         f"{len(buf) - offset} present")
    return n


def split_tlog(data: bytes) -> tuple[list[tuple[int, bytes]], int]:
    """(timestamp in us, message bytes) of every complete entry, and the bytes left over (a
    partial last entry, as a kill can leave). Raises ValueError on bytes that are not a tlog."""
    out, i = [], 0
    while i < len(data):
        if i + 8 > len(data):
            break
        try:
            n = mavlink_frame_length(data, i + 8)
        except ValueError as exc:
            if "truncated" in str(exc):
                break
            raise ValueError(f"tlog entry {len(out)} (byte {i}): {exc}") from None
        out.append((_TS.unpack_from(data, i)[0], bytes(data[i + 8:i + 8 + n])))
        i += 8 + n
    return out, len(data) - i


@dataclass
class Cycle:
    """One recorded cycle (k None: frames sent between cycles)."""

    k: int | None
    now: float | None
    can_rx: list[can.Message]
    can_tx: list[can.Message]
    mav_rx: list[tuple[int, bytes]]  # (connection index, message bytes)
    mav_tx: list[tuple[int, bytes]]
    bad: int = 0


@dataclass
class Recording:
    path: Path
    meta: dict
    cycles: list[Cycle]
    leftover_frames: int  # in the traffic files after the last cycle line (a killed run's last cycle)
    leftover_messages: int

    @property
    def loop_cycles(self) -> list[Cycle]:
        return [c for c in self.cycles if c.k is not None]


def read_can_log(path: Path) -> list[can.Message]:
    """Every frame of a .log / .asc file (python-can's LogReader), in file order."""
    try:
        with can.LogReader(str(path)) as reader:
            return list(reader)
    except Exception as exc:
        raise RecordingError(f"{path}: expected a python-can log file, reading it failed: {exc!r}") from exc


def read_cycles(path: Path) -> list[dict]:
    """The complete lines of cycles.jsonl (an unterminated last line, as a kill leaves, is dropped)."""
    try:
        text = path.read_text()
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read: {exc.strerror}") from None
    lines = text.split("\n")
    if lines and lines[-1] != "":
        lines = lines[:-1]  # partial line
    out = []
    for n, line in enumerate(lines, 1):
        if not line:
            continue
        try:
            d = json.loads(line)
        except json.JSONDecodeError as exc:
            raise RecordingError(f"{path}: line {n}: expected JSON, got {line[:60]!r} ({exc})") from None
        if not isinstance(d, dict) or not {"k", "now", "can", "mav"} <= set(d):
            raise RecordingError(f"{path}: line {n}: expected keys k, now, can, mav, got {line[:80]!r}")
        out.append(d)
    return out


def read_recording(directory: str | Path) -> Recording:
    """Read a recording directory back, cycle by cycle."""
    d = Path(directory)
    if not (d / META_FILE).is_file():
        raise RecordingError(f"{d}: expected a recording directory (with {META_FILE}), found none")
    try:
        meta = json.loads((d / META_FILE).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RecordingError(f"{d / META_FILE}: expected JSON: {exc}") from None
    lines = read_cycles(d / meta.get("cycles_file", CYCLES_FILE))
    frames = read_can_log(d / meta.get("can_file", "can.log"))
    try:
        entries, _ = split_tlog((d / meta.get("tlog_file", TLOG_FILE)).read_bytes())
    except (OSError, ValueError) as exc:
        raise RecordingError(f"{d / TLOG_FILE}: {exc}") from None
    cycles, fi, mi = [], 0, 0
    for n, line in enumerate(lines, 1):
        dirs, codes = line["can"], line["mav"]
        if fi + len(dirs) > len(frames) or mi + len(codes) > len(entries):
            raise RecordingError(f"{d}: cycle line {n} (k = {line['k']}) refers to frames or messages "
                                 f"that are not in the traffic files ({fi + len(dirs)} frames needed, "
                                 f"{len(frames)} present; {mi + len(codes)} messages needed, {len(entries)} present)")
        rx, tx = [], []
        for ch, msg in zip(dirs, frames[fi:fi + len(dirs)]):
            (rx if ch == "R" else tx).append(msg)
        mrx, mtx = [], []
        for code, (_, buf) in zip(codes, entries[mi:mi + len(codes)]):
            (mrx.append((code, buf)) if code >= 0 else mtx.append((-1 - code, buf)))
        fi += len(dirs)
        mi += len(codes)
        cycles.append(Cycle(line["k"], line["now"], rx, tx, mrx, mtx, int(line.get("bad", 0))))
    return Recording(d, meta, cycles, len(frames) - fi, len(entries) - mi)


def tlog_messages(path: Path, dialect) -> Iterable[tuple[int, Any]]:
    """(timestamp in us, parsed message) of each entry of a tlog, parsed with ``dialect``."""
    from . import mavlink as gm

    entries, _ = split_tlog(Path(path).read_bytes())
    mav = gm.new_mavlink(dialect, 255, 0)
    for ts, buf in entries:
        for m in gm.parse(mav, buf):
            yield ts, m
