"""Scenario files (uvms_fmu.scenario) and what the simulator does with them (uvms_fmu.simulate).

- every shipped scenario loads, and the paper's two experiments have the paper's parameters;
- bad files (a shipped scenario's text with one change, in tmp_path) raise a ConfigError naming the
  file, the field and the offending value;
- runs are reproducible (same seed -> bit-identical arrays; other seed -> other current);
- events act at their time: a payload changes the true disturbance, a failed thruster's ESC is zero.

Runs are kept to <= 1 s of simulated time (each costs about 1-2 s of CPU).
"""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest

from uvms_fmu.currents import GaussMarkovCurrent
from uvms_fmu.errors import ConfigError
from uvms_fmu.preset import GRAVITY
from uvms_fmu.results import RunResult
from uvms_fmu.scenario import (
    SCENARIO_DIR,
    EventSpec,
    list_scenarios,
    load_scenario,
)
from uvms_fmu.simulate import run

SHIPPED = ("exp1_heading", "exp1_heading_calm", "exp2_end_effector", "exp2_end_effector_calm",
           "model_mismatch", "payload_pickup", "thruster_failure")
ARRAYS = ("t", "xi", "xi_d", "xidot", "xidot_d", "e", "thrust", "esc", "tau_q", "d_hat", "d_true",
          "ee", "ee_d")
EPS = 1e-9


def _text(name: str) -> str:
    return (SCENARIO_DIR / f"{name}.toml").read_text()


def _edit(text: str, old: str, new: str) -> str:
    """Replace the first line-starting occurrence of `old` (never one inside a comment)."""
    pattern = re.compile(r"^" + re.escape(old), re.M)
    assert pattern.search(text), f"no line of the scenario starts with {old!r}"
    return pattern.sub(lambda _: new, text, count=1)


def _assert_config_error(exc: pytest.ExceptionInfo, path, field: str, *values: str) -> None:
    msg = str(exc.value)
    assert str(path) in msg, msg
    assert f"'{field}'" in msg, msg
    for v in values:
        assert v in msg, msg
    assert exc.value.source == str(path) and exc.value.field == field
    assert "\n" not in msg


# --------------------------------------------------------------------------- shipped scenarios
def test_list_scenarios_has_the_shipped_ones():
    assert set(SHIPPED) <= set(list_scenarios())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_loads(name):
    sc = load_scenario(name)
    assert sc.name == name
    assert sc.source == str(SCENARIO_DIR / f"{name}.toml")
    assert sc.duration > 0 and sc.dt > 0
    assert round(sc.dt / sc.dt_plant) * sc.dt_plant == pytest.approx(sc.dt)
    assert round(sc.dt / sc.h) * sc.h == pytest.approx(sc.dt)
    assert sc.eta0.shape == (6,) and sc.q0.shape == (sc.arm.n_joints,)
    assert abs(sc.eta0[4]) < math.radians(89)
    assert len(sc.axis_names) == 6 + sc.arm.n_joints
    sc.make_gains()  # the [gains] overrides (if any) are valid Gains fields


def test_load_by_path_equals_load_by_name():
    a = load_scenario("exp1_heading")
    b = load_scenario(SCENARIO_DIR / "exp1_heading.toml")
    assert a.segments == b.segments and a.current == b.current and a.seed == b.seed


def test_exp1_is_the_papers_experiment_1():
    """Wang et al. 2023, experiment 1: heading 0 -> 90 deg; wrist twist 2 sin(0.4 t) rad; 0.1 m/s current."""
    sc = load_scenario("exp1_heading")
    psi = [s for s in sc.segments if sc.axis_names[s.axis] == "psi"]
    assert len(psi) == 1 and psi[0].kind == "quintic"
    assert psi[0].target == pytest.approx(math.radians(90.0), abs=1e-12)
    assert psi[0].delta is None
    assert sc.eta0[5] == 0.0  # from 0 deg
    wrist = [s for s in sc.segments if s.kind == "sine"]
    assert len(wrist) == 1
    assert wrist[0].axis == 6 + sc.arm.wrist_twist
    assert sc.axis_names[wrist[0].axis] == sc.arm.joints[sc.arm.wrist_twist].name == "axis_b"
    assert wrist[0].amplitude == 2.0
    assert wrist[0].omega == 0.4
    assert wrist[0].phase == 0.0
    # the wrist motion stops at a zero crossing: five half periods
    assert wrist[0].T == pytest.approx(5 * math.pi / 0.4)
    assert sc.current is not None and sc.current.mean_speed == 0.1
    assert sc.goal is None and sc.events == ()
    assert sc.vehicle.source.endswith("bluerov2_heavy.toml") and sc.arm.source.endswith("alpha5.toml")


def test_exp2_is_the_papers_experiment_2():
    """Experiment 2: the end effector moves by [180, 120, 0] cm."""
    sc = load_scenario("exp2_end_effector")
    assert sc.goal is not None
    assert np.array_equal(sc.goal.delta, [1.8, 1.2, 0.0])
    assert sc.goal.near_radius == 0.2
    assert sc.current is not None and sc.current.mean_speed == 0.1
    assert sc.segments == ()


def test_calm_variants_have_no_disturbance():
    for name in ("exp1_heading_calm", "exp2_end_effector_calm"):
        sc = load_scenario(name)
        assert sc.current is None
        assert not any(s.kind == "sine" for s in sc.segments)
    assert np.array_equal(load_scenario("exp2_end_effector_calm").goal.delta, [1.8, 1.2, 0.0])


def test_event_scenarios():
    p = load_scenario("payload_pickup").events
    assert p == (EventSpec("payload", 10.0, mass=0.5),)
    sc = load_scenario("thruster_failure")
    (ev,) = sc.events
    assert ev.kind == "thruster_failure" and ev.t == 10.0 and ev.detect_delay == 0.2
    assert sc.vehicle.thrusters[ev.thruster].name == "T3"
    mm = load_scenario("model_mismatch")
    assert mm.nominal_vehicle.source.endswith("bluerov2_heavy_wu2018.toml")
    assert mm.vehicle.source.endswith("bluerov2_heavy.toml")


# --------------------------------------------------------------------------- bad scenario files
_PITCH90 = "\n[initial]\neta = [0.0, 0.0, 0.0, 0.0, 1.5707963267948966, 0.0]\n"

BAD = {
    # id: (shipped scenario, old line start, new text (or None: append `append`), field, values...)
    "unknown_axis": ("exp1_heading", 'axis = "psi"', 'axis = "yaw"', "segment[0].axis", "'yaw'", "psi"),
    "unknown_joint_axis": ("exp1_heading", 'axis = "axis_b"', 'axis = "axis_z"', "segment[1].axis",
                           "'axis_z'"),
    "unknown_segment_kind": ("exp1_heading", 'kind = "sine"', 'kind = "ramp"', "segment[1].kind", "'ramp'"),
    "quintic_with_target_and_delta": ("exp1_heading", "target_deg = 90.0", "target_deg = 90.0\ndelta = 0.5",
                                      "segment[0].target", "'delta'", "'target_deg'"),
    "quintic_without_target": ("exp1_heading", "target_deg = 90.0", "", "segment[0].target", "[]"),
    "sine_key_on_quintic": ("exp1_heading", "target_deg = 90.0", "target_deg = 90.0\nomega = 0.4",
                            "segment[0].omega", "'omega'"),
    "dt_plant_does_not_divide_dt": ("exp1_heading", "dt_plant = 0.01", "dt_plant = 0.003",
                                    "scenario.dt_plant", "0.003"),
    "dt_plant_larger_than_dt": ("exp1_heading", "dt_plant = 0.01", "dt_plant = 0.02",
                                "scenario.dt_plant", "0.02"),
    "h_does_not_divide_dt": ("exp1_heading", "h = 0.01", "h = 0.004", "scenario.h", "0.004"),
    "negative_duration": ("exp1_heading", "duration = 60.0", "duration = -1.0", "scenario.duration", "-1.0"),
    "non_integer_seed": ("exp1_heading", "seed = 1", "seed = 1.5", "scenario.seed", "1.5"),
    "unknown_key_in_scenario": ("exp1_heading", "seed = 1", "seed = 1\nseeed = 2", "scenario.seeed", "'seeed'"),
    "unknown_gain": ("exp1_heading", None, "\n[gains]\nC1 = 1.0\nKq = 2.0\n", "gains.Kq", "'Kq'"),
    "negative_current_speed": ("exp1_heading", "mean_speed = 0.1", "mean_speed = -0.1",
                               "current.mean_speed", "-0.1"),
    "unknown_key_in_current": ("exp1_heading", "mean_speed = 0.1", "mean_speed = 0.1\nspeed = 0.2",
                               "current.speed", "'speed'"),
    "unknown_thruster_in_failure": ("thruster_failure", 'thruster = "T3"', 'thruster = "T9"',
                                    "event[0].thruster", "'T9'", "T1"),
    "unknown_event_kind": ("payload_pickup", 'kind = "payload"', 'kind = "explosion"', "event[0].kind",
                           "'explosion'"),
    "negative_payload_mass": ("payload_pickup", "mass = 0.5", "mass = -0.5", "event[0].mass", "-0.5"),
    "event_without_time": ("payload_pickup", "t = 10.0\n", "", "event[0].t", "None"),
    "initial_pitch_90deg": ("exp1_heading", None, _PITCH90, "initial.eta[4]", "1.5707963267948966"),
    "initial_pitch_minus_90deg": ("exp1_heading", None, _PITCH90.replace("1.57", "-1.57"),
                                  "initial.eta[4]", "-1.5707963267948966"),
    "initial_eta_wrong_length": ("exp1_heading", None, "\n[initial]\neta = [0.0, 0.0, 0.0]\n",
                                 "initial.eta", "[0.0, 0.0, 0.0]"),
    "initial_q_wrong_length": ("exp1_heading", None, "\n[initial]\nq = [1.0, 1.0]\n", "initial.q", "[1.0, 1.0]"),
    "goal_delta_wrong_length": ("exp2_end_effector", "delta = [1.8, 1.2, 0.0]", "delta = [1.8, 1.2]",
                                "goal.delta", "[1.8, 1.2]"),
    "sensor_noise_negative": ("exp1_heading", None, "\n[sensors]\nq = -0.01\n", "sensors.q", "-0.01"),
    "unknown_top_level_table": ("exp1_heading", None, "\n[weather]\nwind = 3.0\n", "weather", "'weather'"),
    "nominal_arm_with_other_joint_count": ("exp1_heading", 'arm = "alpha5"', 'arm = "alpha5"\n'
                                           'nominal_arm = "bravo7_like"', "model.nominal_arm", "got 6"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_scenario_is_refused(tmp_path, case):
    name, old, new, field, *values = BAD[case]
    text = _text(name)
    text = text + new if old is None else _edit(text, old, new)
    p = tmp_path / f"{case}.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    _assert_config_error(exc, p, field, *values)


@pytest.mark.parametrize("name", ["exp1_heading", "thruster_failure", "payload_pickup", "exp2_end_effector"])
def test_unmodified_copy_loads(tmp_path, name):
    p = tmp_path / f"{name}.toml"
    p.write_text(_text(name))
    assert load_scenario(p).source == str(p)


def test_scenario_toml_syntax_error(tmp_path):
    text = _edit(_text("exp1_heading"), "duration = 60.0", "duration = 60.0.0")
    line = text.splitlines().index("duration = 60.0.0") + 1
    p = tmp_path / "broken.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    _assert_config_error(exc, p, "<syntax>", f"line {line}")


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ConfigError) as exc:
        load_scenario("no_such_scenario")
    msg = str(exc.value)
    assert "no_such_scenario" in msg and "'<scenario>'" in msg
    for name in SHIPPED:
        assert f"'{name}'" in msg


def test_unknown_vehicle_preset_in_model_is_refused(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(_edit(_text("exp1_heading"), 'vehicle = "bluerov2_heavy"', 'vehicle = "bluerov3"'))
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    assert "bluerov3" in str(exc.value) and "bluerov2_heavy" in str(exc.value)


# --------------------------------------------------------------------------- reproducibility
RUN_T = 1.0


@pytest.fixture(scope="module")
def exp1():
    return load_scenario("exp1_heading")


@pytest.fixture(scope="module")
def exp1_run(exp1):
    return run(exp1, "dob", duration=RUN_T)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def test_run_shape(exp1, exp1_run):
    r = exp1_run
    assert isinstance(r, RunResult)
    n_steps = round(RUN_T / exp1.dt)
    assert r.t.shape == (n_steps,) and r.t[0] == 0.0
    assert r.xi.shape == (n_steps, 10) and r.esc.shape == (n_steps, 8)
    assert np.all(np.isfinite(r.xi)) and np.all(np.abs(r.esc) <= 1.0)
    assert r.meta["seed"] == exp1.seed


def test_same_seed_is_bit_identical(exp1, exp1_run):
    again = run(exp1, "dob", duration=RUN_T)
    for name in ARRAYS:
        assert _same_bits(getattr(exp1_run, name), getattr(again, name)), name


def test_other_seed_gives_another_current_and_trajectory(exp1, exp1_run):
    other = run(replace(exp1, seed=exp1.seed + 100), "dob", duration=RUN_T)
    assert np.array_equal(other.xi[0], exp1_run.xi[0])  # same initial state
    assert not np.array_equal(other.xi, exp1_run.xi)
    assert not np.array_equal(other.d_true, exp1_run.d_true)
    assert np.array_equal(other.xi_d, exp1_run.xi_d)  # the reference does not depend on the seed


def test_current_trace_depends_on_seed_only(exp1):
    def trace(seed):
        c = GaussMarkovCurrent(exp1.current, seed=seed)
        out = []
        for _ in range(50):
            c.step(exp1.dt_plant)
            out.append(c.velocity_ned())
        return np.array(out)

    a, b, c = trace(2), trace(2), trace(3)
    assert _same_bits(a, b)
    assert not np.array_equal(a, c)


# --------------------------------------------------------------------------- events
T_EVENT = 0.3


def test_payload_event_changes_the_dynamics_after_its_time():
    sc = load_scenario("payload_pickup")
    with_payload = run(replace(sc, events=(EventSpec("payload", T_EVENT, mass=0.5),)), "dob", duration=RUN_T)
    without = run(replace(sc, events=()), "dob", duration=RUN_T)
    before = with_payload.t < T_EVENT - EPS
    assert before.sum() == round(T_EVENT / sc.dt)
    # identical until the payload appears ...
    for name in ("xi", "esc", "d_true", "d_hat"):
        assert _same_bits(getattr(with_payload, name)[before], getattr(without, name)[before]), name
    # ... then the true disturbance on z (NED, down) grows by about the payload's weight in water
    dz = with_payload.d_true[~before, 2] - without.d_true[~before, 2]
    assert np.all(dz > 0.0)
    assert dz.mean() == pytest.approx(0.5 * GRAVITY, abs=1.0)
    # and the observer picks it up
    dhat_z = with_payload.d_hat[-1, 2] - without.d_hat[-1, 2]
    assert dhat_z > 0.5 * (0.5 * GRAVITY)


def test_thruster_failure_zeros_its_esc_after_the_failure():
    sc = load_scenario("thruster_failure")
    i = [t.name for t in sc.vehicle.thrusters].index("T3")
    delay = 0.2
    r = run(replace(sc, events=(EventSpec("thruster_failure", T_EVENT, thruster=i, detect_delay=delay),)),
            "dob", duration=RUN_T)
    after = r.t >= T_EVENT - EPS
    assert after.any() and (~after).any()
    assert np.any(r.esc[~after, i] != 0.0)  # it was working
    assert np.all(r.esc[after, i] == 0.0)  # the failed ESC outputs nothing from the failure on
    others = np.delete(r.esc[after], i, axis=1)
    assert np.any(others != 0.0, axis=0).all()  # the others still work
    # the controller re-allocates without T3 once it has detected the failure
    detected = r.t >= T_EVENT + delay - EPS
    assert np.any(r.thrust[after & ~detected, i] != 0.0)
    assert np.all(r.thrust[detected, i] == 0.0)
