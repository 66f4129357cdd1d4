"""Throughput of a campaign (uvms_fmu.campaign): samples per second with 1 and 2 Dask workers (the
speed-up as a ratio), and the per-sample overhead of the engine against a bare loop, side by side.

The same tasks every time: N samples of exp1_heading with controller dob (tuned gains), each run
shortened to --duration seconds (co-simulation of the three FMUs, fmpy master, no d_true), with the
example campaign's distributions (currents, model errors, payload, noise, failures).

    bare loop      for task in tasks: run_task(task)      (this process; no log, no table)
    serial engine  execute(serial=True)                   (+ the per-sample log and the table)
    dask, 1 / 2    execute(workers=1 / 2)                  (embedded LocalCluster of processes)

For the Dask rows, "startup" is the LocalCluster's start and stop alone (measured separately), and
"steady" the rate once the cluster runs: samples / (wall - startup). The per-sample overhead of an
engine is (its wall - startup - bare wall) / N. Every figure is the best of --repeat runs. The
machine's load is printed first: on a shared machine 2 workers can only approach 2x when both cores
are free.

Run:  .venv/bin/python benchmarks/bench_campaign.py [--samples 16] [--duration 5] [--repeat 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[0]))

from uvms_fmu import campaign as cp  # noqa: E402

SPEC = HERE.parents[0] / "campaigns" / "paper_experiments.toml"


def make_spec(samples: int, duration: float, out: Path):
    spec = cp.load_spec(SPEC, out=out)
    i = spec.scenario_names.index("exp1_heading")
    return replace(spec, name="bench", scenarios=(spec.scenarios[i],), scenario_names=("exp1_heading",),
                   controllers=("dob",), samples=samples, duration=duration)


def cluster_startup(workers: int) -> float:
    import logging

    from distributed import Client, LocalCluster

    t0 = time.perf_counter()
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR, memory_limit=0)
    client = Client(cluster)
    client.close()
    cluster.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    N = args.samples
    load = os.getloadavg()
    print(f"bench_campaign: {N} runs of exp1_heading / dob, {args.duration:g} s each; "
          f"{os.cpu_count()} CPUs, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    with tempfile.TemporaryDirectory(prefix="uvms_bench_campaign_") as tmp:
        tmp = Path(tmp)
        spec0 = make_spec(N, args.duration, tmp / "x")
        fmus = cp.prepare_fmus(spec0)
        tasks = cp.make_tasks(spec0, fmus)
        cp.run_task(tasks[0])  # warm-up: imports, the scenario cache, the page cache of the FMUs

        rows = {}
        best = float("inf")
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            recs = [cp.run_task(t) for t in tasks]
            best = min(best, time.perf_counter() - t0)
        assert all(r["status"] == "ok" for r in recs), [r["error"] for r in recs if r["status"] != "ok"]
        bare = best
        rows["bare loop"] = (bare, 0.0)
        k = 0

        def engine(**kw) -> float:
            nonlocal k
            best = float("inf")
            for _ in range(args.repeat):
                k += 1
                spec = make_spec(N, args.duration, tmp / f"run{k}")
                t0 = time.perf_counter()
                st = cp.execute(spec, tasks, progress=False, **kw)
                best = min(best, time.perf_counter() - t0)
                assert st.executed == N and st.failed_runs == 0 and st.engine_errors == 0
            return best

        rows["serial engine"] = (engine(serial=True), 0.0)
        for w in (1, 2):
            startup = min(cluster_startup(w) for _ in range(args.repeat))
            rows[f"dask, {w} worker{'s' if w > 1 else ''}"] = (engine(workers=w), startup)

    print()
    print(f"{'engine':16s} {'wall [s]':>9s} {'startup [s]':>12s} {'samples/s':>10s} {'steady [1/s]':>13s} "
          f"{'overhead/sample [ms]':>21s}")
    for name, (wall, startup) in rows.items():
        steady = N / (wall - startup)
        over = (wall - startup - bare) / N * 1e3
        print(f"{name:16s} {wall:9.2f} {startup:12.2f} {N / wall:10.2f} {steady:13.2f} {over:21.1f}")
    w1, s1 = rows["dask, 1 worker"]
    w2, s2 = rows["dask, 2 workers"]
    print()
    print(f"speed-up 2 workers / 1 worker: {w1 / w2:.2f}x (wall, with startup), "
          f"{(w1 - s1) / (w2 - s2):.2f}x (steady); bare loop {N / bare:.2f} samples/s = "
          f"{bare / N * 1e3:.0f} ms per sample")


if __name__ == "__main__":
    main()
