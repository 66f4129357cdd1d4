"""Reference planners (uvms_fmu.planner): profiles, per-axis trajectories, the end-effector CLIK."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uvms_fmu.errors import UVMSError
from uvms_fmu.preset import load_uvms
from uvms_fmu.planner import (
    EndEffectorPlanner,
    Segment,
    TrajectoryPlanner,
    ee_position_ned,
    quintic,
    sine,
    task_forward,
    task_jacobian,
)
from uvms_fmu.rigidbody import build_chain, end_effector_pose


@pytest.fixture(scope="module")
def params():
    return load_uvms()


@pytest.fixture(scope="module")
def chain(params):
    return build_chain(params)


def fd(fun, t, eps=1e-5):
    return (fun(t + eps) - fun(t - eps)) / (2 * eps)


# --------------------------------------------------------------------------- profiles
def test_quintic_endpoints_midpoint_and_outside():
    a, b = np.array([0.0, -1.0, 2.0]), np.array([1.0, 3.0, 2.0])
    for t, want in ((2.0, a), (1.0, a), (6.0, b), (9.0, b), (4.0, 0.5 * (a + b))):
        x, xd, xdd = quintic(t, 2.0, 4.0, a, b)
        np.testing.assert_allclose(x, want, atol=1e-12)
        assert x.shape == (3,)
    for t in (1.0, 2.0, 6.0, 9.0):  # at rest at and beyond both ends
        _, xd, xdd = quintic(t, 2.0, 4.0, a, b)
        np.testing.assert_allclose(xd, 0.0, atol=1e-12)
        np.testing.assert_allclose(xdd, 0.0, atol=1e-12)
    # peak speed of the minimum-jerk profile: 15/8 (b - a)/T at the midpoint
    np.testing.assert_allclose(quintic(4.0, 2.0, 4.0, a, b)[1], 15 / 8 * (b - a) / 4.0, rtol=1e-12)
    with pytest.raises(UVMSError):
        quintic(0.0, 0.0, 0.0, a, b)


def test_quintic_derivatives_match_finite_differences():
    a, b = np.array([0.3, -2.0]), np.array([-1.0, 5.0])
    for t in np.linspace(0.6, 4.4, 17):
        x, xd, xdd = quintic(t, 0.5, 4.0, a, b)
        np.testing.assert_allclose(xd, fd(lambda s: quintic(s, 0.5, 4.0, a, b)[0], t), atol=1e-8)
        np.testing.assert_allclose(xdd, fd(lambda s: quintic(s, 0.5, 4.0, a, b)[1], t), atol=1e-7)


def test_sine_and_derivatives():
    x, xd, xdd = sine(1.3, 2.0, 0.5, 0.4, 0.2)
    assert x == pytest.approx(2.0 + 0.5 * math.sin(0.4 * 1.3 + 0.2))
    for t in (0.0, 1.3, 7.0):
        assert sine(t, 2.0, 0.5, 0.4, 0.2)[1] == pytest.approx(fd(lambda s: sine(s, 2.0, 0.5, 0.4, 0.2)[0], t), abs=1e-8)
        assert sine(t, 2.0, 0.5, 0.4, 0.2)[2] == pytest.approx(fd(lambda s: sine(s, 2.0, 0.5, 0.4, 0.2)[1], t), abs=1e-8)


# --------------------------------------------------------------------------- per-axis trajectories
def test_experiment1_heading_step_and_wrist_sine(params):
    home, w = params.arm.home, params.arm.wrist_twist
    xi0 = np.concatenate((np.zeros(6), home))
    plan = TrajectoryPlanner(xi0, [Segment(5, "quintic", t0=0.0, T=10.0, target=math.pi / 2),
                                   Segment(6 + w, "sine", t0=0.0, amplitude=2.0, omega=0.4)])
    others = [i for i in range(xi0.size) if i not in (5, 6 + w)]
    for t in np.linspace(0.0, 30.0, 61):
        ref = plan.reference(t)
        psi = quintic(t, 0.0, 10.0, 0.0, math.pi / 2)
        assert ref.xi_d[5] == pytest.approx(float(psi[0]))
        assert ref.xi_d[6 + w] == pytest.approx(home[w] + 2 * math.sin(0.4 * t))
        assert ref.xidot_d[6 + w] == pytest.approx(0.8 * math.cos(0.4 * t))
        assert ref.xiddot_d[6 + w] == pytest.approx(-0.32 * math.sin(0.4 * t))
        np.testing.assert_array_equal(ref.xi_d[others], xi0[others])
        np.testing.assert_array_equal(ref.xidot_d[others], 0.0)
        np.testing.assert_array_equal(ref.xiddot_d[others], 0.0)
    assert plan.reference(12.0).xi_d[5] == pytest.approx(math.pi / 2)
    for t in (0.7, 5.0, 9.3, 14.0):  # analytic derivatives of the whole vector
        np.testing.assert_allclose(plan.reference(t).xidot_d, fd(lambda s: plan.reference(s).xi_d, t), atol=1e-7)
        np.testing.assert_allclose(plan.reference(t).xiddot_d, fd(lambda s: plan.reference(s).xidot_d, t), atol=1e-6)
    # the wrist stays inside its limits
    j = params.arm.joints[w]
    assert j.lower <= home[w] - 2.0 and home[w] + 2.0 <= j.upper


def test_quintics_chain_and_sine_window():
    xi0 = np.arange(10, dtype=float)
    plan = TrajectoryPlanner(xi0, [
        Segment(0, "quintic", t0=6.0, T=4.0, target=3.0),  # given out of order on purpose
        Segment(0, "quintic", t0=0.0, T=5.0, target=1.0),
        Segment(0, "hold", t0=5.0, T=1.0),
        Segment(2, "sine", t0=2.0, T=math.pi / 0.5, amplitude=0.3, omega=0.5),
    ])
    assert plan.reference(0.0).xi_d[0] == pytest.approx(0.0)
    assert plan.reference(2.5).xi_d[0] == pytest.approx(0.5)  # first move from xi0 = 0 to 1
    assert plan.reference(5.5).xi_d[0] == pytest.approx(1.0)
    assert plan.reference(8.0).xi_d[0] == pytest.approx(2.0)  # second move starts at 1, not at xi0
    assert plan.reference(20.0).xi_d[0] == pytest.approx(3.0)
    for t in (5.0, 6.0):  # at rest at the junction
        assert plan.reference(t).xidot_d[0] == pytest.approx(0.0, abs=1e-12)
    # the sine adds to xi0[2] only inside its window (a half period: zero at both ends)
    assert plan.reference(1.0).xi_d[2] == 2.0
    assert plan.reference(2.0 + math.pi).xi_d[2] == pytest.approx(2.3)
    assert plan.reference(20.0).xi_d[2] == 2.0
    assert plan.reference(20.0).xidot_d[2] == 0.0
    # the EE planner's interface
    np.testing.assert_array_equal(plan.step(8.0, 0.01).xi_d, plan.reference(8.0).xi_d)


def test_bad_segments_are_rejected():
    with pytest.raises(UVMSError, match="overlap"):
        TrajectoryPlanner(np.zeros(10), [Segment(0, "quintic", 0.0, 5.0, 1.0), Segment(0, "quintic", 4.0, 2.0, 0.0)])
    with pytest.raises(UVMSError, match="kind"):
        TrajectoryPlanner(np.zeros(10), [Segment(0, "ramp", 0.0, 5.0, 1.0)])
    with pytest.raises(UVMSError, match="axis"):
        TrajectoryPlanner(np.zeros(10), [Segment(10, "hold")])


# --------------------------------------------------------------------------- end-effector task
def random_state(params, rng):
    eta = np.concatenate((rng.uniform(-3, 3, 3), rng.uniform(-1.0, 1.0, 2) * [math.pi, 1.2],
                          rng.uniform(-math.pi, math.pi, 1)))
    q = np.array([rng.uniform(j.lower, j.upper) for j in params.arm.joints])
    return np.concatenate((eta, q))


def test_ee_position_ned(params, chain):
    xi = np.concatenate((np.array([1.0, 2.0, 3.0, 0.0, 0.0, math.pi / 2]), params.arm.home))
    _, r = end_effector_pose(chain, xi[6:])
    # heading 90 deg: body x points to NED y (east), body y to -x
    np.testing.assert_allclose(ee_position_ned(chain, xi), [1.0 - r[1], 2.0 + r[0], 3.0 + r[2]], atol=1e-12)


def test_task_jacobian_matches_finite_differences(params, chain):
    rng = np.random.default_rng(3)
    for _ in range(20):
        xi = random_state(params, rng)
        J = task_jacobian(chain, xi)
        Jfd = np.zeros_like(J)
        for k in range(xi.size):
            d = np.zeros(xi.size)
            d[k] = 1e-6
            Jfd[:, k] = (task_forward(chain, xi + d) - task_forward(chain, xi - d)) / 2e-6
        np.testing.assert_allclose(J, Jfd, atol=1e-7)
        assert np.abs(J[0:3, 3:6]).max() > 1e-2  # the attitude coupling is exercised


def run_planner(params, xi0, delta, T, t_end, h=0.01, **kw):
    """Run the planner; returns (goal, xi_d, xidot_d, xiddot_d) per step, and the planner."""
    chain = build_chain(params)
    goal = ee_position_ned(chain, xi0) + np.asarray(delta, float)
    pl = EndEffectorPlanner(params, xi0, goal, 0.0, T, chain=chain, **kw)
    refs = [pl.step(k * h, h) for k in range(int(round(t_end / h)) + 1)]
    X = np.array([r.xi_d for r in refs])
    return goal, X, np.array([r.xidot_d for r in refs]), np.array([r.xiddot_d for r in refs]), pl


def vehicle_share(chain, X, i0, i1):
    """Share of the EE displacement between steps i0 and i1 that the vehicle's translation makes
    (projection on the EE displacement; the rest is the arm, attitude being held)."""
    dp = ee_position_ned(chain, X[i1]) - ee_position_ned(chain, X[i0])
    return float((X[i1, 0:3] - X[i0, 0:3]) @ dp / (dp @ dp))


def first_within(chain, X, goal, radius, stride=5):
    for i in range(0, len(X), stride):
        if np.linalg.norm(goal - ee_position_ned(chain, X[i])) < radius:
            return i
    raise AssertionError(f"the EE never came within {radius} m of the goal")


EXP2 = dict(delta=[1.8, 1.2, 0.0], T=40.0, h=0.01)


@pytest.fixture(scope="module")
def exp2(params):
    xi0 = np.concatenate((np.zeros(6), params.arm.home))
    return run_planner(params, xi0, EXP2["delta"], EXP2["T"], 60.0, EXP2["h"])


def test_exp2_reaches_goal_with_attitude_held(params, chain, exp2):
    goal, X, XD, XDD, pl = exp2
    assert np.linalg.norm(ee_position_ned(chain, X[-1]) - goal) < 1e-3
    assert np.degrees(np.abs(X[:, 3:6]).max()) < 1.0
    # it follows the straight quintic line all along (CLIK), not just at the end
    p0 = ee_position_ned(chain, X[0])
    for k in range(0, len(X), 250):
        p_d = quintic(k * EXP2["h"], 0.0, EXP2["T"], p0, goal)[0]
        assert np.linalg.norm(ee_position_ned(chain, X[k]) - p_d) < 5e-3
    # first step: xiddot_d = 0 and at rest; xiddot_d is the difference quotient of xidot_d
    np.testing.assert_array_equal(XDD[0], 0.0)
    np.testing.assert_allclose(XDD[1:], np.diff(XD, axis=0) / EXP2["h"], atol=1e-9)
    np.testing.assert_allclose(X[1:], X[:-1] + EXP2["h"] * XD[:-1], atol=1e-12)


def test_exp2_joint_positions_and_rates_within_limits(params, exp2):
    _, X, XD, XDD, _ = exp2
    lo = np.array([j.lower for j in params.arm.joints])
    hi = np.array([j.upper for j in params.arm.joints])
    vmax = np.array([j.velocity for j in params.arm.joints])
    assert np.all(X[:, 6:] >= lo) and np.all(X[:, 6:] <= hi)
    assert np.all(np.abs(XD[:, 6:]) <= vmax + 1e-12)
    # the smooth blend keeps the feed-forward acceleration small (a hard switch gives ~20 rad/s^2)
    assert np.abs(XDD[:, 6:]).max() < 2.0
    assert np.abs(XDD[:, 0:3]).max() < 0.3


def test_exp2_two_stages(params, chain, exp2):
    goal, X, _, _, _ = exp2
    half = int(round(0.5 * EXP2["T"] / EXP2["h"]))
    # first half: the vehicle makes the motion; the arm < 0.2 % (unweighted CLIK leaves ~1.2 % to it)
    assert vehicle_share(chain, X, 0, half) > 0.998
    np.testing.assert_allclose(X[half, 6:], X[0, 6:], atol=0.01)
    # final 0.2 m: the arm makes a large share (~44 %; unweighted CLIK: ~1 %)
    i = first_within(chain, X, goal, 0.2)
    assert 1.0 - vehicle_share(chain, X, i, len(X) - 1) > 0.3
    assert np.abs(X[-1, 6:] - X[i, 6:]).max() > 0.2  # rad: the joints move measurably


def test_staging_assertions_fail_without_the_weighting(params, chain):
    """Controls: the thresholds above separate the designed weighting from the alternatives."""
    xi0 = np.concatenate((np.zeros(6), params.arm.home))
    # uniform weights: the arm stays almost still near the goal, and is not as quiet far away
    goal, X, *_ = run_planner(params, xi0, EXP2["delta"], EXP2["T"], 45.0, 0.02,
                              arm_weight_far=1.0, vehicle_weight_near=1.0)
    assert vehicle_share(chain, X, 0, 1000) < 0.998
    i = first_within(chain, X, goal, 0.2)
    assert 1.0 - vehicle_share(chain, X, i, len(X) - 1) < 0.3
    # a cheap arm everywhere: the first-half assertion (> 80 % by the vehicle) would fail
    goal, X, *_ = run_planner(params, xi0, EXP2["delta"], EXP2["T"], 20.0, 0.02,
                              arm_weight_far=0.01, arm_weight_near=0.01, vehicle_weight_far=100.0)
    assert vehicle_share(chain, X, 0, len(X) - 1) < 0.8


def test_joint_limit_weighting_keeps_joint_off_its_limit(params, chain):
    """A goal 0.15 m below the EE (inside near_radius, so the arm works) drives axis_c down toward
    its lower limit 0: the limit weight hands the motion over before the limit, the hard stop alone
    lets the joint run into it."""
    q0 = params.arm.home.copy()
    q0[2] = 0.3
    xi0 = np.concatenate((np.zeros(6), q0))
    goal, X, *_ = run_planner(params, xi0, [0.0, 0.0, 0.15], 5.0, 10.0)
    assert X[:, 8].min() > 0.1
    assert np.linalg.norm(ee_position_ned(chain, X[-1]) - goal) < 1e-6
    _, X0, *_ = run_planner(params, xi0, [0.0, 0.0, 0.15], 5.0, 10.0, limit_gain=0.0)
    assert X0[:, 8].min() < 0.01
    assert X0[:, 8].min() >= 0.0  # the hard stop


def test_joint_rate_cap(params, chain):
    xi0 = np.concatenate((np.zeros(6), params.arm.home))
    goal, X, XD, *_ = run_planner(params, xi0, [0.1, 0.05, 0.05], 0.5, 5.0)
    vmax = np.array([j.velocity for j in params.arm.joints])
    assert np.all(np.abs(XD[:, 6:]) <= vmax + 1e-12)
    assert np.isclose(np.abs(XD[:, 6:]).max(), vmax.max())  # the cap was active
    assert np.linalg.norm(ee_position_ned(chain, X[-1]) - goal) < 1e-4


def test_nonzero_initial_attitude_is_held(params, chain):
    xi0 = np.concatenate(([1.0, -2.0, 5.0, 0.1, -0.15, 2.5], params.arm.home))
    goal, X, *_ = run_planner(params, xi0, [0.4, -0.3, 0.2], 8.0, 15.0)
    assert np.abs(X[:, 3:6] - xi0[3:6]).max() < math.radians(0.5)
    assert np.linalg.norm(ee_position_ned(chain, X[-1]) - goal) < 1e-4


def test_step_checks_and_reset(params):
    xi0 = np.concatenate((np.zeros(6), params.arm.home))
    chain = build_chain(params)
    pl = EndEffectorPlanner(params, xi0, ee_position_ned(chain, xi0) + 1.0, 0.0, 5.0)
    first = [pl.step(k * 0.1, 0.1).xi_d for k in range(20)]
    with pytest.raises(UVMSError):
        pl.step(0.5, 0.1)  # back in time
    with pytest.raises(UVMSError):
        pl.step(3.0, 0.0)
    pl.reset()
    np.testing.assert_array_equal([pl.step(k * 0.1, 0.1).xi_d for k in range(20)], first)
    with pytest.raises(UVMSError):
        EndEffectorPlanner(params, xi0[:-1], [0.0, 0.0, 0.0], 0.0, 5.0)
    bad = xi0.copy()
    bad[7] = -0.1
    with pytest.raises(UVMSError):
        EndEffectorPlanner(params, bad, [0.0, 0.0, 0.0], 0.0, 5.0)
