"""Closed-loop simulation of one scenario with one controller, on the numpy reference.

Per communication step dt: planner -> reference; plant state (+ seeded sensor noise) -> controller
-> ESC commands and joint torques -> plant (RK4 at dt_plant, current held per plant step) ; events
(payload change, thruster failure) take effect at their time. The true lumped disturbance is logged
at each step's start: d = M xiddot + f - tau_applied, with M, f the controller's own task-space model
and xiddot the plant's true task acceleration (see uvms_fmu.nominal.lumped_disturbance).
"""

from __future__ import annotations

import numpy as np

from . import planner as pl
from . import thrusters as thr
from .controllers import Allocator, Gains, Measurement, make_controller
from .currents import GaussMarkovCurrent
from .kinematics import J_k, J_k_dot, wrap_angle
from .nominal import NominalModel, lumped_disturbance, scaled
from .plant import Plant, PlantModel
from .preset import Environment, UVMSParams
from .results import RunResult
from .rng import PlantRNG
from .scenario import Scenario


def build_params(sc: Scenario) -> tuple[UVMSParams, UVMSParams]:
    plant = UVMSParams(sc.vehicle, sc.arm, Environment())
    nominal = UVMSParams(sc.nominal_vehicle, sc.nominal_arm, Environment())
    nominal = scaled(nominal, sc.nominal_added_mass_scale, sc.nominal_damping_scale)
    return plant, nominal


def make_planner(sc: Scenario, params: UVMSParams, xi0: np.ndarray):
    if sc.goal is not None:
        from .rigidbody import build_chain

        p0 = pl.ee_position_ned(build_chain(params), xi0)
        return pl.EndEffectorPlanner(params, xi0, p0 + sc.goal.delta, sc.goal.t0, sc.goal.T,
                                     near_radius=sc.goal.near_radius)
    segs, last = [], dict(enumerate(xi0))
    for s in sorted(sc.segments, key=lambda s: s.t0):
        if s.kind == "quintic":
            target = s.target if s.target is not None else last[s.axis] + s.delta
            last[s.axis] = target
            segs.append(pl.Segment(axis=s.axis, kind="quintic", t0=s.t0, T=s.T, target=target))
        else:
            segs.append(pl.Segment(axis=s.axis, kind=s.kind, t0=s.t0, T=s.T, amplitude=s.amplitude,
                                   omega=s.omega, phase=s.phase))
    return pl.TrajectoryPlanner(xi0, segs)


def trim_commands(model: PlantModel, eta, q, v_c_ned) -> np.ndarray:
    """ESC commands that hold the vehicle's weight, buoyancy and current drag at rest."""
    h = model.bias(eta, q, np.zeros(6), np.zeros(model.m), v_c_ned)
    f_min, f_max = thr.thrust_limits(model.params.vehicle)
    f = thr.allocate(model.B, h[0:6], f_min, f_max)
    return thr.command_from_force(model.params.vehicle, f)


def run(sc: Scenario, controller: str, gains: Gains | None = None, duration: float | None = None) -> RunResult:
    """Simulate `sc` with the named controller. `gains` default to the scenario's [gains]."""
    params, nominal_params = build_params(sc)
    gains = gains or sc.make_gains()
    model = PlantModel(params)
    nominal = NominalModel(nominal_params)
    alloc = Allocator(nominal_params.vehicle)
    ctrl = make_controller(controller, nominal, gains, alloc, sc.h)
    rng = PlantRNG(sc.seed)  # the plant FMU's generator and draw order: the FMU run is this run
    current = GaussMarkovCurrent(sc.current, seed=sc.seed + 1) if sc.current is not None else None
    v_c = current.velocity_ned() if current else np.zeros(3)

    plant = Plant(model, sc.eta0, sc.q0)
    plant.c_act = trim_commands(model, plant.eta, plant.q, v_c)
    xi0 = np.concatenate((sc.eta0, sc.q0))
    planner = make_planner(sc, params, xi0)
    T = sc.duration if duration is None else duration
    n_steps = int(round(T / sc.dt))
    n_sub = int(round(sc.dt / sc.dt_plant))
    m, nt = params.n_joints, model.B.shape[1]
    failed = np.zeros(nt, dtype=bool)
    events = sorted(sc.events, key=lambda e: e.t)
    pending_detect: list[tuple[float, int]] = []
    log = {k: [] for k in ("t", "xi", "xi_d", "xidot", "xidot_d", "e", "thrust", "esc", "tau_q",
                           "d_hat", "d_true", "ee", "ee_d")}
    noise = sc.sensors
    # without sensor noise the controller's model was evaluated at the true state: reuse it
    noiseless = not (noise.eta.any() or noise.nu.any() or noise.q or noise.qdot)
    for k in range(n_steps + 1):
        t = k * sc.dt
        # events due by now
        while events and events[0].t <= t + 1e-12:
            ev = events.pop(0)
            if ev.kind == "payload":
                model = model.with_payload(ev.mass)
                plant.model = model
            elif ev.kind == "thruster_failure":
                failed[ev.thruster] = True
                pending_detect.append((ev.t + ev.detect_delay, ev.thruster))
        for td, i in list(pending_detect):
            if td <= t + 1e-12:
                alloc.set_failed(i)
                pending_detect.remove((td, i))

        ref = planner.step(t, sc.dt)  # both planners step in time order
        meas = Measurement(plant.eta + noise.eta * rng.standard_normal(6),
                           plant.nu + noise.nu * rng.standard_normal(6),
                           plant.q + noise.q * rng.standard_normal(m),
                           plant.qd + noise.qdot * rng.standard_normal(m))
        out = ctrl.step(ref, meas, sc.dt)
        esc = np.where(failed, 0.0, out.esc)
        if k == n_steps:
            break
        # true state and its task-space acceleration at the step's start
        xi = np.concatenate((plant.eta, plant.q))
        zeta = np.concatenate((plant.nu, plant.qd))
        J = J_k(plant.eta, m)
        xidot = J @ zeta
        for j in range(n_sub):
            po = plant.step(sc.dt_plant, esc, out.tau_q, v_c)
            if j == 0:
                xiddot = J @ po.zetadot + J_k_dot(xi[0:6], zeta, m) @ zeta
            if current is not None:
                current.step(sc.dt_plant)
                v_c = current.velocity_ned()
            if failed.any():
                plant.c_act = np.where(failed, 0.0, plant.c_act)
        if k % sc.log_every == 0:
            task = ctrl.last_task if noiseless else nominal.task(xi, xidot)
            d_true = lumped_disturbance(task, xiddot, task.J_inv.T @ out.tau_b)
            e = ref.xi_d - xi
            e[3:6] = wrap_angle(e[3:6])
            log["t"].append(t)
            log["xi"].append(xi)
            log["xi_d"].append(ref.xi_d.copy())
            log["xidot"].append(xidot)
            log["xidot_d"].append(ref.xidot_d.copy())
            log["e"].append(e)
            log["thrust"].append(out.thrust)
            log["esc"].append(esc)
            log["tau_q"].append(out.tau_q)
            log["d_hat"].append(out.d_hat)
            log["d_true"].append(d_true)
            log["ee"].append(pl.ee_position_ned(model.chain, xi))
            ee_d = (pl.ee_position_ned(model.chain, ref.xi_d) if sc.goal is not None
                    else np.full(3, np.nan))
            log["ee_d"].append(ee_d)
    arr = {k: np.array(v) for k, v in log.items()}
    meta = {"seed": sc.seed, "source": sc.source, "gains": {f: _jsonable(getattr(gains, f))
                                                           for f in gains.__dataclass_fields__},
            "dt": sc.dt, "dt_plant": sc.dt_plant, "h": sc.h}
    return RunResult(scenario=sc.name, controller=controller, axis_names=sc.axis_names,
                     thruster_names=[t.name for t in params.vehicle.thrusters], dt=sc.dt * sc.log_every,
                     meta=meta, **arr)


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v
