"""Comparison report (uvms_fmu.report) on two small synthetic runs."""

from __future__ import annotations

import math

import numpy as np

from uvms_fmu.report import safe_name, write_report
from uvms_fmu.results import RunResult

AXES = ["x", "y", "z", "phi", "theta", "psi", "axis_e", "axis_d", "axis_c", "axis_b"]
THRUSTERS = [f"T{i}" for i in range(1, 9)]
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def synthetic_run(controller: str, scenario: str, tc: float, observer: bool, ee_goal: bool,
                  chatter: float = 0.0) -> RunResult:
    """A heading step 0 -> 90 deg followed as a first-order lag, a pitch wobble, EE motion."""
    t = np.arange(0.0, 8.0 + 1e-9, 0.05)
    r = RunResult.zeros(scenario, controller, AXES, THRUSTERS, t, meta={"seed": 1, "uses_observer": observer})
    r.xi_d[:, 5] = math.pi / 2
    r.xi[:, 5] = math.pi / 2 * (1 - np.exp(-t / tc))
    r.xi[:, 4] = 0.05 * np.sin(0.4 * t) * np.exp(-t / 4)
    r.e[:] = r.xi_d - r.xi
    r.d_true[:, :6] = np.sin(0.4 * t)[:, None] * np.arange(1, 7)
    if observer:
        r.d_hat[:, :6] = r.d_true[:, :6] * (1 - np.exp(-t / 0.5))[:, None]
    r.esc[:] = 0.3 * np.sin(t)[:, None] + chatter * (-1.0) ** np.arange(t.size)[:, None]
    r.thrust[:] = 40.0 * r.esc
    r.ee[:, 0] = 1.8 * (1 - np.exp(-t / tc))
    r.ee[:, 1] = 1.2 * (1 - np.exp(-t / tc))
    if ee_goal:
        r.ee_d[:] = [1.8, 1.2, 0.0]
    return r


def test_write_report_two_controllers(tmp_path):
    runs = [synthetic_run("dob", "station_keeping", 1.0, True, False),
            synthetic_run("smc", "station_keeping", 0.6, False, False, chatter=0.2),
            synthetic_run("dob", "ee_goal", 1.0, True, True),
            synthetic_run("smc", "ee_goal", 0.6, False, True, chatter=0.2)]
    out = tmp_path / "report"
    paths = write_report(runs, out, "Synthetic comparison")
    names = [p.name for p in paths]
    assert names == [
        "station_keeping_attitude.png", "station_keeping_errors.png", "station_keeping_esc.png",
        "station_keeping_disturbance.png",
        "ee_goal_attitude.png", "ee_goal_ee.png", "ee_goal_errors.png", "ee_goal_esc.png",
        "ee_goal_disturbance.png",
        "summary.csv", "report.md",
    ]
    for p in paths:
        assert p.parent == out and p.is_file() and p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == PNG_MAGIC
            assert p.stat().st_size > 5000  # something was drawn
    md = (out / "report.md").read_text()
    assert md.startswith("# Synthetic comparison")
    assert "`dob`" in md and "`smc`" in md
    assert "[deg]" in md and "rms_psi" in md
    for p in paths[:-2]:
        assert f"({p.name})" in md
    # the station-keeping table has no EE columns (no EE goal there), the EE one does
    sk, ee = md.split("## Scenario `ee_goal`")
    assert "ee_final" not in sk and "ee_final" in ee


def test_write_report_is_deterministic_and_skips_missing_panels(tmp_path):
    runs = [synthetic_run("pid", "s 1", 1.0, False, False),
            synthetic_run("no_observer", "s 1", 0.8, False, False)]
    a = write_report(runs, tmp_path / "a", "t")
    b = write_report(runs, tmp_path / "b", "t")
    assert [p.name for p in a] == ["s_1_attitude.png", "s_1_errors.png", "s_1_esc.png",
                                   "summary.csv", "report.md"]
    for pa, pb in zip(a, b):
        assert pa.read_bytes() == pb.read_bytes()


def test_safe_name():
    assert safe_name("heading step/90 deg") == "heading_step_90_deg"
    assert safe_name("ok-name_1.2") == "ok-name_1.2"
