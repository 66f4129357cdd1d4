"""Run records and their metrics (uvms_fmu.results, uvms_fmu.metrics), on synthetic runs with
hand-computed answers."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from uvms_fmu import metrics
from uvms_fmu.errors import ConfigError
from uvms_fmu.results import RunResult, sidecar_path

AXES = ["x", "y", "z", "phi", "theta", "psi", "axis_e", "axis_d"]
THRUSTERS = ["T1", "T2", "T3", "T4"]


def make_run(controller="dob", T=10.0, dt=0.01, scenario="synthetic", **meta) -> RunResult:
    """A run of T seconds at dt with every signal zero (ee_d nan); tests fill what they need."""
    t = np.arange(round(T / dt) + 1) * dt
    return RunResult.zeros(scenario, controller, AXES, THRUSTERS, t, dt=dt, meta=meta)


# --------------------------------------------------------------------------- results
def test_zeros_shapes_and_names():
    r = make_run()
    assert (r.n, r.m, r.n_samples) == (8, 2, 1001)
    assert r.joint_names == ["axis_e", "axis_d"]
    assert r.tau_q.shape == (1001, 2) and r.thrust.shape == (1001, 4)
    assert np.isnan(r.ee_d).all()
    assert r.duration == pytest.approx(10.0)
    assert r.axis("psi") == 5
    with pytest.raises(KeyError, match="no task axis"):
        r.axis("yaw")


def test_shape_and_name_checks():
    r = make_run(T=0.1)
    with pytest.raises(ValueError, match="RunResult.e: expected shape"):
        RunResult(r.scenario, r.controller, r.axis_names, r.thruster_names, r.dt, r.t, r.xi, r.xi_d,
                  r.xidot, r.xidot_d, r.e[:, :3], r.thrust, r.esc, r.tau_q, r.d_hat, r.d_true,
                  r.ee, r.ee_d)
    with pytest.raises(ValueError, match="first six"):
        RunResult.zeros("s", "c", ["x", "y", "z", "roll", "pitch", "yaw"], THRUSTERS, r.t)
    with pytest.raises(ValueError, match="duplicate"):
        RunResult.zeros("s", "c", AXES, ["T1", "T1"], r.t)


def test_csv_header_layout():
    r = make_run(T=0.02)
    cols = r.columns()
    assert cols[:3] == ["t", "x", "y"]
    for c in ("x_d", "psi_d", "psi_dot", "psi_dot_d", "e_x", "e_axis_e", "thrust_T1", "esc_T4",
              "tau_axis_e", "tau_axis_d", "dhat_psi", "dtrue_axis_d", "ee_x", "ee_z", "ee_d_x", "ee_d_z"):
        assert c in cols
    assert len(cols) == 1 + 5 * 8 + 2 * 4 + 2 + 2 * 8 + 6
    assert r.to_array().shape == (3, len(cols))


def test_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(3)
    r = make_run(T=0.5, dt=0.01, seed=42, params={"K_bw": 4.0, "gains": [1.0, 2.5]}, uses_observer=True)
    r.t = r.t + 1e-3 / 3.0  # not representable in few digits
    for f in ("xi", "xi_d", "xidot", "xidot_d", "e", "thrust", "esc", "tau_q", "d_hat", "d_true", "ee"):
        a = getattr(r, f)
        a[:] = rng.normal(size=a.shape) * 10.0 ** rng.integers(-12, 12, size=a.shape)
    r.ee_d[20:] = rng.normal(size=(r.n_samples - 20, 3))  # nan before sample 20
    r.xi[0, 0], r.xi[1, 0], r.xi[2, 0] = -0.0, 5e-324, 1.7976931348623157e308
    r.d_true[3, 2] = np.inf
    r.dt = 0.1 / 3.0
    path = r.to_csv(tmp_path / "sub" / "run.csv")
    assert path.is_file() and sidecar_path(path) == tmp_path / "sub" / "run.json"
    assert json.loads(sidecar_path(path).read_text())["meta"]["seed"] == 42

    back = RunResult.from_csv(path)
    assert (back.scenario, back.controller, back.dt) == (r.scenario, r.controller, r.dt)
    assert back.axis_names == r.axis_names and back.thruster_names == r.thruster_names
    assert back.meta == r.meta
    a, b = r.to_array(), back.to_array()
    assert a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True)
    assert np.array_equal(np.signbit(a), np.signbit(b))  # -0.0 survives
    assert np.array_equal(np.isnan(a), np.isnan(b))


def test_meta_numpy_values_become_json(tmp_path):
    r = make_run(T=0.02, seed=np.int64(7), gains=np.array([1.0, 2.0]))
    back = RunResult.from_csv(r.to_csv(tmp_path / "r.csv"))
    assert back.meta == {"seed": 7, "gains": [1.0, 2.0]}


def test_from_csv_errors_name_the_file(tmp_path):
    r = make_run(T=0.02)
    p = r.to_csv(tmp_path / "r.csv")
    sidecar_path(p).unlink()
    with pytest.raises(ConfigError, match="r.json"):
        RunResult.from_csv(p)
    r.to_csv(p)
    text = p.read_text().replace("thrust_T1", "thrust_X1", 1)
    p.write_text(text)
    with pytest.raises(ConfigError, match="header"):
        RunResult.from_csv(p)
    with pytest.raises(ValueError, match="sidecar"):
        r.to_csv(tmp_path / "r.json")


# --------------------------------------------------------------------------- tracking errors
def test_rms_and_max_error_known_values():
    r = make_run()  # 1001 samples over 10 s
    N = r.n_samples
    r.e[:, 0] = 0.3 * (-1.0) ** np.arange(N)  # +-0.3 m: RMS 0.3, max 0.3
    r.e[:, 5] = 0.1  # rad
    r.e[:, 1] = np.where(r.t < 5.0 - 1e-9, 1.0, 0.0)  # 500 samples of 1 m, then 0
    r.e[:, 2] = np.linspace(0.0, 2.0, N)  # ramp: max 2
    r.e[7, 3] = -0.25  # one spike
    rms, mx = metrics.rms_error(r), metrics.max_abs_error(r)
    assert rms[0] == pytest.approx(0.3) and mx[0] == pytest.approx(0.3)
    assert rms[5] == pytest.approx(0.1) and mx[5] == pytest.approx(0.1)
    assert rms[1] == pytest.approx(math.sqrt(500 / 1001))
    assert mx[2] == pytest.approx(2.0)
    assert mx[3] == pytest.approx(0.25) and rms[3] == pytest.approx(0.25 / math.sqrt(N))
    # ramp e = 2 k / (N - 1): RMS^2 = 4 sum k^2 / ((N-1)^2 N) = 4 (2N - 1) / (6 (N - 1))
    assert rms[2] == pytest.approx(math.sqrt(4 * (2 * N - 1) / (6 * (N - 1))))
    # window [5, 10] s: y is zero there
    rms_w = metrics.rms_error(r, t_from=5.0)
    assert rms_w[1] == 0.0 and rms_w[0] == pytest.approx(0.3)
    assert metrics.max_abs_error(r, t_to=0.1)[3] == pytest.approx(0.25)
    with pytest.raises(ValueError, match="holds no samples"):
        metrics.rms_error(r, t_from=20.0)


def test_rms_ignores_nan():
    r = make_run(T=1.0, dt=0.1)
    r.e[:, 4] = 2.0
    r.e[3, 4] = np.nan
    r.e[:, 6] = np.nan
    assert metrics.rms_error(r)[4] == pytest.approx(2.0)
    assert np.isnan(metrics.rms_error(r)[6]) and np.isnan(metrics.max_abs_error(r)[6])


def first_order_heading_step(T=10.0, dt=0.01, step=math.pi / 2, tc=0.5) -> RunResult:
    """psi follows a heading step 0 -> `step` at t = 0 as a first-order lag of time constant tc."""
    r = make_run(T=T, dt=dt)
    psi = step * (1.0 - np.exp(-r.t / tc))
    r.xi_d[:, 5] = step
    r.xi[:, 5] = psi
    r.e[:, 5] = step - psi
    return r


def test_settling_time_first_order_step():
    tc, step = 0.5, math.pi / 2
    r = first_order_heading_step(tc=tc, step=step)
    # 2 % band of a 90 deg step: |e| = step exp(-t/tc) <= 0.02 step  =>  t_s = tc ln 50
    ts = metrics.settling_time(r, abs_tol=1e-6, rel_tol=0.02)
    assert ts[5] == pytest.approx(tc * math.log(50.0), abs=1e-4)
    assert metrics.settling_band(r, abs_tol=1e-6, rel_tol=0.02)[5] == pytest.approx(0.02 * step)
    # an absolute tolerance larger than the relative band wins: 0.1 rad => t_s = tc ln(step / 0.1)
    ts = metrics.settling_time(r, abs_tol=0.1, rel_tol=0.02)
    assert ts[5] == pytest.approx(tc * math.log(step / 0.1), abs=1e-4)
    # axes with zero error settle at once
    assert ts[0] == 0.0 and ts[7] == 0.0
    # measured from t_from
    ts = metrics.settling_time(r, t_from=1.0, abs_tol=0.1, rel_tol=0.0)
    assert ts[5] == pytest.approx(tc * math.log(step / 0.1) - 1.0, abs=1e-4)


def test_settling_time_wraps_the_step_and_detects_never_settled():
    r = make_run()
    # heading reference at 3 pi / 2 from psi(0) = 0: the wrapped move is -pi/2, band 0.02 pi/2
    r.xi_d[:, 5] = 1.5 * math.pi
    assert metrics.step_size(r)[5] == pytest.approx(math.pi / 2)
    # x oscillates with a constant amplitude of 0.05 m: never inside a 0.01 m band
    r.e[:, 0] = 0.05 * np.sin(2 * math.pi * r.t + 0.3)
    # y leaves the band at the very end
    r.e[-1, 1] = 1.0
    ts = metrics.settling_time(r, abs_tol=0.01, rel_tol=0.02)
    assert np.isnan(ts[0]) and np.isnan(ts[1])


# --------------------------------------------------------------------------- end effector
def test_ee_error_final_rms_max():
    r = make_run(T=10.0, dt=0.5)  # 21 samples
    r.ee[:] = [1.0, 2.0, 0.5]
    r.ee_d[10:] = r.ee[10:] + [0.3, 0.4, 0.0]  # |err| = 0.5 from t = 5 s
    r.ee_d[-1] = r.ee[-1] + [0.0, 0.0, 0.1]  # final 0.1
    out = metrics.ee_error(r)
    assert out["final"] == pytest.approx(0.1)
    assert out["max"] == pytest.approx(0.5)
    assert out["rms"] == pytest.approx(math.sqrt((10 * 0.25 + 0.01) / 11))
    assert np.isnan(metrics.ee_error_norm(r)[:10]).all()
    assert all(math.isnan(v) for v in metrics.ee_error(r, t_to=4.0).values())


# --------------------------------------------------------------------------- actuation
def test_control_effort_constant_thrust():
    r = make_run(T=10.0, dt=0.01)
    r.thrust[:] = [10.0, -20.0, 5.0, 0.0]  # N
    out = metrics.control_effort(r)
    assert out["mean"] == pytest.approx(35.0)
    assert out["rms"] == pytest.approx(35.0)
    assert out["energy"] == pytest.approx((100 + 400 + 25) * 10.0)  # N^2 s


def test_control_effort_rms_of_alternating_sum():
    r = make_run(T=1.0, dt=0.5)  # t = 0, 0.5, 1
    r.thrust[:, 0] = [3.0, -4.0, 0.0]
    out = metrics.control_effort(r)
    assert out["mean"] == pytest.approx(7.0 / 3.0)
    assert out["rms"] == pytest.approx(math.sqrt(25.0 / 3.0))
    assert out["energy"] == pytest.approx(0.5 * (9 + 16) / 2 + 0.5 * (16 + 0) / 2)


def test_chattering_index_square_wave():
    r = make_run(T=10.0, dt=0.01)  # 1001 samples
    k = np.arange(r.n_samples)
    square = np.where((k // 100) % 2 == 0, 0.5, -0.5)  # flips at k = 100, 200, ..., 1000: 10 flips
    r.esc[:, 0] = square  # each flip |delta| = 1
    r.esc[:, 1] = 0.8 * square  # +-0.4: each flip 0.8
    r.esc[:, 2] = 0.2  # constant: no variation
    r.esc[:, 3] = np.linspace(-1.0, 1.0, r.n_samples)  # monotone ramp: variation 2
    tv = metrics.esc_total_variation(r)
    np.testing.assert_allclose(tv, [10.0, 8.0, 0.0, 2.0])
    assert metrics.chattering_index(r) == pytest.approx(20.0 / 10.0)
    # window [0, 1.5] s: one flip of each square (at t = 1), ramp 0.3
    assert metrics.chattering_index(r, t_to=1.5) == pytest.approx((1.0 + 0.8 + 0.3) / 1.5)


# --------------------------------------------------------------------------- observer
def test_observer_rms_error_nan_safe():
    r = make_run(T=1.0, dt=0.1)
    r.d_true[:, 5] = np.sin(r.t)
    r.d_hat[:, 5] = r.d_true[:, 5] + 2.0  # constant estimation error 2 N m
    r.d_true[4, 5] = np.nan
    r.d_true[:, 2] = 3.0  # no estimate on z: RMS 3 N
    out = metrics.observer_rms_error(r)
    assert out[5] == pytest.approx(2.0)
    assert out[2] == pytest.approx(3.0)
    assert out[0] == 0.0


# --------------------------------------------------------------------------- summary, table, csv
def test_summary_keys_and_values():
    r = first_order_heading_step()
    r.thrust[:] = 1.0
    s = metrics.summary(r, abs_tol=1e-6, rel_tol=0.02)
    for a in AXES:
        for p in ("rms_", "max_", "settle_", "obs_rms_"):
            assert p + a in s
    for k in ("ee_final", "ee_rms", "ee_max", "effort_mean", "effort_rms", "effort_energy", "chatter"):
        assert k in s
    assert all(isinstance(v, float) for v in s.values())
    assert s["settle_psi"] == pytest.approx(0.5 * math.log(50.0), abs=1e-4)
    assert s["max_psi"] == pytest.approx(math.pi / 2)
    assert s["effort_mean"] == pytest.approx(4.0)
    assert s["chatter"] == 0.0
    assert math.isnan(s["ee_final"])


def test_key_units():
    assert metrics.key_units("rms_psi") == ("rad", "deg", pytest.approx(180 / math.pi))
    assert metrics.key_units("max_axis_e")[1] == "deg"
    assert metrics.key_units("rms_x") == ("m", "m", 1.0)
    assert metrics.key_units("settle_theta")[0] == "s"
    assert metrics.key_units("obs_rms_z")[0] == "N" and metrics.key_units("obs_rms_psi")[0] == "N m"
    assert metrics.key_units("effort_energy")[0] == "N^2 s"
    assert metrics.key_units("chatter")[0] == "1/s"


def test_table_rows_units_and_degrees():
    a, b = make_run("dob"), make_run("smc")
    a.e[:, 5] = 0.1  # rad -> 5.73 deg
    b.e[:, 5] = 0.2
    b.e[:, 0] = 0.5  # m
    text = metrics.table([a, b], ["rms_x", "rms_psi", "settle_psi", "chatter"])
    lines = text.splitlines()
    assert len(lines) == 4
    assert "rms_psi [deg]" in lines[0] and "rms_x [m]" in lines[0]
    assert "settle_psi [s]" in lines[0] and "chatter [1/s]" in lines[0]
    assert lines[2].split()[0] == "dob" and lines[3].split()[0] == "smc"
    assert f"{math.degrees(0.1):.4g}" in lines[2] and f"{math.degrees(0.2):.4g}" in lines[3]
    assert lines[3].split()[1] == "0.5"
    with pytest.raises(KeyError, match="unknown summary keys"):
        metrics.table([a], ["rms_yaw"])
    # runs of several scenarios get a scenario column
    c = make_run("dob", scenario="other")
    assert metrics.table([a, c], ["rms_psi"]).splitlines()[0].startswith("scenario")


def test_write_summary_csv(tmp_path):
    a, b = make_run("dob"), make_run("smc")
    b.e[:, 5] = 0.2
    p = metrics.write_summary_csv([a, b], tmp_path / "summary.csv")
    rows = list(csv.DictReader(p.open()))
    assert [r["controller"] for r in rows] == ["dob", "smc"]
    s = metrics.summary(b)
    assert float(rows[1]["rms_psi"]) == s["rms_psi"]  # rad, written exactly
    assert s["rms_psi"] == pytest.approx(0.2)
    assert set(metrics.summary(a)) <= set(rows[0])
