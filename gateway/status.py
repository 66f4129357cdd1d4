"""The operator's view of a running gateway: a one-line status and a clear log.

* :class:`LoopMonitor` (a gateway tap, see gateway/recording.py) measures every cycle: the loop
  time (``begin_cycle`` -> ``end_cycle``, perf_counter) and the period between cycle starts, over
  a sliding window, from which the achieved rate and loop time p50 / max are computed.
* :func:`status_fields` / :func:`format_status` (pure): the status line, e.g.::

      gateway 100.0 Hz | loop p50 0.21 ms max 0.93 ms | ARMED | CAN rx 1200 tx 3600 rej 0 err 0 up | MAV rx 400 err 0 | overruns 0

  In failsafe the state reads ``FAILSAFE (stale input eta[4]: ...)``; while the CAN bus is down
  ``DOWN`` (with the number of outages); ``rec`` counts the recorded cycles when recording.
* :class:`StatusLine` prints it: refreshed in place (``\\r`` and erase-to-end-of-line) a few times a
  second when the stream is a terminal, one plain line every ``interval`` seconds otherwise.
* :class:`EventLog` logs (``logging``, logger ``uvms.gateway``) the arm / disarm / failsafe
  transitions with their reasons and the gateway's errors (bus errors, rejected frames, ...)
  rate-limited: at most one line per kind of error per ``interval`` seconds, with the number
  suppressed in between. :class:`StatusAwareHandler` keeps log lines and the in-place status line
  from overwriting each other on a terminal.
* :class:`OperatorView` puts the three together behind the gateway's tap hook.
"""

from __future__ import annotations

import logging
import math
import shutil
import sys
import time
from collections import deque
from typing import Callable, Sequence, TextIO

log = logging.getLogger("uvms.gateway")


# --------------------------------------------------------------------------- measuring
def percentile(values: Sequence[float], q: float) -> float:
    """Nearest-rank percentile (q in [0, 100]) of values; nan when empty."""
    if not values:
        return math.nan
    s = sorted(values)
    k = max(0, min(len(s) - 1, math.ceil(q / 100.0 * len(s)) - 1))
    return s[k]


class LoopMonitor:
    """Tap: loop time and period of the last ``window`` cycles."""

    def __init__(self, window: int = 2000, clock: Callable[[], float] = time.perf_counter):
        self.clock = clock
        self.loop_times: deque[float] = deque(maxlen=window)
        self.starts: deque[float] = deque(maxlen=window)
        self.cycles = 0
        self.max_loop = 0.0  # since start
        self._t = None

    def begin_cycle(self, now: float) -> None:
        self._t = self.clock()
        self.starts.append(self._t)

    def end_cycle(self) -> None:
        if self._t is None:
            return
        dt = self.clock() - self._t
        self.loop_times.append(dt)
        self.max_loop = max(self.max_loop, dt)
        self.cycles += 1
        self._t = None

    def rate(self) -> float:
        """Cycles per second over the window (nan before two cycles)."""
        if len(self.starts) < 2 or self.starts[-1] <= self.starts[0]:
            return math.nan
        return (len(self.starts) - 1) / (self.starts[-1] - self.starts[0])

    def loop_p50(self) -> float:
        return percentile(self.loop_times, 50)

    def loop_max(self) -> float:
        return max(self.loop_times) if self.loop_times else math.nan


# --------------------------------------------------------------------------- the line (pure)
def status_fields(gw, monitor: LoopMonitor | None = None, recorder=None) -> dict:
    """What the status line shows, read from a Gateway (and its monitor / recorder)."""
    st = gw.stats
    state = getattr(gw.state, "name", str(gw.state))
    f = {"rate": monitor.rate() if monitor else math.nan, "target": gw.config.rates.loop_hz,
         "p50": monitor.loop_p50() if monitor else math.nan, "max": monitor.loop_max() if monitor else math.nan,
         "state": state, "reasons": list(gw.reasons) if state != "ARMED" else [],
         "can_rx": st.get("can_frames", 0),
         "can_rej": st.get("can_rejected", 0), "can_err": st.get("can_errors", 0),
         "mav_rx": st.get("mav_messages", 0), "mav_err": st.get("mav_errors", 0),
         "overruns": st.get("overruns", 0), "dropped": st.get("ticks_dropped", 0), "failed_escs": sorted(getattr(gw, "failed_escs", ()) or ()),
         "bus": None, "outages": 0, "recorded": None}
    bus = getattr(gw, "bus", None)
    if bus is not None and hasattr(bus, "counters"):
        c = bus.counters()
        f["bus"], f["outages"] = c["state"], c["outages"]
        if getattr(gw, "lifecycle", None) == "finalized":
            f["bus"] = "closed"
    if recorder is not None:
        f["recorded"] = recorder.cycles if not recorder.failed else "FAILED"
    return f


def _ms(x: float) -> str:
    return "-" if not math.isfinite(x) else f"{x * 1e3:.2f}"


def format_status(f: dict, width: int | None = None) -> str:
    rate = "-" if not math.isfinite(f["rate"]) else f"{f['rate']:.1f}"
    state = f["state"]
    if f["reasons"] and state != "ARMED":
        state += " (" + "; ".join(f["reasons"]) + ")"
    if len(state) > 70:
        state = state[:67] + "..."
    parts = [f"gateway {rate}/{f['target']:g} Hz", f"loop p50 {_ms(f['p50'])} ms max {_ms(f['max'])} ms", state]
    can = f"CAN rx {f['can_rx']} rej {f['can_rej']} err {f['can_err']}"
    if f["bus"] is not None:
        can += {"up": " up", "closed": " closed"}.get(f["bus"], " DOWN")
        if f["outages"]:
            can += f" (outages {f['outages']})"
    parts.append(can)
    parts.append(f"MAV rx {f['mav_rx']} err {f['mav_err']}")
    if f["failed_escs"]:
        parts.append("ESC failed " + ",".join(str(i) for i in f["failed_escs"]))
    parts.append(f"overruns {f['overruns']}" + (f" (dropped {f['dropped']})" if f.get("dropped") else ""))
    if f["recorded"] is not None:
        parts.append(f"rec {f['recorded']}")
    line = " | ".join(parts)
    if width is not None and len(line) > width:
        line = line[:max(0, width - 1)]
    return line


# --------------------------------------------------------------------------- printing
class StatusLine:
    def __init__(self, render: Callable[[int | None], str], stream: TextIO | None = None,
                 tty: bool | None = None, interval: float | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.render = render
        self.stream = stream if stream is not None else sys.stdout
        self.tty = _isatty(self.stream) if tty is None else tty
        self.interval = interval if interval is not None else (0.25 if self.tty else 10.0)
        self.clock = clock
        self._last = -math.inf
        self._shown = False
        self.lines = 0

    def maybe_show(self) -> None:
        now = self.clock()
        if now - self._last >= self.interval:
            self._last = now
            self.show()

    def show(self) -> None:
        try:
            if self.tty:
                width = shutil.get_terminal_size((120, 24)).columns - 1
                self.stream.write("\r" + self.render(width) + "\x1b[K")
                self._shown = True
            else:
                self.stream.write(self.render(None) + "\n")
            self.stream.flush()
            self.lines += 1
        except (OSError, ValueError):  # a closed stdout never stops the loop
            pass

    def clear(self) -> None:
        if self.tty and self._shown:
            try:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
            except (OSError, ValueError):
                pass

    def finish(self) -> None:
        """The final state on its own line."""
        if self.tty and self._shown:
            self.show()
            try:
                self.stream.write("\n")
                self.stream.flush()
            except (OSError, ValueError):
                pass
            self._shown = False
        elif not self.tty:
            self.show()


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


class StatusAwareHandler(logging.StreamHandler):
    """A StreamHandler that erases the in-place status line before a record and redraws it after."""

    def __init__(self, stream=None, status: StatusLine | None = None):
        super().__init__(stream)
        self.status = status

    def emit(self, record: logging.LogRecord) -> None:
        s = self.status
        if s is not None and s.tty and s._shown:
            s.clear()
            super().emit(record)
            s.show()
        else:
            super().emit(record)


# --------------------------------------------------------------------------- the log
class LoggedErrors(deque):
    """The gateway's ``errors`` deque, which also hands every new entry to a callback."""

    def __init__(self, items, maxlen, on_append: Callable[[str], None]):
        super().__init__(items, maxlen)
        self.on_append = on_append

    def append(self, x) -> None:
        super().append(x)
        try:
            self.on_append(x)
        except Exception:  # logging never stops the loop
            pass


def error_kind(text: str) -> str:
    """The rate-limiting key of an error: its text up to the first colon (``CAN send``, ...)."""
    return text.split(":", 1)[0][:48]


class EventLog:
    """Logs the gateway's transitions and (rate-limited) errors; call :meth:`check` every cycle."""

    def __init__(self, gw, logger: logging.Logger = log, interval: float = 1.0,
                 clock: Callable[[], float] = time.monotonic):
        self.gw, self.log, self.interval, self.clock = gw, logger, interval, clock
        self._last: dict[str, float] = {}
        self._suppressed: dict[str, int] = {}
        self.logged = 0
        self.suppressed_total = 0
        errs = gw.errors
        gw.errors = LoggedErrors(errs, errs.maxlen, self.on_error)
        fs = gw.failsafe
        self._seen_tr = fs.transitions[-1] if fs.transitions else None
        self._kinds = {error_kind(r) for r in fs.reasons}
        self._lifecycle = gw.lifecycle

    def on_error(self, text: str) -> None:
        key = error_kind(text)
        now = self.clock()
        if now - self._last.get(key, -math.inf) >= self.interval:
            n = self._suppressed.pop(key, 0)
            more = f" (+{n} more since the last one)" if n else ""
            self.log.warning("%s%s", text, more)
            self._last[key] = now
            self.logged += 1
        else:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            self.suppressed_total += 1

    def check(self) -> None:
        gw, fs = self.gw, self.gw.failsafe
        tr = fs.transitions
        if tr and tr[-1] is not self._seen_tr:
            new = []
            for t in reversed(tr):
                if t is self._seen_tr:
                    break
                new.append(t)
            for state, reasons in reversed(new):
                name = getattr(state, "name", str(state))
                why = "; ".join(reasons)
                if name == "FAILSAFE":
                    self.log.warning("FAILSAFE: %s (zero thrust)", why)
                elif name == "ARMED":
                    self.log.info("armed")
                else:
                    self.log.info("%s: %s", name.lower(), why)
            self._seen_tr = tr[-1]
            self._kinds = {error_kind(r) for r in fs.reasons}
        elif getattr(fs.state, "name", "") == "FAILSAFE":
            # a latched failsafe collects further reasons; log only the new kinds (not every
            # re-worded "stale input x: last received ... ago")
            new = [r for r in fs.reasons if error_kind(r) not in self._kinds]
            if new:
                self.log.warning("FAILSAFE, also: %s", "; ".join(new))
                self._kinds |= {error_kind(r) for r in new}
        if gw.lifecycle != self._lifecycle:
            self.log.debug("lifecycle %s -> %s", self._lifecycle, gw.lifecycle)
            self._lifecycle = gw.lifecycle

    def flush(self) -> None:
        """Log what was suppressed and not reported yet."""
        for key, n in sorted(self._suppressed.items()):
            self.log.warning("suppressed: %d more '%s' errors", n, key)
        self._suppressed.clear()


class OperatorView:
    """Tap: :class:`LoopMonitor` + :class:`EventLog` + :class:`StatusLine` (None when quiet)."""

    def __init__(self, gw, stream: TextIO | None = None, *, quiet: bool = False, tty: bool | None = None,
                 interval: float | None = None, recorder=None, logger: logging.Logger = log):
        self.gw = gw
        self.monitor = LoopMonitor()
        self.events = EventLog(gw, logger)
        self.recorder = recorder
        self.status = None if quiet else StatusLine(self.render, stream, tty, interval)

    def render(self, width: int | None) -> str:
        return format_status(status_fields(self.gw, self.monitor, self.recorder), width)

    def begin_cycle(self, now: float) -> None:
        self.monitor.begin_cycle(now)

    def can_rx(self, msg) -> None:  # the rest of the tap protocol: nothing to do per frame
        pass

    can_tx = can_rx

    def mav_rx(self, conn, msg) -> None:
        pass

    def end_cycle(self) -> None:
        self.monitor.end_cycle()
        try:
            self.events.check()
            if self.status is not None:
                self.status.maybe_show()
        except Exception:  # the view never stops the loop
            pass

    def finish(self) -> None:
        self.events.check()
        self.events.flush()
        if self.status is not None:
            self.status.finish()
