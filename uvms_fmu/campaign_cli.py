"""`uvms campaign`, `uvms campaign-report` and `uvms tune` (a uvms_fmu.cli plugin).

    uvms campaign SPEC [--workers N | --scheduler tcp://HOST:PORT | --serial] [--out DIR] [--limit N]
    uvms campaign-report SPEC [--out DIR] [--into FILE.md] [--img DIR]
    uvms tune [--controllers a,b] [--scenarios s1,s2] [--budget N] [--duration S] [--out DIR]

docs/campaigns.md is the reference.
"""

from __future__ import annotations

from pathlib import Path

from .errors import UVMSError


def register(sub) -> dict:
    p = sub.add_parser("campaign", help="Monte Carlo robustness campaign of co-simulations (on Dask)")
    p.add_argument("spec", type=Path, help="campaign SPEC (TOML), e.g. campaigns/paper_experiments.toml")
    p.add_argument("--out", type=Path, default=None,
                   help="results folder (default: results/ beside the SPEC): <name>.csv and <name>.samples.jsonl")
    p.add_argument("--workers", type=int, default=2, help="processes of the embedded Dask LocalCluster (default 2)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (tcp://host:port) instead of the embedded cluster")
    p.add_argument("--serial", action="store_true", help="no Dask: run the samples one by one in this process")
    p.add_argument("--limit", type=int, default=None, help="run at most N more runs, then stop (resumable)")
    p.add_argument("--fmus", type=Path, default=None, help="folder of `uvms build` (default build/fmus)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p = sub.add_parser("campaign-report", help="plots, success rates, worst and paired comparison of a campaign")
    p.add_argument("spec", type=Path)
    p.add_argument("--out", type=Path, default=None, help="results folder of the campaign (default: results/ beside the SPEC)")
    p.add_argument("--into", type=Path, default=None,
                   help="Markdown file whose campaign-report section is replaced (else printed)")
    p.add_argument("--img", type=Path, default=None, help="folder for the plots (default: beside --into, img/)")
    p = sub.add_parser("tune", help="gain tuning with scipy.optimize, the same procedure for every controller")
    p.add_argument("--controllers", default=None, help="comma-separated (default: all)")
    p.add_argument("--scenarios", default=None,
                   help="comma-separated scenarios (default: exp1_heading_calm,exp2_end_effector_calm)")
    p.add_argument("--budget", type=int, default=None, help="cost evaluations per controller (default 24)")
    p.add_argument("--duration", type=float, default=None, help="override the scenarios' duration (s)")
    p.add_argument("--out", type=Path, default=Path("build/tuned"),
                   help="folder of the parameter files <controller>.toml (default build/tuned)")
    p.add_argument("--fmus", type=Path, default=None, help="folder of `uvms build` (default build/fmus)")
    return {"campaign": _campaign, "campaign-report": _report, "tune": _tune}


def _campaign(args) -> int:
    from .campaign import execute, load_spec

    spec = load_spec(args.spec, out=args.out)
    if args.serial and args.scheduler:
        raise UVMSError("--serial and --scheduler: expected one of them, got both")
    n = spec.samples * len(spec.scenarios) * len(spec.controllers)
    where = ("serially" if args.serial else f"on the Dask scheduler {args.scheduler}" if args.scheduler
             else f"on a local Dask cluster of {args.workers} processes")
    print(f"campaign {spec.name}: {spec.samples} samples x {len(spec.scenarios)} scenarios x "
          f"{len(spec.controllers)} controllers = {n} co-simulations, {where}", flush=True)
    import signal

    def stop(signum, frame):  # SIGTERM (kill, a batch system) stops like Ctrl-C: the log is kept
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    st = execute(spec, workers=args.workers, scheduler=args.scheduler, serial=args.serial, limit=args.limit,
                 progress=not args.no_progress, fmu_dir=args.fmus)
    left = st.total - st.already_done - st.executed
    print(f"campaign {spec.name}: {st.already_done} runs were done before, {st.executed} run now "
          f"({st.failed_runs} failed), {left} left; {st.wall_s:.1f} s")
    if st.engine_errors:
        print(f"campaign {spec.name}: {st.engine_errors} runs could not be set up (not logged, redone next "
              f"time); the first: {st.first_engine_error}")
    print(f"table: {st.table}")
    if left:
        print(f"continue with: uvms campaign {args.spec}" + (f" --out {args.out}" if args.out else ""))
    return 1 if st.engine_errors else 0


def _report(args) -> int:
    from .campaign import load_spec
    from .campaign_report import write_report

    spec = load_spec(args.spec, out=args.out)
    text = write_report(spec, into=args.into, img_dir=args.img)
    if args.into is None:
        print(text)
    else:
        print(f"report: {args.into}")
    return 0


def _tune(args) -> int:
    from .cli import _controllers
    from .tune import BUDGET, SCENARIOS, tune, write_parameter_files

    scen = tuple(s.strip() for s in args.scenarios.split(",") if s.strip()) if args.scenarios else SCENARIOS
    res = tune(_controllers(args.controllers), scen, budget=args.budget or BUDGET, duration=args.duration,
               fmu_dir=args.fmus, progress=print)
    for c, r in res.items():
        print(f"{c:12s} cost {r.cost:.4g} after {r.evaluations} evaluations: {r.knobs}")
    for f in write_parameter_files(res, args.out, note=f"scenarios {','.join(scen)}"):
        print(f"wrote {f}")
    return 0
