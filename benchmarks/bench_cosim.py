"""Real-time factor of the closed-loop co-simulation of the native FMUs, and the controller's doStep
through fmpy against the numpy controller step, measured side by side in one run.

Scenario: exp1_heading (60 s: heading 0 -> 90 deg, wrist on a sine, 0.1 m/s current) with the
communication step, the plant's RK4 step and the controller's internal step all 1 ms (60,000
communication steps), controller dob with the tuned gains. Goal: the closed loop at least 100x
faster than real time (60 s simulated in <= 0.6 s of wall time).

Measured:
1. the masters of `uvms cosim` (uvms_fmu.cosim.run; fmpy's FMU2Slave/FMU3Slave instances, per step
   3 doSteps + 3 getReal + 2 setReal): master="native" makes these calls from C
   (uvms_fmu/native/cosim_loop.c), master="python" from Python through direct ctypes calls; FMI 2
   and FMI 3, without the post-run d_true (truth=False): wall time of the loop, RTF = 60 s / wall;
2. fmpy's container FMU (uvms_fmu.fmu.container: fmpy.container_fmu holding the three FMUs,
   connected natively, Jacobi), FMI 2 and FMI 3: (a) one doStep(0, 60 s) from Python (60,000
   fixed steps inside the container), (b) one doStep of 1 ms per communication step from Python
   through fmpy's FMU2Slave/FMU3Slave.doStep;
3. per communication step, where the time goes: each FMU's doStep alone (direct ctypes call, the
   FMU's own compute + the wrapper's checks), and each master's share (1. minus the three);
4. the controller alone: fmpy's FMU2Slave.setReal + doStep + getReal (and FMU3Slave
   setFloat64 + doStep + getFloat64) per step, the same through direct ctypes calls, against the
   numpy DOBController.step (the reference) at the same state; ratios.

Run:  .venv/bin/python benchmarks/bench_cosim.py [--duration 60] [--repeat 5] [--quick]
(FMUs: build/fmus, built if missing.) About 1-2 minutes on the development machine. Times
depend on the load (printed in the header); each closed-loop figure is the best of --repeat runs.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from dataclasses import replace
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[0]))

import numpy as np  # noqa: E402

from uvms_fmu.fmu.slave import RawCalls  # noqa: E402
from uvms_fmu.scenario import load_scenario  # noqa: E402

GOAL_RTF = 100.0
STEP = 0.001

_spec = importlib.util.spec_from_file_location("bench_numpy_reference", HERE / "bench_numpy_reference.py")
_ref = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_ref)
bench, machine_info = _ref.bench, _ref.machine_info


def scenario(duration: float):
    sc = load_scenario("exp1_heading")
    return replace(sc, dt=STEP, dt_plant=STEP, h=STEP, duration=duration)


def cpu_steal():
    """(steal, total) jiffies of all CPUs from /proc/stat (the time the hypervisor ran something
    else on our virtual CPUs), or None off Linux."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return (v[7] if len(v) > 7 else 0), sum(v[:8])


def us(x: float) -> str:
    return f"{x * 1e6:9.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated time (s), default 60")
    ap.add_argument("--repeat", type=int, default=5, help="runs per closed-loop figure (best kept)")
    ap.add_argument("--fmus", type=Path, default=None, help="folder of `uvms build` (default build/fmus)")
    ap.add_argument("--quick", action="store_true", help="10 s simulated, 1 repeat, short micro-benchmarks")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration, args.repeat = 10.0, 1
    batches, batch_s = (10, 0.02) if args.quick else (20, 0.05)
    t_start = time.perf_counter()

    import fmpy

    from uvms_fmu import cosim
    from uvms_fmu.controllers import Allocator, Measurement, Reference, make_controller
    from uvms_fmu.fmu.container import write_container
    from uvms_fmu.fmu.slave import Slave
    from uvms_fmu.nominal import NominalModel
    from uvms_fmu.simulate import build_params
    from uvms_fmu.tuning import load_tuned

    sc = scenario(args.duration)
    gains = sc.make_gains(overrides=load_tuned("dob"))
    n_steps = int(round(sc.duration / sc.dt))
    print(f"closed-loop co-simulation benchmark (uvms_fmu.cosim), scenario {sc.name}: {sc.duration:g} s at "
          f"dt = dt_plant = h = {STEP * 1e3:g} ms ({n_steps} communication steps), controller dob (tuned)")
    print()
    for line in machine_info():
        print(line)
    print(f"fmpy       {fmpy.__version__}")
    print(f"goal       RTF >= {GOAL_RTF:g} (simulated time / wall time)")
    print()
    for v in (2, 3):
        cosim.ensure_fmus(sc.vehicle.source, sc.arm.source, v, args.fmus)

    # ------------------------------------------------------------ 1. the masters of uvms cosim
    rows = []
    master = {}  # (master, v) -> best timing
    native_runs = []  # every native-master loop time (s), both FMI versions
    steal0 = cpu_steal()
    for kind, label in (("native", "native master (C loop, fmpy instances)"),
                        ("python", "Python master (fmpy, ctypes)")):
        for v in (2, 3):
            best = None
            for _ in range(args.repeat):
                r = cosim.run(sc, "dob", gains=gains, fmi=v, fmu_dir=args.fmus, truth=False,
                              build_missing=False, master=kind)
                if not r.meta["master"].startswith(kind):
                    raise RuntimeError(f"asked for the {kind} master, ran: {r.meta['master']}")
                tm = r.meta["timing"]
                if kind == "native":
                    native_runs.append(tm["loop_s"])
                if best is None or tm["loop_s"] < best["loop_s"]:
                    best = tm
            master[(kind, v)] = best
            err = float(np.max(np.abs(r.e[-1, 3:6])))
            rows.append((f"{label}, FMI {v}", best["loop_s"], f"setup {best['setup_s']:.2f} s, "
                         f"final |angle error| {np.degrees(err):.2f} deg"))

    steal1 = cpu_steal()

    # ------------------------------------------------------------ 2. container FMU
    container = {}
    for v in (2, 3):
        path = write_container(HERE.parent / "build" / "container" / f"uvms_closed_loop_fmi{v}.fmu", sc, "dob",
                               gains, fmi=v, fmu_dir=args.fmus)
        for mode in ("one doStep", "doStep per 1 ms"):
            best = None
            for _ in range(args.repeat):
                s = Slave(str(path), name="container")
                try:
                    s.initialize()
                    t0 = time.perf_counter()
                    if mode == "one doStep":
                        s.fmu.doStep(0.0, n_steps * STEP)
                    else:
                        step = s.fmu.doStep
                        for k in range(n_steps):
                            step(k * STEP, STEP)
                    wall = time.perf_counter() - t0
                    e = s.vector("controller.e")
                finally:
                    s.free()
                best = wall if best is None else min(best, wall)
            container[(v, mode)] = best
            rows.append((f"container FMU, FMI {v}, {mode}", best,
                         f"final |angle error| {np.degrees(np.max(np.abs(e[3:6]))):.2f} deg (Jacobi)"))

    print("closed loop                                    wall s      RTF   us/step   notes")
    print("-" * 110)
    for name, wall, note in rows:
        print(f"{name:44s} {wall:8.3f} {sc.duration / wall:8.1f} {wall / n_steps * 1e6:9.2f}   {note}")
    print()

    # ------------------------------------------------------------ 3. per-FMU doStep
    values = cosim.scenario_parameters(sc, "dob", gains)
    paths = {v: cosim.fmu_paths(v, args.fmus) for v in (2, 3)}
    print("one communication step (1 ms), direct ctypes doStep     median us    p90 us    min us")
    print("-" * 92)
    parts = {}
    for v in (2, 3):
        slaves = {m: Slave(str(paths[v][m]), name=m) for m in cosim.MODELS}
        try:
            for m, s in slaves.items():
                s.initialize(values[m])
            ctrl, plant, plan = slaves["UVMSController"], slaves["UVMSPlant"], slaves["UVMSPlanner"]
            for a, b in (("xi_d", "xi_d"), ("xidot_d", "xidot_d"), ("xiddot_d", "xiddot_d")):
                ctrl.set_vector(a, plan.vector(b))
            for name in ("eta", "nu", "q", "qdot"):
                ctrl.set_vector(name, plant.vector(name))
            ctrl.step(0.0, STEP)
            plant.set_vector("esc", ctrl.vector("esc"))
            plant.set_vector("tau_q", ctrl.vector("tau_q"))
            total = 0.0
            for m in ("UVMSController", "UVMSPlant", "UVMSPlanner"):
                raw = RawCalls(slaves[m])
                clock = [slaves[m].time]
                if v == 2:
                    def fn(raw=raw, clock=clock):
                        raw._step(raw.c, clock[0], STEP, 1)
                        clock[0] += STEP
                else:
                    args3 = raw._fp + [raw._lp]

                    def fn(raw=raw, clock=clock, a3=args3):
                        raw._step(raw.c, clock[0], STEP, True, *a3)
                        clock[0] += STEP
                b = bench(fn, batches=batches, batch_s=batch_s)
                if slaves[m].errors():
                    raise RuntimeError(slaves[m].errors())
                parts[(v, m)] = b["median"]
                total += b["median"]
                print(f"FMI {v} {m}.doStep{'':26s} {us(b['median'])} {us(b['p90'])} {us(b['min'])}")
            print(f"FMI {v} sum of the three doSteps{'':21s} {us(total)}")
            loop = master[("python", v)]["loop_s"] / n_steps
            print(f"FMI {v} Python master per step (from 1.){'':15s} {us(loop)}   "
                  f"-> master overhead {us(loop - total).strip()} us/step ({(loop - total) / loop * 100:.0f} %)")
            loop = master[("native", v)]["loop_s"] / n_steps
            print(f"FMI {v} native master per step (from 1.){'':15s} {us(loop)}   "
                  f"(the doSteps above include a ctypes call each, the C loop's do not)")
        finally:
            for s in slaves.values():
                s.free()
    print()

    # ------------------------------------------------------------ 4. the controller: fmpy vs numpy
    params, nominal_params = build_params(sc)
    n, m = params.n, params.n_joints
    eta = np.array([0.3, -0.2, 1.0, 0.02, -0.03, np.radians(20.0)])
    nu = np.array([0.05, -0.02, 0.01, 0.01, -0.02, 0.03])
    q = params.arm.home.copy()
    qd = np.array([0.05, -0.05, 0.02, 0.2])[:m]
    xi = np.concatenate((eta, q))
    xi_d = xi + np.r_[0.05, 0.05, 0.0, 0.0, 0.0, 0.1, np.zeros(m - 1), 0.2]
    ref = Reference(xi_d, np.full(n, 0.01), np.zeros(n))
    meas = Measurement(eta, nu, q, qd)
    np_ctrl = make_controller("dob", NominalModel(nominal_params), gains, Allocator(nominal_params.vehicle), STEP)
    np_ctrl.step(ref, meas, STEP)
    b_np = bench(lambda: np_ctrl.step(ref, meas, STEP), batches=batches, batch_s=batch_s)
    inputs = np.concatenate((ref.xi_d, ref.xidot_d, ref.xiddot_d, eta, nu, q, qd)).tolist()
    res = [("numpy DOBController.step (reference)", b_np)]
    for v in (2, 3):
        s = Slave(str(paths[v]["UVMSController"]), name="controller")
        try:
            s.initialize(values["UVMSController"])
            in_vrs = [s.vr(x) for p in ("xi_d", "xidot_d", "xiddot_d", "eta", "nu", "q", "qdot") for x in s.names(p)]
            out_vrs = [s.vr(x) for p in ("esc", "tau_q") for x in s.names(p)]
            f = s.fmu
            clock = [0.0]
            if v == 2:
                def fmpy_step(f=f, clock=clock):
                    f.setReal(in_vrs, inputs)
                    f.doStep(clock[0], STEP)
                    clock[0] += STEP
                    return f.getReal(out_vrs)
            else:
                def fmpy_step(f=f, clock=clock):
                    f.setFloat64(in_vrs, inputs)
                    f.doStep(clock[0], STEP)
                    clock[0] += STEP
                    return f.getFloat64(out_vrs)
            res.append((f"FMU{v}Slave set + doStep + get (fmpy API)", bench(fmpy_step, batches=batches, batch_s=batch_s)))
            raw = RawCalls(s)
            iv, ia, inn = raw.vrs([x for p in ("xi_d", "xidot_d", "xiddot_d", "eta", "nu", "q", "qdot") for x in s.names(p)])
            ov, oa, on = raw.vrs([x for p in ("esc", "tau_q") for x in s.names(p)])
            ibuf, obuf = np.array(inputs), np.zeros(on)
            ip, op = ibuf.ctypes.data, obuf.ctypes.data
            if v == 2:
                def raw_step(raw=raw, clock=clock):
                    raw._set(raw.c, ia, inn, ip)
                    raw._step(raw.c, clock[0], STEP, 1)
                    clock[0] += STEP
                    raw._get(raw.c, oa, on, op)
            else:
                a3 = raw._fp + [raw._lp]

                def raw_step(raw=raw, clock=clock, a3=a3):
                    raw._set(raw.c, ia, inn, ip, inn)
                    raw._step(raw.c, clock[0], STEP, True, *a3)
                    clock[0] += STEP
                    raw._get(raw.c, oa, on, op, on)
            res.append((f"FMI {v} set + doStep + get (direct ctypes)", bench(raw_step, batches=batches, batch_s=batch_s)))
            if s.errors():
                raise RuntimeError(s.errors())
        finally:
            s.free()
    print("the controller, one step (same state)                  median us    p90 us    min us   numpy / this")
    print("-" * 104)
    for name, b in res:
        print(f"{name:52s} {us(b['median'])} {us(b['p90'])} {us(b['min'])}   {b_np['median'] / b['median']:9.1f}x")
    print()

    # ------------------------------------------------------------ verdict
    best_native = min(master[("native", v)]["loop_s"] for v in (2, 3))
    best_master = min(master[("python", v)]["loop_s"] for v in (2, 3))
    best_cont = min(container.values())
    rtf_n, rtf_m, rtf_c = sc.duration / best_native, sc.duration / best_master, sc.duration / best_cont
    for what, rtf in (("uvms cosim, native master (best of FMI 2 / 3)", rtf_n),
                      ("uvms cosim, Python master (best of FMI 2 / 3)", rtf_m), ("container FMU (best)", rtf_c)):
        verdict = "PASS" if rtf >= GOAL_RTF else "FAIL"
        print(f"{verdict}  {what}: RTF {rtf:.1f} vs goal {GOAL_RTF:g} "
              f"({rtf / GOAL_RTF:.2f} of the goal; {GOAL_RTF / rtf:.1f}x too slow)" if rtf < GOAL_RTF else
              f"{verdict}  {what}: RTF {rtf:.1f} vs goal {GOAL_RTF:g}")
    rtfs = sorted(sc.duration / t for t in native_runs)
    print(f"      native master, all {len(rtfs)} runs (FMI 2 and 3): RTF min {rtfs[0]:.1f}, median "
          f"{float(np.median(rtfs)):.1f}, max {rtfs[-1]:.1f}; {sum(r >= GOAL_RTF for r in rtfs)} of {len(rtfs)} "
          f"at or above the goal; CPU steal during the masters' runs "
          f"{'n/a' if steal0 is None or steal1 is None else f'{100 * (steal1[0] - steal0[0]) / max(1, steal1[1] - steal0[1]):.1f} %'}")
    from_py = min(sum(parts[(v, mm)] for mm in cosim.MODELS) for v in (2, 3))
    print(f"budget at the goal: {STEP / GOAL_RTF * 1e6:.1f} us per 1 ms step; the native master's whole step "
          f"(three doSteps, three gets, two sets, from C) takes {best_native / n_steps * 1e6:.1f} us; the three "
          f"doSteps called from Python take {from_py * 1e6:.1f} us (each with its ctypes call)")
    print(f"benchmark wall time {time.perf_counter() - t_start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
