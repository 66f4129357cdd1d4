"""Thruster geometry, the T200 force curve and thrust allocation with saturation.

Conventions (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, 2nd ed., ch. 11.2):
body frame x fore, y starboard, z down; generalised force tau = [X Y Z K M N] (N, N m).
Thruster i sits at r_i (m, body frame) and, for a force u_i > 0 (N), pushes along the unit vector
d_i; its contribution to tau is u_i [d_i; r_i x d_i]. Stacking the columns gives the thrust
configuration matrix B (6 x n) with tau = B u.

Every function here is a plain function over arrays with a fixed number of loop passes and only
small dense linear algebra, so that the C core can follow it line by line.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # preset.py imports this module lazily; avoid a cycle at import time
    from .preset import VehicleParams

#: PWM (us) of a zero command and PWM change per unit command: PWM = PWM_CENTER + PWM_SPAN c.
PWM_CENTER = 1500.0
PWM_SPAN = 400.0

#: Relative eigenvalue threshold of the symmetric pseudo-inverse in :func:`allocate`.
PINV_RTOL = 1e-10
#: A force counts as violating a limit when it exceeds it by more than this (N).
LIMIT_TOL = 1e-9


# --------------------------------------------------------------------------- geometry
def allocation_matrix(vehicle: VehicleParams) -> np.ndarray:
    """Thrust configuration matrix B (6 x n): column i = [d_i; r_i x d_i].

    d_i is thruster i's unit direction (force for a positive command) and r_i its position (m), both
    in the body frame. With thruster forces u (N), the body wrench is tau = B u, ordered
    [X Y Z K M N] (N, N m).
    """
    n = vehicle.n_thrusters
    B = np.zeros((6, n))
    for i, t in enumerate(vehicle.thrusters):
        d = np.asarray(t.direction, dtype=float)
        r = np.asarray(t.position, dtype=float)
        B[0:3, i] = d
        B[3:6, i] = np.cross(r, d)
    return B


# --------------------------------------------------------------------------- T200 force curve
def pwm_from_command(c):
    """PWM pulse width (us) of a normalised ESC command c: PWM = 1500 + 400 c (not clipped)."""
    return PWM_CENTER + PWM_SPAN * np.asarray(c, dtype=float)


def command_from_pwm(pwm):
    """Normalised ESC command of a PWM pulse width (us): c = (PWM - 1500) / 400 (not clipped)."""
    return (np.asarray(pwm, dtype=float) - PWM_CENTER) / PWM_SPAN


def _as_output(x: np.ndarray, like):
    """A Python float for a scalar input, else the array."""
    return float(x) if np.ndim(like) == 0 else x


def force_from_command(vehicle: VehicleParams, c):
    """Thrust force (N) of a normalised ESC command c (dimensionless, clipped to [-1, 1]).

    PWM = 1500 + 400 c us, then piecewise-linear interpolation over (vehicle.curve_pwm,
    vehicle.curve_force); PWM outside the curve's range takes the end force. Inside the deadband
    (the curve's zero-force points, 1472-1528 us for the T200) the force is 0. Works element-wise on
    arrays; a scalar gives a float.
    """
    c_arr = np.clip(np.asarray(c, dtype=float), -1.0, 1.0)
    pwm = pwm_from_command(c_arr)
    f = np.interp(pwm, vehicle.curve_pwm, vehicle.curve_force)
    return _as_output(f, c)


def _branches(vehicle: VehicleParams) -> tuple[int, int]:
    """Indices (i_lo, i_up) of the lower and upper deadband edges of the force curve.

    i_lo is the first curve point with force >= 0, i_up the last one with force <= 0. The negative
    branch is points [0, i_lo], the positive branch points [i_up, end]; on each branch the force must
    be strictly increasing for the inverse to be unique (true for the shipped T200 curve).
    """
    force = vehicle.curve_force
    i_lo = int(np.argmax(force >= 0.0))  # the curve ends positive, so this exists
    i_up = int(len(force) - 1 - np.argmax(force[::-1] <= 0.0))  # the curve starts negative
    return i_lo, i_up


# |f| <= F_ZERO is "no thrust": c = 0. Without the band, a force that is 0 up to round-off
# (+-1e-17 N, e.g. an allocation at rest) would pick a deadband edge (+-0.07) by its sign.
F_ZERO = 1e-9  # N


def command_from_force(vehicle: VehicleParams, f):
    """Normalised ESC command (in [-1, 1]) that produces thrust force f (N): the inverse curve.

    f > F_ZERO interpolates on the positive branch, which starts at the upper deadband edge
    (1528 us); f < -F_ZERO on the negative branch, which ends at the lower deadband edge (1472 us);
    |f| <= F_ZERO (1e-9 N: zero up to round-off) gives 0.0.
    Forces at or beyond the curve's ends (see :func:`thrust_limits`) give c = +1 / -1. Works
    element-wise on arrays; a scalar gives a float.
    """
    f_arr = np.asarray(f, dtype=float)
    pwm_curve, force_curve = vehicle.curve_pwm, vehicle.curve_force
    i_lo, i_up = _branches(vehicle)

    pwm_pos = np.interp(f_arr, force_curve[i_up:], pwm_curve[i_up:])
    pwm_neg = np.interp(f_arr, force_curve[:i_lo + 1], pwm_curve[:i_lo + 1])
    c = np.where(f_arr > F_ZERO, command_from_pwm(pwm_pos),
                 np.where(f_arr < -F_ZERO, command_from_pwm(pwm_neg), 0.0))
    c = np.where(f_arr >= force_curve[-1], 1.0, c)
    c = np.where(f_arr <= force_curve[0], -1.0, c)
    c = np.clip(c, -1.0, 1.0)
    return _as_output(c, f)


def thrust_limits(vehicle: VehicleParams) -> tuple[float, float]:
    """Per-thruster force limits (f_min, f_max) in N: the curve's end forces (T200: -39.9, +51.5)."""
    return float(vehicle.curve_force[0]), float(vehicle.curve_force[-1])


# --------------------------------------------------------------------------- allocation
@dataclass(frozen=True)
class Allocation:
    """Result of :func:`allocate_report`.

    u: (n,) thruster forces (N); disabled thrusters are exactly 0.
    tau_achieved: (6,) body wrench B u actually produced (N, N m).
    saturated: (n,) bool, True where the force sits at f_min or f_max (clamped by the allocator).
    iterations: number of weighted pseudo-inverse solves used (1 .. n).
    """

    u: np.ndarray
    tau_achieved: np.ndarray
    saturated: np.ndarray
    iterations: int


def _limits(x, n: int, name: str) -> np.ndarray:
    """A scalar or (n,) limit as an (n,) float array."""
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"allocate: {name} must be a scalar or have shape ({n},), got shape {arr.shape}")
    return arr.copy()


def _sym_pinv(A: np.ndarray) -> np.ndarray:
    """Pseudo-inverse of a symmetric positive semi-definite matrix (eigenvalues below
    PINV_RTOL * largest eigenvalue are treated as zero)."""
    w, V = np.linalg.eigh(A)
    w_max = max(float(w[-1]), 0.0)
    inv_w = np.zeros_like(w)
    keep = w > PINV_RTOL * w_max
    inv_w[keep] = 1.0 / w[keep]
    return (V * inv_w) @ V.T


def allocate_report(B: np.ndarray, tau: np.ndarray, f_min, f_max,
                    enabled: np.ndarray | None = None,
                    weights: np.ndarray | None = None) -> Allocation:
    """Thruster forces for a desired body wrench, with saturation handled by redistribution.

    B: (6, n) thrust configuration matrix (:func:`allocation_matrix`).
    tau: (6,) desired wrench [X Y Z K M N] (N, N m).
    f_min, f_max: force limits (N), scalars or (n,) arrays, f_min <= f_max.
    enabled: (n,) bool, False for a disabled/failed thruster (gets exactly 0, excluded from B);
        default all enabled.
    weights: (n,) positive cost weights W = diag(weights); default all 1. A larger weight makes a
        thruster work less.

    Algorithm (fixed, deterministic; at most n passes):
      free = enabled thrusters, tau_r = tau.
      repeat:
        u_free = W^-1 B_f^T (B_f W^-1 B_f^T)^+ tau_r    (weighted least-squares, minimum norm)
        if every u_free lies within [f_min, f_max] (+-LIMIT_TOL): accept, stop.
        else clamp the most violating thruster(s) (largest excess over its limit, ties within
        LIMIT_TOL clamped together) to that limit, remove them from the free set and subtract
        their contribution from tau_r.
      If no free thruster is left, the clamped forces stand. A final clip to the limits is a guard
      against rounding.
    Without saturation B u = tau whenever the enabled thrusters span the demanded wrench; otherwise
    the unreachable part is distributed in the least-squares sense over the remaining thrusters.
    That least-squares step weighs the wrench components in their own units (N and N m) alike, so
    an infeasible roll or pitch demand leaks a little into other axes (BlueROV2 Heavy: a roll demand
    1.5x its 34.8 N m capacity gives about 1.4 N sway and 3.6 N heave); an infeasible pure force
    or yaw demand saturates at its maximum with the other axes held at zero.
    """
    B = np.asarray(B, dtype=float)
    if B.ndim != 2 or B.shape[0] != 6:
        raise ValueError(f"allocate: B must have shape (6, n), got shape {B.shape}")
    n = B.shape[1]
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (6,):
        raise ValueError(f"allocate: tau must have shape (6,), got shape {tau.shape}")
    lo = _limits(f_min, n, "f_min")
    hi = _limits(f_max, n, "f_max")
    if np.any(lo > hi):
        raise ValueError(f"allocate: f_min must be <= f_max, got f_min={lo.tolist()} f_max={hi.tolist()}")
    if enabled is None:
        enabled = np.ones(n, dtype=bool)
    else:
        enabled = np.asarray(enabled, dtype=bool)
        if enabled.shape != (n,):
            raise ValueError(f"allocate: enabled must have shape ({n},), got shape {enabled.shape}")
    if weights is None:
        weights = np.ones(n)
    else:
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (n,) or not np.all(weights > 0) or not np.all(np.isfinite(weights)):
            raise ValueError(f"allocate: weights must be {n} finite values > 0, got {weights.tolist()}")

    u = np.zeros(n)
    free = enabled.copy()
    saturated = np.zeros(n, dtype=bool)
    tau_r = tau.copy()
    iterations = 0
    for _ in range(n):  # every pass that does not stop fixes at least one thruster
        if not np.any(free):
            break
        iterations += 1
        idx = np.flatnonzero(free)
        Bf = B[:, idx]
        w_inv = 1.0 / weights[idx]
        A = (Bf * w_inv) @ Bf.T  # B_f W^-1 B_f^T, 6 x 6 symmetric
        uf = w_inv * (Bf.T @ (_sym_pinv(A) @ tau_r))

        excess = np.maximum(uf - hi[idx], lo[idx] - uf)  # > 0 where a limit is violated
        worst = float(excess.max())
        if worst <= LIMIT_TOL:
            u[idx] = uf
            break
        for j, k in enumerate(idx):
            if excess[j] >= worst - LIMIT_TOL:  # the most violating one(s)
                u[k] = hi[k] if uf[j] > hi[k] else lo[k]
                tau_r = tau_r - B[:, k] * u[k]
                free[k] = False
                saturated[k] = True

    u_clipped = np.where(enabled, np.clip(u, lo, hi), 0.0)  # guard; changes nothing normally
    saturated |= u_clipped != u
    u = u_clipped
    return Allocation(u=u, tau_achieved=B @ u, saturated=saturated, iterations=iterations)


def allocate(B: np.ndarray, tau: np.ndarray, f_min, f_max,
             enabled: np.ndarray | None = None,
             weights: np.ndarray | None = None) -> np.ndarray:
    """Thruster forces u (n,) in N for the desired wrench tau (6,); see :func:`allocate_report`."""
    return allocate_report(B, tau, f_min, f_max, enabled, weights).u
