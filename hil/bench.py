"""The vehicle simulator: the plant FMU behind emulated DroneCAN ESCs, an emulated autopilot, arm
controller and ground station, in real time, speaking only the buses.

    uvms hil bench --config hil/bench_station.toml --out runs/bench

or ``python -m hil.bench --config ... --out ...``. One :class:`Bench` owns

* the plant FMU (``UVMSPlant``, fmpy), initialised with the scenario's parameters exactly as the
  co-simulation does (``uvms_fmu.cosim.scenario_parameters``), stepped at ``[bench] plant_dt``
  (default the scenario's dt; a divisor of it, e.g. 0.005 s, applies a command that arrived
  between two scenario steps sooner, as a real ESC would; the RK4 step shrinks with it) on the
  monotonic clock; a late process catches up (at most 20 steps per I/O iteration, never skipping
  time: the vehicle keeps moving with the last commands while the bench is late; counted in
  ``late_steps``, the worst lag in ``max_behind``); plant.csv keeps the rows on the scenario's dt grid;
* a python-can bus (any interface: ``udp_multicast`` between processes, ``virtual`` in one
  process, ``socketcan`` on vcan0) behind the fault impairments of hil/faults.py, with the ESC
  nodes of hil/esc_node.py on it;
* one pymavlink connection (``udpout`` to the gateway) shared by the autopilot, the arm
  controller and the ground station of hil/autopilot.py, each with its own system / component id.

With ``hold_until_armed`` the plant is held at its initial state (the vehicle on its stand) and
the sensors report it until the gateway's HEARTBEAT says armed; bench time t = 0 is that moment
and every fault time counts from it.

Output directory (flushed as it goes, so a crash or kill keeps what was written):

    plant.csv      one row per plant step: t, mono (monotonic clock, s), true and measured state,
                   thrust, the ESC motor commands the plant got, the joint torques, the end
                   effector, and the gateway's reported state (failsafe_state, thruster_failed,
                   armed, d_hat, e from UVMS_CONTROLLER_STATUS / HEARTBEAT, sample and hold)
    events.jsonl   one JSON object per event (start, arm / disarm, fault start / end, ESC timeouts,
                   all-zero commands, the goal, the end); each has t (bench time) and mono
    can.log        every CAN frame crossing the bench's port (candump -L, R received, T sent)
    mavlink.tlog   every MAVLink message sent and received (8-byte big-endian us time stamp + bytes)
    summary.json   counters at the end
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import struct
import sys
import time
from pathlib import Path

import numpy as np

from gateway import mavlink as gm
from uvms_fmu.errors import UVMSError

from .autopilot import ArmController, Autopilot, GroundStation
from .config import BenchConfig, load_bench_config
from .esc_node import EscBank, EscNode
from .faults import FROM_GATEWAY, TO_GATEWAY, CanImpairment, FaultSchedule

MAX_CATCH_UP = 20  # plant steps per I/O iteration when the process was late
_TS = struct.Struct(">Q")


def plant_setup(sc, plant_fmu: Path, step: float | None = None):
    """The plant FMU (a Slave) initialised for scenario sc as the co-simulation does, checked
    against its variable table. step: the bench's plant step; the RK4 step dt_internal becomes
    min(scenario dt_plant, step) so that it divides the step."""
    from fmpy import read_model_description

    from uvms_fmu.cosim import check_interface, check_supported, scenario_parameters, scenario_tables
    from uvms_fmu.fmu.slave import Slave

    check_supported(sc)
    if not Path(plant_fmu).is_file():
        raise UVMSError(f"plant FMU {plant_fmu} is missing: run `uvms build`")
    tables = scenario_tables(sc, "dob")
    check_interface(read_model_description(str(plant_fmu), validate=False), tables["UVMSPlant"])
    values = scenario_parameters(sc, "dob", tables=tables)["UVMSPlant"]
    if step is not None and step < values["dt_internal"]:
        values["dt_internal"] = float(step)
    s = Slave(str(plant_fmu), name="bench_plant")
    try:
        s.initialize(values)
    except Exception as exc:
        msgs = "; ".join(s.errors()) or str(exc)
        s.free()
        raise UVMSError(f"UVMSPlant: initialisation failed: {msgs}") from None
    return s


class Bench:
    def __init__(self, cfg: BenchConfig, out_dir: Path | None = None, bus=None, mavlink=None,
                 dialect=None, clock=time.monotonic, log=None):
        """bus / mavlink: already open (the caller closes them); None: opened from the config."""
        from uvms_fmu.scenario import load_scenario

        self.cfg = cfg
        self.clock = clock
        self.sc = load_scenario(cfg.scenario)
        self.duration = cfg.duration if cfg.duration is not None else self.sc.duration
        self.out = Path(out_dir) if out_dir is not None else cfg.record_dir
        self.bus, self.conn = bus, mavlink
        self._own_bus, self._own_conn = bus is None, mavlink is None
        self.dialect = dialect
        self.schedule = FaultSchedule(cfg.faults)
        self.log = log or (lambda text: None)
        self.plant = None
        self.events: list[dict] = []
        self.stats = {"plant_steps": 0, "late_steps": 0, "max_behind": 0.0, "can_rx": 0, "can_tx": 0, "mav_rx": 0, "mav_tx": 0,
                      "mav_errors": 0, "can_errors": 0}
        self.t_start: float | None = None  # monotonic time of bench t = 0
        self.t_boot = clock()
        self.sim_t = 0.0
        self._files = []
        self._stop = False

    # ----------------------------------------------------------------------------- setup
    def setup(self) -> None:
        import can

        cfg, sc = self.cfg, self.sc
        nt = sc.vehicle.n_thrusters
        if len(cfg.esc.node_ids) != nt:
            raise UVMSError(f"{cfg.source}: field 'esc.node_ids': expected {nt} node ids (one per thruster "
                            f"of {sc.vehicle.name}), got {len(cfg.esc.node_ids)}")
        self.dialect = self.dialect or gm.load_dialect()
        self.dt = cfg.plant_dt if cfg.plant_dt is not None else sc.dt
        ratio = sc.dt / self.dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise UVMSError(f"{cfg.source}: field 'bench.plant_dt': expected a step that divides the scenario's "
                            f"dt = {sc.dt:g} s, got {self.dt!r}")
        self.log_every = int(round(ratio))
        self.k = 0
        self.plant = plant_setup(sc, cfg.plant_fmu, self.dt)
        p = self.plant
        self.m = sc.arm.n_joints
        self.nt = nt
        self.names_out = {k: p.names(k) for k in ("eta", "nu", "q", "qdot", "eta_true", "nu_true", "q_true",
                                                  "qdot_true", "thrust", "ee")}
        self.names_in = {"esc": p.names("esc"), "tau_q": p.names("tau_q"), "failed": p.names("thruster_failed")}
        self.y = self._read_plant()
        curve = np.asarray(sc.vehicle.curve_force, float)
        self.nodes = [EscNode(i, nid, rev, cfg.esc.command_timeout, cfg.esc.status_hz, cfg.esc.node_status_hz,
                              cfg.esc.voltage, float(curve[-1]), float(-curve[0]))
                      for i, (nid, rev) in enumerate(zip(cfg.esc.node_ids, cfg.esc.reverse))]
        self.bank = EscBank(self.nodes)
        self._own_ids = set(cfg.esc.node_ids)
        self.rx_imp = CanImpairment(self.schedule, FROM_GATEWAY, seed=cfg.autopilot.seed + 1)
        self.tx_imp = CanImpairment(self.schedule, TO_GATEWAY, seed=cfg.autopilot.seed + 2)
        self.autopilot = Autopilot(self.dialect, cfg.autopilot, self.schedule)
        self.arm = ArmController(self.dialect, cfg.arm, self.schedule, self.m, seed=cfg.autopilot.seed)
        self.gcs = GroundStation(self.dialect, cfg.gcs)
        self.failed_set = [False] * nt
        self.motor = np.zeros(nt)
        self.tau = np.zeros(self.m)
        self.gw = {"armed": 0, "failsafe_state": -1, "thruster_failed": 0, "system_status": -1,
                   "d_hat": [math.nan] * 6, "e": [math.nan] * 6}
        self.ee0 = np.array(self.y["ee"])
        self.goal = None
        if sc.goal is not None:
            self.goal = (sc.goal.t0, self.ee0 + np.asarray(sc.goal.delta, float))
        if self.bus is None:
            if cfg.can.interface == "udp_multicast":
                from .netns import require_private_namespace

                require_private_namespace(f"{cfg.source}: can.interface")
            self.bus = can.Bus(**cfg.can.bus_kwargs())
        if self.conn is None:
            self.conn = gm.connect(cfg.autopilot.connection, self.dialect, source_system=cfg.autopilot.system_id,
                                   source_component=cfg.autopilot.component_id)
        if self.out is not None:
            self._open_records()
        self._active_faults: set[int] = set()
        self._timed_out = [True] * nt
        self._zero_cmd = True
        sched = "off"
        if cfg.realtime:
            from .netns import boost

            sched = boost()
        self.event("bench_ready", scenario=sc.name, duration=self.duration, ee0=self.ee0.tolist(), scheduling=sched)

    def _open_records(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        import can

        self._can_file = open(self.out / "can.log", "w")
        self._can_log = can.CanutilsLogWriter(self._can_file, channel=self.cfg.can.channel)
        self._tlog = open(self.out / "mavlink.tlog", "wb")
        self._events = open(self.out / "events.jsonl", "w")
        self._csv_file = open(self.out / "plant.csv", "w", newline="")
        self._csv = csv.writer(self._csv_file)
        m, nt = self.m, self.nt
        ax = ["x", "y", "z", "phi", "theta", "psi"]
        nu = ["u", "v", "w", "p", "q", "r"]
        joints = [j.name for j in self.sc.arm.joints]
        thr = [t.name for t in self.sc.vehicle.thrusters]
        self.columns = (["t", "mono"] + [f"eta_true_{a}" for a in ax] + [f"nu_true_{a}" for a in nu]
                        + [f"q_true_{j}" for j in joints] + [f"qdot_true_{j}" for j in joints]
                        + [f"eta_{a}" for a in ax] + [f"nu_{a}" for a in nu] + [f"q_{j}" for j in joints]
                        + [f"qdot_{j}" for j in joints] + [f"thrust_{t}" for t in thr] + [f"esc_{t}" for t in thr]
                        + [f"tau_{j}" for j in joints] + ["ee_x", "ee_y", "ee_z"]
                        + ["gw_armed", "gw_failsafe_state", "gw_thruster_failed", "gw_system_status"]
                        + [f"gw_dhat_{a}" for a in ax] + [f"gw_e_{a}" for a in ax])
        assert len(self.columns) == 2 + 6 * 4 + 4 * m + 2 * nt + m + 3 + 4 + 12
        self._csv.writerow(self.columns)
        self._files = [self._can_file, self._tlog, self._events, self._csv_file]

    # ----------------------------------------------------------------------------- records
    def event(self, what: str, **kw) -> None:
        now = self.clock()
        e = {"event": what, "t": self.bench_time(now), "mono": now, "wall": time.time(), **kw}
        self.events.append(e)
        self.log(json.dumps(e))
        if self.out is not None and hasattr(self, "_events"):
            self._events.write(json.dumps(e) + "\n")
            self._events.flush()

    def bench_time(self, now: float) -> float:
        return 0.0 if self.t_start is None else now - self.t_start

    def _rec_can(self, can_id: int, data: bytes, rx: bool, now: float) -> None:
        if self.out is None:
            return
        import can

        self._can_log.on_message_received(can.Message(timestamp=time.time(), arbitration_id=can_id, data=data,
                                                      is_extended_id=True, is_rx=rx))

    def _rec_mav(self, buf: bytes) -> None:
        if self.out is not None:
            self._tlog.write(_TS.pack(int(time.time() * 1e6)) + bytes(buf))

    def _flush(self) -> None:
        for f in self._files:
            try:
                f.flush()
            except Exception:
                pass

    # ----------------------------------------------------------------------------- plant
    def _read_plant(self) -> dict:
        p = self.plant
        return {k: np.array(p.get(v), float) for k, v in self.names_out.items()}

    def _step_plant(self, now: float) -> None:
        p, t = self.plant, self.sim_t
        states = [self.schedule.esc_state(t, n.index) for n in self.nodes]
        changes = {}
        for n, st in zip(self.nodes, states):
            f = n.plant_failed(st)
            if f != self.failed_set[n.index]:
                changes[self.names_in["failed"][n.index]] = f
                self.failed_set[n.index] = f
        if changes:
            p.set(changes)
        self.motor = np.array([n.motor_command(now, st) for n, st in zip(self.nodes, states)])
        self.tau = self.arm.torque(now)
        vals = dict(zip(self.names_in["esc"], self.motor.tolist()))
        vals.update(zip(self.names_in["tau_q"], self.tau.tolist()))
        p.set(vals)
        try:
            p.step(t, self.dt)
        except Exception as exc:
            raise UVMSError(f"UVMSPlant: doStep at t = {t:g} s failed: {'; '.join(p.errors()) or exc}") from None
        self.k += 1
        self.sim_t = self.k * self.dt
        self.y = self._read_plant()
        self.stats["plant_steps"] += 1
        if self.k % self.log_every == 0:  # rows on the scenario's grid (k dt_scenario)
            self._write_row(now)
        self._step_events()

    def _write_row(self, now: float) -> None:
        if self.out is not None:
            y, g = self.y, self.gw
            row = ([self.sim_t, now] + [*y["eta_true"], *y["nu_true"], *y["q_true"], *y["qdot_true"],
                                        *y["eta"], *y["nu"], *y["q"], *y["qdot"], *y["thrust"]]
                   + self.motor.tolist() + self.tau.tolist() + list(y["ee"])
                   + [g["armed"], g["failsafe_state"], g["thruster_failed"], g["system_status"]]
                   + list(g["d_hat"]) + list(g["e"]))
            self._csv.writerow([repr(float(v)) for v in row])

    def _step_events(self) -> None:  # ESC command timeouts and the all-zero command
        for n in self.nodes:
            if n.timed_out != self._timed_out[n.index]:
                self._timed_out[n.index] = n.timed_out
                self.event("esc_timeout" if n.timed_out else "esc_command", esc=n.index)
        zero = not np.any(self.motor != 0.0)
        if zero != self._zero_cmd:
            self._zero_cmd = zero
            self.event("motors_zero" if zero else "motors_running")

    # ----------------------------------------------------------------------------- I/O
    def _can_io(self, t: float, now: float) -> None:
        if self.schedule.bus_out(t):  # the cable is out: drain the socket, deliver nothing
            while True:
                try:
                    msg = self.bus.recv(timeout=0.0)
                except Exception:
                    break
                if msg is None:
                    break
                self.rx_imp.stats["outage"] += 1
            return
        for _ in range(2000):
            try:
                msg = self.bus.recv(timeout=0.0)
            except Exception as exc:
                self.stats["can_errors"] += 1
                self.log(f"CAN receive: {exc!r}")
                break
            if msg is None:
                break
            if msg.is_extended_id and not msg.is_error_frame and not msg.is_remote_frame:
                if (msg.arbitration_id & 0x7F) in self._own_ids and not (msg.arbitration_id & 0x80):
                    continue  # our own frame echoed by the bus (udp_multicast does)
                self.rx_imp.offer(t, now, (msg.arbitration_id, bytes(msg.data)))
        for can_id, data in self.rx_imp.due(now):
            self.stats["can_rx"] += 1
            self._rec_can(can_id, data, True, now)
            try:
                self.bank.feed(can_id, data, now)
            except Exception as exc:  # never: the reassembler does not raise on bus input
                self.stats["can_errors"] += 1
                self.log(f"CAN frame: {exc!r}")
        self.bank.expire(now)
        thrust = self.y["thrust"]
        for n in self.nodes:
            for fr in n.frames_due(now, float(thrust[n.index]), self.schedule.esc_state(t, n.index)):
                self.tx_imp.offer(t, now, fr)
        self._send_can(self.tx_imp.due(now), now)

    def _send_can(self, frames, now: float) -> None:
        import can

        for can_id, data in frames:
            try:
                self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=True, is_fd=False),
                              timeout=0.0)
                self.stats["can_tx"] += 1
                self._rec_can(can_id, data, False, now)
            except Exception as exc:
                self.stats["can_errors"] += 1
                self.log(f"CAN send: {exc!r}")

    def _send_mav(self, mav, msg) -> None:
        try:
            buf = gm.pack(mav, msg)
            self.conn.write(buf)
            self.stats["mav_tx"] += 1
            self._rec_mav(buf)
        except Exception as exc:
            self.stats["mav_errors"] += 1
            self.log(f"MAVLink send: {exc!r}")

    def _mav_io(self, t: float, now: float) -> None:
        for _ in range(500):
            try:
                msg = self.conn.recv_msg()
            except Exception as exc:
                self.stats["mav_errors"] += 1
                self.log(f"MAVLink receive: {exc!r}")
                break
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            self.stats["mav_rx"] += 1
            try:
                self._rec_mav(msg.get_msgbuf())
                self.arm.on_message(msg, now)
                change = self.gcs.on_message(msg, now)
                self._gateway_message(msg, change)
            except Exception as exc:
                self.stats["mav_errors"] += 1
                self.log(f"MAVLink {msg.get_type()}: {exc!r}")

    def _gateway_message(self, msg, change) -> None:
        g = self.gw
        if msg.get_srcSystem() != self.cfg.gcs.gateway_system_id or \
                msg.get_srcComponent() != self.cfg.gcs.gateway_component_id:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            g["armed"] = int(self.gcs.gateway_armed)
            if msg.system_status != g["system_status"]:
                g["system_status"] = msg.system_status
                self.event("gateway_status", system_status=msg.system_status, armed=g["armed"])
            if change:
                self.event(f"gateway_{change}")
                if change == "armed" and self.t_start is None:
                    self.start(self.clock())
        elif kind == "UVMS_CONTROLLER_STATUS":
            st = gm.read_controller_status(msg)
            if st.failsafe_state != g["failsafe_state"] or st.thruster_failed != g["thruster_failed"]:
                self.event("gateway_failsafe_state", failsafe_state=st.failsafe_state,
                           thruster_failed=st.thruster_failed)
            g["failsafe_state"], g["thruster_failed"] = st.failsafe_state, st.thruster_failed
            g["d_hat"], g["e"] = list(st.d_hat), list(st.e)

    def start(self, now: float) -> None:
        self.t_start = now
        self.event("plant_started")
        self._write_row(now)  # the initial state, t = 0

    def _faults(self, t: float) -> None:
        for i, f in enumerate(self.schedule.faults):
            on = f.active(t) and self.t_start is not None
            if on and i not in self._active_faults:
                self._active_faults.add(i)
                self.event("fault_start", kind=f.kind, index=i, esc=f.esc, stream=f.stream)
            elif not on and i in self._active_faults:
                self._active_faults.discard(i)
                self.event("fault_end", kind=f.kind, index=i, esc=f.esc, stream=f.stream)

    # ----------------------------------------------------------------------------- loop
    def iterate(self, now: float) -> bool:
        """One I/O iteration; False when the run is over."""
        if self.t_start is None and not self.cfg.hold_until_armed:
            self.start(now)
        t = self.bench_time(now)
        self._faults(t)
        self._mav_io(t, now)
        self._can_io(t, now)
        if self.t_start is not None:
            n = 0
            behind = int(math.floor((t + 1e-9) / self.dt)) - self.k
            if behind > 1:
                self.stats["late_steps"] += behind - 1
                self.stats["max_behind"] = max(self.stats["max_behind"], behind * self.dt)
            while self.sim_t + self.dt <= t + 1e-9 and self.sim_t < self.duration - 1e-9:
                if n == MAX_CATCH_UP:  # the rest in the next iterations: the water never pauses
                    break
                self._step_plant(now)
                n += 1
        tb = now - self.t_boot
        y = self.y
        self.autopilot.tick(t, now, tb, y["eta"], y["nu"])
        for msg in self.autopilot.due(now):
            self._send_mav(self.autopilot.mav, msg)
        js = self.arm.tick(t, tb, y["q"], y["qdot"], self.tau)
        if js is not None:
            self._send_mav(self.arm.mav, js)
        for msg in self.gcs.tick(now):
            self._send_mav(self.gcs.mav, msg)
        if self.goal is not None and not self.gcs.goal_sent and self.t_start is not None and t >= self.goal[0]:
            self._send_mav(self.gcs.mav, self.gcs.goal_message(tb, self.goal[1]))
            self.event("goal_sent", ee_goal=self.goal[1].tolist())
        self._flush()
        return not (self.t_start is not None and self.sim_t >= self.duration - 1e-9)

    def run(self) -> dict:
        period = 1.0 / self.cfg.io_hz
        t_next = self.clock()
        while not self._stop:
            now = self.clock()
            if not self.iterate(now):
                break
            t_next += period
            delay = t_next - self.clock()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                t_next = self.clock()
        return self.finish()

    def stop(self) -> None:
        self._stop = True

    def finish(self) -> dict:
        summary = {"stats": self.stats, "esc_raw_commands": self.bank.raw_commands,
                   "esc_rejected": self.bank.rejected, "rx_impairment": self.rx_imp.stats,
                   "tx_impairment": self.tx_imp.stats, "arm_commands": self.arm.commands,
                   "arm_rejected": self.arm.rejected, "gcs_arm_requests": self.gcs.arm_requests,
                   "streams": {k: s.sent for k, s in self.autopilot.streams.items()},
                   "joint_states": self.arm.stream.sent, "sim_t": self.sim_t, "t_start_mono": self.t_start}
        self.event("bench_end", sim_t=self.sim_t)
        if self.out is not None:
            (self.out / "summary.json").write_text(json.dumps(summary, indent=1))
        return summary

    def close(self) -> None:
        for f in self._files:
            try:
                f.close()
            except Exception:
                pass
        self._files = []
        if self.plant is not None:
            self.plant.free()
            self.plant = None
        if self._own_bus and self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception:
                pass
        if self._own_conn and self.conn is not None:
            try:
                self.conn.close()
            except Exception:
                pass


# --------------------------------------------------------------------------- process entry
def main(argv=None) -> int:
    import signal

    ap = argparse.ArgumentParser(prog="python -m hil.bench", description=__doc__.split("\n")[0])
    ap.add_argument("--config", required=True, type=Path, help="bench TOML file")
    ap.add_argument("--out", type=Path, default=None, help="output directory (default [bench].record_dir)")
    ap.add_argument("--duration", type=float, default=None, help="override [bench].duration (s)")
    args = ap.parse_args(argv)
    try:
        over = {"bench.duration": args.duration} if args.duration is not None else None
        cfg = load_bench_config(args.config, over)
        bench = Bench(cfg, args.out, log=lambda s: print(s, flush=True))
        signal.signal(signal.SIGTERM, lambda *_: bench.stop())
        signal.signal(signal.SIGINT, lambda *_: bench.stop())
        bench.setup()
    except UVMSError as exc:
        print(f"uvms hil bench: error: {exc}", file=sys.stderr)
        return 2
    try:
        bench.run()
    finally:
        bench.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
