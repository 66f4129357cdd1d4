"""The C core (fmus/core) against the numpy reference (uvms_fmu), its oracle.

The library is compiled once per session (uvms_fmu.cparams.build_test_library) with the core's
warning flags. Tolerances: rigid-body algorithms 1e-12 absolute; everything else 1e-9 relative to
max(1, |value|). The largest errors measured are collected in MAX_ERR and printed by the last test
(pytest -s -k report).
"""

from __future__ import annotations

import ctypes as C
import math
import subprocess
from dataclasses import replace

import numpy as np
import pytest

from uvms_fmu import cparams as cp
from uvms_fmu import thrusters as thr
from uvms_fmu.controllers import Allocator, Gains, Measurement, Reference, make_controller
from uvms_fmu.currents import current_ned, gauss_markov_std, gauss_markov_step
from uvms_fmu.nominal import NominalModel
from uvms_fmu.plant import Plant, PlantModel, PlantSwitches
from uvms_fmu.preset import load_uvms
from uvms_fmu.rigidbody import build_chain, crba, end_effector_pose, rnea


def with_general_link_inertias(params, seed: int = 5):
    """params with every link's rotational inertia replaced by a random positive definite one with
    three distinct principal moments about arbitrary axes (the preset links are axially symmetric,
    which the C core's rotated-inertia form stores with one rank-one term: this takes the two-term
    path, uvms_plant_consts rn = 2)."""
    rng = np.random.default_rng(seed)
    joints = []
    for j in params.arm.joints:
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        ev = np.sort(np.trace(j.link.inertia) / 3 * rng.uniform(0.4, 1.6, 3))
        ev[2] = min(ev[2], 0.95 * (ev[0] + ev[1]))  # a physical inertia: triangle inequality
        inertia = Q @ np.diag(ev) @ Q.T
        joints.append(replace(j, link=replace(j.link, inertia=0.5 * (inertia + inertia.T))))
    return replace(params, arm=replace(params.arm, joints=type(params.arm.joints)(joints)))


def with_first_joints(params, k: int):
    """params with the arm cut to its first k joints (an odd k: the plant evaluates links in pairs,
    plant.c link_wrench2, and pairs the last one of an odd chain with a zero link)."""
    arm = params.arm
    return replace(params, arm=replace(arm, joints=type(arm.joints)(arm.joints[:k]), home=arm.home[:k],
                                       wrist_twist=min(arm.wrist_twist, k - 1)))


PRESETS = {"alpha5": load_uvms(), "bravo7_like": load_uvms(arm="bravo7_like"),
           "alpha5_general_inertia": with_general_link_inertias(load_uvms()),
           "alpha5_three_joints": with_first_joints(load_uvms(), 3)}
N_STATES = 20
REL = 1e-9
ABS_RB = 1e-12
MAX_ERR: dict[str, float] = {}


def record(name: str, err: float) -> float:
    MAX_ERR[name] = max(MAX_ERR.get(name, 0.0), float(err))
    return err


def rel_err(c, ref) -> float:
    c, ref = np.asarray(c, float), np.asarray(ref, float)
    assert c.shape == ref.shape, (c.shape, ref.shape)
    if c.size == 0:
        return 0.0
    return float(np.max(np.abs(c - ref) / np.maximum(1.0, np.abs(ref))))


def assert_rel(name: str, c, ref, tol: float = REL) -> None:
    err = record(name, rel_err(c, ref))
    assert err <= tol, f"{name}: relative error {err:.3e} > {tol:g}\nC     {np.asarray(c)}\nnumpy {np.asarray(ref)}"


def assert_abs(name: str, c, ref, tol: float = ABS_RB) -> None:
    err = record(name, float(np.max(np.abs(np.asarray(c, float) - np.asarray(ref, float)))))
    assert err <= tol, f"{name}: absolute error {err:.3e} > {tol:g}"


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def lib(tmp_path_factory):
    so = cp.build_test_library(tmp_path_factory.mktemp("uvms_core"))
    lib = cp.load_library(so)
    assert cp.check_layout(lib) == {}, "ctypes mirror and C structs differ"
    return lib


@pytest.fixture(params=sorted(PRESETS))
def arm(request):
    return request.param


def cparams_of(params) -> cp.uvms_params:
    return cp.params_from_uvms(params)


def msgbuf():
    return C.create_string_buffer(512)


def random_state(params, rng, pitch_max=1.2):
    """(eta, q, nu, qd): pose anywhere, |pitch| < pitch_max, joints within limits, brisk motion."""
    lo = np.array([j.lower for j in params.arm.joints])
    hi = np.array([j.upper for j in params.arm.joints])
    eta = np.concatenate((rng.uniform(-5, 5, 3), [rng.uniform(-math.pi, math.pi),
                                                  rng.uniform(-pitch_max, pitch_max),
                                                  rng.uniform(-math.pi, math.pi)]))
    q = rng.uniform(lo, hi)
    nu = np.concatenate((rng.normal(0, 0.5, 3), rng.normal(0, 0.5, 3)))
    qd = rng.normal(0, 0.5, params.n_joints)
    return eta, q, nu, qd


def chain_c(lib, params):
    p = cparams_of(params)
    ch = cp.uvms_chain()
    lib.uvms_chain_build(C.byref(p), C.byref(ch))
    return ch


def arr(x):
    return np.ascontiguousarray(x, dtype=float)


# --------------------------------------------------------------------------- basics
def test_layout_and_params_of_both_presets_pass_the_check(lib):
    for name, params in PRESETS.items():
        p = cparams_of(params)
        m = msgbuf()
        assert lib.uvms_params_check(C.byref(p), m, len(m)) == cp.OK, (name, m.value)


def test_chain_build_matches_numpy(lib, arm):
    params = PRESETS[arm]
    ch, ref = chain_c(lib, params), build_chain(params)
    m = ref.m
    assert ch.m == m
    for b in range(m + 1):
        assert_abs("chain inertia", cp.view(ch.inertia)[b], ref.inertia[b])
        assert ch.n_hydro[b] == len(ref.hydro[b])
    for i in range(m):
        assert_abs("chain fixed_R", cp.view(ch.fixed_R)[i], ref.fixed_R[i])
        assert_abs("chain fixed_p", cp.view(ch.fixed_p)[i], ref.fixed_p[i])


def test_chain_with_payload_matches_numpy(lib, arm):
    params = PRESETS[arm].with_payload(0.7)
    ch, ref = chain_c(lib, params), build_chain(params)
    assert ch.n_hydro[ref.m] == 2
    assert_abs("chain inertia (payload)", cp.view(ch.inertia)[ref.m], ref.inertia[-1])
    assert ch.hydro[ref.m][1].mass == 0.7


def test_crba_and_rnea_match_numpy_to_1e_12(lib, arm):
    params = PRESETS[arm]
    ch, ref = chain_c(lib, params), build_chain(params)
    m, n = ref.m, 6 + ref.m
    rng = np.random.default_rng(11)
    for k in range(N_STATES + 5):
        _, q, nu, qd = random_state(params, rng)
        M = np.zeros(n * n)
        lib.uvms_crba(C.byref(ch), cp.dptr(arr(q)), cp.dptr(M))
        assert_abs("crba", M.reshape(n, n), crba(ref, q))
        a0, qdd = rng.normal(0, 1, 6), rng.normal(0, 1, m)
        f_ext = rng.normal(0, 5, (m + 1, 6)) if k % 2 else None
        tau = np.zeros(n)
        lib.uvms_rnea(C.byref(ch), cp.dptr(arr(q)), cp.dptr(arr(nu)), cp.dptr(arr(qd)), cp.dptr(arr(a0)),
                      cp.dptr(arr(qdd)), None if f_ext is None else cp.dptr(arr(f_ext)), cp.dptr(tau))
        assert_abs("rnea", tau, rnea(ref, q, nu, qd, a0, qdd, None if f_ext is None else list(f_ext)))
        R, p = np.zeros((3, 3)), np.zeros(3)
        lib.uvms_end_effector(C.byref(ch), cp.dptr(arr(q)), cp.dptr(R), cp.dptr(p))
        Rr, pr = end_effector_pose(ref, q)
        assert_abs("end effector", np.concatenate((R.ravel(), p)), np.concatenate((Rr.ravel(), pr)))


# --------------------------------------------------------------------------- thrusters
def test_allocation_matrix_matches(lib):
    params = PRESETS["alpha5"]
    p = cparams_of(params)
    B = np.zeros((6, cp.MAX_THRUSTERS))
    lib.uvms_allocation_matrix(C.byref(p), cp.dptr(B))
    nt = params.vehicle.n_thrusters
    assert_abs("allocation matrix", B[:, :nt], thr.allocation_matrix(params.vehicle))
    assert np.all(B[:, nt:] == 0)


def test_t200_curve_and_inverse_match(lib):
    v = PRESETS["alpha5"].vehicle
    p = cparams_of(PRESETS["alpha5"])
    cs = np.concatenate((np.linspace(-1.3, 1.3, 521), thr.command_from_pwm(v.curve_pwm), [0.0, -0.0]))
    fc = np.array([lib.uvms_force_from_command(C.byref(p), float(c)) for c in cs])
    assert_rel("T200 curve", fc, thr.force_from_command(v, cs), 1e-15)
    fs = np.concatenate((np.linspace(-45, 55, 1001), v.curve_force, [0.0, 1e-17, -1e-12, 1e-9, -1e-9, 1.01e-9, -2e-9]))
    cc = np.array([lib.uvms_command_from_force(C.byref(p), float(f)) for f in fs])
    assert_rel("T200 inverse", cc, thr.command_from_force(v, fs), 1e-15)


def c_allocate(lib, B, tau, f_min, f_max, enabled=None, weights=None):
    n = B.shape[1]
    Bc = np.zeros((6, cp.MAX_THRUSTERS))
    Bc[:, :n] = B
    u = np.zeros(n)
    en = None if enabled is None else (C.c_int * n)(*[int(bool(e)) for e in enabled])
    lib.uvms_allocate(cp.dptr(Bc), n, cp.dptr(arr(tau)), f_min, f_max, en,
                      None if weights is None else cp.dptr(arr(weights)), cp.dptr(u))
    return u


def test_allocation_matches_numpy_incl_saturation_and_failures(lib):
    v = PRESETS["alpha5"].vehicle
    B = thr.allocation_matrix(v)
    f_min, f_max = thr.thrust_limits(v)
    rng = np.random.default_rng(5)
    n = B.shape[1]
    n_sat = 0
    for k in range(120):
        scale = [5.0, 40.0, 150.0][k % 3]  # unsaturated, partly saturated, deeply saturated
        tau = rng.normal(0, scale, 6) * np.array([1, 1, 1, 0.2, 0.2, 0.2])
        enabled = None
        if k % 4 == 1:
            enabled = np.ones(n, bool)
            enabled[rng.integers(n)] = False
        elif k % 4 == 2:
            enabled = np.ones(n, bool)
            enabled[rng.choice(n, 2, replace=False)] = False
        weights = rng.uniform(0.5, 2.0, n) if k % 5 == 3 else None
        ref = thr.allocate_report(B, tau, f_min, f_max, enabled, weights)
        u = c_allocate(lib, B, tau, f_min, f_max, enabled, weights)
        n_sat += int(ref.saturated.any())
        assert_rel("allocate", u, ref.u)
    assert n_sat > 40  # the saturated branch is exercised


def test_sym_pinv_by_jacobi_matches_lapack_on_well_conditioned_and_rank_deficient(lib):
    """Through uvms_allocate: one pass, no saturation, so u = W^-1 B^T pinv(A) tau exactly."""
    rng = np.random.default_rng(8)
    for k in range(30):
        n = [8, 6, 4, 3][k % 4]  # 4 and 3 columns: A has rank 4 / 3 (pinv drops eigenvalues)
        B = rng.normal(0, 1, (6, n))
        tau = rng.normal(0, 1, 6)
        w = np.linalg.eigvalsh(B @ B.T)
        w = w[w > 1e-10 * w[-1]]
        cond = w[-1] / w[0]  # of A on its range
        u = c_allocate(lib, B, tau, -1e9, 1e9)
        err = rel_err(u, thr.allocate(B, tau, -1e9, 1e9))
        if cond < 100:
            record("allocate pinv (Jacobi vs LAPACK), cond(A) < 100", err)
            assert err <= 1e-12
        else:
            assert err <= 1e-15 * cond, (err, cond)  # rounding amplified by the conditioning


# --------------------------------------------------------------------------- plant
def test_rotated_inertia_terms_follow_the_links_symmetry(lib):
    """uvms_plant_consts stores each link's inertia as a 1 + sum of rank-one terms: one for the
    presets' axially symmetric links, two for general ones (every test above and below runs on
    both kinds through the arm fixture)."""
    for name, want in (("alpha5", 1), ("bravo7_like", 1), ("alpha5_general_inertia", 2)):
        params = PRESETS[name]
        pm = plant_model_c(lib, params)
        assert list(pm.k.rn)[1:params.n_joints + 1] == [want] * params.n_joints, name


def plant_model_c(lib, params, sw=PlantSwitches()):
    pm = cp.uvms_plant_model()
    m = msgbuf()
    rc = lib.uvms_plant_init(C.byref(cparams_of(params)),
                             cp.uvms_plant_switches(int(sw.damping), int(sw.hydrostatics), int(sw.added_mass)),
                             C.byref(pm), m, len(m))
    assert rc == cp.OK, m.value
    return pm


def plant_state_c(eta, q, nu, qd, c_act):
    x = cp.uvms_plant_state()
    for name, val in (("eta", eta), ("q", q), ("nu", nu), ("qd", qd), ("c_act", c_act)):
        cp.view(getattr(x, name))[:len(val)] = val
    return x


SWITCHES = [PlantSwitches(), PlantSwitches(damping=False), PlantSwitches(hydrostatics=False),
            PlantSwitches(added_mass=False)]


def random_plant_inputs(params, rng):
    eta, q, nu, qd = random_state(params, rng)
    nt = params.vehicle.n_thrusters
    c_act = rng.uniform(-1.1, 1.1, nt)
    effort = np.array([j.effort for j in params.arm.joints])
    tau_q = rng.uniform(-1.3, 1.3) * effort * rng.uniform(-1, 1, params.n_joints)
    v_c = rng.normal(0, 0.3, 3)
    return eta, q, nu, qd, c_act, tau_q, v_c


def test_plant_dynamics_matches_numpy(lib, arm):
    params = PRESETS[arm]
    rng = np.random.default_rng(21)
    for sw in SWITCHES:
        pm, ref = plant_model_c(lib, params, sw), PlantModel(params, sw)
        n_states = N_STATES if sw == PlantSwitches() else 5
        for _ in range(n_states):
            eta, q, nu, qd, c_act, tau_q, v_c = random_plant_inputs(params, rng)
            x = plant_state_c(eta, q, nu, qd, c_act)
            zd, th = np.zeros(params.n), np.zeros(params.vehicle.n_thrusters)
            m = msgbuf()
            rc = lib.uvms_plant_dynamics(C.byref(pm), C.byref(x), cp.dptr(arr(tau_q)), cp.dptr(arr(v_c)),
                                         cp.dptr(zd), cp.dptr(th), m, len(m))
            assert rc == cp.OK, m.value
            out = ref.dynamics(eta, q, nu, qd, c_act, tau_q, v_c)
            assert_rel("plant zetadot", zd, out.zetadot)
            assert_rel("plant thrust", th, out.thrust)


def test_plant_rk4_step_matches_numpy(lib, arm):
    params = PRESETS[arm]
    rng = np.random.default_rng(22)
    model = PlantModel(params)
    pm = plant_model_c(lib, params)
    m, nt = params.n_joints, params.vehicle.n_thrusters
    for k in range(N_STATES):
        eta, q, nu, qd, c_act, tau_q, v_c = random_plant_inputs(params, rng)
        c_cmd = rng.uniform(-1.2, 1.2, nt)
        plant = Plant(model, eta, q, nu, qd)
        plant.c_act = c_act.copy()
        x = plant_state_c(eta, q, nu, qd, c_act)
        for _ in range(1 + k % 3):  # one step, and a few in a row
            plant.step(0.01, c_cmd, tau_q, v_c)
            msg = msgbuf()
            rc = lib.uvms_plant_step(C.byref(pm), C.byref(x), 0.01, cp.dptr(arr(c_cmd)), cp.dptr(arr(tau_q)),
                                     cp.dptr(arr(v_c)), msg, len(msg))
            assert rc == cp.OK, msg.value
            got = np.concatenate((cp.view(x.eta), cp.view(x.q)[:m], cp.view(x.nu), cp.view(x.qd)[:m],
                                  cp.view(x.c_act)[:nt]))
            assert_rel("plant RK4 step", got, plant.x)


def test_plant_rk4_large_steps_match_numpy(lib, arm):
    """Steps long enough that the RK4 stages turn the joints and the attitude by more than the C
    step's small-angle range (1/64 rad: there it calls cos and sin itself), with thruster commands
    that sweep the curve across its nodes within one step."""
    params = PRESETS[arm]
    rng = np.random.default_rng(24)
    model = PlantModel(params)
    pm = plant_model_c(lib, params)
    m, nt = params.n_joints, params.vehicle.n_thrusters
    for dt in (0.05, 0.2):
        eta, q, nu, qd, c_act, tau_q, v_c = random_plant_inputs(params, rng)
        nu[3:6] = rng.choice([-1.0, 1.0], 3) * rng.uniform(0.5, 1.0, 3)  # > 1/64 rad per half step
        qd = rng.choice([-1.0, 1.0], m) * rng.uniform(0.5, 1.0, m)
        c_cmd = -np.sign(c_act) * rng.uniform(0.5, 1.0, nt)  # the actuators cross the curve's middle
        plant = Plant(model, eta, q, nu, qd)
        plant.c_act = c_act.copy()
        x = plant_state_c(eta, q, nu, qd, c_act)
        plant.step(dt, c_cmd, tau_q, v_c)
        msg = msgbuf()
        rc = lib.uvms_plant_step(C.byref(pm), C.byref(x), dt, cp.dptr(arr(c_cmd)), cp.dptr(arr(tau_q)),
                                 cp.dptr(arr(v_c)), msg, len(msg))
        assert rc == cp.OK, msg.value
        got = np.concatenate((cp.view(x.eta), cp.view(x.q)[:m], cp.view(x.nu), cp.view(x.qd)[:m],
                              cp.view(x.c_act)[:nt]))
        assert_rel("plant RK4 step (large)", got, plant.x)


def test_plant_trim_matches_simulate_trim_commands(lib, arm):
    from uvms_fmu.simulate import trim_commands

    params = PRESETS[arm]
    rng = np.random.default_rng(23)
    for sw in (PlantSwitches(), PlantSwitches(added_mass=False)):
        model, pm = PlantModel(params, sw), plant_model_c(lib, params, sw)
        for _ in range(10):
            eta, q, _, _ = random_state(params, rng)
            v_c = rng.normal(0, 0.3, 3)
            c = np.zeros(params.vehicle.n_thrusters)
            msg = msgbuf()
            rc = lib.uvms_plant_trim(C.byref(pm), cp.dptr(arr(eta)), cp.dptr(arr(q)), cp.dptr(arr(v_c)), cp.dptr(c),
                                     msg, len(msg))
            assert rc == cp.OK, msg.value
            assert_rel("plant trim commands", c, trim_commands(model, eta, q, v_c))


def test_plant_ee_position_ned_matches_numpy_and_the_chain_path(lib, arm):
    """uvms_plant_ee_position_ned (the plant FMU's end-effector output, through the plant's joint
    frames) against planner.ee_position_ned and the C chain path uvms_ee_position_ned, with a payload
    too (it must not move the tool point); a non-finite xi gives E_NONFINITE."""
    from uvms_fmu.planner import ee_position_ned

    fn = lib.uvms_plant_ee_position_ned
    rng = np.random.default_rng(25)
    for params in (PRESETS[arm], PRESETS[arm].with_payload(0.7)):
        pm, ch, ref = plant_model_c(lib, params), chain_c(lib, params), build_chain(params)
        for k in range(N_STATES):
            eta, q, _, _ = random_state(params, rng, pitch_max=1.5 if k % 2 else 1.2)
            if k == 0:
                eta[:] = 0.0
            xi = arr(np.concatenate((eta, q)))
            p, p_chain = np.zeros(3), np.zeros(3)
            assert fn(C.byref(pm), cp.dptr(xi), cp.dptr(p)) == cp.OK
            lib.uvms_ee_position_ned(C.byref(ch), cp.dptr(xi), cp.dptr(p_chain))
            assert_abs("plant EE position NED", p, ee_position_ned(ref, xi))
            assert_abs("plant EE position NED vs chain path", p, p_chain)
            assert np.any(p != ee_position_ned(ref, np.concatenate((eta, q + 0.1))))
    # every angle through [-6.4, 6.4] (the plant's sines and cosines from a table of k / 8 up to 51 / 8,
    # libm's beyond): roll, pitch, yaw and all joints at the same angle
    for a in np.arange(-6.4, 6.4, 0.0291):
        xi = arr(np.concatenate(([0.5, -1.0, 2.0], np.full(3 + params.n_joints, a))))
        assert fn(C.byref(pm), cp.dptr(xi), cp.dptr(p)) == cp.OK
        assert_abs("plant EE position NED (angle sweep)", p, ee_position_ned(ref, xi))
    xi[7] = math.nan
    assert fn(C.byref(pm), cp.dptr(xi), cp.dptr(p)) == cp.E_NONFINITE


# --------------------------------------------------------------------------- nominal
def test_nominal_task_matches_numpy(lib, arm):
    params = PRESETS[arm]
    nm = cp.uvms_nominal()
    m = msgbuf()
    assert lib.uvms_nominal_init(C.byref(cparams_of(params)), C.byref(nm), m, len(m)) == cp.OK, m.value
    ref = NominalModel(params)
    n = params.n
    rng = np.random.default_rng(31)
    for _ in range(N_STATES):
        eta, q, nu, qd = random_state(params, rng)
        xi = np.concatenate((eta, q))
        xidot = np.concatenate((rng.normal(0, 0.5, 6), qd))
        t = cp.uvms_task()
        assert lib.uvms_nominal_task(C.byref(nm), cp.dptr(arr(xi)), cp.dptr(arr(xidot)), C.byref(t), m,
                                     len(m)) == cp.OK, m.value
        tr = ref.task(xi, xidot)
        assert_rel("nominal task M", cp.view(t.M)[:n, :n], tr.M)
        assert_rel("nominal task f", cp.view(t.f)[:n], tr.f)
        assert_rel("nominal task G", cp.view(t.G)[:n], tr.G)
        assert_rel("nominal task J", cp.view(t.J)[:n, :n], tr.J)
        assert_rel("nominal task J_inv", cp.view(t.J_inv)[:n, :n], tr.J_inv)


# --------------------------------------------------------------------------- controllers
CONTROLLERS = ("dob", "no_observer", "smc", "smc_bl", "pid")


class CController:
    def __init__(self, lib, params, gains, name, h):
        self.lib, self.n, self.m, self.nt = lib, params.n, params.n_joints, params.vehicle.n_thrusters
        self.c, self.s = cp.uvms_ctrl(), cp.uvms_ctrl_state()
        msg = msgbuf()
        rc = lib.uvms_ctrl_init(C.byref(cparams_of(params)), C.byref(cp.gains_from(gains, params.n)),
                                cp.CONTROLLER_TYPES[name], h, C.byref(self.c), C.byref(self.s), msg, len(msg))
        assert rc == cp.OK, msg.value

    def step(self, ref: Reference, meas: Measurement, dt):
        inp = cp.uvms_ctrl_input()
        for name, val in (("xi_d", ref.xi_d), ("xidot_d", ref.xidot_d), ("xiddot_d", ref.xiddot_d),
                          ("eta", meas.eta), ("nu", meas.nu), ("q", meas.q), ("qdot", meas.qdot)):
            cp.view(getattr(inp, name))[:len(val)] = val
        out = cp.uvms_ctrl_output()
        msg = msgbuf()
        rc = self.lib.uvms_ctrl_step(C.byref(self.c), C.byref(self.s), C.byref(inp), dt, C.byref(out), msg,
                                     len(msg))
        return rc, out, msg.value.decode()

    def outputs(self, out):
        n, m, nt = self.n, self.m, self.nt
        return {"tau": cp.view(out.tau)[:n], "tau_b": cp.view(out.tau_b)[:n], "thrust": cp.view(out.thrust)[:nt],
                "esc": cp.view(out.esc)[:nt], "tau_q": cp.view(out.tau_q)[:m], "d_hat": cp.view(out.d_hat)[:n],
                "e": cp.view(out.e)[:n], "U": cp.view(out.U)[:n]}


def compare_state(name, cc: CController, py):
    n, s = cc.n, cc.s
    assert bool(s.started) == py.started
    assert_rel(f"{name} state int_e", cp.view(s.int_e)[:n], py.int_e)
    assert_rel(f"{name} state rho", cp.view(s.rho)[:n], py.rho)
    assert_rel(f"{name} state sigma", cp.view(s.sigma)[:n], py.sigma)
    if py.K is not None:
        assert_rel(f"{name} state K", cp.view(s.K)[:n], py.K)
        for k, (a, b) in enumerate(zip(("pid_Kp", "pid_Ki", "pid_Kd"), py.pid)):
            assert_rel(f"{name} state {a}", cp.view(getattr(s, a))[:n], b)


def random_ref_meas(params, rng, far=False):
    eta, q, nu, qd = random_state(params, rng)
    n = params.n
    scale = 3.0 if far else 0.3
    xi_d = np.concatenate((eta, q)) + rng.normal(0, scale, n)
    ref = Reference(xi_d, rng.normal(0, scale, n), rng.normal(0, scale, n))
    return ref, Measurement(eta, nu, q, qd)


GAIN_SETS = {
    "default": Gains(),
    "adaptive": Gains(adaptive=True, sigma=0.3, phi=0.2, smc_phi=0.1, int_limit=0.05),
}


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_step_matches_numpy(lib, arm, name):
    params = PRESETS[arm]
    rng = np.random.default_rng(41 + CONTROLLERS.index(name))
    nt = params.vehicle.n_thrusters
    n_cases = 0
    for case in range(N_STATES):
        gains = GAIN_SETS["adaptive" if case % 4 == 3 else "default"]
        h, dt = (0.01, 0.01) if case % 2 == 0 else (0.005, 0.02)
        py = make_controller(name, NominalModel(params), gains, Allocator(params.vehicle), h)
        cc = CController(lib, params, gains, name, h)
        if case % 3 == 1:  # a failed thruster
            i = int(rng.integers(nt))
            py.alloc.set_failed(i)
            cc.s.enabled[i] = 0
        far = case % 5 == 2  # large errors: the allocation saturates
        n_steps = 1 if case < 5 else 4
        for _ in range(n_steps):
            ref, meas = random_ref_meas(params, rng, far)
            out = py.step(ref, meas, dt)
            rc, cout, msg = cc.step(ref, meas, dt)
            assert rc == cp.OK, msg
            got = cc.outputs(cout)
            for k in got:
                assert_rel(f"controller {k}", got[k], getattr(out, k))
            compare_state("controller", cc, py)
            n_cases += 1
    assert n_cases >= 20


def test_controller_angle_error_wrapped_as_numpy_bit_for_bit(lib):
    """e[3:6] = wrap_angle(xi_d - eta)[3:6] exactly, across and at the edges of (-pi, pi] (the C
    wrap's shortcut inside the interval and its fmod outside it)."""
    from uvms_fmu.kinematics import wrap_angle

    params = PRESETS["alpha5"]
    pi = math.pi
    diffs = [0.0, -0.0, 1e-300, 0.5, -2.9, pi, -pi, np.nextafter(pi, 0), np.nextafter(-pi, 0),
             np.nextafter(pi, 4), np.nextafter(-pi, -4), 2 * pi, -2 * pi, 3 * pi, -3 * pi, 7.5, -7.5,
             1e3, -1e3, 123456.789]
    cc = CController(lib, params, Gains(), "dob", 0.01)
    xi = np.concatenate((np.zeros(6), params.arm.home))
    meas = Measurement(xi[0:6], np.zeros(6), xi[6:], np.zeros(params.n_joints))
    for k in range(0, len(diffs), 3):
        d = np.zeros(params.n)
        d[3:3 + len(diffs[k:k + 3])] = diffs[k:k + 3]
        ref = Reference(xi + d, np.zeros(params.n), np.zeros(params.n))
        rc, cout, msg = cc.step(ref, meas, 0.01)
        assert rc == cp.OK, msg
        e = cc.outputs(cout)["e"]
        want = wrap_angle((xi + d) - xi)
        for i in range(3, 6):
            assert e[i] == want[i] and math.copysign(1, e[i]) == math.copysign(1, want[i]), (d[i], e[i], want[i])


def test_controller_saturated_allocation_case(lib):
    """A demand far beyond the thrusters: several sit at their limits, C and numpy agree."""
    params = PRESETS["alpha5"]
    f_min, f_max = thr.thrust_limits(params.vehicle)
    for name in CONTROLLERS:
        py = make_controller(name, NominalModel(params), Gains(), Allocator(params.vehicle), 0.01)
        cc = CController(lib, params, Gains(), name, 0.01)
        xi = np.concatenate((np.zeros(6), params.arm.home))
        meas = Measurement(xi[0:6], np.zeros(6), xi[6:], np.zeros(params.n_joints))
        big = np.concatenate(([8.0, -6.0, 5.0, 0.5, -0.4, 1.0], np.zeros(params.n_joints)))
        ref = Reference(xi + big, 0.5 * big, np.zeros(params.n))
        for _ in range(3):
            out = py.step(ref, meas, 0.01)
            rc, cout, msg = cc.step(ref, meas, 0.01)
            assert rc == cp.OK, msg
            got = cc.outputs(cout)
            for k in got:
                assert_rel(f"controller (saturated) {k}", got[k], getattr(out, k))
        sat = (np.abs(out.thrust - f_max) < 1e-9) | (np.abs(out.thrust - f_min) < 1e-9)
        assert sat.sum() >= 2, (name, out.thrust)


def test_controller_joint_torques_clipped_to_effort(lib):
    base = PRESETS["bravo7_like"]
    joints = tuple(replace(j, effort=0.05 * (i + 1)) for i, j in enumerate(base.arm.joints))
    params = replace(base, arm=replace(base.arm, joints=joints))
    effort = np.array([j.effort for j in joints])
    rng = np.random.default_rng(3)
    for name in CONTROLLERS:
        py = make_controller(name, NominalModel(params), Gains(), Allocator(params.vehicle), 0.01)
        cc = CController(lib, params, Gains(), name, 0.01)
        clipped = 0
        for _ in range(3):
            ref, meas = random_ref_meas(params, rng, far=True)
            out = py.step(ref, meas, 0.01)
            rc, cout, msg = cc.step(ref, meas, 0.01)
            assert rc == cp.OK, msg
            got = cc.outputs(cout)
            for k in got:
                assert_rel(f"controller (effort clip) {k}", got[k], getattr(out, k))
            compare_state("controller (effort clip)", cc, py)
            clipped += int(np.sum(np.isclose(np.abs(out.tau_q), effort, rtol=0, atol=1e-15)))
        assert clipped >= 2, name


def test_controller_state_reset_restores_init(lib):
    params = PRESETS["alpha5"]
    cc = CController(lib, params, Gains(), "dob", 0.01)
    fresh = bytes(cc.s)
    ref, meas = random_ref_meas(params, np.random.default_rng(1))
    cc.s.enabled[2] = 0
    assert cc.step(ref, meas, 0.01)[0] == cp.OK
    assert bytes(cc.s) != fresh
    lib.uvms_ctrl_reset(C.byref(cc.c), C.byref(cc.s))
    assert bytes(cc.s) == fresh


# --------------------------------------------------------------------------- errors
def test_params_check_names_the_variable(lib):
    base = PRESETS["alpha5"]

    def check(p):
        m = msgbuf()
        rc = lib.uvms_params_check(C.byref(p), m, len(m))
        return rc, m.value.decode()

    p = cparams_of(base)
    p.mass = -1.0
    assert check(p) == (cp.E_PARAM, "mass = -1: must be > 0")
    p = cparams_of(base)
    cp.view(p.inertia)[:] = np.diag([0.26, -0.23, 0.37])
    rc, msg = check(p)
    assert rc == cp.E_PARAM and msg.startswith("inertia = ") and "positive definite" in msg, msg
    p = cparams_of(base)
    cp.view(p.joint[1].link.inertia)[0, 1] = 0.5  # not symmetric
    rc, msg = check(p)
    assert rc == cp.E_PARAM and msg.startswith("joint[1].link.inertia") and "symmetric" in msg, msg
    p = cparams_of(base)
    cp.view(p.thr_direction)[3] = [1.0, 1.0, 0.0]
    rc, msg = check(p)
    assert rc == cp.E_PARAM and msg.startswith("thr_direction[3] = [1, 1, 0]") and "unit" in msg, msg
    p = cparams_of(base)
    cp.view(p.joint[2].axis)[:] = [0.0, 0.5, 0.0]
    rc, msg = check(p)
    assert rc == cp.E_PARAM and msg.startswith("joint[2].axis") and "unit" in msg, msg
    p = cparams_of(base)
    p.joint[0].link.mass = 0.0
    assert check(p) == (cp.E_PARAM, "joint[0].link.mass = 0: must be > 0")
    p = cparams_of(base)
    p.curve_force[2] = -20.0
    rc, msg = check(p)
    assert rc == cp.E_PARAM and msg.startswith("curve_force[2] = -20"), msg
    p = cparams_of(base)
    cp.view(p.thr_direction)[:4] = [0.0, 0.0, 1.0]  # all vertical: rank 3
    rc, msg = check(p)
    assert rc == cp.E_PARAM and "rank 3" in msg, msg
    p = cparams_of(base)
    p.home[1] = 9.0
    rc, msg = check(p)
    assert rc == cp.E_PARAM and msg.startswith("home[1] = 9"), msg
    p = cparams_of(base)
    p.volume = float("nan")
    assert check(p) == (cp.E_NONFINITE, "volume = nan: must be finite")
    p = cparams_of(base)
    p.n_thr = 13
    assert check(p)[0] == cp.E_PARAM and "n_thr = 13" in check(p)[1]


def test_nan_input_returns_nonfinite_and_pitch_90_returns_state_error(lib):
    params = PRESETS["alpha5"]
    cc = CController(lib, params, Gains(), "dob", 0.01)
    ref, meas = random_ref_meas(params, np.random.default_rng(2))
    before = bytes(cc.s)
    bad = Measurement(meas.eta, meas.nu.copy(), meas.q, meas.qdot)
    bad.nu[2] = float("nan")
    rc, _, msg = cc.step(ref, bad, 0.01)
    assert rc == cp.E_NONFINITE and msg.startswith("nu[2] = nan"), msg
    rc, _, msg = cc.step(Reference(np.full(params.n, np.inf), ref.xidot_d, ref.xiddot_d), meas, 0.01)
    assert rc == cp.E_NONFINITE and "xi_d" in msg, msg
    pitched = Measurement(np.array([0, 0, 0, 0, math.pi / 2, 0.0]), meas.nu, meas.q, meas.qdot)
    rc, _, msg = cc.step(ref, pitched, 0.01)
    assert rc == cp.E_STATE and "pitch" in msg and "90.000 deg" in msg, msg
    edge = Measurement(np.array([0, 0, 0, 0, -math.radians(89.0), 0]), meas.nu, meas.q, meas.qdot)
    rc, _, msg = cc.step(ref, edge, 0.01)
    assert rc == cp.E_STATE and "-89.000 deg" in msg, msg  # as check_pitch: |theta| < 89 deg strictly
    rc, _, msg = cc.step(ref, meas, 0.015)
    assert rc == cp.E_PARAM and "multiple" in msg, msg
    assert bytes(cc.s) == before  # failed steps leave the state alone
    inside = Measurement(np.array([0, 0, 0, 0, math.nextafter(math.radians(89.0), 0.0), 0]), meas.nu, meas.q,
                         meas.qdot)
    assert cc.step(ref, inside, 0.01)[0] == cp.OK
    # the plant
    pm = plant_model_c(lib, params)
    nt, m = params.vehicle.n_thrusters, params.n_joints
    x = plant_state_c(np.array([0, 0, 0, 0, math.radians(90.0), 0]), params.arm.home, np.zeros(6), np.zeros(m),
                      np.zeros(nt))
    msg = msgbuf()
    rc = lib.uvms_plant_step(C.byref(pm), C.byref(x), 0.01, cp.dptr(np.zeros(nt)), cp.dptr(np.zeros(m)), None,
                             msg, len(msg))
    assert rc == cp.E_STATE and b"pitch" in msg.value, msg.value
    x.eta[4] = 0.0
    x.q[1] = float("nan")
    rc = lib.uvms_plant_step(C.byref(pm), C.byref(x), 0.01, cp.dptr(np.zeros(nt)), cp.dptr(np.zeros(m)), None,
                             msg, len(msg))
    assert rc == cp.E_NONFINITE and msg.value.startswith(b"q[1] = nan"), msg.value
    x.q[1] = 0.5
    cmd = np.zeros(nt)
    cmd[0] = float("inf")
    rc = lib.uvms_plant_step(C.byref(pm), C.byref(x), 0.01, cp.dptr(cmd), cp.dptr(np.zeros(m)), None, msg,
                             len(msg))
    assert rc == cp.E_NONFINITE and msg.value.startswith(b"c_cmd[0] = inf"), msg.value
    # the nominal model
    nm = cp.uvms_nominal()
    assert lib.uvms_nominal_init(C.byref(cparams_of(params)), C.byref(nm), msg, len(msg)) == cp.OK
    xi = np.concatenate(([0, 0, 0, 0, -math.radians(89.0), 0], params.arm.home))
    rc = lib.uvms_nominal_task(C.byref(nm), cp.dptr(arr(xi)), cp.dptr(np.zeros(params.n)), C.byref(cp.uvms_task()),
                               msg, len(msg))
    assert rc == cp.E_STATE and b"pitch" in msg.value


# --------------------------------------------------------------------------- current
def test_current_step_matches_numpy(lib):
    rng = np.random.default_rng(9)
    for k in range(30):
        x = rng.normal(0, 0.3, 3)
        mean = rng.normal(0, 0.2, 3)
        mu = rng.uniform(0, 0.5, 3) * (k % 3 != 0)  # every third: a random walk (mu = 0)
        q = rng.uniform(0, 1e-3, 3)
        lo, hi = mean - 0.4, mean + 0.4
        noise = rng.standard_normal(3)
        h = [0.01, 0.1, 1.0][k % 3]
        out = np.zeros(3)
        msg = msgbuf()
        rc = lib.uvms_gauss_markov_step(3, *(cp.dptr(arr(a)) for a in (x, mean, mu, q, lo, hi)), h,
                                        cp.dptr(arr(noise)), cp.dptr(out), msg, len(msg))
        assert rc == cp.OK, msg.value
        assert_rel("gauss_markov_step", out, gauss_markov_step(x, mean, mu, q, lo, hi, h, noise), 1e-14)
        std = [lib.uvms_gauss_markov_std(float(a), float(b), h) for a, b in zip(mu, q)]
        assert_rel("gauss_markov_std", std, gauss_markov_std(mu, q, h), 1e-14)
        v = np.zeros(3)
        Vc, a, b = rng.uniform(0, 0.5), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5)
        lib.uvms_current_ned(Vc, a, b, cp.dptr(v))
        assert_rel("current_ned", v, current_ned(Vc, a, b), 1e-15)


@pytest.mark.parametrize("bad", ["h", "x", "mean", "mu", "q", "noise"])
@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_current_step_names_the_argument_that_is_not_finite(lib, bad, value):
    args = {"x": np.full(3, 0.1), "mean": np.zeros(3), "mu": np.full(3, 0.1), "q": np.full(3, 1e-4),
            "noise": np.ones(3)}
    h = 0.01
    if bad == "h":
        h = value
    else:
        args[bad][1] = value
    out, msg = np.full(3, 7.0), msgbuf()
    rc = lib.uvms_gauss_markov_step(3, *(cp.dptr(arr(args[a])) for a in ("x", "mean", "mu", "q")),
                                    cp.dptr(arr(np.full(3, -1.0))), cp.dptr(arr(np.full(3, 1.0))), h,
                                    cp.dptr(arr(args["noise"])), cp.dptr(out), msg, len(msg))
    assert rc == cp.E_NONFINITE, msg.value
    assert msg.value.decode().startswith(bad), msg.value
    assert np.all(out == 7.0)  # nothing written


# --------------------------------------------------------------------------- planner
def traj_c(lib, xi0, segments):
    segs = cp.segments_from(segments)
    tp = cp.uvms_traj_planner()
    msg = msgbuf()
    rc = lib.uvms_planner_traj_init(len(xi0), cp.dptr(arr(xi0)), len(segments), segs, C.byref(tp), msg, len(msg))
    return rc, tp, msg.value.decode()


def test_trajectory_planner_reference_matches_numpy(lib):
    from uvms_fmu.planner import Segment, TrajectoryPlanner

    params = PRESETS["alpha5"]
    xi0 = np.concatenate(([0.1, -0.2, 1.0, 0.02, -0.03, 0.4], params.arm.home))
    w = 6 + params.arm.wrist_twist
    plans = [
        [Segment(5, "quintic", t0=2.0, T=10.0, target=math.pi / 2),  # experiment 1
         Segment(w, "sine", t0=0.0, T=39.269908169872416, amplitude=2.0, omega=0.4)],
        [Segment(0, "quintic", t0=6.0, T=4.0, target=3.0),  # out of order on purpose
         Segment(0, "quintic", t0=0.0, T=5.0, target=1.0),
         Segment(0, "hold", t0=5.0, T=1.0),
         Segment(2, "sine", t0=2.0, T=math.pi / 0.5, amplitude=0.3, omega=0.5),
         Segment(2, "sine", t0=1.0, amplitude=0.1, omega=1.3, phase=0.4),
         Segment(7, "quintic", t0=1.0, T=2.0, target=-0.5),
         Segment(7, "quintic", t0=3.0, T=2.0, target=0.25)],
    ]
    n = xi0.size
    for segments in plans:
        plan = TrajectoryPlanner(xi0, segments)
        rc, tp, msg = traj_c(lib, xi0, segments)
        assert rc == cp.OK, msg
        for t in np.concatenate((np.linspace(-1.0, 45.0, 2301), [2.0, 5.0, 6.0, 10.0, 12.0])):
            r = plan.reference(float(t))
            out = [np.zeros(n) for _ in range(3)]
            assert lib.uvms_planner_traj_reference(C.byref(tp), float(t), *map(cp.dptr, out), None, 0) == cp.OK
            assert_rel("trajectory planner xi_d", out[0], r.xi_d)
            assert_rel("trajectory planner xidot_d", out[1], r.xidot_d)
            assert_rel("trajectory planner xiddot_d", out[2], r.xiddot_d)


def test_trajectory_planner_rejects_what_numpy_rejects(lib):
    from uvms_fmu.planner import Segment

    xi0 = np.zeros(10)
    rc, _, msg = traj_c(lib, xi0, [Segment(0, "quintic", 0.0, 5.0, 1.0), Segment(0, "quintic", 4.0, 2.0, 0.0)])
    assert rc == cp.E_PARAM and "overlap" in msg, msg
    rc, _, msg = traj_c(lib, xi0, [Segment(10, "hold")])
    assert rc == cp.E_PARAM and "axis = 10" in msg, msg
    rc, _, msg = traj_c(lib, xi0, [Segment(3, "quintic", 0.0, math.inf, 1.0)])
    assert rc == cp.E_PARAM and "finite" in msg, msg
    rc, _, msg = traj_c(lib, xi0, [Segment(3, "sine", 0.0, -1.0, amplitude=1.0)])
    assert rc == cp.E_PARAM and "T = -1" in msg, msg


EE_CASES = {
    # name: (arm, eta0, delta, t0, T, steps, options)
    "exp2_alpha5": ("alpha5", [0.0] * 6, [1.8, 1.2, 0.0], 2.0, 40.0, 500, {}),
    "exp2_bravo7": ("bravo7_like", [0.0] * 6, [1.8, 1.2, 0.0], 2.0, 40.0, 500, {}),
    "near_goal_arm_stage": ("alpha5", [0.3, -0.2, 1.0, 0.1, -0.05, 0.7], [0.12, -0.1, 0.08], 0.0, 2.0, 400,
                            {"near_radius": 0.25}),
    "attitude_and_limits": ("bravo7_like", [0.0, 0.0, 2.0, -0.2, 0.3, -2.5], [-0.3, 0.4, -0.2], 0.5, 3.0, 400,
                            {"limit_margin": 0.5, "K_clik": 4.0, "damping": 0.05}),
}


@pytest.mark.parametrize("case", sorted(EE_CASES))
def test_end_effector_planner_sequence_matches_numpy(lib, case):
    from uvms_fmu.planner import EndEffectorPlanner, ee_position_ned

    arm_name, eta0, delta, t0, T, steps, opts = EE_CASES[case]
    params = PRESETS[arm_name]
    xi0 = np.concatenate((eta0, params.arm.home))
    goal = ee_position_ned(build_chain(params), xi0) + np.array(delta)
    py = EndEffectorPlanner(params, xi0, goal, t0, T, **opts)
    pl, st = cp.uvms_ee_planner(), cp.uvms_ee_state()
    msg = msgbuf()
    rc = lib.uvms_planner_ee_init(C.byref(cparams_of(params)), cp.dptr(arr(xi0)), cp.dptr(arr(goal)), t0, T,
                                  C.byref(cp.ee_options_from(**opts)), C.byref(pl), C.byref(st), msg, len(msg))
    assert rc == cp.OK, msg.value
    assert_rel("EE planner p0", cp.view(pl.p0), py.p0)
    n, h = params.n, 0.01
    out = [np.zeros(n) for _ in range(3)]
    alphas = []
    for k in range(steps):
        t = k * h
        r = py.step(t, h)
        rc = lib.uvms_planner_ee_step(C.byref(pl), C.byref(st), t, h, *map(cp.dptr, out), msg, len(msg))
        assert rc == cp.OK, msg.value
        assert_rel("EE planner xi_d", out[0], r.xi_d)
        assert_rel("EE planner xidot_d", out[1], r.xidot_d)
        assert_rel("EE planner xiddot_d", out[2], r.xiddot_d)
        assert_rel("EE planner alpha/distance", [st.alpha, st.distance], [py.alpha, py.distance])
        assert_rel("EE planner task_error", cp.view(st.task_error), py.task_error)
        alphas.append(py.alpha)
    assert_rel("EE planner internal xi_d", cp.view(st.xi_d)[:n], py.xi_d)
    if case == "near_goal_arm_stage":
        assert max(alphas) > 0.5  # the near-goal (arm) stage is exercised
    # reset restores the fresh state; time order and h are checked
    rc = lib.uvms_planner_ee_step(C.byref(pl), C.byref(st), 0.0, h, *map(cp.dptr, out), msg, len(msg))
    assert rc == cp.E_PARAM and b"previous" in msg.value
    rc = lib.uvms_planner_ee_step(C.byref(pl), C.byref(st), 100.0, 0.0, *map(cp.dptr, out), msg, len(msg))
    assert rc == cp.E_PARAM and b"h = 0" in msg.value
    lib.uvms_planner_ee_reset(C.byref(pl), C.byref(st))
    py.reset()
    r = py.step(0.0, h)
    assert lib.uvms_planner_ee_step(C.byref(pl), C.byref(st), 0.0, h, *map(cp.dptr, out), msg, len(msg)) == cp.OK
    assert_rel("EE planner xi_d", out[0], r.xi_d)


def test_end_effector_planner_rejects_joints_outside_limits(lib):
    params = PRESETS["alpha5"]
    xi0 = np.concatenate((np.zeros(6), params.arm.home))
    xi0[7] = -1.0
    pl, st = cp.uvms_ee_planner(), cp.uvms_ee_state()
    msg = msgbuf()
    rc = lib.uvms_planner_ee_init(C.byref(cparams_of(params)), cp.dptr(xi0), cp.dptr(np.zeros(3)), 0.0, 5.0, None,
                                  C.byref(pl), C.byref(st), msg, len(msg))
    assert rc == cp.E_PARAM and msg.value.startswith(b"xi0[7] = -1"), msg.value


# --------------------------------------------------------------------------- gains, dump, bench
def test_gains_default_equals_python_gains(lib):
    for n in (10, 12):
        g = cp.uvms_gains()
        lib.uvms_gains_default(n, C.byref(g))
        assert bytes(g) == bytes(cp.gains_from(Gains(), n))


def test_ee_options_default_equals_python_defaults(lib):
    o = cp.uvms_ee_options()
    lib.uvms_ee_options_default(C.byref(o))
    assert bytes(o) == bytes(cp.ee_options_from())


def test_gains_from_broadcasts_and_checks_shapes():
    g = cp.gains_from(Gains(C1=np.arange(10.0), adaptive=True), 10)
    assert list(cp.view(g.C1)[:10]) == list(range(10)) and g.adaptive == 1
    assert np.all(cp.view(g.Kp)[:10] == 1.0) and np.all(cp.view(g.Kp)[10:] == 0.0)
    with pytest.raises(ValueError, match="C2"):
        cp.gains_from(Gains(C2=np.ones(3)), 10)


def test_dump_params_and_bench_core_run(lib, tmp_path):
    params = PRESETS["alpha5"]
    path = cp.dump_params(tmp_path / "alpha5.bin", params, Gains(K_bw=3.0), controller="smc_bl", h=0.005)
    raw = path.read_bytes()
    assert raw[:8] == cp.DUMP_MAGIC
    body = raw[16:16 + C.sizeof(cp.uvms_params)]
    assert body == bytes(cp.params_from_uvms(params))
    exe = cp.build_bench(tmp_path)
    res = subprocess.run([str(exe), str(path), "200"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "uvms_ctrl_step:" in res.stdout and "ns/step" in res.stdout, res.stdout
    assert "controller type 3, m = 4, n_thr = 8, h = 0.005 s, 200 steps" in res.stdout
    (tmp_path / "bad.bin").write_bytes(raw[:100])
    res = subprocess.run([str(exe), str(tmp_path / "bad.bin")], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "truncated" in res.stderr


# --------------------------------------------------------------------------- report
def test_zz_report_max_errors():
    """Prints the largest error measured per quantity (run with -s to see it)."""
    width = max((len(k) for k in MAX_ERR), default=10)
    print("\nC core vs numpy: largest errors (relative to max(1,|x|), or absolute for rigid-body)")
    for k in sorted(MAX_ERR):
        print(f"  {k:<{width}}  {MAX_ERR[k]:.2e}")
