"""`uvms gateway` and `uvms replay` (a plugin of uvms_fmu/cli.py: ``register(sub)``).

    uvms gateway --config FILE [--cycles N] [--quiet] [--record DIR [--record-format log|asc]]
                 [--status-interval S] [--log-level LEVEL]
    uvms replay RECORDING... [--fmu FILE]

`uvms gateway` configures the gateway, runs its loop until Ctrl-C / SIGTERM (or N cycles), then shuts
it down (zero thrust, FMU freed, buses closed). The status line goes to stdout, the log to stderr.
`uvms replay` re-runs the FMU on each recording and exits 1 if any command differs.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from uvms_fmu.errors import UVMSError

log = logging.getLogger("uvms.gateway")


def register(sub) -> dict:
    p = sub.add_parser("gateway", help="run the bus gateway (gateway/example.toml, docs/gateway.md)")
    p.add_argument("--config", required=True, type=Path, help="gateway TOML file")
    p.add_argument("--cycles", type=int, default=None, help="stop after this many cycles")
    p.add_argument("--quiet", action="store_true", help="no status line; log warnings and errors only")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="record every CAN frame and MAVLink message to DIR (overrides [recording])")
    p.add_argument("--record-format", choices=("log", "asc"), default=None,
                   help="CAN log format of --record (default: [recording].format or log)")
    p.add_argument("--status-interval", type=float, default=None, metavar="S",
                   help="status refresh in s (default 0.25 on a terminal, else a plain line every 10 s)")
    p.add_argument("--log-level", default=None, choices=("debug", "info", "warning", "error"),
                   help="log level (default info, warning with --quiet)")
    p = sub.add_parser("replay", help="re-run the FMU on gateway recordings and compare the commands")
    p.add_argument("recordings", nargs="+", type=Path, metavar="RECORDING", help="recording directories")
    p.add_argument("--fmu", type=Path, default=None,
                   help="replay on this FMU instead of the recorded one (its sha256 is not checked)")
    return {"gateway": run_gateway, "replay": run_replay}


def _setup_logging(level: str, status=None) -> logging.Handler:
    from .status import StatusAwareHandler

    handler = StatusAwareHandler(sys.stderr, status if status is not None and _same_tty() else None)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)-7s %(name)s: %(message)s"))
    root = logging.getLogger("uvms")
    root.addHandler(handler)
    root.setLevel(getattr(logging, level.upper()))
    return handler


def _same_tty() -> bool:
    try:
        return sys.stdout.isatty() and sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


def run_gateway(args) -> int:
    from .config import load_config
    from .loop import Gateway
    from .recording import Recorder
    from .status import OperatorView

    level = args.log_level or ("warning" if args.quiet else "info")
    cfg = load_config(args.config)
    if args.cycles is not None and args.cycles < 0:
        raise UVMSError(f"--cycles: expected a number >= 0, got {args.cycles}")
    rec_dir, rec_fmt = None, args.record_format or "log"
    if args.record is not None:
        rec_dir = args.record
    elif getattr(cfg, "recording", None) is not None:
        rec_dir, rec_fmt = cfg.recording.path, args.record_format or cfg.recording.format
    gw = Gateway(cfg)
    recorder = handler = None
    try:
        gw.configure()
        if rec_dir is not None:
            recorder = Recorder.for_gateway(rec_dir, rec_fmt, cfg, args.config)
        view = OperatorView(gw, sys.stdout, quiet=args.quiet, interval=args.status_interval, recorder=recorder)
        handler = _setup_logging(level, view.status)
        gw.recorder = view
        if recorder is not None:
            recorder.attach(gw)
        log.info("configured from %s: FMU %s, CAN %s %s, MAVLink %s, %g Hz%s", args.config, cfg.fmu.path,
                 cfg.can.interface, cfg.can.channel, ", ".join(cfg.mavlink.connections), cfg.rates.loop_hz,
                 f", recording to {rec_dir}" if rec_dir is not None else "")
        if not args.quiet:
            print(f"uvms gateway: configured from {args.config}; waiting for sensors and an arm command "
                  f"(Ctrl-C stops)", flush=True)
        previous = signal.getsignal(signal.SIGTERM)
        try:
            signal.signal(signal.SIGTERM, lambda *_: gw.stop())
        except ValueError:  # not the main thread
            previous = None
        try:
            gw.run(cycles=args.cycles)
        except KeyboardInterrupt:
            pass
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
            gw.shutdown()
            view.finish()
            log.info("shut down after %d cycles (%s)", gw.stats.get("cycles", 0),
                     ", ".join(f"{k} {v}" for k, v in gw.stats.items() if v and k != "cycles"))
    finally:
        if gw.lifecycle not in ("unconfigured", "finalized"):
            gw.shutdown()
        if recorder is not None:
            recorder.close()
            if recorder.failed:
                log.error("recording %s is incomplete: %s", rec_dir, recorder.failed)
        if handler is not None:
            logging.getLogger("uvms").removeHandler(handler)
    state = getattr(gw.state, "name", gw.state)
    if not args.quiet:
        print(f"uvms gateway: stopped, state {state}, {gw.stats.get('cycles', 0)} cycles"
              + (f", recorded {recorder.cycles} cycles to {rec_dir}" if recorder is not None else ""))
    return 0


def run_replay(args) -> int:
    from .replay import replay

    bad = 0
    for d in args.recordings:
        res = replay(d, fmu=args.fmu)
        print(res.summary(), flush=True)
        bad += not res.ok
    if len(args.recordings) > 1:
        print(f"{len(args.recordings) - bad} of {len(args.recordings)} recordings reproduced exactly")
    return 1 if bad else 0


def main(argv=None) -> int:
    """Stand-alone entry (``python -m gateway.cli gateway --config ...``)."""
    ap = argparse.ArgumentParser(prog="uvms")
    handlers = register(ap.add_subparsers(dest="cmd", required=True))
    args = ap.parse_args(argv)
    try:
        return int(handlers[args.cmd](args) or 0)
    except UVMSError as exc:
        print(f"uvms: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
