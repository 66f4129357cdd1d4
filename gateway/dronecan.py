"""DroneCAN (UAVCAN v0) codec for the frames the gateway uses: pure functions over bytes.

Nothing here touches a bus. A CAN frame is a ``(can_id, data)`` tuple: ``can_id`` the 29-bit
extended identifier, ``data`` at most 8 bytes (classic CAN; CAN FD is not used). Everything runs
with the standard library only, so that the 1 kHz loop of the gateway pays a few microseconds per
message (see ``docs/gateway-wire-formats.md`` for the numbers).

Layers, bottom up:

* CAN identifier of a message transfer (:func:`message_can_id`, :func:`parse_can_id`)::

      bits 28..24  priority (0 = highest, 31 = lowest)
      bits 23..8   data type id (16 bits)
      bit  7       service-not-message (0 here)
      bits 6..0    source node id (1..127; 0 = anonymous)

* Tail byte, the last data byte of every frame (:func:`tail_byte`, :func:`parse_tail`)::

      bit 7 start of transfer, bit 6 end of transfer, bit 5 toggle, bits 4..0 transfer id

* Transfers (:func:`frames_from_payload`): a payload of at most 7 bytes is one frame; a longer
  one is prefixed with the 16-bit transfer CRC (little-endian) and cut into 7-byte pieces, the
  toggle bit starting at 0 in the first frame and alternating. The transfer CRC is
  CRC-16-CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor) computed over the
  data type signature (8 bytes, little-endian) followed by the payload.
  :class:`Reassembler` is the receiving side.

* DSDL bit serialisation: fields are packed back to back with no alignment; each field's value
  is split into little-endian bytes and the last, partial byte keeps only its high-order bits,
  and the bit stream is filled most-significant bit first. A dynamic array that is the last
  field of a message and whose items are at least 8 bits long has no length prefix (tail array
  optimisation): its length follows from the payload length.

* Messages: ``uavcan.equipment.esc.RawCommand`` (1030), ``uavcan.equipment.esc.Status`` (1034),
  ``uavcan.protocol.NodeStatus`` (341). Signatures and layouts were taken from the DSDL shipped
  with the ``dronecan`` package 1.0.27 (``dsdl_specs/uavcan/...``) and its
  ``get_data_type_signature()``; the tests check every one of them against that package.

Out-of-range field values are handled like DSDL's default ``saturated`` cast mode and like the
``dronecan`` package: integers clamp to their range, float16 values beyond +-65504 (including
infinities) become +-65504, NaN is sent as 0x7FFF. Float16 rounding follows libcanard's and the
``dronecan`` package's converter (via float32, then round to nearest with ties away from zero), so
our bytes are identical to theirs.
"""

from __future__ import annotations

import binascii
import enum
import functools
import math
import struct
from collections import deque
from dataclasses import dataclass
from typing import Callable, Iterable, NamedTuple, Sequence

# --------------------------------------------------------------------------- constants
#: Priorities as libcanard names them (0 is the highest).
PRIORITY_HIGHEST = 0
PRIORITY_HIGH = 8
PRIORITY_MEDIUM = 16
PRIORITY_LOW = 24
PRIORITY_LOWEST = 31
#: ArduPilot sends esc.RawCommand at CANARD_TRANSFER_PRIORITY_HIGH - 1 (AP_DroneCAN.cpp).
PRIORITY_ESC_COMMAND = PRIORITY_HIGH - 1

CAN_EXT_ID_MASK = 0x1FFFFFFF
FRAME_MAX_DATA = 8  # classic CAN

TAIL_START = 0x80
TAIL_END = 0x40
TAIL_TOGGLE = 0x20
TAIL_TID_MASK = 0x1F

#: Data type ids and signatures (dronecan 1.0.27, ``TYPENAMES[name].get_data_type_signature()``).
RAW_COMMAND_ID = 1030
RAW_COMMAND_SIGNATURE = 0x217F5C87D7EC951D
ESC_STATUS_ID = 1034
ESC_STATUS_SIGNATURE = 0xA9AF28AEA2FBB254
NODE_STATUS_ID = 341
NODE_STATUS_SIGNATURE = 0x0F0868D0C1A7C6F1

RAW_COMMAND_MAX_LEN = 20  # int14[<=20] cmd
RAW_COMMAND_MIN = -8192
RAW_COMMAND_MAX = 8191
#: Full scale used by ArduPilot (AP_DroneCAN::scale_esc_output: cmd_max = (1 << 13) - 1).
RAW_COMMAND_FULL_SCALE = 8191

ESC_STATUS_LEN = 14  # 110 bits -> 14 bytes -> 3 frames with the CRC
NODE_STATUS_LEN = 7  # 56 bits -> one frame

HEALTH_OK, HEALTH_WARNING, HEALTH_ERROR, HEALTH_CRITICAL = 0, 1, 2, 3
MODE_OPERATIONAL, MODE_INITIALIZATION, MODE_MAINTENANCE, MODE_SOFTWARE_UPDATE = 0, 1, 2, 3
MODE_OFFLINE = 7

Frame = tuple[int, bytes]


# --------------------------------------------------------------------------- CAN id and tail
class CanId(NamedTuple):
    """A parsed 29-bit DroneCAN identifier.

    For a message: ``data_type_id`` is 16 bits, ``dest_node_id`` is None. For an anonymous
    message (``source_node_id == 0``) only the low 2 bits of the data type id are on the wire
    and ``discriminator`` holds bits 23..10. For a service: ``data_type_id`` is 8 bits and
    ``dest_node_id`` / ``request`` are set.
    """

    priority: int
    data_type_id: int
    service: bool
    source_node_id: int
    dest_node_id: int | None = None
    request: bool = False
    discriminator: int | None = None


def message_can_id(priority: int, data_type_id: int, source_node_id: int) -> int:
    """29-bit identifier of a (non-anonymous) message transfer."""
    if not 0 <= priority <= 31:
        raise ValueError(f"priority: expected 0..31, got {priority!r}")
    if not 0 <= data_type_id <= 0xFFFF:
        raise ValueError(f"data_type_id: expected 0..65535, got {data_type_id!r}")
    if not 1 <= source_node_id <= 127:
        raise ValueError(f"source_node_id: expected 1..127, got {source_node_id!r}")
    return (priority << 24) | (data_type_id << 8) | source_node_id


def parse_can_id(can_id: int) -> CanId:
    """Split a 29-bit identifier into its fields (the inverse of :func:`message_can_id`)."""
    priority = (can_id >> 24) & 0x1F
    src = can_id & 0x7F
    if can_id & 0x80:
        return CanId(priority, (can_id >> 16) & 0xFF, True, src,
                     dest_node_id=(can_id >> 8) & 0x7F, request=bool(can_id & 0x8000))
    if src == 0:
        return CanId(priority, (can_id >> 8) & 0x3, False, 0,
                     discriminator=(can_id >> 10) & 0x3FFF)
    return CanId(priority, (can_id >> 8) & 0xFFFF, False, src)


def tail_byte(start: bool, end: bool, toggle: bool, transfer_id: int) -> int:
    return ((TAIL_START if start else 0) | (TAIL_END if end else 0)
            | (TAIL_TOGGLE if toggle else 0) | (transfer_id & TAIL_TID_MASK))


def parse_tail(tail: int) -> tuple[bool, bool, bool, int]:
    """(start_of_transfer, end_of_transfer, toggle, transfer_id)."""
    return bool(tail & TAIL_START), bool(tail & TAIL_END), bool(tail & TAIL_TOGGLE), tail & TAIL_TID_MASK


def next_transfer_id(transfer_id: int) -> int:
    """Transfer ids count modulo 32, one counter per (data type, sender)."""
    return (transfer_id + 1) & TAIL_TID_MASK


# --------------------------------------------------------------------------- transfer CRC
def crc16_ccitt_false(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16-CCITT-FALSE (poly 0x1021, MSB first, no final xor); chainable through ``crc``.

    ``binascii.crc_hqx`` is exactly this polynomial without reflection; only the seed differs
    from its XMODEM use. Check value: crc16_ccitt_false(b"123456789") == 0x29B1.
    """
    return binascii.crc_hqx(data, crc)


def signature_crc_seed(signature: int) -> int:
    """CRC state after the data type signature (8 bytes little-endian): the seed of the payload."""
    return crc16_ccitt_false(signature.to_bytes(8, "little"))


def transfer_crc(signature: int, payload: bytes) -> int:
    return crc16_ccitt_false(payload, signature_crc_seed(signature))


def frames_from_payload(payload: bytes, can_id: int, transfer_id: int, crc_seed: int) -> list[Frame]:
    """Cut one transfer into CAN frames. ``crc_seed`` is :func:`signature_crc_seed` of the type."""
    tid = transfer_id & TAIL_TID_MASK
    if len(payload) <= FRAME_MAX_DATA - 1:
        return [(can_id, bytes(payload) + bytes((TAIL_START | TAIL_END | tid,)))]
    crc = binascii.crc_hqx(payload, crc_seed)
    buf = bytes((crc & 0xFF, crc >> 8)) + bytes(payload)
    n = len(buf)
    frames = []
    toggle = 0
    for i in range(0, n, 7):
        tail = tid | toggle
        if i == 0:
            tail |= TAIL_START
        if i + 7 >= n:
            tail |= TAIL_END
        frames.append((can_id, buf[i:i + 7] + bytes((tail,))))
        toggle ^= TAIL_TOGGLE
    return frames


def frame_count(payload_len: int) -> int:
    """Number of classic CAN frames of a transfer with this payload length (bytes)."""
    if payload_len <= 7:
        return 1
    return -(-(payload_len + 2) // 7)


# --------------------------------------------------------------------------- bit stream helpers
def _swizzle(u: int, n: int) -> int:
    """An n-bit unsigned value in DSDL stream order: little-endian bytes, last byte's top bits."""
    s = 0
    while n >= 8:
        s = (s << 8) | (u & 0xFF)
        u >>= 8
        n -= 8
    if n:
        s = (s << n) | (u & ((1 << n) - 1))
    return s


def _unswizzle(s: int, n: int) -> int:
    """Inverse of :func:`_swizzle`."""
    u = 0
    shift = 0
    full, rest = divmod(n, 8)
    top = n
    for _ in range(full):
        top -= 8
        u |= ((s >> top) & 0xFF) << shift
        shift += 8
    if rest:
        u |= (s & ((1 << rest) - 1)) << shift
    return u


def _sat(value: int, lo: int, hi: int) -> int:
    return lo if value < lo else hi if value > hi else value


def _signed(u: int, n: int) -> int:
    return u - (1 << n) if u >> (n - 1) else u


_F32 = struct.Struct("<f")
_U32 = struct.Struct("<I")
_F16 = struct.Struct("<e")
_U16 = struct.Struct("<H")
_F16_MAX = 65504.0
_MAGIC = 2.0 ** -112  # (15 << 23) as a float32: rebias exponent 127 -> 15


def float16_bits(x: float) -> int:
    """IEEE half bits of x, as libcanard / the ``dronecan`` package produce them.

    Saturated cast (|x| > 65504, infinities included, -> +-65504), conversion to float32, then
    libcanard's ``canardConvertNativeFloatToFloat16``: round to nearest, ties away from zero.
    NaN -> 0x7FFF (sign kept).
    """
    x = float(x)
    if x > _F16_MAX:
        x = _F16_MAX
    elif x < -_F16_MAX:
        x = -_F16_MAX
    u = _U32.unpack(_F32.pack(x))[0]
    sign = u & 0x80000000
    u ^= sign
    if u >= 0x7F800000:  # NaN (inf cannot reach here after the saturation)
        out = 0x7FFF if u > 0x7F800000 else 0x7C00
    else:
        u &= 0xFFFFF000
        u = _U32.unpack(_F32.pack(_F32.unpack(_U32.pack(u))[0] * _MAGIC))[0]
        u += 0x1000
        if u > 0x0F800000:
            u = 0x0F800000
        out = (u >> 13) & 0xFFFF
    return out | (sign >> 16)


def float_from_float16_bits(h: int) -> float:
    """Exact value of IEEE half bits (every half is a double)."""
    return _F16.unpack(_U16.pack(h & 0xFFFF))[0]


# --------------------------------------------------------------------------- RawCommand
def raw_command_payload_len(n: int) -> int:
    """Payload bytes of a RawCommand with n commands (tail array: no length prefix)."""
    return (14 * n + 7) // 8


def raw_command_count(payload_len: int) -> int | None:
    """Number of commands in a RawCommand payload of this length, or None if no count fits."""
    n = (8 * payload_len) // 14
    if n > RAW_COMMAND_MAX_LEN or raw_command_payload_len(n) != payload_len:
        return None
    return n


def pack_raw_command(cmd: Sequence[int]) -> bytes:
    """Payload of ``uavcan.equipment.esc.RawCommand``: int14[<=20] cmd, tail-array optimised.

    Each command saturates to [-8192, 8191]; more than 20 commands is a ValueError.
    """
    n = len(cmd)
    if n > RAW_COMMAND_MAX_LEN:
        raise ValueError(f"RawCommand.cmd: expected at most {RAW_COMMAND_MAX_LEN} commands, got {n}")
    acc = 0
    for c in cmd:
        c = -8192 if c < -8192 else 8191 if c > 8191 else c
        u = c & 0x3FFF
        acc = (acc << 14) | ((u & 0xFF) << 6) | (u >> 8)
    bits = 14 * n
    pad = -bits & 7
    return (acc << pad).to_bytes((bits + pad) >> 3, "big")


def unpack_raw_command(payload: bytes) -> tuple[int, ...] | None:
    """Commands of a RawCommand payload, or None if its length fits no command count."""
    n = raw_command_count(len(payload))
    if n is None:
        return None
    acc = int.from_bytes(payload, "big") >> (8 * len(payload) - 14 * n)
    out = [0] * n
    for i in range(n - 1, -1, -1):
        s = acc & 0x3FFF
        acc >>= 14
        u = (s >> 6) | ((s & 0x3F) << 8)
        out[i] = u - 0x4000 if u & 0x2000 else u
    return tuple(out)


def commands_from_normalised(c: float) -> int:
    """Normalised ESC command c in [-1, 1] -> RawCommand value, ArduPilot's reversible-ESC scaling.

    ``int(c * 8191)``: scale by 8191 and truncate toward zero, as ``AP_DroneCAN::scale_esc_output``
    does with ``static_cast<int16_t>(cmd_max * scaled)`` for an ESC in ``CAN_Dx_UC_ESC_RV``.
    So +1 -> 8191, -1 -> -8191, 0 -> 0, and |result| <= 8191: the DSDL value -8192 is never
    produced (the wire range [-8192, 8191] is asymmetric; the mapping is not). c outside [-1, 1]
    is clamped; NaN and +-inf give 0 (no command is better than a full one from a bad number).
    """
    if c != c or c in (math.inf, -math.inf):
        return 0
    if c > 1.0:
        c = 1.0
    elif c < -1.0:
        c = -1.0
    return int(c * RAW_COMMAND_FULL_SCALE)


def normalised_from_commands(n: int) -> float:
    """RawCommand value -> normalised command: n / 8191, clamped to [-1, 1].

    Exact inverse of :func:`commands_from_normalised` on [-8191, 8191]: for every such n,
    ``commands_from_normalised(normalised_from_commands(n)) == n`` (checked for all of them in
    the tests). -8192, the asymmetric end of the wire range, reads as -1.0 (and maps back to -8191).
    """
    if n <= -RAW_COMMAND_FULL_SCALE:
        return -1.0
    if n >= RAW_COMMAND_FULL_SCALE:
        return 1.0
    return n / RAW_COMMAND_FULL_SCALE


# --------------------------------------------------------------------------- Status, NodeStatus
@dataclass(frozen=True, slots=True)
class EscStatus:
    """uavcan.equipment.esc.Status. Unknown float fields should be NaN (DSDL comment)."""

    error_count: int  # uint32, resets when the motor restarts
    voltage: float  # float16, V
    current: float  # float16, A (negative when braking regeneratively)
    temperature: float  # float16, K
    rpm: int  # int18, same sign convention as the command
    power_rating_pct: int  # uint7, 0..127 %
    esc_index: int  # uint5, index into RawCommand.cmd


@dataclass(frozen=True, slots=True)
class NodeStatus:
    """uavcan.protocol.NodeStatus (every node publishes it, at 2..1000 ms)."""

    uptime_sec: int  # uint32
    health: int  # uint2: HEALTH_OK .. HEALTH_CRITICAL
    mode: int  # uint3: MODE_OPERATIONAL .. MODE_OFFLINE
    sub_mode: int  # uint3, keep zero
    vendor_specific_status_code: int  # uint16


def pack_esc_status(s: EscStatus) -> bytes:
    """14-byte payload; 110 bits + 2 zero padding bits."""
    acc = _swizzle(_sat(s.error_count, 0, 0xFFFFFFFF), 32)
    acc = (acc << 16) | _swizzle(float16_bits(s.voltage), 16)
    acc = (acc << 16) | _swizzle(float16_bits(s.current), 16)
    acc = (acc << 16) | _swizzle(float16_bits(s.temperature), 16)
    acc = (acc << 18) | _swizzle(_sat(s.rpm, -(1 << 17), (1 << 17) - 1) & 0x3FFFF, 18)
    acc = (acc << 7) | _sat(s.power_rating_pct, 0, 127)
    acc = (acc << 5) | _sat(s.esc_index, 0, 31)
    return (acc << 2).to_bytes(ESC_STATUS_LEN, "big")


def unpack_esc_status(payload: bytes) -> EscStatus | None:
    """None unless the payload is exactly 14 bytes."""
    if len(payload) != ESC_STATUS_LEN:
        return None
    acc = int.from_bytes(payload, "big") >> 2
    esc_index = acc & 0x1F
    acc >>= 5
    power = acc & 0x7F
    acc >>= 7
    rpm = _signed(_unswizzle(acc & 0x3FFFF, 18), 18)
    acc >>= 18
    temperature = float_from_float16_bits(_unswizzle(acc & 0xFFFF, 16))
    acc >>= 16
    current = float_from_float16_bits(_unswizzle(acc & 0xFFFF, 16))
    acc >>= 16
    voltage = float_from_float16_bits(_unswizzle(acc & 0xFFFF, 16))
    acc >>= 16
    error_count = _unswizzle(acc, 32)
    return EscStatus(error_count, voltage, current, temperature, rpm, power, esc_index)


def pack_node_status(s: NodeStatus) -> bytes:
    """7-byte payload: uint32 uptime, uint2 health, uint3 mode, uint3 sub_mode, uint16 code."""
    acc = _swizzle(_sat(s.uptime_sec, 0, 0xFFFFFFFF), 32)
    acc = (acc << 2) | _sat(s.health, 0, 3)
    acc = (acc << 3) | _sat(s.mode, 0, 7)
    acc = (acc << 3) | _sat(s.sub_mode, 0, 7)
    acc = (acc << 16) | _swizzle(_sat(s.vendor_specific_status_code, 0, 0xFFFF), 16)
    return acc.to_bytes(NODE_STATUS_LEN, "big")


def unpack_node_status(payload: bytes) -> NodeStatus | None:
    """None unless the payload is exactly 7 bytes."""
    if len(payload) != NODE_STATUS_LEN:
        return None
    acc = int.from_bytes(payload, "big")
    code = _unswizzle(acc & 0xFFFF, 16)
    acc >>= 16
    sub_mode = acc & 0x7
    acc >>= 3
    mode = acc & 0x7
    acc >>= 3
    health = acc & 0x3
    acc >>= 2
    return NodeStatus(_unswizzle(acc, 32), health, mode, sub_mode, code)


# --------------------------------------------------------------------------- data types
@dataclass(frozen=True)
class DataType:
    """What the reassembler needs to know of a message type."""

    name: str
    data_type_id: int
    signature: int
    max_payload: int  # bytes
    valid_length: Callable[[int], bool]
    decode: Callable[[bytes], object]

    @functools.cached_property
    def crc_seed(self) -> int:
        """CRC state after the signature: where the payload's transfer CRC starts."""
        return signature_crc_seed(self.signature)


RAW_COMMAND = DataType("uavcan.equipment.esc.RawCommand", RAW_COMMAND_ID, RAW_COMMAND_SIGNATURE,
                       raw_command_payload_len(RAW_COMMAND_MAX_LEN),
                       lambda n: raw_command_count(n) is not None, unpack_raw_command)
ESC_STATUS = DataType("uavcan.equipment.esc.Status", ESC_STATUS_ID, ESC_STATUS_SIGNATURE,
                      ESC_STATUS_LEN, lambda n: n == ESC_STATUS_LEN, unpack_esc_status)
NODE_STATUS = DataType("uavcan.protocol.NodeStatus", NODE_STATUS_ID, NODE_STATUS_SIGNATURE,
                       NODE_STATUS_LEN, lambda n: n == NODE_STATUS_LEN, unpack_node_status)
#: The types the gateway knows, by data type id.
DATA_TYPES: dict[int, DataType] = {t.data_type_id: t for t in (RAW_COMMAND, ESC_STATUS, NODE_STATUS)}


def encode_message(data_type: DataType, payload: bytes, *, source_node_id: int, transfer_id: int,
                   priority: int) -> list[Frame]:
    """Frames of one message transfer of any type (the payload already serialised)."""
    return frames_from_payload(payload, message_can_id(priority, data_type.data_type_id, source_node_id),
                               transfer_id, data_type.crc_seed)


def encode_raw_command(cmd: Sequence[int], *, source_node_id: int, transfer_id: int,
                       priority: int = PRIORITY_ESC_COMMAND) -> list[Frame]:
    """Frames of one RawCommand transfer; 8 commands -> 14 bytes -> 3 frames."""
    return frames_from_payload(pack_raw_command(cmd),
                               message_can_id(priority, RAW_COMMAND_ID, source_node_id),
                               transfer_id, RAW_COMMAND.crc_seed)


def encode_esc_status(status: EscStatus, *, source_node_id: int, transfer_id: int,
                      priority: int = PRIORITY_MEDIUM) -> list[Frame]:
    return encode_message(ESC_STATUS, pack_esc_status(status), source_node_id=source_node_id,
                          transfer_id=transfer_id, priority=priority)


def encode_node_status(status: NodeStatus, *, source_node_id: int, transfer_id: int,
                       priority: int = PRIORITY_LOWEST) -> list[Frame]:
    return encode_message(NODE_STATUS, pack_node_status(status), source_node_id=source_node_id,
                          transfer_id=transfer_id, priority=priority)


# --------------------------------------------------------------------------- reassembly
class RejectReason(str, enum.Enum):
    """Why a transfer was thrown away."""

    MISSING_FRAME = "missing_frame"  # continuation without a start, or a restart mid-transfer
    TOGGLE_ERROR = "toggle_error"  # toggle bit out of sequence (a lost or repeated frame)
    CRC_ERROR = "crc_error"  # transfer CRC mismatch
    BAD_LENGTH = "bad_length"  # frame or payload length impossible for the frame / the type
    TIMEOUT = "timeout"  # the next frame did not come within the timeout


class Ignored(str, enum.Enum):
    """Frames that are not ours to reassemble (counted, not rejected)."""

    NOT_DRONECAN = "not_dronecan"  # standard 11-bit id, id out of range, remote frame
    SERVICE = "service"
    ANONYMOUS = "anonymous"
    UNKNOWN_TYPE = "unknown_type"
    MALFORMED = "malformed"  # the arguments were not an id and a byte string


@dataclass(frozen=True, slots=True)
class Transfer:
    """A complete, CRC-checked transfer."""

    data_type_id: int
    source_node_id: int
    transfer_id: int
    priority: int
    payload: bytes
    timestamp: float  # of its first frame, caller's clock (s)

    def decode(self):
        """The message (types of :data:`DATA_TYPES`): a tuple of commands, an :class:`EscStatus`
        or a :class:`NodeStatus`."""
        return DATA_TYPES[self.data_type_id].decode(self.payload)


@dataclass(frozen=True, slots=True)
class Rejected:
    reason: RejectReason
    data_type_id: int | None
    source_node_id: int | None
    transfer_id: int | None
    detail: str


class _Partial:
    __slots__ = ("buf", "toggle", "t_first", "t_last", "priority")

    def __init__(self, buf: bytearray, t: float, priority: int):
        self.buf = buf
        self.toggle = TAIL_TOGGLE
        self.t_first = t
        self.t_last = t
        self.priority = priority


class Reassembler:
    """Turns received frames into transfers, one state per (source node, data type, transfer id).

    :meth:`feed` never raises on bus input. It returns a :class:`Transfer` when one completes, a
    :class:`Rejected` when the frame shows its transfer is broken (missing frame, toggle error,
    CRC error, wrong length, timeout), and None otherwise (a frame accepted mid-transfer, or one
    that is not ours, counted in ``ignored``). Each rejection is counted in ``rejected`` and kept
    in ``recent`` (the last 64). A partial transfer that nothing completes is rejected with
    TIMEOUT when a later frame or :meth:`expire` finds it older than ``timeout``: those rejections
    are counted and kept in ``recent`` only.

    ``timeout`` (s) is the longest gap allowed between two frames of one transfer. The default,
    0.1 s, is far above the 0.13 ms a frame takes at 1 Mbit/s and far below the 32 transfers
    after which a transfer id repeats at 1 kHz. Timestamps are the caller's clock in seconds
    (python-can's ``Message.timestamp`` works).
    """

    def __init__(self, data_types: Iterable[DataType] = tuple(DATA_TYPES.values()), timeout: float = 0.1):
        self._types = {t.data_type_id: t for t in data_types}
        self._seeds = {i: t.crc_seed for i, t in self._types.items()}
        self.timeout = float(timeout)
        self._partial: dict[tuple[int, int, int], _Partial] = {}
        self._last_sweep = -math.inf
        self.completed = 0
        self.rejected: dict[RejectReason, int] = {r: 0 for r in RejectReason}
        self.ignored: dict[Ignored, int] = {r: 0 for r in Ignored}
        self.recent: deque[Rejected] = deque(maxlen=64)

    # ----------------------------------------------------------------- public
    @property
    def pending(self) -> int:
        """Number of transfers started and not finished."""
        return len(self._partial)

    def feed_message(self, msg) -> Transfer | Rejected | None:
        """:meth:`feed` for a python-can ``Message`` (duck-typed: no import of python-can)."""
        if not getattr(msg, "is_extended_id", True) or getattr(msg, "is_remote_frame", False) \
                or getattr(msg, "is_error_frame", False):
            self.ignored[Ignored.NOT_DRONECAN] += 1
            return None
        return self.feed(msg.arbitration_id, msg.data, msg.timestamp)

    def feed(self, can_id: int, data: bytes, timestamp: float) -> Transfer | Rejected | None:
        try:
            return self._feed(can_id, data, float(timestamp))
        except (TypeError, ValueError, IndexError, OverflowError):
            # Not a frame at all (wrong types from a broken driver): bus input never raises.
            self.ignored[Ignored.MALFORMED] += 1
            return None

    def expire(self, now: float) -> list[Rejected]:
        """Reject (TIMEOUT) every partial transfer whose last frame is older than the timeout."""
        out = []
        for key, p in list(self._partial.items()):
            if now - p.t_last > self.timeout:
                del self._partial[key]
                out.append(self._reject(RejectReason.TIMEOUT, key, f"no frame for {now - p.t_last:.3f} s"))
        self._last_sweep = now
        return out

    def reset(self) -> None:
        self._partial.clear()

    # ----------------------------------------------------------------- internals
    def _reject(self, reason: RejectReason, key, detail: str) -> Rejected:
        src, dtid, tid = key if key is not None else (None, None, None)
        r = Rejected(reason, dtid, src, tid, detail)
        self.rejected[reason] += 1
        self.recent.append(r)
        return r

    def _feed(self, can_id: int, data: bytes, t: float) -> Transfer | Rejected | None:
        if not isinstance(can_id, int) or not 0 <= can_id <= CAN_EXT_ID_MASK:
            self.ignored[Ignored.NOT_DRONECAN] += 1
            return None
        if can_id & 0x80:
            self.ignored[Ignored.SERVICE] += 1
            return None
        src = can_id & 0x7F
        if src == 0:
            self.ignored[Ignored.ANONYMOUS] += 1
            return None
        dtid = (can_id >> 8) & 0xFFFF
        dtype = self._types.get(dtid)
        if dtype is None:
            self.ignored[Ignored.UNKNOWN_TYPE] += 1
            return None
        result = self._frame(can_id, src, dtid, dtype, data, t)
        if self._partial and t - self._last_sweep > self.timeout:
            self.expire(t)  # after the frame, so that its own transfer gets the precise reason
        return result

    def _frame(self, can_id: int, src: int, dtid: int, dtype: DataType, data: bytes,
               t: float) -> Transfer | Rejected | None:
        n = len(data)
        if n == 0 or n > FRAME_MAX_DATA:
            return self._reject(RejectReason.BAD_LENGTH, (src, dtid, None), f"frame of {n} bytes")
        tail = data[-1]
        tid = tail & TAIL_TID_MASK
        key = (src, dtid, tid)
        partial = self._partial.get(key)

        if tail & TAIL_START:
            if partial is not None:
                del self._partial[key]
                if t - partial.t_last > self.timeout:
                    self._reject(RejectReason.TIMEOUT, key, "superseded by a new start after the timeout")
                else:
                    self._reject(RejectReason.MISSING_FRAME, key,
                                 "new start before the end of the previous transfer")
            if tail & TAIL_TOGGLE:
                return self._reject(RejectReason.TOGGLE_ERROR, key, "first frame has toggle = 1")
            if tail & TAIL_END:
                payload = bytes(data[:-1])
                if not dtype.valid_length(len(payload)):
                    return self._reject(RejectReason.BAD_LENGTH, key,
                                        f"{dtype.name}: {len(payload)} payload bytes")
                self.completed += 1
                return Transfer(dtid, src, tid, (can_id >> 24) & 0x1F, payload, t)
            if n != FRAME_MAX_DATA:
                return self._reject(RejectReason.BAD_LENGTH, key, f"non-final frame of {n} bytes")
            self._partial[key] = _Partial(bytearray(data[:-1]), t, (can_id >> 24) & 0x1F)
            return None

        if partial is None:
            return self._reject(RejectReason.MISSING_FRAME, key, "continuation frame without a start")
        if t - partial.t_last > self.timeout:
            del self._partial[key]
            return self._reject(RejectReason.TIMEOUT, key, f"frame gap {t - partial.t_last:.3f} s")
        if (tail & TAIL_TOGGLE) != partial.toggle:
            del self._partial[key]
            return self._reject(RejectReason.TOGGLE_ERROR, key, "toggle bit out of sequence")
        end = tail & TAIL_END
        if not end and n != FRAME_MAX_DATA:
            del self._partial[key]
            return self._reject(RejectReason.BAD_LENGTH, key, f"non-final frame of {n} bytes")
        buf = partial.buf
        buf += data[:-1]
        if len(buf) > dtype.max_payload + 2:
            del self._partial[key]
            return self._reject(RejectReason.BAD_LENGTH, key,
                                f"{dtype.name}: more than {dtype.max_payload} payload bytes")
        if not end:
            partial.toggle ^= TAIL_TOGGLE
            partial.t_last = t
            return None
        del self._partial[key]
        payload = bytes(buf[2:])
        crc = buf[0] | (buf[1] << 8)
        if binascii.crc_hqx(payload, self._seeds[dtid]) != crc:
            return self._reject(RejectReason.CRC_ERROR, key, "transfer CRC mismatch")
        if len(payload) <= FRAME_MAX_DATA - 1 or not dtype.valid_length(len(payload)):
            return self._reject(RejectReason.BAD_LENGTH, key, f"{dtype.name}: {len(payload)} payload bytes")
        self.completed += 1
        return Transfer(dtid, src, tid, partial.priority, payload, partial.t_first)
