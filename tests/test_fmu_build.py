"""The built .fmu files: validation, contents, simulation, exported symbols, and recompilation
from the sources they ship (fmpy's cmake helper for FMI 3, a plain gcc call for FMI 2)."""

import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from uvms_fmu.fmu.build import PLATFORM, core_sources
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once

MODELS = ("UVMSController", "UVMSPlant", "UVMSPlanner")
ALL = [(m, v) for m in MODELS for v in (2, 3)]


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


@pytest.mark.parametrize("model,version", ALL)
def test_fmpy_validation_reports_no_problems(fmus, model, version):
    assert validate_fmu(str(fmus[model, version])) == []


@pytest.mark.parametrize("model,version", ALL)
def test_fmu_contains_description_binary_and_all_sources(fmus, model, version):
    with zipfile.ZipFile(fmus[model, version]) as zf:
        names = set(zf.namelist())
        md = read_model_description(str(fmus[model, version]))
    assert "modelDescription.xml" in names
    assert f"binaries/{PLATFORM[version]}/{model}.so" in names
    srcs = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    for s in srcs:
        assert f"sources/{s}" in names
    for c in core_sources():
        assert c.name in srcs
    assert {"fmu_common.c", f"fmi{version}Functions.c", "model.c", "model_vars.c"} <= set(srcs)
    for h in ("config.h", "uvms_core.h", "fmu_common.h", "model_types.h", f"fmi{version}Functions.h"):
        assert f"sources/{h}" in names
    assert ("sources/buildDescription.xml" in names) == (version == 3)
    assert not any("bench" in s for s in srcs)  # programs of the core are not FMU sources


@pytest.mark.parametrize("model,version", ALL)
def test_simulate_fmu_runs(fmus, model, version):
    r = simulate_fmu(str(fmus[model, version]), stop_time=0.1, step_size=0.01, output_interval=0.01)
    assert len(r) == 11
    for name in r.dtype.names:
        assert np.all(np.isfinite(r[name]))


@pytest.mark.parametrize("model,version", [(m, v) for m in ("UVMSController", "UVMSPlant") for v in (2, 3)])
def test_every_real_input_is_checked_finite_at_each_step(fmus, model, version):
    """doStep checks the Real inputs with one sum over the generated offsets (fmu_common.c
    check_finite): a NaN or an infinity in any one of them, first, last or in between, is an error
    that names it; finite values whose sum overflows are not."""
    import math

    from fmpy.fmi1 import FMICallException

    s = Slave(str(fmus[model, version]))
    try:
        s.initialize({})
        state = s.get_state()
        inputs = [n for n, v in s.variables.items() if v.causality == "input" and s._kind(n) == "Real"]
        assert len(inputs) > 10
        for i, name in enumerate(inputs):
            s.set_state(state)
            bad = (math.nan, math.inf, -math.inf)[i % 3]
            s.set({name: bad})
            with pytest.raises(FMICallException):
                s.step(0.0, 0.01)
            assert f"input '{name}' = {bad:g}: expected a finite number" in s.errors()[-1]
        if model == "UVMSPlant":  # commands are clipped: huge finite ones are valid inputs
            s.set_state(state)
            s.set({n: 1e308 for n in inputs if n.startswith("esc[")})
            s.step(0.0, 0.01)
            assert all(math.isfinite(x) for x in s.vector("eta"))
        s.free_state(state)
    finally:
        s.free()


def test_only_fmi_functions_are_exported(fmus):
    for (model, version), path in fmus.items():
        d = extract(str(path))
        try:
            so = Path(d) / "binaries" / PLATFORM[version] / f"{model}.so"
            out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True,
                                 text=True, check=True).stdout
            syms = [line.split()[-1] for line in out.splitlines() if line.strip()]
            assert syms and all(s.startswith(f"fmi{version}") for s in syms), syms[:5]
            libs = subprocess.run(["ldd", str(so)], capture_output=True, text=True).stdout
            assert "libm" in libs
        finally:
            shutil.rmtree(d)


def test_the_build_is_deterministic(fmus, tmp_path):
    again = build_once(tmp_path / "again")
    for key, path in fmus.items():
        with zipfile.ZipFile(path) as a, zipfile.ZipFile(again[key]) as b:
            assert a.namelist() == b.namelist()
            for n in a.namelist():
                if not n.startswith("binaries/"):
                    assert a.read(n) == b.read(n), n


def _controller_outputs(path: str, unzipdir: str | None = None) -> np.ndarray:
    s = Slave(path, unzipdir=unzipdir)
    try:
        s.initialize({"controller_type": 0})
        s.set({"xi_d[1]": 0.3, "xi_d[6]": 0.2, "eta[3]": 0.1, "nu[1]": 0.05})
        s.step(0.0, 0.01)
        s.step(0.01, 0.01)
        return np.concatenate([s.vector(p) for p in ("thrust", "esc", "tau_q", "d_hat", "e", "U")])
    finally:
        s.free()


def test_recompile_fmi3_from_sources_with_fmpy(fmus, tmp_path):
    from fmpy.build import build_platform_binary

    path = fmus["UVMSController", 3]
    d = tmp_path / "ctrl3"
    extract(str(path), str(d))
    so = d / "binaries" / PLATFORM[3] / "UVMSController.so"
    so.unlink()
    (tmp_path / "cmake").mkdir()
    build_platform_binary(str(d), build_dir=str(tmp_path / "cmake"),
                          cmake_options={"CMAKE_C_STANDARD_LIBRARIES": "-lm"})
    assert so.exists()
    assert np.array_equal(_controller_outputs(str(path), str(d)), _controller_outputs(str(path)))


def test_recompile_fmi2_from_sources_with_gcc(fmus, tmp_path):
    path = fmus["UVMSPlant", 2]
    d = tmp_path / "plant2"
    extract(str(path), str(d))
    md = read_model_description(str(path))
    srcs = [str(d / "sources" / s) for s in md.buildConfigurations[0].sourceFileSets[0].sourceFiles]
    so = d / "binaries" / PLATFORM[2] / "UVMSPlant.so"
    so.unlink()
    subprocess.run(["gcc", "-std=c99", "-O1", "-fPIC", "-shared", "-I", str(d / "sources"), *srcs,
                    "-o", str(so), "-lm"], check=True, capture_output=True)
    ref = simulate_fmu(str(path), stop_time=0.05, step_size=0.01, output=["eta[3]", "q[1]"])
    new = simulate_fmu(str(d), stop_time=0.05, step_size=0.01, output=["eta[3]", "q[1]"])
    assert np.allclose(new["eta[3]"], ref["eta[3]"], rtol=1e-12, atol=1e-15)


def test_cli_build_writes_fmus(tmp_path, capsys):
    from uvms_fmu.cli import main

    assert main(["build", "--fmi", "3", "--arm", "bravo7_like", "--out", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    for m in MODELS:
        p = tmp_path / "o" / "fmi3" / f"{m}.fmu"
        assert p.exists() and str(p) in out
    md = read_model_description(str(tmp_path / "o" / "fmi3" / "UVMSController.fmu"))
    names = {v.name for v in md.modelVariables}
    assert "xi_d[12]" in names and "xi_d[13]" not in names  # bravo7_like: 6 joints
    assert (tmp_path / "o" / "docs" / "UVMSController.md").exists()
    assert main(["build", "--arm", "no_such_arm", "--out", str(tmp_path / "x")]) == 2
