"""The plant FMU through fmpy against the numpy Plant (uvms_fmu/plant.py): truth dynamics with a
constant current, end-effector output, failed thrusters, seeded noise and current, FMU states."""

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from uvms_fmu.currents import current_ned
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.planner import ee_position_ned
from uvms_fmu.plant import Plant, PlantModel
from uvms_fmu.preset import load_uvms

PARAMS = load_uvms()
M, NT = PARAMS.n_joints, PARAMS.vehicle.n_thrusters
DT = 0.01


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


def _rel(a, b):
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12))


@pytest.mark.parametrize("version", (2, 3))
def test_plant_fmu_equals_numpy_plant(fmus, version):
    eta0 = np.array([0.1, -0.2, 1.0, 0.05, -0.03, 0.4])
    speed, beta = 0.2, 0.5
    s = Slave(str(fmus["UVMSPlant", version]))
    try:
        s.initialize({"dt_internal": 0.005, "current.mean_speed": speed, "current.mean_beta": beta,
                      **{f"eta0[{i + 1}]": x for i, x in enumerate(eta0)},
                      **{f"c_act0[{i + 1}]": 0.1 * (i % 3 - 1) for i in range(NT)}})
        model = PlantModel(PARAMS)
        plant = Plant(model, eta0, PARAMS.arm.home)
        plant.c_act = np.array([0.1 * (i % 3 - 1) for i in range(NT)])
        v_c = current_ned(speed, 0.0, beta)
        assert np.allclose(s.vector("v_c"), v_c, rtol=1e-15, atol=1e-15)
        rng = np.random.default_rng(4)
        for k in range(8):
            esc = rng.uniform(-0.6, 0.6, NT)
            tau_q = rng.uniform(-2, 2, M)
            s.set_vector("esc", esc)
            s.set_vector("tau_q", tau_q)
            s.step(k * DT, DT)
            plant.step(0.005, esc, tau_q, v_c)
            plant.step(0.005, esc, tau_q, v_c)
            for name, want in (("eta", plant.eta), ("nu", plant.nu), ("q", plant.q), ("qdot", plant.qd)):
                got = s.vector(name)
                assert np.array_equal(got, s.vector(name + "_true"))  # no noise by default
                assert _rel(got, want) < 1e-9, (k, name, got, want)
            out = model.dynamics(plant.eta, plant.q, plant.nu, plant.qd, plant.c_act, tau_q, v_c)
            assert _rel(s.vector("thrust"), out.thrust) < 1e-9
            assert _rel(s.vector("tau_thr"), out.tau_thrusters) < 1e-9
            assert _rel(np.concatenate((s.vector("nudot"), s.vector("qddot"))), out.zetadot) < 1e-8
            ee = ee_position_ned(model.chain, np.concatenate((plant.eta, plant.q)))
            assert _rel(s.vector("ee"), ee) < 1e-12
    finally:
        s.free()


def test_failed_thruster_produces_no_thrust(fmus):
    s = Slave(str(fmus["UVMSPlant", 2]))
    try:
        s.initialize({"c_act0[2]": 0.5})
        s.set({"thruster_failed[2]": True})
        s.set_vector("esc", np.full(NT, 0.8))
        s.step(0.0, DT)
        th = s.vector("thrust")
        assert th[1] == 0.0 and np.all(np.abs(np.delete(th, 1)) > 0)
    finally:
        s.free()


def _run_plant(s, steps):
    out = []
    for k in range(steps):
        s.set_vector("esc", 0.3 * np.sin(np.arange(NT) + k))
        s.step(k * DT, DT)
        out.append(np.concatenate([s.vector(p) for p in ("eta", "nu", "q", "qdot", "v_c", "ee")]))
    return np.array(out)


NOISY = {"noise.eta[1]": 0.01, "noise.eta[6]": 0.02, "noise.nu[3]": 0.05, "noise.q": 0.01,
         "noise.qdot": 0.02, "current.mean_speed": 0.1, "current.q[1]": 1e-3, "current.q[3]": 1e-3}


def test_noise_and_current_are_seeded_and_bounded(fmus):
    path = str(fmus["UVMSPlant", 3])
    runs = []
    for seeds in ((1, 2), (1, 2), (1, 3), (5, 2)):
        s = Slave(path)
        s.initialize({**NOISY, "current.seed": seeds[0], "noise.seed": seeds[1]})
        runs.append(_run_plant(s, 10))
        s.free()
    assert np.array_equal(runs[0], runs[1])  # same seeds, same run
    assert not np.array_equal(runs[0], runs[2]) and not np.array_equal(runs[0], runs[3])
    s = Slave(path)
    try:
        s.initialize({**NOISY, "current.speed_max": 0.12})
        for k in range(20):
            s.step(k * DT, DT)
            assert 0.0 <= np.linalg.norm(s.vector("v_c")) <= 0.12 + 1e-12
        noise = s.vector("eta") - s.vector("eta_true")
        assert noise[0] != 0.0 and noise[1] == 0.0 and abs(noise[0]) < 0.1
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_plant_state_save_restore_includes_the_random_generators(fmus, version):
    s = Slave(str(fmus["UVMSPlant", version]))
    try:
        s.initialize(NOISY)
        _run_plant(s, 3)
        state = s.get_state()
        data = s.serialize(state)
        first = _run_plant(s, 5)
        s.set_state(state)
        assert np.array_equal(_run_plant(s, 5), first)
        s.set_state(s.deserialize(data))
        assert np.array_equal(_run_plant(s, 5), first)
        s.free_state(state)
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_accelerations_are_those_of_the_last_step(fmus, version):
    """nudot / qddot are computed when first read (the FMU skips that evaluation for masters that never
    read them): the values are the dynamics at the step's end with that step's inputs, whatever was set
    since, and survive a state save / restore taken before they were read."""
    s = Slave(str(fmus["UVMSPlant", version]))
    try:
        s.initialize({"dt_internal": 0.005})
        model = PlantModel(PARAMS)
        plant = Plant(model, np.zeros(6), PARAMS.arm.home)
        rng = np.random.default_rng(7)
        esc, tau_q = rng.uniform(-0.5, 0.5, NT), rng.uniform(-1.5, 1.5, M)
        s.set_vector("esc", esc)
        s.set_vector("tau_q", tau_q)
        s.step(0.0, DT)
        plant.step(0.005, esc, tau_q, np.zeros(3))
        plant.step(0.005, esc, tau_q, np.zeros(3))
        state = s.get_state()  # before the accelerations were read
        s.set_vector("tau_q", -3 * tau_q)  # inputs of the next step: must not change these outputs
        acc = np.concatenate((s.vector("nudot"), s.vector("qddot")))
        out = model.dynamics(plant.eta, plant.q, plant.nu, plant.qd, plant.c_act, tau_q, np.zeros(3))
        assert _rel(acc, out.zetadot) < 1e-8
        other = model.dynamics(plant.eta, plant.q, plant.nu, plant.qd, plant.c_act, -3 * tau_q, np.zeros(3))
        assert _rel(acc, other.zetadot) > 1e-3  # the test can tell the two apart
        assert np.array_equal(np.concatenate((s.vector("nudot"), s.vector("qddot"))), acc)
        s.set_state(state)
        assert np.array_equal(np.concatenate((s.vector("nudot"), s.vector("qddot"))), acc)
        s.free_state(state)
    finally:
        s.free()


LAZY = ("thrust", "tau_thr", "nudot", "qddot", "v_c", "ee")  # computed when read (model_refresh)


@pytest.mark.parametrize("version", (2, 3))
def test_lazy_outputs_read_in_one_call_equal_those_read_one_by_one(fmus, version):
    """The outputs the plant computes only when read (by group: accelerations, thrusts, current,
    end-effector position) give the same values in one GetReal of every output, lazy and not
    interleaved, in any order, as read one variable at a time from the same state; and a second read
    gives the same again (computed once per step)."""
    s = Slave(str(fmus["UVMSPlant", version]))
    try:
        s.initialize({**NOISY, "dt_internal": 0.005})
        _run_plant(s, 2)
        state = s.get_state()
        outputs = [n for n, v in s.variables.items() if v.causality == "output"]
        assert all(any(n.startswith(p + "[") for n in outputs) for p in LAZY)
        rng = np.random.default_rng(11)
        order = list(rng.permutation(outputs))
        together = dict(zip(order, s.get(order)))
        s.set_state(state)
        one_by_one = {n: s[n] for n in reversed(order)}
        assert together == one_by_one
        assert dict(zip(order, s.get(order))) == together
        assert all(math.isfinite(v) and v != 0.0 for n, v in together.items() if n.startswith("ee["))
        s.free_state(state)
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_plant_refusals(fmus, version):
    path = str(fmus["UVMSPlant", version])
    for params, text in (({"vehicle.mass": -13.5}, "'vehicle.mass' = -13.5: expected > 0"),
                         ({"dt_internal": 0.0}, "'dt_internal' = 0: expected > 0"),
                         ({"current.mean_speed": 0.7}, "'current.mean_speed' = 0.7"),
                         ({"noise.seed": -1}, "'noise.seed' = -1"),
                         ({"c_act0[1]": 1.5}, "'c_act0[1]' = 1.5"),
                         ({"arm.joint[2].link.drag_cd": -1.0}, "'arm.joint[2].link.drag_cd' = -1")):
        s = Slave(path)
        with pytest.raises(FMICallException):
            s.initialize(params)
        assert text in s.errors()[-1], (params, s.errors())
        s.free()
    s = Slave(path)
    try:
        s.initialize({"eta0[5]": math.pi / 2})  # pitch 90 deg: the RK4 step refuses it
        with pytest.raises(FMICallException):
            s.step(0.0, DT)
        assert "pitch" in s.errors()[-1]
        s.fmu.reset()
        s.initialize()
        s.set({"esc[1]": math.nan})
        with pytest.raises(FMICallException):
            s.step(0.0, DT)
        assert "input 'esc[1]' = nan" in s.errors()[-1]
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_step_off_the_internal_grid_ends_with_a_shorter_rk4_step(fmus, version):
    """A communication step that is not a multiple of dt_internal (fmpy and fmusim shorten the last
    step to the stop time or an input event): whole RK4 steps of dt_internal, then one of the
    remainder, as the numpy Plant stepped the same way (2.5 dt_internal = 2 steps + a half step)."""
    h = 0.004
    s = Slave(str(fmus["UVMSPlant", version]))
    try:
        s.initialize({"dt_internal": h})
        model = PlantModel(PARAMS)
        plant = Plant(model, np.zeros(6), PARAMS.arm.home)
        rng = np.random.default_rng(8)
        t = 0.0
        for k, (dt, steps) in enumerate(((2.5 * h, (h, h, 0.5 * h)), (0.01, (h, h, 0.01 - 2 * h)),
                                         (0.3 * h, (0.3 * h,)), (2 * h, (h, h)))):
            esc, tau_q = rng.uniform(-0.5, 0.5, NT), rng.uniform(-1.5, 1.5, M)
            s.set_vector("esc", esc)
            s.set_vector("tau_q", tau_q)
            if k == 0:  # what a plant that rounded the step, or took it in one, would give
                wrong = []
                for split in ((h, h, h), (2.5 * h,)):
                    p = Plant(model, np.zeros(6), PARAMS.arm.home)
                    for hk in split:
                        p.step(hk, esc, tau_q, np.zeros(3))
                    wrong.append(p.x)
            s.step(t, dt)
            t += dt
            for hk in steps:
                plant.step(hk, esc, tau_q, np.zeros(3))
            for name, want in (("eta", plant.eta), ("nu", plant.nu), ("q", plant.q), ("qdot", plant.qd)):
                assert _rel(s.vector(name), want) < 1e-9, (dt, name)
            if k == 0:
                got = np.concatenate([s.vector(n) for n in ("eta", "q", "nu", "qdot")])
                for w in wrong:  # the test can tell them apart (10x its tolerance at least)
                    assert _rel(got, w[:len(got)]) > 1e-8
    finally:
        s.free()
