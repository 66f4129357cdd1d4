"""Floating-base rigid-body algorithms for the vehicle + serial arm, in spatial algebra.

Spatial vectors are ordered [linear; angular] like Fossen's nu and Pinocchio, expressed in a body's
own frame at that frame's origin. Body 0 is the vehicle (with the arm's base link rigidly attached),
bodies 1..m are the arm links, each carried by one revolute joint. Like Pinocchio, a constant
:class:`Chain` is built once from the parameters and the algorithms are free functions over it:

- :func:`crba`  - the joint-space mass matrix M_RB(q) of the whole chain (Featherstone's CRBA),
- :func:`rnea`  - inverse dynamics with external wrenches (Featherstone's RNEA, floating base),
- :func:`forward_kinematics` - link poses and spatial velocities.

References: R. Featherstone, Rigid Body Dynamics Algorithms, Springer 2008, ch. 2, 5, 6, 9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .kinematics import cross, rot_axis, rot_rpy, skew
from .preset import Body, UVMSParams


def spatial_inertia(mass: float, com: np.ndarray, inertia_com: np.ndarray) -> np.ndarray:
    """6x6 inertia about the frame origin for [linear; angular] ordering."""
    S = skew(com)
    I = np.zeros((6, 6))
    I[0:3, 0:3] = mass * np.eye(3)
    I[0:3, 3:6] = -mass * S
    I[3:6, 0:3] = mass * S
    I[3:6, 3:6] = inertia_com - mass * (S @ S)
    return I


def plucker(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Motion transform child <- parent for a child frame at p with orientation R (in parent)."""
    E = R.T
    X = np.zeros((6, 6))
    X[0:3, 0:3] = E
    X[0:3, 3:6] = -E @ skew(p)
    X[3:6, 3:6] = E
    return X


def cross_motion(v: np.ndarray, m: np.ndarray) -> np.ndarray:
    """v x m for motion vectors."""
    return np.concatenate((cross(v[3:], m[:3]) + cross(v[:3], m[3:]), cross(v[3:], m[3:])))


def cross_force(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """v x* f for force vectors (wrenches [force; torque])."""
    return np.concatenate((cross(v[3:], f[:3]), cross(v[3:], f[3:]) + cross(v[:3], f[:3])))


@dataclass(frozen=True)
class Hydro:
    """Weight at `com` and buoyancy at `cob` of one rigid piece, in its body's frame."""

    mass: float
    com: np.ndarray
    volume: float
    cob: np.ndarray


@dataclass(frozen=True)
class Chain:
    m: int
    inertia: tuple[np.ndarray, ...]  # (m+1) spatial inertias, rigid body only
    fixed_R: tuple[np.ndarray, ...]  # (m) joint frame orientation at q = 0, in the parent frame
    fixed_p: tuple[np.ndarray, ...]  # (m) joint frame origin, in the parent frame
    axis: tuple[np.ndarray, ...]  # (m) unit joint axes, in the joint frame
    armature: np.ndarray  # (m,)
    friction: np.ndarray  # (m,)
    hydro: tuple[tuple[Hydro, ...], ...]  # per body
    drag: tuple[Body | None, ...]  # per body: Morison cylinder (None for the vehicle)
    ee_R: np.ndarray  # end-effector frame in the last link's frame
    ee_p: np.ndarray


def _pose_of_body(body: Body) -> Hydro:
    return Hydro(body.mass, body.com, body.volume, body.cob)


def build_chain(params: UVMSParams) -> Chain:
    """The constant model of the vehicle + arm (+ payload at the end effector)."""
    v, arm = params.vehicle, params.arm
    R_mount, p_mount = rot_rpy(arm.mount_rpy), arm.mount_xyz
    # Vehicle rigid body + the arm's base link fixed at the mount.
    I0 = spatial_inertia(v.mass, v.r_g, v.inertia)
    Xm = plucker(R_mount, p_mount)
    base = arm.base
    I0 = I0 + Xm.T @ spatial_inertia(base.mass, base.com, base.inertia) @ Xm
    hydro0 = (Hydro(v.mass, v.r_g, v.volume, v.r_b),
              Hydro(base.mass, p_mount + R_mount @ base.com, base.volume, p_mount + R_mount @ base.cob))
    inertias, hydros, drags = [I0], [hydro0], [None]
    fixed_R, fixed_p = [], []
    for i, j in enumerate(arm.joints):
        if i == 0:
            fixed_R.append(R_mount @ rot_rpy(j.rpy))
            fixed_p.append(p_mount + R_mount @ j.xyz)
        else:
            fixed_R.append(rot_rpy(j.rpy))
            fixed_p.append(j.xyz.copy())
        L = j.link
        inertias.append(spatial_inertia(L.mass, L.com, L.inertia))
        hydros.append((_pose_of_body(L),))
        drags.append(L)
    ee_R, ee_p = rot_rpy(arm.ee_rpy), arm.ee_xyz.copy()
    if params.payload_mass > 0:
        inertias[-1] = inertias[-1] + spatial_inertia(params.payload_mass, ee_p, np.zeros((3, 3)))
        hydros[-1] = hydros[-1] + (Hydro(params.payload_mass, ee_p, 0.0, ee_p),)
    return Chain(
        m=arm.n_joints, inertia=tuple(inertias), fixed_R=tuple(fixed_R), fixed_p=tuple(fixed_p),
        axis=tuple(j.axis for j in arm.joints),
        armature=np.array([j.armature for j in arm.joints]),
        friction=np.array([j.friction for j in arm.joints]),
        hydro=tuple(hydros), drag=tuple(drags), ee_R=ee_R, ee_p=ee_p)


def joint_transforms(chain: Chain, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(R_i, p_i): link i's frame in its parent's frame, for i = 1..m (list index i-1)."""
    return [(chain.fixed_R[i] @ rot_axis(chain.axis[i], q[i]), chain.fixed_p[i]) for i in range(chain.m)]


def body_poses(chain: Chain, q: np.ndarray, tf=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Each body's orientation and origin in the vehicle frame (body 0 = identity)."""
    tf = joint_transforms(chain, q) if tf is None else tf
    poses = [(np.eye(3), np.zeros(3))]
    for R, p in tf:
        Rp, pp = poses[-1]
        poses.append((Rp @ R, pp + Rp @ p))
    return poses


def end_effector_pose(chain: Chain, q: np.ndarray, poses=None) -> tuple[np.ndarray, np.ndarray]:
    """End-effector orientation and position in the vehicle frame."""
    poses = body_poses(chain, q) if poses is None else poses
    R, p = poses[-1]
    return R @ chain.ee_R, p + R @ chain.ee_p


def arm_jacobian(chain: Chain, q: np.ndarray, poses=None) -> np.ndarray:
    """d p_ee / d q in the vehicle frame (3 x m), for revolute joints."""
    poses = body_poses(chain, q) if poses is None else poses
    _, p_ee = end_effector_pose(chain, q, poses)
    J = np.zeros((3, chain.m))
    for i in range(chain.m):
        R, p = poses[i + 1]
        J[:, i] = cross(R @ chain.axis[i], p_ee - p)
    return J


def velocities(chain: Chain, tf, nu: np.ndarray, qd: np.ndarray) -> list[np.ndarray]:
    """Spatial velocity of every body in its own frame."""
    vs = [np.asarray(nu, dtype=float)]
    for i, (R, p) in enumerate(tf):
        vp = vs[-1]
        w = R.T @ vp[3:]
        lin = R.T @ (vp[:3] - cross(p, vp[3:]))
        vs.append(np.concatenate((lin, w + chain.axis[i] * qd[i])))
    return vs


def rnea(chain: Chain, q, nu, qd, a0, qdd, f_ext=None, tf=None) -> np.ndarray:
    """Generalised force [tau_base (6); tau_joints (m)] for accelerations (a0, qdd).

    a0 is nudot (the body-frame time derivative of nu, as in Fossen and Pinocchio's free flyer).
    f_ext: optional per-body external wrenches (body frame, at its origin), which are subtracted.
    Rigid-body inertia only (no added mass, no armature). The motion transform child <- parent
    (see `plucker`) is applied in its 3x3 blocks: lin' = R^T (lin - p x ang), ang' = R^T ang.
    """
    tf = joint_transforms(chain, q) if tf is None else tf
    m = chain.m
    v = [np.asarray(nu, dtype=float)]
    a = [np.asarray(a0, dtype=float)]
    for i, (R, p) in enumerate(tf):
        vp, ap, ax = v[-1], a[-1], chain.axis[i]
        RT = R.T
        w = RT @ vp[3:] + ax * qd[i]
        vi = np.concatenate((RT @ (vp[:3] - cross(p, vp[3:])), w))
        # a_i = X a_p + S qdd + v_i x (S qd), with S qd = [0; ax qd]
        sqd = ax * qd[i]
        ai = np.concatenate((RT @ (ap[:3] - cross(p, ap[3:])) + cross(vi[:3], sqd),
                             RT @ ap[3:] + ax * qdd[i] + cross(w, sqd)))
        v.append(vi)
        a.append(ai)
    f = []
    for b in range(m + 1):
        I = chain.inertia[b]
        fb = I @ a[b] + cross_force(v[b], I @ v[b])
        if f_ext is not None:
            fb = fb - f_ext[b]
        f.append(fb)
    tau = np.zeros(6 + m)
    for i in range(m, 0, -1):
        R, p = tf[i - 1]
        tau[6 + i - 1] = chain.axis[i - 1] @ f[i][3:]
        # f_parent += X^T f_i
        fl = R @ f[i][:3]
        f[i - 1] = f[i - 1] + np.concatenate((fl, R @ f[i][3:] + cross(p, fl)))
    tau[0:6] = f[0]
    return tau


def crba(chain: Chain, q, tf=None) -> np.ndarray:
    """Rigid-body joint-space mass matrix (6+m square) of the floating-base chain."""
    tf = joint_transforms(chain, q) if tf is None else tf
    m = chain.m
    X = [None] + [plucker(R, p) for R, p in tf]
    Ic = [I.copy() for I in chain.inertia]
    for i in range(m, 0, -1):
        Ic[i - 1] = Ic[i - 1] + X[i].T @ Ic[i] @ X[i]
    M = np.zeros((6 + m, 6 + m))
    M[0:6, 0:6] = Ic[0]
    for i in range(1, m + 1):
        F = Ic[i][:, 3:6] @ chain.axis[i - 1]  # Ic_i S_i with S_i = [0; axis]
        M[5 + i, 5 + i] = chain.axis[i - 1] @ F[3:]
        j = i
        while j > 0:
            F = X[j].T @ F
            j -= 1
            if j == 0:
                M[0:6, 5 + i] = F
                M[5 + i, 0:6] = F
            else:
                M[5 + j, 5 + i] = M[5 + i, 5 + j] = chain.axis[j - 1] @ F[3:]
    return M


def hydrostatic_wrenches(chain: Chain, R_nb: np.ndarray, poses, g: float, rho: float) -> list[np.ndarray]:
    """Weight and buoyancy of every body as wrenches in its own frame (at its origin)."""
    out = []
    for b, (Rv, _) in enumerate(poses):
        down = (R_nb @ Rv).T @ np.array([0.0, 0.0, 1.0])  # NED z (down) in body b's frame
        w = np.zeros(6)
        for h in chain.hydro[b]:
            Fw = h.mass * g * down
            Fb = -rho * g * h.volume * down
            w += np.concatenate((Fw + Fb, cross(h.com, Fw) + cross(h.cob, Fb)))
        out.append(w)
    return out


def potential_energy(chain: Chain, eta: np.ndarray, q: np.ndarray, g: float, rho: float) -> float:
    """Gravity + buoyancy potential (J): -m g z_com + rho g V z_cob, z down."""
    from .kinematics import rot_rpy as _rpy

    R_nb = _rpy(eta[3:6])
    U = 0.0
    for b, (Rv, pv) in enumerate(body_poses(chain, q)):
        for h in chain.hydro[b]:
            z_com = eta[2] + (R_nb @ (pv + Rv @ h.com))[2]
            z_cob = eta[2] + (R_nb @ (pv + Rv @ h.cob))[2]
            U += -h.mass * g * z_com + rho * g * h.volume * z_cob
    return U
