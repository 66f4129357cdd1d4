"""The gateway: lifecycle and the fixed-rate read -> step the FMU -> write loop.

Lifecycle (``Gateway.lifecycle``)::

    unconfigured --configure()--> inactive --activate()--> active --deactivate()--> inactive
         any state --shutdown()--> finalized

* configure(): open the CAN bus (``can.Bus(**config.can.bus_kwargs())``) and the MAVLink
  connections unless they were passed in, load and initialise the FMU, set the constant inputs.
* activate(): arm. Refused (returns the reasons) while an input is missing or stale or the FMU
  has failed. A COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM (param1 = 1) from a ground-station
  system id calls it.
* deactivate(): disarm, zero thrust in the same call. param1 = 0 from a ground station calls it.
* shutdown(): zero thrust once more, free the FMU, close what configure() opened.

``cycle(now)`` is one loop iteration: drain the CAN bus (esc.Status -> ESC watchdog) and the
MAVLink connections (ATTITUDE, LOCAL_POSITION_NED, JOINT_STATE -> inputs; COMMAND_LONG -> arming),
evaluate safety, step the FMU (armed only), shape the commands and send one RawCommand with every
ESC, plus NodeStatus and MAVLink HEARTBEAT / UVMS_CONTROLLER_STATUS at their rates. ``run()`` calls
it at ``rates.loop_hz`` on the monotonic clock. Nothing received can raise out of ``cycle``: bad
frames and messages are counted in ``stats`` and the last errors kept in ``errors``.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Sequence

import can

from . import dronecan as dc
from . import mavlink as gm
from .config import GatewayConfig
from .fmu_host import FmuError, FmuHost
from .safety import (ArmDecision, ArmingPolicy, CommandShaper, EscWatchdog, FailsafeMachine,
                     FreshnessTracker, State, nan_outputs)

UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"
MAX_FRAMES_PER_CYCLE = 2000
MAX_MESSAGES_PER_CYCLE = 500
_MAV_RESULT_ACCEPTED, _MAV_RESULT_TEMPORARILY_REJECTED = 0, 1


class LifecycleError(RuntimeError):
    pass


class Gateway:
    def __init__(self, config: GatewayConfig, bus: can.BusABC | None = None,
                 mavlinks: Sequence | None = None, dialect=None):
        """bus / mavlinks: already open (the caller closes them); None: opened by configure()."""
        self.config = config
        self.bus = bus
        self.mavlinks = list(mavlinks) if mavlinks is not None else None
        self._own_bus = bus is None
        self._own_mav = mavlinks is None
        self.dialect = dialect
        self.lifecycle = UNCONFIGURED
        self.fmu = FmuHost(config)
        self.reassembler = dc.Reassembler()
        self.freshness = FreshnessTracker({i.fmu: i.timeout for i in config.inputs})
        self.failsafe = FailsafeMachine()
        self.shaper = CommandShaper(config.esc_count, config.safety.max_command, config.safety.slew_rate)
        self.watchdog = EscWatchdog([o.esc_index for o in config.outputs], config.safety.esc_timeout)
        self.arming = ArmingPolicy(config.mavlink.system_id, config.mavlink.component_id,
                                   config.mavlink.gcs_system_ids)
        self.values: dict[str, float] = {}  # latest sensor value per FMU input
        self.outputs: dict[str, float] = {}  # latest FMU outputs
        self.commands: list[float] = [0.0] * config.esc_count  # normalised, last sent
        self.failed_escs: set[int] = set()
        self.fmu_failed: str | None = None
        self.stats = {"cycles": 0, "can_frames": 0, "can_rejected": 0, "can_errors": 0,
                      "esc_status": 0, "mav_messages": 0, "mav_errors": 0, "sensor_rejected": 0,
                      "arm_denied": 0, "overruns": 0, "fmu_steps": 0}
        self.errors: deque[str] = deque(maxlen=64)
        self._tid = {"raw": 0, "node": 0}
        self._t0: float | None = None
        self._last_node_status = -math.inf
        self._last_status = -math.inf
        self._last_now: float | None = None
        self._by_message: dict[str, list] = {}
        for i in config.inputs:
            self._by_message.setdefault(i.message, []).append(i)
        self._stop = False

    # ----------------------------------------------------------------------------- lifecycle
    def configure(self) -> None:
        if self.lifecycle != UNCONFIGURED:
            raise LifecycleError(f"configure(): expected state {UNCONFIGURED}, was {self.lifecycle}")
        opened = []
        try:
            if self.dialect is None:
                self.dialect = gm.load_dialect()
            if self.bus is None:
                self.bus = can.Bus(**self.config.can.bus_kwargs())
                opened.append(self.bus)
            if self.mavlinks is None:
                m = self.config.mavlink
                self.mavlinks = []
                for dev in m.connections:
                    conn = gm.connect(dev, self.dialect, source_system=m.system_id,
                                      source_component=m.component_id)
                    self.mavlinks.append(conn)
                    opened.append(conn)
            self.fmu.load()
        except BaseException:
            for o in opened:
                _close(o)
            if self._own_bus:
                self.bus = None
            if self._own_mav:
                self.mavlinks = None
            raise
        self.lifecycle = INACTIVE

    def activate(self, now: float | None = None) -> list[str]:
        """Arm. Returns [] when armed, else why not (the gateway stays disarmed)."""
        if self.lifecycle not in (ACTIVE, INACTIVE):
            raise LifecycleError(f"activate(): expected state {INACTIVE}, was {self.lifecycle}")
        if self.lifecycle == ACTIVE and self.failsafe.state is State.ARMED:
            return []
        now = self._clock() if now is None else now
        refused = self.failsafe.arm(self._conditions(now))
        if refused:
            return refused
        self.shaper.zero()
        self.lifecycle = ACTIVE
        return []

    def deactivate(self, why: str = "disarmed") -> None:
        """Disarm: zero thrust now (a RawCommand of zeros is sent in this call)."""
        if self.lifecycle not in (ACTIVE, INACTIVE):
            raise LifecycleError(f"deactivate(): expected state {ACTIVE}, was {self.lifecycle}")
        self.failsafe.disarm(why)
        self.lifecycle = INACTIVE
        self.commands = self.shaper.zero()
        self._send_raw_command(self.commands)

    def shutdown(self) -> None:
        if self.lifecycle == FINALIZED:
            return
        if self.lifecycle in (ACTIVE, INACTIVE):
            self.failsafe.disarm("shut down")
            self.commands = self.shaper.zero()
            self._send_raw_command(self.commands)
        self.lifecycle = FINALIZED
        self._stop = True
        self.fmu.free()
        if self._own_bus and self.bus is not None:
            _close(self.bus)
        if self._own_mav and self.mavlinks:
            for conn in self.mavlinks:
                _close(conn)

    # ----------------------------------------------------------------------------- the loop
    def run(self, cycles: int | None = None) -> None:
        """cycle() at rates.loop_hz (monotonic clock) until stop(), shutdown() or ``cycles``."""
        period = self.config.rates.period
        self._stop = False
        t_next = time.monotonic()
        n = 0
        while not self._stop and (cycles is None or n < cycles):
            now = time.monotonic()
            self.cycle(now)
            n += 1
            t_next += period
            delay = t_next - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            else:
                self.stats["overruns"] += 1
                if delay < -period:  # more than a period late: do not try to catch up
                    t_next = time.monotonic()

    def stop(self) -> None:
        self._stop = True

    def cycle(self, now: float) -> list[float]:
        """One read -> step -> write. Returns the normalised commands sent (by ESC index)."""
        if self.lifecycle not in (ACTIVE, INACTIVE):
            raise LifecycleError(f"cycle(): expected state {ACTIVE} or {INACTIVE}, was {self.lifecycle}")
        if self._t0 is None:
            self._t0 = now
        dt = self.config.rates.period
        self.stats["cycles"] += 1
        self._read_can(now)
        self._read_mavlink(now)
        self.failed_escs = self.watchdog.failed(now)
        if self.lifecycle == ACTIVE:
            self.failsafe.update(self._conditions(now))
        targets = [0.0] * self.config.esc_count
        if self.failsafe.output_allowed:
            targets = self._step_fmu(dt)
        if self.failsafe.output_allowed:
            self.commands = self.shaper.shape(targets, dt)
        else:
            self.commands = self.shaper.zero()
        self._send_raw_command(self.commands)
        self._send_periodic(now)
        self._last_now = now
        return list(self.commands)

    # ----------------------------------------------------------------------------- safety
    def _clock(self) -> float:
        return self._last_now if self._last_now is not None else time.monotonic()

    def _conditions(self, now: float) -> list[str]:
        c = self.freshness.problems(now)
        if self.fmu_failed:
            c.append(self.fmu_failed)
        return c

    def _step_fmu(self, dt: float) -> list[float]:
        targets = [0.0] * self.config.esc_count
        try:
            self.fmu.set_thrusters_enabled({o.thruster: o.esc_index not in self.failed_escs
                                            for o in self.config.outputs})
            out = self.fmu.step({k: self.values[k] for k in self.freshness.timeouts}, dt)
        except (FmuError, KeyError) as exc:
            self.fmu_failed = f"FMU error: {exc}"
            self.errors.append(self.fmu_failed)
            self.failsafe.update([self.fmu_failed])
            return targets
        self.stats["fmu_steps"] += 1
        self.outputs = out
        bad = nan_outputs(out)
        if bad:
            self.failsafe.update(bad)
            return targets
        for o in self.config.outputs:
            if o.esc_index in self.failed_escs:
                continue
            v = out[o.fmu] * o.scale
            targets[o.esc_index] = -v if o.reverse else v
        return targets

    # ----------------------------------------------------------------------------- CAN
    def _read_can(self, now: float) -> None:
        for _ in range(MAX_FRAMES_PER_CYCLE):
            try:
                msg = self.bus.recv(timeout=0.0)
            except Exception as exc:  # a bus error must not stop the loop
                self._error("can_errors", f"CAN receive: {exc!r}")
                return
            if msg is None:
                break
            self.stats["can_frames"] += 1
            try:
                res = self.reassembler.feed(msg.arbitration_id, bytes(msg.data), now) \
                    if msg.is_extended_id and not msg.is_remote_frame and not msg.is_error_frame else None
                if isinstance(res, dc.Rejected):
                    self.stats["can_rejected"] += 1
                elif isinstance(res, dc.Transfer) and res.data_type_id == dc.ESC_STATUS_ID:
                    st = res.decode()
                    if st is not None:
                        self.stats["esc_status"] += 1
                        self.watchdog.seen(st.esc_index, now)
            except Exception as exc:
                self._error("can_errors", f"CAN frame {msg!r}: {exc!r}")
        try:
            self.reassembler.expire(now)
        except Exception as exc:
            self._error("can_errors", f"CAN expire: {exc!r}")

    def _send(self, frames) -> None:
        for can_id, data in frames:
            try:
                self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=True), timeout=0.0)
            except Exception as exc:
                self._error("can_errors", f"CAN send: {exc!r}")
                return

    def _send_raw_command(self, commands: Sequence[float]) -> None:
        if self.bus is None:
            return
        cmd = [dc.commands_from_normalised(c) for c in commands]
        self._send(dc.encode_raw_command(cmd, source_node_id=self.config.can.node_id,
                                         transfer_id=self._tid["raw"]))
        self._tid["raw"] = dc.next_transfer_id(self._tid["raw"])

    # ----------------------------------------------------------------------------- MAVLink
    def _read_mavlink(self, now: float) -> None:
        for conn in self.mavlinks or ():
            for _ in range(MAX_MESSAGES_PER_CYCLE):
                try:
                    msg = conn.recv_msg()
                except Exception as exc:
                    self._error("mav_errors", f"MAVLink receive: {exc!r}")
                    break
                if msg is None:
                    break
                self.stats["mav_messages"] += 1
                try:
                    self._handle(conn, msg, now)
                except Exception as exc:
                    self._error("mav_errors", f"MAVLink {msg.get_type()}: {exc!r}")

    def _handle(self, conn, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            self._command_long(conn, msg, now)
            return
        inputs = self._by_message.get(kind)
        if not inputs:
            return
        if kind == "JOINT_STATE":
            js = gm.read_joint_state(msg)
            fields = {"position": js.position, "velocity": js.velocity, "effort": js.effort}
        else:
            fields = None
        new = {}
        for i in inputs:
            if fields is not None:
                arr = fields[i.field]
                if i.index >= len(arr):
                    self.stats["sensor_rejected"] += 1
                    continue
                raw = arr[i.index]
            else:
                raw = getattr(msg, i.field)
            v = float(raw) * i.scale + i.offset
            if not math.isfinite(v):  # a NaN never reaches the FMU; the input goes stale instead
                self.stats["sensor_rejected"] += 1
                continue
            new[i.fmu] = v
        for name, v in new.items():
            self.values[name] = v
            self.freshness.mark(name, now)

    def _command_long(self, conn, msg, now: float) -> None:
        d = self.arming.decide(msg.get_srcSystem(), msg.target_system, msg.target_component,
                               msg.command, msg.param1)
        if d is ArmDecision.IGNORE:
            return
        if d is ArmDecision.DENY:
            self.stats["arm_denied"] += 1
            self.errors.append(f"arm/disarm from system {msg.get_srcSystem()} ignored: not a ground station")
            return
        if d is ArmDecision.DISARM:
            if self.lifecycle == ACTIVE:
                self.deactivate("disarmed by system %d" % msg.get_srcSystem())
            result = _MAV_RESULT_ACCEPTED
        else:
            refused = self.activate(now)
            result = _MAV_RESULT_TEMPORARILY_REJECTED if refused else _MAV_RESULT_ACCEPTED
            if refused:
                self.errors.append("arm refused: " + "; ".join(refused))
        conn.mav.send(self.dialect.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    # ----------------------------------------------------------------------------- periodic
    def _send_periodic(self, now: float) -> None:
        r = self.config.rates
        if now - self._last_node_status >= 1.0 / r.node_status_hz - 1e-9:
            self._last_node_status = now
            st = self.failsafe.state
            health = dc.HEALTH_OK if st is State.ARMED and not self.failed_escs else \
                dc.HEALTH_WARNING if st is not State.FAILSAFE else dc.HEALTH_ERROR
            ns = dc.NodeStatus(int(now - self._t0) & 0xFFFFFFFF, health, dc.MODE_OPERATIONAL, 0,
                               {State.DISARMED: 0, State.ARMED: 1, State.FAILSAFE: 2}[st])
            if self.bus is not None:
                self._send(dc.encode_node_status(ns, source_node_id=self.config.can.node_id,
                                                 transfer_id=self._tid["node"]))
                self._tid["node"] = dc.next_transfer_id(self._tid["node"])
        if now - self._last_status >= 1.0 / r.status_hz - 1e-9:
            self._last_status = now
            for conn in self.mavlinks or ():
                try:
                    self._send_status(conn, now)
                except Exception as exc:
                    self._error("mav_errors", f"MAVLink send: {exc!r}")

    def _send_status(self, conn, now: float) -> None:
        d = self.dialect
        armed = self.failsafe.state is State.ARMED
        conn.mav.send(d.MAVLink_heartbeat_message(
            d.MAV_TYPE_SUBMARINE, d.MAV_AUTOPILOT_GENERIC,
            d.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0, 0,
            d.MAV_STATE_ACTIVE if armed else d.MAV_STATE_CRITICAL if self.failsafe.state is State.FAILSAFE
            else d.MAV_STATE_STANDBY, 3))
        n6 = lambda prefix: [float(x) for x in self.fmu.get([f"{prefix}[{k}]" for k in range(1, 7)])]
        try:
            d_hat, e = n6("d_hat"), n6("e")
            ctype = int(self.fmu.get(["controller_type"])[0]) + 1
        except Exception:
            d_hat, e, ctype = [math.nan] * 6, [math.nan] * 6, 0
        failed = 0
        for o in self.config.outputs:
            if o.esc_index in self.failed_escs:
                failed |= 1 << (o.thruster - 1)
        state = 3 if not armed else (1 if failed else 0)  # UVMS_FAILSAFE_STATE
        conn.mav.send(gm.controller_status_message(d, int((now - self._t0) * 1000) & 0xFFFFFFFF, ctype,
                                                   state, d_hat, e, failed & 0xFFFF))

    def _error(self, counter: str, text: str) -> None:
        self.stats[counter] += 1
        self.errors.append(text)

    # ----------------------------------------------------------------------------- view
    @property
    def state(self) -> State:
        return self.failsafe.state

    @property
    def reasons(self) -> list[str]:
        return list(self.failsafe.reasons)


def _close(obj) -> None:
    try:
        (obj.shutdown if hasattr(obj, "shutdown") else obj.close)()
    except Exception:
        pass
