"""The closed loop as an SSP (uvms_fmu.fmu.ssp) run by fmpy's own SSP master
(fmpy.ssp.simulation.simulate_ssp, FMI 2 FMUs), and as fmpy's container FMU
(uvms_fmu.fmu.container): both hold station.

fmpy's SSP master sets every connector to 0.0 at the start and is a Jacobi master, so the controller's
first step sees eta = q = xi_d = 0 and the plant gets the controller's output one step late; the
tests check that the loop copes (bounded errors), not that it equals the Gauss-Seidel cosim.
"""

from __future__ import annotations

import zipfile
from dataclasses import replace

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd
from fmpy.validation import validate_fmu

from uvms_fmu.cli import main
from uvms_fmu.errors import UVMSError
from uvms_fmu.fmu import ssp
from uvms_fmu.fmu.container import write_container
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.scenario import load_scenario


def _vec(res, prefix, k):
    return np.array([res[f"{prefix}[{i}]"] for i in range(1, k + 1)]).T


def test_ssp_structure(fmu_dir, tmp_path):
    path = ssp.write_ssp(tmp_path / "uvms.ssp", fmu_dir=fmu_dir)
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
    assert {"SystemStructure.ssd", "resources/UVMSPlanner.fmu", "resources/UVMSController.fmu",
            "resources/UVMSPlant.fmu"} <= names
    d = read_ssd(str(path))  # validates against the SSP 1.0 schema
    assert [c.name for c in d.system.elements] == ["planner", "controller", "plant"]
    # 3 n reference + 2 (6 + m) measurement + n_thr + m actuation signals, n = 10, m = 4, 8 thrusters
    assert len(d.system.connections) == 30 + 20 + 12


def test_simulate_ssp_holds_station(fmu_dir, tmp_path):
    """Station keeping at the FMUs' start values (origin, arm at home, no current) for 3 s."""
    path = ssp.write_ssp(tmp_path / "uvms.ssp", fmu_dir=fmu_dir)
    res = ssp.simulate(path, stop_time=3.0, step_size=0.01)
    assert len(res) in (300, 301)  # simulate_ssp adds up time += step_size
    eta = _vec(res, "plant.eta_true", 6)
    e = _vec(res, "controller.e", 10)
    assert np.all(np.isfinite(eta)) and np.all(np.isfinite(e))
    assert np.max(np.abs(eta[:, 0:3])) < 0.02  # m
    assert np.max(np.abs(eta[:, 3:6])) < np.radians(8)
    # no trim at the start (c_act0 = 0): the pitch transient decays
    assert np.max(np.abs(eta[-1, 0:3])) < 0.005 and np.max(np.abs(eta[-1, 3:6])) < np.radians(2)
    assert abs(eta[-1, 4]) < 0.5 * np.max(np.abs(eta[:, 4]))
    assert np.max(np.abs(e[:, 6:])) < 0.1  # joints, rad


def test_simulate_ssp_with_a_scenario_parameter_set(fmu_dir, tmp_path):
    """exp1_heading without its trajectory: station keeping under its 0.1 m/s current, the scenario's
    parameters (steps, current, trim) in resources/parameters.ssv, bound at system level."""
    sc = replace(load_scenario("exp1_heading"), segments=())
    path = ssp.write_ssp(tmp_path / "exp1.ssp", sc, "dob", fmu_dir=fmu_dir)
    with zipfile.ZipFile(path) as zf:
        text = zf.read(ssp.PARAMETERS).decode()
    assert 'name="plant.current.mean_speed"><ssv:Real value="0.1"/>' in text
    assert "Boolean" not in text
    res = ssp.simulate(path, stop_time=3.0, step_size=0.01)
    eta = _vec(res, "plant.eta_true", 6)
    assert np.max(np.abs(eta[:, 0:3])) < 0.02 and np.max(np.abs(eta[:, 3:6])) < np.radians(2)
    # the current pushes the vehicle: it is not at rest
    assert np.max(np.abs(eta[:, 0:2])) > 1e-4


def test_ssp_refuses_events_and_bad_steps(fmu_dir, tmp_path):
    with pytest.raises(UVMSError, match="holds no events"):
        ssp.write_ssp(tmp_path / "x.ssp", load_scenario("thruster_failure"), fmu_dir=fmu_dir)
    sc = replace(load_scenario("exp1_heading"), segments=())
    with pytest.raises(UVMSError, match="not a multiple"):
        ssp.write_ssp(tmp_path / "x.ssp", sc, fmu_dir=fmu_dir, step=0.015)


def test_cli_ssp(fmu_dir, tmp_path, capsys):
    out = tmp_path / "cli.ssp"
    assert main(["ssp", "--fmus", str(fmu_dir), "--out", str(out)]) == 0
    assert out.exists() and f"SSP: {out}" in capsys.readouterr().out


@pytest.mark.parametrize("version", (2, 3))
def test_container_fmu_holds_station(fmu_dir, tmp_path, version):
    """fmpy's container FMU with the three FMUs inside: 2 s of exp1_heading's station keeping at a
    1 ms step in one doStep (the container steps natively)."""
    sc = replace(load_scenario("exp1_heading"), segments=(), dt=0.001, dt_plant=0.001, h=0.001)
    path = write_container(tmp_path / f"c{version}.fmu", sc, "dob", fmi=version, fmu_dir=fmu_dir)
    assert validate_fmu(str(path)) == []
    s = Slave(str(path), name="container")
    try:
        s.initialize()
        s.step(0.0, 2.0)
        eta = s.vector("plant.eta_true")
        assert np.all(np.isfinite(eta))
        assert np.max(np.abs(eta[0:3])) < 0.02 and np.max(np.abs(eta[3:6])) < np.radians(2)
        assert np.max(np.abs(s.vector("controller.e")[6:])) < 0.05
    finally:
        s.free()
