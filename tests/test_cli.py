"""The `uvms` command (uvms_fmu.cli), in-process through `main([...])` and as a subprocess.

User errors (unknown names, bad files, impossible states) must end with exit status 2 and one line
'uvms: error: ...' on stderr, never a traceback. Also: the singular pitch +-90 deg is refused both by
the controllers (StateError) and, for an initial state, by the scenario loader (ConfigError).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from uvms_fmu.cli import main
from uvms_fmu.controllers import (
    CONTROLLERS,
    Allocator,
    Gains,
    Measurement,
    Reference,
    make_controller,
)
from uvms_fmu.errors import ConfigError, StateError, UVMSError
from uvms_fmu.nominal import NominalModel
from uvms_fmu.preset import load_uvms
from uvms_fmu.results import RunResult
from uvms_fmu.scenario import SCENARIO_DIR, load_scenario

UVMS_SCRIPT = Path(sys.executable).parent / "uvms"
PITCH90 = "\n[initial]\neta = [0.0, 0.0, 0.0, 0.0, 1.5707963267948966, 0.0]\n"


def _launchers():
    out = [pytest.param([sys.executable, "-m", "uvms_fmu.cli"], id="python-m")]
    if UVMS_SCRIPT.exists():
        out.append(pytest.param([str(UVMS_SCRIPT)], id="uvms-script"))
    return out


def _sub(cmd: list[str], args: list[str], cwd) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.setdefault("MPLBACKEND", "Agg")
    return subprocess.run(cmd + args, capture_output=True, text=True, cwd=cwd, env=env, timeout=120)


def _assert_user_error(rc: int, stderr: str, *needles: str) -> None:
    assert rc == 2, stderr
    assert "Traceback" not in stderr, stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("uvms: error: "), stderr
    for n in needles:
        assert n in lines[0], stderr


@pytest.fixture
def bad_toml(tmp_path) -> Path:
    p = tmp_path / "malformed.toml"
    p.write_text((SCENARIO_DIR / "exp1_heading.toml").read_text().replace("duration = 60.0", "duration = = 60"))
    return p


@pytest.fixture
def pitch90(tmp_path) -> Path:
    p = tmp_path / "pitch90.toml"
    p.write_text((SCENARIO_DIR / "exp1_heading.toml").read_text() + PITCH90)
    return p


# --------------------------------------------------------------------------- in-process errors
def test_unknown_controller(tmp_path, capsys):
    rc = main(["simulate", "exp1_heading", "--controller", "lqr", "--out", str(tmp_path / "o")])
    _assert_user_error(rc, capsys.readouterr().err, "'lqr'", "dob", "smc", "pid", "no_observer")
    assert not (tmp_path / "o").exists()


def test_unknown_controller_in_compare_list(tmp_path, capsys):
    rc = main(["compare", "exp1_heading", "--controllers", "dob,lqr", "--out", str(tmp_path / "o")])
    _assert_user_error(rc, capsys.readouterr().err, "'lqr'")


def test_unknown_scenario(tmp_path, capsys):
    rc = main(["simulate", "no_such_scenario", "-c", "dob", "--out", str(tmp_path / "o")])
    _assert_user_error(rc, capsys.readouterr().err, "no_such_scenario", "exp1_heading", "exp2_end_effector")
    assert not (tmp_path / "o").exists()


def test_malformed_scenario_file(tmp_path, bad_toml, capsys):
    rc = main(["simulate", str(bad_toml), "-c", "dob", "--out", str(tmp_path / "o")])
    _assert_user_error(rc, capsys.readouterr().err, str(bad_toml), "<syntax>")


def test_initial_pitch_90_is_refused_at_load(tmp_path, pitch90, capsys):
    with pytest.raises(ConfigError) as exc:
        load_scenario(pitch90)
    assert exc.value.field == "initial.eta[4]" and "pitch" in str(exc.value)
    rc = main(["simulate", str(pitch90), "-c", "dob", "--duration", "0.1", "--out", str(tmp_path / "o")])
    _assert_user_error(rc, capsys.readouterr().err, str(pitch90), "initial.eta[4]", "1.5707963267948966")
    assert not (tmp_path / "o").exists()


def test_make_controller_unknown_name():
    params = load_uvms()
    nominal = NominalModel(params)
    with pytest.raises(UVMSError, match="'lqr'"):
        make_controller("lqr", nominal, Gains(), Allocator(params.vehicle), 0.01)


# --------------------------------------------------------------------------- in-process success
def test_scenarios_lists_the_papers_experiments(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    names = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert "exp1_heading" in names and "exp2_end_effector" in names
    assert "Heading 0 -> 90 deg" in out


def test_simulate_writes_csv_metrics_and_report(tmp_path, capsys):
    out = tmp_path / "x"
    rc = main(["simulate", "exp1_heading", "--controller", "dob", "--duration", "0.5", "--out", str(out)])
    captured = capsys.readouterr()
    assert rc == 0, captured.err
    assert "Traceback" not in captured.err
    csv = out / "exp1_heading_dob.csv"
    metrics_csv = out / "exp1_heading_metrics.csv"
    report = out / "report.md"
    for p in (csv, metrics_csv, report):
        assert p.is_file() and p.stat().st_size > 0, p
    r = RunResult.from_csv(csv)
    assert r.scenario == "exp1_heading" and r.controller == "dob"
    assert r.n_samples == 50 and r.t[-1] == pytest.approx(0.49)
    assert np.all(np.isfinite(r.xi))
    header = metrics_csv.read_text().splitlines()[0]
    assert "controller" in header
    assert "dob" in metrics_csv.read_text()
    assert "exp1_heading" in report.read_text()
    assert "dob" in captured.out


# --------------------------------------------------------------------------- subprocess
@pytest.mark.parametrize("cmd", _launchers())
def test_subprocess_unknown_controller(tmp_path, cmd):
    p = _sub(cmd, ["simulate", "exp1_heading", "--controller", "lqr"], tmp_path)
    _assert_user_error(p.returncode, p.stderr, "'lqr'")
    assert not (tmp_path / "results").exists()


def test_subprocess_unknown_scenario(tmp_path):
    p = _sub([str(UVMS_SCRIPT)] if UVMS_SCRIPT.exists() else [sys.executable, "-m", "uvms_fmu.cli"],
             ["simulate", "no_such_scenario", "-c", "dob"], tmp_path)
    _assert_user_error(p.returncode, p.stderr, "no_such_scenario", "exp1_heading")


def test_subprocess_malformed_scenario(tmp_path, bad_toml):
    p = _sub([sys.executable, "-m", "uvms_fmu.cli"], ["simulate", str(bad_toml), "-c", "dob"], tmp_path)
    _assert_user_error(p.returncode, p.stderr, str(bad_toml))


def test_subprocess_initial_pitch_90(tmp_path, pitch90):
    p = _sub([sys.executable, "-m", "uvms_fmu.cli"], ["simulate", str(pitch90), "-c", "smc"], tmp_path)
    _assert_user_error(p.returncode, p.stderr, "initial.eta[4]")


def test_subprocess_scenarios(tmp_path):
    cmd = [str(UVMS_SCRIPT)] if UVMS_SCRIPT.exists() else [sys.executable, "-m", "uvms_fmu.cli"]
    p = _sub(cmd, ["scenarios"], tmp_path)
    assert p.returncode == 0, p.stderr
    assert "exp1_heading" in p.stdout and "exp2_end_effector" in p.stdout
    assert p.stderr == ""


# --------------------------------------------------------------------------- pitch +-90 deg
@pytest.fixture(scope="module")
def model_and_alloc():
    params = load_uvms()
    return params, NominalModel(params), Allocator(params.vehicle)


def _ref_and_meas(params, pitch: float):
    m = params.n_joints
    eta = np.array([0.0, 0.0, 0.0, 0.0, pitch, 0.0])
    q = params.arm.home.copy()
    xi = np.concatenate((eta, q))
    ref = Reference(xi.copy(), np.zeros(6 + m), np.zeros(6 + m))
    return ref, Measurement(eta, np.zeros(6), q, np.zeros(m))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2], ids=["+90deg", "-90deg"])
def test_controller_step_at_pitch_90_raises_state_error(model_and_alloc, name, pitch):
    params, nominal, alloc = model_and_alloc
    ctrl = make_controller(name, nominal, Gains(), alloc, 0.01)
    ref, meas = _ref_and_meas(params, pitch)
    with pytest.raises(StateError, match="pitch") as exc:
        ctrl.step(ref, meas, 0.01)
    assert isinstance(exc.value, UVMSError)  # so the CLI prints it as a user error
    assert "90" in str(exc.value)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_controller_step_away_from_the_singularity_works(model_and_alloc, name):
    params, nominal, alloc = model_and_alloc
    ctrl = make_controller(name, nominal, Gains(), alloc, 0.01)
    ref, meas = _ref_and_meas(params, math.radians(30.0))
    out = ctrl.step(ref, meas, 0.01)
    assert out.esc.shape == (8,) and np.all(np.isfinite(out.esc)) and np.all(np.abs(out.esc) <= 1.0)
    assert out.tau_q.shape == (params.n_joints,)


def test_demo_runs_on_the_fmus(tmp_path, capsys):
    """`uvms demo` (what `make demo` runs), shortened: every scenario and controller on the FMUs,
    the reports and the claims file written."""
    from uvms_fmu.fmu.testing import build_once

    fmus = tmp_path / "fmus"
    build_once(fmus)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--duration", "0.3", "--fmus", str(fmus)]) == 0
    text = capsys.readouterr().out
    assert text.count("native master") == 15  # 3 scenarios x 5 controllers, each on the FMUs
    for s in ("exp1_heading", "exp2_end_effector", "exp1_heading_calm"):
        assert (out / s / "report.md").is_file() and list((out / s).glob("*_dob.csv"))
    assert "C1" in (out / "claims.md").read_text()
