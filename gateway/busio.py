"""A CAN bus that survives: errors are counted and logged, a bus that goes away is reopened with
exponential backoff.

:class:`ResilientBus` is a ``can.BusABC`` around a function that opens the real bus
(``lambda: can.Bus(**config.can.bus_kwargs())``), so the gateway keeps depending on
``can.BusABC`` only. Behaviour:

* the first open happens in the constructor and its error is raised (a wrong interface name is a
  configuration error, not something to retry);
* any exception from the real bus's ``recv`` or ``send`` marks the bus *down*: the error is
  counted (``errors``, ``outages``), logged, re-raised once (as ``can.CanOperationError`` from the
  original) so the caller counts it too, the real bus is shut down, and a reopen is scheduled;
* while down, ``recv`` returns None (no frame) and ``send`` raises :class:`BusDown` (the frame is
  not sent; counted in ``dropped``); a reopen is tried when the backoff delay has passed;
* the delays are ``initial``, ``initial * factor``, ``initial * factor**2``, ... capped at
  ``max`` (:func:`backoff_delay`), reset to ``initial`` after a successful reopen, unless the bus
  fails again within ``max`` seconds of it (a flapping bus keeps backing off);
* "bus down" is logged at most once a second (with the number of outages not logged).

``[can.reopen]`` in the gateway TOML configures it (:func:`parse_reopen`)::

    [can.reopen]
    enabled = true    # false: a bus error is counted and logged, and the bus is not reopened
    initial = 0.1     # s, the first wait
    max = 5.0         # s, the cap
    factor = 2.0      # >= 1
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Callable

import can

from uvms_fmu.errors import ConfigError

log = logging.getLogger("uvms.gateway.bus")

UP, DOWN = "up", "down"


class BusDown(can.CanOperationError):
    """The bus is down (waiting for a reopen); the frame was not sent."""


@dataclass(frozen=True)
class ReopenConfig:
    enabled: bool = True
    initial: float = 0.1  # s
    max: float = 5.0  # s
    factor: float = 2.0


def parse_reopen(parent: dict, source: str, name: str = "can") -> ReopenConfig:
    """``[<name>.reopen]`` of the table ``parent`` ([can] or [mavlink]; defaults when absent);
    errors name the field, expected and actual."""
    t = parent.get("reopen", {})
    if not isinstance(t, dict):
        raise ConfigError(source, f"{name}.reopen", "a table", t)
    known = ("enabled", "initial", "max", "factor")
    for k in t:
        if k not in known:
            raise ConfigError(source, f"{name}.reopen.{k}", f"one of {list(known)}", f"unknown key {k!r}")
    d = ReopenConfig()
    enabled = t.get("enabled", d.enabled)
    if not isinstance(enabled, bool):
        raise ConfigError(source, f"{name}.reopen.enabled", "true or false", enabled)

    def num(key: str, default: float, lo: float, what: str) -> float:
        v = t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo \
                or (lo == 0 and v == 0):
            raise ConfigError(source, f"{name}.reopen.{key}", what, v)
        return float(v)

    initial = num("initial", d.initial, 0, "a finite number of seconds > 0")
    cap = num("max", d.max, 0, "a finite number of seconds > 0")
    factor = num("factor", d.factor, 1, "a finite number >= 1")
    if cap < initial:
        raise ConfigError(source, f"{name}.reopen.max", f"at least {name}.reopen.initial ({initial:g} s)", cap)
    return ReopenConfig(enabled, initial, cap, factor)


def backoff_delay(cfg: ReopenConfig, attempt: int) -> float:
    """Wait before reopen attempt ``attempt`` (0 = the first after a failure)."""
    return min(cfg.max, cfg.initial * cfg.factor ** min(attempt, 1000))


class ResilientBus(can.BusABC):
    """See the module docstring. ``clock``: monotonic seconds (for tests)."""

    def __init__(self, open_bus: Callable[[], can.BusABC], reopen: ReopenConfig = ReopenConfig(), *,
                 name: str = "CAN", clock: Callable[[], float] = time.monotonic, **kwargs):
        self._open_bus = open_bus
        self.reopen_config = reopen
        self.name = name
        self._clock = clock
        self.link_state = DOWN
        self.bus: can.BusABC | None = None
        self.errors = 0  # exceptions from the real bus
        self.outages = 0  # up -> down transitions
        self.reopens = 0  # successful reopens
        self.reopen_failures = 0
        self.dropped = 0  # frames not sent because the bus was down
        self.last_error: str | None = None
        self.down_since: float | None = None
        self.next_attempt: float | None = None
        self._attempt = 0
        self._attempts_before_up = 0
        self._up_since: float | None = None
        self._last_log = -math.inf
        self._log_suppressed = 0
        self.bus = open_bus()  # the first open raises
        self.link_state = UP
        super().__init__(channel=getattr(self.bus, "channel_info", name), **kwargs)
        self.channel_info = f"resilient({getattr(self.bus, 'channel_info', name)})"

    # ------------------------------------------------------------------ python-can interface
    def recv(self, timeout: float | None = None) -> can.Message | None:
        """BusABC.recv without its second filtering loop: the wrapped bus's recv filters already
        (our _recv_internal says so), so this is the same result one Python layer cheaper."""
        msg, _ = self._recv_internal(timeout)
        return msg

    def _recv_internal(self, timeout: float | None):
        bus = self._ensure()
        if bus is None:
            if timeout:
                time.sleep(min(timeout, max(0.0, (self.next_attempt or 0) - self._clock())))
            return None, True
        try:
            return bus.recv(timeout), True
        except Exception as exc:
            self._went_down("receive", exc)
            raise can.CanOperationError(f"{self.name} receive failed, bus down: {exc!r}") from exc

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        bus = self._ensure()
        if bus is None:
            self.dropped += 1
            wait = max(0.0, (self.next_attempt or math.inf) - self._clock())
            raise BusDown(f"{self.name} bus down since {self._clock() - (self.down_since or 0):.3f} s "
                          f"({self.last_error}); " + (f"reopen in {wait:.3f} s" if math.isfinite(wait)
                                                      else "not reopened (can.reopen.enabled = false)"))
        try:
            bus.send(msg, timeout)
        except Exception as exc:
            self.dropped += 1
            self._went_down("send", exc)
            raise can.CanOperationError(f"{self.name} send failed, bus down: {exc!r}") from exc

    def shutdown(self) -> None:
        bus, self.bus = self.bus, None
        self.link_state = DOWN
        if bus is not None:
            _shutdown(bus)
        super().shutdown()

    # ------------------------------------------------------------------ down / reopen
    @property
    def is_up(self) -> bool:
        return self.link_state == UP

    def _went_down(self, what: str, exc: BaseException) -> None:
        self.errors += 1
        self.last_error = f"{what}: {exc!r}"
        bus, self.bus = self.bus, None
        if bus is not None:
            _shutdown(bus)
        now = self._clock()
        if self.link_state == UP:
            self.outages += 1
            self.down_since = now
        self.link_state = DOWN
        # a bus that fails again soon after a reopen (flapping) keeps backing off
        flapping = self._up_since is not None and now - self._up_since < self.reopen_config.max
        self._attempt = self._attempts_before_up + 1 if flapping else 0
        self._schedule(now)
        if now - self._last_log >= 1.0:  # rate-limited: at most one line per second
            more = f" (+{self._log_suppressed} outages not logged)" if self._log_suppressed else ""
            log.warning("%s bus down (%s); %s%s", self.name, self.last_error,
                        f"reopening in {self.next_attempt - now:.3f} s" if self.next_attempt is not None
                        else "not reopened (can.reopen.enabled = false)", more)
            self._last_log, self._log_suppressed = now, 0
        else:
            self._log_suppressed += 1

    def _schedule(self, now: float) -> None:
        if self.reopen_config.enabled:
            self.next_attempt = now + backoff_delay(self.reopen_config, self._attempt)
        else:
            self.next_attempt = None

    def _ensure(self) -> can.BusABC | None:
        if self.bus is not None:
            return self.bus
        if self._is_shutdown or self.next_attempt is None:
            return None
        now = self._clock()
        if now < self.next_attempt:
            return None
        try:
            self.bus = self._open_bus()
        except Exception as exc:
            self.reopen_failures += 1
            self.last_error = f"reopen: {exc!r}"
            self._attempt += 1
            self._schedule(now)
            log.info("%s reopen attempt %d failed (%r); next in %.3f s", self.name, self._attempt, exc,
                     self.next_attempt - now)
            return None
        self.link_state = UP
        self.reopens += 1
        log.warning("%s bus reopened after %.3f s down (%d attempt%s)", self.name,
                    now - (self.down_since or now), self._attempt + 1, "" if self._attempt == 0 else "s")
        self._attempts_before_up = self._attempt
        self._attempt = 0
        self._up_since = now
        self.next_attempt = None
        return self.bus

    def counters(self) -> dict:
        return {"state": self.link_state, "errors": self.errors, "outages": self.outages,
                "reopens": self.reopens, "reopen_failures": self.reopen_failures, "dropped": self.dropped}


def _shutdown(bus) -> None:
    try:
        bus.shutdown()
    except Exception:
        pass


def open_bus(can_config) -> can.BusABC:
    """The gateway's CAN bus for a ``CanConfig``: a :class:`ResilientBus` around
    ``can.Bus(**can_config.bus_kwargs())`` (reopen settings from ``can_config.reopen`` if present)."""
    kwargs = can_config.bus_kwargs()
    reopen = getattr(can_config, "reopen", None) or ReopenConfig()
    return ResilientBus(lambda: can.Bus(**kwargs), reopen, name=f"CAN {kwargs.get('channel')}")
