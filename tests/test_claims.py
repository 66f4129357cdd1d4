"""The paper's claims as measures (uvms_fmu/claims.py) on synthetic runs with known answers."""

import math

import numpy as np

from uvms_fmu import claims
from uvms_fmu.results import RunResult

AXES = ["x", "y", "z", "phi", "theta", "psi", "j1"]
T = np.arange(0.0, 60.0 + 1e-9, 0.01)


def _run(name, reach_at):
    r = RunResult.zeros("exp1_heading", name, AXES, ["T1", "T2"], T)
    # psi ramps linearly from 0 to 90 deg between 2 s and reach_at + a bit
    psi = np.clip((T - 2.0) / (reach_at - 2.0), 0.0, 1.0) * math.pi / 2
    r.xi[:, 5] = psi
    r.e[:, 5] = math.pi / 2 - psi
    return r


def test_heading_reach_time_is_the_first_time_within_two_degrees():
    r = _run("dob", 12.0)
    # within 2 deg of 90 deg when psi >= 88 deg: t = 2 + 10 * 88 / 90
    assert abs(claims.heading_reach_time(r) - (2 + 10 * 88 / 90)) < 0.011
    r.xi[:, 5] = 0.0
    assert math.isnan(claims.heading_reach_time(r))


def test_verdict_lines_follow_the_numbers():
    fast, slow = _run("smc", 8.0), _run("dob", 12.0)
    md = claims.report([slow, fast], [])
    assert "C1" in md and "Verdict: holds here" in md
    md = claims.report([_run("smc", 12.0), _run("dob", 8.0)], [])
    assert "Verdict: does not hold here" in md


def test_end_effector_convergence_and_short_runs():
    r = RunResult.zeros("exp2_end_effector", "dob", AXES, ["T1"], T)
    r.ee_d[:] = 0.0
    r.ee[:, 0] = 0.01 * np.exp(-T / 5.0)  # decays: ratio last/mid << 1
    c = claims.ee_convergence(r)
    assert c["ee_last5"] < 0.01 * math.exp(-55 / 5) * 1.5
    assert c["ratio"] < 0.01
    short = RunResult.zeros("exp2_end_effector", "dob", AXES, ["T1"], T[:300])
    short.ee_d[:] = 0.0
    assert math.isnan(claims.ee_convergence(short)["ee_mid"])  # no 20-30 s window: NaN, no error
