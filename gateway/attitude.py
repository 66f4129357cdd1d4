"""Attitude conversions at the MAVLink edge, pure functions (Fossen's zyx convention, rad).

MAVLink quaternions (ODOMETRY.q, SET_ATTITUDE_TARGET.q, ATTITUDE_QUATERNION) are ``[w, x, y, z]``,
Hamilton, and rotate the body frame (FRD) into the local frame (NED): ``v_ned = q * v_body * q^-1``.
The FMU's attitude is the Euler angles of eta = [x y z phi theta psi], the zyx (yaw, pitch, roll)
sequence of Fossen (2021) eq. 2.18: R = Rz(psi) Ry(theta) Rx(phi). Both describe the same rotation:

    quaternion_from_euler(phi, theta, psi) = qz(psi) * qy(theta) * qx(phi)

and :func:`euler_from_quaternion` inverts it (pitch in [-pi/2, pi/2], roll and yaw in (-pi, pi]).

Body rates (p, q, r) and Euler-angle rates are related by Fossen eq. 2.28-2.29,
``d/dt [phi theta psi] = T(theta, phi) [p q r]``; :func:`body_rates_from_euler_rates` is T^-1.
"""

from __future__ import annotations

import math
from typing import Sequence


def euler_from_quaternion(q: Sequence[float]) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in rad of a MAVLink quaternion [w, x, y, z] (normalised first).

    Raises ValueError for a quaternion of (near) zero norm or with non-finite entries.
    """
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not (math.isfinite(n) and n > 1e-9):
        raise ValueError(f"quaternion: expected finite entries with a norm > 0, got {list(q)!r}")
    w, x, y, z = w / n, x / n, y / n, z / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else -1.0 if s < -1.0 else s)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """MAVLink quaternion [w, x, y, z] of the zyx Euler angles (rad); w >= 0 is not enforced."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def body_rates_from_euler_rates(roll: float, pitch: float, droll: float, dpitch: float,
                                dyaw: float) -> tuple[float, float, float]:
    """Body rates (p, q, r) in rad/s from Euler-angle rates at attitude (roll, pitch): T^-1 of Fossen
    eq. 2.29 (defined for every pitch, unlike T itself)."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return (droll - sp * dyaw,
            cr * dpitch + sr * cp * dyaw,
            -sr * dpitch + cr * cp * dyaw)


def wrap_angle(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
