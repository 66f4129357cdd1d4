"""The controller FMU through fmpy: the numpy Controller.step as oracle, FMU states, several
instances, and refusals (invalid parameters, NaN inputs, bad steps, wrong calls) with the message
captured through the importer's logger callback."""

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from uvms_fmu.controllers import Allocator, Gains, Measurement, Reference, make_controller
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.fmu.variables import CONTROLLER_TYPES
from uvms_fmu.nominal import NominalModel
from uvms_fmu.preset import load_uvms

PARAMS = load_uvms()
N, M, NT = PARAMS.n, PARAMS.n_joints, PARAMS.vehicle.n_thrusters
OUTPUTS = ("thrust", "esc", "tau_q", "d_hat", "e", "U")
DT = 0.01


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


def random_io(rng):
    xi_d = np.concatenate(([0.1, -0.2, 0.3, 0.05, -0.04, 0.3], PARAMS.arm.home)) + rng.normal(0, 0.05, N)
    ref = Reference(xi_d, rng.normal(0, 0.1, N), rng.normal(0, 0.1, N))
    meas = Measurement(np.array([0.0, 0.0, 0.2, 0.01, 0.02, 0.1]) + rng.normal(0, 0.05, 6),
                       rng.normal(0, 0.1, 6), PARAMS.arm.home + rng.normal(0, 0.1, M),
                       rng.normal(0, 0.1, M))
    return ref, meas


def set_io(s: Slave, ref, meas):
    for name, arr in (("xi_d", ref.xi_d), ("xidot_d", ref.xidot_d), ("xiddot_d", ref.xiddot_d),
                      ("eta", meas.eta), ("nu", meas.nu), ("q", meas.q), ("qdot", meas.qdot)):
        s.set_vector(name, arr)


def outputs(s: Slave) -> dict:
    return {k: s.vector(k) for k in OUTPUTS}


def rel(a, b):
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) / scale


def run(s: Slave, seed: int, steps: int, t0: float = 0.0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(steps):
        set_io(s, *random_io(rng))
        s.step(t0 + k * DT, DT)
        out.append(np.concatenate([s.vector(p) for p in OUTPUTS]))
    return np.array(out)


# --------------------------------------------------------------------------- numpy oracle
@pytest.mark.parametrize("version", (2, 3))
@pytest.mark.parametrize("law", CONTROLLER_TYPES)
def test_do_step_equals_numpy_controller_step(fmus, version, law):
    if version == 3 and law not in ("dob", "pid"):
        pytest.skip("FMI 3 checked on two laws (same core and glue as FMI 2)")
    gains = Gains(sigma=0.05, adaptive=(law == "dob"), C2=0.3)
    s = Slave(str(fmus["UVMSController", version]))
    try:
        s.initialize({"controller_type": CONTROLLER_TYPES.index(law), "h": 0.002, "adaptive": gains.adaptive,
                      **{f"sigma[{i + 1}]": 0.05 for i in range(N)}, **{f"C2[{i + 1}]": 0.3 for i in range(N)}})
        ctrl = make_controller(law, NominalModel(PARAMS), gains, Allocator(PARAMS.vehicle), 0.002)
        rng = np.random.default_rng(7)
        for k in range(6):
            ref, meas = random_io(rng)
            set_io(s, ref, meas)
            s.step(k * DT, DT)
            want = ctrl.step(ref, meas, DT)
            got = outputs(s)
            for name in OUTPUTS:
                b = getattr(want, name)
                if np.any(b != 0):
                    assert rel(got[name], b) < 1e-9, (law, k, name, got[name], b)
                else:
                    assert np.all(np.abs(got[name]) < 1e-12), (law, k, name)
    finally:
        s.free()


def test_failed_thruster_is_excluded_as_in_numpy(fmus):
    s = Slave(str(fmus["UVMSController", 2]))
    try:
        s.initialize({"h": 0.01})
        alloc = Allocator(PARAMS.vehicle)
        alloc.set_failed(2)
        ctrl = make_controller("dob", NominalModel(PARAMS), Gains(), alloc, 0.01)
        rng = np.random.default_rng(3)
        s.set({"thruster_enabled[3]": False})
        for k in range(3):
            ref, meas = random_io(rng)
            set_io(s, ref, meas)
            s.step(k * DT, DT)
            want = ctrl.step(ref, meas, DT)
            assert s["thrust[3]"] == 0.0
            assert rel(s.vector("thrust"), want.thrust) < 1e-9
    finally:
        s.free()


# --------------------------------------------------------------------------- FMU states
@pytest.mark.parametrize("version", (2, 3))
def test_save_run_restore_rerun_is_identical(fmus, version):
    s = Slave(str(fmus["UVMSController", version]))
    try:
        s.initialize({"adaptive": True})
        run(s, seed=1, steps=3)
        state = s.get_state()
        first = run(s, seed=2, steps=5, t0=3 * DT)
        s.set_state(state)
        second = run(s, seed=2, steps=5, t0=3 * DT)
        assert np.array_equal(first, second)
        # through serialisation, into this instance and into a second one
        data = s.serialize(state)
        s.free_state(state)
        run(s, seed=9, steps=2, t0=8 * DT)
        restored = s.deserialize(data)
        s.set_state(restored)
        assert np.array_equal(run(s, seed=2, steps=5, t0=3 * DT), first)
        other = Slave(str(fmus["UVMSController", version]), name="other")
        try:
            other.initialize()
            st2 = other.deserialize(data)
            other.set_state(st2)
            assert np.array_equal(run(other, seed=2, steps=5, t0=3 * DT), first)
            other.free_state(st2)
        finally:
            other.free()
        s.free_state(restored)
    finally:
        s.free()


def test_deserialize_refuses_foreign_bytes(fmus):
    s = Slave(str(fmus["UVMSController", 2]))
    plant = Slave(str(fmus["UVMSPlant", 2]))
    try:
        s.initialize()
        plant.initialize()
        with pytest.raises(FMICallException):
            s.deserialize(b"\0" * 100)
        assert "expected a serialized UVMSController state" in s.errors()[-1]
        st = plant.get_state()
        with pytest.raises(FMICallException):
            s.deserialize(plant.serialize(st))
        plant.free_state(st)
    finally:
        s.free()
        plant.free()


def test_reset_gives_a_fresh_instance(fmus):
    s = Slave(str(fmus["UVMSController", 3]))
    try:
        s.initialize({"controller_type": 4})
        first = run(s, seed=5, steps=4)
        s.fmu.reset()
        s.initialize({"controller_type": 4})
        assert np.array_equal(run(s, seed=5, steps=4), first)
    finally:
        s.free()


def test_two_instances_with_different_parameters_do_not_interfere(fmus, tmp_path):
    """Both instances live in one loaded library (one unzipped copy): no global state."""
    from fmpy import extract

    path = str(fmus["UVMSController", 2])
    d = extract(path, str(tmp_path / "shared"))
    pa = {"controller_type": 0, "nominal.payload_mass": 0.5}
    pb = {"controller_type": 2, **{f"C1[{i + 1}]": 2.0 for i in range(N)}, "h": 0.005}
    alone = []
    for p in (pa, pb):
        s = Slave(path, unzipdir=d)
        s.initialize(p)
        alone.append(run(s, seed=11, steps=4))
        s.free()
    a, b = Slave(path, unzipdir=d, name="a"), Slave(path, unzipdir=d, name="b")
    try:
        assert a.fmu.dll._handle == b.fmu.dll._handle  # the same shared object
        a.initialize(pa)
        b.initialize(pb)
        rng_a, rng_b = np.random.default_rng(11), np.random.default_rng(11)
        got_a, got_b = [], []
        for k in range(4):
            for s, rng, got in ((a, rng_a, got_a), (b, rng_b, got_b)):
                set_io(s, *random_io(rng))
                s.step(k * DT, DT)
                got.append(np.concatenate([s.vector(p) for p in OUTPUTS]))
        assert np.array_equal(np.array(got_a), alone[0])
        assert np.array_equal(np.array(got_b), alone[1])
        assert not np.allclose(alone[0], alone[1])
        with pytest.raises(FMICallException):  # an error in one instance leaves the other alone
            a.set({"thrust[1]": 1.0})
        assert a.errors() and not b.errors()
        b.step(4 * DT, DT)
    finally:
        a.free()
        b.free()


# --------------------------------------------------------------------------- refusals
def _init_error(fmus, version, params) -> str:
    s = Slave(str(fmus["UVMSController", version]))
    try:
        with pytest.raises(FMICallException):
            s.initialize(params)
        assert s.errors(), "no error message through the logger"
        return s.errors()[-1]
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_invalid_parameters_are_refused_at_initialisation(fmus, version):
    msg = _init_error(fmus, version, {"nominal.vehicle.mass": -1.0})
    assert "ExitInitializationMode" in msg and "'nominal.vehicle.mass' = -1" in msg and "> 0" in msg
    msg = _init_error(fmus, version, {"C1[3]": 0.0})
    assert "'C1[3]' = 0" in msg and "expected > 0" in msg
    msg = _init_error(fmus, version, {"controller_type": 7})
    assert "'controller_type' = 7" in msg and "4 (pid)" in msg
    msg = _init_error(fmus, version, {"h": -0.01})
    assert "'h' = -0.01" in msg
    msg = _init_error(fmus, version, {"nominal.env.rho": math.nan})
    assert "'nominal.env.rho' = nan" in msg and "finite" in msg
    # a rule of the core's uvms_params_check (not in the table): a non-unit thruster direction
    msg = _init_error(fmus, version, {"nominal.vehicle.thruster[1].direction[1]": 2.0})
    assert "ExitInitializationMode" in msg and "dir" in msg


@pytest.mark.parametrize("version", (2, 3))
def test_nan_input_and_bad_steps_return_error_with_a_message(fmus, version):
    s = Slave(str(fmus["UVMSController", version]))
    try:
        s.initialize({"h": 0.004})
        with pytest.raises(FMICallException):
            s.step(0.0, 0.01)  # 0.01 is not a multiple of h = 0.004
        assert "multiple of the internal step h = 0.004" in s.errors()[-1]
        with pytest.raises(FMICallException):  # the FMU is now in its error state
            s.step(0.0, 0.008)
        assert "expected state" in s.errors()[-1] and "but was Error" in s.errors()[-1]
        s.fmu.reset()
        s.initialize({"h": 0.004})
        s.step(0.0, 0.008)
        state = s.get_state()
        s.set({"eta[4]": math.nan})
        with pytest.raises(FMICallException):
            s.step(0.008, 0.008)
        assert "DoStep at t = 0.0080000000000000002: input 'eta[4]' = nan: expected a finite number" in s.errors()[-1]
        s.set_state(state)  # back from the error state to the saved one
        s.set({"qdot[2]": math.inf})
        with pytest.raises(FMICallException):
            s.step(0.008, 0.008)
        assert "input 'qdot[2]' = inf" in s.errors()[-1]
        s.set_state(state)
        with pytest.raises(FMICallException):
            s.step(0.008, -0.01)
        assert "DoStep at t = 0.0080000000000000002: communicationStepSize = -0.01" in s.errors()[-1]
        s.set_state(state)
        s.step(0.008, 0.008)  # still usable
        s.free_state(state)
    finally:
        s.free()


def test_pitch_at_90_degrees_is_an_error_not_a_crash(fmus):
    s = Slave(str(fmus["UVMSController", 2]))
    try:
        s.initialize()
        s.set({"eta[5]": math.pi / 2})
        with pytest.raises(FMICallException):
            s.step(0.0, DT)
        assert "pitch" in s.errors()[-1]
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_wrong_calls_name_the_expected_state_and_the_variable(fmus, version):
    s = Slave(str(fmus["UVMSController", version]))
    fn = f"fmi{version}"
    try:
        with pytest.raises(FMICallException):
            s.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=DT)
        step = "StepComplete" if version == 2 else "StepMode"
        assert s.errors()[-1] == f"{fn}DoStep: expected state {step} but was Instantiated"
        s.initialize()
        with pytest.raises(FMICallException):
            s.set({"thrust[1]": 1.0})
        assert "'thrust[1]'" in s.errors()[-1] and "output" in s.errors()[-1]
        with pytest.raises(FMICallException):
            s.set({"nominal.vehicle.mass": 12.0})
        assert "'nominal.vehicle.mass'" in s.errors()[-1] and "fixed" in s.errors()[-1]
        with pytest.raises(FMICallException):
            s.set({"nominal.arm.m": 3})
        assert "constant" in s.errors()[-1]
        getter = s.fmu.getReal if version == 2 else s.fmu.getFloat64
        with pytest.raises(FMICallException):
            getter([99999])
        assert "unknown value reference 99999" in s.errors()[-1]
        with pytest.raises(FMICallException):
            getter([s.vr("controller_type")])
        assert "'controller_type'" in s.errors()[-1] and "is Integer" in s.errors()[-1]
    finally:
        s.free()


@pytest.mark.parametrize("version", (2, 3))
def test_wrong_instantiation_token_is_refused(fmus, version):
    with pytest.raises(RuntimeError, match=r"expected the instantiation token \{.*but was \{0000"):
        Slave(str(fmus["UVMSController", version]), token="{00000000-0000-0000-0000-000000000000}")


# --------------------------------------------------------------------------- logging
@pytest.mark.parametrize("version", (2, 3))
def test_logging_honours_categories(fmus, version):
    s = Slave(str(fmus["UVMSController", version]))
    try:
        s.initialize()
        assert not [m for m in s.messages if m[1] == "logEvents"]  # off by default
        s.set_debug_logging(True, ["logEvents"])
        st = s.get_state()
        s.free_state(st)
        assert any(c == "logEvents" and "GetFMUState" in m for _, c, m in s.messages)
        s.set_debug_logging(True, ["logStatusWarning"])
        s.set_debug_logging(True, ["noSuchCategory"])  # Warning status, logged
        assert any(c == "logStatusWarning" and "noSuchCategory" in m for _, c, m in s.messages)
        s.set_debug_logging(False, [])  # everything off, errors included
        n = len(s.messages)
        with pytest.raises(FMICallException):
            s.set({"thrust[1]": 1.0})
        assert len(s.messages) == n
        s.set_debug_logging(True, ["logStatusError"])
        with pytest.raises(FMICallException):
            s.set({"thrust[1]": 1.0})
        assert s.messages[-1][0] == "ERROR" and s.messages[-1][1] == "logStatusError"
    finally:
        s.free()


def test_logging_on_at_instantiation_logs_events(fmus):
    s = Slave(str(fmus["UVMSController", 2]), logging_on=True)
    try:
        s.initialize()
        cats = {c for _, c, _ in s.messages}
        assert "logEvents" in cats
        assert any("Instantiate: UVMSController" in m for _, _, m in s.messages)
    finally:
        s.free()
