"""Fault injection: the timed fault list of a bench configuration and the pure logic that applies it.

A fault is active from ``t`` for ``duration`` seconds of bench time (no duration: to the end).
Kinds (the keys each takes besides kind, t, duration):

    can_loss        rate (0..1), direction ("both" | "to_gateway" | "from_gateway")
                    each CAN frame crossing the bench's port is dropped with probability rate
    can_delay       delay (s), jitter (s), direction: frames are held delay + U(0, jitter), in order
    can_corrupt     rate, direction: one random bit of the frame's data is flipped (frame delivered)
    esc_dead        esc (index): the node stops answering (no esc.Status, no NodeStatus) and its
                    motor stops (the plant's thruster_failed)
    esc_silent      esc: no esc.Status / NodeStatus, the motor still follows the commands
    esc_stalled     esc: the motor stops (no thrust, rpm 0, error_count counting) but the node keeps
                    sending esc.Status
    sensor_drop     stream ("ATTITUDE" | "LOCAL_POSITION_NED" | "ODOMETRY" | "JOINT_STATE" |
                    "HEARTBEAT"): the stream stops
    sensor_freeze   stream: the stream keeps coming at its rate with the values of the fault's start
    bus_outage      the bench's CAN port goes away: nothing sent, nothing received; it comes back
                    after duration
    gateway_kill    restart_after (s; absent: not restarted): the runner SIGKILLs the gateway
                    process at t and starts a new one restart_after later (hil/runner.py)

Everything here is pure (no bus, no clock): the bench calls it with its own time and frames.
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass

from uvms_fmu.errors import ConfigError

CAN_KINDS = ("can_loss", "can_delay", "can_corrupt")
ESC_KINDS = ("esc_dead", "esc_silent", "esc_stalled")
SENSOR_KINDS = ("sensor_drop", "sensor_freeze")
FAULT_KINDS = CAN_KINDS + ESC_KINDS + SENSOR_KINDS + ("bus_outage", "gateway_kill")
STREAMS = ("ATTITUDE", "LOCAL_POSITION_NED", "ODOMETRY", "JOINT_STATE", "HEARTBEAT")
DIRECTIONS = ("both", "to_gateway", "from_gateway")
TO_GATEWAY, FROM_GATEWAY = "to_gateway", "from_gateway"


@dataclass(frozen=True)
class Fault:
    kind: str
    t: float
    duration: float = math.inf
    rate: float = 0.0
    delay: float = 0.0
    jitter: float = 0.0
    direction: str = "both"
    esc: int = -1
    stream: str = ""
    restart_after: float | None = None

    @property
    def t_end(self) -> float:
        return self.t + self.duration

    def active(self, t: float) -> bool:
        return self.t <= t < self.t_end

    def applies(self, direction: str) -> bool:
        return self.direction in ("both", direction)


def parse_fault(ft, n_esc: int) -> Fault:
    """One [[fault]] table (a uvms_fmu.preset._Table) -> Fault; ConfigError naming the field."""
    kind = ft.string("kind")
    if kind not in FAULT_KINDS:
        raise ConfigError(ft.source, ft._name("kind"), f"one of {list(FAULT_KINDS)}", kind)
    t = ft.number("t", nonneg=True)
    duration = ft.number("duration", positive=True) if "duration" in ft.data else math.inf
    kw = {}
    if kind in CAN_KINDS:
        d = ft.string("direction", default="both")
        if d not in DIRECTIONS:
            raise ConfigError(ft.source, ft._name("direction"), f"one of {list(DIRECTIONS)}", d)
        kw["direction"] = d
        if kind == "can_delay":
            kw["delay"] = ft.number("delay", nonneg=True)
            kw["jitter"] = ft.number("jitter", nonneg=True, default=0.0)
        else:
            rate = ft.number("rate", nonneg=True)
            if rate > 1:
                raise ConfigError(ft.source, ft._name("rate"), "a probability in [0, 1]", rate)
            kw["rate"] = rate
    elif kind in ESC_KINDS:
        e = ft.number("esc")
        if e != int(e) or not 0 <= e < n_esc:
            raise ConfigError(ft.source, ft._name("esc"), f"an ESC index in [0, {n_esc - 1}]", ft.data.get("esc"))
        kw["esc"] = int(e)
    elif kind in SENSOR_KINDS:
        s = ft.string("stream")
        if s not in STREAMS:
            raise ConfigError(ft.source, ft._name("stream"), f"one of {list(STREAMS)}", s)
        kw["stream"] = s
    elif kind == "gateway_kill":
        if "duration" in ft.data:
            raise ConfigError(ft.source, ft._name("duration"), "no duration for gateway_kill "
                              "(use restart_after)", ft.data["duration"])
        kw["restart_after"] = ft.number("restart_after", positive=True) if "restart_after" in ft.data else None
    ft.close()
    return Fault(kind, t, duration, **kw)


class FaultSchedule:
    """Which faults are active at bench time t."""

    def __init__(self, faults):
        self.faults = tuple(faults)

    def active(self, t: float, kinds=None) -> list[Fault]:
        return [f for f in self.faults if f.active(t) and (kinds is None or f.kind in kinds)]

    def esc_state(self, t: float, esc: int) -> str:
        """'ok' or the ESC fault kind active for this ESC (the first one listed)."""
        for f in self.active(t, ESC_KINDS):
            if f.esc == esc:
                return f.kind
        return "ok"

    def stream_state(self, t: float, stream: str) -> Fault | None:
        for f in self.active(t, SENSOR_KINDS):
            if f.stream == stream:
                return f
        return None

    def bus_out(self, t: float) -> bool:
        return bool(self.active(t, ("bus_outage",)))

    def kills(self) -> list[Fault]:
        return [f for f in self.faults if f.kind == "gateway_kill"]


class CanImpairment:
    """Loss, delay + jitter and bit corruption of CAN frames in one direction, seeded.

    ``offer(now, frame)`` takes a (can_id, data) frame and returns nothing; ``due(now)`` returns the
    frames whose release time has come, in the order they were offered (a FIFO: jitter never
    reorders frames, as on a CAN bus). ``stats`` counts dropped, corrupted and delayed frames.
    """

    def __init__(self, schedule: FaultSchedule, direction: str, seed: int = 0):
        self.schedule = schedule
        self.direction = direction
        self.rng = random.Random(seed)
        self.queue: deque[tuple[float, tuple[int, bytes]]] = deque()
        self.stats = {"dropped": 0, "corrupted": 0, "delayed": 0, "outage": 0}

    def offer(self, t: float, now: float, frame: tuple[int, bytes]) -> None:
        """t: bench time (selects the faults); now: the clock of the release times."""
        if self.schedule.bus_out(t):
            self.stats["outage"] += 1
            return
        release = now
        can_id, data = frame
        for f in self.schedule.active(t, CAN_KINDS):
            if not f.applies(self.direction):
                continue
            if f.kind == "can_loss" and self.rng.random() < f.rate:
                self.stats["dropped"] += 1
                return
            if f.kind == "can_corrupt" and data and self.rng.random() < f.rate:
                bit = self.rng.randrange(8 * len(data))
                b = bytearray(data)
                b[bit // 8] ^= 1 << (bit % 8)
                data = bytes(b)
                self.stats["corrupted"] += 1
            if f.kind == "can_delay":
                release += f.delay + (self.rng.uniform(0.0, f.jitter) if f.jitter > 0 else 0.0)
                self.stats["delayed"] += 1
        if self.queue and release < self.queue[-1][0]:
            release = self.queue[-1][0]  # FIFO: never overtake a delayed frame
        self.queue.append((release, (can_id, data)))

    def due(self, now: float) -> list[tuple[int, bytes]]:
        out = []
        while self.queue and self.queue[0][0] <= now:
            out.append(self.queue.popleft()[1])
        return out
