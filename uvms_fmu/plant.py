"""The plant ("truth") model: coupled floating-base vehicle + arm in zeta = [nu; qdot].

    M(q) zetadot + c_RB(zeta) + C_A(nu_r) nu_r + D(nu_r) nu_r + d_links + g(eta, q) + f_q
        = [B f_thr; tau_q] + [M_A nudot_c; 0]

- M(q) = M_RB(q) (CRBA over vehicle + links, payload included) + blockdiag(M_A, armature);
- c_RB: rigid-body Coriolis/centripetal forces of the whole chain (RNEA with zero acceleration);
- C_A(nu_r) nu_r = nu_r x* (M_A nu_r) and D(nu_r) nu_r = (D_l + D_q |nu_r|) nu_r on the vehicle's
  velocity relative to the current, nu_r = nu - [R_nb^T v_c; 0] (Fossen 2011, eqs. 10.1-10.3, with
  M_A nudot_c on the right for a current that is not constant in the body frame);
- d_links: Morison drag on each link (one cylinder per link, drag at the segment's midpoint on the
  velocity component normal to the segment, relative to the current);
- g(eta, q): weight and buoyancy of every body (vehicle, base link, links, payload);
- f_q: viscous joint friction;
- thrusters: normalised command c -> first-order lag -> T200 curve -> force along each thruster's axis.

State x = [eta (6), q (m), nu (6), qdot (m), c_act (n_thr)], integrated by fixed-step RK4. The current
is held constant over a step and advanced between steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import thrusters as thr
from .kinematics import J_k, cross, rot_rpy
from .preset import UVMSParams
from .rigidbody import (Chain, body_poses, build_chain, crba, end_effector_pose,
                        hydrostatic_wrenches, joint_transforms, rnea, velocities)


@dataclass(frozen=True)
class PlantSwitches:
    """Physics that can be switched off, for tests (energy conservation) and ablations."""

    damping: bool = True  # vehicle damping, link drag, joint friction
    hydrostatics: bool = True  # weight and buoyancy
    added_mass: bool = True


@dataclass
class PlantOutput:
    """What one evaluation of the dynamics says about the current state."""

    zetadot: np.ndarray  # (6+m,)
    tau_thrusters: np.ndarray  # (6,) body wrench actually applied by the thrusters
    thrust: np.ndarray  # (n_thr,) N


class PlantModel:
    """Constant part of the plant (parameters, chain, allocation matrix) and its dynamics."""

    def __init__(self, params: UVMSParams, switches: PlantSwitches = PlantSwitches()):
        self.params = params
        self.switches = switches
        self.chain: Chain = build_chain(params)
        self.m = params.n_joints
        self.B = thr.allocation_matrix(params.vehicle)
        v = params.vehicle
        self.M_A = np.diag(v.added_mass) if switches.added_mass else np.zeros((6, 6))
        self.D_l = v.linear_damping
        self.D_q = v.quadratic_damping
        self.effort = np.array([j.effort for j in params.arm.joints])

    def with_payload(self, mass: float) -> "PlantModel":
        return PlantModel(self.params.with_payload(mass), self.switches)

    # ----------------------------------------------------------------------------- pieces
    def mass_matrix(self, q: np.ndarray, tf=None) -> np.ndarray:
        M = crba(self.chain, q, tf)
        M[0:6, 0:6] += self.M_A
        M[6:, 6:] += np.diag(self.chain.armature)
        return M

    def _link_drag(self, tf, vs, R_nb, poses, v_c_ned) -> list[np.ndarray]:
        rho = self.params.env.rho
        out = [np.zeros(6)]
        for b in range(1, self.m + 1):
            L = self.chain.drag[b]
            mid = 0.5 * (L.seg_a + L.seg_b)
            seg = L.seg_b - L.seg_a
            length = float(np.linalg.norm(seg))
            u = seg / length
            R_nbody = R_nb @ poses[b][0]
            v_point = vs[b][:3] + cross(vs[b][3:], mid) - R_nbody.T @ v_c_ned
            v_perp = v_point - (v_point @ u) * u
            F = -0.5 * rho * L.drag_cd * L.diameter * length * np.linalg.norm(v_perp) * v_perp
            out.append(np.concatenate((F, cross(mid, F))))
        return out

    def bias(self, eta, q, nu, qd, v_c_ned, nudot_c=None) -> np.ndarray:
        """All forces on the left-hand side except M zetadot, minus the current's M_A nudot_c."""
        ch, sw, env = self.chain, self.switches, self.params.env
        tf = joint_transforms(ch, q)
        poses = body_poses(ch, q, tf)
        R_nb = rot_rpy(eta[3:6])
        f_ext = [np.zeros(6) for _ in range(self.m + 1)]
        if sw.hydrostatics:
            # external wrenches enter RNEA with a minus sign: hydrostatics act on the body
            for b, w in enumerate(hydrostatic_wrenches(ch, R_nb, poses, env.g, env.rho)):
                f_ext[b] = f_ext[b] + w
        if sw.damping:
            vs = velocities(ch, tf, nu, qd)
            for b, w in enumerate(self._link_drag(tf, vs, R_nb, poses, v_c_ned)):
                f_ext[b] = f_ext[b] + w
        h = rnea(ch, q, nu, qd, np.zeros(6), np.zeros(self.m), f_ext, tf)
        nu_c = np.concatenate((R_nb.T @ v_c_ned, np.zeros(3)))
        nu_r = nu - nu_c
        if sw.added_mass:
            a = self.M_A @ nu_r
            h[0:6] += np.concatenate((cross(nu_r[3:], a[:3]),
                                      cross(nu_r[3:], a[3:]) + cross(nu_r[:3], a[:3])))
            if nudot_c is None:
                # current constant in NED: d/dt (R^T v_c) = -omega x (R^T v_c)
                nudot_c = np.concatenate((-cross(nu[3:], nu_c[:3]), np.zeros(3)))
            h[0:6] -= self.M_A @ nudot_c
        if sw.damping:
            h[0:6] += (self.D_l + self.D_q * np.abs(nu_r)) * nu_r
            h[6:] += ch.friction * qd
        return h

    def thrust_forces(self, c_act: np.ndarray) -> np.ndarray:
        return thr.force_from_command(self.params.vehicle, c_act)

    def dynamics(self, eta, q, nu, qd, c_act, tau_q, v_c_ned) -> PlantOutput:
        f = self.thrust_forces(c_act)
        tau_v = self.B @ f
        tau = np.concatenate((tau_v, np.clip(tau_q, -self.effort, self.effort)))
        M = self.mass_matrix(q)
        zetadot = np.linalg.solve(M, tau - self.bias(eta, q, nu, qd, v_c_ned))
        return PlantOutput(zetadot, tau_v, f)

    def kinetic_energy(self, q, nu, qd) -> float:
        zeta = np.concatenate((nu, qd))
        return 0.5 * zeta @ self.mass_matrix(q) @ zeta

    def end_effector_ned(self, eta, q) -> np.ndarray:
        _, p = end_effector_pose(self.chain, q)
        return eta[0:3] + rot_rpy(eta[3:6]) @ p


class Plant:
    """The plant with its state, stepped by fixed-step RK4.

    Inputs per step: normalised ESC commands c_cmd in [-1, 1] (one per thruster) and joint torques.
    """

    def __init__(self, model: PlantModel, eta0, q0, nu0=None, qd0=None):
        self.model = model
        m, nt = model.m, model.B.shape[1]
        self.m, self.nt = m, nt
        self.eta = np.array(eta0, dtype=float)
        self.q = np.array(q0, dtype=float)
        self.nu = np.zeros(6) if nu0 is None else np.array(nu0, dtype=float)
        self.qd = np.zeros(m) if qd0 is None else np.array(qd0, dtype=float)
        self.c_act = np.zeros(nt)
        self.t = 0.0
        self.last = None  # PlantOutput at the start of the last step

    @property
    def x(self) -> np.ndarray:
        return np.concatenate((self.eta, self.q, self.nu, self.qd, self.c_act))

    def _unpack(self, x):
        m, nt = self.m, self.nt
        return x[0:6], x[6:6 + m], x[6 + m:12 + m], x[12 + m:12 + 2 * m], x[12 + 2 * m:12 + 2 * m + nt]

    def derivative(self, x, c_cmd, tau_q, v_c_ned):
        eta, q, nu, qd, c_act = self._unpack(x)
        out = self.model.dynamics(eta, q, nu, qd, c_act, tau_q, v_c_ned)
        etadot = J_k(eta, 0)[0:6, 0:6] @ nu
        lag = self.model.params.vehicle.thruster_lag
        cdot = (np.clip(c_cmd, -1.0, 1.0) - c_act) / lag
        return np.concatenate((etadot, qd, out.zetadot, cdot)), out

    def step(self, dt: float, c_cmd, tau_q, v_c_ned=np.zeros(3)) -> PlantOutput:
        """Advance by dt (RK4, inputs and current held). Returns the dynamics at the step's start."""
        c_cmd = np.asarray(c_cmd, dtype=float)
        tau_q = np.asarray(tau_q, dtype=float)
        x = self.x
        k1, out = self.derivative(x, c_cmd, tau_q, v_c_ned)
        k2, _ = self.derivative(x + 0.5 * dt * k1, c_cmd, tau_q, v_c_ned)
        k3, _ = self.derivative(x + 0.5 * dt * k2, c_cmd, tau_q, v_c_ned)
        k4, _ = self.derivative(x + dt * k3, c_cmd, tau_q, v_c_ned)
        x = x + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        self.eta, self.q, self.nu, self.qd, self.c_act = (a.copy() for a in self._unpack(x))
        self.t += dt
        self.last = out
        return out
