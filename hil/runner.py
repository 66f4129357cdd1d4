"""One command, one scenario, end to end: `uvms hil run SCENARIO`.

    from hil.runner import run
    res = run("exp2_end_effector", out="runs/exp2")           # a dict, also in runs/exp2/result.json

What :func:`run` does (outside the namespace): writes the effective bench configuration
(``out/bench.toml``: the bench file with the scenario, the duration and extra faults applied, paths
made absolute) and starts ``python -m hil.runner --inside out`` in a new private network namespace
(hil/netns.py) and waits for it. Inside (:func:`run_inside`):

1. the gateway configuration is generated from the scenario (hil/gwconfig.py ->
   ``out/gateway.toml``), with the gateway's recording in ``out/gateway-N/`` (N = 1, 2, ... one per
   gateway process);
2. the gateway (``python -m uvms_fmu.cli gateway --config out/gateway.toml``) and the bench
   (``python -m hil.bench --config out/bench.toml --out out/bench``) start as two processes on the
   namespace's udp_multicast bus and MAVLink UDP on 127.0.0.1;
3. the runner follows the bench's events on its stdout; each ``gateway_kill`` fault SIGKILLs the
   gateway at its bench time and starts a new one ``restart_after`` later;
4. when the bench has run the scenario's duration, the gateway gets SIGTERM (it shuts down: zero
   thrust, recording closed); the runner's own events go to ``out/runner.jsonl``;
5. the bench's ``plant.csv`` becomes a RunResult (``out/hil.csv``: :func:`hil_result`), the
   co-simulation of the same scenario and controller runs on the FMUs (``out/cosim.csv``), and
   ``uvms_fmu.report.write_report`` writes both side by side into ``out/report/``;
   ``out/result.json`` holds the metrics of both, the events and the exit codes.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np

from uvms_fmu.errors import UVMSError

from .gwconfig import gateway_config, write_toml
from .netns import boost, child_env, namespace_command

REPO = Path(__file__).resolve().parent.parent
DEFAULT_BENCH = Path(__file__).resolve().parent / "bench_udp.toml"
MAVLINK_PORT = 14550  # inside the private namespace: nothing else listens there


# --------------------------------------------------------------------------- outside
def effective_bench(bench_file: Path, scenario: str | None = None, duration: float | None = None,
                    faults: list[dict] | None = None, settings: dict | None = None) -> dict:
    """The bench TOML as a dict with the overrides applied and relative paths made absolute."""
    bench_file = Path(bench_file)
    data = tomllib.loads(bench_file.read_text())
    b = data.setdefault("bench", {})
    if scenario is not None:
        b["scenario"] = scenario
    from uvms_fmu.scenario import resolve_scenario

    name = b.get("scenario", "")
    beside = bench_file.parent / name  # a scenario file named relative to the bench file
    b["scenario"] = str(beside.resolve() if name and scenario is None and beside.is_file()
                        else resolve_scenario(name).resolve())
    if "plant_fmu" in b and not Path(b["plant_fmu"]).is_absolute():
        b["plant_fmu"] = str((bench_file.parent / b["plant_fmu"]).resolve())
    b.pop("record_dir", None)
    if duration is not None:
        b["duration"] = float(duration)
    for k, v in (settings or {}).items():
        sec, key = k.split(".", 1)
        data.setdefault(sec, {})[key] = v
    if faults:
        data["fault"] = list(data.get("fault", [])) + [dict(f) for f in faults]
    return data


def run(scenario: str | None = None, out: str | Path = "runs/hil", bench: str | Path = DEFAULT_BENCH,
        controller: str = "dob", duration: float | None = None, faults: list[dict] | None = None,
        settings: dict | None = None, cosim: bool = True, report: bool = True, timeout: float | None = None,
        tuned: bool = True, fmu_dir: str | Path | None = None) -> dict:
    """Run the scenario on the bench in a private network namespace; returns out/result.json's dict.

    fmu_dir: the folder of `uvms build` (default build/fmus) for the plant, controller and planner FMUs."""
    from .config import parse_bench_config

    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    if fmu_dir is not None:
        settings = {"bench.plant_fmu": str(Path(fmu_dir).resolve() / "fmi2" / "UVMSPlant.fmu"), **(settings or {})}
    data = effective_bench(Path(bench), scenario, duration, faults, settings)
    parse_bench_config(data, str(bench), Path(bench).parent)  # fail here, with the file's name
    write_toml(data, out / "bench.toml", header=f"effective bench configuration (from {bench})")
    (out / "run.json").write_text(json.dumps({"controller": controller, "cosim": cosim, "report": report,
                                                "tuned": tuned,
                                                "fmu_dir": None if fmu_dir is None else str(Path(fmu_dir).resolve())}))
    cmd = namespace_command([sys.executable, "-m", "hil.runner", "--inside", str(out)])
    from uvms_fmu.scenario import load_scenario

    sc = load_scenario(data["bench"]["scenario"])
    limit = timeout or (float(data["bench"].get("duration", sc.duration)) + 120.0)
    with open(out / "runner.log", "w") as log:
        p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=child_env(), cwd=str(REPO))
        try:
            rc = p.wait(timeout=limit)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            raise UVMSError(f"uvms hil run: the run did not finish within {limit:g} s (log: {out / 'runner.log'})")
    res_file = out / "result.json"
    if rc != 0 or not res_file.exists():
        tail = (out / "runner.log").read_text()[-2000:]
        raise UVMSError(f"uvms hil run: the run failed (status {rc}); {out / 'runner.log'} ends with:\n{tail}")
    return json.loads(res_file.read_text())


def scenario_gains(sc, controller: str, tuned: bool = True):
    """The scenario's gains, with the tuned gains of tuned_gains.toml on top (as `uvms cosim`)."""
    from uvms_fmu.tuning import load_tuned

    return sc.make_gains(overrides=load_tuned(controller) if tuned else None)


# --------------------------------------------------------------------------- inside
class _Proc:
    def __init__(self, name: str, argv: list[str], log_path: Path, events=None):
        self.name = name
        self.log_path = log_path
        self.log = open(log_path, "w")
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE if events is not None else self.log,
                                  stderr=subprocess.STDOUT, env=child_env(), cwd=str(REPO), text=True)
        self.thread = None
        if events is not None:
            self.thread = threading.Thread(target=self._pump, args=(events,), daemon=True)
            self.thread.start()

    def _pump(self, events) -> None:
        for line in self.p.stdout:
            self.log.write(line)
            self.log.flush()
            if line.startswith("{"):
                try:
                    events(json.loads(line))
                except ValueError:
                    pass

    def close(self) -> None:
        if self.thread is not None:
            self.thread.join(timeout=5)
        self.log.close()


def _gateway_argv(cfg: Path, record: Path) -> list[str]:
    """`uvms gateway` with its recording (gateway/recording.py) in `record`, warnings-only log."""
    return [sys.executable, "-m", "uvms_fmu.cli", "gateway", "--config", str(cfg), "--record", str(record),
            "--quiet"]


def run_inside(out: Path) -> int:
    from .config import load_bench_config
    from uvms_fmu.scenario import load_scenario

    out = Path(out)
    opts = json.loads((out / "run.json").read_text())
    bcfg = load_bench_config(out / "bench.toml")
    sc = load_scenario(bcfg.scenario)
    duration = bcfg.duration if bcfg.duration is not None else sc.duration
    runner_events: list[dict] = []
    rlog = open(out / "runner.jsonl", "w")

    def revent(kind: str, **kw) -> None:
        e = {"event": kind, "mono": time.monotonic(), **kw}
        runner_events.append(e)
        rlog.write(json.dumps(e) + "\n")
        rlog.flush()
        print(json.dumps(e), flush=True)

    port = int(bcfg.autopilot.connection.rsplit(":", 1)[1]) if bcfg.autopilot.connection.startswith("udpout:") \
        else MAVLINK_PORT
    gains = scenario_gains(sc, opts["controller"], opts.get("tuned", True))
    fmu_dir = Path(opts["fmu_dir"]) if opts.get("fmu_dir") else None
    gdata = gateway_config(sc, opts["controller"], bcfg, port=port, gains=gains, fmu_dir=fmu_dir)
    gw_toml = out / "gateway.toml"

    write_toml(gdata, gw_toml, header=f"gateway configuration generated by hil/runner.py for scenario {sc.name}")

    def gateway_proc(k: int) -> _Proc:
        return _Proc(f"gateway-{k}", _gateway_argv(gw_toml, out / f"gateway-{k}"), out / f"gateway-{k}.log")
    started = threading.Event()
    bench_events: list[dict] = []
    t_start = [None]

    def on_bench(e: dict) -> None:
        bench_events.append(e)
        if e.get("event") == "plant_started":
            t_start[0] = e["mono"]
            started.set()

    gateways: list[_Proc] = []
    k = 1
    gateways.append(gateway_proc(1))
    revent("gateway_started", index=1, pid=gateways[-1].p.pid)
    bench = _Proc("bench", [sys.executable, "-m", "hil.bench", "--config", str(out / "bench.toml"),
                            "--out", str(out / "bench")], out / "bench.log", events=on_bench)
    revent("bench_started", pid=bench.p.pid)
    status = {"bench_rc": None, "gateway_rc": []}
    try:
        t_wait = time.monotonic() + 60.0
        while not started.wait(timeout=0.1):
            for proc in (gateways[0], bench):
                if proc.p.poll() is not None:
                    raise UVMSError(f"the {proc.name} process exited with status {proc.p.returncode} before "
                                    f"the gateway armed; {proc.log_path} ends with:\n{_tail(proc.log_path)}")
            if time.monotonic() > t_wait:
                raise UVMSError("the gateway did not arm within 60 s (see gateway-1.log and bench.log)")
        revent("gateway_scheduling", index=1, how=boost(gateways[0].p.pid))
        kills = sorted((f for f in bcfg.faults if f.kind == "gateway_kill"), key=lambda f: f.t)
        for f in kills:
            _sleep_until(t_start[0] + f.t, bench.p)
            if bench.p.poll() is not None:
                break
            g = gateways[-1]
            g.p.send_signal(signal.SIGKILL)
            g.p.wait()
            revent("gateway_killed", index=k, t=time.monotonic() - t_start[0], pid=g.p.pid)
            status["gateway_rc"].append(g.p.returncode)
            if f.restart_after is not None:
                _sleep_until(t_start[0] + f.t + f.restart_after, bench.p)
                k += 1
                gateways.append(gateway_proc(k))
                revent("gateway_scheduling", index=k, how=boost(gateways[-1].p.pid))
                revent("gateway_started", index=k, pid=gateways[-1].p.pid, t=time.monotonic() - t_start[0])
        status["bench_rc"] = bench.p.wait(timeout=duration + 60)
        revent("bench_exited", rc=status["bench_rc"])
    finally:
        if bench.p.poll() is None:
            bench.p.send_signal(signal.SIGTERM)
            try:
                bench.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                bench.p.kill()
        g = gateways[-1]
        if g.p.poll() is None:
            g.p.send_signal(signal.SIGTERM)  # not SIGINT: a shell starting us in the background ignores it
            try:
                g.p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                g.p.kill()
                g.p.wait()
            status["gateway_rc"].append(g.p.returncode)
            revent("gateway_stopped", index=k, rc=g.p.returncode)
        bench.close()
        for g in gateways:
            g.close()
    rlog.close()

    # ------------------------------------------------------------------ results and report
    from uvms_fmu import metrics

    hil = hil_result(out / "bench", sc, opts["controller"], out / "gateway-1", fmu_dir=fmu_dir)
    hil.to_csv(out / "hil.csv")
    runs = [hil]
    result = {"scenario": sc.name, "controller": opts["controller"], "duration": duration,
              "status": status, "runner_events": runner_events, "bench_events": bench_events,
              "hil": _finite_dict(metrics.summary(hil)), "hil_extra": hold_metrics(hil)}
    if opts.get("cosim", True):
        from uvms_fmu.cosim import run as cosim_run

        ref = cosim_run(sc, opts["controller"], gains=gains, duration=duration, truth=False,
                        build_missing=False, fmu_dir=fmu_dir)
        ref.controller = f"{opts['controller']} (co-simulation)"
        ref.to_csv(out / "cosim.csv")
        result["cosim"] = _finite_dict(metrics.summary(ref))
        result["cosim_extra"] = hold_metrics(ref)
        runs = [ref, hil]
    if opts.get("report", True):
        from uvms_fmu.report import write_report

        files = write_report(runs, out / "report", title=f"HIL bench vs co-simulation")
        result["report"] = [str(p) for p in files]
    (out / "result.json").write_text(json.dumps(result, indent=1))
    return 0 if status["bench_rc"] == 0 else 1


def _tail(path: Path, n: int = 1500) -> str:
    try:
        return Path(path).read_text()[-n:]
    except OSError:
        return "(no log)"


def _sleep_until(t_mono: float, proc) -> None:
    while True:
        d = t_mono - time.monotonic()
        if d <= 0 or proc.poll() is not None:
            return
        time.sleep(min(d, 0.01))


def _finite_dict(d: dict) -> dict:
    return {k: (float(v) if v is not None and math.isfinite(v) else None) for k, v in d.items()}


def hold_metrics(r) -> dict:
    """Largest position deviation from the reference (m) over the run and over its last quarter."""
    dev = np.linalg.norm(r.e[:, 0:3], axis=1)
    q = r.t >= r.t[-1] * 0.75
    return {"pos_err_max": float(np.nanmax(dev)), "pos_err_last_quarter_max": float(np.nanmax(dev[q])),
            "pos_err_final": float(dev[-1])}


# --------------------------------------------------------------------------- bench log -> RunResult
def read_plant_csv(path: Path) -> tuple[list[str], np.ndarray]:
    import csv

    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    body = [r for r in rows[1:] if len(r) == len(header)]  # a killed bench may leave a partial line
    return header, np.array(body, dtype=float).reshape(-1, len(header))


def tlog_entries(path: Path):
    """(time stamp in us, message bytes) of every entry of a pymavlink .tlog (MAVLink 1 and 2)."""
    data = Path(path).read_bytes()
    i, out = 0, []
    while i + 9 <= len(data):
        ts = int.from_bytes(data[i:i + 8], "big")
        magic, ln = data[i + 8], data[i + 9] if i + 9 < len(data) else 0
        if magic == 0xFD:
            size = 12 + ln + (13 if data[i + 10] & 1 else 0)
        elif magic == 0xFE:
            size = 8 + ln
        else:
            break  # not a tlog we can walk (or a partial last entry)
        if i + 8 + size > len(data):
            break
        out.append((ts, data[i + 8:i + 8 + size]))
        i += 8 + size
    return out


def message_id(frame: bytes) -> int:
    return int.from_bytes(frame[7:10], "little") if frame[0] == 0xFD else frame[5]


def goal_cycles(recording: Path, msg_id: int = 84) -> tuple[np.ndarray, np.ndarray] | None:
    """The gateway cycles from the one that received the first SET_POSITION_TARGET_LOCAL_NED (id 84)
    on, from a gateway recording (gateway/recording.py: cycles.jsonl + mavlink.tlog): (now, n)
    with now the cycle's monotonic time and n = k - k_goal the cycles run since the goal (its
    planner time is n times the loop period: a cycle the gateway skipped does not advance it).
    None without a recording or a goal in it."""
    rec = Path(recording)
    try:
        entries = tlog_entries(rec / "mavlink.tlog")
        lines = (rec / "cycles.jsonl").read_text().splitlines()
    except OSError:
        return None
    idx = next((k for k, (_, fr) in enumerate(entries) if message_id(fr) == msg_id), None)
    if idx is None:
        return None
    seen, nows, ks, k_goal = 0, [], [], None
    for line in lines:
        try:
            c = json.loads(line)
        except ValueError:
            break  # a cut last line
        seen += len(c.get("mav", []))
        if c.get("k") is None:
            continue
        if k_goal is None and seen > idx:
            k_goal = c["k"]
        if k_goal is not None:
            nows.append(float(c["now"]))
            ks.append(c["k"] - k_goal)
    if k_goal is None:
        return None
    return np.asarray(nows), np.asarray(ks, dtype=float)


def reference(sc, t: np.ndarray, goal: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
              T: float | None = None, fmu_dir: Path | None = None):
    """(xi_d, xidot_d, ee_d) at times t.

    goal None: the scenario's reference, the planner FMU with the co-simulation's parameters
    (uvms_fmu.cosim.scenario_parameters) stepped at the scenario's dt from t = 0.
    goal (tau, xi0, ee_goal): the reference the gateway's planner computed for a goal
    (gateway.fmu_host.PlannerHost: xi0 the measured task vector, the absolute goal, ee.t0 = 0,
    ee.T = T), at planner time tau[i] for sample i (NaN: before the goal: the initial set point).
    """
    from uvms_fmu.cosim import scenario_parameters

    values = scenario_parameters(sc, "dob")["UVMSPlanner"]
    t = np.asarray(t, float)
    if goal is not None:
        tau, xi0, ee_goal = goal
        values.update({f"xi0[{i + 1}]": float(x) for i, x in enumerate(xi0)})
        values.update({"mode": 1, "ee.goal_relative": False, "ee.t0": 0.0, "ee.T": float(T)})
        values.update({f"ee.goal[{i + 1}]": float(x) for i, x in enumerate(ee_goal)})
        before = ~np.isfinite(tau)
        r_hold = reference(sc, np.zeros(1), fmu_dir=fmu_dir)
        r_goal = _planner_run(values, sc, np.where(before, 0.0, tau), fmu_dir)
        return tuple(np.where(before[:, None], h, g) for h, g in zip(r_hold, r_goal))
    return _planner_run(values, sc, t, fmu_dir)


def _planner_run(values: dict, sc, t: np.ndarray, fmu_dir: Path | None):
    from uvms_fmu.cosim import fmu_paths
    from uvms_fmu.fmu.build import DEFAULT_OUT
    from uvms_fmu.fmu.slave import Slave

    s = Slave(str(fmu_paths(2, fmu_dir or DEFAULT_OUT)["UVMSPlanner"]), name="hil_reference")
    try:
        s.initialize(values)
        n_steps = int(math.ceil((t[-1] if len(t) else 0.0) / sc.dt + 1e-9))
        rows = []
        tt = []
        for k in range(n_steps + 1):
            rows.append(np.concatenate((s.vector("xi_d"), s.vector("xidot_d"), s.vector("ee_d"))))
            tt.append(k * sc.dt)
            if k < n_steps:
                s.step(k * sc.dt, sc.dt)
    finally:
        s.free()
    R = np.array(rows)
    tt = np.asarray(tt)
    R = np.column_stack([np.interp(t, tt, R[:, j]) for j in range(R.shape[1])])  # exact at k dt
    n = sc.arm.n_joints + 6
    return R[:, :n], R[:, n:2 * n], R[:, 2 * n:2 * n + 3]


def hil_result(bench_dir: Path, sc, controller: str, gateway_recording: Path | None = None,
               fmu_dir: Path | None = None):
    """The bench's plant.csv as a uvms_fmu.results.RunResult (t = 0 when the plant started).

    xi / xidot: the plant's true state; xi_d, xidot_d, ee_d: the reference the gateway followed:
    for an end-effector goal, the planner FMU started as the gateway's PlannerHost starts it, in
    the gateway cycle that received the goal (found in the gateway's recording
    ``gateway_recording``: cycles.jsonl + mavlink.tlog), from the plant's state at that time;
    without a recording, or without a goal, the scenario's reference (the co-simulation's); esc, tau_q: the
    commands the plant received over the bus (ESC motor commands after the wiring, joint torques);
    thrust: the plant's; d_hat: the gateway's UVMS_CONTROLLER_STATUS.d_hat (vehicle axes, held
    between messages; joint axes NaN); d_true: NaN (not measured on the bench).
    """
    from uvms_fmu.kinematics import J_k, wrap_angle
    from uvms_fmu.results import RunResult

    header, A = read_plant_csv(Path(bench_dir) / "plant.csv")
    col = {h: i for i, h in enumerate(header)}
    ax6 = ["x", "y", "z", "phi", "theta", "psi"]
    nu6 = ["u", "v", "w", "p", "q", "r"]
    joints = [j.name for j in sc.arm.joints]
    thr = [t.name for t in sc.vehicle.thrusters]
    g = lambda names: A[:, [col[c] for c in names]]  # noqa: E731
    t = A[:, col["t"]]
    eta = g([f"eta_true_{a}" for a in ax6])
    q = g([f"q_true_{j}" for j in joints])
    nu = g([f"nu_true_{a}" for a in nu6])
    qd = g([f"qdot_true_{j}" for j in joints])
    xi = np.hstack((eta, q))
    m = len(joints)
    xidot = np.array([J_k(x[:6], m) @ np.concatenate((a, b)) for x, a, b in zip(xi, nu, qd)])
    goal = None
    ref_note = "the scenario's reference: planner FMU with the co-simulation's parameters"
    if sc.goal is not None and gateway_recording is not None:
        cyc = goal_cycles(gateway_recording)
        if cyc is not None:
            nows, cycles = cyc
            taus = cycles * sc.dt  # the gateway's loop period is the scenario's dt (hil/gwconfig.py)
            mono = A[0, col["mono"]] + t  # when each sample was due (the plant is stepped at t)
            i = np.searchsorted(nows, mono, side="right") - 1  # the gateway's last cycle by then
            ic = np.clip(i, 0, None)
            # planner time runs on between two cycles (the continuous reference the sampled controller
            # follows, as the co-simulation's is exact at its sampling instants), and stands still
            # after one period when the gateway skipped cycles
            tau = np.where(i >= 0, taus[ic] + np.clip(mono - nows[ic], 0.0, sc.dt), np.nan)
            t_g = nows[0] - A[0, col["mono"]]
            k = int(np.clip(np.searchsorted(t, t_g), 0, len(t) - 1))
            ee_goal = np.asarray(sc.goal.delta, float) + A[0, [col["ee_x"], col["ee_y"], col["ee_z"]]]
            goal = (tau, xi[k], ee_goal)
            ref_note = (f"the gateway's planner: goal received in the gateway cycle at t = {t_g:.4f} s, xi0 = "
                        f"the plant's state then, on the gateway's planner clock (its cycles since the goal)")
    xi_d, xidot_d, ee_d = reference(sc, t, goal, sc.goal.T if sc.goal is not None else None, fmu_dir)
    if sc.goal is None:
        ee_d = np.full((len(t), 3), np.nan)
    e = xi_d - xi
    e[:, 3:6] = wrap_angle(e[:, 3:6])
    esc = g([f"esc_{n}" for n in thr])
    tau = g([f"tau_{j}" for j in joints])
    # row k holds the command applied during the step that ended at t_k: shift to the step's start
    esc = np.vstack((esc[1:], esc[-1:])) if len(esc) else esc
    tau = np.vstack((tau[1:], tau[-1:])) if len(tau) else tau
    d_hat = np.full((len(t), 6 + m), np.nan)
    d_hat[:, :6] = g([f"gw_dhat_{a}" for a in ax6])
    meta = {"backend": "hil", "uses_observer": controller == "dob", "source": sc.source,
            "bench": str(bench_dir), "d_true": "not measured on the bench (nan)",
            "reference": ref_note}
    return RunResult(scenario=sc.name, controller=f"{controller} (HIL)", axis_names=sc.axis_names,
                     thruster_names=thr, dt=sc.dt, meta=meta, t=t, xi=xi, xi_d=xi_d, xidot=xidot,
                     xidot_d=xidot_d, e=e, thrust=g([f"thrust_{n}" for n in thr]), esc=esc, tau_q=tau,
                     d_hat=d_hat, d_true=np.full((len(t), 6 + m), np.nan), ee=g(["ee_x", "ee_y", "ee_z"]),
                     ee_d=ee_d)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m hil.runner")
    ap.add_argument("--inside", type=Path, required=True, help="run directory prepared by hil.runner.run")
    args = ap.parse_args(argv)
    try:
        return run_inside(args.inside)
    except UVMSError as exc:
        print(f"uvms hil run: error: {exc}", file=sys.stderr, flush=True)
        return 2


if __name__ == "__main__":
    sys.exit(main())
