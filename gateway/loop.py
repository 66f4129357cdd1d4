"""The gateway: lifecycle and the fixed-rate read -> step the FMU -> write loop.

Lifecycle (``Gateway.lifecycle``)::

    unconfigured --configure()--> inactive --activate()--> active --deactivate()--> inactive
         any state --shutdown()--> finalized

* configure(): open the CAN bus and the MAVLink connections unless they were passed in, load and
  initialise the FMU, set the constant inputs, read the set point, load the planner FMU
  ([planner].path), turn MAVLink 2 signing on ([mavlink.signing]).
* activate(): arm. Refused (returns the reasons) while an input is missing or stale, the ground
  station is lost (safety.gcs_timeout) or the FMU has failed. A COMMAND_LONG
  MAV_CMD_COMPONENT_ARM_DISARM (param1 = 1) from a ground-station system id calls it.
* deactivate(): disarm, zero thrust and zero joint torque in the same call. param1 = 0 from a
  ground station calls it.
* shutdown(): zero thrust once more, free the FMUs, close what configure() opened.

``cycle(now)`` is one loop iteration: drain the CAN bus (DroneCAN esc.Status or VESC STATUS -> ESC
watchdog) and the MAVLink connections (ATTITUDE, LOCAL_POSITION_NED, ODOMETRY, JOINT_STATE ->
inputs; COMMAND_LONG -> arming; SET_POSITION_TARGET_LOCAL_NED -> goals; ground-station HEARTBEAT;
signing rejects counted), evaluate safety and the output mode (RUN / HOLD / ZERO), step the FMU
(RUN or HOLD; the set point from a goal's move, the planner FMU or the hold pose), shape the
commands and send them (one RawCommand with every ESC, or one VESC frame per ESC), JOINT_COMMAND and
SET_ATTITUDE_TARGET if configured, plus NodeStatus and MAVLink HEARTBEAT / UVMS_CONTROLLER_STATUS
at their rates (docs/gateway.md). ``run()`` calls
it at ``rates.loop_hz`` on the monotonic clock. Nothing received can raise out of ``cycle``: bad
frames and messages are counted in ``stats`` and the last errors kept in ``errors``.
"""

from __future__ import annotations

import gc
import logging
import math
import os
import time
from collections import deque
from typing import Sequence

import can

from . import busio
from . import attitude as att
from . import dronecan as dc
from . import goals as gl
from . import mavlink as gm
from . import vesc
from .config import GatewayConfig
from .fmu_host import FmuError, FmuHost, PlannerHost
from .safety import (GCS_LOST, ArmDecision, ArmingPolicy, CommandShaper, EscWatchdog, FailsafeMachine,
                     FreshnessTracker, Output, State, nan_outputs, output_mode, FreezeTracker, StallDetector)

UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = "unconfigured", "inactive", "active", "finalized"
log = logging.getLogger("uvms.gateway")

MAX_FRAMES_PER_CYCLE = 2000
MAX_MESSAGES_PER_CYCLE = 500
_MAV_RESULT_ACCEPTED, _MAV_RESULT_TEMPORARILY_REJECTED = 0, 1
#: SET_ATTITUDE_TARGET.type_mask: the thrust field is not used (ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE)
ATTITUDE_TARGET_THROTTLE_IGNORE = 64
#: Messages accepted unsigned when mavlink.signing.unsigned_sensors is true
SENSOR_MESSAGE_IDS = {"ATTITUDE": 30, "LOCAL_POSITION_NED": 32, "ODOMETRY": 331, "JOINT_STATE": gm.JOINT_STATE_ID}
_MSG_COMMAND_LONG, _MSG_SET_POSITION_TARGET_LOCAL_NED = 76, 84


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
        self._jc_last: tuple[float, bool | None] = (-math.inf, None)  # last JOINT_COMMAND: time, zeros?
        self.freeze = FreezeTracker({i.fmu: i.freeze_timeout for i in config.inputs if i.freeze_timeout})
        sc = config.safety
        self.stall = StallDetector([o.esc_index for o in config.outputs], sc.stall_timeout,
                                   sc.stall_command) if sc.stall_timeout is not None else None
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
                      "can_echo": 0, "esc_status": 0, "mav_messages": 0, "mav_errors": 0, "sensor_rejected": 0,
                      "mav_outages": 0, "mav_reopens": 0, "mav_reopen_failures": 0,
                      "arm_denied": 0, "overruns": 0, "ticks_dropped": 0, "fmu_steps": 0,
                      "goals": 0, "goal_denied": 0, "goal_rejected": 0,
                      "signing_rejected_commands": 0, "signing_rejected_goals": 0, "signing_rejected_other": 0}
        # set point, goals, hold (gateway/goals.py); the set point is read from the FMU at configure()
        self.setpoint: dict[str, list[float]] = {}
        self.trajectory = None  # gl.MinJerkMove or the PlannerHost while a goal's move runs
        self.planner = PlannerHost(config) if config.planner is not None and config.planner.path else None
        self.output = Output.ZERO  # this cycle's output mode (safety.output_mode)
        self.hold_pose: list[float] | None = None  # xi_d latched at the entry into a hold
        self._setpoint_dirty = False
        self.gcs_freshness = FreshnessTracker({"gcs": config.safety.gcs_timeout}) \
            if config.safety.gcs_timeout is not None else None
        self._vesc = config.vesc if config.can.esc_protocol == "vesc" else None
        self._vesc_ids = sorted(o.esc_index for o in config.outputs)
        self.errors: deque[str] = deque(maxlen=64)
        # tap (gateway/recording.py: Recorder, Taps; gateway/status.py): begin_cycle(now), end_cycle(),
        # can_rx(msg), can_tx(msg), mav_rx(conn, msg); must not raise
        self.recorder = None
        self._tid = {"raw": 0, "node": 0}
        self._t0: float | None = None
        self._last_node_status = -math.inf
        self._last_status = -math.inf
        self._last_now: float | None = None
        self._by_message: dict[str, list] = {}
        for i in config.inputs:
            self._by_message.setdefault(i.message, []).append(i)
        self._stop = False
        # MAVLink links the gateway opened itself are reopened with backoff ([mavlink.reopen]):
        # index -> (time of the next attempt, attempts so far) while the link is down
        self._links_down: dict[int, tuple[float, int]] = {}
        self._thruster_escs = [(o.thruster, o.esc_index) for o in config.outputs]  # (k of esc[k], ESC index)
        # frames sent in the last two cycles, to recognise them when the interface loops them back
        self._echo_old: set[tuple[int, bytes]] = set()
        self._echo_new: set[tuple[int, bytes]] = set()

    # ----------------------------------------------------------------------------- lifecycle
    def configure(self) -> None:
        if self.lifecycle != UNCONFIGURED:
            raise LifecycleError(f"configure(): expected state {UNCONFIGURED}, was {self.lifecycle}")
        opened = []
        try:
            if self.dialect is None:
                self.dialect = gm.load_dialect()
            if self.bus is None:
                self.bus = busio.open_bus(self.config.can)  # reopened with backoff when it fails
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
            self.setpoint = self.fmu.setpoint()
            if self.planner is not None:
                self.planner.load(len(self.setpoint["xi_d"]))
            for conn in self.mavlinks:
                self._set_up_signing(conn)
        except BaseException:
            self.fmu.free()
            if self.planner is not None:
                self.planner.free()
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
        self.hold_pose = None
        if self.stall is not None:
            self.stall.reset()  # a stalled thruster gets another chance with every arming
        self.freeze.restart(now)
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
        self.output = Output.ZERO
        self._send_joint_command(self._clock(), Output.ZERO)
        if self.fmu_failed:  # an FMU in error cannot step again: a disarm loads it afresh
            self._reload_fmu()

    def _reload_fmu(self) -> None:
        failed = self.fmu_failed
        try:
            self.fmu.free()
            self.fmu.load()
        except Exception as exc:
            self.fmu_failed = f"{failed}; reloading the FMU failed: {exc}"
            self.errors.append(self.fmu_failed)
            return
        self.fmu_failed = None
        self.errors.append(f"FMU reloaded after: {failed}")

    def shutdown(self) -> None:
        if self.lifecycle == FINALIZED:
            return
        if self.lifecycle in (ACTIVE, INACTIVE):
            self.failsafe.disarm("shut down")
            self.commands = self.shaper.zero()
            self._send_raw_command(self.commands)
            self.output = Output.ZERO
            self._send_joint_command(self._clock(), Output.ZERO)
        self.lifecycle = FINALIZED
        self._stop = True
        self.fmu.free()
        if self.planner is not None:
            self.planner.free()
        if self._own_bus and self.bus is not None:
            _close(self.bus)
        if self._own_mav and self.mavlinks:
            for conn in self.mavlinks:
                _close(conn)

    # ----------------------------------------------------------------------------- the loop
    def run(self, cycles: int | None = None) -> None:
        """cycle() at rates.loop_hz (monotonic clock) until stop(), shutdown() or ``cycles``.

        The ticks are t0 + k / loop_hz. A cycle that ends after the next tick is an overrun
        (stats overruns): the ticks already due then run back to back, up to rates.max_catch_up
        of them beyond the next one; any more are dropped (stats ticks_dropped) and the loop goes
        on from the next tick of the same schedule. So the FMU's time keeps up with the clock
        through short stalls, and a long stall is not followed by a burst of cycles."""
        period = self.config.rates.period
        max_catch_up = self.config.rates.max_catch_up
        spin = self.config.rates.wait == "spin"
        # Everything allocated so far (modules, the FMU host, pymavlink's dialect, numpy, ...) lives
        # as long as the process: frozen out of the cyclic garbage collector, so that its full
        # collections (generation 2) scan only what the loop allocated since. Without this a full
        # collection in the loop took 17-45 ms on the development machine (benchmarks/
        # bench_gateway.py, 1 kHz with recording): a stall of that many cycles.
        gc.collect()
        gc.freeze()
        clock = time.monotonic
        yield_cpu = getattr(os, "sched_yield", lambda: None)
        self._stop = False
        t_next = clock()
        n = 0
        while not self._stop and (cycles is None or n < cycles):
            now = clock()
            self.cycle(now)
            n += 1
            t_next += period
            delay = t_next - clock()
            if delay > 0:
                if spin:  # rates.wait = "spin": the core never idles (see docs/gateway.md); other
                    while clock() < t_next:  # runnable tasks get it meanwhile (sched_yield)
                        yield_cpu()
                else:
                    time.sleep(delay)
            else:
                self.stats["overruns"] += 1
                behind = int(-delay / period)  # ticks missed after the one due now
                if behind > max_catch_up:
                    t_next += (behind - max_catch_up) * period
                    self.stats["ticks_dropped"] += behind - max_catch_up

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
        if self.recorder is not None:
            self.recorder.begin_cycle(now)
        self._read_can(now)
        self._read_mavlink(now)
        self.failed_escs = self.watchdog.failed(now)
        if self.stall is not None:
            self.failed_escs |= self.stall.stalled(now)
        if self.lifecycle == ACTIVE:
            self.failsafe.update(self._conditions(now))
        targets = [0.0] * self.config.esc_count
        if self._output_mode() is not Output.ZERO:
            targets = self._step_fmu(dt)
        self.output = self._output_mode()  # again: the step may have failed (NaN, FMU error)
        if self.output is not Output.ZERO:
            self.commands = self.shaper.shape(targets, dt)
        else:
            self.commands = self.shaper.zero()
        self._send_raw_command(self.commands)
        self._send_joint_command(now, self.output)
        self._send_attitude_target(now, self.output)
        self._send_periodic(now)
        self._last_now = now
        if self.recorder is not None:
            self.recorder.end_cycle()
        return list(self.commands)

    # ----------------------------------------------------------------------------- safety
    def _clock(self) -> float:
        return self._last_now if self._last_now is not None else time.monotonic()

    def _conditions(self, now: float) -> list[str]:
        c = self.freshness.problems(now)
        if self.lifecycle == ACTIVE:  # frozen inputs matter while armed (see activate())
            c += self.freeze.problems(now)
        if self.fmu_failed:
            c.append(self.fmu_failed)
        if self.gcs_freshness is not None and self.gcs_freshness.problems(now):
            ids = sorted(self.config.mavlink.gcs_system_ids)
            c.append(f"{GCS_LOST}: no HEARTBEAT from system ids {ids} within "
                     f"{self.config.safety.gcs_timeout:g} s")
        return c

    def _output_mode(self) -> Output:
        """RUN / HOLD / ZERO (safety.output_mode); latches the hold pose on the entry into a hold."""
        mode = output_mode(self.failsafe.state, self.failsafe.reasons, self.config.safety.failsafe_action)
        if mode is Output.HOLD and self.hold_pose is None:
            self._latch_hold()
        return mode

    def _measured_axes(self) -> dict[int, float]:
        """Task axis (1-based) -> the latest measurement, for the axes fed by a sensor (eta[k], q[j])."""
        out = {}
        for k in range(1, 7):
            v = self.values.get(f"eta[{k}]")
            if v is not None:
                out[k] = v
        for j in range(1, len(self.setpoint.get("xi_d", ())) - 5):
            v = self.values.get(f"q[{j}]")
            if v is not None:
                out[6 + j] = v
        return out

    def _latch_hold(self) -> None:
        xi_d = self.setpoint["xi_d"]
        self.hold_pose = gl.hold_setpoint(xi_d, self._measured_axes())
        n = len(xi_d)
        self.setpoint = {"xi_d": list(self.hold_pose), "xidot_d": [0.0] * n, "xiddot_d": [0.0] * n}
        self.trajectory = None
        self._setpoint_dirty = True
        self.errors.append("failsafe hold: holding " + ", ".join(f"{x:.3f}" for x in self.hold_pose))

    def _setpoint_inputs(self) -> dict[str, float]:
        """The set point to write this step (empty when it has not changed since the last one)."""
        tr = self.trajectory
        if tr is not None:
            xi, xd, xdd = tr.sample()
            self.setpoint = {"xi_d": xi, "xidot_d": xd, "xiddot_d": xdd}
            self._setpoint_dirty = True
        if not self._setpoint_dirty:
            return {}
        out = {}
        for p, names in self.fmu.setpoint_names.items():
            out.update(zip(names, self.setpoint[p]))
        return out

    def _step_fmu(self, dt: float) -> list[float]:
        targets = [0.0] * self.config.esc_count
        try:
            failed = self.failed_escs
            self.fmu.set_thrusters_enabled({k: esc not in failed for k, esc in self._thruster_escs})
            inputs = {k: self.values[k] for k in self.freshness.timeouts}
            inputs.update(self._setpoint_inputs())
            out = self.fmu.step(inputs, dt)
            self._setpoint_dirty = False
            if self.trajectory is not None:
                self.trajectory.advance(dt)  # after its end a move keeps giving its target, at rest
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
        old, new = self._echo_old, self._echo_new  # sent two cycles ago, sent last cycle
        self._echo_old, self._echo_new = new, set()  # this cycle's frames go to a new set
        for _ in range(MAX_FRAMES_PER_CYCLE):
            try:
                msg = self.bus.recv(timeout=0.0)
            except Exception as exc:  # a bus error must not stop the loop
                self._error("can_errors", f"CAN receive: {exc!r}")
                return
            if msg is None:
                break
            self.stats["can_frames"] += 1
            if self.recorder is not None:
                self.recorder.can_rx(msg)
            try:
                if self._vesc is not None:
                    self._read_vesc(msg, now)
                    continue
                data = bytes(msg.data)
                key = (msg.arbitration_id, data)
                if key in new or key in old:
                    # a frame we sent in the last two cycles, looped back by the interface (python-can's
                    # udp_multicast hands every sender its own frames): nothing to reassemble
                    new.discard(key)
                    old.discard(key)
                    self.stats["can_echo"] += 1
                    continue
                res = self.reassembler.feed(msg.arbitration_id, data, now) \
                    if msg.is_extended_id and not msg.is_remote_frame and not msg.is_error_frame else None
                if isinstance(res, dc.Rejected):
                    self.stats["can_rejected"] += 1
                elif isinstance(res, dc.Transfer) and res.data_type_id == dc.ESC_STATUS_ID:
                    st = res.decode()
                    if st is not None:
                        self.stats["esc_status"] += 1
                        self.watchdog.seen(st.esc_index, now)
                        self._stall_report(st.esc_index, st.rpm, now)
            except Exception as exc:
                self._error("can_errors", f"CAN frame {msg!r}: {exc!r}")
        try:
            self.reassembler.expire(now)
        except Exception as exc:
            self._error("can_errors", f"CAN expire: {exc!r}")

    def _send(self, frames) -> None:
        for can_id, data in frames:
            try:
                m = can.Message(arbitration_id=can_id, data=data, is_extended_id=True)
                self.bus.send(m, timeout=0.0)
                self._echo_new.add((can_id, bytes(data)))
                if self.recorder is not None:
                    self.recorder.can_tx(m)
            except Exception as exc:
                self._error("can_errors", f"CAN send: {exc!r}")
                return

    def _stall_report(self, esc_index: int, rpm: float, now: float) -> None:
        if self.stall is not None and 0 <= esc_index < len(self.commands):
            self.stall.update(esc_index, rpm, self.commands[esc_index], now)

    def _read_vesc(self, msg, now: float) -> None:
        """can.esc_protocol = "vesc": STATUS (command 9) refreshes the watchdog of its controller id;
        a STATUS of the wrong length is counted as rejected; other VESC traffic is ignored."""
        if not msg.is_extended_id or msg.is_remote_frame or msg.is_error_frame:
            return
        st = vesc.decode(msg.arbitration_id, bytes(msg.data))
        if isinstance(st, vesc.Status):
            self.stats["esc_status"] += 1
            self.watchdog.seen(st.controller_id, now)
            self._stall_report(st.controller_id, st.erpm, now)
        elif st is None and (msg.arbitration_id >> 8) == vesc.STATUS and msg.arbitration_id <= 0xFFFF:
            self.stats["can_rejected"] += 1

    def _send_raw_command(self, commands: Sequence[float]) -> None:
        """This cycle's ESC commands: one DroneCAN RawCommand transfer, or (can.esc_protocol = "vesc")
        one SET_RPM / SET_CURRENT frame per mapped VESC controller id."""
        if self.bus is None:
            return
        if self._vesc is not None:
            v = self._vesc
            self._send(vesc.encode_commands(((i, commands[i]) for i in self._vesc_ids), v.command,
                                            v.max_erpm, v.max_current))
            return
        cmd = [dc.commands_from_normalised(c) for c in commands]
        self._send(dc.encode_raw_command(cmd, source_node_id=self.config.can.node_id,
                                         transfer_id=self._tid["raw"]))
        self._tid["raw"] = dc.next_transfer_id(self._tid["raw"])

    # ----------------------------------------------------------------------------- MAVLink
    def _read_mavlink(self, now: float) -> None:
        for i, conn in enumerate(self.mavlinks or ()):
            if i in self._links_down:
                self._reopen_mavlink(i, now)
                continue
            msgs, exc = gm.receive(conn, MAX_MESSAGES_PER_CYCLE)
            if exc is not None:
                self._error("mav_errors", f"MAVLink receive: {exc!r}")
                self._mavlink_down(i, exc, now)
            self.stats["mav_messages"] += len(msgs)
            for msg in msgs:
                if self.recorder is not None:
                    self.recorder.mav_rx(conn, msg)
                try:
                    self._handle(conn, msg, now)
                except Exception as exc:
                    self._error("mav_errors", f"MAVLink {msg.get_type()}: {exc!r}")

    def _set_up_signing(self, conn) -> None:
        """mavlink.signing on one connection (nothing when signing is off)."""
        sg = self.config.mavlink.signing
        if sg is not None:
            allowed = SENSOR_MESSAGE_IDS.values() if sg.unsigned_sensors else ()
            gm.enable_signing(conn.mav, sg.key, link_id=sg.link_id, allow_unsigned=allowed)

    def _up_links(self):
        """The MAVLink connections that are up (not closed, waiting for a reopen)."""
        for i, conn in enumerate(self.mavlinks or ()):
            if i not in self._links_down:
                yield conn

    def _mavlink_down(self, i: int, exc: BaseException, now: float) -> None:
        """A link whose receive failed: when the gateway opened it (from mavlink.connections) and
        [mavlink.reopen] is enabled, close it and reopen it with backoff; otherwise (a link handed
        in by the caller) the error is only counted, as every failure of it will be."""
        cfg = self.config.mavlink.reopen
        if not self._own_mav or not cfg.enabled:
            return
        dev = self.config.mavlink.connections[i]
        _close(self.mavlinks[i])
        self.stats["mav_outages"] += 1
        self._links_down[i] = (now + busio.backoff_delay(cfg, 0), 0)
        msg = f"MAVLink {dev}: down ({exc!r}); reopening in {busio.backoff_delay(cfg, 0):.3f} s"
        self.errors.append(msg)
        log.warning(msg)

    def _reopen_mavlink(self, i: int, now: float) -> None:
        at, attempt = self._links_down[i]
        if now < at:
            return
        m, cfg = self.config.mavlink, self.config.mavlink.reopen
        dev = m.connections[i]
        conn = None
        try:
            conn = gm.connect(dev, self.dialect, source_system=m.system_id, source_component=m.component_id)
            self._set_up_signing(conn)
        except Exception as exc:
            if conn is not None:
                _close(conn)
            self.stats["mav_reopen_failures"] += 1
            self._links_down[i] = (now + busio.backoff_delay(cfg, attempt + 1), attempt + 1)
            log.info("MAVLink %s: reopen attempt %d failed (%r)", dev, attempt + 1, exc)
            return
        self.mavlinks[i] = conn
        del self._links_down[i]
        self.stats["mav_reopens"] += 1
        for tap in getattr(self.recorder, "taps", (self.recorder,)):
            hook = getattr(tap, "attach_connection", None)
            if hook is not None:
                hook(conn, i)
        msg = f"MAVLink {dev}: reopened ({attempt + 1} attempt{'s' if attempt else ''})"
        self.errors.append(msg)
        log.warning(msg)

    def _handle(self, conn, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            self._command_long(conn, msg, now)
            return
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            self._goal(msg)
            return
        if kind == "HEARTBEAT":
            if self.gcs_freshness is not None and msg.get_srcSystem() in self.config.mavlink.gcs_system_ids:
                self.gcs_freshness.mark("gcs", now)
            return
        if kind == "BAD_DATA":
            self._bad_data(msg)
            return
        inputs = self._by_message.get(kind)
        if not inputs:
            return
        fields = odo = None
        if kind == "JOINT_STATE":
            js = gm.read_joint_state(msg)
            fields = {"position": js.position, "velocity": js.velocity, "effort": js.effort}
        elif kind == "ODOMETRY":
            odo = gm.odometry_values(msg)
        new = {}
        for i in inputs:
            if fields is not None:
                arr = fields[i.field]
                if i.index >= len(arr):
                    self.stats["sensor_rejected"] += 1
                    continue
                raw = arr[i.index]
            elif odo is not None:
                raw = odo.get((i.field, i.index))
                if raw is None:  # not in a usable frame (gm.odometry_values)
                    self.stats["sensor_rejected"] += 1
                    continue
            else:
                raw = getattr(msg, i.field)
            v = float(raw) * i.scale + i.offset
            if not (i.lo <= v <= i.hi):  # a NaN or an implausible value (inputs[].range) never reaches
                self.stats["sensor_rejected"] += 1  # the FMU; the input goes stale instead
                continue
            new[i.fmu] = v
        for name, v in new.items():
            self.values[name] = v
            self.freshness.mark(name, now)
            self.freeze.update(name, v, now)

    def _bad_data(self, msg) -> None:
        """Count what MAVLink 2 signing rejected (pymavlink hands it over as BAD_DATA)."""
        if self.config.mavlink.signing is None or "signature" not in str(getattr(msg, "reason", "")):
            return
        msg_id = gm.frame_message_id(bytes(msg.data))
        key = {_MSG_COMMAND_LONG: "signing_rejected_commands",
               _MSG_SET_POSITION_TARGET_LOCAL_NED: "signing_rejected_goals"}.get(msg_id, "signing_rejected_other")
        src = gm.frame_source(bytes(msg.data))
        self._error(key, f"MAVLink message {msg_id} from system {src[0] if src else '?'} rejected: "
                         f"unsigned or wrongly signed")

    def _goal(self, msg) -> None:
        m = self.config.mavlink
        if msg.target_system != m.system_id or msg.target_component not in (0, m.component_id):
            return  # not for us
        src = msg.get_srcSystem()
        if src not in m.gcs_system_ids:
            self._error("goal_denied", f"goal from system {src} ignored: not a ground station")
            return
        pc = self.config.planner
        why = None
        if pc is None:
            why = "no [planner] configured"
        elif self.failsafe.state is State.FAILSAFE:
            why = "in failsafe (" + "; ".join(self.failsafe.reasons) + ")"
        else:
            try:
                goal = gl.goal_from_target(msg.coordinate_frame, msg.type_mask, msg.x, msg.y, msg.z, msg.yaw,
                                           pc.mode)
            except gl.GoalError as exc:
                why = str(exc)
        if why is not None:
            self._error("goal_rejected", f"goal from system {src} rejected: {why}")
            return
        xi_d = self.setpoint["xi_d"]
        try:
            if pc.mode == "vehicle":
                targets = gl.vehicle_targets(goal, xi_d)
                if self.planner is not None:
                    self.planner.start(xi_d, targets=targets)
                    self.trajectory = self.planner
                elif isinstance(self.trajectory, gl.MinJerkMove):  # a move runs: blend the new goal in
                    self.trajectory.retarget(targets, pc.duration)
                else:
                    self.trajectory = gl.MinJerkMove(xi_d, targets, pc.duration)
            else:
                xi0 = list(xi_d)
                for axis, v in self._measured_axes().items():
                    xi0[axis - 1] = v
                self.planner.start(xi0, ee_goal=(goal.x, goal.y, goal.z))
                self.trajectory = self.planner
        except FmuError as exc:
            self.trajectory = None
            self.fmu_failed = f"FMU error: {exc}"
            self._error("goal_rejected", f"goal from system {src} rejected: {exc}")
            return
        self.stats["goals"] += 1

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

    # ----------------------------------------------------------------------------- per cycle
    def _time_boot_ms(self, now: float) -> int:
        return int((now - (self._t0 if self._t0 is not None else now)) * 1000) & 0xFFFFFFFF

    def _mav_send_all(self, msg) -> None:
        for conn in self._up_links():
            try:
                conn.mav.send(msg)
            except Exception as exc:
                self._error("mav_errors", f"MAVLink send {msg.get_type()}: {exc!r}")

    def _send_joint_command(self, now: float, mode: Output) -> None:
        """JOINT_COMMAND (torque mode) with the FMU's joint torques; zeros unless RUN or HOLD."""
        jc = self.config.joint_command
        if jc is None or not self.mavlinks:
            return
        if jc.rate_hz is not None:  # at its own rate, except that zeros go out at once
            last, last_zero = self._jc_last
            zero = mode is Output.ZERO
            if not (zero and last_zero is False) and now - last < 1.0 / jc.rate_hz - 1e-9:
                return
            self._jc_last = (now, zero)
        if mode is Output.ZERO:
            values = [0.0] * len(jc.outputs)
        else:
            values = [float(self.outputs[n]) for n in jc.outputs]
        self._mav_send_all(gm.joint_command_message(self.dialect, self._time_boot_ms(now), jc.target_system,
                                                    jc.target_component, gm.MODE_TORQUE, values))

    def _send_attitude_target(self, now: float, mode: Output) -> None:
        """SET_ATTITUDE_TARGET of the set point this cycle (RUN or HOLD only): q of xi_d[4..6],
        body rates T^-1 xidot_d[4..6]; thrust not used (type_mask THROTTLE_IGNORE, thrust 0)."""
        at = self.config.attitude_target
        if at is None or mode is Output.ZERO or not self.mavlinks:
            return
        xi, xd = self.setpoint["xi_d"], self.setpoint["xidot_d"]
        phi, theta, psi = xi[3], xi[4], xi[5]
        q = att.quaternion_from_euler(phi, theta, psi)
        p, qq, r = att.body_rates_from_euler_rates(phi, theta, xd[3], xd[4], xd[5])
        self._mav_send_all(self.dialect.MAVLink_set_attitude_target_message(
            self._time_boot_ms(now), at.target_system, at.target_component, ATTITUDE_TARGET_THROTTLE_IGNORE,
            list(q), p, qq, r, 0.0))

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
            if self.bus is not None and self._vesc is None:  # no DroneCAN traffic on a VESC bus
                self._send(dc.encode_node_status(ns, source_node_id=self.config.can.node_id,
                                                 transfer_id=self._tid["node"]))
                self._tid["node"] = dc.next_transfer_id(self._tid["node"])
        if now - self._last_status >= 1.0 / r.status_hz - 1e-9:
            self._last_status = now
            for conn in self._up_links():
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
        # UVMS_FAILSAFE_STATE: NONE 0, DEGRADED 1, HOLD 2, OUTPUTS_ZERO 3
        state = 2 if self.output is Output.HOLD else 3 if not armed else (1 if failed else 0)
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
