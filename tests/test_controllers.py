"""The paper's law and observer on a perfect model (the plant IS the controller's model):
observer convergence, the Lyapunov argument of control-law.md, and the common interface."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uvms_fmu.controllers import (CONTROLLERS, Allocator, Gains, Measurement, Reference, dob_law,
                                  dob_rho_rate, make_controller, sat)
from uvms_fmu.errors import StateError, UVMSError
from uvms_fmu.kinematics import J_k_inv
from uvms_fmu.nominal import NominalModel
from uvms_fmu.preset import load_uvms

PARAMS = load_uvms()
MODEL = NominalModel(PARAMS)
N, M_J = MODEL.n, MODEL.m
XI0 = np.concatenate(([0.1, -0.2, 1.0, 0.02, -0.03, 0.4], PARAMS.arm.home))
D_CONST = np.array([3.0, -2.0, 5.0, 0.1, -0.3, 0.2, 0.05, -0.1, 0.08, 0.02])


def perfect_plant_rhs(xi, xidot, tau, d):
    """M(xi) xiddot + f(xi, xidot) = tau + d with the controller's own M, f."""
    task = MODEL.task(xi, xidot)
    return np.linalg.solve(task.M, tau + d - task.f)


def test_observer_estimates_constant_disturbance_within_1_percent_after_five_time_constants():
    gains = Gains(K_bw=4.0)
    ctrl = make_controller("dob", MODEL, gains, None, h=0.001)
    xi, xidot = XI0.copy(), np.zeros(N)
    ref = Reference(XI0.copy(), np.zeros(N), np.zeros(N))
    dt = 0.001
    t_end = 5.0 / gains.K_bw  # five observer time constants
    for _ in range(int(round(t_end / dt))):
        zeta = J_k_inv(xi[0:6], M_J) @ xidot
        out = ctrl.step(ref, Measurement(xi[0:6], zeta[0:6], xi[6:], zeta[6:]), dt)
        tau = ctrl.last_task.J_inv.T @ out.tau_b  # the task-space force actually applied

        def f(y):
            return np.concatenate((y[N:], perfect_plant_rhs(y[:N], y[N:], tau, D_CONST)))
        y = np.concatenate((xi, xidot))  # RK4 with the command held
        k1 = f(y); k2 = f(y + 0.5 * dt * k1); k3 = f(y + 0.5 * dt * k2); k4 = f(y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        xi, xidot = y[:N], y[N:]
    zeta = J_k_inv(xi[0:6], M_J) @ xidot
    out = ctrl.step(ref, Measurement(xi[0:6], zeta[0:6], xi[6:], zeta[6:]), dt)
    err = np.linalg.norm(out.d_hat - D_CONST) / np.linalg.norm(D_CONST)
    assert err < 0.01, f"observer error {err:.4f} after 5 time constants"
    # and it was not trivially right from the start: d_hat(0) = 0
    ctrl.reset()
    first = ctrl.step(ref, Measurement(XI0[0:6], np.zeros(6), XI0[6:], np.zeros(M_J)), dt)
    assert np.allclose(first.d_hat, 0.0)


def _closed_loop(gamma, k_obs, t_end=2.0, gamma_V=None, d=D_CONST / 10, rtol=1e-10):
    """Continuous-time closed loop of the law + observer on the perfect model; returns t, V."""
    g = Gains(C1=1.5, C2=0.5, Kp=1.0, sigma=0.05, phi=0.05)
    K = np.full(N, k_obs)  # K = k I: K M^-1 + M^-1 K is positive definite
    xi_d = XI0 + np.concatenate(([0.2, -0.1, 0.15, 0.05, -0.05, 0.2], [0.1, -0.1, 0.1, 0.2]))
    C1, C2, Kp, sig, phi = (np.full(N, v) for v in (g.C1, g.C2, g.Kp, g.sigma, g.phi))

    def parts(y):
        xi, xidot, rho, ie = y[:N], y[N:2 * N], y[2 * N:3 * N], y[3 * N:]
        task = MODEL.task(xi, xidot)
        e, edot = xi_d - xi, -xidot
        d_hat = rho + K * xidot
        tau, U = dob_law(task, e, edot, ie, np.zeros(N), d_hat, C1, C2, Kp, sig, phi)
        return task, e, d_hat, tau, U

    def rhs(t, y):
        task, e, d_hat, tau, U = parts(y)
        xiddot = np.linalg.solve(task.M, tau + d - task.f)
        return np.concatenate((y[N:2 * N], xiddot, dob_rho_rate(task, tau, d_hat, U, K, gamma), e))

    xidot0 = np.zeros(N)
    y0 = np.concatenate((XI0, xidot0, -K * xidot0, np.zeros(N)))
    ts = np.linspace(0.0, t_end, 401)
    sol = solve_ivp(rhs, (0, t_end), y0, t_eval=ts, rtol=rtol, atol=rtol * 1e-2, method="DOP853")
    assert sol.success
    gamma_V = gamma if gamma_V is None else gamma_V
    V = []
    for y in sol.y.T:
        _, _, d_hat, _, U = parts(y)
        dt_ = d - d_hat
        V.append(0.5 * U @ U + 0.5 / gamma_V * dt_ @ dt_)
    return ts, np.array(V)


@pytest.mark.parametrize("gamma", [1.0, 1e-3])
def test_lyapunov_function_never_increases(gamma):
    """V = 1/2 U'U + 1/(2 gamma) d~'d~ (gamma = 1: the paper's V) is non-increasing."""
    t, V = _closed_loop(gamma, k_obs=0.5)
    increase = np.max(np.diff(V))
    assert increase <= 1e-7 * V[0], f"V increased by {increase:.3e} (V0 = {V[0]:.3e})"
    assert V[-1] < (0.8 if gamma == 1.0 else 1.0) * V[0]  # and it really decreases


def test_lyapunov_check_would_catch_a_sign_error():
    """The same check fails when the observer's cross term has the wrong sign."""
    t, V = _closed_loop(-1.0, k_obs=0.5, t_end=0.3, gamma_V=1.0, rtol=1e-8)
    assert np.max(np.diff(V)) > 1e-7 * V[0]


def test_sat_is_sign_at_zero_width_and_linear_inside_boundary_layer():
    x = np.array([-2.0, -0.01, 0.0, 0.01, 2.0])
    assert np.array_equal(sat(x.copy(), np.zeros(5)), np.sign(x))
    assert np.allclose(sat(x.copy(), np.full(5, 0.1)), [-1, -0.1, 0, 0.1, 1])


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_controller_has_the_common_interface_and_holds_a_perfect_model(name):
    ctrl = make_controller(name, MODEL, Gains(), Allocator(PARAMS.vehicle), h=0.01)
    ref = Reference(XI0.copy(), np.zeros(N), np.zeros(N))
    out = ctrl.step(ref, Measurement(XI0[0:6], np.zeros(6), XI0[6:], np.zeros(M_J)), 0.01)
    assert out.esc.shape == (8,) and np.all(np.abs(out.esc) <= 1.0)
    assert out.tau_q.shape == (M_J,) and out.d_hat.shape == (N,) and out.e.shape == (N,)
    # at rest on the reference every law asks for the restoring forces only (f = G at rest)
    assert np.allclose(out.tau, ctrl.last_task.f, atol=1e-9)


def test_failed_thruster_gets_zero_and_the_wrench_is_reallocated():
    alloc = Allocator(PARAMS.vehicle)
    ctrl = make_controller("dob", MODEL, Gains(), alloc, h=0.01)
    alloc.set_failed(2)
    ref = Reference(XI0.copy(), np.zeros(N), np.zeros(N))
    out = ctrl.step(ref, Measurement(XI0[0:6], np.zeros(6), XI0[6:], np.zeros(M_J)), 0.01)
    assert out.thrust[2] == 0.0 and out.esc[2] == 0.0
    assert np.allclose(alloc.B @ out.thrust, out.tau_b[0:6])
    assert np.allclose(out.tau_b[0:6], (ctrl.last_task.J.T @ out.tau)[0:6], atol=1e-6)


def test_bad_names_and_steps_are_user_errors():
    with pytest.raises(UVMSError, match="controller 'mpc'"):
        make_controller("mpc", MODEL, Gains(), None, 0.01)
    ctrl = make_controller("dob", MODEL, Gains(), None, 0.004)
    ref = Reference(XI0.copy(), np.zeros(N), np.zeros(N))
    with pytest.raises(UVMSError, match="multiple of the internal step"):
        ctrl.step(ref, Measurement(XI0[0:6], np.zeros(6), XI0[6:], np.zeros(M_J)), 0.01)
    eta = XI0[0:6].copy()
    eta[4] = np.pi / 2
    with pytest.raises(StateError, match="pitch"):
        make_controller("dob", MODEL, Gains(), None, 0.01).step(
            ref, Measurement(eta, np.zeros(6), XI0[6:], np.zeros(M_J)), 0.01)
