"""The controller's model: the paper's block structure, its projection to the task space, and the
lumped disturbance definition."""

import numpy as np

from uvms_fmu.kinematics import J_k, J_k_dot, J_k_inv
from uvms_fmu.nominal import NominalModel, lumped_disturbance, scaled
from uvms_fmu.preset import load_uvms
from uvms_fmu.rigidbody import crba

P = load_uvms()
NM = NominalModel(P)
RNG = np.random.default_rng(7)


def _state():
    eta = np.concatenate((RNG.normal(size=3), RNG.uniform(-0.5, 0.5, 3)))
    q = RNG.uniform(0.3, 3.0, 4)
    return eta, q, RNG.normal(size=6) * 0.3, RNG.normal(size=4) * 0.3


def test_fast_sum_equals_the_paper_terms():
    for _ in range(10):
        eta, q, nu, qd = _state()
        bt = NM.body_terms(eta, q, nu, qd)
        M_b, h, G = NM.body_sum(eta, q, nu, qd)
        assert np.allclose(M_b, bt.M_b, atol=1e-12)
        assert np.allclose(h, bt.Cz + bt.Dz + bt.G_b + bt.F_b, atol=1e-10)
        assert np.allclose(G, bt.G_b, atol=1e-12)


def test_M_b_is_block_diagonal_and_keeps_the_diagonal_blocks_of_the_full_matrix():
    eta, q, nu, qd = _state()
    bt = NM.body_terms(eta, q, nu, qd)
    assert np.all(bt.M_b[0:6, 6:] == 0) and np.all(bt.M_b[6:, 0:6] == 0)
    full = crba(NM.chain, q)
    assert np.allclose(bt.M_b[6:, 6:], full[6:, 6:] + np.diag(NM.chain.armature))
    assert np.allclose(bt.M_b[0:6, 0:6], full[0:6, 0:6] + np.diag(P.vehicle.added_mass))


def test_task_projection_matches_control_law_md():
    for _ in range(5):
        eta, q, nu, qd = _state()
        zeta = np.concatenate((nu, qd))
        xi = np.concatenate((eta, q))
        J = J_k(eta, 4)
        task = NM.task(xi, J @ zeta)
        bt = NM.body_terms(eta, q, nu, qd)
        Ji = J_k_inv(eta, 4)
        assert np.allclose(Ji, np.linalg.inv(J))
        M = Ji.T @ bt.M_b @ Ji
        f = Ji.T @ (bt.Cz + bt.Dz + bt.G_b + bt.F_b - bt.M_b @ Ji @ J_k_dot(eta, zeta, 4) @ zeta)
        assert np.allclose(task.M, M) and np.allclose(task.f, f)
        # the body-form equation and the task-form equation agree for any acceleration
        zd = RNG.normal(size=10)
        xidd = J @ zd + J_k_dot(eta, zeta, 4) @ zeta
        lhs_b = bt.M_b @ zd + bt.Cz + bt.Dz + bt.G_b + bt.F_b
        assert np.allclose(Ji.T @ lhs_b, task.M @ xidd + task.f)


def test_J_k_dot_is_the_time_derivative_of_J_k():
    eta, q, nu, qd = _state()
    zeta = np.concatenate((nu, qd))
    dt = 1e-6
    etadot = J_k(eta, 0)[0:6, 0:6] @ nu
    num = (J_k(eta + dt * etadot, 4) - J_k(eta - dt * etadot, 4)) / (2 * dt)
    assert np.allclose(num, J_k_dot(eta, zeta, 4), atol=1e-7)


def test_lumped_disturbance_is_zero_for_the_model_itself_and_sees_mismatch():
    eta, q, nu, qd = _state()
    zeta = np.concatenate((nu, qd))
    xi = np.concatenate((eta, q))
    task = NM.task(xi, J_k(eta, 4) @ zeta)
    tau = RNG.normal(size=10)
    xidd = np.linalg.solve(task.M, tau - task.f)
    assert np.allclose(lumped_disturbance(task, xidd, tau), 0, atol=1e-9)
    other = NominalModel(scaled(P, damping=0.2)).task(xi, J_k(eta, 4) @ zeta)
    assert np.linalg.norm(lumped_disturbance(other, xidd, tau)) > 1e-3
