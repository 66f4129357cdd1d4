"""Emulated DroneCAN ESC nodes: RawCommand in, esc.Status and NodeStatus out. Pure: no bus, no clock.

Each :class:`EscNode` is one ESC with its own node id and ``esc_index`` (its entry in
RawCommand.cmd, and the plant thruster ``esc_index + 1``). It

* takes the ``esc_index``-th command of every RawCommand it sees (from any node, as real DroneCAN
  ESCs do), as a normalised command n / 8191 (``gateway.dronecan.normalised_from_commands``), with
  its wiring ``reverse`` applied before the motor;
* stops the motor (command 0) when no RawCommand came for ``command_timeout`` seconds, and says so
  in ``timed_out`` until the next command;
* reports esc.Status at ``status_hz`` (staggered by index) and NodeStatus at ``node_status_hz``.

Telemetry model (approximate T200 at ``voltage``, documented in docs/hil.md): the plant's thrust
f (N, after the thruster lag) gives ``rpm = sign * RPM_MAX * sqrt(|f| / f_end)`` where f_end is the
force curve's end on that side and sign is the command's sign (DSDL: "same sign as the command",
i.e. before the wiring reversal); ``current = CURRENT_MAX * (|f| / f_end) ** 1.5`` A;
``temperature = 300 K + 0.5 K/A * current``; ``power_rating_pct = |command| * 100``.

Faults (hil/faults.py): ``esc_dead`` (silent and no thrust), ``esc_silent`` (silent, motor runs),
``esc_stalled`` (no thrust, rpm 0, error_count counting up, telemetry continues).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gateway import dronecan as dc

RPM_MAX = 3500.0  # rpm at the end of the force curve
CURRENT_MAX = 24.0  # A at the end of the force curve (16 V)
T_WATER = 300.0  # K


def _next(due: float, period: float, now: float) -> float:
    """The next due time after one that has come: one period on, or one period from now if late."""
    nxt = due + period
    return nxt if nxt > now else now + period


@dataclass
class EscNode:
    index: int  # esc_index: RawCommand.cmd entry; drives plant thruster index + 1
    node_id: int
    reverse: bool = False
    command_timeout: float = 0.25
    status_hz: float = 20.0
    node_status_hz: float = 1.0
    voltage: float = 16.0
    f_forward: float = 51.5  # N, force-curve end for a positive motor command
    f_reverse: float = 39.9  # N, |force-curve end| for a negative motor command

    def __post_init__(self):
        self.raw = 0  # last RawCommand value (int14)
        self.command = 0.0  # normalised, as received (before the wiring)
        self.last_command_t: float | None = None
        self.timed_out = True  # no command yet: motor stopped
        self.error_count = 0
        self.tid_status = 0
        self.tid_node = 0
        self.next_status = self.index / (max(self.status_hz, 1e-9) * 8.0)  # stagger the nodes
        self.next_node_status = 0.0
        self.started: float | None = None
        self.commands_seen = 0

    # ----------------------------------------------------------------------------- input
    def on_raw_command(self, cmd: tuple[int, ...], now: float) -> None:
        if self.index >= len(cmd):
            return
        self.raw = int(cmd[self.index])
        self.command = dc.normalised_from_commands(self.raw)
        self.last_command_t = now
        self.timed_out = False
        self.commands_seen += 1

    def motor_command(self, now: float, state: str = "ok") -> float:
        """Normalised command to the plant's esc input (wiring applied); 0 after the timeout."""
        if self.last_command_t is None or now - self.last_command_t > self.command_timeout:
            self.timed_out = True
        if self.timed_out or state in ("esc_dead", "esc_stalled"):
            return 0.0
        return -self.command if self.reverse else self.command

    def plant_failed(self, state: str) -> bool:
        """True when the plant's thruster_failed must be set (the motor cannot turn)."""
        return state in ("esc_dead", "esc_stalled")

    # ----------------------------------------------------------------------------- output
    def status(self, thrust: float, state: str = "ok") -> dc.EscStatus:
        """esc.Status for the plant's thrust of this thruster (N)."""
        cmd = 0.0 if self.timed_out else self.command
        if state == "esc_stalled":
            self.error_count += 1
            return dc.EscStatus(self.error_count, self.voltage, 0.0, T_WATER, 0, 0, self.index)
        f = abs(float(thrust))
        sign = 1.0 if cmd > 0 else -1.0 if cmd < 0 else (1.0 if thrust >= 0 else -1.0)
        motor_sign = -1.0 if self.reverse else 1.0
        f_end = self.f_forward if sign * motor_sign > 0 else self.f_reverse
        ratio = min(f / f_end, 1.0) if f_end > 0 else 0.0
        rpm = int(round(sign * RPM_MAX * math.sqrt(ratio)))
        current = CURRENT_MAX * ratio ** 1.5
        return dc.EscStatus(self.error_count, self.voltage, current, T_WATER + 0.5 * current, rpm,
                            min(127, int(round(abs(cmd) * 100))), self.index)

    def node_status(self, now: float, state: str = "ok") -> dc.NodeStatus:
        if self.started is None:
            self.started = now
        health = dc.HEALTH_ERROR if state == "esc_stalled" else \
            dc.HEALTH_WARNING if self.timed_out else dc.HEALTH_OK
        return dc.NodeStatus(int(now - self.started) & 0xFFFFFFFF, health, dc.MODE_OPERATIONAL, 0, 0)

    def frames_due(self, now: float, thrust: float, state: str = "ok") -> list[dc.Frame]:
        """The esc.Status / NodeStatus frames this node sends at `now` (none while silent or dead)."""
        out: list[dc.Frame] = []
        silent = state in ("esc_dead", "esc_silent")
        if now >= self.next_status:
            self.next_status = _next(self.next_status, 1.0 / self.status_hz, now)
            if not silent:
                out += dc.encode_esc_status(self.status(thrust, state), source_node_id=self.node_id,
                                            transfer_id=self.tid_status)
                self.tid_status = dc.next_transfer_id(self.tid_status)
        if now >= self.next_node_status:
            self.next_node_status = _next(self.next_node_status, 1.0 / self.node_status_hz, now)
            if not silent:
                out += dc.encode_node_status(self.node_status(now, state), source_node_id=self.node_id,
                                             transfer_id=self.tid_node)
                self.tid_node = dc.next_transfer_id(self.tid_node)
        return out


class EscBank:
    """All ESC nodes of the bench behind one DroneCAN reassembler."""

    def __init__(self, nodes: list[EscNode]):
        self.nodes = nodes
        self.reassembler = dc.Reassembler()
        self.raw_commands = 0
        self.rejected = 0
        self.last_raw: tuple[int, ...] = ()
        own = {n.node_id for n in nodes}
        self._own = own

    def feed(self, can_id: int, data: bytes, now: float) -> None:
        """One received frame (never raises on bus input)."""
        if (can_id & 0x7F) in self._own:  # our own frames (a bus that echoes them)
            return
        res = self.reassembler.feed(can_id, data, now)
        if isinstance(res, dc.Rejected):
            self.rejected += 1
        elif isinstance(res, dc.Transfer) and res.data_type_id == dc.RAW_COMMAND_ID:
            cmd = res.decode()
            if cmd is not None:
                self.raw_commands += 1
                self.last_raw = tuple(cmd)
                for n in self.nodes:
                    n.on_raw_command(cmd, now)

    def expire(self, now: float) -> None:
        self.reassembler.expire(now)
