"""Ocean current: a bounded first-order Gauss-Markov process in the flow frame.

Model (Wang et al. 2023, section 3.1.1; Fossen, Handbook of Marine Craft Hydrodynamics and Motion
Control, 2nd ed., ch. 8.3 and 10): the current is described by its speed Vc (m/s) and two flow
angles alpha_c, beta_c (rad). Each component x is a mean plus a deviation d obeying

    d_dot = -mu d + w,   w ~ N(0, q) white noise (intensity q),

with mu >= 0 (1/s). mu = 0 is a random walk. Each component is clamped to its bounds after every
step. In NED the current velocity is

    v_c = Vc [cos(alpha_c) cos(beta_c), sin(beta_c), sin(alpha_c) cos(beta_c)]   (m/s)

and in the body frame R_nb^T v_c (the damping and the added-mass Coriolis terms act on nu - nu_c).

Discretisation over a step h (s) is exact for the unbounded process:

    d_{k+1} = exp(-mu h) d_k + sqrt(q (1 - exp(-2 mu h)) / (2 mu)) n_k,   n_k ~ N(0, 1)

(for mu = 0 the standard deviation is sqrt(q h)); the stationary variance is q / (2 mu).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import ConfigError
from .rng import PlantRNG

_NAMES = ("speed", "alpha", "beta")


def _floats(src: str, name: str, value, n: int, what: str) -> tuple[float, ...]:
    """value as a tuple of n floats, or a ConfigError naming the field."""
    try:
        values = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(src, name, what, value) from None
    if len(values) != n:
        raise ConfigError(src, name, what, value)
    return values


@dataclass(frozen=True)
class CurrentParams:
    """Parameters of :class:`GaussMarkovCurrent`. Component order everywhere: (Vc, alpha_c, beta_c).

    mean_speed: mean current speed Vc (m/s); the paper uses 0.1.
    mean_alpha, mean_beta: mean flow angles (rad); alpha_c tilts the flow out of the horizontal
        plane (positive: flow heading down), beta_c turns it from north towards east.
    mu: (3,) inverse time constants (1/s), each >= 0 (0: random walk).
    q: (3,) white-noise intensities of the deviation's driving noise: (m/s)^2/s for the speed,
        rad^2/s for the angles; each >= 0 (0: the component stays at its mean).
    speed_bounds: (min, max) of Vc (m/s), 0 <= min <= mean_speed <= max.
    angle_bound: both angles are clamped to [-angle_bound, angle_bound] (rad), 0 <= angle_bound <= pi.
    """

    mean_speed: float = 0.1
    mean_alpha: float = 0.0
    mean_beta: float = 0.0
    mu: tuple[float, float, float] = (0.1, 0.1, 0.1)
    q: tuple[float, float, float] = (1e-4, 1e-5, 1e-5)
    speed_bounds: tuple[float, float] = (0.0, 0.5)
    angle_bound: float = math.pi / 2

    def __post_init__(self):
        src = "CurrentParams"
        for name in ("mean_speed", "mean_alpha", "mean_beta", "angle_bound"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ConfigError(src, name, "a finite number", v)
        object.__setattr__(self, "speed_bounds",
                           _floats(src, "speed_bounds", self.speed_bounds, 2, "two numbers (min, max)"))
        for name in ("mu", "q"):
            values = _floats(src, name, getattr(self, name), 3, "three numbers (speed, alpha, beta)")
            object.__setattr__(self, name, values)
            for comp, v in zip(_NAMES, values):
                if not (math.isfinite(v) and v >= 0.0):
                    raise ConfigError(src, f"{name}[{comp}]", "a finite number >= 0", v)
        lo, hi = self.speed_bounds
        if not (0.0 <= lo <= self.mean_speed <= hi and math.isfinite(hi)):
            raise ConfigError(src, "speed_bounds",
                              f"finite (min, max) with 0 <= min <= mean_speed ({self.mean_speed}) <= max",
                              self.speed_bounds)
        if not 0.0 <= self.angle_bound <= math.pi:
            raise ConfigError(src, "angle_bound", "a number in [0, pi]", self.angle_bound)
        for name in ("mean_alpha", "mean_beta"):
            if abs(getattr(self, name)) > self.angle_bound:
                raise ConfigError(src, name, f"an angle within +-angle_bound ({self.angle_bound})",
                                  getattr(self, name))

    @property
    def mean(self) -> np.ndarray:
        """(3,) means (Vc m/s, alpha_c rad, beta_c rad)."""
        return np.array([self.mean_speed, self.mean_alpha, self.mean_beta])

    @property
    def lower(self) -> np.ndarray:
        """(3,) lower bounds (m/s, rad, rad)."""
        return np.array([self.speed_bounds[0], -self.angle_bound, -self.angle_bound])

    @property
    def upper(self) -> np.ndarray:
        """(3,) upper bounds (m/s, rad, rad)."""
        return np.array([self.speed_bounds[1], self.angle_bound, self.angle_bound])


# --------------------------------------------------------------------------- pure functions
def gauss_markov_std(mu, q, h: float) -> np.ndarray:
    """Standard deviation of the noise added to the deviation over one step h (s).

    sqrt(q (1 - exp(-2 mu h)) / (2 mu)), and sqrt(q h) for mu = 0 (its limit). Element-wise.
    """
    mu = np.asarray(mu, dtype=float)
    q = np.asarray(q, dtype=float)
    safe_mu = np.where(mu > 0.0, mu, 1.0)
    var = np.where(mu > 0.0, q * -np.expm1(-2.0 * safe_mu * h) / (2.0 * safe_mu), q * h)
    return np.sqrt(var)


def gauss_markov_step(x, mean, mu, q, lower, upper, h: float, noise) -> np.ndarray:
    """One exact step of the bounded Gauss-Markov process, element-wise.

    x: current values; mean, lower, upper: same shape (units of x); mu (1/s), q (units^2/s);
    h: step (s) > 0; noise: standard normal samples, same shape.
    Returns clamp(mean + exp(-mu h) (x - mean) + gauss_markov_std(mu, q, h) noise, lower, upper).
    """
    x = np.asarray(x, dtype=float)
    mean = np.asarray(mean, dtype=float)
    phi = np.exp(-np.asarray(mu, dtype=float) * h)
    dev = phi * (x - mean) + gauss_markov_std(mu, q, h) * np.asarray(noise, dtype=float)
    return np.clip(mean + dev, lower, upper)


def current_ned(Vc: float, alpha: float, beta: float) -> np.ndarray:
    """(3,) current velocity in NED (m/s): Vc [cos a cos b, sin b, sin a cos b] (Fossen ch. 10)."""
    ca, sa = math.cos(alpha), math.sin(alpha)
    cb, sb = math.cos(beta), math.sin(beta)
    return Vc * np.array([ca * cb, sb, sa * cb])


def current_body(R_nb: np.ndarray, v_ned: np.ndarray) -> np.ndarray:
    """(3,) current velocity in the body frame (m/s): R_nb^T v_ned, R_nb mapping body to NED."""
    return np.asarray(R_nb, dtype=float).T @ np.asarray(v_ned, dtype=float)


# --------------------------------------------------------------------------- stateful wrapper
class GaussMarkovCurrent:
    """A reproducible current: the state (Vc, alpha_c, beta_c) and its own random generator.

    The generator is the plant FMU's (uvms_fmu.rng.PlantRNG(seed): xoshiro256**, Box-Muller), so the
    FMU's current is this one, draw for draw; every step draws exactly three standard normals
    (speed, alpha, beta, in this order), also for components with q = 0, so the stream does not
    depend on q. The state starts at the means.
    """

    def __init__(self, params: CurrentParams | None = None, seed: int = 0):
        self.params = params if params is not None else CurrentParams()
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError("GaussMarkovCurrent", "seed", "an integer >= 0", seed)
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        """Back to the means, with the generator re-seeded (the same seed gives the same run)."""
        self._rng = PlantRNG(self.seed)
        self._x = self.params.mean.copy()

    def step(self, h: float) -> tuple[float, float, float]:
        """Advance by h (s) > 0; returns the new state (Vc m/s, alpha_c rad, beta_c rad)."""
        if not (math.isfinite(h) and h > 0.0):
            raise ValueError(f"GaussMarkovCurrent.step: h must be a finite number > 0 s, got {h!r}")
        p = self.params
        noise = self._rng.standard_normal(3)
        self._x = gauss_markov_step(self._x, p.mean, p.mu, p.q, p.lower, p.upper, h, noise)
        return self.state

    @property
    def state(self) -> tuple[float, float, float]:
        """(Vc m/s, alpha_c rad, beta_c rad)."""
        return float(self._x[0]), float(self._x[1]), float(self._x[2])

    def velocity_ned(self) -> np.ndarray:
        """(3,) current velocity in NED (m/s), see :func:`current_ned`."""
        return current_ned(*self.state)
