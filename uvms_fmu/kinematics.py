"""Rotations, Fossen's J(eta), the task-space Jacobian J_k and its derivative.

Conventions (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., ch. 2):
NED inertial frame; body frame x fore, y starboard, z down; eta = [x y z phi theta psi] (m, rad);
nu = [u v w p q r] (m/s, rad/s). R_nb = Rz(psi) Ry(theta) Rx(phi) maps body to NED coordinates.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import StateError

#: |pitch| beyond which J_k is treated as singular (89 deg)
PITCH_LIMIT = math.radians(89.0)


def cross(a, b) -> np.ndarray:
    """a x b for 3-vectors (numpy.cross is ~20x slower on small vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def skew(v: np.ndarray) -> np.ndarray:
    """S(v) with S(v) w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_rpy(rpy) -> np.ndarray:
    """Rz(yaw) Ry(pitch) Rx(roll): Fossen's R_nb(Theta), also the URDF rpy convention."""
    return rot_z(rpy[2]) @ rot_y(rpy[1]) @ rot_x(rpy[0])


def rot_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues: rotation by `angle` about the unit vector `axis`."""
    k = skew(axis)
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def check_pitch(theta: float) -> None:
    if not abs(theta) < PITCH_LIMIT:
        raise StateError(
            f"pitch theta = {math.degrees(theta):.3f} deg: expected |theta| < "
            f"{math.degrees(PITCH_LIMIT):.0f} deg (J_k is singular at +-90 deg)")


def T_theta(phi: float, theta: float) -> np.ndarray:
    """Thetadot = T(Theta) omega_b (Fossen eq. 2.41)."""
    cp, sp = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


def T_theta_inv(phi: float, theta: float) -> np.ndarray:
    """omega_b = T(Theta)^-1 Thetadot."""
    cp, sp = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    return np.array([[1.0, 0.0, -st], [0.0, cp, ct * sp], [0.0, -sp, ct * cp]])


def T_theta_dot(phi: float, theta: float, phidot: float, thetadot: float) -> np.ndarray:
    """d/dt T(Theta) along (phidot, thetadot)."""
    cp, sp = math.cos(phi), math.sin(phi)
    ct, st, tt = math.cos(theta), math.sin(theta), math.tan(theta)
    sec2 = 1.0 / (ct * ct)
    return np.array([
        [0.0, cp * tt * phidot + sp * sec2 * thetadot, -sp * tt * phidot + cp * sec2 * thetadot],
        [0.0, -sp * phidot, -cp * phidot],
        [0.0, cp / ct * phidot + sp * st * sec2 * thetadot, -sp / ct * phidot + cp * st * sec2 * thetadot],
    ])


def J_k(eta: np.ndarray, m: int) -> np.ndarray:
    """xidot = J_k zeta with xi = [eta; q], zeta = [nu; qdot]: blockdiag(R_nb, T_Theta, I_m)."""
    check_pitch(eta[4])
    J = np.eye(6 + m)
    J[0:3, 0:3] = rot_rpy(eta[3:6])
    J[3:6, 3:6] = T_theta(eta[3], eta[4])
    return J


def J_k_inv(eta: np.ndarray, m: int) -> np.ndarray:
    check_pitch(eta[4])
    J = np.eye(6 + m)
    J[0:3, 0:3] = rot_rpy(eta[3:6]).T
    J[3:6, 3:6] = T_theta_inv(eta[3], eta[4])
    return J


def J_k_dot(eta: np.ndarray, zeta: np.ndarray, m: int) -> np.ndarray:
    """d/dt J_k: Rdot = R S(omega), Tdot from T_theta_dot with Thetadot = T omega."""
    check_pitch(eta[4])
    omega = zeta[3:6]
    thetadot = T_theta(eta[3], eta[4]) @ omega
    Jd = np.zeros((6 + m, 6 + m))
    Jd[0:3, 0:3] = rot_rpy(eta[3:6]) @ skew(omega)
    Jd[3:6, 3:6] = T_theta_dot(eta[3], eta[4], thetadot[0], thetadot[1])
    return Jd


def wrap_angle(a):
    """Wrap to (-pi, pi]."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi
