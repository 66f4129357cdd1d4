"""Co-simulation of a scenario on the native FMUs, with fmpy as the master.

    from uvms_fmu.cosim import run
    r = run(load_scenario("exp1_heading"), "dob", fmi=2)     # a RunResult, as simulate.run's

The three FMUs (UVMSPlanner, UVMSController, UVMSPlant, built by `uvms build`) are connected at a
fixed communication step dt = the scenario's dt, in the order of uvms_fmu.simulate (a Gauss-Seidel
master, no delay added):

    at t = k dt:  events due by t -> plant.thruster_failed / controller.thruster_enabled /
                  plant.payload_mass
                  planner outputs at t (xi_d, xidot_d, xiddot_d) + plant outputs at t (eta, nu, q,
                  qdot) -> controller inputs;  controller.doStep(t, dt)
                  controller outputs (esc, tau_q) -> plant inputs;  plant.doStep(t, dt);
                  planner.doStep(t, dt)

so the run is the numpy reference's (simulate.run) with the C core doing the arithmetic.

Parameters come from the same place as the numpy run's: the scenario's presets become FMU
parameters through the FMU variable tables (uvms_fmu.fmu.variables: the plant's presets -> the
plant's and the planner's model, the nominal presets (scaled) -> the controller's model), the
scenario's gains (plus the tuned gains the caller passes) -> the controller's gains, the initial
state (eta0, q0, the trim actuator state c_act0 of simulate.trim_commands), the current
(CurrentParams -> current.*), the sensor noise, the planner's segments or end-effector goal.

What differs from the numpy reference, by design:
- (not random numbers: the plant FMU draws its current and sensor noise from xoshiro256** seeded
  from the scenario's seeds, and the reference draws from its twin, uvms_fmu.rng.PlantRNG, in the
  same order, so noisy runs match as well.)
- payload events set the plant's payload_mass (a tunable parameter of UVMSPlant) at the event's
  communication point, as the reference swaps its plant model there; at that one logged sample
  d_true is the one before the pick-up (the plant's acceleration outputs at t are those of the
  step that ended at t).
- at rest on the reference some allocated thruster forces are round-off around 0 N, where
  command_from_force jumps between the deadband edges: C and numpy may then take different
  edges (the comparison tests start slightly off the reference, see tests/test_cosim.py).
- d_true (the true lumped disturbance) is computed here after the run, from the plant's true
  state and its acceleration outputs (nudot, qddot), corrected for the joint torque of the step
  (the plant's outputs after doStep(t - dt, dt) are the dynamics with the torque of t - dt held;
  the reference's d_true uses the torque of t: + M(q)^-1 [0; tau_q(t) - tau_q(t - dt)]), with the
  controller's nominal model (uvms_fmu.truth: the C core's, cached as a shared library, or numpy's
  NominalModel without a compiler; the two agree to ~1e-12). truth=False skips it (d_true NaN):
  the loop itself never calls numpy.
"""

from __future__ import annotations

import ctypes as C
import math
import time
from pathlib import Path

import numpy as np

from .errors import UVMSError
from .fmu.slave import RawCalls
from .scenario import Scenario

MODELS = ("UVMSPlanner", "UVMSController", "UVMSPlant")
SEGMENT_KINDS = {"hold": 0, "quintic": 1, "sine": 2}


# --------------------------------------------------------------------------- parameters
def check_supported(sc: Scenario) -> None:
    """UVMSError if the scenario needs what the FMUs cannot do (a parameter change mid-run)."""
    for ev in sc.events:
        if ev.kind not in ("thruster_failure", "payload"):
            raise UVMSError(f"scenario '{sc.name}': event '{ev.kind}' is not supported by the FMU "
                            f"co-simulation")


def _table_parameters(table) -> dict:
    return {v.name: v.start for v in table.variables if v.causality == "parameter"}


def _vec_params(prefix: str, values) -> dict:
    return {f"{prefix}[{i + 1}]": float(x) for i, x in enumerate(np.asarray(values, dtype=float))}


def planner_segments(sc: Scenario, params, xi0) -> list:
    """The planner.Segment list simulate.make_planner builds (quintic deltas resolved)."""
    from .simulate import make_planner

    if sc.goal is not None:
        return []
    plan = make_planner(sc, params, xi0)
    segs = []
    for ax in plan.axes:
        segs += list(ax.quintics) + list(ax.sines)
    return segs


def scenario_tables(sc: Scenario, controller: str, gains=None) -> dict:
    """{model: FMUTable} whose start values are the scenario's (presets, gains, steps, initial
    state). Raises UVMSError for an unknown controller or presets the C core cannot hold."""
    from .fmu.variables import controller_table, planner_table, plant_table
    from .simulate import build_params

    params, nominal = build_params(sc)
    gains = gains or sc.make_gains()
    return {"UVMSPlanner": planner_table(params, h=sc.dt),
            "UVMSController": controller_table(nominal, gains, h=sc.h, controller=controller),
            "UVMSPlant": plant_table(params, dt_internal=sc.dt_plant, eta0=sc.eta0, q0=sc.q0)}


def scenario_parameters(sc: Scenario, controller: str, gains=None, tables: dict | None = None) -> dict:
    """{model: {FMU parameter name: value}}: every parameter of the three FMUs for one run of `sc`
    with `controller` (gains default to the scenario's)."""
    from .plant import PlantModel
    from .simulate import build_params, trim_commands

    params, _ = build_params(sc)
    tables = tables or scenario_tables(sc, controller, gains)
    out = {m: _table_parameters(tables[m]) for m in MODELS}
    xi0 = np.concatenate((sc.eta0, sc.q0))
    # planner: segments or the end-effector goal
    p = out["UVMSPlanner"]
    p.update(_vec_params("xi0", xi0))
    if sc.goal is not None:
        p.update({"mode": 1, "ee.goal_relative": True, "ee.t0": float(sc.goal.t0), "ee.T": float(sc.goal.T),
                  "ee.near_radius": float(sc.goal.near_radius), **_vec_params("ee.goal", sc.goal.delta)})
    else:
        segs = planner_segments(sc, params, xi0)
        if len(segs) > 16:
            raise UVMSError(f"scenario '{sc.name}': {len(segs)} trajectory segments, the planner FMU "
                            f"takes at most 16")
        p.update({"mode": 0, "n_segments": len(segs)})
        for k, s in enumerate(segs):
            q = f"segment[{k + 1}]."
            p.update({q + "axis": s.axis + 1, q + "kind": SEGMENT_KINDS[s.kind], q + "t0": float(s.t0),
                      q + "T": 0.0 if math.isinf(s.T) else float(s.T), q + "target": float(s.target),
                      q + "amplitude": float(s.amplitude), q + "omega": float(s.omega),
                      q + "phase": float(s.phase)})
    # plant: current, sensor noise, initial actuator state (trim, as simulate.run)
    p = out["UVMSPlant"]
    cur = sc.current
    if cur is not None:
        from .currents import current_ned

        p.update({"current.mean_speed": cur.mean_speed, "current.mean_alpha": cur.mean_alpha,
                  "current.mean_beta": cur.mean_beta, **_vec_params("current.mu", cur.mu),
                  **_vec_params("current.q", cur.q), "current.speed_min": cur.speed_bounds[0],
                  "current.speed_max": cur.speed_bounds[1], "current.angle_bound": cur.angle_bound,
                  "current.seed": sc.seed + 1})
        v_c = current_ned(cur.mean_speed, cur.mean_alpha, cur.mean_beta)
    else:
        p.update({"current.mean_speed": 0.0, **_vec_params("current.q", (0.0, 0.0, 0.0))})
        v_c = np.zeros(3)
    s = sc.sensors
    p.update({**_vec_params("noise.eta", s.eta), **_vec_params("noise.nu", s.nu), "noise.q": float(s.q),
              "noise.qdot": float(s.qdot), "noise.seed": sc.seed})
    p.update(_vec_params("c_act0", trim_commands(PlantModel(params), sc.eta0, sc.q0, v_c)))
    return out


# --------------------------------------------------------------------------- the FMUs
def fmu_paths(fmi: int, fmu_dir: Path | None = None) -> dict[str, Path]:
    from .fmu.build import DEFAULT_OUT

    d = Path(fmu_dir) if fmu_dir is not None else DEFAULT_OUT
    return {m: d / f"fmi{fmi}" / f"{m}.fmu" for m in MODELS}


def ensure_fmus(vehicle: str, arm: str, fmi: int = 2, fmu_dir: Path | None = None,
                build_missing: bool = True, progress=None) -> dict[str, Path]:
    """The three FMUs of FMI version `fmi` in fmu_dir (default build/fmus), built for the presets
    (vehicle, arm: names or files) if one is missing (build_missing) or older than the variable
    tables (its instantiation token differs from the table's)."""
    from fmpy import read_model_description

    from .fmu.build import build, default_tables

    if fmi not in (2, 3):
        raise UVMSError(f"--fmi: expected 2 or 3, got {fmi!r}")
    paths = fmu_paths(fmi, fmu_dir)
    want = {t.model_identifier: t.token for t in default_tables(vehicle, arm)}
    stale = []
    for m, p in paths.items():
        if not p.exists():
            stale.append(f"{p} is missing")
        elif read_model_description(str(p), validate=False).guid != want[m]:
            stale.append(f"{p} was built from other presets or an older variable table")
    if stale:
        if not build_missing:
            raise UVMSError("; ".join(stale) + f": run `uvms build --fmi {fmi} --vehicle {vehicle} "
                            f"--arm {arm}`")
        if progress:
            progress(f"building the FMI {fmi} FMUs ({stale[0]})")
        build(str(fmi), vehicle, arm, paths["UVMSPlant"].parent.parent)
    return paths


def check_interface(md, table) -> None:
    """The FMU (its modelDescription) has the table's variables at the table's value references
    (same sizes: joints, thrusters, curve points), else UVMSError."""
    have = {v.name: v for v in md.modelVariables}
    for v in table.variables:
        got = have.get(v.name)
        if got is None or got.valueReference != v.vr or got.causality != v.causality:
            raise UVMSError(f"{md.modelName}: the FMU has no variable {v.name!r} at value reference "
                            f"{v.vr}: it was built for other presets (rebuild with `uvms build`)")
        if v.variability == "constant" and int(got.start) != int(v.start):
            raise UVMSError(f"{md.modelName}: {v.name} = {got.start} in the FMU, {v.start} in the "
                            f"scenario's presets: rebuild the FMUs for these presets (`uvms build`)")


def _layout(n: int, m: int, nt: int) -> tuple[dict, int]:
    """Offsets in a row: [ee_d | xi_d xidot_d xiddot_d | eta nu q qdot | eta_true nu_true q_true
    qdot_true ee tau_q_prev nudot qddot | esc tau_q thrust d_hat]. The controller's inputs
    (ref + measurement) are contiguous, so are the plant's inputs (esc, tau_q) and its outputs (the
    accelerations last: read only for d_true, the plant FMU evaluates them only when read)."""
    sizes = [("ee_d", 3), ("xi_d", n), ("xidot_d", n), ("xiddot_d", n), ("eta", 6), ("nu", 6),
             ("q", m), ("qdot", m), ("eta_true", 6), ("nu_true", 6), ("q_true", m), ("qdot_true", m),
             ("ee", 3), ("tau_q_prev", m), ("nudot", 6), ("qddot", m), ("esc", nt), ("tau_q", m),
             ("thrust", nt), ("d_hat", n)]
    off, k = {}, 0
    for name, s in sizes:
        off[name] = (k, s)
        k += s
    return off, k


# --------------------------------------------------------------------------- the run
_CALLS = ("planner get", "plant get", "controller set", "controller doStep", "controller get",
          "plant set", "plant doStep", "planner doStep")


def _first_step_at(t_event: float, k: int, dt: float) -> int:
    """The first step k' > k whose time k' dt satisfies the Python loop's test t_event <= k' dt + 1e-12."""
    kk = max(k + 1, int(math.ceil((t_event - 1e-12) / dt)))
    while kk - 1 > k and t_event <= (kk - 1) * dt + 1e-12:
        kk -= 1
    while not t_event <= kk * dt + 1e-12:
        kk += 1
    return kk


def _native_loop(loop, fmi, rp, rc, rq, p_get, q_get, c_set, c_get, q_set, buf, le, n_log, n_steps, dt,
                 events, pending, apply_events) -> None:
    """Run the C loop from event step to event step; apply the events in Python in between, at the
    steps where the Python loop applies them (before that step's calls)."""
    from . import native

    def calls(raw):
        a = raw.addr
        return native.FmuCalls(raw.c, a["get"], a["set"], a["step"])

    def io(spec):
        addr, n, offset_bytes, *short = spec
        return native.Io(addr, n, offset_bytes // 8, short[0] if short else n)

    fp, fc, fq = calls(rp), calls(rc), calls(rq)
    ios = [io(x) for x in (p_get, q_get, c_set, c_get, q_set)]
    k_fail = C.c_long(-1)
    ptr = C.c_void_p(buf.ctypes.data)
    row_len = buf.shape[1]
    k = 0
    while k <= n_steps:
        if events or pending:
            apply_events(k * dt)
        k_next = n_steps + 1
        if events:
            k_next = min(k_next, _first_step_at(events[0].t, k, dt))
        for td, _ in pending:
            k_next = min(k_next, _first_step_at(td, k, dt))
        rc_ = loop(fmi, C.byref(fp), C.byref(fc), C.byref(fq), *(C.byref(x) for x in ios), ptr, row_len, le,
                   n_log, n_steps, k, k_next, dt, C.byref(k_fail))
        if rc_:
            call, status = rc_ & 0xFF, rc_ >> 8
            raw = (rp, rq, rc, rc, rc, rq, rq, rp)[call - 1]
            name = _CALLS[call - 1].split()[1]
            raw.check(status, f"{name} at t = {k_fail.value * dt:g} s")
            raise UVMSError(f"{_CALLS[call - 1]} at t = {k_fail.value * dt:g} s failed (status {status})")
        k = k_next


MASTERS = ("native", "python")


def run(sc: Scenario, controller: str, gains=None, duration: float | None = None, fmi: int = 2,
        fmu_dir: Path | None = None, truth: bool = True, build_missing: bool = True, progress=None,
        master: str = "native"):
    """Co-simulate `sc` with the named controller on the FMUs; returns a results.RunResult like
    simulate.run (meta['backend'] = 'fmu', meta['timing'] in seconds: setup, loop, post).

    master: "native" runs the loop's FMI calls from C (uvms_fmu/native/cosim_loop.c, compiled on
    first use; the FMUs are loaded and initialised by fmpy either way), "python" from Python through
    ctypes; both make the same calls in the same order, so their results are identical. "native"
    falls back to "python" (meta['master'] says which ran) where no C compiler is available."""
    if master not in MASTERS:
        raise UVMSError(f"master: expected one of {list(MASTERS)}, got {master!r}")
    from fmpy import read_model_description

    from .fmu.slave import Slave
    from .kinematics import J_k, wrap_angle
    from .plant import PlantModel
    from .results import RunResult
    from .simulate import _jsonable, build_params

    t_setup = time.perf_counter()
    check_supported(sc)
    gains = gains or sc.make_gains()
    params, nominal_params = build_params(sc)
    tables = scenario_tables(sc, controller, gains)
    values = scenario_parameters(sc, controller, gains, tables)
    paths = ensure_fmus(sc.vehicle.source, sc.arm.source, fmi, fmu_dir, build_missing, progress)
    for mname, p in paths.items():
        check_interface(read_model_description(str(p), validate=False), tables[mname])
    n, m, nt = params.n, params.n_joints, params.vehicle.n_thrusters
    T = sc.duration if duration is None else duration
    dt = sc.dt
    n_steps = int(round(T / dt))
    le = sc.log_every
    n_log = (n_steps + le - 1) // le
    off, width = _layout(n, m, nt)
    buf = np.zeros((n_log + 1, width))  # the last row is scratch (steps that are not logged)
    stride = buf.strides[0]
    base = buf.ctypes.data

    def names(slave, *prefixes):
        return [x for p in prefixes for x in slave.names(p)]

    slaves = {}
    try:
        slaves["UVMSPlanner"] = Slave(str(paths["UVMSPlanner"]), name="planner")
        slaves["UVMSController"] = Slave(str(paths["UVMSController"]), name="controller")
        slaves["UVMSPlant"] = Slave(str(paths["UVMSPlant"]), name="plant")
        planner, ctrl, plant = slaves["UVMSPlanner"], slaves["UVMSController"], slaves["UVMSPlant"]
        for mname, s in slaves.items():
            try:
                s.initialize(values[mname])
            except Exception as exc:
                raise UVMSError(f"{mname}: initialisation failed: {'; '.join(s.errors()) or exc}") from None
        rp, rc, rq = RawCalls(planner), RawCalls(ctrl), RawCalls(plant)
        # one get / set per FMU and step, straight into the buffer row
        # (the vr arrays are kept in `vr_arrays`: the loop passes their addresses)
        vr_arrays = []

        def vrs(raw, slave, *prefixes):
            arr, addr, count = raw.vrs(names(slave, *prefixes))
            vr_arrays.append(arr)
            return addr, count

        # ee_d only when the scenario has an end-effector goal (the planner computes it when read)
        p_names = (("ee_d",) if sc.goal is not None else ()) + ("xi_d", "xidot_d", "xiddot_d")
        p_get, p_n = vrs(rp, planner, *p_names)
        q_get, q_n = vrs(rq, plant, "eta", "nu", "q", "qdot", "eta_true", "nu_true", "q_true",
                         "qdot_true", "ee", "tau_q", *(("nudot", "qddot") if truth else ()))
        c_set, c_n = vrs(rc, ctrl, "xi_d", "xidot_d", "xiddot_d", "eta", "nu", "q", "qdot")
        c_get, c_gn = vrs(rc, ctrl, "esc", "tau_q", "thrust", "d_hat")
        q_set, q_sn = vrs(rq, plant, "esc", "tau_q")
        # on a step that is not logged (log_every > 1) only what the next call needs is read: the
        # plant's measured outputs (the first values of q_get), the controller's commands (the
        # first of c_get: what q_set sets)
        q_short = len(names(plant, "eta", "nu", "q", "qdot"))
        c_short = q_sn
        o_p, o_q, o_ci, o_co = off[p_names[0]][0] * 8, off["eta"][0] * 8, off["xi_d"][0] * 8, off["esc"][0] * 8
        events = sorted(sc.events, key=lambda e: e.t)
        failed = np.zeros(nt, dtype=bool)
        pending: list[tuple[float, int]] = []
        thr_names = [t.name for t in params.vehicle.thrusters]
        v2 = fmi == 2
        pg, pstep, pc = rp._get, rp._step, rp.c
        cg, cs, cstep, cc = rc._get, rc._set, rc._step, rc.c
        qg, qs, qstep, qc = rq._get, rq._set, rq._step, rq.c
        if not v2:
            fl3 = rc._fp + [rc._lp]
            fq3 = rq._fp + [rq._lp]
            fp3 = rp._fp + [rp._lp]
        def apply_events(t: float) -> None:
            while events and events[0].t <= t + 1e-12:
                ev = events.pop(0)
                if ev.kind == "payload":  # the plant's tunable payload_mass, from this step on
                    plant.set({"payload_mass": ev.mass})
                    continue
                failed[ev.thruster] = True
                plant.set({f"thruster_failed[{ev.thruster + 1}]": True})
                pending.append((ev.t + ev.detect_delay, ev.thruster))
            for td, i in list(pending):
                if td <= t + 1e-12:
                    ctrl.set({f"thruster_enabled[{i + 1}]": False})
                    pending.remove((td, i))

        loop = None
        used = "python"
        if master == "native":
            try:
                from . import native

                loop = native.cosim_loop()
                used = "native"
            except Exception as exc:  # no compiler, a failed build: the Python loop, said in meta
                used = f"python (native unavailable: {exc})"
        t_loop = time.perf_counter()
        if loop is not None:
            _native_loop(loop, fmi, rp, rc, rq, (p_get, p_n, o_p), (q_get, q_n, o_q, q_short), (c_set, c_n, o_ci),
                         (c_get, c_gn, o_co, c_short), (q_set, q_sn, o_co), buf, le, n_log, n_steps, dt,
                         events, pending, apply_events)
        else:
            for k in range(n_steps + 1):
                t = k * dt
                if events or pending:
                    apply_events(t)
                logged = k % le == 0
                row = base + (k // le if logged else n_log) * stride
                nq, nc = (q_n, c_gn) if logged else (q_short, c_short)
                if v2:
                    r1 = pg(pc, p_get, p_n, row + o_p)
                    r2 = qg(qc, q_get, nq, row + o_q)
                    r3 = cs(cc, c_set, c_n, row + o_ci)
                    r4 = cstep(cc, t, dt, 1)
                    r5 = cg(cc, c_get, nc, row + o_co)
                else:
                    r1 = pg(pc, p_get, p_n, row + o_p, p_n)
                    r2 = qg(qc, q_get, nq, row + o_q, nq)
                    r3 = cs(cc, c_set, c_n, row + o_ci, c_n)
                    r4 = cstep(cc, t, dt, True, *fl3)
                    r5 = cg(cc, c_get, nc, row + o_co, nc)
                if r1 | r2 | r3 | r4 | r5:
                    for raw, r, what in ((rp, r1, "get"), (rq, r2, "get"), (rc, r3, "set"), (rc, r4, "doStep"),
                                         (rc, r5, "get")):
                        raw.check(r, f"{what} at t = {t:g} s")
                if k == n_steps:
                    break
                if v2:
                    r1 = qs(qc, q_set, q_sn, row + o_co)
                    r2 = qstep(qc, t, dt, 1)
                    r3 = pstep(pc, t, dt, 1)
                else:
                    r1 = qs(qc, q_set, q_sn, row + o_co, q_sn)
                    r2 = qstep(qc, t, dt, True, *fq3)
                    r3 = pstep(pc, t, dt, True, *fp3)
                if r1 | r2 | r3:
                    for raw, r, what in ((rq, r1, "set"), (rq, r2, "doStep"), (rp, r3, "doStep")):
                        raw.check(r, f"{what} at t = {t:g} s")
        t_post = time.perf_counter()
        failed_at_end = failed.copy()
    finally:
        for s in slaves.values():
            s.free()

    # ------------------------------------------------------------------ the RunResult
    B = buf[:n_log]
    col = lambda name: B[:, off[name][0]:off[name][0] + off[name][1]]  # noqa: E731
    t_arr = np.arange(n_log) * le * dt
    xi = np.hstack((col("eta_true"), col("q_true")))
    zeta = np.hstack((col("nu_true"), col("qdot_true")))
    xidot = np.array([J_k(x[0:6], m) @ z for x, z in zip(xi, zeta)]) if n_log else np.zeros((0, n))
    e = col("xi_d") - xi
    e[:, 3:6] = wrap_angle(e[:, 3:6])
    # the commanded ESC values as the reference logs them (failed thrusters: 0 from the failure on)
    esc = col("esc").copy()
    fail_t = {}
    for ev in sc.events:
        if ev.kind == "thruster_failure":
            fail_t[ev.thruster] = min(ev.t, fail_t.get(ev.thruster, math.inf))
    for i, tf in fail_t.items():
        esc[t_arr >= tf - 1e-12, i] = 0.0
    d_true = np.full((n_log, n), np.nan)
    d_backend = None
    if truth:
        from . import truth as tr

        models = [(-math.inf, PlantModel(params))]  # the plant's model from each payload event on
        for ev in sorted((e for e in sc.events if e.kind == "payload"), key=lambda e: e.t):
            models.append((ev.t, models[-1][1].with_payload(ev.mass)))
        d_backend = tr.available()
        d_true = tr.lumped_disturbance_series(nominal_params, models, t_arr, dt, xi, xidot, zeta,
                                              np.hstack((col("nudot"), col("qddot"))), col("tau_q"),
                                              col("tau_q_prev"), col("thrust"), backend=d_backend)
    ee_d = col("ee_d").copy() if sc.goal is not None else np.full((n_log, 3), np.nan)
    t_end = time.perf_counter()
    meta = {"seed": sc.seed, "source": sc.source,
            "gains": {f: _jsonable(getattr(gains, f)) for f in gains.__dataclass_fields__},
            "dt": sc.dt, "dt_plant": sc.dt_plant, "h": sc.h, "backend": "fmu", "fmi": fmi,
            "fmus": {k: str(v) for k, v in paths.items()},
            "master": f"{used}: FMI calls from {'C' if used == 'native' else 'Python (ctypes)'} on fmpy's "
                      "instances, Gauss-Seidel: planner + plant outputs -> controller -> plant",
            "d_true": (f"from the plant FMU's nudot/qddot ({'C core' if d_backend == 'c' else 'numpy'} "
                       "NominalModel)") if truth else "not computed (nan)",
            "failed_thrusters": [thr_names[i] for i in np.flatnonzero(failed_at_end)],
            "timing": {"setup_s": t_loop - t_setup, "loop_s": t_post - t_loop, "post_s": t_end - t_post,
                       "steps": n_steps}}
    return RunResult(scenario=sc.name, controller=controller, axis_names=sc.axis_names,
                     thruster_names=thr_names, dt=dt * le, meta=meta, t=t_arr, xi=xi,
                     xi_d=col("xi_d").copy(), xidot=xidot, xidot_d=col("xidot_d").copy(), e=e,
                     thrust=col("thrust").copy(), esc=esc, tau_q=col("tau_q").copy(),
                     d_hat=col("d_hat").copy(), d_true=d_true, ee=col("ee").copy(), ee_d=ee_d)
