"""The controller's own model of the UVMS, as the paper has it (its eqs. 1-4).

Body form, in zeta = [nu; qdot]:  M_b zetadot + C_b zeta + D_b zeta + G_b + F_b = tau_b (+ tau_dis_b)

- M_b = diag(M_v, M_m(q)): the vehicle block is the composite rigid-body inertia of vehicle + arm seen
  at the vehicle frame plus the vehicle's added mass, the arm block is the arm's joint-space inertia
  (with armature); the off-diagonal vehicle-arm inertia coupling is dropped, as in the paper, and is
  therefore part of the lumped disturbance;
- C_b zeta: the vehicle's rigid-body and added-mass Coriolis terms, nu x* (M_v nu), and the arm's own
  fixed-base Coriolis terms;
- D_b zeta: the vehicle's linear + quadratic damping on nu (the controller does not know the current)
  and viscous joint friction;
- G_b: weight and buoyancy of every body, as generalised forces;
- F_b: the interactive velocity-dependent forces between vehicle and arm, i.e. the whole chain's
  rigid-body bias minus the two blocks of C_b above.

Task space (control-law.md): xi = [eta; q], xidot = J_k zeta,
  M = J^-T M_b J^-1,  f = J^-T (C_b zeta + D_b zeta + G_b + F_b - M_b J^-1 Jdot zeta),
which is C xidot + D xidot + G + F with C = J^-T (C_b - M_b J^-1 Jdot) J^-1 etc.
The nominal parameters may differ from the plant's (model mismatch): build it from other presets or
scale its hydrodynamic coefficients.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .kinematics import J_k, J_k_dot, J_k_inv, rot_rpy
from .preset import UVMSParams
from .rigidbody import body_poses, build_chain, crba, hydrostatic_wrenches, joint_transforms, rnea
from .rigidbody import cross_force


@dataclass(frozen=True)
class TaskModel:
    """The task-space model at one state."""

    M: np.ndarray  # (n, n)
    f: np.ndarray  # (n,)
    J: np.ndarray  # J_k
    J_inv: np.ndarray
    G: np.ndarray  # (n,) task-space restoring forces J^-T G_b (for the PID's compensation)


@dataclass(frozen=True)
class BodyTerms:
    M_b: np.ndarray
    Cz: np.ndarray  # C_b zeta
    Dz: np.ndarray  # D_b zeta
    G_b: np.ndarray
    F_b: np.ndarray


def scaled(params: UVMSParams, added_mass=1.0, damping=1.0) -> UVMSParams:
    """A copy of `params` with the vehicle's added mass and damping scaled (a mismatch knob)."""
    v = params.vehicle
    v2 = replace(v, added_mass=v.added_mass * added_mass, linear_damping=v.linear_damping * damping,
                 quadratic_damping=v.quadratic_damping * damping)
    return replace(params, vehicle=v2)


class NominalModel:
    def __init__(self, params: UVMSParams):
        self.params = params
        self.chain = build_chain(params)
        self.m = params.n_joints
        self.n = 6 + self.m
        v = params.vehicle
        self.M_A = np.diag(v.added_mass)
        self.D_l, self.D_q = v.linear_damping, v.quadratic_damping

    def body_terms(self, eta, q, nu, qd) -> BodyTerms:
        ch, m, env = self.chain, self.m, self.params.env
        tf = joint_transforms(ch, q)
        M_rb = crba(ch, q, tf)
        M_b = np.zeros((self.n, self.n))
        M_v_rb = M_rb[0:6, 0:6]
        M_b[0:6, 0:6] = M_v_rb + self.M_A
        M_b[6:, 6:] = M_rb[6:, 6:] + np.diag(ch.armature)
        zero6, zerom = np.zeros(6), np.zeros(m)
        c_vehicle = cross_force(nu, M_v_rb @ nu) + cross_force(nu, self.M_A @ nu)
        c_arm = rnea(ch, q, zero6, qd, zero6, zerom, None, tf)[6:]
        Cz = np.concatenate((c_vehicle, c_arm))
        c_full = rnea(ch, q, nu, qd, zero6, zerom, None, tf)
        F_b = c_full - np.concatenate((cross_force(nu, M_v_rb @ nu), c_arm))
        Dz = np.concatenate(((self.D_l + self.D_q * np.abs(nu)) * nu, ch.friction * qd))
        poses = body_poses(ch, q, tf)
        w = hydrostatic_wrenches(ch, rot_rpy(eta[3:6]), poses, env.g, env.rho)
        G_b = rnea(ch, q, zero6, zerom, zero6, zerom, w, tf)
        return BodyTerms(M_b, Cz, Dz, G_b, F_b)

    def task(self, xi, xidot) -> TaskModel:
        """M and f of the paper's eq. (4) at xi, xidot. Raises StateError at pitch = +-90 deg."""
        m = self.m
        eta, q = xi[0:6], xi[6:]
        J = J_k(eta, m)
        J_inv = J_k_inv(eta, m)
        zeta = J_inv @ xidot
        M_b, h_b, G_b = self.body_sum(eta, q, zeta[0:6], zeta[6:])
        Jd = J_k_dot(eta, zeta, m)
        JiT = J_inv.T
        M = JiT @ M_b @ J_inv
        f = JiT @ (h_b - M_b @ (J_inv @ (Jd @ zeta)))
        return TaskModel(0.5 * (M + M.T), f, J, J_inv, JiT @ G_b)

    def body_sum(self, eta, q, nu, qd):
        """(M_b, C_b zeta + D_b zeta + G_b + F_b, G_b) with two RNEA passes instead of four.

        The sum telescopes: Cz + F_b = whole-chain rigid-body bias + nu x* (M_A nu), so it equals
        `body_terms` summed (tests/test_nominal.py checks that).
        """
        ch, m, env = self.chain, self.m, self.params.env
        tf = joint_transforms(ch, q)
        M_rb = crba(ch, q, tf)
        M_b = np.zeros((self.n, self.n))
        M_b[0:6, 0:6] = M_rb[0:6, 0:6] + self.M_A
        M_b[6:, 6:] = M_rb[6:, 6:] + np.diag(ch.armature)
        zero6, zerom = np.zeros(6), np.zeros(m)
        w = hydrostatic_wrenches(ch, rot_rpy(eta[3:6]), body_poses(ch, q, tf), env.g, env.rho)
        G_b = rnea(ch, q, zero6, zerom, zero6, zerom, w, tf)
        h = rnea(ch, q, nu, qd, zero6, zerom, None, tf) + G_b
        h[0:6] += cross_force(nu, self.M_A @ nu) + (self.D_l + self.D_q * np.abs(nu)) * nu
        h[6:] += ch.friction * qd
        return M_b, h, G_b


def lumped_disturbance(task: TaskModel, xiddot: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The true lumped disturbance d of M xiddot + f = tau + d, given the true task acceleration."""
    return task.M @ xiddot + task.f - tau
