"""VESC CAN codec ("VESC" CAN mode of the VESC firmware): pure functions over (can_id, data).

Source of truth: the VESC firmware, github.com/vedderb/bldc, ``comm/comm_can.c`` (senders
``comm_can_set_current``, ``comm_can_set_rpm``, ``comm_can_send_status1`` and the receiver
``decode_msg``) and ``documentation/comm_can.md`` (checked at commit b9d287b3, 2026-08).

Frame format: 29-bit extended id ``(command << 8) | controller_id``; bits 28..16 unused (zero).
A VESC accepts a command whose id byte is its own VESC ID or 255 (all VESCs). Payloads are
big-endian two's complement integers with a fixed scale; senders truncate toward zero
(C casts ``(int32_t)(x * scale)``), receivers divide by the scale.

=================  ==  ===========================================  =====
command            id  payload                                      bytes
=================  ==  ===========================================  =====
SET_CURRENT         1  int32 motor current * 1000 (mA)                 4
SET_RPM             3  int32 ERPM (electrical rpm, scale 1)            4
STATUS              9  int32 ERPM, int16 current * 10, int16 duty *    8
                       1000
=================  ==  ===========================================  =====

ERPM = mechanical rpm * motor pole pairs. Two things in the firmware disagree with each other,
and this codec avoids both:

* ``comm_can.md``'s table gives SET_RPM a scaling of 1000, but the firmware sends
  ``(int32_t)rpm`` and the receiver reads ``buffer_get_float32(data8, 1e0, ...)``: scale 1.
  We follow the code.
* SET_CURRENT has a 6-byte form with an off-delay. The sender ``comm_can_set_current_off_delay``
  writes [int32 current][int16 off_delay * 1000], but since commit 766f6e02 (2022-07) the receiver
  reads the int16 off-delay from bytes 0..1 and the current from bytes 2..5. We never send the
  6-byte form and do not decode it (:func:`decode` returns None for it).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Iterable

SET_CURRENT = 1
SET_RPM = 3
STATUS = 9
BROADCAST_ID = 255

CURRENT_SCALE = 1000.0  # SET_CURRENT: A -> mA
STATUS_CURRENT_SCALE = 10.0  # STATUS: A -> 0.1 A
STATUS_DUTY_SCALE = 1000.0  # STATUS: duty (-1..1) -> 0.001

_I32 = struct.Struct(">i")
_STATUS = struct.Struct(">ihh")
_INT32 = (-(1 << 31), (1 << 31) - 1)
_INT16 = (-(1 << 15), (1 << 15) - 1)

Frame = tuple[int, bytes]


@dataclass(frozen=True, slots=True)
class SetCurrent:
    controller_id: int
    current: float  # A (motor current; negative brakes / reverses)


@dataclass(frozen=True, slots=True)
class SetRpm:
    controller_id: int
    erpm: int  # electrical rpm


@dataclass(frozen=True, slots=True)
class Status:
    controller_id: int
    erpm: int  # electrical rpm
    current: float  # A, resolution 0.1 A (the firmware's filtered total motor current)
    duty: float  # -1..1, resolution 0.001


def can_id(command: int, controller_id: int) -> int:
    """Extended id of a VESC frame."""
    if not 0 <= command <= 0xFF:
        raise ValueError(f"command: expected 0..255, got {command!r}")
    if not 0 <= controller_id <= 0xFF:
        raise ValueError(f"controller_id: expected 0..255, got {controller_id!r}")
    return (command << 8) | controller_id


def parse_can_id(can_id_: int) -> tuple[int, int] | None:
    """(command, controller_id), or None if the unused bits 28..16 are not zero."""
    if not 0 <= can_id_ <= 0xFFFF:
        return None
    return can_id_ >> 8, can_id_ & 0xFF


def _trunc(x: float, scale: float, lo_hi: tuple[int, int], field: str) -> int:
    v = x * scale
    if math.isnan(v):
        raise ValueError(f"{field}: expected a number, got {x!r}")
    lo, hi = lo_hi
    if v <= lo:
        return lo
    if v >= hi:
        return hi
    return int(v)  # toward zero, like the firmware's C cast


def encode_set_current(controller_id: int, current: float) -> Frame:
    """SET_CURRENT: current in A -> int32 mA (truncated toward zero, saturated to int32)."""
    return can_id(SET_CURRENT, controller_id), _I32.pack(_trunc(current, CURRENT_SCALE, _INT32, "current"))


def encode_set_rpm(controller_id: int, erpm: float) -> Frame:
    """SET_RPM: electrical rpm -> int32 (truncated toward zero, saturated to int32)."""
    return can_id(SET_RPM, controller_id), _I32.pack(_trunc(erpm, 1.0, _INT32, "erpm"))


def encode_status(controller_id: int, erpm: float, current: float, duty: float) -> Frame:
    """STATUS (sent by a VESC; the HIL bench's emulated ESCs use this)."""
    return can_id(STATUS, controller_id), _STATUS.pack(
        _trunc(erpm, 1.0, _INT32, "erpm"),
        _trunc(current, STATUS_CURRENT_SCALE, _INT16, "current"),
        _trunc(duty, STATUS_DUTY_SCALE, _INT16, "duty"))


def decode(can_id_: int, data: bytes) -> SetCurrent | SetRpm | Status | None:
    """Decode one of the three frames; None for anything else (never raises on bus input).

    Lengths must be exact: 4 bytes for SET_CURRENT and SET_RPM, 8 for STATUS. The 6-byte
    SET_CURRENT (with off-delay) is ambiguous in the firmware (module docstring) and gives None.
    """
    ids = parse_can_id(can_id_) if isinstance(can_id_, int) else None
    if ids is None:
        return None
    command, controller = ids
    try:
        n = len(data)
        if command == SET_CURRENT and n == 4:
            return SetCurrent(controller, _I32.unpack(bytes(data))[0] / CURRENT_SCALE)
        if command == SET_RPM and n == 4:
            return SetRpm(controller, _I32.unpack(bytes(data))[0])
        if command == STATUS and n == 8:
            erpm, current, duty = _STATUS.unpack(bytes(data))
            return Status(controller, erpm, current / STATUS_CURRENT_SCALE, duty / STATUS_DUTY_SCALE)
    except (TypeError, ValueError, struct.error):
        return None
    return None


def encode_commands(commands: Iterable[tuple[int, float]], command: str, max_erpm: float = math.nan,
                    max_current: float = math.nan) -> list[Frame]:
    """The gateway's frames of one cycle: for each (controller_id, normalised command in [-1, 1]),
    SET_RPM of ``c * max_erpm`` (command "rpm") or SET_CURRENT of ``c * max_current`` A (command
    "current"), truncated toward zero as the firmware's senders do."""
    if command == "rpm":
        if not (max_erpm > 0 and math.isfinite(max_erpm)):
            raise ValueError(f"max_erpm: expected a finite number > 0, got {max_erpm!r}")
        return [encode_set_rpm(cid, c * max_erpm) for cid, c in commands]
    if command == "current":
        if not (max_current > 0 and math.isfinite(max_current)):
            raise ValueError(f"max_current: expected a finite number > 0, got {max_current!r}")
        return [encode_set_current(cid, c * max_current) for cid, c in commands]
    raise ValueError(f"command: expected 'rpm' or 'current', got {command!r}")
