"""A whole scenario co-simulated on the native FMUs (uvms_fmu.cosim: fmpy master, planner -> controller
-> plant -> controller) equals the numpy reference run (uvms_fmu.simulate.run) of the same scenario:
every logged signal of the RunResult, to 1e-6 (they agree to about 1e-12 in practice).

One change to the shipped scenarios, applied to both runs (the current's noise and sensor noise need
no change: both backends draw them from uvms_fmu.rng.PlantRNG in the same order, test_noisy_runs_match):
- the vehicle starts slightly off its reference (eta0 + [-0.1, 0.05, 0.05, 0.02, -0.01, -0.05]), so
  that the runs are not trivially at rest. Started exactly on the reference (the shipped initial
  state) they match as well (test_runs_started_on_the_reference_match): at rest the allocated
  horizontal forces are round-off around 0 N (+-4e-16 N, different in C and numpy), which
  command_from_force maps to 0 (|f| <= F_ZERO = 1e-9 N) instead of a deadband edge (+-0.07) by its sign.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from uvms_fmu import cosim, simulate
from uvms_fmu.cli import main
from uvms_fmu.errors import UVMSError
from uvms_fmu.results import RunResult
from uvms_fmu.scenario import load_scenario

OFFSET = np.array([-0.1, 0.05, 0.05, 0.02, -0.01, -0.05])
FIELDS = ("xi", "xi_d", "xidot", "xidot_d", "e", "thrust", "esc", "tau_q", "d_hat", "d_true", "ee", "ee_d")
TOL = 1e-6


def comparable(name: str, **changes):
    sc = load_scenario(name)
    return replace(sc, eta0=sc.eta0 + OFFSET, **changes)


_NUMPY: dict = {}


def reference(sc, controller: str, duration: float) -> RunResult:
    key = (sc.name, controller, duration, sc.events, repr(sc.sensors), repr(sc.current), tuple(sc.eta0))
    if key not in _NUMPY:
        _NUMPY[key] = simulate.run(sc, controller, duration=duration)
    return _NUMPY[key]


def assert_same(a: RunResult, b: RunResult) -> None:
    assert a.t.shape == b.t.shape
    np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-12)
    assert (a.axis_names, a.thruster_names, a.dt) == (b.axis_names, b.thruster_names, b.dt)
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(np.isnan(x), np.isnan(y)), f
        scale = max(1.0, float(np.nanmax(np.abs(x)))) if np.isfinite(x).any() else 1.0
        err = float(np.nanmax(np.abs(x - y))) if np.isfinite(x).any() else 0.0
        assert err <= TOL * scale, f"{f}: max |numpy - fmu| = {err:.3g}"


@pytest.mark.parametrize("name,version", [("exp1_heading", 2), ("exp1_heading", 3), ("exp2_end_effector", 2)])
def test_scenario_on_fmus_equals_numpy_reference(fmu_dir, name, version):
    sc = comparable(name)
    gains = sc.make_gains()
    want = reference(sc, "dob", 3.0)
    got = cosim.run(sc, "dob", gains=gains, duration=3.0, fmi=version, fmu_dir=fmu_dir, build_missing=False)
    assert got.meta["backend"] == "fmu" and got.meta["fmi"] == version
    assert len(got.t) == 300
    assert_same(want, got)
    # the run did something: the heading / the end effector moved (the reference is not trivial)
    if name == "exp1_heading":
        assert got.xi_d[-1, 9] != got.xi_d[0, 9]  # the wrist's sine
    else:
        assert np.all(np.isfinite(got.ee_d))


@pytest.mark.parametrize("controller", ("dob", "smc"))
def test_runs_started_on_the_reference_match(fmu_dir, controller):
    """The shipped initial state (at rest on the reference, the allocated forces round-off around 0 N):
    C and numpy agree, even the switching law (sign SMC), because round-off maps to no thrust."""
    sc = load_scenario("exp1_heading")
    want = reference(sc, controller, 2.0)
    got = cosim.run(sc, controller, duration=2.0, fmi=2, fmu_dir=fmu_dir, build_missing=False)
    assert_same(want, got)
    # at t = 0 the horizontal thrusters' forces are round-off (|f| ~ 2e-16 N): commanded 0, no edge
    assert np.all(np.abs(got.thrust[0, :4]) < 1e-12) and np.all(got.esc[0, :4] == 0.0)
    assert np.all(np.abs(got.esc[0, 4:]) > 0.07)  # the vertical ones hold the trim


def test_noisy_runs_match(fmu_dir):
    """Current noise (the shipped q > 0) and sensor noise on every measurement: the same draws on
    both backends (uvms_fmu.rng.PlantRNG is the plant FMU's generator), so the same run."""
    sc = load_scenario("exp1_heading")
    assert max(sc.current.q) > 0
    sc = replace(sc, sensors=replace(sc.sensors, eta=np.full(6, 2e-3), nu=np.full(6, 1e-3), q=1e-3, qdot=2e-3))
    want = reference(sc, "dob", 2.0)
    got = cosim.run(sc, "dob", duration=2.0, fmi=3, fmu_dir=fmu_dir, build_missing=False)
    assert_same(want, got)
    quiet = cosim.run(replace(sc, sensors=replace(sc.sensors, eta=np.zeros(6), nu=np.zeros(6), q=0.0, qdot=0.0)),
                      "dob", duration=2.0, fmi=3, fmu_dir=fmu_dir, build_missing=False)
    assert np.max(np.abs(quiet.d_hat - got.d_hat)) > 1e-4  # the noise reached the controller


@pytest.mark.slow
def test_ten_seconds_of_exp1_heading_with_smc_equals_numpy(fmu_dir):
    """Ten seconds (the heading's quintic from 2 s on, the wrist's sine), another control law."""
    sc = comparable("exp1_heading")
    want = reference(sc, "smc", 10.0)
    got = cosim.run(sc, "smc", duration=10.0, fmi=2, fmu_dir=fmu_dir, build_missing=False)
    assert_same(want, got)
    assert got.xi[-1, 5] > 0.5  # the heading went a good part of the way to 90 deg


def test_thruster_failure_and_its_detection_match_numpy(fmu_dir):
    """thruster_failed (plant) at the failure, thruster_enabled = false (controller) after the
    detection delay, as simulate.run's esc masking and Allocator.set_failed."""
    sc0 = load_scenario("thruster_failure")
    ev = replace(sc0.events[0], t=0.5, detect_delay=0.2)
    sc = comparable("thruster_failure", events=(ev,),
                    segments=tuple(replace(s, t0=0.8, T=1.0) for s in sc0.segments))
    want = reference(sc, "dob", 1.5)
    got = cosim.run(sc, "dob", duration=1.5, fmi=3, fmu_dir=fmu_dir, build_missing=False)
    assert_same(want, got)
    i = ev.thruster
    k_fail, k_detect = 50, 70
    assert np.all(got.esc[k_fail:, i] == 0.0) and np.any(got.esc[:k_fail, i] != 0.0)
    assert np.all(got.thrust[k_detect:, i] == 0.0) and np.any(got.thrust[k_fail:k_detect, i] != 0.0)
    assert got.meta["failed_thrusters"] == [got.thruster_names[i]]


def test_d_true_can_be_skipped(fmu_dir):
    sc = comparable("exp1_heading")
    got = cosim.run(sc, "pid", duration=0.2, fmi=2, fmu_dir=fmu_dir, truth=False, build_missing=False)
    assert np.all(np.isnan(got.d_true)) and np.all(np.isfinite(got.xi))
    assert got.meta["timing"]["steps"] == 20


def test_payload_pickup_matches_numpy(fmu_dir):
    """A payload event sets the plant's tunable payload_mass at its communication point, as the
    reference swaps its plant model there (d_true differs at the event's own sample, by design)."""
    sc0 = load_scenario("payload_pickup")
    ev = replace(sc0.events[0], t=0.5)
    sc = comparable("payload_pickup", events=(ev,))
    want = reference(sc, "dob", 1.5)
    got = cosim.run(sc, "dob", duration=1.5, fmi=2, fmu_dir=fmu_dir, build_missing=False)
    k = 50  # the event's sample
    want.d_true[k] = got.d_true[k] = 0.0
    assert_same(want, got)
    # the pick-up did something: the vertical disturbance estimate moved by about the payload's weight
    without = cosim.run(replace(sc, events=()), "dob", duration=1.5, fmi=2, fmu_dir=fmu_dir,
                        build_missing=False)
    assert np.max(np.abs(got.xi[k + 10:, 2] - without.xi[k + 10:, 2])) > 1e-4


def test_payload_mass_is_tunable_and_checked(fmu_dir):
    from uvms_fmu.fmu.slave import Slave

    s = Slave(str(fmu_dir / "fmi2" / "UVMSPlant.fmu"))
    try:
        s.initialize({"dt_internal": 0.01})
        s.step(0.0, 0.01)
        s.set({"payload_mass": 0.5})
        s.step(0.01, 0.01)
        s.set({"payload_mass": -1.0})
        with pytest.raises(Exception):
            s.step(0.02, 0.01)
        assert any("payload_mass" in e and "-1" in e and ">= 0" in e for e in s.errors())
    finally:
        s.free()


def test_fmus_of_other_presets_are_refused(fmu_dir, tmp_path):
    """The FMUs' interface is checked against the scenario's tables (same variables at the same
    value references); missing FMUs without build_missing name the build command."""
    sc = comparable("exp1_heading")
    with pytest.raises(UVMSError, match="uvms build --fmi 2"):
        cosim.run(sc, "dob", duration=0.1, fmu_dir=tmp_path / "none", build_missing=False)
    from fmpy import read_model_description

    from uvms_fmu.fmu.variables import planner_table
    from uvms_fmu.preset import load_uvms

    md = read_model_description(str(cosim.fmu_paths(2, fmu_dir)["UVMSPlant"]))
    with pytest.raises(UVMSError, match="no variable"):
        cosim.check_interface(md, planner_table(load_uvms()))


def test_cli_cosim_and_compare_backend(fmu_dir, tmp_path, capsys):
    out = tmp_path / "cosim"
    rc = main(["cosim", "exp1_heading", "--controller", "dob", "--duration", "0.3", "--fmi", "3",
               "--fmus", str(fmu_dir), "--out", str(out)])
    assert rc == 0
    r = RunResult.from_csv(out / "exp1_heading_dob.csv")
    assert len(r.t) == 30 and r.meta["backend"] == "fmu"
    assert "FMI 3 FMUs" in capsys.readouterr().out
    rc = main(["compare", "payload_pickup", "--controllers", "dob", "--backend", "fmu", "--fmus", str(fmu_dir),
               "--duration", "0.1", "--out", str(tmp_path / "p")])
    assert rc == 0
    assert RunResult.from_csv(tmp_path / "p" / "payload_pickup_dob.csv").meta["backend"] == "fmu"


@pytest.mark.parametrize("version", (2, 3))
def test_native_and_python_masters_give_identical_runs(fmu_dir, version):
    """The C loop (master="native", the default) and the Python loop make the same FMI calls in
    the same order: identical RunResults, bit for bit, through a thruster failure, its detection
    and a payload pick-up (events split the C loop into segments)."""
    sc0 = load_scenario("thruster_failure")
    ev = replace(sc0.events[0], t=0.305, detect_delay=0.1)
    pick = replace(load_scenario("payload_pickup").events[0], t=0.55)
    sc = comparable("thruster_failure", events=(ev, pick),
                    segments=tuple(replace(s, t0=0.2, T=0.5) for s in sc0.segments))
    a = cosim.run(sc, "dob", duration=0.8, fmi=version, fmu_dir=fmu_dir, build_missing=False, master="native")
    b = cosim.run(sc, "dob", duration=0.8, fmi=version, fmu_dir=fmu_dir, build_missing=False, master="python")
    assert a.meta["master"].startswith("native") and b.meta["master"].startswith("python")
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert np.array_equal(x, y, equal_nan=True), f
    assert np.any(a.esc[:, ev.thruster] == 0.0) and a.meta["failed_thrusters"]


@pytest.mark.parametrize("master", ("native", "python"))
def test_unlogged_steps_read_less_and_change_nothing(fmu_dir, master):
    """With log_every = 3 the masters read only what the next call needs on the steps they do not
    log: the logged rows are those of a run that logs every step, bit for bit (d_true included: it
    comes from the logged rows), through a thruster failure and its detection."""
    sc0 = load_scenario("thruster_failure")
    ev = replace(sc0.events[0], t=0.3, detect_delay=0.06)
    sc = comparable("thruster_failure", events=(ev,), segments=tuple(replace(s, t0=0.1, T=0.4) for s in sc0.segments))
    every = cosim.run(sc, "dob", duration=0.6, fmu_dir=fmu_dir, build_missing=False, master=master)
    third = cosim.run(replace(sc, log_every=3), "dob", duration=0.6, fmu_dir=fmu_dir, build_missing=False,
                      master=master)
    assert third.meta["master"].startswith(master) and len(third.t) == (len(every.t) + 2) // 3
    for f in FIELDS:
        x, y = getattr(every, f)[::3], getattr(third, f)
        assert np.array_equal(x, y, equal_nan=True), f
    assert np.any(third.esc[:, ev.thruster] == 0.0)


def test_first_step_at_is_the_python_loops_test():
    dt = 0.01
    for t_ev in (0.0, 0.01, 0.3, 0.305, 0.3 + 5e-13, 0.3 - 5e-13, 0.7, 1.23456):
        for k in range(0, 40, 7):
            kk = cosim._first_step_at(t_ev, k, dt)
            assert kk > k and t_ev <= kk * dt + 1e-12
            assert kk == k + 1 or not t_ev <= (kk - 1) * dt + 1e-12


def test_unknown_master_is_refused(fmu_dir):
    with pytest.raises(UVMSError, match=r"master: expected one of \['native', 'python'\], got 'fortran'"):
        cosim.run(load_scenario("exp1_heading"), "dob", duration=0.1, fmu_dir=fmu_dir, master="fortran")
