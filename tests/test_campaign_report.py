"""The campaign report (uvms_fmu.campaign_report): paired statistics, success rates, the worst
samples and the Markdown + plots, on tables built here with known answers."""

import math

import numpy as np
import pytest

from uvms_fmu import campaign as cp
from uvms_fmu import campaign_report as rep

SPEC = """
[campaign]
name = "rep"
scenarios = ["exp1_heading"]
controllers = ["dob", "pid", "smc"]
samples = 40
seed = 1
duration = 1.0

[distributions]
payload_mass = { dist = "uniform", low = 0.0, high = 0.5 }
failed_thruster = { dist = "choice", values = ["none", "T1"] }

[thresholds.exp1_heading]
rms_psi_deg = 1.0
"""


def rows_for(spec, rng):
    """dob: rms_psi = payload-dependent, pid 2x worse when the payload is light and 2x better when
    heavy; smc fails (status error) on every 4th sample."""
    rows = []
    for i in range(spec.samples):
        params, seed = cp.draw_sample(spec, i)
        base = math.radians(0.2) * (1 + rng.uniform(0, 0.1))
        light = params["payload_mass"] <= 0.25
        vals = {"dob": base, "pid": base * (2.0 if light else 0.5), "smc": base * 10}
        for c in spec.controllers:
            ok = not (c == "smc" and i % 4 == 0)
            rows.append({"sample": i, "scenario": "exp1_heading", "controller": c, "seed": seed, **params,
                         "status": "ok" if ok else "error",
                         "error": "" if ok else "UVMSError: UVMSPlant: doStep at t = 3 s failed (status 3): x",
                         "cost": vals[c] * 100 if ok else math.inf, "rms_psi": vals[c] if ok else math.nan,
                         "chatter": 1.0, "effort_mean": 20.0, "key": f"{c}{i}"})
    return rows


@pytest.fixture()
def spec(tmp_path):
    p = tmp_path / "rep.toml"
    p.write_text(SPEC)
    return cp.load_spec(p)


def test_paired_statistics(spec):
    rows = rows_for(spec, np.random.default_rng(0))
    samples = rep.complete_samples(rows, "exp1_heading", spec.controllers)
    assert samples == list(range(40))
    rb = rep.by_key(rows, "exp1_heading", samples)
    smc = rep.paired(rb, "dob", "smc", samples, "rms_psi")
    assert (smc["wins"], smc["losses"], smc["ties"]) == (40, 0, 0)  # failed runs count as the worst
    assert smc["ratio"] == pytest.approx(0.1) and smc["verdict"] == "better" and smc["p"] < 1e-9
    pid = rep.paired(rb, "dob", "pid", samples, "rms_psi")
    light = sum(rb[("dob", s)]["payload_mass"] <= 0.25 for s in samples)
    assert pid["wins"] == light and pid["losses"] == 40 - light
    same = rep.paired(rb, "dob", "pid", samples, "chatter")
    assert (same["ties"], same["verdict"], same["p"]) == (40, "no clear difference", 1.0)
    split = rep.split_by_parameter(rb, "dob", "pid", samples, "cost", "payload_mass")
    pm = np.array([rb[("dob", s)]["payload_mass"] for s in samples])
    med = np.median(pm)
    want = [np.mean(pm[pm <= med] <= 0.25), np.mean(pm[pm > med] <= 0.25)]  # dob wins when light
    assert [w for _, _, w in split] == pytest.approx(want) and want[0] > want[1]
    assert [n for _, n, _ in split] == [20, 20]
    ft = rep.split_by_parameter(rb, "dob", "pid", samples, "cost", "failed_thruster")
    assert [lab for lab, _, _ in ft] == ["no failure", "a thruster fails"]


def test_success_rates_and_worst(spec):
    rows = rows_for(spec, np.random.default_rng(1))
    samples = list(range(40))
    rb = rep.by_key(rows, "exp1_heading", samples)
    sr = rep.success_rates(rb, spec.controllers, samples, spec.thresholds["exp1_heading"])
    assert sr["dob"]["success"] == 1.0 and sr["smc"]["finished"] == 0.75
    assert sr["smc"]["success"] == 0.0  # 10 x 0.2 deg = 2 deg > 1 deg
    pid_ok = sum(rb[("pid", s)]["rms_psi"] <= math.radians(1.0) for s in samples) / 40
    assert sr["pid"]["success"] == pid_ok
    w = rep.worst(rb, "smc", samples, k=3)
    assert all(r["status"] == "error" for r in w)


def test_incomplete_samples_are_left_out(spec):
    rows = [r for r in rows_for(spec, np.random.default_rng(2)) if not (r["controller"] == "pid" and r["sample"] == 5)]
    assert 5 not in rep.complete_samples(rows, "exp1_heading", spec.controllers)
    assert len(rep.complete_samples(rows, "exp1_heading", spec.controllers)) == 39


def test_report_written_between_markers(spec, tmp_path):
    rows = rows_for(spec, np.random.default_rng(3))
    spec.out.mkdir(parents=True)
    with open(spec.table_path, "w") as fh:  # through the table writer's cell format
        cols = cp.table_columns(spec, rows)
        fh.write(",".join(cols) + "\n")
        for r in rows:
            fh.write(",".join(cp._cell(r.get(c)) for c in cols) + "\n")
    doc = tmp_path / "doc.md"
    doc.write_text("# Title\n\nintro\n\n" + rep.BEGIN + "\nstale text\n" + rep.END + "\n\nafter\n")
    text = rep.write_report(spec, into=doc)
    got = doc.read_text()
    assert got.startswith("# Title\n\nintro\n\n" + rep.BEGIN) and got.endswith(rep.END + "\nafter\n")
    assert "stale text" not in got and text in got
    assert "| dob | 100 % | **100 %** | 100 % |" in text
    assert "| smc | 75 % | **0 %** | 0 % |" in text
    assert "  - vs smc: better: rms_psi (0.1, 100 %)" in text
    png = tmp_path / "img" / "campaign_rep_exp1_heading.png"
    assert png.exists() and png.stat().st_size > 10_000
    assert "](img/campaign_rep_exp1_heading.png)" in text
