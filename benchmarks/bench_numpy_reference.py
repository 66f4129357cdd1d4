"""Timing baseline of the numpy reference: one controller step and one plant step.

The C FMUs will be compared against these numbers later. Default model: BlueROV2 Heavy (von Benzon
2022) + Reach Alpha 5, n = 10 task axes, 8 thrusters, default Gains, h = dt = 10 ms.

Measured (microseconds per call; median and p90 over batches, each batch timed with
time.perf_counter around `batch` back-to-back calls, garbage collector off during a batch):

- `<Controller>.step`: each controller of uvms_fmu.controllers.CONTROLLERS, one communication step
  (nominal task model, law, allocation, one internal integration step);
- `NominalModel.task`: the controller's model alone (M, f at one state), part of every step above;
- `Allocator`: the thruster allocation alone, part of every step above;
- `PlantModel.dynamics`: one evaluation of the coupled plant dynamics (CRBA + RNEA + hydrodynamics);
- `Plant.step RK4 10 ms`: one plant step (four dynamics evaluations).

Run:  .venv/bin/python benchmarks/bench_numpy_reference.py [--batches N] [--batch-ms MS] [--quick]
Total run time is about 25 s with the defaults (8 measurements x 40 batches x 60 ms + calibration).
The numbers depend on the machine's load: the header prints the load average; `min` is the least
disturbed batch.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from uvms_fmu.controllers import CONTROLLERS, Allocator, Gains, Measurement, Reference, make_controller  # noqa: E402
from uvms_fmu.kinematics import J_k  # noqa: E402
from uvms_fmu.nominal import NominalModel  # noqa: E402
from uvms_fmu.plant import Plant, PlantModel  # noqa: E402
from uvms_fmu.preset import load_uvms  # noqa: E402
from uvms_fmu.simulate import trim_commands  # noqa: E402

DT = 0.01  # s, communication step = controller internal step = plant step


def percentile(xs: list[float], p: float) -> float:
    """Linear-interpolation percentile (p in [0, 100])."""
    s = sorted(xs)
    k = (len(s) - 1) * p / 100.0
    lo, hi = math.floor(k), math.ceil(k)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


def bench(fn, setup=None, *, batches: int, batch_s: float, warmup: int = 20) -> dict:
    """Per-call time (s) of `fn()`: median, p90 and min over `batches` batches.

    `setup()` (untimed) runs before each batch, e.g. to reset a state that the calls advance.
    The batch size is calibrated so that one batch takes about `batch_s` seconds.
    """
    if setup:
        setup()
    for _ in range(warmup):
        fn()
    t0 = time.perf_counter()
    k = 0
    while time.perf_counter() - t0 < 0.05:
        fn()
        k += 1
    per_call = (time.perf_counter() - t0) / k
    n = max(1, int(batch_s / per_call))
    times = []
    for _ in range(batches):
        if setup:
            setup()
        gc_was = gc.isenabled()
        gc.disable()
        try:
            t = time.perf_counter()
            for _ in range(n):
                fn()
            times.append((time.perf_counter() - t) / n)
        finally:
            if gc_was:
                gc.enable()
    return {"median": statistics.median(times), "p90": percentile(times, 90.0), "min": min(times),
            "batch": n, "batches": batches}


def machine_info() -> list[str]:
    lines = [
        f"platform   {platform.platform()}",
        f"machine    {platform.machine()}  {platform.processor() or ''}".rstrip(),
        f"cpus       {os.cpu_count()}",
        f"python     {platform.python_implementation()} {platform.python_version()}",
        f"numpy      {np.__version__}",
    ]
    try:
        cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")),
                   None)
        if cpu:
            lines.insert(2, f"cpu        {cpu}")
    except OSError:
        pass
    if hasattr(os, "getloadavg"):
        lines.append("load avg   " + " ".join(f"{x:.2f}" for x in os.getloadavg()) + "  (1, 5, 15 min)")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batches", type=int, default=40, help="batches per measurement (default 40)")
    ap.add_argument("--batch-ms", type=float, default=60.0, help="target duration of a batch (default 60 ms)")
    ap.add_argument("--quick", action="store_true", help="10 batches of 20 ms (a smoke run)")
    args = ap.parse_args(argv)
    batches, batch_s = (10, 0.02) if args.quick else (args.batches, args.batch_ms / 1000.0)
    t_start = time.perf_counter()

    params = load_uvms("bluerov2_heavy", "alpha5")
    n, m = params.n, params.n_joints
    nominal = NominalModel(params)
    model = PlantModel(params)

    # A representative state: heading 20 deg, small roll/pitch, moving slowly, arm at home, moving.
    eta = np.array([0.3, -0.2, 1.0, 0.02, -0.03, math.radians(20.0)])
    nu = np.array([0.05, -0.02, 0.01, 0.01, -0.02, 0.03])
    q = params.arm.home.copy()
    qd = np.array([0.05, -0.05, 0.02, 0.2])[:m]
    v_c = np.array([0.0866, 0.05, 0.0])  # 0.1 m/s current, 30 deg from north
    xi = np.concatenate((eta, q))
    ref = Reference(xi + np.r_[0.05, 0.05, 0.0, 0.0, 0.0, 0.1, np.zeros(m - 1), 0.2],
                    np.full(n, 0.01), np.zeros(n))
    meas = Measurement(eta, nu, q, qd)

    rows = []

    # ---- controllers
    for name in CONTROLLERS:
        alloc = Allocator(params.vehicle)
        ctrl = make_controller(name, nominal, Gains(), alloc, DT)
        def restart(c=ctrl):  # the same state in every batch (the observer and integrators advance)
            c.reset()
            c.step(ref, meas, DT)

        rows.append((f"{type(ctrl).__name__}.step ({name})", "controller",
                     bench(lambda c=ctrl: c.step(ref, meas, DT), restart, batches=batches, batch_s=batch_s)))

    xidot = J_k(eta, m) @ np.concatenate((nu, qd))
    rows.append(("NominalModel.task", "part",
                 bench(lambda: nominal.task(xi, xidot), batches=batches, batch_s=batch_s)))
    alloc = Allocator(params.vehicle)
    tau_v = np.array([5.0, -3.0, 2.0, 0.2, -0.3, 0.5])
    rows.append(("Allocator (6-DOF wrench -> 8 ESC)", "part",
                 bench(lambda: alloc(tau_v), batches=batches, batch_s=batch_s)))

    # ---- plant
    c_trim = trim_commands(model, eta, q, v_c)
    c_cmd = np.clip(c_trim + 0.05, -1.0, 1.0)
    tau_q = np.array([0.5, -1.0, 0.3, 0.1])[:m]
    rows.append(("PlantModel.dynamics (1 evaluation)", "plant-eval",
                 bench(lambda: model.dynamics(eta, q, nu, qd, c_trim, tau_q, v_c), batches=batches,
                       batch_s=batch_s)))
    plant = Plant(model, eta, q, nu, qd)

    def reset_plant():
        plant.eta, plant.q, plant.nu, plant.qd = eta.copy(), q.copy(), nu.copy(), qd.copy()
        plant.c_act = c_trim.copy()
        plant.t = 0.0

    rows.append((f"Plant.step RK4 {DT * 1000:.0f} ms", "plant",
                 bench(lambda: plant.step(DT, c_cmd, tau_q, v_c), reset_plant, batches=batches, batch_s=batch_s)))

    # ---- table
    plant_step = next(r for _, kind, r in rows if kind == "plant")["median"]
    plant_eval = next(r for _, kind, r in rows if kind == "plant-eval")["median"]
    print("numpy reference timing baseline (uvms_fmu), model: "
          f"{params.vehicle.name} + {params.arm.name} (n = {n}, {model.B.shape[1]} thrusters)")
    print()
    for line in machine_info():
        print(line)
    print(f"method     time.perf_counter, {batches} batches/measurement, ~{batch_s * 1000:.0f} ms/batch, "
          "gc off in a batch")
    print()
    w = max(len(name) for name, *_ in rows)
    head = f"{'call':{w}s}  {'median us':>10s}  {'p90 us':>10s}  {'min us':>10s}  {'calls/batch':>11s}  " \
           f"{'/ plant step':>12s}  {'/ plant eval':>12s}"
    print(head)
    print("-" * len(head))
    for name, kind, r in rows:
        print(f"{name:{w}s}  {r['median'] * 1e6:10.1f}  {r['p90'] * 1e6:10.1f}  {r['min'] * 1e6:10.1f}  "
              f"{r['batch']:11d}  {r['median'] / plant_step:12.3f}  {r['median'] / plant_eval:12.3f}")
    print()
    print("ratio controller step / plant step (RK4, 10 ms), medians:")
    for name, kind, r in rows:
        if kind == "controller":
            print(f"  {name:{w}s}  {r['median'] / plant_step:6.3f}")
    rt = 1e6 * DT
    print(f"\nreal-time budget at {DT * 1000:.0f} ms: {rt:.0f} us; controller + plant step (dob) = "
          f"{(rows[0][2]['median'] + plant_step) * 1e6:.0f} us "
          f"({(rows[0][2]['median'] + plant_step) * 1e6 / rt:.1%} of the budget)")
    print(f"benchmark wall time {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
