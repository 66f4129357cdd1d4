"""`uvms tune` (uvms_fmu.tune): the same procedure for every controller, and a parameter file that
the controller FMU, the co-simulation and the gateway all accept."""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from uvms_fmu import tune as tn
from uvms_fmu.controllers import CONTROLLERS
from uvms_fmu.errors import ConfigError
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


def _bandwidth(controller, g):
    return g["pid_wn"] if controller == "pid" else g["smc_lambda"] if "smc" in controller else g["Kp"]


@pytest.mark.parametrize("controller", list(CONTROLLERS))
def test_same_start_bounds_and_budget_for_every_controller(controller):
    calls = []

    def cost(c, g):  # a bowl in log w with its minimum at w = 2.5 rad/s, the other knobs flat
        calls.append(g)
        return math.log(_bandwidth(c, g) / 2.5) ** 2

    r = tn.tune_one(controller, [], budget=12, cost_fn=cost)
    assert 1 <= r.evaluations == len(calls) <= 12
    ks = tn.knobs(controller)
    assert ks[0] == tn.Knob("w", 0.3, 8.0, 1.0)
    assert r.history[0][0] == pytest.approx({k.name: k.start for k in ks})  # the same start
    assert calls[0] == pytest.approx(tn.gains_of(controller, {k.name: k.start for k in ks}))
    for vals, _ in r.history:  # inside the same bounds
        for k in ks:
            assert k.lo * (1 - 1e-12) <= vals[k.name] <= k.hi * (1 + 1e-12)
    assert r.knobs["w"] == pytest.approx(2.5, rel=0.05)  # the same problem gives the same answer
    assert r.cost == min(J for _, J in r.history)


def test_budget_is_a_hard_limit():
    r = tn.tune_one("dob", [], budget=3, cost_fn=lambda c, g: (g["Kp"] - 3.0) ** 2 + g["sigma"])
    assert r.evaluations == 3


def test_ratio_knobs_open_the_grid_family():
    from uvms_fmu.tuning import family

    g = tn.gains_of("dob", {"w": 2.0, "sigma_ratio": 0.1, "K_ratio": 2.0})
    assert g == {**family("dob", 2.0), "sigma": 0.2, "K_bw": 4.0}
    assert tn.gains_of("smc", {"w": 1.5, "Ks_ratio": 0.3}) == pytest.approx(family("smc", 1.5))
    assert tn.gains_of("pid", {"w": 3.0}) == {"pid_wn": 3.0}
    with pytest.raises(Exception, match="expected one of"):
        tn.knobs("lqr")


def test_weighted_cost_is_the_grid_protocols_cost(fmus):
    from uvms_fmu.cosim import run
    from uvms_fmu.tuning import cost

    sc = load_scenario("exp1_heading_calm")
    r = run(sc, "dob", duration=1.0, fmu_dir=fmus["UVMSPlant", 2].parent.parent, truth=False)
    assert tn.weighted_cost(r) == pytest.approx(cost(r), rel=1e-12)
    heavier = tn.weighted_cost(r, tn.Weights(effort=0.004))
    assert heavier > tn.weighted_cost(r)


def test_tuned_file_is_accepted_by_the_fmu_the_cosimulation_and_the_gateway(fmus, tmp_path):
    from gateway.config import parse_config
    from gateway.fmu_host import FmuHost
    from uvms_fmu.cosim import run, scenario_parameters

    fmu_dir = fmus["UVMSPlant", 2].parent.parent
    sc = load_scenario("exp1_heading_calm")
    res = tn.tune_one("dob", [sc], budget=2, duration=0.5, fmu_dir=fmu_dir)
    assert res.evaluations == 2 and all(np.isfinite(J) and J < tn.PENALTY for _, J in res.history)
    res.scenarios = ("exp1_heading_calm",)
    (path,) = tn.write_parameter_files({"dob": res}, tmp_path)
    params = tomllib.loads(path.read_text())["fmu"]["parameters"]
    assert params["controller_type"] == 0 and params["C1[10]"] == pytest.approx(2 * res.knobs["w"])
    assert params["K_bw[1]"] == pytest.approx(res.knobs["K_ratio"] * res.knobs["w"])

    # 1. the FMU (FMI 2 and 3): every name is a parameter, initialisation accepts the values
    for v in (2, 3):
        s = Slave(str(fmus["UVMSController", v]), name="ctrl")
        try:
            assert all(s.variables[k].causality == "parameter" for k in params)
            s.initialize(params)
            assert s.get(list(params)) == pytest.approx(list(params.values()))
        finally:
            s.free()

    # 2. the co-simulation: the file's gains are exactly the controller FMU's parameters of the run
    controller, overrides = tn.read_parameter_file(path)
    assert controller == "dob"
    gains = sc.make_gains(overrides=overrides)
    ctrl_params = scenario_parameters(sc, controller, gains)["UVMSController"]
    assert {k: ctrl_params[k] for k in params} == pytest.approx(params)
    r = run(sc, controller, gains=gains, duration=0.3, fmu_dir=fmu_dir, truth=False)
    assert r.meta["gains"]["C1"] == pytest.approx(2 * res.knobs["w"]) and np.all(np.isfinite(r.e))

    # 3. the gateway: the file's table as [fmu.parameters] of the example configuration
    example = ROOT / "gateway" / "example.toml"
    data = tomllib.loads(example.read_text())
    data["fmu"]["path"] = str(fmus["UVMSController", 2])
    data["fmu"]["parameters"] = {**params, "h": 0.01}
    cfg = parse_config(data, str(example), base_dir=example.parent)
    assert cfg.fmu.parameters["C1[1]"] == params["C1[1]"]
    host = FmuHost(cfg)
    host.load()
    try:
        assert host.get(list(params)) == pytest.approx(list(params.values()))
    finally:
        host.free()


def test_parameter_file_errors_name_the_field(tmp_path):
    good = "[fmu.parameters]\ncontroller_type = 4\n\"pid_wn[1]\" = 3.0\n\"pid_wn[2]\" = 3.0\n"
    p = tmp_path / "p.toml"
    p.write_text(good)
    assert tn.read_parameter_file(p) == ("pid", {"pid_wn": 3.0})
    for text, field, expected in (
            (good.replace("controller_type = 4", "controller_type = 7"), "fmu.parameters.controller_type",
             "an integer 0..4"),
            (good + "\"Kq[1]\" = 1.0\n", "fmu.parameters.Kq[1]", "a gain of UVMSController"),
            (good.replace("\"pid_wn[1]\" = 3.0\n", "\"pid_wn[1]\" = 3.0\n\"pid_wn[4]\" = 3.0\n"),
             "fmu.parameters.pid_wn[3]", "every index 1..4"),
            (good.replace("= 3.0", "= -1.0", 1), "fmu.parameters.pid_wn[1]", "a finite number >= 0"),
            ("[fmu]\npath = 'x'\n", "fmu.parameters", "a table [fmu.parameters]")):
        p.write_text(text)
        with pytest.raises(ConfigError) as ei:
            tn.read_parameter_file(p)
        assert ei.value.field == field and expected in ei.value.expected


def test_cli_tune_writes_one_file_per_controller(fmus, tmp_path, capsys):
    from uvms_fmu.cli import main

    out = tmp_path / "tuned"
    assert main(["tune", "--controllers", "pid", "--scenarios", "exp1_heading_calm", "--budget", "2",
                 "--duration", "0.3", "--out", str(out), "--fmus", str(fmus["UVMSPlant", 2].parent.parent)]) == 0
    text = capsys.readouterr().out
    assert "after 2 evaluations" in text and f"wrote {out / 'pid.toml'}" in text
    controller, overrides = tn.read_parameter_file(out / "pid.toml")
    assert controller == "pid" and 0.3 <= overrides["pid_wn"] <= 8.0
