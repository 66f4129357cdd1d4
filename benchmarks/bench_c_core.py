"""The C core against the numpy reference: controller and plant step timing, and the issue's goals.

Issue "Native FMUs", benchmark goals, for the default model (BlueROV2 Heavy + Reach Alpha 5,
n = 10 task axes, 8 thrusters, default Gains, h = dt = 10 ms):
  1. the C controller step (uvms_ctrl_step, the DOB law) costs under 5 us, called from C;
  2. it is at least 100x faster than the numpy DOBController.step.

One run of this script
  - builds the core: the timing harness fmus/core/bench_core.c (uvms_fmu.cparams.build_bench) and
    the shared test library (build_test_library, for the ctypes measurement) in a temporary
    directory, and writes the harness's parameter dump (cparams.dump_params);
  - times numpy's DOBController.step and Plant.step (RK4, 10 ms) at the representative state of
    benchmarks/bench_numpy_reference.py with its `bench` helper (batches of back-to-back calls;
    median and min over the batch means);
  - runs bench_core --reps times (closed loop: one controller step and one plant step per 10 ms,
    every call timed on its own with CLOCK_MONOTONIC): median and min per call, over all runs;
  - times uvms_ctrl_step through ctypes at numpy's state (for reference: the ctypes call costs a few
    us by itself) and checks that its outputs equal numpy's there;
  - with --callgrind (if valgrind is installed): instructions per uvms_ctrl_step and per
    uvms_plant_step (load-independent; valgrind --tool=callgrind --toggle-collect=<function>).
It prints a table (us per call, median and min; numpy / C ratios) and a PASS/FAIL line per goal,
judged on the medians. Exit status 1 if a goal fails.

Run:  .venv/bin/python benchmarks/bench_c_core.py [--callgrind] [--reps 5] [--steps 20000] [--quick]
The machine's load moves every number but the instruction counts: the header prints the load
average; `min` is the least disturbed call (C) or batch (numpy, ctypes).
"""

from __future__ import annotations

import argparse
import ctypes as C
import math
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

import bench_numpy_reference as npref  # noqa: E402  (bench, machine_info, DT)
from uvms_fmu import cparams as cp  # noqa: E402
from uvms_fmu.controllers import Allocator, DOBController, Gains, Measurement, Reference  # noqa: E402
from uvms_fmu.nominal import NominalModel  # noqa: E402
from uvms_fmu.plant import Plant, PlantModel  # noqa: E402
from uvms_fmu.preset import load_uvms  # noqa: E402
from uvms_fmu.simulate import trim_commands  # noqa: E402

DT = npref.DT
GOAL_US = 5.0
GOAL_RATIO = 100.0
LINE = re.compile(r"^(uvms_ctrl_step|uvms_plant_step):\s+([\d.]+) ns/step \(median\), min ([\d.]+)", re.M)


def representative_state(params):
    """The state of bench_numpy_reference.main: heading 20 deg, small roll/pitch, slow motion."""
    m, n = params.n_joints, params.n
    eta = np.array([0.3, -0.2, 1.0, 0.02, -0.03, math.radians(20.0)])
    nu = np.array([0.05, -0.02, 0.01, 0.01, -0.02, 0.03])
    q = params.arm.home.copy()
    qd = np.array([0.05, -0.05, 0.02, 0.2])[:m]
    v_c = np.array([0.0866, 0.05, 0.0])
    xi = np.concatenate((eta, q))
    ref = Reference(xi + np.r_[0.05, 0.05, 0.0, 0.0, 0.0, 0.1, np.zeros(m - 1), 0.2], np.full(n, 0.01), np.zeros(n))
    return eta, nu, q, qd, v_c, ref, Measurement(eta, nu, q, qd)


def run_bench_core(exe: Path, dump: Path, steps: int, reps: int) -> dict:
    """bench_core `reps` times: {name: (median of the runs' per-call medians, min of their mins)} (ns)."""
    runs: dict[str, list[tuple[float, float]]] = {"uvms_ctrl_step": [], "uvms_plant_step": []}
    for _ in range(reps):
        res = subprocess.run([str(exe), str(dump), str(steps)], capture_output=True, text=True, timeout=600)
        if res.returncode != 0:
            raise RuntimeError(f"bench_core failed ({res.returncode}):\n{res.stderr}")
        for name, med, mn in LINE.findall(res.stdout):
            runs[name].append((float(med), float(mn)))
    return {k: (statistics.median(m for m, _ in v), min(x for _, x in v), [m for m, _ in v]) for k, v in runs.items()}


def callgrind_counts(exe: Path, dump: Path, steps: int = 500) -> dict[str, float] | None:
    """Instructions per call of uvms_ctrl_step and uvms_plant_step (bench_core, no warm-up), or None."""
    valgrind = shutil.which("valgrind")
    if valgrind is None:
        return None
    out = {}
    for fn in ("uvms_ctrl_step", "uvms_plant_step"):
        with tempfile.TemporaryDirectory() as tmp:
            res = subprocess.run([valgrind, "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out",
                                  f"--toggle-collect={fn}", str(exe), str(dump), str(steps), "0"],
                                 capture_output=True, text=True, timeout=1200)
        m = re.search(r"Collected\s*:\s*(\d+)", res.stderr)
        if res.returncode != 0 or not m:
            raise RuntimeError(f"callgrind failed:\n{res.stderr[-2000:]}")
        out[fn] = int(m.group(1)) / steps
    return out


class CtypesController:
    """uvms_ctrl_step through ctypes at a fixed reference/measurement (the arguments prebuilt)."""

    def __init__(self, lib, params, gains, h):
        self.lib, self.n, self.nt = lib, params.n, params.vehicle.n_thrusters
        self.c, self.s = cp.uvms_ctrl(), cp.uvms_ctrl_state()
        self.msg = C.create_string_buffer(256)
        rc = lib.uvms_ctrl_init(C.byref(cp.params_from_uvms(params)), C.byref(cp.gains_from(gains, params.n)),
                                cp.CONTROLLER_TYPES["dob"], h, C.byref(self.c), C.byref(self.s), self.msg,
                                len(self.msg))
        if rc != cp.OK:
            raise RuntimeError(self.msg.value.decode())
        self.inp, self.out = cp.uvms_ctrl_input(), cp.uvms_ctrl_output()
        self.args = (C.byref(self.c), C.byref(self.s), C.byref(self.inp), DT, C.byref(self.out), self.msg,
                     len(self.msg))

    def set(self, ref: Reference, meas: Measurement) -> None:
        for name, val in (("xi_d", ref.xi_d), ("xidot_d", ref.xidot_d), ("xiddot_d", ref.xiddot_d),
                          ("eta", meas.eta), ("nu", meas.nu), ("q", meas.q), ("qdot", meas.qdot)):
            cp.view(getattr(self.inp, name))[:len(val)] = val

    def step(self) -> None:
        if self.lib.uvms_ctrl_step(*self.args) != cp.OK:
            raise RuntimeError(self.msg.value.decode())

    def reset(self) -> None:
        self.lib.uvms_ctrl_reset(C.byref(self.c), C.byref(self.s))


def rel_err(c, ref) -> float:
    c, ref = np.asarray(c, float), np.asarray(ref, float)
    return float(np.max(np.abs(c - ref) / np.maximum(1.0, np.abs(ref))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--reps", type=int, default=5, help="bench_core runs (default 5)")
    ap.add_argument("--steps", type=int, default=20000, help="closed-loop steps per bench_core run (default 20000)")
    ap.add_argument("--batches", type=int, default=20, help="numpy/ctypes batches per measurement (default 20)")
    ap.add_argument("--batch-ms", type=float, default=50.0, help="numpy/ctypes batch duration (default 50 ms)")
    ap.add_argument("--callgrind", action="store_true", help="also count instructions per step (valgrind)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 2 x 2000 C steps, 5 batches of 20 ms")
    args = ap.parse_args(argv)
    if args.quick:
        args.reps, args.steps, args.batches, args.batch_ms = 2, 2000, 5, 20.0
    t_start = time.perf_counter()
    params = load_uvms("bluerov2_heavy", "alpha5")
    gains = Gains()
    eta, nu, q, qd, v_c, ref, meas = representative_state(params)

    with tempfile.TemporaryDirectory(prefix="bench_c_core_") as tmp:
        tmp = Path(tmp)
        exe = cp.build_bench(tmp)
        lib = cp.load_library(cp.build_test_library(tmp))
        dump = cp.dump_params(tmp / "params.bin", params, gains, controller="dob", h=DT)

        # ---- numpy (bench_numpy_reference's helper and state)
        bb = {"batches": args.batches, "batch_s": args.batch_ms / 1000.0}
        ctrl = DOBController(NominalModel(params), gains, Allocator(params.vehicle), DT)

        def restart():
            ctrl.reset()
            ctrl.step(ref, meas, DT)

        np_ctrl = npref.bench(lambda: ctrl.step(ref, meas, DT), restart, **bb)
        model = PlantModel(params)
        c_trim = trim_commands(model, eta, q, v_c)
        c_cmd = np.clip(c_trim + 0.05, -1.0, 1.0)
        tau_q = np.array([0.5, -1.0, 0.3, 0.1])[:params.n_joints]
        plant = Plant(model, eta, q, nu, qd)

        def reset_plant():
            plant.eta, plant.q, plant.nu, plant.qd = eta.copy(), q.copy(), nu.copy(), qd.copy()
            plant.c_act = c_trim.copy()
            plant.t = 0.0

        np_plant = npref.bench(lambda: plant.step(DT, c_cmd, tau_q, v_c), reset_plant, **bb)

        # ---- C from C (bench_core, closed loop)
        core = run_bench_core(exe, dump, args.steps, args.reps)

        # ---- C through ctypes, at numpy's state; and its outputs against numpy's there
        cc = CtypesController(lib, params, gains, DT)
        cc.set(ref, meas)

        def restart_c():
            cc.reset()
            cc.step()

        ct_ctrl = npref.bench(cc.step, restart_c, **bb)
        ctrl.reset()
        cc.reset()
        err = 0.0
        for _ in range(3):
            out = ctrl.step(ref, meas, DT)
            cc.step()
            err = max(err, rel_err(cp.view(cc.out.tau)[:params.n], out.tau),
                      rel_err(cp.view(cc.out.thrust)[:cc.nt], out.thrust),
                      rel_err(cp.view(cc.out.d_hat)[:params.n], out.d_hat))

        counts = None
        if args.callgrind:
            counts = callgrind_counts(exe, dump)

    # ---- report
    us = 1e6
    c_ctrl_med, c_ctrl_min = core["uvms_ctrl_step"][0] / 1e3, core["uvms_ctrl_step"][1] / 1e3
    c_plant_med, c_plant_min = core["uvms_plant_step"][0] / 1e3, core["uvms_plant_step"][1] / 1e3
    rows = [
        ("numpy DOBController.step", np_ctrl["median"] * us, np_ctrl["min"] * us, None),
        ("C uvms_ctrl_step (bench_core, from C)", c_ctrl_med, c_ctrl_min, (np_ctrl, c_ctrl_med, c_ctrl_min)),
        ("C uvms_ctrl_step (ctypes, reference)", ct_ctrl["median"] * us, ct_ctrl["min"] * us,
         (np_ctrl, ct_ctrl["median"] * us, ct_ctrl["min"] * us)),
        ("numpy Plant.step (RK4 10 ms)", np_plant["median"] * us, np_plant["min"] * us, None),
        ("C uvms_plant_step (bench_core, from C)", c_plant_med, c_plant_min, (np_plant, c_plant_med, c_plant_min)),
    ]
    print(f"C core vs numpy reference, model: {params.vehicle.name} + {params.arm.name} "
          f"(n = {params.n}, {params.vehicle.n_thrusters} thrusters), DOB law, default Gains, h = dt = "
          f"{DT * 1000:.0f} ms")
    print()
    for line in npref.machine_info():
        print(line)
    print(f"compiler   {' '.join(cp.CFLAGS)}")
    print(f"method     numpy/ctypes: {args.batches} batches of ~{args.batch_ms:.0f} ms (median/min of the batch "
          f"means); C: {args.reps} bench_core runs x {args.steps} closed-loop steps, every call timed "
          "(median of the runs' medians, min of all calls)")
    print()
    w = max(len(r[0]) for r in rows)
    head = f"{'call':{w}s}  {'median us':>10s}  {'min us':>9s}  {'numpy/C median':>14s}  {'numpy/C min':>11s}"
    print(head)
    print("-" * len(head))
    for name, med, mn, ratio in rows:
        rm = rn = ""
        if ratio:
            npr, cmed, cmin = ratio
            rm, rn = f"{npr['median'] * us / cmed:13.0f}x", f"{npr['min'] * us / cmin:10.0f}x"
        print(f"{name:{w}s}  {med:10.2f}  {mn:9.2f}  {rm:>14s}  {rn:>11s}")
    print()
    print("bench_core per-run medians (us): ctrl " +
          ", ".join(f"{x / 1e3:.2f}" for x in core["uvms_ctrl_step"][2]) + "; plant " +
          ", ".join(f"{x / 1e3:.2f}" for x in core["uvms_plant_step"][2]))
    print(f"C (ctypes) vs numpy outputs at the benchmark state (tau, thrust, d_hat; 3 steps): max error "
          f"{err:.1e} relative to max(1, |x|)")
    if args.callgrind:
        if counts is None:
            print("callgrind: valgrind not found, skipped")
        else:
            print(f"callgrind: uvms_ctrl_step {counts['uvms_ctrl_step']:,.0f} instructions/step, "
                  f"uvms_plant_step {counts['uvms_plant_step']:,.0f} instructions/step (bench_core closed loop)")
    print()
    ratio = np_ctrl["median"] * us / c_ctrl_med
    goals = [
        (c_ctrl_med < GOAL_US, f"C controller step < {GOAL_US:g} us (from C, median): {c_ctrl_med:.2f} us "
                               f"(min {c_ctrl_min:.2f} us)"),
        (ratio >= GOAL_RATIO, f"numpy / C controller step >= {GOAL_RATIO:g}x (medians): {ratio:.0f}x "
                              f"(mins: {np_ctrl['min'] * us / c_ctrl_min:.0f}x)"),
    ]
    for ok, text in goals:
        print(f"{'PASS' if ok else 'FAIL'}  {text}")
    print(f"\nbenchmark wall time {time.perf_counter() - t_start:.1f} s")
    return 0 if all(ok for ok, _ in goals) else 1


if __name__ == "__main__":
    sys.exit(main())
