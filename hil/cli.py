"""`uvms hil ...`: the HIL bench commands (a uvms_fmu.cli plugin: register(sub) -> handlers).

    uvms hil run SCENARIO [--bench FILE] [--out DIR] [--duration S] [--controller dob]
                 [--fault KIND:T[:key=value,...]] [--no-cosim] [--untuned]
        bench and gateway as two processes on udp_multicast in a private network namespace,
        recordings of both, the report with co-simulation and HIL side by side (docs/hil.md)
    uvms hil bench --config FILE [--out DIR] [--duration S]
        the vehicle simulator alone, for a gateway that runs elsewhere (vcan0, a real gateway)
    uvms hil gateway-config SCENARIO [--bench FILE] [--port N] [--out FILE]
        the gateway configuration the runner would generate for SCENARIO (for a real gateway)
"""

from __future__ import annotations

from pathlib import Path

from uvms_fmu.errors import UVMSError


def parse_fault(text: str) -> dict:
    """'esc_dead:5:esc=2' -> {'kind': 'esc_dead', 't': 5.0, 'esc': 2} (values: int, float or string)."""
    parts = text.split(":", 2)
    if len(parts) < 2:
        raise UVMSError(f"--fault: expected KIND:T[:key=value,...], got {text!r}")
    try:
        f = {"kind": parts[0], "t": float(parts[1])}
    except ValueError:
        raise UVMSError(f"--fault {text!r}: field 't': expected a number, got {parts[1]!r}") from None
    if len(parts) == 3 and parts[2]:
        for kv in parts[2].split(","):
            if "=" not in kv:
                raise UVMSError(f"--fault {text!r}: expected key=value, got {kv!r}")
            k, v = kv.split("=", 1)
            for conv in (int, float):
                try:
                    f[k] = conv(v)
                    break
                except ValueError:
                    continue
            else:
                f[k] = v
    return f


def register(sub) -> dict:
    p = sub.add_parser("hil", help="the HIL bench: plant behind emulated ESCs / autopilot (docs/hil.md)")
    hs = p.add_subparsers(dest="hil_cmd", required=True)
    r = hs.add_parser("run", help="run a scenario end to end: bench + gateway in a private network namespace")
    r.add_argument("scenario", help="scenario name or file (hold or end-effector goal scenarios)")
    r.add_argument("--bench", type=Path, default=None, help="bench TOML (default hil/bench_udp.toml)")
    r.add_argument("--out", type=Path, default=None, help="run directory (default runs/hil_<scenario>)")
    r.add_argument("--duration", type=float, default=None, help="seconds of bench time (default the scenario's)")
    r.add_argument("--controller", "-c", default="dob")
    r.add_argument("--fault", action="append", default=[], metavar="KIND:T[:k=v,...]",
                   help="extra fault, e.g. esc_dead:5:esc=2 or gateway_kill:8:restart_after=2 (repeatable)")
    r.add_argument("--no-cosim", action="store_true", help="skip the co-simulation (report of the HIL run only)")
    r.add_argument("--untuned", action="store_true", help="ignore tuned_gains.toml")
    b = hs.add_parser("bench", help="the vehicle simulator process alone")
    b.add_argument("--config", required=True, type=Path)
    b.add_argument("--out", type=Path, default=None)
    b.add_argument("--duration", type=float, default=None)
    g = hs.add_parser("gateway-config", help="write the gateway configuration for a scenario on the bench")
    g.add_argument("scenario")
    g.add_argument("--bench", type=Path, default=None)
    g.add_argument("--port", type=int, default=14550, help="MAVLink UDP port the gateway listens on")
    g.add_argument("--controller", "-c", default="dob")
    g.add_argument("--untuned", action="store_true")
    g.add_argument("--out", type=Path, default=None, help="TOML file (default: print it)")
    return {"hil": _handle}


def _handle(args) -> int:
    from . import runner

    bench_file = args.bench if getattr(args, "bench", None) is not None else runner.DEFAULT_BENCH
    if args.hil_cmd == "run":
        faults = [parse_fault(f) for f in args.fault]
        out = args.out or Path("runs") / f"hil_{Path(args.scenario).stem}"
        res = runner.run(args.scenario, out, bench_file, args.controller, args.duration, faults,
                         cosim=not args.no_cosim, tuned=not args.untuned)
        h = res["hil"]
        print(f"uvms hil run: {res['scenario']} / {res['controller']}: {out}")
        for name, key in (("HIL", "hil"), ("co-simulation", "cosim")):
            if key in res:
                s, x = res[key], res[key + "_extra"]
                ee = "" if s.get("ee_final") is None else f", ee final {s['ee_final']:.4f} m, ee RMS {s['ee_rms']:.4f} m"
                print(f"  {name:14s} position error max {x['pos_err_max']:.4f} m, final {x['pos_err_final']:.4f} m{ee}")
        print(f"  report: {out / 'report' / 'report.md'}" if "report" in res else "")
        return 0 if res["status"]["bench_rc"] == 0 else 1
    if args.hil_cmd == "bench":
        from .bench import main as bench_main

        argv = ["--config", str(args.config)] + (["--out", str(args.out)] if args.out else []) + \
            (["--duration", str(args.duration)] if args.duration is not None else [])
        return bench_main(argv)
    if args.hil_cmd == "gateway-config":
        from uvms_fmu.scenario import load_scenario

        from .config import load_bench_config
        from .gwconfig import gateway_config, to_toml

        sc = load_scenario(args.scenario)
        gains = runner.scenario_gains(sc, args.controller, not args.untuned)
        text = to_toml(gateway_config(sc, args.controller, load_bench_config(bench_file), args.port, gains),
                       header=f"gateway configuration for scenario {sc.name} on the bench {bench_file}")
        if args.out:
            Path(args.out).write_text(text)
            print(f"uvms hil gateway-config: {args.out}")
        else:
            print(text, end="")
        return 0
    return 2
