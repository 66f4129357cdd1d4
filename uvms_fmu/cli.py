"""The `uvms` command.

    uvms scenarios                               list the shipped scenarios
    uvms simulate SCENARIO --controller NAME     one run: table, CSV, report folder
    uvms compare SCENARIO [--controllers a,b]    all controllers on one scenario
                 [--backend numpy|fmu]           (simulate, compare: the numpy reference, default,
                                                 or the native FMUs co-simulated by fmpy)
    uvms cosim SCENARIO --controller NAME        one run co-simulated on the native FMUs
    uvms build [--ssp FILE]                      the native FMUs (and an SSP of the closed loop)
    uvms ssp [SCENARIO] [--out FILE]             the SSP of planner, controller and plant (FMI 2)
    uvms demo                                    the paper's two experiments, all controllers
    uvms tune-grid                               the fair tuning protocol (writes tuned_gains.toml)
    uvms gateway --config FILE                   the bus gateway (gateway/cli.py, docs/gateway.md)
    uvms replay RECORDING                        re-run the FMU on a gateway recording, compare commands
    uvms campaign SPEC [--workers N]             a robustness campaign on Dask (docs/campaigns.md)
    uvms campaign-report SPEC                    its report: distributions, success rates, paired tests
    uvms tune                                    gain tuning with scipy.optimize (same procedure for all)
    uvms hil run SCENARIO                        the HIL bench and the gateway end to end (docs/hil.md)

User errors (bad files, unknown names, impossible states) print one line and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
from pathlib import Path

from .errors import UVMSError

DEMO_SCENARIOS = ("exp1_heading", "exp2_end_effector")
# Modules with a ``register(subparsers) -> {command: handler(args) -> exit status}`` function.
PLUGINS: tuple[str, ...] = ("uvms_fmu.campaign_cli", "gateway.cli", "hil.cli")


def _controllers(arg: str | None) -> list[str]:
    from .controllers import CONTROLLERS

    names = list(CONTROLLERS) if not arg else [c.strip() for c in arg.split(",") if c.strip()]
    for c in names:
        if c not in CONTROLLERS:
            raise UVMSError(f"controller '{c}': expected one of {sorted(CONTROLLERS)}")
    return names


def _run_all(scenario: str, controllers: list[str], out: Path, duration: float | None,
             tuned: bool, backend: str = "numpy", fmi: int = 2, fmus: Path | None = None,
             truth: bool = True) -> list:
    from . import metrics
    from .report import write_report
    from .scenario import load_scenario
    from .simulate import run
    from .tuning import load_tuned

    sc = load_scenario(scenario)
    out.mkdir(parents=True, exist_ok=True)
    runs = []
    for c in controllers:
        t0 = time.perf_counter()
        gains = sc.make_gains(overrides=load_tuned(c) if tuned else None)
        if backend == "fmu":
            from .cosim import run as cosim_run

            r = cosim_run(sc, c, gains=gains, duration=duration, fmi=fmi, fmu_dir=fmus, truth=truth,
                          progress=print)
        elif backend == "numpy":
            r = run(sc, c, gains=gains, duration=duration)
        else:
            raise UVMSError(f"--backend: expected numpy or fmu, got {backend!r}")
        r.to_csv(out / f"{sc.name}_{c}.csv")
        how = (f" (FMI {fmi} FMUs, {r.meta['master'].split(':')[0]} master, loop {r.meta['timing']['loop_s']:.2f} s)"
               if backend == "fmu" else "")
        print(f"  {sc.name}: {c:12s} done in {time.perf_counter() - t0:5.1f} s{how}", flush=True)
        runs.append(r)
    metrics.write_summary_csv(runs, out / f"{sc.name}_metrics.csv")
    write_report(runs, out, title=f"{sc.name}: {sc.description}")
    print()
    print(metrics.table(runs))
    print(f"\nresults and report: {out}/")
    return runs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="uvms", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("scenarios", help="list the shipped scenarios")
    def backend_options(p, default="numpy"):
        if default == "numpy":
            p.add_argument("--backend", choices=("numpy", "fmu"), default="numpy",
                           help="numpy reference (default) or the native FMUs co-simulated by fmpy")
        p.add_argument("--fmi", choices=("2", "3"), default="2", help="FMU backend: FMI version")
        p.add_argument("--fmus", type=Path, default=None,
                       help="FMU backend: folder of `uvms build` (default build/fmus; built if missing)")
        p.add_argument("--no-truth", action="store_true",
                       help="FMU backend: skip the true disturbance d_true (logged as nan)")

    p = sub.add_parser("simulate", help="run one scenario with one controller")
    p.add_argument("scenario")
    p.add_argument("--controller", "-c", required=True)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--duration", type=float, default=None, help="override the scenario's duration (s)")
    p.add_argument("--untuned", action="store_true", help="ignore tuned_gains.toml")
    backend_options(p)
    p = sub.add_parser("compare", help="run one scenario with every controller")
    p.add_argument("scenario")
    p.add_argument("--controllers", default=None, help="comma-separated (default: all)")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--untuned", action="store_true")
    backend_options(p)
    p = sub.add_parser("cosim", help="run one scenario with one controller on the native FMUs (fmpy master)")
    p.add_argument("scenario")
    p.add_argument("--controller", "-c", required=True)
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--duration", type=float, default=None, help="override the scenario's duration (s)")
    p.add_argument("--untuned", action="store_true", help="ignore tuned_gains.toml")
    backend_options(p, default="fmu")
    p = sub.add_parser("demo", help="the paper's two experiments with every controller")
    p.add_argument("--out", type=Path, default=Path("reports/demo"))
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--backend", choices=("fmu", "numpy"), default="fmu",
                   help="the native FMUs co-simulated (default; built if missing) or the numpy reference "
                        "(the same runs to ~1e-12, about 100x slower)")
    backend_options(p, default="fmu")
    p = sub.add_parser("tune-grid", help="the fair tuning protocol on the calm scenarios")
    p.add_argument("--controllers", default=None)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--grid", default=None, help="comma-separated bandwidths in rad/s (default: tuning.GRID)")
    p.add_argument("--write", action="store_true", help="write uvms_fmu/scenarios/tuned_gains.toml")
    p = sub.add_parser("build", help="generate, compile and zip the native FMUs")
    p.add_argument("--fmi", choices=("2", "3", "both"), default="both", help="FMI version(s)")
    p.add_argument("--vehicle", default="bluerov2_heavy", help="vehicle preset (name or TOML file)")
    p.add_argument("--arm", default="alpha5", help="arm preset (name or TOML file)")
    p.add_argument("--out", type=Path, default=Path("build/fmus"))
    p.add_argument("--ssp", type=Path, default=None, metavar="FILE",
                   help="also write the SSP of the closed loop (FMI 2 FMUs) to FILE")
    p = sub.add_parser("ssp", help="write the SSP (planner, controller, plant; FMI 2) of a scenario")
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario whose parameters go into the SSP's parameter set (default: none, "
                        "the FMUs' start values: station keeping at the origin)")
    p.add_argument("--controller", "-c", default="dob")
    p.add_argument("--untuned", action="store_true", help="ignore tuned_gains.toml")
    p.add_argument("--step", type=float, default=None, help="communication step in the SSD (s)")
    p.add_argument("--fmus", type=Path, default=None, help="folder of `uvms build` (default build/fmus)")
    p.add_argument("--out", type=Path, default=None, help="the .ssp file (default build/ssp/<name>.ssp)")
    handlers = {}
    for module in PLUGINS:  # subcommands that live with their feature: register(sub) -> {name: run(args)}
        handlers.update(importlib.import_module(module).register(sub))
    args = ap.parse_args(argv)
    try:
        if args.cmd in handlers:
            rc = handlers[args.cmd](args)
            return int(rc or 0)
        elif args.cmd == "scenarios":
            from .scenario import list_scenarios, load_scenario

            for name in list_scenarios():
                print(f"{name:24s} {load_scenario(name).description}")
        elif args.cmd in ("simulate", "cosim"):
            c = _controllers(args.controller)
            backend = "fmu" if args.cmd == "cosim" else args.backend
            tag = "_fmu" if backend == "fmu" else ""
            out = args.out or Path("results") / f"{Path(args.scenario).stem}_{c[0]}{tag}"
            _run_all(args.scenario, c, out, args.duration, not args.untuned, backend, int(args.fmi),
                     args.fmus, not args.no_truth)
        elif args.cmd == "compare":
            tag = "_fmu" if args.backend == "fmu" else ""
            out = args.out or Path("results") / f"{Path(args.scenario).stem}{tag}"
            _run_all(args.scenario, _controllers(args.controllers), out, args.duration, not args.untuned,
                     args.backend, int(args.fmi), args.fmus, not args.no_truth)
        elif args.cmd == "demo":
            from .claims import report

            runs = {}
            for s in DEMO_SCENARIOS + ("exp1_heading_calm",):
                print(f"== {s}")
                runs[s] = _run_all(s, _controllers(None), args.out / s, args.duration, True, args.backend,
                                   int(args.fmi), args.fmus, not args.no_truth)
            claims = args.out / "claims.md"
            claims.write_text(report(runs["exp1_heading"], runs["exp2_end_effector"],
                                     runs["exp1_heading_calm"]))
            print(f"the paper's claims, measured: {claims}")
        elif args.cmd == "tune-grid":
            from .tuning import GRID, tune, write_tuned

            try:
                grid = tuple(float(w) for w in args.grid.split(",")) if args.grid else GRID
            except ValueError:
                raise UVMSError(f"--grid: expected comma-separated numbers, got {args.grid!r}") from None
            tuned = tune(_controllers(args.controllers), grid=grid, duration=args.duration)
            for c, v in tuned.items():
                print(f"{c:12s} w = {v['w']} rad/s, cost {v['cost']:.4g}")
            if args.write:
                print(f"wrote {write_tuned(tuned, note=f'grid {grid} rad/s')}")
        elif args.cmd == "build":
            from .fmu.build import build

            for f in build(args.fmi, args.vehicle, args.arm, args.out):
                print(f"FMI {f.fmi_version}: {f.path}")
            if args.ssp is not None:
                from .fmu.ssp import write_ssp

                if args.fmi == "3":
                    build("2", args.vehicle, args.arm, args.out)
                print(f"SSP: {write_ssp(args.ssp, fmu_dir=args.out, vehicle=args.vehicle, arm=args.arm)}")
        elif args.cmd == "ssp":
            from .fmu.ssp import write_ssp

            sc = gains = None
            if args.scenario is not None:
                from .scenario import load_scenario
                from .tuning import load_tuned

                sc = load_scenario(args.scenario)
                gains = sc.make_gains(overrides=None if args.untuned else load_tuned(args.controller))
            _controllers(args.controller)
            name = sc.name if sc is not None else "uvms_station_keeping"
            out = args.out or Path("build/ssp") / f"{name}.ssp"
            path = write_ssp(out, sc, args.controller, gains, fmu_dir=args.fmus, step=args.step)
            print(f"SSP: {path}")
    except UVMSError as exc:

        print(f"uvms: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
