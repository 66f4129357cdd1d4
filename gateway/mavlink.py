"""The uvms MAVLink dialect: generated at run time, loaded explicitly, plus pack / unpack helpers.

``gateway/mavlink_dialect/uvms.xml`` includes ``common.xml`` and adds JOINT_STATE (61000),
JOINT_COMMAND (61001) and UVMS_CONTROLLER_STATUS (61002). :func:`load_dialect` runs pymavlink's
mavgen (MAVLink 2, Python 3, schema validation with strict units) into a cache directory, once per
content hash of the XML files and pymavlink version, and imports the result with importlib under a
private module name. No environment variable, no ``mavutil.set_dialect``, nothing committed.

Two things pymavlink does on its own that this module neutralises:

* the generated module reads ``MAV_IGNORE_CRC`` from the environment at import time (and then
  accepts frames with a bad CRC); :func:`load_dialect` sets ``MAVLINK_IGNORE_CRC = 0`` on it;
* ``pymavlink.mavutil`` sets ``os.environ['MAVLINK_DIALECT']`` when imported and, on the first
  MAVLink 2 byte it receives, swaps the connection's parser for its global dialect. Only
  :func:`connect` imports mavutil (and removes the variable again if it was not set before), and
  :func:`attach` turns that swap off.

Signing (MAVLink 2): :func:`enable_signing` sets the 32-byte key, the link id and the timestamp,
and accepts unsigned messages only for the message ids you list (none by default). Beware of
pymavlink's semantics: ``allow_unsigned_callback`` is consulted for badly signed messages too, so
an id you allow unsigned is also accepted with a wrong signature.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import math
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Collection, Sequence

DIALECT_XML = Path(__file__).resolve().parent / "mavlink_dialect" / "uvms.xml"
#: common.xml and what it includes, copied next to our XML so that mavgen finds them.
BASE_XMLS = ("common.xml", "standard.xml", "minimal.xml")

JOINT_STATE_ID = 61000
JOINT_COMMAND_ID = 61001
UVMS_CONTROLLER_STATUS_ID = 61002
MESSAGE_IDS = {"JOINT_STATE": JOINT_STATE_ID, "JOINT_COMMAND": JOINT_COMMAND_ID,
               "UVMS_CONTROLLER_STATUS": UVMS_CONTROLLER_STATUS_ID}

MAX_JOINTS = 8
TASK_AXES = 6
MODE_POSITION, MODE_VELOCITY, MODE_TORQUE = 1, 2, 3
JOINT_COMMAND_MODES = (MODE_POSITION, MODE_VELOCITY, MODE_TORQUE)
SIGNING_KEY_LEN = 32
#: MAVLink signing timestamps count 10 us units from 2015-01-01 00:00:00 UTC.
SIGNING_EPOCH_UNIX = 1420070400

_loaded: dict[str, ModuleType] = {}


class DialectError(RuntimeError):
    """mavgen rejected the dialect (duplicate id, schema violation...); the message has its output."""


class MessageError(ValueError):
    """A message's content is not what our dialect allows (names the field, expected and actual)."""

    def __init__(self, message: str, field: str, expected: str, actual: object):
        self.field, self.expected, self.actual = field, expected, actual
        super().__init__(f"{message}.{field}: expected {expected}, got {actual!r}")


# --------------------------------------------------------------------------- generation
def default_cache_dir() -> Path:
    return Path.home() / ".cache" / "uvms" / "mavlink"


def _pymavlink_dialect_dir() -> Path:
    import pymavlink

    return Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"


def dialect_key(xml: Path = DIALECT_XML) -> str:
    """Content hash of the dialect, its base XMLs and the pymavlink version (the cache key)."""
    import pymavlink

    h = hashlib.sha256(pymavlink.__version__.encode())
    h.update(Path(xml).read_bytes())
    base = _pymavlink_dialect_dir()
    for name in BASE_XMLS:
        h.update((base / name).read_bytes())
    return h.hexdigest()[:16]


def generate(xml: Path = DIALECT_XML, cache_dir: Path | None = None) -> Path:
    """Generate the Python module of the dialect (once per :func:`dialect_key`); return its path.

    Raises DialectError with mavgen's output if mavgen rejects the XML.
    """
    from pymavlink.generator import mavgen

    xml = Path(xml)
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    stem = xml.stem
    key = dialect_key(xml)
    target = cache / f"{stem}_{key}.py"
    if target.exists():
        return target
    cache.mkdir(parents=True, exist_ok=True)
    base = _pymavlink_dialect_dir()
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        tmp_dir = Path(tmp)
        for name in BASE_XMLS:
            shutil.copyfile(base / name, tmp_dir / name)
        shutil.copyfile(xml, tmp_dir / xml.name)
        out = tmp_dir / f"{stem}.py"
        log = io.StringIO()
        opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=True,
                           strict_units=True)
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                ok = mavgen.mavgen(opts, [str(tmp_dir / xml.name)])
        except SystemExit as exc:  # mavgen exits on some schema errors
            raise DialectError(f"mavgen rejected {xml}: {exc}\n{log.getvalue()}") from None
        if not ok or not out.exists():
            raise DialectError(f"mavgen rejected {xml}:\n{log.getvalue()}")
        os.replace(out, target)  # atomic: concurrent generators agree on the content
    return target


def load_dialect(xml: Path = DIALECT_XML, cache_dir: Path | None = None) -> ModuleType:
    """The generated dialect module (generated if needed, imported once per process and key)."""
    path = generate(xml, cache_dir)
    name = f"gateway._mavlink_{path.stem}"
    mod = _loaded.get(name)
    if mod is not None:
        return mod
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise DialectError(f"cannot import generated dialect {path}")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception:
        del sys.modules[name]
        raise
    mod.MAVLINK_IGNORE_CRC = 0  # do not let MAV_IGNORE_CRC in the environment disable the CRC
    _loaded[name] = mod
    return mod


# --------------------------------------------------------------------------- links
def new_mavlink(dialect: ModuleType, src_system: int, src_component: int, file=None):
    """A MAVLink instance of the dialect (``file`` None: pack / parse only)."""
    mav = dialect.MAVLink(file, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    return mav


def attach(conn, dialect: ModuleType):
    """Give a pymavlink ``mavfile`` connection our dialect's parser (and keep it)."""
    mav = dialect.MAVLink(conn, srcSystem=conn.source_system, srcComponent=conn.source_component)
    mav.robust_parsing = True
    conn.mav = mav
    conn.uvms_parser = FastParser(mav, dialect)
    conn.WIRE_PROTOCOL_VERSION = dialect.WIRE_PROTOCOL_VERSION
    conn.first_byte = False  # no auto-switch to mavutil's global dialect
    return conn


def connect(device: str, dialect: ModuleType, *, source_system: int, source_component: int, **kwargs):
    """``pymavlink.mavutil.mavlink_connection(device, ...)`` speaking our dialect.

    device as mavutil spells it: ``udpin:127.0.0.1:14550``, ``udpout:...``, ``tcp:...``, a serial port.
    """
    before = os.environ.get("MAVLINK_DIALECT")
    from pymavlink import mavutil  # sets os.environ["MAVLINK_DIALECT"] on first import

    if before is None:
        os.environ.pop("MAVLINK_DIALECT", None)
    conn = mavutil.mavlink_connection(device, source_system=source_system,
                                      source_component=source_component, **kwargs)
    return attach(conn, dialect)


class FastParser:
    """pymavlink's MAVLink 2 decoding, in fewer steps, for the common case of a datagram that holds
    whole, unsigned frames of known messages on a link without signing; every other byte goes to
    the connection's own pymavlink parser, which then decides as always.

    For such a frame, :meth:`parse` returns the message object pymavlink's ``MAVLink.decode``
    builds from the same bytes (same class, fields, ``_msgbuf``, ``_payload``, ``_crc``, header; the
    CRC checked with the message's crc_extra the same way), without the byte-wise buffer
    management of ``parse_char`` (a third of the gateway's MAVLink receive time at 1 kHz). The
    slow path is taken for: anything left in pymavlink's buffer, a signing key on the parser, a
    parser callback, a signed frame or other incompat flags, an unknown message id, a wrong CRC,
    a frame that does not end the datagram exactly, MAVLink 1, a stray byte."""

    def __init__(self, mav, dialect: ModuleType):
        self.mav = mav
        self.dialect = dialect
        self._types: dict[int, tuple] = {}
        self._crc = getattr(dialect, "mcrf4xx", None)  # fastcrc's, as the dialect uses it
        self.fast = 0  # messages decoded here
        self.slow = 0  # datagrams (or their rests) handed to pymavlink's parser

    def _type(self, msg_id: int):
        t = self._types.get(msg_id)
        if t is None:
            cls = self.dialect.mavlink_map.get(msg_id)
            if cls is None:
                return None
            lens, orders = cls.lengths, cls.orders
            if sum(lens) == len(lens):
                fields = None  # no arrays: t[orders[i]]
            else:
                fields = tuple((sum(lens[:o]), lens[o]) for o in orders)
            t = (cls, cls.crc_extra, cls.unpacker, cls.unpacker.size, tuple(orders), fields)
            self._types[msg_id] = t
        return t

    def usable(self) -> bool:
        mav = self.mav
        return (self._crc is not None and mav.signing.secret_key is None and mav.callback is None
                and mav.buf_len() == 0)

    def parse(self, data: bytes) -> list:
        """Every message in one datagram (pymavlink's parse_buffer for what the fast path skips)."""
        mav = self.mav
        if not self.usable():
            self.slow += 1
            return mav.parse_buffer(data) or []
        out = []
        n, off = len(data), 0
        crc16 = self._crc
        header = self.dialect.MAVLink_header
        while off < n:
            end = off + 12 + data[off + 1] if off + 1 < n else n + 1
            if data[off] != 0xFD or end > n or data[off + 2] != 0 or (end != n and data[end] != 0xFD):
                break
            msg_id = data[off + 7] | (data[off + 8] << 8) | (data[off + 9] << 16)
            t = self._type(msg_id)
            if t is None:
                break
            cls, crc_extra, unpacker, csize, orders, fields = t
            crc = data[end - 2] | (data[end - 1] << 8)
            if crc16(bytes((crc_extra,)), crc16(data[off + 1:end - 2], 0xFFFF)) != crc:
                break
            msgbuf = bytearray(data[off:end])
            payload = bytes(msgbuf[10:-2])
            if len(payload) < csize:
                payload += bytes(csize - len(payload))
            v = unpacker.unpack(payload[:csize])
            if fields is None:
                args = [v[o] for o in orders]
            else:
                args = [v[tip] if (L == 1 or isinstance(v[tip], bytes)) else list(v[tip:tip + L])
                        for tip, L in fields]
            for i, a in enumerate(args):
                if isinstance(a, bytes):
                    args[i] = a.rstrip(b"\x00")
            m = cls(*args)
            m._signed = False
            m._msgbuf = msgbuf
            m._payload = msgbuf[6:-2]
            m._crc = crc
            m._header = header(msg_id, 0, data[off + 3], data[off + 1], data[off + 4], data[off + 5],
                               data[off + 6])
            mav.total_bytes_received += end - off
            mav.total_packets_received += 1
            out.append(m)
            off = end
        self.fast += len(out)
        if off < n:
            self.slow += 1
            out.extend(mav.parse_buffer(data[off:] if off else data) or [])
        return out


def receive(conn, limit: int) -> tuple[list, Exception | None]:
    """(the messages that have arrived on a connection, without waiting (about ``limit`` at most),
    the exception that stopped the reading or None): what was parsed before an error is returned.

    On a UDP link (pymavlink's ``mavudp``) every waiting datagram is parsed whole, by
    :class:`FastParser` (as pymavlink's ``parse_buffer`` would: CRC, signature, BAD_DATA), without
    ``recv_msg``'s per-message bookkeeping (mavutil's post_message: per-system message tables, loss
    counts, time stamps), which the gateway does not use. Other connections (TCP, serial, a replay)
    use ``recv_msg()``."""
    out: list = []
    udp = _mavudp()
    try:
        if udp is not None and isinstance(conn, udp):
            fast = getattr(conn, "uvms_parser", None)
            parse = fast.parse if fast is not None else (lambda b: conn.mav.parse_buffer(b) or [])
            while len(out) < limit:
                data = conn.recv()
                if not data:
                    break
                out.extend(parse(data))
        else:
            while len(out) < limit:
                msg = conn.recv_msg()
                if msg is None:
                    break
                out.append(msg)
    except Exception as exc:  # the caller counts it; the messages before it are kept
        return out, exc
    return out, None


def _mavudp():
    mod = sys.modules.get("pymavlink.mavutil")  # imported by connect(); None: no UDP link exists
    return getattr(mod, "mavudp", None)


# --------------------------------------------------------------------------- signing
def signing_timestamp(unix_time: float) -> int:
    """MAVLink 2 signing timestamp (10 us units since 2015-01-01 UTC) of a Unix time (s)."""
    return max(0, int((unix_time - SIGNING_EPOCH_UNIX) * 100_000))


def enable_signing(mav, secret_key: bytes, *, link_id: int = 0, timestamp: int | None = None,
                   sign_outgoing: bool = True, allow_unsigned: Collection[int] = ()) -> None:
    """Sign outgoing messages and reject incoming ones that are not signed with ``secret_key``.

    ``allow_unsigned``: message ids accepted without a valid signature (e.g. RADIO_STATUS from a
    radio that cannot sign). ``timestamp`` defaults to now; a receiver rejects a new stream more
    than one minute behind its own timestamp, and any message whose timestamp does not increase.
    """
    key = bytes(secret_key)
    if len(key) != SIGNING_KEY_LEN:
        raise ValueError(f"secret_key: expected {SIGNING_KEY_LEN} bytes, got {len(key)}")
    if not 0 <= link_id <= 255:
        raise ValueError(f"link_id: expected 0..255, got {link_id!r}")
    allowed = frozenset(allow_unsigned)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.sign_outgoing = sign_outgoing
    mav.signing.timestamp = signing_timestamp(time.time()) if timestamp is None else int(timestamp)
    mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in allowed


# --------------------------------------------------------------------------- our messages
def _padded(values: Sequence[float] | None, n: int, size: int, message: str, field: str) -> list[float]:
    if values is None:
        return [math.nan] * size
    vals = [float(v) for v in values]
    if len(vals) != n:
        raise MessageError(message, field, f"{n} values (count)", len(vals))
    return vals + [math.nan] * (size - n)


def _check_count(message: str, count: int) -> None:
    if not 0 <= count <= MAX_JOINTS:
        raise MessageError(message, "count", f"0..{MAX_JOINTS}", count)


@dataclass(frozen=True)
class JointState:
    time_boot_ms: int
    position: tuple[float, ...]  # rad (revolute) or m (prismatic)
    velocity: tuple[float, ...]  # rad/s or m/s
    effort: tuple[float, ...]  # N m or N


@dataclass(frozen=True)
class JointCommand:
    time_boot_ms: int
    target_system: int
    target_component: int
    mode: int  # MODE_POSITION / MODE_VELOCITY / MODE_TORQUE
    value: tuple[float, ...]


@dataclass(frozen=True)
class ControllerStatus:
    time_boot_ms: int
    controller_type: int
    failsafe_state: int
    d_hat: tuple[float, ...]  # 6: N, N, N, N m, N m, N m
    e: tuple[float, ...]  # 6: m, m, m, rad, rad, rad
    thruster_failed: int  # bitmask, bit i = thruster i


def joint_state_message(dialect: ModuleType, time_boot_ms: int, position: Sequence[float],
                        velocity: Sequence[float] | None = None, effort: Sequence[float] | None = None):
    """JOINT_STATE for len(position) joints; missing velocity / effort and unused entries are NaN."""
    n = len(position)
    _check_count("JOINT_STATE", n)
    return dialect.MAVLink_joint_state_message(
        time_boot_ms, n, _padded(position, n, MAX_JOINTS, "JOINT_STATE", "position"),
        _padded(velocity, n, MAX_JOINTS, "JOINT_STATE", "velocity"),
        _padded(effort, n, MAX_JOINTS, "JOINT_STATE", "effort"))


def joint_command_message(dialect: ModuleType, time_boot_ms: int, target_system: int,
                          target_component: int, mode: int, value: Sequence[float]):
    n = len(value)
    _check_count("JOINT_COMMAND", n)
    if mode not in JOINT_COMMAND_MODES:
        raise MessageError("JOINT_COMMAND", "mode", f"one of {JOINT_COMMAND_MODES}", mode)
    return dialect.MAVLink_joint_command_message(
        time_boot_ms, target_system, target_component, n, mode,
        _padded(value, n, MAX_JOINTS, "JOINT_COMMAND", "value"))


def controller_status_message(dialect: ModuleType, time_boot_ms: int, controller_type: int,
                              failsafe_state: int, d_hat: Sequence[float], e: Sequence[float],
                              thruster_failed: int):
    if not 0 <= thruster_failed <= 0xFFFF:
        raise MessageError("UVMS_CONTROLLER_STATUS", "thruster_failed", "0..65535", thruster_failed)
    return dialect.MAVLink_uvms_controller_status_message(
        time_boot_ms, controller_type, failsafe_state,
        _padded(d_hat, TASK_AXES, TASK_AXES, "UVMS_CONTROLLER_STATUS", "d_hat"),
        _padded(e, TASK_AXES, TASK_AXES, "UVMS_CONTROLLER_STATUS", "e"), thruster_failed)


def read_joint_state(msg) -> JointState:
    """The first ``count`` entries of a received JOINT_STATE (MessageError if count > 8)."""
    _check_count("JOINT_STATE", msg.count)
    n = msg.count
    return JointState(msg.time_boot_ms, tuple(msg.position[:n]), tuple(msg.velocity[:n]),
                      tuple(msg.effort[:n]))


def read_joint_command(msg) -> JointCommand:
    """A received JOINT_COMMAND (MessageError for count > 8 or an unknown mode, 0 included)."""
    _check_count("JOINT_COMMAND", msg.count)
    if msg.mode not in JOINT_COMMAND_MODES:
        raise MessageError("JOINT_COMMAND", "mode", f"one of {JOINT_COMMAND_MODES}", msg.mode)
    return JointCommand(msg.time_boot_ms, msg.target_system, msg.target_component, msg.mode,
                        tuple(msg.value[:msg.count]))


def read_controller_status(msg) -> ControllerStatus:
    return ControllerStatus(msg.time_boot_ms, msg.controller_type, msg.failsafe_state,
                            tuple(msg.d_hat), tuple(msg.e), msg.thruster_failed)


#: MAV_FRAME values ODOMETRY is read in (common.xml)
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
ODOMETRY_POSE_FRAMES = (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD)


def odometry_values(msg) -> dict[tuple[str, int | None], float]:
    """The usable fields of a received ODOMETRY, keyed (field, index) as an input source names them.

    * pose ``x, y, z``, ``q[0..3]`` and ``roll, pitch, yaw`` (derived from q by
      gateway.attitude.euler_from_quaternion): only when ``frame_id`` is MAV_FRAME_LOCAL_NED (1) or
      MAV_FRAME_LOCAL_FRD (20); roll / pitch / yaw only when q is finite with a norm > 0 (MAVLink
      sends q[0] = NaN for "unknown");
    * linear velocity ``vx, vy, vz``: only when ``child_frame_id`` is MAV_FRAME_BODY_FRD (12), i.e.
      body-frame velocity, the FMU's nu[1..3]. Any other velocity frame is left out (a velocity in
      the local frame is not body velocity; no rotation is done here);
    * ``rollspeed, pitchspeed, yawspeed``: always (body rates by definition of the message).

    Values are returned as received (possibly NaN: the caller rejects non-finite values).
    """
    from .attitude import euler_from_quaternion

    out: dict[tuple[str, int | None], float] = {("rollspeed", None): msg.rollspeed,
                                                ("pitchspeed", None): msg.pitchspeed,
                                                ("yawspeed", None): msg.yawspeed}
    if msg.child_frame_id == MAV_FRAME_BODY_FRD:
        out.update({("vx", None): msg.vx, ("vy", None): msg.vy, ("vz", None): msg.vz})
    if msg.frame_id in ODOMETRY_POSE_FRAMES:
        out.update({("x", None): msg.x, ("y", None): msg.y, ("z", None): msg.z})
        q = list(msg.q)
        for i in range(4):
            out[("q", i)] = q[i]
        try:
            roll, pitch, yaw = euler_from_quaternion(q)
        except ValueError:
            pass
        else:
            out.update({("roll", None): roll, ("pitch", None): pitch, ("yaw", None): yaw})
    return out


def frame_message_id(data: bytes) -> int | None:
    """Message id in the header of a raw MAVLink frame (v2: 24 bits at bytes 7..9, v1: byte 5)."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[7] | data[8] << 8 | data[9] << 16
    if len(data) >= 6 and data[0] == 0xFE:
        return data[5]
    return None


def frame_source(data: bytes) -> tuple[int, int] | None:
    """(system id, component id) in the header of a raw MAVLink frame."""
    if len(data) >= 10 and data[0] == 0xFD:
        return data[5], data[6]
    if len(data) >= 6 and data[0] == 0xFE:
        return data[3], data[4]
    return None


def pack(mav, msg) -> bytes:
    """Wire bytes of msg from this MAVLink instance (advances its sequence number; signs if enabled)."""
    buf = msg.pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return bytes(buf)


def parse(mav, data: bytes) -> list:
    """Every complete message in data (BAD_DATA for frames that fail CRC or signature)."""
    return mav.parse_buffer(data) or []
