"""Gauss-Markov current (uvms_fmu.currents)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uvms_fmu.currents import (
    CurrentParams,
    GaussMarkovCurrent,
    current_body,
    current_ned,
    gauss_markov_std,
    gauss_markov_step,
)
from uvms_fmu.errors import ConfigError


def run(current: GaussMarkovCurrent, n: int, h: float) -> np.ndarray:
    return np.array([current.step(h) for _ in range(n)])


def test_starts_at_mean():
    p = CurrentParams(mean_speed=0.2, mean_alpha=0.1, mean_beta=-0.3)
    c = GaussMarkovCurrent(p, seed=5)
    assert c.state == (0.2, 0.1, -0.3)


def test_same_seed_reproduces_and_other_seed_differs():
    a = run(GaussMarkovCurrent(CurrentParams(), seed=42), 500, 0.05)
    b = run(GaussMarkovCurrent(CurrentParams(), seed=42), 500, 0.05)
    c = run(GaussMarkovCurrent(CurrentParams(), seed=43), 500, 0.05)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 1e-4


def test_reset_restores_mean_and_stream():
    cur = GaussMarkovCurrent(CurrentParams(), seed=7)
    first = run(cur, 200, 0.1)
    assert cur.state != (0.1, 0.0, 0.0)
    cur.reset()
    assert cur.state == (0.1, 0.0, 0.0)
    np.testing.assert_array_equal(run(cur, 200, 0.1), first)


def test_zero_noise_stays_exactly_at_mean():
    p = CurrentParams(mean_speed=0.1, mean_alpha=0.05, mean_beta=0.3, q=(0.0, 0.0, 0.0))
    cur = GaussMarkovCurrent(p, seed=1)
    states = run(cur, 1000, 0.01)
    assert np.all(states == np.array([0.1, 0.05, 0.3]))
    # mu = 0 too (a random walk without noise) stays put.
    p0 = CurrentParams(mu=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0))
    assert np.all(run(GaussMarkovCurrent(p0, seed=1), 100, 0.1) == np.array([0.1, 0.0, 0.0]))


def test_bounds_respected_over_long_run():
    # Noise large enough that the process hits both bounds often.
    p = CurrentParams(mean_speed=0.1, mu=(0.01, 0.01, 0.01), q=(0.01, 0.5, 0.5),
                      speed_bounds=(0.05, 0.2), angle_bound=0.4)
    states = run(GaussMarkovCurrent(p, seed=3), 20000, 0.1)
    assert states[:, 0].min() >= 0.05 and states[:, 0].max() <= 0.2
    assert np.abs(states[:, 1:]).max() <= 0.4
    # ... and the bounds are actually reached (the clamp is exercised).
    assert np.any(states[:, 0] == 0.05) and np.any(states[:, 0] == 0.2)
    assert np.any(states[:, 1] == 0.4) and np.any(states[:, 2] == -0.4)


def test_stationary_variance_matches_q_over_2mu():
    # mu h = 1: consecutive samples correlate by exp(-1) = 0.37, so 20000 steps give about 9000
    # effective samples and a relative standard error of the variance near 1.5 %; 10 % is safe.
    mu = (1.0, 0.5, 2.0)
    q = (2e-4, 1e-4, 4e-4)
    p = CurrentParams(mean_speed=0.25, mu=mu, q=q, speed_bounds=(0.0, 0.5), angle_bound=math.pi / 2)
    states = run(GaussMarkovCurrent(p, seed=11), 20000, 1.0)
    dev = states[200:] - p.mean
    expected = np.array(q) / (2.0 * np.array(mu))  # 1e-4 each
    np.testing.assert_allclose(dev.var(axis=0), expected, rtol=0.10)
    np.testing.assert_allclose(dev.mean(axis=0), 0.0, atol=3e-3)


def test_random_walk_increment_variance_is_q_h():
    p = CurrentParams(mean_speed=0.25, mu=(0.0, 0.0, 0.0), q=(2e-6, 2e-5, 4e-5),
                      speed_bounds=(0.0, 0.5), angle_bound=math.pi / 2)
    h = 0.5
    states = run(GaussMarkovCurrent(p, seed=13), 10000, h)
    assert np.all(states[:, 0] > 0.0) and np.all(states[:, 0] < 0.5)  # no clamping in this run
    assert np.all(np.abs(states[:, 1:]) < math.pi / 2)
    inc = np.diff(states, axis=0)
    np.testing.assert_allclose(inc.var(axis=0), np.array(p.q) * h, rtol=0.10)


def test_step_std_formula():
    mu, q, h = 0.3, 2e-4, 0.7
    expected = math.sqrt(q * (1.0 - math.exp(-2.0 * mu * h)) / (2.0 * mu))
    assert gauss_markov_std(mu, q, h) == pytest.approx(expected, rel=1e-14)
    assert gauss_markov_std(0.0, q, h) == pytest.approx(math.sqrt(q * h), rel=1e-14)
    # Continuous in mu at 0.
    assert gauss_markov_std(1e-12, q, h) == pytest.approx(math.sqrt(q * h), rel=1e-9)


def test_pure_step_without_noise_decays_exponentially():
    x = gauss_markov_step(np.array([0.3]), np.array([0.1]), [0.5], [1e-4], [0.0], [1.0], 2.0,
                          np.array([0.0]))
    assert x[0] == pytest.approx(0.1 + 0.2 * math.exp(-1.0), rel=1e-14)


def test_velocity_ned_magnitude_and_direction():
    p = CurrentParams(mean_speed=0.3, mean_alpha=0.2, mean_beta=-0.7, mu=(1.0, 1.0, 1.0),
                      q=(1e-3, 1e-2, 1e-2))
    cur = GaussMarkovCurrent(p, seed=9)
    for _ in range(200):
        Vc, alpha, beta = cur.step(0.1)
        v = cur.velocity_ned()
        assert np.linalg.norm(v) == pytest.approx(Vc, abs=1e-14)
    np.testing.assert_allclose(current_ned(0.1, 0.0, 0.0), [0.1, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(current_ned(0.1, 0.0, math.pi / 2), [0.0, 0.1, 0.0], atol=1e-15)
    np.testing.assert_allclose(current_ned(0.1, math.pi / 2, 0.0), [0.0, 0.0, 0.1], atol=1e-15)


def test_current_body_rotates_into_body_frame():
    # Vehicle heading east (yaw +90 deg): a current flowing north comes from its port side,
    # i.e. it moves along the body's -y axis.
    psi = math.pi / 2
    R_nb = np.array([[math.cos(psi), -math.sin(psi), 0.0],
                     [math.sin(psi), math.cos(psi), 0.0],
                     [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(current_body(R_nb, np.array([0.1, 0.0, 0.0])), [0.0, -0.1, 0.0],
                               atol=1e-15)


def test_invalid_parameters_are_rejected():
    with pytest.raises(ConfigError, match="q"):
        CurrentParams(q=(-1e-4, 0.0, 0.0))
    with pytest.raises(ConfigError, match="mu"):
        CurrentParams(mu=(0.1, 0.1))
    with pytest.raises(ConfigError, match="speed_bounds"):
        CurrentParams(mean_speed=0.6)
    with pytest.raises(ConfigError, match="mean_beta"):
        CurrentParams(mean_beta=2.0)
    with pytest.raises(ValueError, match="h must be"):
        GaussMarkovCurrent(CurrentParams(), seed=0).step(0.0)
