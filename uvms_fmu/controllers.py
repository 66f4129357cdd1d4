"""The controllers, with one interface: the paper's law with its disturbance observer, the ablation
without observer, sliding-mode control and task-space PID.

Signs follow ../shared/design/control-law.md (the paper's extracted text lost them):

    e = xi_d - xi,  edot = xidot_d - xidot,  U = edot + C1 e + C2 int(e)
    tau = M (xiddot_d + C1 edot + C2 e + Kp U + sigma s(U)) + f - d_hat,  s(U) = sat(U / phi)
    d_hat = rho + K xidot,  rhodot = -K M^-1 (tau + d_hat - f) - M^-1 U

The pure functions (`dob_law`, `dob_rho_rate`, `smc_law`, `pid_law`, `sat`) are the specification
the C core follows; the classes only hold state and integrate it at the internal step.
Angles in the error (phi, theta, psi) are wrapped to (-pi, pi].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import thrusters as thr
from .errors import UVMSError
from .kinematics import J_k, wrap_angle
from .nominal import NominalModel, TaskModel


# --------------------------------------------------------------------------- data
@dataclass
class Reference:
    xi_d: np.ndarray
    xidot_d: np.ndarray
    xiddot_d: np.ndarray


@dataclass
class Measurement:
    eta: np.ndarray
    nu: np.ndarray
    q: np.ndarray
    qdot: np.ndarray


@dataclass
class ControlOutput:
    tau: np.ndarray  # task-space generalised force the law asked for (n,)
    tau_b: np.ndarray  # body-frame generalised force actually commanded after allocation (n,)
    thrust: np.ndarray  # thruster forces (N)
    esc: np.ndarray  # normalised ESC commands in [-1, 1]
    tau_q: np.ndarray  # joint torques (N m)
    d_hat: np.ndarray  # estimated lumped disturbance (task space); zeros without observer
    e: np.ndarray
    U: np.ndarray  # the law's augmented error (or the sliding variable for SMC)


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy() if np.ndim(x) == 0 else np.asarray(x, float)
    if a.shape != (n,):
        raise UVMSError(f"gain '{name}': expected a scalar or {n} values, got {np.shape(x)}")
    return a


def sat(x: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """s(x) = sat(x / phi) per axis; phi = 0 gives sign(x) (the paper's exact law)."""
    out = np.sign(x)
    bl = phi > 0
    out[bl] = np.clip(x[bl] / phi[bl], -1.0, 1.0)
    return out


def tracking_error(ref: Reference, xi: np.ndarray, xidot: np.ndarray):
    e = ref.xi_d - xi
    e[3:6] = wrap_angle(e[3:6])
    return e, ref.xidot_d - xidot


# --------------------------------------------------------------------------- pure laws
def dob_law(task: TaskModel, e, edot, int_e, xiddot_d, d_hat, C1, C2, Kp, sigma, phi):
    """The paper's eq. (20) with restored signs. Returns (tau, U)."""
    U = edot + C1 * e + C2 * int_e
    v = xiddot_d + C1 * edot + C2 * e + Kp * U + sigma * sat(U, phi)
    return task.M @ v + task.f - d_hat, U


def dob_rho_rate(task: TaskModel, tau, d_hat, U, K, gamma=1.0):
    """rhodot = -K M^-1 (tau + d_hat - f) - gamma M^-1 U (K diagonal, given as a vector).

    gamma = 1 is the paper's observer. The cross term couples U and the estimation error into a
    mode of frequency about sqrt(gamma) / M (rad/s, M in SI units), which for a light joint
    (M ~ 0.02 kg m^2) is ~50 rad/s and destabilises a 100 Hz loop; 0 < gamma < 1 keeps the
    Lyapunov argument with V = 1/2 U'U + 1/(2 gamma) d~'d~ (docs/controllers.md).
    """
    Minv_r = np.linalg.solve(task.M, np.column_stack((tau + d_hat - task.f, U)))
    return -K * Minv_r[:, 0] - gamma * Minv_r[:, 1]


def adaptive_sigma_rate(sigma, U, gamma, lam, sigma0):
    """sigma_i_dot = gamma_i |U_i| - lambda_i (sigma_i - sigma0_i)."""
    return gamma * np.abs(U) - lam * (sigma - sigma0)


def smc_law(task: TaskModel, e, edot, xiddot_d, lam, Ks, phi):
    s = edot + lam * e
    return task.M @ (xiddot_d + lam * edot + Ks * sat(s, phi)) + task.f, s


def pid_law(task: TaskModel, e, edot, int_e, Kp, Ki, Kd):
    """Task-space PID with restoring-force compensation G (ArduSub-like, no other model)."""
    return Kp * e + Ki * int_e + Kd * edot + task.G


# --------------------------------------------------------------------------- allocation
class Allocator:
    """Body wrench -> thruster forces -> normalised ESC commands, with failed thrusters."""

    def __init__(self, vehicle, weights=None):
        self.vehicle = vehicle
        self.B = thr.allocation_matrix(vehicle)
        self.f_min, self.f_max = thr.thrust_limits(vehicle)
        self.enabled = np.ones(self.B.shape[1], dtype=bool)
        self.weights = weights

    def set_failed(self, index: int, failed: bool = True) -> None:
        self.enabled[index] = not failed

    def __call__(self, tau_v: np.ndarray):
        f = thr.allocate(self.B, tau_v, self.f_min, self.f_max, self.enabled, self.weights)
        return f, thr.command_from_force(self.vehicle, f)


# --------------------------------------------------------------------------- controllers
@dataclass
class Gains:
    """All gains of all laws; each law reads its own. Scalars apply to every task axis."""

    # the paper's law
    C1: object = 1.0
    C2: object = 0.25
    Kp: object = 1.0
    sigma: object = 0.02
    phi: object = 0.05
    K_bw: object = 4.0  # observer bandwidth (1/s): K = diag(K_bw * diag(M(xi_0)))
    obs_cross: float = 1e-3  # gamma, weight of the observer's -M^-1 U term (paper: 1)
    int_limit: object = 1.0  # anti-windup clamp of int(e), per axis (m, rad)
    adaptive: bool = False
    gamma: object = 0.5
    lam: object = 0.1
    sigma_min: object = 0.0
    sigma_max: object = 1.0
    # SMC
    smc_lambda: object = 1.0
    smc_Ks: object = 0.3
    smc_phi: object = 0.0  # 0 = the classic sign function
    # PID (absolute task-space gains are these bandwidth forms times diag(M(xi_0)))
    pid_wn: object = 1.0  # triple pole at -wn: Kd = 3 wn m, Kp = 3 wn^2 m, Ki = wn^3 m


class Controller:
    """Common interface: reset, then step(ref, meas, dt) once per communication step."""

    name = "base"
    uses_observer = False

    def __init__(self, model: NominalModel, gains: Gains, allocator: Allocator | None, h: float):
        """allocator=None: no thrusters, the body wrench is the output (tests, wrench-level plants)."""
        if not h > 0:
            raise UVMSError(f"internal step h: expected > 0, got {h}")
        self.model, self.gains, self.alloc, self.h = model, gains, allocator, h
        self.n, self.m = model.n, model.m
        self.effort = np.array([j.effort for j in model.params.arm.joints])
        self.reset()

    def reset(self) -> None:
        n = self.n
        self.int_e = np.zeros(n)
        self.rho = np.zeros(n)
        self.K = None
        self.sigma = _vec(self.gains.sigma, n, "sigma")
        self.started = False

    def _first(self, task: TaskModel, xidot) -> None:
        """Gains that scale with the model are fixed at the first step (then constant)."""
        g, n = self.gains, self.n
        Mdiag = np.diag(task.M).copy()
        self.K = _vec(g.K_bw, n, "K_bw") * Mdiag
        self.rho = -self.K * xidot  # d_hat(0) = 0
        wn = _vec(g.pid_wn, n, "pid_wn")
        self.pid = (3 * wn ** 2 * Mdiag, wn ** 3 * Mdiag, 3 * wn * Mdiag)
        self.started = True

    def step(self, ref: Reference, meas: Measurement, dt: float) -> ControlOutput:
        n_sub = round(dt / self.h)
        if n_sub < 1 or abs(n_sub * self.h - dt) > 1e-9 * max(dt, 1.0):
            raise UVMSError(f"communication step {dt} s: expected a multiple of the internal step "
                            f"h = {self.h} s")
        xi = np.concatenate((meas.eta, meas.q))
        zeta = np.concatenate((meas.nu, meas.qdot))
        J = J_k(meas.eta, self.m)  # raises StateError at pitch +-90 deg
        xidot = J @ zeta
        task = self.model.task(xi, xidot)
        self.last_task = task
        if not self.started:
            self._first(task, xidot)
        e, edot = tracking_error(ref, xi, xidot)
        tau, U, d_hat = self.law(task, ref, e, edot, xidot)
        tau_b = task.J.T @ tau
        tau_q = np.clip(tau_b[6:], -self.effort, self.effort)
        if self.alloc is None:  # wrench output: the importer applies tau_b[0:6] itself
            thrust = esc = np.zeros(0)
            tau_b_applied = np.concatenate((tau_b[0:6], tau_q))
        else:
            thrust, esc = self.alloc(tau_b[0:6])
            tau_b_applied = np.concatenate((self.alloc.B @ thrust, tau_q))
        tau_applied = task.J_inv.T @ tau_b_applied
        for _ in range(n_sub):
            self.integrate(task, e, U, xidot, tau_applied, self.h)
        return ControlOutput(tau, tau_b_applied, thrust, esc, tau_q, d_hat, e, U)

    # subclasses
    def law(self, task, ref, e, edot, xidot):
        raise NotImplementedError

    def integrate(self, task, e, U, xidot, tau_applied, h) -> None:
        lim = _vec(self.gains.int_limit, self.n, "int_limit")
        self.int_e = np.clip(self.int_e + h * e, -lim, lim)


class DOBController(Controller):
    """The paper's law with its disturbance observer (Wang et al. 2023, eqs. 10-20)."""

    name = "dob"
    uses_observer = True

    def law(self, task, ref, e, edot, xidot):
        g, n = self.gains, self.n
        d_hat = self.rho + self.K * xidot if self.uses_observer else np.zeros(n)
        tau, U = dob_law(task, e, edot, self.int_e, ref.xiddot_d, d_hat, _vec(g.C1, n, "C1"),
                         _vec(g.C2, n, "C2"), _vec(g.Kp, n, "Kp"), self.sigma, _vec(g.phi, n, "phi"))
        return tau, U, d_hat

    def integrate(self, task, e, U, xidot, tau_applied, h):
        super().integrate(task, e, U, xidot, tau_applied, h)
        g, n = self.gains, self.n
        if self.uses_observer:
            d_hat = self.rho + self.K * xidot
            self.rho = self.rho + h * dob_rho_rate(task, tau_applied, d_hat, U, self.K, g.obs_cross)
        if g.adaptive:
            s0 = _vec(g.sigma, n, "sigma")
            rate = adaptive_sigma_rate(self.sigma, U, _vec(g.gamma, n, "gamma"), _vec(g.lam, n, "lam"), s0)
            self.sigma = np.clip(self.sigma + h * rate, _vec(g.sigma_min, n, "sigma_min"),
                                 _vec(g.sigma_max, n, "sigma_max"))


class NoObserverController(DOBController):
    """Ablation: the paper's law with d_hat = 0."""

    name = "no_observer"
    uses_observer = False


class SMCController(Controller):
    name = "smc"

    def law(self, task, ref, e, edot, xidot):
        g, n = self.gains, self.n
        tau, s = smc_law(task, e, edot, ref.xiddot_d, _vec(g.smc_lambda, n, "smc_lambda"),
                         _vec(g.smc_Ks, n, "smc_Ks"), _vec(g.smc_phi, n, "smc_phi"))
        return tau, s, np.zeros(n)


class SMCBoundaryLayerController(SMCController):
    """SMC with the same boundary layer as the paper's law (sat(s / phi), phi = gains.phi): the
    practitioner's SMC, so that smoothness is compared at equal boundary layers too."""

    name = "smc_bl"

    def law(self, task, ref, e, edot, xidot):
        g, n = self.gains, self.n
        tau, s = smc_law(task, e, edot, ref.xiddot_d, _vec(g.smc_lambda, n, "smc_lambda"),
                         _vec(g.smc_Ks, n, "smc_Ks"), _vec(g.phi, n, "phi"))
        return tau, s, np.zeros(n)


class PIDController(Controller):
    name = "pid"

    def law(self, task, ref, e, edot, xidot):
        Kp, Ki, Kd = self.pid
        return pid_law(task, e, edot, self.int_e, Kp, Ki, Kd), edot + e, np.zeros(self.n)


CONTROLLERS = {c.name: c for c in (DOBController, NoObserverController, SMCController,
                                    SMCBoundaryLayerController, PIDController)}


def make_controller(name: str, model: NominalModel, gains: Gains, allocator: Allocator, h: float):
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise UVMSError(f"controller '{name}': expected one of {sorted(CONTROLLERS)}") from None
    return cls(model, gains, allocator, h)
