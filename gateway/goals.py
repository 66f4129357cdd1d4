"""Goals and set points, pure: no bus, no FMU, no clock.

* :func:`goal_from_target` - a SET_POSITION_TARGET_LOCAL_NED's numbers -> a :class:`Goal`, or a
  :class:`GoalError` saying why it is not one (frame, type mask, non-finite values).
* :func:`vehicle_targets` - a vehicle goal -> target per task axis (yaw the short way round).
* :func:`min_jerk` and :class:`MinJerkMove` - the built-in minimum-jerk move of the set point
  (the same polynomial as uvms_fmu.planner.quintic and the planner FMU's quintic segments); a goal
  that arrives during a move is blended in (:func:`quintic_from`: from the present velocity and
  acceleration, no jump).
* :func:`hold_setpoint` - the set point latched when the gateway enters a failsafe "hold".

Task axes are 1-based as the FMU's ``xi_d[k]``: 1..3 x, y, z (m, NED), 4..6 phi, theta, psi (rad),
7.. the joints (rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

from .attitude import wrap_angle

MAV_FRAME_LOCAL_NED = 1
#: POSITION_TARGET_TYPEMASK bits (common.xml)
X_IGNORE, Y_IGNORE, Z_IGNORE = 1, 2, 4
YAW_IGNORE = 1024
AXIS_X, AXIS_Y, AXIS_Z, AXIS_PHI, AXIS_THETA, AXIS_PSI = 1, 2, 3, 4, 5, 6


class GoalError(ValueError):
    """Why a SET_POSITION_TARGET_LOCAL_NED is not a goal (the text goes to the gateway's errors)."""


@dataclass(frozen=True)
class Goal:
    """A goal position in NED (m) and yaw (rad); None: that coordinate is not commanded."""

    x: float | None
    y: float | None
    z: float | None
    yaw: float | None


def goal_from_target(coordinate_frame: int, type_mask: int, x: float, y: float, z: float, yaw: float,
                     mode: str) -> Goal:
    """The goal in a SET_POSITION_TARGET_LOCAL_NED (velocity, acceleration, yaw rate are not used).

    * coordinate_frame must be MAV_FRAME_LOCAL_NED (1);
    * mode "vehicle": x, y, z and yaw, each unless its ignore bit is set (X_IGNORE 1, Y_IGNORE 2,
      Z_IGNORE 4, YAW_IGNORE 1024); at least one must be used;
    * mode "end_effector": x, y, z of the end effector, none may be ignored; yaw is not used;
    * every value used must be finite.
    """
    if coordinate_frame != MAV_FRAME_LOCAL_NED:
        raise GoalError(f"coordinate_frame: expected MAV_FRAME_LOCAL_NED (1), got {coordinate_frame}")
    used = {"x": not type_mask & X_IGNORE, "y": not type_mask & Y_IGNORE, "z": not type_mask & Z_IGNORE,
            "yaw": mode == "vehicle" and not type_mask & YAW_IGNORE}
    if mode == "end_effector" and not (used["x"] and used["y"] and used["z"]):
        raise GoalError(f"type_mask: expected x, y and z used for an end-effector goal, got {type_mask:#06x}")
    if not any(used.values()):
        raise GoalError(f"type_mask: expected at least one of x, y, z, yaw used, got {type_mask:#06x}")
    vals = {"x": x, "y": y, "z": z, "yaw": yaw}
    out = {}
    for k, on in used.items():
        if not on:
            out[k] = None
            continue
        v = float(vals[k])
        if not math.isfinite(v):
            raise GoalError(f"{k}: expected a finite number, got {v!r}")
        out[k] = v
    return Goal(**out)


def vehicle_targets(goal: Goal, xi_d: Sequence[float]) -> dict[int, float]:
    """Target of each commanded task axis. Yaw goes the short way from the current set point:
    target = psi_d + wrap(yaw - psi_d), so it may leave [-pi, pi) (the controller wraps errors)."""
    t = {}
    for axis, v in ((AXIS_X, goal.x), (AXIS_Y, goal.y), (AXIS_Z, goal.z)):
        if v is not None:
            t[axis] = v
    if goal.yaw is not None:
        psi = xi_d[AXIS_PSI - 1]
        t[AXIS_PSI] = psi + wrap_angle(goal.yaw - psi)
    return t


def min_jerk(a: float, b: float, T: float, t: float) -> tuple[float, float, float]:
    """Minimum-jerk move a -> b over [0, T]: (x, xdot, xddot) at t, clipped (a before 0, b after T)."""
    if not T > 0:
        raise ValueError(f"T: expected > 0, got {T!r}")
    s = 0.0 if t <= 0 else 1.0 if t >= T else t / T
    d = b - a
    s2, s3 = s * s, s * s * s
    x = a + d * (10 * s3 - 15 * s3 * s + 6 * s3 * s2)
    if s <= 0.0 or s >= 1.0:
        return x, 0.0, 0.0
    xd = d * (30 * s2 - 60 * s3 + 30 * s3 * s) / T
    xdd = d * (60 * s - 180 * s2 + 120 * s3) / (T * T)
    return x, xd, xdd


def quintic_from(a: float, va: float, aa: float, b: float, T: float, t: float) -> tuple[float, float, float]:
    """The quintic from position a, velocity va, acceleration aa at 0 to rest at b at T (the
    minimum-jerk move with these boundary conditions): (x, xdot, xddot) at t, clipped (b at rest
    after T). With va = aa = 0 it is :func:`min_jerk`'s polynomial (which the caller then uses)."""
    if not T > 0:
        raise ValueError(f"T: expected > 0, got {T!r}")
    if t >= T:
        return b, 0.0, 0.0
    t = max(t, 0.0)
    d = b - a
    c3 = (20 * d - 12 * va * T - 3 * aa * T * T) / (2 * T ** 3)
    c4 = (-30 * d + 16 * va * T + 3 * aa * T * T) / (2 * T ** 4)
    c5 = (12 * d - 6 * va * T - aa * T * T) / (2 * T ** 5)
    x = a + t * (va + t * (aa / 2 + t * (c3 + t * (c4 + t * c5))))
    xd = va + t * (aa + t * (3 * c3 + t * (4 * c4 + t * 5 * c5)))
    xdd = aa + t * (6 * c3 + t * (12 * c4 + t * 20 * c5))
    return x, xd, xdd


class MinJerkMove:
    """The built-in move of the whole set point: axes in ``targets`` go from ``start`` to their
    target in T seconds, the others stay at ``start``. :meth:`sample` gives (xi_d, xidot_d,
    xiddot_d) at the move's time, :meth:`advance` moves the time on by one step.

    :meth:`retarget` blends a new goal into a running move: each newly targeted axis starts a new
    quintic from where the set point is now, with its present velocity and acceleration (no jump in
    xidot_d or xiddot_d), to rest at its new target T seconds later; the other axes go on with
    their own moves."""

    def __init__(self, start: Sequence[float], targets: Mapping[int, float], T: float):
        self.start = [float(v) for v in start]
        self.t = 0.0
        self._k = 0
        # axis -> (t0, a, va, aa, target, T): the axis' move, started at the move's time t0
        self._moves: dict[int, tuple[float, float, float, float, float, float]] = {}
        self.retarget(targets, T)

    def _check(self, targets: Mapping[int, float], T: float) -> None:
        for axis in targets:
            if not 1 <= axis <= len(self.start):
                raise ValueError(f"axis {axis}: expected 1..{len(self.start)}")
        if not T > 0:
            raise ValueError(f"T: expected > 0, got {T!r}")

    def _axis(self, axis: int) -> tuple[float, float, float]:
        mv = self._moves.get(axis)
        if mv is None:
            return self.start[axis - 1], 0.0, 0.0
        t0, a, va, aa, b, T = mv
        if va == 0.0 and aa == 0.0:
            return min_jerk(a, b, T, self.t - t0)
        return quintic_from(a, va, aa, b, T, self.t - t0)

    def retarget(self, targets: Mapping[int, float], T: float) -> None:
        """New targets for some axes from now on (see the class docstring)."""
        self._check(targets, T)
        T = float(T)
        for axis, b in targets.items():
            x, xd, xdd = self._axis(axis)
            self._moves[axis] = (self.t, x, xd, xdd, float(b), T)

    @property
    def targets(self) -> dict[int, float]:
        return {axis: mv[4] for axis, mv in self._moves.items()}

    @property
    def T(self) -> float:
        """Time from the move's start until every axis is at rest."""
        return max((t0 + T for t0, *_, T in self._moves.values()), default=0.0)

    def sample(self) -> tuple[list[float], list[float], list[float]]:
        x, xd, xdd = list(self.start), [0.0] * len(self.start), [0.0] * len(self.start)
        for axis in self._moves:
            x[axis - 1], xd[axis - 1], xdd[axis - 1] = self._axis(axis)
        return x, xd, xdd

    def advance(self, dt: float) -> None:
        self._k += 1
        self.t = self._k * dt  # no accumulated round-off

    @property
    def done(self) -> bool:
        return self.t >= self.T


def hold_setpoint(xi_d: Sequence[float], measured: Mapping[int, float]) -> list[float]:
    """The set point of a failsafe hold: position x, y, z, yaw psi and every joint from the
    measurements at entry (``measured``: task axis -> value, for the axes that have a sensor);
    roll and pitch, and axes without a measurement, keep their set point. Velocities and
    accelerations of a hold are zero (the caller sets them)."""
    out = [float(v) for v in xi_d]
    for axis, v in measured.items():
        if axis in (AXIS_PHI, AXIS_THETA) or not 1 <= axis <= len(out):
            continue
        out[axis - 1] = float(v)
    return out
