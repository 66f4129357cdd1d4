"""Thruster geometry, T200 curve and allocation (uvms_fmu.thrusters)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import linprog

from uvms_fmu.preset import load_vehicle
from uvms_fmu.thrusters import (
    allocate,
    allocate_report,
    allocation_matrix,
    command_from_force,
    force_from_command,
    thrust_limits,
)

AXES = "X Y Z K M N".split()


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("bluerov2_heavy")


@pytest.fixture(scope="module")
def B(vehicle):
    return allocation_matrix(vehicle)


@pytest.fixture(scope="module")
def limits(vehicle):
    return thrust_limits(vehicle)


# --------------------------------------------------------------------------- geometry
def test_allocation_matrix_shape_rank_and_unit_directions(B):
    assert B.shape == (6, 8)
    assert np.linalg.matrix_rank(B) == 6
    np.testing.assert_allclose(np.linalg.norm(B[0:3], axis=0), 1.0, atol=1e-12)


def test_allocation_matrix_columns_are_d_and_r_cross_d(vehicle, B):
    for i, t in enumerate(vehicle.thrusters):
        np.testing.assert_allclose(B[0:3, i], t.direction, atol=1e-15)
        np.testing.assert_allclose(B[3:6, i], np.cross(t.position, t.direction), atol=1e-15)
    # One column by hand: T1 at (0.156, 0.111, 0.085) pushing (1, -1, 0)/sqrt2.
    a = 1.0 / math.sqrt(2.0)
    expected_t1 = [a, -a, 0.0, 0.085 * a, 0.085 * a, -(0.156 + 0.111) * a]
    np.testing.assert_allclose(B[:, 0], expected_t1, atol=1e-12)
    # T5 at (0.12, 0.218, 0) pushing up (0, 0, -1): Z = -1, K = -0.218, M = +0.12.
    np.testing.assert_allclose(B[:, 4], [0, 0, -1, -0.218, 0.12, 0], atol=1e-12)


# ArduSub VECTORED_6DOF motor factors (roll, pitch, yaw, throttle, forward, lateral),
# from /work/shared/design/parameters.md.
ARDUSUB_6DOF = [
    (0, 0, +1, 0, -1, +1),
    (0, 0, -1, 0, -1, -1),
    (0, 0, -1, 0, +1, +1),
    (0, 0, +1, 0, +1, -1),
    (+1, -1, 0, -1, 0, 0),
    (-1, -1, 0, -1, 0, 0),
    (+1, +1, 0, -1, 0, 0),
    (-1, +1, 0, -1, 0, 0),
]


def ardusub_in_our_axes(factors) -> np.ndarray:
    """ArduSub (roll, pitch, yaw, throttle, forward, lateral) -> our [X Y Z K M N].

    throttle is up, our Z is down: Z = -throttle.
    """
    roll, pitch, yaw, throttle, forward, lateral = factors
    return np.array([forward, lateral, -throttle, roll, pitch, yaw], dtype=float)


def measured_ardusub_signs(B) -> list[int]:
    """Per motor: the one sign s_i with sign(B[j, i]) == s_i sign(A[j, i]) on ArduSub's nonzeros."""
    signs = []
    for i, factors in enumerate(ARDUSUB_6DOF):
        a = ardusub_in_our_axes(factors)
        nz = a != 0
        s = np.sign(B[nz, i]) * np.sign(a[nz])
        assert np.all(s == s[0]), f"motor {i + 1}: no single sign maps ArduSub to B ({s})"
        signs.append(int(s[0]))
    return signs


def test_sign_pattern_against_ardusub(B):
    # Measured: every column of our B is the negative of ArduSub's motor i on ArduSub's nonzero
    # entries (ArduSub's positive output pushes the other way), as the preset comment says.
    assert measured_ardusub_signs(B) == [-1] * 8


def test_zero_pattern_against_ardusub(B):
    # Where ArduSub has zeros, B is zero too, except roll K and pitch M of the horizontal T1..T4:
    # they sit 0.085 m below the CG (z = +0.085), so their force has a lever arm
    # (K, M) = (-z d_y, z d_x) of magnitude 0.085/sqrt2 = 0.0601 N m/N that ArduSub's mixer ignores.
    lever = 0.085 / math.sqrt(2.0)
    for i, factors in enumerate(ARDUSUB_6DOF):
        a = ardusub_in_our_axes(factors)
        for j in range(6):
            if a[j] != 0:
                continue
            if i < 4 and AXES[j] in ("K", "M"):
                assert abs(abs(B[j, i]) - lever) < 1e-12, (i, AXES[j], B[j, i])
            else:
                assert abs(B[j, i]) < 1e-12, (i, AXES[j], B[j, i])


# --------------------------------------------------------------------------- T200 curve
def test_thrust_limits(vehicle, limits):
    assert limits == (-39.9, 51.5)
    assert force_from_command(vehicle, 1.0) == 51.5
    assert force_from_command(vehicle, -1.0) == -39.9


def test_force_at_published_points(vehicle):
    published = {1100: -39.9, 1300: -14.1, 1400: -4.7, 1472: 0.0, 1528: 0.0,
                 1600: 5.9, 1700: 17.8, 1900: 51.5}
    for pwm, force in published.items():
        c = (pwm - 1500.0) / 400.0
        assert force_from_command(vehicle, c) == pytest.approx(force, abs=1e-12), pwm


def test_force_between_points_is_linear(vehicle):
    # Halfway between 1600 us (5.9 N) and 1700 us (17.8 N).
    assert force_from_command(vehicle, 150.0 / 400.0) == pytest.approx(0.5 * (5.9 + 17.8), abs=1e-12)


def test_commands_outside_range_are_clipped(vehicle):
    assert force_from_command(vehicle, 3.0) == 51.5
    assert force_from_command(vehicle, -1.5) == -39.9


def test_deadband_gives_zero_force(vehicle):
    c = np.linspace(-28.0 / 400.0, 28.0 / 400.0, 101)
    assert np.all(force_from_command(vehicle, c) == 0.0)
    assert force_from_command(vehicle, 29.0 / 400.0) > 0.0
    assert force_from_command(vehicle, -29.0 / 400.0) < 0.0


def test_round_trip_outside_deadband(vehicle):
    c = np.linspace(-1.0, 1.0, 4001)
    c = c[np.abs(c) > 28.0 / 400.0 + 1e-9]  # strictly outside 1472..1528 us (edges give 0 N)
    back = command_from_force(vehicle, force_from_command(vehicle, c))
    np.testing.assert_allclose(back, c, rtol=0, atol=1e-12)


def test_inverse_round_trip_in_force(vehicle, limits):
    f = np.linspace(limits[0], limits[1], 3001)
    np.testing.assert_allclose(force_from_command(vehicle, command_from_force(vehicle, f)), f,
                               rtol=0, atol=1e-12)


def test_inverse_special_values(vehicle):
    assert command_from_force(vehicle, 0.0) == 0.0
    assert isinstance(command_from_force(vehicle, 0.0), float)
    # Round-off around 0 N (|f| <= F_ZERO = 1e-9 N) is no thrust, not a deadband edge.
    assert command_from_force(vehicle, 1e-17) == 0.0
    assert command_from_force(vehicle, -1e-12) == 0.0
    assert command_from_force(vehicle, 1e-9) == 0.0
    # The smallest real forces map to the deadband edges (1528 us / 1472 us).
    assert command_from_force(vehicle, 1e-8) == pytest.approx(28.0 / 400.0, abs=1e-9)
    assert command_from_force(vehicle, -1e-8) == pytest.approx(-28.0 / 400.0, abs=1e-9)
    assert command_from_force(vehicle, 1000.0) == 1.0
    assert command_from_force(vehicle, 51.5) == 1.0
    assert command_from_force(vehicle, -1000.0) == -1.0
    assert command_from_force(vehicle, -39.9) == -1.0


def test_curve_is_monotone(vehicle):
    c = np.linspace(-1.2, 1.2, 5001)
    f = force_from_command(vehicle, c)
    assert np.all(np.diff(f) >= 0.0)
    outside = np.abs(c) > 28.0 / 400.0 + 1e-9
    inside_range = np.abs(c) < 1.0
    strict = outside[:-1] & outside[1:] & inside_range[:-1] & inside_range[1:] & (np.sign(c[:-1]) == np.sign(c[1:]))
    assert np.all(np.diff(f)[strict] > 0.0)
    g = np.linspace(-60.0, 60.0, 5001)
    assert np.all(np.diff(command_from_force(vehicle, g)) >= 0.0)


def test_curve_is_vectorised(vehicle):
    c = np.array([[-1.0, 0.0], [0.25, 1.0]])
    f = force_from_command(vehicle, c)
    assert f.shape == (2, 2)
    assert command_from_force(vehicle, f).shape == (2, 2)
    assert isinstance(force_from_command(vehicle, 0.5), float)


# --------------------------------------------------------------------------- allocation
def random_wrenches(n, scale, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, size=(n, 6)) * np.asarray(scale)


def test_no_saturation_reproduces_tau(B, limits):
    for tau in random_wrenches(50, [10.0, 10.0, 10.0, 2.0, 2.0, 2.0], seed=1):
        r = allocate_report(B, tau, *limits)
        assert not r.saturated.any()
        assert r.iterations == 1
        np.testing.assert_allclose(B @ r.u, tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(r.tau_achieved, B @ r.u, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(allocate(B, tau, *limits), r.u)


def test_unlimited_equals_numpy_pinv(B):
    for tau in random_wrenches(10, [100.0] * 3 + [20.0] * 3, seed=2):
        u = allocate(B, tau, -np.inf, np.inf)
        np.testing.assert_allclose(u, np.linalg.pinv(B) @ tau, rtol=0, atol=1e-9)


def test_weighted_solution_is_the_weighted_minimum_norm(B):
    rng = np.random.default_rng(3)
    w = rng.uniform(0.5, 4.0, size=8)
    null = np.linalg.svd(B)[2][6:].T  # (8, 2) basis of B's null space
    for tau in random_wrenches(10, [10.0] * 3 + [2.0] * 3, seed=4):
        u = allocate(B, tau, -np.inf, np.inf, weights=w)
        np.testing.assert_allclose(B @ u, tau, rtol=0, atol=1e-9)
        # Optimality of min u' W u subject to B u = tau: W u is orthogonal to the null space.
        np.testing.assert_allclose(null.T @ (w * u), 0.0, atol=1e-9)
        assert u @ (w * u) < (u + null[:, 0]) @ (w * (u + null[:, 0]))
    # A heavily weighted thruster works less.
    tau = np.array([10.0, 0, 5.0, 0, 0, 1.0])
    heavy = np.ones(8)
    heavy[0] = 100.0
    assert abs(allocate(B, tau, -np.inf, np.inf, weights=heavy)[0]) < abs(allocate(B, tau, -np.inf, np.inf)[0])


@pytest.mark.parametrize("failed", range(8))
def test_one_thruster_disabled(B, limits, failed):
    tau = np.array([10.0, 0.0, 5.0, 0.0, 0.0, 1.0])
    enabled = np.ones(8, dtype=bool)
    enabled[failed] = False
    r = allocate_report(B, tau, *limits, enabled=enabled)
    assert r.u[failed] == 0.0
    assert not r.saturated.any()
    np.testing.assert_allclose(B @ r.u, tau, rtol=0, atol=1e-9)
    assert np.all(r.u >= limits[0]) and np.all(r.u <= limits[1])


def test_all_disabled_gives_zero(B, limits):
    u = allocate(B, np.ones(6), *limits, enabled=np.zeros(8, dtype=bool))
    np.testing.assert_array_equal(u, np.zeros(8))


def max_along_axis(B, limits, axis, sign):
    """Largest sign*tau[axis] reachable with the other five axes exactly zero (linprog)."""
    others = [j for j in range(6) if j != axis]
    res = linprog(-sign * B[axis], A_eq=B[others], b_eq=np.zeros(5),
                  bounds=[limits] * B.shape[1], method="highs")
    assert res.status == 0
    return float(sign * B[axis] @ res.x)


def test_large_surge_saturates_at_maximum(B, limits):
    tau = np.array([200.0, 0, 0, 0, 0, 0])
    r = allocate_report(B, tau, *limits)
    assert np.all(r.u >= limits[0] - 1e-12) and np.all(r.u <= limits[1] + 1e-12)
    best = max_along_axis(B, limits, 0, +1)  # 2 (51.5 + 39.9) / sqrt2 = 129.26 N
    assert best == pytest.approx(2 * (51.5 + 39.9) / math.sqrt(2.0), rel=1e-9)
    assert r.tau_achieved[0] >= 0.95 * best
    assert r.tau_achieved[0] <= best + 1e-9
    # The clamped horizontals leave the verticals an exactly solvable pitch remainder:
    # the other axes stay at zero up to rounding.
    np.testing.assert_allclose(r.tau_achieved[1:], 0.0, atol=1e-6)
    assert r.saturated[:4].all()


@pytest.mark.parametrize("axis", [0, 1, 2, 5])
@pytest.mark.parametrize("sign", [+1, -1])
def test_pure_axis_overload(B, limits, axis, sign):
    # Force and yaw axes: the redistribution reaches the linprog optimum without leaking.
    tau = np.zeros(6)
    tau[axis] = sign * 500.0
    r = allocate_report(B, tau, *limits)
    assert np.all(r.u >= limits[0] - 1e-12) and np.all(r.u <= limits[1] + 1e-12)
    best = max_along_axis(B, limits, axis, sign)
    assert sign * r.tau_achieved[axis] >= 0.95 * best
    others = [j for j in range(6) if j != axis]
    np.testing.assert_allclose(r.tau_achieved[others], 0.0, atol=1e-6)


@pytest.mark.parametrize("axis", [3, 4])
def test_roll_pitch_overload_stays_within_limits_and_leaks_little(B, limits, axis):
    # An infeasible roll/pitch demand: forces stay within limits, the demanded axis reaches at
    # least the linprog maximum's 95 %, and the least-squares leak into other axes stays a few N
    # at 1.5x overload (measured: 1.4 N sway, 3.6 N heave for roll; 0.8 N surge, 1.1 N heave
    # for pitch).
    best = max_along_axis(B, limits, axis, +1)
    tau = np.zeros(6)
    tau[axis] = 1.5 * best
    r = allocate_report(B, tau, *limits)
    assert np.all(r.u >= limits[0] - 1e-12) and np.all(r.u <= limits[1] + 1e-12)
    assert r.tau_achieved[axis] >= 0.95 * best
    others = [j for j in range(6) if j != axis]
    assert np.max(np.abs(r.tau_achieved[others])) < 5.0


def test_per_thruster_limits(B):
    lo = np.full(8, -39.9)
    hi = np.full(8, 51.5)
    lo[0], hi[0] = -5.0, 5.0  # a weak T1
    tau = np.array([40.0, 0, 0, 0, 0, 0])
    r = allocate_report(B, tau, lo, hi)
    assert -5.0 <= r.u[0] <= 5.0
    assert r.saturated[0]
    # 40 N surge is still reachable with T1 limited: the others take over.
    np.testing.assert_allclose(r.tau_achieved, tau, atol=1e-9)
    assert np.all(r.u >= lo - 1e-12) and np.all(r.u <= hi + 1e-12)


def test_forces_map_to_valid_commands(vehicle, B, limits):
    u = allocate(B, np.array([200.0, -50.0, 80.0, 5.0, -3.0, 20.0]), *limits)
    c = command_from_force(vehicle, u)
    assert np.all(np.abs(c) <= 1.0)
    np.testing.assert_allclose(force_from_command(vehicle, c), u, atol=1e-9)


def test_allocation_is_deterministic(B, limits):
    tau = np.array([150.0, 40.0, -30.0, 10.0, 4.0, 25.0])
    u1 = allocate(B, tau, *limits)
    u2 = allocate(B, tau.copy(), *limits)
    np.testing.assert_array_equal(u1, u2)


def test_allocation_rejects_bad_shapes(B, limits):
    with pytest.raises(ValueError, match="tau"):
        allocate(B, np.zeros(5), *limits)
    with pytest.raises(ValueError, match="B"):
        allocate(B[:5], np.zeros(6), *limits)
    with pytest.raises(ValueError, match="f_min"):
        allocate(B, np.zeros(6), np.zeros(7), 1.0)
    with pytest.raises(ValueError, match="enabled"):
        allocate(B, np.zeros(6), *limits, enabled=np.ones(7, dtype=bool))
    with pytest.raises(ValueError, match="weights"):
        allocate(B, np.zeros(6), *limits, weights=np.zeros(8))
    with pytest.raises(ValueError, match="f_min must be <= f_max"):
        allocate(B, np.zeros(6), 1.0, -1.0)
