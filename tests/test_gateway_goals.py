"""Goals in: SET_POSITION_TARGET_LOCAL_NED from a ground station moves the controller's set point.

Pure parts (goal parsing, yaw wrap, the built-in minimum-jerk move against the numpy reference's
quintic), then the loop over loopback UDP with the real FMUs: a vehicle goal through the built-in
move and through the planner FMU, and an end-effector goal through the planner FMU, each compared
with the planner FMU stepped directly (an independent instance, parameters written out here)."""

from __future__ import annotations

import copy
import math
import time
import tomllib

import numpy as np
import pytest

from gateway import goals as gl
from gateway.config import parse_config
from gateway.safety import State
from uvms_fmu.errors import ConfigError
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.planner import quintic

from gateway_rig import DT, EXAMPLE, Rig, example_dict

BASE = tomllib.loads(EXAMPLE.read_text())
N = 10  # task axes of the built FMUs: 6 + 4 joints
#: what Rig.sensors sends, as the gateway reads it (MAVLink floats are float32)
f32 = lambda x: float(np.float32(x))  # noqa: E731
MEASURED = [0.0, 0.0, 0.0, f32(0.01), f32(-0.02), f32(0.1), 0.0, 0.5, 0.5, 0.0]


@pytest.fixture(scope="session")
def planner_fmu(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")["UVMSPlanner", 2]


def make_config(fmu_path, planner, consts=None):
    d = example_dict(fmu_path)
    if consts is not None:
        d["fmu"]["inputs"] = consts
    d["planner"] = planner
    return parse_config(d, "goals.toml")


# --------------------------------------------------------------------------- pure
def test_goal_from_target():
    g = gl.goal_from_target(1, 0, 1.0, 2.0, 3.0, 0.5, "vehicle")
    assert g == gl.Goal(1.0, 2.0, 3.0, 0.5)
    g = gl.goal_from_target(1, gl.X_IGNORE | gl.YAW_IGNORE | 8 | 16 | 32, 1.0, 2.0, 3.0, 0.5, "vehicle")
    assert g == gl.Goal(None, 2.0, 3.0, None)
    g = gl.goal_from_target(1, 0, 1.0, 2.0, 3.0, math.nan, "end_effector")  # yaw not used for the ee
    assert g == gl.Goal(1.0, 2.0, 3.0, None)
    for args, text in [((8, 0, 1, 2, 3, 0, "vehicle"), "MAV_FRAME_LOCAL_NED"),
                       ((1, 1 | 2 | 4 | 1024, 1, 2, 3, 0, "vehicle"), "at least one"),
                       ((1, gl.Z_IGNORE, 1, 2, 3, 0, "end_effector"), "x, y and z"),
                       ((1, 0, 1, math.nan, 3, 0, "vehicle"), "y: expected a finite number"),
                       ((1, 0, 1, 2, 3, math.inf, "vehicle"), "yaw: expected a finite number")]:
        with pytest.raises(gl.GoalError, match=text):
            gl.goal_from_target(*args)


def test_vehicle_targets_take_yaw_the_short_way():
    xi = [0.0] * 5 + [3.0] + [0.0] * 4
    t = gl.vehicle_targets(gl.Goal(1.0, None, 2.0, -3.0), xi)
    assert set(t) == {1, 3, 6} and t[1] == 1.0 and t[3] == 2.0
    assert t[6] == pytest.approx(2 * math.pi - 3.0)  # +0.28 rad, not -6 rad
    assert gl.vehicle_targets(gl.Goal(None, None, None, 0.5), [0.0] * 10) == {6: 0.5}


def test_min_jerk_equals_the_numpy_reference():
    for a, b, T in [(0.0, 1.0, 2.0), (3.0, -1.5, 0.7), (0.2, 0.2, 5.0)]:
        for t in np.linspace(-0.5, T + 0.5, 37):
            x, xd, xdd = quintic(t, 0.0, T, a, b)
            assert gl.min_jerk(a, b, T, t) == pytest.approx((float(x), float(xd), float(xdd)), abs=1e-12)
    with pytest.raises(ValueError):
        gl.min_jerk(0, 1, 0, 0.5)


def test_quintic_from_meets_its_boundary_conditions_and_is_min_jerk_from_rest():
    rng = np.random.default_rng(3)
    for _ in range(200):
        a, va, aa, b = rng.normal(0, 1, 4)
        T = float(rng.uniform(0.2, 5.0))
        assert gl.quintic_from(a, va, aa, b, T, 0.0) == pytest.approx((a, va, aa), abs=1e-12)
        x, xd, xdd = gl.quintic_from(a, va, aa, b, T, T - 1e-12)  # the polynomial just before T
        assert (x, xd, xdd) == pytest.approx((b, 0.0, 0.0), abs=1e-6)
        assert gl.quintic_from(a, va, aa, b, T, T + 1.0) == (b, 0.0, 0.0)
        for t in np.linspace(0, T, 7):
            assert gl.quintic_from(a, 0.0, 0.0, b, T, t) == pytest.approx(gl.min_jerk(a, b, T, t), abs=1e-12)
        # xdot and xddot are the derivatives of x (central differences)
        t, h = 0.37 * T, 1e-5
        xm, xp = gl.quintic_from(a, va, aa, b, T, t - h), gl.quintic_from(a, va, aa, b, T, t + h)
        x, xd, xdd = gl.quintic_from(a, va, aa, b, T, t)
        assert (xp[0] - xm[0]) / (2 * h) == pytest.approx(xd, abs=1e-5 * (1 + abs(xd)))
        assert (xp[1] - xm[1]) / (2 * h) == pytest.approx(xdd, abs=1e-4 * (1 + abs(xdd)))


def test_a_goal_during_a_move_is_blended_in_without_a_jump():
    start = [0.0] * N
    mv = gl.MinJerkMove(start, {1: 1.0, 3: 0.5}, 4.0)
    dt = 0.01
    for _ in range(150):  # 1.5 s into the move: x and z moving
        mv.advance(dt)
    before = mv.sample()
    mv.retarget({1: -1.0}, 2.0)  # x turns round; z goes on with its own move
    after = mv.sample()
    assert after == before  # position, velocity and acceleration are continuous at the switch
    assert before[1][0] > 0.1  # (it was moving)
    xs = []
    while mv.t < 4.0 + 1e-9:
        mv.advance(dt)
        xs.append(mv.sample())
    assert mv.targets == {1: -1.0, 3: 0.5} and mv.T == pytest.approx(4.0) and mv.done
    x_end, z_end = xs[-1][0][0], xs[-1][0][2]
    assert x_end == pytest.approx(-1.0) and z_end == pytest.approx(0.5)
    # z followed its original move exactly
    for k, (x, xd, xdd) in enumerate(xs):
        t = 1.5 + (k + 1) * dt
        assert (x[2], xd[2], xdd[2]) == pytest.approx(gl.min_jerk(0.0, 0.5, 4.0, t), abs=1e-12)
    # no step anywhere in x's velocity: per-step changes stay small
    vx = [before[1][0]] + [s[1][0] for s in xs]
    assert max(abs(b - a) for a, b in zip(vx, vx[1:])) < 0.05


def test_hold_setpoint_latches_position_yaw_and_joints():
    xi_d = [1, 2, 3, 0.1, 0.2, 0.3, 0, 0, 0, 0]
    meas = {1: 5.0, 2: 6.0, 3: 7.0, 4: 0.4, 5: 0.5, 6: 0.6, 8: 0.9}
    assert gl.hold_setpoint(xi_d, meas) == [5, 6, 7, 0.1, 0.2, 0.6, 0, 0.9, 0, 0]


def test_planner_config_errors(fmu, tmp_path):
    for planner, field in [({"mode": "arm", "duration": 1.0}, "planner.mode"),
                           ({"mode": "vehicle", "duration": 0.0}, "planner.duration"),
                           ({"mode": "end_effector", "duration": 1.0}, "planner.path"),
                           ({"mode": "vehicle", "duration": 1.0, "parameters": {"h": 0.01}}, "planner.parameters"),
                           ({"mode": "vehicle", "duration": 1.0, "path": "p.fmu", "parameters": {"xi0[1]": 0.0}},
                            "planner.parameters.xi0[1]"),
                           ({"mode": "vehicle", "duration": 1.0, "path": "p.fmu", "parameters": {"h": 0.003}},
                            "rates.loop_hz"),
                           ({"mode": "vehicle", "duration": 1.0, "speed": 2}, "planner.speed")]:
        with pytest.raises(ConfigError) as ei:
            make_config(fmu, planner)
        assert ei.value.field == field, str(ei.value)
    d = copy.deepcopy(BASE)
    d["planner"] = {"mode": "vehicle", "duration": 1.0}
    d["inputs"].append({"fmu": "xi_d[1]", "source": "LOCAL_POSITION_NED.x", "timeout": 0.3})
    with pytest.raises(ConfigError) as ei:
        parse_config(d, "g.toml")
    assert ei.value.field == f"inputs[{len(d['inputs']) - 1}].fmu" and "set point" in str(ei.value)


# --------------------------------------------------------------------------- the loop
def send_goal(rig, conn, x, y, z, yaw, frame=1, mask=0, target=1):
    conn.mav.send(rig.dialect.MAVLink_set_position_target_local_ned_message(
        int(rig.now * 1000), target, 1, frame, mask, x, y, z, 0, 0, 0, 0, 0, 0, yaw, 0))
    time.sleep(0.002)


def run_and_record(rig, cycles):
    """The set point the controller FMU was given in each cycle (read back from the FMU)."""
    names = [f"{p}[{k}]" for p in ("xi_d", "xidot_d", "xiddot_d") for k in range(1, N + 1)]
    out = []
    for _ in range(cycles):
        rig.cycle()
        out.append(np.array(rig.gw.fmu.get(names)).reshape(3, N))
    return out


def test_goal_policy_who_may_send_and_what(fmu, dialect):
    r = Rig(make_config(fmu, {"mode": "vehicle", "duration": 2.0}), dialect)
    try:
        gw = r.gw
        gw.configure()
        r.arm()
        before = list(gw.setpoint["xi_d"])
        send_goal(r, r.rogue, 1.0, 0.0, 0.0, 0.0)
        send_goal(r, r.gcs, 1.0, 0.0, 0.0, 0.0, target=7)  # another vehicle's: ignored
        send_goal(r, r.gcs, 1.0, 0.0, 0.0, 0.0, frame=8)  # MAV_FRAME_BODY_NED: rejected
        for _ in range(3):
            r.cycle()
        assert gw.stats["goal_denied"] == 1 and gw.stats["goal_rejected"] == 1 and gw.stats["goals"] == 0
        assert gw.setpoint["xi_d"] == before and gw.trajectory is None
        assert any("not a ground station" in e for e in gw.errors)
        assert any("MAV_FRAME_LOCAL_NED" in e for e in gw.errors)
    finally:
        r.close()


def test_vehicle_goal_moves_xi_d_along_the_minimum_jerk_move(fmu, planner_fmu, dialect):
    T = 0.5
    for planner in ({"mode": "vehicle", "duration": T},
                    {"mode": "vehicle", "duration": T, "path": str(planner_fmu)}):
        r = Rig(make_config(fmu, planner), dialect)
        try:
            gw = r.gw
            gw.configure()
            r.arm()
            start = list(gw.setpoint["xi_d"])
            assert start[2] == 0.5  # [fmu.inputs] xi_d[3] = 0.5 of the example
            send_goal(r, r.gcs, 1.0, -0.5, 0.8, -3.0)
            rec = run_and_record(r, int(T / DT) + 5)
            assert gw.stats["goals"] == 1
            targets = {1: 1.0, 2: -0.5, 3: f32(0.8), 6: f32(-3.0)}
            for k, got in enumerate(rec):
                t = k * DT
                for axis in range(1, N + 1):
                    a = start[axis - 1]
                    b = targets.get(axis, a)
                    x, xd, xdd = quintic(t, 0.0, T, a, b)
                    assert got[:, axis - 1] == pytest.approx([x, xd, xdd], abs=1e-9), (planner, k, axis)
            assert rec[-1][0, 5] == pytest.approx(f32(-3.0))
            assert gw.state is State.ARMED
        finally:
            r.close()


@pytest.mark.parametrize("fmi", [2, 3])
def test_end_effector_goal_chains_the_planner_fmu(fmi, tmp_path_factory, dialect):
    fmus = build_once(tmp_path_factory.getbasetemp() / "fmus")
    planner_fmu = fmus["UVMSPlanner", fmi]
    T, goal = 2.0, (0.9, 0.1, 0.4)
    cfg = make_config(fmus["UVMSController", fmi], {"mode": "end_effector", "duration": T,
                                                    "path": str(planner_fmu),
                                                    "parameters": {"ee.near_radius": 0.3}})
    r = Rig(cfg, dialect)
    oracle = Slave(str(planner_fmu), name="oracle")
    try:
        gw = r.gw
        gw.configure()
        r.arm()
        send_goal(r, r.gcs, *goal, 0.0)
        rec = run_and_record(r, 40)
        assert gw.stats["goals"] == 1, list(gw.errors)
        # the same planner FMU, stepped directly from the measured state
        params = {"mode": 1, "ee.goal_relative": False, "ee.t0": 0.0, "ee.T": T, "ee.near_radius": 0.3,
                  **{f"xi0[{i + 1}]": x for i, x in enumerate(MEASURED)},
                  **{f"ee.goal[{i + 1}]": f32(x) for i, x in enumerate(goal)}}
        oracle.initialize(params)
        for k, got in enumerate(rec):
            want = np.array([oracle.vector(p) for p in ("xi_d", "xidot_d", "xiddot_d")])
            np.testing.assert_array_equal(got, want, err_msg=f"cycle {k}")
            oracle.step(k * DT, DT)
        assert np.abs(rec[-1][1]).max() > 1e-3  # it is moving
        assert gw.state is State.ARMED
        # a second goal restarts the planner (reset + initialise) from the state measured then
        send_goal(r, r.gcs, 0.5, -0.2, 0.3, 0.0)
        rec = run_and_record(r, 3)
        assert gw.stats["goals"] == 2
        np.testing.assert_allclose(rec[0][0], MEASURED, atol=0)
    finally:
        oracle.free()
        r.close()
