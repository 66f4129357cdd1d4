"""The gateway's safety logic, pure: no bus, no clock, no FMU. Times are the caller's clock (s).

* :class:`FreshnessTracker` - every sensor input has a timeout; an input never received is
  ``missing``, one older than its timeout is ``stale``.
* :class:`FailsafeMachine` - DISARMED / ARMED / FAILSAFE, always with the reasons why thrust is
  zero. A failsafe latches: it is left only by disarming and arming again (and arming is refused
  while a condition is present).
* :class:`CommandShaper` - clamp to [-limit, limit] and slew-limit each ESC command; :meth:`zero`
  is immediate (failsafe never waits for the slew limiter).
* :class:`EscWatchdog` - an ESC whose esc.Status has not arrived within its timeout is failed; it
  recovers when its telemetry comes back.
* :func:`output_mode` - RUN, HOLD or ZERO from the state, the reasons and the configured
  failsafe action (:func:`hold_possible`: only a lost ground station can be held).
* :class:`ArmingPolicy` - MAV_CMD_COMPONENT_ARM_DISARM in a COMMAND_LONG is obeyed only from the
  configured ground-station system ids and only when addressed to us.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

MAV_CMD_COMPONENT_ARM_DISARM = 400


# --------------------------------------------------------------------------- freshness
class FreshnessTracker:
    """Last receive time of each named input, and which ones are missing or stale."""

    def __init__(self, timeouts: Mapping[str, float]):
        for name, t in timeouts.items():
            if not (t > 0 and math.isfinite(t)):
                raise ValueError(f"timeout of {name!r}: expected a finite number > 0, got {t!r}")
        self.timeouts = dict(timeouts)
        self.last: dict[str, float] = {}

    def mark(self, name: str, now: float) -> None:
        if name in self.timeouts:
            self.last[name] = now

    def reset(self) -> None:
        self.last.clear()

    def age(self, name: str, now: float) -> float | None:
        t = self.last.get(name)
        return None if t is None else now - t

    def problems(self, now: float) -> list[str]:
        """One reason per input that is missing or stale, e.g. ``stale input eta[4]: ...``."""
        out = []
        for name, timeout in self.timeouts.items():
            t = self.last.get(name)
            if t is None:
                out.append(f"missing input {name}: never received")
            elif now - t > timeout:
                out.append(f"stale input {name}: last received {now - t:.3f} s ago, timeout {timeout:g} s")
        return out


# --------------------------------------------------------------------------- failsafe
class State(str, enum.Enum):
    DISARMED = "disarmed"
    ARMED = "armed"
    FAILSAFE = "failsafe"


#: Value of UVMS_CONTROLLER_STATUS.failsafe_state / NodeStatus vendor code for each state.
STATE_CODE = {State.DISARMED: 0, State.ARMED: 1, State.FAILSAFE: 2}


class FailsafeMachine:
    """Thrust is allowed only in ARMED; ``reasons`` says why it is not.

    * ``arm(conditions)``: from DISARMED or FAILSAFE; refused (returns the conditions) while any
      condition is present, else ARMED with no reasons.
    * ``disarm(why)``: to DISARMED with reason ``why`` (default ``"disarmed"``).
    * ``update(conditions)``: in ARMED, any condition -> FAILSAFE with those reasons (latched;
      later conditions are added). In FAILSAFE the state stays until disarm / arm.
    """

    def __init__(self):
        self.state = State.DISARMED
        self.reasons: list[str] = ["disarmed"]
        self.transitions: list[tuple[State, tuple[str, ...]]] = []

    @property
    def output_allowed(self) -> bool:
        return self.state is State.ARMED

    def _go(self, state: State, reasons: Iterable[str]) -> None:
        self.state = state
        self.reasons = list(reasons)
        self.transitions.append((state, tuple(self.reasons)))
        del self.transitions[:-64]

    def arm(self, conditions: Sequence[str] = ()) -> list[str]:
        """Arm; returns [] when armed, else the conditions that refused it (state unchanged)."""
        if conditions:
            return list(conditions)
        if self.state is not State.ARMED:
            self._go(State.ARMED, ())
        return []

    def disarm(self, why: str = "disarmed") -> None:
        self._go(State.DISARMED, (why,))

    def update(self, conditions: Sequence[str]) -> None:
        if not conditions:
            return
        if self.state is State.ARMED:
            self._go(State.FAILSAFE, conditions)
        elif self.state is State.FAILSAFE:
            new = [c for c in conditions if c not in self.reasons]
            if new:
                self.reasons += new
                del self.reasons[:-16]


#: Failsafe reasons a "hold" can answer: the vehicle still knows where it is and the FMU works.
GCS_LOST = "ground station lost"
HOLD_REASONS = (GCS_LOST,)


class Output(str, enum.Enum):
    """What the gateway does with the thrusters in a cycle."""

    RUN = "run"  # armed: the FMU tracks the set point
    HOLD = "hold"  # failsafe with failsafe_action = "hold": the FMU tracks the pose latched at entry
    ZERO = "zero"  # disarmed or failsafe: every command 0 at once


def hold_possible(reasons: Sequence[str]) -> bool:
    """A hold needs fresh sensors and a working FMU: every reason must be one of HOLD_REASONS
    (a stale or missing input, a non-finite FMU output or an FMU error make it impossible)."""
    return bool(reasons) and all(r.startswith(HOLD_REASONS) for r in reasons)


def output_mode(state: "State", reasons: Sequence[str], failsafe_action: str) -> Output:
    """RUN when armed; HOLD in a failsafe whose reasons allow it when failsafe_action is "hold";
    ZERO otherwise (disarmed, failsafe_action "zero", or a reason a hold cannot answer). Reasons
    only accumulate in a failsafe, so once ZERO a failsafe stays ZERO until armed again."""
    if state is State.ARMED:
        return Output.RUN
    if state is State.FAILSAFE and failsafe_action == "hold" and hold_possible(reasons):
        return Output.HOLD
    return Output.ZERO


def nan_outputs(values: Mapping[str, float]) -> list[str]:
    """Failsafe reasons for non-finite FMU outputs (names in the message)."""
    bad = [n for n, v in values.items() if not (isinstance(v, (int, float)) and math.isfinite(v))]
    return [f"non-finite FMU output {', '.join(bad)}"] if bad else []


# --------------------------------------------------------------------------- commands
class CommandShaper:
    """Clamp each command to [-limit, limit] and limit its rate of change to ``slew_rate`` per s.

    ``shape(targets, dt)`` returns the commands sent this cycle; NaN / inf targets become 0.
    ``zero()`` sets every command to 0 at once (failsafe, disarm).
    """

    def __init__(self, n: int, limit: float = 1.0, slew_rate: float = math.inf):
        if not 0 < limit <= 1:
            raise ValueError(f"limit: expected 0 < limit <= 1, got {limit!r}")
        if not slew_rate > 0:
            raise ValueError(f"slew_rate: expected > 0, got {slew_rate!r}")
        self.limit, self.slew_rate = float(limit), float(slew_rate)
        self.last = [0.0] * n

    def shape(self, targets: Sequence[float], dt: float) -> list[float]:
        if len(targets) != len(self.last):
            raise ValueError(f"expected {len(self.last)} commands, got {len(targets)}")
        step = self.slew_rate * dt if math.isfinite(self.slew_rate) else math.inf
        lim = self.limit
        out = []
        for prev, x in zip(self.last, targets):
            x = float(x)
            if not math.isfinite(x):
                x = 0.0
            x = -lim if x < -lim else lim if x > lim else x
            if x > prev + step:
                x = prev + step
            elif x < prev - step:
                x = prev - step
            out.append(x)
        self.last = out
        return list(out)

    def zero(self) -> list[float]:
        self.last = [0.0] * len(self.last)
        return list(self.last)


# --------------------------------------------------------------------------- ESC telemetry
class EscWatchdog:
    """ESC i is failed when no esc.Status for it arrived within ``timeout`` of ``now``.

    ``start(now)`` begins the watch: every ESC gets one timeout of grace from then.
    """

    def __init__(self, esc_indices: Iterable[int], timeout: float):
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout: expected a finite number > 0, got {timeout!r}")
        self.indices = tuple(sorted(set(esc_indices)))
        self.timeout = float(timeout)
        self.last: dict[int, float] = {}
        self.started: float | None = None

    def start(self, now: float) -> None:
        self.started = now
        self.last = {i: now for i in self.indices}

    def seen(self, esc_index: int, now: float) -> None:
        if esc_index in self.last or (self.started is None and esc_index in self.indices):
            self.last[esc_index] = now

    def failed(self, now: float) -> set[int]:
        if self.started is None:
            self.start(now)
        return {i for i in self.indices if now - self.last.get(i, -math.inf) > self.timeout}


class StallDetector:
    """ESC i is stalled when its telemetry has reported rpm 0 for longer than ``timeout`` while its
    command was at least ``min_command`` (normalised, beyond the ESC's deadband) all that time: a
    motor that does not turn although telemetry keeps coming (a blocked propeller, a burnt phase).
    A stall latches (its thruster stays failed, commanded 0, so it cannot show that it turns again)
    until ``reset()``, which the gateway calls when it is armed again."""

    def __init__(self, esc_indices: Iterable[int], timeout: float, min_command: float):
        if not (timeout > 0 and math.isfinite(timeout)):
            raise ValueError(f"timeout: expected a finite number > 0, got {timeout!r}")
        if not (0 < min_command <= 1):
            raise ValueError(f"min_command: expected a number in (0, 1], got {min_command!r}")
        self.indices = frozenset(esc_indices)
        self.timeout, self.min_command = float(timeout), float(min_command)
        self.since: dict[int, float] = {}  # ESC -> time of the first report of the current stall
        self.latched: set[int] = set()

    def update(self, esc_index: int, rpm: float, command: float, now: float) -> None:
        """One telemetry report (rpm) of ESC esc_index, with the command the gateway sends it."""
        if esc_index not in self.indices or esc_index in self.latched:
            return
        if abs(command) >= self.min_command and rpm == 0:
            self.since.setdefault(esc_index, now)
        else:
            self.since.pop(esc_index, None)

    def stalled(self, now: float) -> set[int]:
        for i, t in list(self.since.items()):
            if now - t > self.timeout:
                self.latched.add(i)
                del self.since[i]
        return set(self.latched)

    def reset(self) -> None:
        self.since.clear()
        self.latched.clear()


class FreezeTracker:
    """An input whose value has not changed at all (bit for bit) for longer than its freeze timeout
    is frozen: the stream keeps coming, but its source stopped updating (a hung sensor driver
    repeating its last sample). Only inputs given a timeout are tracked; a real sensor's noise or a
    moving vehicle changes every sample, a quantised sensor at rest may not: set the timeout above
    what the sensor can legitimately repeat."""

    def __init__(self, timeouts: Mapping[str, float]):
        for name, t in timeouts.items():
            if not (t > 0 and math.isfinite(t)):
                raise ValueError(f"freeze timeout of {name!r}: expected a finite number > 0, got {t!r}")
        self.timeouts = dict(timeouts)
        self.value: dict[str, float] = {}
        self.changed: dict[str, float] = {}

    def update(self, name: str, value: float, now: float) -> None:
        if name not in self.timeouts:
            return
        if name not in self.value or self.value[name] != value:
            self.value[name] = value
            self.changed[name] = now

    def reset(self) -> None:
        self.value.clear()
        self.changed.clear()

    def restart(self, now: float) -> None:
        """Every tracked input counts as changed now (the gateway calls it when armed: a value that
        could not change while the vehicle was held, disarmed, gets its freeze timeout of grace)."""
        for name in self.changed:
            self.changed[name] = now

    def problems(self, now: float) -> list[str]:
        return [f"frozen input {name}: unchanged ({self.value[name]!r}) for {now - t:.3f} s, "
                f"freeze timeout {self.timeouts[name]:g} s"
                for name, t in self.changed.items() if now - t > self.timeouts[name]]


# --------------------------------------------------------------------------- arming
class ArmDecision(str, enum.Enum):
    ARM = "arm"
    DISARM = "disarm"
    IGNORE = "ignore"  # not an arm / disarm command, or not for us (no acknowledgement)
    DENY = "deny"  # for us, but from a system id that may not arm (no acknowledgement either)


@dataclass(frozen=True)
class ArmingPolicy:
    system_id: int
    component_id: int
    gcs_system_ids: frozenset[int]

    def decide(self, src_system: int, target_system: int, target_component: int, command: int,
               param1: float) -> ArmDecision:
        if command != MAV_CMD_COMPONENT_ARM_DISARM:
            return ArmDecision.IGNORE
        if target_system != self.system_id or target_component not in (0, self.component_id):
            return ArmDecision.IGNORE
        if src_system not in self.gcs_system_ids:
            return ArmDecision.DENY
        if param1 == 1.0:
            return ArmDecision.ARM
        if param1 == 0.0:
            return ArmDecision.DISARM
        return ArmDecision.IGNORE
