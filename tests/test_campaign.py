"""Robustness campaigns (uvms_fmu.campaign): the SPEC's validation, the sampling, the parameters'
effect on the scenario, and the engine: a campaign on a local Dask cluster gives the same table as
the same campaign run serially, and an interrupted campaign resumes without recomputing."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uvms_fmu import campaign as cp
from uvms_fmu.errors import ConfigError
from uvms_fmu.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent

SPEC = """
[campaign]
name = "small"
scenarios = ["exp1_heading"]
controllers = ["dob", "pid"]
samples = 3
seed = 7
duration = 1.0

[distributions]
current_speed = { dist = "uniform", low = 0.0, high = 0.3 }
current_direction_deg = { dist = "uniform", low = -180.0, high = 180.0 }
damping_scale = { dist = "normal", mean = 1.0, std = 0.3, low = 0.2, high = 2.0 }
payload_mass = { dist = "choice", values = [0.0, 0.4] }
noise_attitude_deg = 0.05
failed_thruster = { dist = "choice", values = ["none", "T2"], weights = [1, 1] }
failure_time = 0.5

[thresholds.exp1_heading]
rms_psi_deg = 1.0
"""


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- the SPEC
def test_spec_reads_and_converts_degrees(tmp_path):
    spec = cp.load_spec(write(tmp_path, SPEC))
    assert spec.name == "small" and spec.controllers == ("dob", "pid") and spec.samples == 3
    assert spec.scenario_names == ("exp1_heading",)
    assert spec.thresholds == {"exp1_heading": {"rms_psi": pytest.approx(math.radians(1.0))}}
    assert spec.out == tmp_path / "results" and spec.table_path == tmp_path / "results" / "small.csv"
    assert spec.parameter_names[0] == "current_speed"


BAD = [
    ("samples = 3", "samples = 0", "campaign.samples", "an integer > 0", 0),
    ("samples = 3", "samples = 2.5", "campaign.samples", "an integer > 0", 2.5),
    ('controllers = ["dob", "pid"]', 'controllers = ["dob", "lqr"]', "campaign.controllers", "names from", "lqr"),
    ('scenarios = ["exp1_heading"]', 'scenarios = ["no_such_scenario"]', "campaign.scenarios",
     "loadable scenarios", "no_such_scenario"),
    ("seed = 7", "seed = -1", "campaign.seed", "an integer >= 0", -1),
    ("duration = 1.0", "duration = 1.0\nworkers = 3", "campaign.workers", "one of", "workers"),
    ("current_speed = { dist = \"uniform\", low = 0.0, high = 0.3 }",
     "current_speed = { dist = \"uniform\", low = -0.1, high = 0.3 }", "distributions.current_speed",
     "a distribution within [0, 2] m/s", "values in [-0.1, 0.3]"),
    ("current_speed = { dist = \"uniform\", low = 0.0, high = 0.3 }",
     "current_speed = { dist = \"uniform\", low = 0.3, high = 0.1 }", "distributions.current_speed.high",
     "a number >= low (0.3)", 0.1),
    ("current_speed = { dist = \"uniform\", low = 0.0, high = 0.3 }",
     "current_speed = { dist = \"gamma\", low = 0.0, high = 0.3 }", "distributions.current_speed.dist",
     "one of ['fixed', 'uniform', 'normal', 'lognormal', 'choice']", "gamma"),
    ("current_speed = { dist = \"uniform\", low = 0.0, high = 0.3 }",
     "current_speed = { dist = \"uniform\", low = 0.0 }", "distributions.current_speed.high",
     "a value (missing", None),
    ("current_speed = { dist = \"uniform\", low = 0.0, high = 0.3 }",
     "current_speed = { dist = \"uniform\", low = 0.0, high = 0.3, std = 1 }",
     "distributions.current_speed.std", "one of the keys of dist = 'uniform'", "std"),
    ("damping_scale = { dist = \"normal\", mean = 1.0, std = 0.3, low = 0.2, high = 2.0 }",
     "damping_scale = { dist = \"normal\", mean = 1.0, std = 0.3 }", "distributions.damping_scale",
     "give low/high to clip a normal", "values in [-inf, inf]"),
    ("noise_attitude_deg = 0.05", "wind_speed = 3.0", "distributions.wind_speed", "a parameter name",
     "wind_speed"),
    ('values = ["none", "T2"]', 'values = ["none", "T9"]', "distributions.failed_thruster.values",
     "names from ['none', 'T1'", "T9"),
    ("weights = [1, 1]", "weights = [1]", "distributions.failed_thruster.weights",
     "2 numbers >= 0 with a positive sum", [1]),
    ("rms_psi_deg = 1.0", "rms_yaw_deg = 1.0", "thresholds.exp1_heading.rms_yaw_deg",
     "a metric of uvms_fmu.metrics.summary", "rms_yaw_deg"),
    ("[thresholds.exp1_heading]", "[thresholds.exp2_end_effector]", "thresholds.exp2_end_effector",
     "a scenario name of the campaign", "exp2_end_effector"),
]


@pytest.mark.parametrize("old,new,field,expected,actual", BAD, ids=[b[2] + ":" + str(b[4]) for b in BAD])
def test_bad_spec_names_field_expected_and_actual(tmp_path, old, new, field, expected, actual):
    assert old in SPEC
    path = write(tmp_path, SPEC.replace(old, new, 1))
    with pytest.raises(ConfigError) as ei:
        cp.load_spec(path)
    e = ei.value
    assert e.source == str(path) and e.field == field
    assert expected in e.expected
    assert e.actual == actual
    assert field in str(e) and str(path) in str(e)


def test_failure_time_without_failed_thruster_is_an_error(tmp_path):
    text = SPEC.replace('failed_thruster = { dist = "choice", values = ["none", "T2"], weights = [1, 1] }\n', "")
    with pytest.raises(ConfigError) as ei:
        cp.load_spec(write(tmp_path, text))
    assert ei.value.field == "distributions.failure_time"


# --------------------------------------------------------------------------- sampling
def test_each_parameter_has_its_own_stream(tmp_path):
    spec = cp.load_spec(write(tmp_path, SPEC))
    fewer = cp.load_spec(write(tmp_path, SPEC.replace("samples = 3", "samples = 2").replace(
        "noise_attitude_deg = 0.05\n", "").replace("[distributions]", "[distributions]\npayload_mass = 0.1\n"
        ).replace('payload_mass = { dist = "choice", values = [0.0, 0.4] }\n', ""), "b.toml"))
    for i in range(2):
        a, sa = cp.draw_sample(spec, i)
        b, sb = cp.draw_sample(fewer, i)
        assert sa == sb  # the seed of sample i does not depend on the number of samples
        for k in ("current_speed", "current_direction_deg", "damping_scale", "failed_thruster"):
            assert a[k] == b[k]  # nor on the other distributions
        assert b["payload_mass"] == 0.1
    draws = [cp.draw_sample(spec, i)[0] for i in range(3)]
    assert len({d["current_speed"] for d in draws}) == 3


def test_distributions_stay_in_their_support():
    rng = np.random.default_rng(0)
    d = cp.Distribution("damping_scale", "normal", {"mean": 1.0, "std": 2.0, "low": 0.5, "high": 1.5})
    x = np.array([d.draw(rng) for _ in range(500)])
    assert x.min() == 0.5 and x.max() == 1.5 and ((x > 0.5) & (x < 1.5)).any()
    c = cp.Distribution("failed_thruster", "choice", {"values": ["none", "T1"], "weights": [3.0, 1.0]})
    frac = np.mean([c.draw(rng) == "T1" for _ in range(2000)])
    assert 0.2 < frac < 0.3
    ln = cp.Distribution("added_mass_scale", "lognormal", {"median": 1.0, "sigma": 0.2})
    y = np.array([ln.draw(rng) for _ in range(2000)])
    assert y.min() > 0 and abs(np.median(y) - 1.0) < 0.03


def test_apply_sample_sets_the_scenario_fields():
    sc = load_scenario("exp1_heading")
    p = {"current_speed": 0.25, "current_direction_deg": -120.0, "current_noise_speed": 2e-4,
         "current_noise_angle": 3e-4, "damping_scale": 0.5, "added_mass_scale": 1.5, "payload_mass": 0.3,
         "noise_position": 0.01, "noise_attitude_deg": 0.5, "noise_velocity": 0.02, "noise_rate_deg": 1.0,
         "noise_joint_deg": 0.1, "noise_joint_rate_deg": 0.2, "failed_thruster": "T4", "failure_time": 12.0,
         "failure_detect_delay": 0.3}
    s = cp.apply_sample(sc, p, 99)
    assert s.seed == 99
    assert s.current.mean_speed == 0.25 and s.current.mean_beta == pytest.approx(math.radians(-120))
    assert s.current.q == (2e-4, 3e-4, 3e-4) and s.current.mu == sc.current.mu
    assert s.nominal_damping_scale == 0.5 and s.nominal_added_mass_scale == 1.5
    assert s.arm == sc.arm and s.nominal_arm == sc.nominal_arm  # the payload is the plant's, from t = 0:
    assert (s.events[0].kind, s.events[0].t, s.events[0].mass) == ("payload", 0.0, 0.3)
    np.testing.assert_allclose(s.sensors.eta, [0.01] * 3 + [math.radians(0.5)] * 3)
    np.testing.assert_allclose(s.sensors.nu, [0.02] * 3 + [math.radians(1.0)] * 3)
    assert s.sensors.q == pytest.approx(math.radians(0.1)) and s.sensors.qdot == pytest.approx(math.radians(0.2))
    ev = s.events[-1]
    assert (ev.kind, ev.t, ev.thruster, ev.detect_delay) == ("thruster_failure", 12.0, 3, 0.3)
    none = cp.apply_sample(sc, {"failed_thruster": "none"}, 1)
    assert none.events == sc.events and none.current == sc.current and none.arm == sc.arm


def test_task_keys_depend_on_what_the_result_depends_on(tmp_path):
    spec = cp.load_spec(write(tmp_path, SPEC))
    keys = [t.key for t in cp.make_tasks(spec)]
    assert len(keys) == 6 and len(set(keys)) == 6
    longer = cp.load_spec(write(tmp_path, SPEC.replace("duration = 1.0", "duration = 2.0"), "c.toml"))
    assert not set(keys) & {t.key for t in cp.make_tasks(longer)}
    more = cp.load_spec(write(tmp_path, SPEC.replace("samples = 3", "samples = 5"), "d.toml"))
    assert set(keys) < {t.key for t in cp.make_tasks(more)}  # extending a campaign keeps its runs
    relimit = cp.load_spec(write(tmp_path, SPEC.replace("rms_psi_deg = 1.0", "rms_psi_deg = 0.1"), "e.toml"))
    assert keys == [t.key for t in cp.make_tasks(relimit)]  # thresholds are the report's business


def test_torn_last_line_is_dropped_and_repaired(tmp_path):
    log = tmp_path / "x.samples.jsonl"
    log.write_text(json.dumps({"key": "a", "v": 1}) + "\n" + '{"key": "b", "v"')
    assert list(cp.read_log(log)) == ["a"]
    lg = cp._Log(log, "h")
    lg.append({"key": "c"})
    lg.close()
    assert list(cp.read_log(log)) == ["a", "c"]


def test_success_needs_ok_and_every_limit():
    lim = {"rms_psi": 0.01, "ee_final": 0.02}
    assert cp.success({"status": "ok", "rms_psi": 0.005, "ee_final": 0.01}, lim)
    assert not cp.success({"status": "ok", "rms_psi": 0.02, "ee_final": 0.01}, lim)
    assert not cp.success({"status": "ok", "rms_psi": math.nan, "ee_final": 0.01}, lim)
    assert not cp.success({"status": "error", "rms_psi": 0.0, "ee_final": 0.0}, lim)


# --------------------------------------------------------------------------- the engine (FMUs)
def test_local_cluster_gives_the_serial_table(tmp_path, fmu_dir):
    spec_file = write(tmp_path, SPEC)
    serial = cp.load_spec(spec_file, out=tmp_path / "serial")
    st = cp.execute(serial, serial=True, progress=False, fmu_dir=fmu_dir)
    assert (st.executed, st.failed_runs, st.pids) == (6, 0, {os.getpid()})
    dask = cp.load_spec(spec_file, out=tmp_path / "dask")
    sd = cp.execute(dask, workers=2, progress=False, fmu_dir=fmu_dir)
    assert sd.executed == 6 and sd.workers == 2 and os.getpid() not in sd.pids
    a, b = serial.table_path.read_text(), dask.table_path.read_text()
    assert a == b
    rows = cp.read_table(serial.table_path)
    assert [(r["controller"], r["sample"]) for r in rows] == [(c, i) for c in ("dob", "pid") for i in range(3)]
    # paired: both controllers ran every sample with the same parameters and seed
    for i in range(3):
        d, p = rows[i], rows[3 + i]
        assert d["seed"] == p["seed"] and d["current_speed"] == p["current_speed"]
        assert d["failed_thruster"] == p["failed_thruster"] and d["rms_psi"] != p["rms_psi"]
    assert all(r["status"] == "ok" and np.isfinite(r["cost"]) for r in rows)


def test_interrupted_campaign_resumes_without_recomputing(tmp_path, fmu_dir):
    spec = cp.load_spec(write(tmp_path, SPEC), out=tmp_path / "r")
    seen = []

    def interrupt_after_two(rec):
        seen.append(rec["key"])
        if len(seen) == 2:
            raise KeyboardInterrupt  # Ctrl-C in the middle of the campaign

    with pytest.raises(KeyboardInterrupt):
        cp.execute(spec, serial=True, progress=False, fmu_dir=fmu_dir, on_record=interrupt_after_two)
    assert len(cp.read_log(spec.log_path)) == 2 and len(cp.read_table(spec.table_path)) == 2
    again = []
    st = cp.execute(spec, serial=True, progress=False, fmu_dir=fmu_dir, on_record=lambda r: again.append(r["key"]))
    assert (st.already_done, st.executed) == (2, 4)
    assert not set(again) & set(seen) and len(set(again) | set(seen)) == 6
    st = cp.execute(spec, serial=True, progress=False, fmu_dir=fmu_dir)
    assert (st.already_done, st.executed) == (6, 0)
    table = spec.table_path.read_text()
    spec.log_path.unlink()  # only the table kept (e.g. the log was not committed): nothing is redone
    st = cp.execute(spec, serial=True, progress=False, fmu_dir=fmu_dir)
    assert (st.already_done, st.executed) == (6, 0) and spec.table_path.read_text() == table
    # the resumed table is the uninterrupted one
    fresh = cp.load_spec(spec.source, out=tmp_path / "fresh")
    cp.execute(fresh, serial=True, progress=False, fmu_dir=fmu_dir)
    assert spec.table_path.read_text() == fresh.table_path.read_text()


def test_killed_campaign_process_resumes(tmp_path, fmu_dir):
    """`uvms campaign` killed with SIGKILL mid-run: the runs it logged are kept, the rest are done."""
    spec_file = write(tmp_path, SPEC.replace("duration = 1.0", "duration = 3.0"))
    out = tmp_path / "k"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "uvms_fmu.cli", "campaign", str(spec_file), "--serial",
                             "--no-progress", "--out", str(out), "--fmus", str(fmu_dir)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    log = out / "small.samples.jsonl"
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 120:
            if log.exists() and log.read_text().count("\n") >= 2:
                break
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    before = cp.read_log(log)
    assert 2 <= len(before) < 6
    spec = cp.load_spec(spec_file, out=out)
    st = cp.execute(spec, serial=True, progress=False, fmu_dir=fmu_dir)
    assert st.already_done == len(before) and st.executed == 6 - len(before)
    after = cp.read_log(log)
    assert len(after) == 6 and all(after[k]["_pid"] == before[k]["_pid"] for k in before)


def test_cli_campaign_prints_what_it_did(tmp_path, fmu_dir, capsys):
    from uvms_fmu.cli import main

    spec_file = write(tmp_path, SPEC.replace("samples = 3", "samples = 1"))
    assert main(["campaign", str(spec_file), "--serial", "--no-progress", "--fmus", str(fmu_dir)]) == 0
    out = capsys.readouterr().out
    assert "1 samples x 1 scenarios x 2 controllers = 2 co-simulations, serially" in out
    assert "0 runs were done before, 2 run now (0 failed), 0 left" in out
    assert main(["campaign", str(tmp_path / "missing.toml")]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_a_set_up_failure_is_not_logged_and_is_redone(tmp_path, fmu_dir):
    from uvms_fmu.errors import StateError, UVMSError

    assert cp.is_run_failure(UVMSError("UVMSPlant: doStep at t = 19.27 s failed (status 3): x"))
    assert cp.is_run_failure(StateError("pitch 90 deg"))
    assert not cp.is_run_failure(UVMSError("build/fmus/fmi2/UVMSPlant.fmu was built from other presets"))
    spec = cp.load_spec(write(tmp_path, SPEC.replace("samples = 3", "samples = 1")), out=tmp_path / "s")
    tasks = cp.make_tasks(spec)
    broken = [replace(tasks[0], scenario=str(tmp_path / "gone.toml"))] + tasks[1:]
    st = cp.execute(spec, broken, serial=True, progress=False, fmu_dir=fmu_dir)
    assert (st.executed, st.engine_errors) == (1, 1) and "gone.toml" in st.first_engine_error
    assert list(cp.read_log(spec.log_path)) == [tasks[1].key]
    st = cp.execute(spec, tasks, serial=True, progress=False, fmu_dir=fmu_dir)
    assert (st.already_done, st.executed, st.engine_errors) == (1, 1, 0)


def test_workers_use_a_private_copy_of_the_fmus(tmp_path, fmu_dir):
    spec = cp.load_spec(write(tmp_path, SPEC))
    private = cp.prepare_fmus(spec, fmu_dir)
    assert private.parent == fmu_dir.resolve().parent / "campaign_fmus"
    for m in ("UVMSPlanner", "UVMSController", "UVMSPlant"):
        assert (private / "fmi2" / f"{m}.fmu").read_bytes() == (fmu_dir / "fmi2" / f"{m}.fmu").read_bytes()
    assert cp.prepare_fmus(spec, fmu_dir) == private  # named by content: the same FMUs, the same folder


def test_existing_scheduler_gives_the_serial_table(tmp_path, fmu_dir, monkeypatch):
    """--scheduler ADDRESS: a Dask scheduler started elsewhere (here a LocalCluster of this test)."""
    import logging

    from distributed import LocalCluster

    spec_file = write(tmp_path, SPEC.replace("samples = 3", "samples = 1"))
    serial = cp.load_spec(spec_file, out=tmp_path / "serial")
    cp.execute(serial, serial=True, progress=False, fmu_dir=fmu_dir)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR) as cluster:
        remote = cp.load_spec(spec_file, out=tmp_path / "remote")
        st = cp.execute(remote, scheduler=cluster.scheduler_address, progress=False, fmu_dir=fmu_dir)
        assert (st.executed, st.workers) == (2, 1)
    assert remote.table_path.read_text() == serial.table_path.read_text()
    monkeypatch.setattr(cp, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(cp.UVMSError, match="--scheduler tcp://127.0.0.1:9: cannot connect"):
        cp.execute(cp.load_spec(spec_file, out=tmp_path / "none"), scheduler="tcp://127.0.0.1:9",
                   progress=False, fmu_dir=fmu_dir)
