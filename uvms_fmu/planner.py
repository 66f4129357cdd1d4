"""Reference planners: they turn a scenario's goals into `Reference(xi_d, xidot_d, xiddot_d)`.

The controllers track the task vector xi = [eta; q] = [x y z phi theta psi; q_1..q_m] (NED, rad);
see ../shared/design/control-law.md. Two planners are offered:

- :class:`TrajectoryPlanner` - trajectories given per task axis (quintic moves, sines, holds), with
  analytic derivatives. The paper's experiment 1 (heading 0 -> 90 deg, wrist joint on a sine).
- :class:`EndEffectorPlanner` - the paper's experiment 2: an end-effector goal in NED reached along
  a minimum-jerk straight line by closed-loop inverse kinematics (CLIK) with a weighted, damped
  pseudo-inverse of the UVMS task Jacobian, so that the vehicle moves while the goal is far and
  the arm moves when it is near.

This module is the specification a C port follows: plain loops of fixed size, no optimisers, every
state the planner keeps is listed in the classes' `reset()`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .controllers import Reference
from .errors import UVMSError
from .kinematics import T_theta_inv, check_pitch, rot_rpy, skew, wrap_angle
from .preset import UVMSParams
from .rigidbody import Chain, arm_jacobian, body_poses, build_chain, end_effector_pose


# --------------------------------------------------------------------------- profiles
def quintic(t, t0: float, T: float, a, b):
    """Minimum-jerk move from a to b over [t0, t0 + T]: x = a + (b - a)(10 s^3 - 15 s^4 + 6 s^5).

    s = (t - t0) / T clipped to [0, 1], so x = a before t0 and x = b after t0 + T, with zero
    velocity and acceleration outside the interval (the polynomial's first and second derivatives
    vanish at s = 0 and s = 1, so clipping s is enough). a and b may be arrays (broadcast with t).
    Returns (x, xd, xdd).
    """
    if not T > 0:
        raise UVMSError(f"quintic duration T: expected > 0, got {T}")
    a = np.asarray(a, dtype=float)
    d = np.asarray(b, dtype=float) - a
    s = np.clip((np.asarray(t, dtype=float) - t0) / T, 0.0, 1.0)
    s2 = s * s
    s3 = s2 * s
    x = a + d * (s3 * (10.0 + s * (-15.0 + 6.0 * s)))
    xd = d * (30.0 * s2 * (1.0 - s) * (1.0 - s)) / T
    xdd = d * (60.0 * s * (1.0 - s) * (1.0 - 2.0 * s)) / (T * T)
    return x, xd, xdd


def sine(t, offset, amplitude, omega: float, phase: float = 0.0):
    """x = offset + amplitude sin(omega t + phase). Returns (x, xd, xdd)."""
    arg = omega * np.asarray(t, dtype=float) + phase
    sn, cs = np.sin(arg), np.cos(arg)
    amplitude = np.asarray(amplitude, dtype=float)
    return (np.asarray(offset, dtype=float) + amplitude * sn, amplitude * omega * cs,
            -amplitude * omega * omega * sn)


def smoothstep(x: float) -> float:
    """3 x^2 - 2 x^3 on x clipped to [0, 1]: 0 -> 1 with zero slope at both ends."""
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


# --------------------------------------------------------------------------- per-axis trajectories
KINDS = ("quintic", "sine", "hold")


@dataclass(frozen=True)
class Segment:
    """One piece of one task axis' trajectory.

    - 'quintic': minimum-jerk move to `target` over [t0, t0 + T], starting from the axis' value at
      t0 (xi0, or the previous quintic's target: quintics on one axis chain in time order and may
      not overlap).
    - 'sine': adds amplitude sin(omega (t - t0) + phase) to the axis while t0 <= t <= t0 + T
      (T = inf: for ever). Nothing is added outside that window, so choose phase and T such that the
      sine is zero at its ends if the reference must stay continuous.
    - 'hold': the axis keeps its current value (the default for every axis and every time; the
      kind exists so that scenario files can say so explicitly).
    """

    axis: int
    kind: str
    t0: float = 0.0
    T: float = math.inf
    target: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0


class AxisPlan:
    """The trajectory of one task axis: a base value, chained quintics, added sines."""

    def __init__(self, axis: int, x0: float, segments):
        self.axis = axis
        self.x0 = float(x0)
        self.quintics = sorted((s for s in segments if s.kind == "quintic"), key=lambda s: s.t0)
        self.sines = [s for s in segments if s.kind == "sine"]
        for s in segments:
            if s.kind not in KINDS:
                raise UVMSError(f"segment on axis {axis}: kind expected one of {KINDS}, got {s.kind!r}")
            if not s.T > 0:
                raise UVMSError(f"segment on axis {axis} at t0 = {s.t0}: T expected > 0, got {s.T}")
        for s in self.quintics:
            if not math.isfinite(s.T):
                raise UVMSError(f"quintic on axis {axis} at t0 = {s.t0}: T must be finite")
        for prev, nxt in zip(self.quintics, self.quintics[1:]):
            if nxt.t0 < prev.t0 + prev.T - 1e-12:
                raise UVMSError(f"quintics on axis {axis} overlap: one starts at {nxt.t0} s, before "
                                f"the previous one ends at {prev.t0 + prev.T} s")
        # start value of each quintic: xi0, then the previous target
        self.starts = []
        start = self.x0
        for s in self.quintics:
            self.starts.append(start)
            start = s.target

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """(x, xd, xdd) at time t."""
        x, xd, xdd = self.x0, 0.0, 0.0
        # the last quintic that has started decides the value; earlier ones are complete
        for s, a in zip(self.quintics, self.starts):
            if t >= s.t0:
                x, xd, xdd = (float(v) for v in quintic(t, s.t0, s.T, a, s.target))
        for s in self.sines:
            if s.t0 <= t <= s.t0 + s.T:
                y, yd, ydd = sine(t - s.t0, 0.0, s.amplitude, s.omega, s.phase)
                x, xd, xdd = x + float(y), xd + float(yd), xdd + float(ydd)
        return x, xd, xdd


class TrajectoryPlanner:
    """Per-axis trajectories for xi = [eta; q]; axes without segments hold xi0."""

    def __init__(self, xi0, segments=()):
        self.xi0 = np.array(xi0, dtype=float)
        n = self.xi0.size
        for s in segments:
            if not 0 <= s.axis < n:
                raise UVMSError(f"segment axis: expected 0..{n - 1}, got {s.axis}")
        self.axes = [AxisPlan(i, self.xi0[i], [s for s in segments if s.axis == i]) for i in range(n)]

    def reference(self, t: float) -> Reference:
        n = self.xi0.size
        xi, xid, xidd = np.zeros(n), np.zeros(n), np.zeros(n)
        for i, ax in enumerate(self.axes):
            xi[i], xid[i], xidd[i] = ax.evaluate(t)
        return Reference(xi, xid, xidd)

    def step(self, t: float, h: float) -> Reference:
        """Same interface as EndEffectorPlanner.step (h is not needed: the plan is analytic)."""
        return self.reference(t)


# --------------------------------------------------------------------------- end-effector task
def ee_position_ned(chain: Chain, xi) -> np.ndarray:
    """End-effector position in NED (m): eta[0:3] + R_nb(Theta) p_ee(q), p_ee in the vehicle frame."""
    xi = np.asarray(xi, dtype=float)
    _, p = end_effector_pose(chain, xi[6:])
    return xi[0:3] + rot_rpy(xi[3:6]) @ p


def task_forward(chain: Chain, xi) -> np.ndarray:
    """The planner's 6-row task x_t(xi) = [EE position in NED (3); phi, theta, psi (3)]."""
    xi = np.asarray(xi, dtype=float)
    return np.concatenate((ee_position_ned(chain, xi), xi[3:6]))


def task_jacobian(chain: Chain, xi) -> np.ndarray:
    """d x_t / d xi (6 x (6+m)), with xidot = [pdot (NED); Thetadot; qdot].

    p_ee_ned = p + R r(q), with Rdot = R S(omega_b), omega_b = T^-1(Theta) Thetadot, so
    d/dt (R r) = R S(omega_b) r + R J_arm qdot = -R S(r) T^-1 Thetadot + R J_arm qdot:

        J_t = [[I3, -R S(r) T^-1(Theta), R J_arm(q)],
               [0,   I3,                  0        ]]
    """
    return task_and_jacobian(chain, xi)[1]


def task_and_jacobian(chain: Chain, xi) -> tuple[np.ndarray, np.ndarray]:
    """(x_t(xi), J_t(xi)) from one forward-kinematics pass. Raises StateError at pitch +-90 deg."""
    xi = np.asarray(xi, dtype=float)
    m = xi.size - 6
    check_pitch(xi[4])
    q = xi[6:]
    poses = body_poses(chain, q)
    _, r = end_effector_pose(chain, q, poses)
    R = rot_rpy(xi[3:6])
    x = np.concatenate((xi[0:3] + R @ r, xi[3:6]))
    J = np.zeros((6, 6 + m))
    J[0:3, 0:3] = np.eye(3)
    J[0:3, 3:6] = -R @ skew(r) @ T_theta_inv(xi[3], xi[4])
    J[0:3, 6:] = R @ arm_jacobian(chain, q, poses)
    J[3:6, 3:6] = np.eye(3)
    return x, J


class EndEffectorPlanner:
    """The paper's experiment 2: an NED end-effector goal reached by weighted, damped CLIK.

    Desired task (6 rows): the EE position p_d(t) on a quintic straight line from the initial EE
    position p0 = ee_position_ned(xi0) to `goal_ned` over [t0, t0 + T], and the vehicle attitude
    held at xi0[3:6]. Each `step(t, h)` (called once per control step, in time order) does

        e      = x_d(t) - x_t(xi_d)                           (attitude part wrapped)
        v      = xdot_d(t) + K_clik e
        xidot  = W^-1 J_t^T (J_t W^-1 J_t^T + damping^2 I)^-1 v
        xidot  *= min(1, min_j v_max_j / |qdot_j|)            (joint-rate cap, direction kept)
        qdot_j  = clip(qdot_j, (lower_j - q_j)/h, (upper_j - q_j)/h)   (hard joint-limit stop)
        xiddot = (xidot - xidot_prev) / h                     (0 at the first step)
        return Reference(xi_d, xidot, xiddot); then xi_d += h xidot

    It integrates its own xi_d and never looks at the measured state.

    The two stages come from the diagonal weight W = diag(w_v * 1_6, w_a * l(q)):
    with d = |goal - p_ee(xi_d)| the remaining distance and
    alpha = smoothstep((near_radius + band/2 - d) / band) (0 far, 1 near, C1-smooth in d),

        w_a = arm_weight_far + (arm_weight_near - arm_weight_far) alpha           (arm expensive far)
        w_v = vehicle_weight_far + (vehicle_weight_near - vehicle_weight_far) alpha  (vehicle expensive near)

    The weighted pseudo-inverse minimises xidot' W xidot among the motions that realise v, so far from
    the goal the vehicle translates and the arm stays near its pose, and within about near_radius of
    the goal the arm takes over (the vehicle still helps where the arm cannot: damping and the
    weights make the split continuous, never a switch). The attitude rows keep Thetadot ~ 0.

    Joint limits: the factor l_j(q) = 1 + limit_gain smoothstep(1 - delta_j / limit_margin), with
    delta_j the distance of q_j to its nearer limit, makes a joint expensive (stiff) as it enters
    the margin band, so the other joints and the vehicle take over; the clip above is only a last
    safety that stops a joint exactly at its limit. The weight does not look at the direction of
    motion, so a joint inside its margin is also slow to move away from the limit (simple and
    smooth; Chan & Dubey's direction-aware weight would be the refinement). No null-space pull toward
    home: it would move the vehicle to bring the arm back and undo the near-goal stage.

    Experiment 2 with the default preset (goal = EE + [1.8, 1.2, 0] m, T = 40 s, h = 0.01 s): the
    vehicle makes > 99.9 % of the EE motion in the first 20 s, the arm ~44 % of the last 0.2 m
    (about 1 % with uniform weights); tests/test_planner.py checks these numbers.
    """

    def __init__(self, params: UVMSParams, xi0, goal_ned, t0: float, T: float, near_radius: float = 0.2,
                 band: float = 0.1, K_clik: float = 2.0, damping: float = 0.01,
                 arm_weight_far: float = 100.0, arm_weight_near: float = 1.0,
                 vehicle_weight_far: float = 1.0, vehicle_weight_near: float = 100.0,
                 limit_margin: float = 0.2, limit_gain: float = 1000.0, chain: Chain | None = None):
        self.params = params
        self.chain = build_chain(params) if chain is None else chain
        self.m = self.chain.m
        self.xi0 = np.array(xi0, dtype=float)
        if self.xi0.shape != (6 + self.m,):
            raise UVMSError(f"xi0: expected {6 + self.m} values, got {self.xi0.shape}")
        self.goal = np.array(goal_ned, dtype=float)
        if self.goal.shape != (3,):
            raise UVMSError(f"goal_ned: expected 3 values, got {self.goal.shape}")
        for name, val in (("T", T), ("near_radius", near_radius), ("band", band), ("K_clik", K_clik),
                          ("arm_weight_far", arm_weight_far), ("arm_weight_near", arm_weight_near),
                          ("vehicle_weight_far", vehicle_weight_far),
                          ("vehicle_weight_near", vehicle_weight_near), ("limit_margin", limit_margin)):
            if not val > 0:
                raise UVMSError(f"EndEffectorPlanner {name}: expected > 0, got {val}")
        if not damping >= 0 or not limit_gain >= 0:
            raise UVMSError("EndEffectorPlanner damping and limit_gain: expected >= 0")
        joints = params.arm.joints
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        self.vmax = np.array([j.velocity for j in joints])
        q0 = self.xi0[6:]
        if np.any(q0 < self.lower) or np.any(q0 > self.upper):
            raise UVMSError(f"xi0 joints {q0.tolist()}: outside the limits "
                            f"[{self.lower.tolist()}, {self.upper.tolist()}]")
        self.t0, self.T = float(t0), float(T)
        self.near_radius, self.band = float(near_radius), float(band)
        self.K_clik, self.damping = float(K_clik), float(damping)
        self.w_arm = (float(arm_weight_far), float(arm_weight_near))
        self.w_vehicle = (float(vehicle_weight_far), float(vehicle_weight_near))
        self.limit_margin, self.limit_gain = float(limit_margin), float(limit_gain)
        self.p0 = ee_position_ned(self.chain, self.xi0)
        self.attitude0 = self.xi0[3:6].copy()
        self.reset()

    def reset(self) -> None:
        """The planner's whole state: xi_d, the previous xidot_d, the last time, diagnostics."""
        self.xi_d = self.xi0.copy()
        self.xidot_prev = np.zeros(6 + self.m)
        self.t_last = -math.inf
        self.started = False
        self.alpha = 0.0  # last blend (0 far, 1 near)
        self.distance = float(np.linalg.norm(self.goal - self.p0))
        self.task_error = np.zeros(6)

    def desired_task(self, t: float):
        """(x_d, xdot_d) of the 6-row task at time t."""
        p, pd, _ = quintic(t, self.t0, self.T, self.p0, self.goal)
        return np.concatenate((p, self.attitude0)), np.concatenate((pd, np.zeros(3)))

    def blend(self, distance: float) -> float:
        """alpha(d): 0 while the goal is far, 1 within near_radius - band/2 of it."""
        return smoothstep((self.near_radius + 0.5 * self.band - distance) / self.band)

    def weights(self, q: np.ndarray, alpha: float) -> np.ndarray:
        """The diagonal of W (6 + m)."""
        wa = self.w_arm[0] + (self.w_arm[1] - self.w_arm[0]) * alpha
        wv = self.w_vehicle[0] + (self.w_vehicle[1] - self.w_vehicle[0]) * alpha
        w = np.empty(6 + self.m)
        w[0:6] = wv
        for j in range(self.m):
            delta = min(q[j] - self.lower[j], self.upper[j] - q[j])
            w[6 + j] = wa * (1.0 + self.limit_gain * smoothstep(1.0 - delta / self.limit_margin))
        return w

    def rates(self, t: float, h: float) -> np.ndarray:
        """xidot_d at the current internal xi_d and time t (the CLIK law, caps and stops included)."""
        xi = self.xi_d
        x_d, xdot_d = self.desired_task(t)
        x, J = task_and_jacobian(self.chain, xi)
        e = x_d - x
        e[3:6] = wrap_angle(e[3:6])
        self.task_error = e
        self.distance = float(np.linalg.norm(self.goal - x[0:3]))
        self.alpha = self.blend(self.distance)
        winv = 1.0 / self.weights(xi[6:], self.alpha)
        JWinv = J * winv  # J W^-1 (scales the columns)
        A = JWinv @ J.T + self.damping ** 2 * np.eye(6)
        xidot = JWinv.T @ np.linalg.solve(A, xdot_d + self.K_clik * e)
        # joint-rate cap: scale the whole vector so that the task direction is kept
        scale = 1.0
        for j in range(self.m):
            qd = abs(xidot[6 + j])
            if qd > self.vmax[j]:
                scale = min(scale, self.vmax[j] / qd)
        xidot = scale * xidot
        # hard stop: never step a joint past its limit
        for j in range(self.m):
            q = xi[6 + j]
            xidot[6 + j] = min(max(xidot[6 + j], (self.lower[j] - q) / h), (self.upper[j] - q) / h)
        return xidot

    def step(self, t: float, h: float) -> Reference:
        """The reference at time t; then advances the internal xi_d by h. Call in time order."""
        if not h > 0:
            raise UVMSError(f"planner step h: expected > 0, got {h}")
        if t < self.t_last:
            raise UVMSError(f"planner time {t} s: expected >= the previous call's {self.t_last} s")
        xidot = self.rates(t, h)
        xiddot = (xidot - self.xidot_prev) / h if self.started else np.zeros(6 + self.m)
        ref = Reference(self.xi_d.copy(), xidot.copy(), xiddot)
        self.xi_d = self.xi_d + h * xidot
        self.xidot_prev = xidot
        self.t_last = t
        self.started = True
        return ref
