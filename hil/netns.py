"""The private network namespace of a bench run: udp_multicast and MAVLink UDP never leave it.

    python -m hil.netns -- COMMAND ...     # run inside `unshare --net`: set up lo, then exec COMMAND

:func:`namespace_command` wraps a command line so that it runs in a new network namespace:
``unshare --net`` as root, ``unshare --net --map-root-user`` otherwise (a user namespace gives
the capabilities ``ip`` needs). Inside, :func:`setup_loopback` brings ``lo`` up and routes the
IPv4 multicast range to it (``ip link set lo up``, ``ip route add 224.0.0.0/4 dev lo``); the
namespace has no other interface, so no packet can reach a real network. Every process the
command starts (bench, gateway) inherits the namespace and shares its loopback.

:func:`namespace_support` says whether namespaces can be created here (and why not): the tests
skip with that reason.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

from uvms_fmu.errors import UVMSError


def _unshare_prefix() -> list[str]:
    exe = shutil.which("unshare")
    if exe is None:
        raise UVMSError("network namespace: the `unshare` command (util-linux) is not installed")
    prefix = [exe, "--net"]
    if os.geteuid() != 0:
        prefix.append("--map-root-user")
    return prefix


def namespace_command(argv: list[str]) -> list[str]:
    """argv run in a new private network namespace with lo and the multicast route set up."""
    return _unshare_prefix() + ["--", sys.executable, "-m", "hil.netns", "--", *argv]


def interfaces() -> list[str]:
    """Network interfaces of this process's namespace (/proc/self/net/dev, not /sys, which shows the
    namespace sysfs was mounted in)."""
    with open("/proc/self/net/dev") as f:
        lines = f.read().splitlines()[2:]
    return [ln.split(":", 1)[0].strip() for ln in lines if ":" in ln]


def in_private_namespace() -> bool:
    """True when lo is the only interface: nothing sent here can leave the machine's loopback."""
    try:
        return interfaces() == ["lo"]
    except OSError:
        return False


def setup_loopback() -> None:
    """ip link set lo up; ip route add 224.0.0.0/4 dev lo (UVMSError with ip's message on failure)."""
    if not in_private_namespace():
        raise UVMSError(f"network namespace: refusing to set up multicast routes outside a private "
                        f"namespace (interfaces here: {interfaces()})")
    ip = shutil.which("ip") or "/usr/sbin/ip"
    for cmd in ([ip, "link", "set", "lo", "up"], [ip, "route", "add", "224.0.0.0/4", "dev", "lo"]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0:
            raise UVMSError(f"network namespace: `{' '.join(cmd)}` failed: {r.stderr.strip()}")


def require_private_namespace(what: str) -> None:
    if not in_private_namespace():
        raise UVMSError(f"{what}: udp_multicast runs only inside a private network namespace (here: "
                        f"interfaces {interfaces()}); use `uvms hil run`, which creates one, or "
                        f"`python -m hil.netns -- COMMAND` under `unshare --net`")


def namespace_support() -> tuple[bool, str]:
    """(True, "") when a private namespace with a multicast route can be created, else (False, why)."""
    try:
        cmd = namespace_command(["true"])
    except UVMSError as exc:
        return False, str(exc)
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=30,
                           env={**os.environ, "PYTHONPATH": _pythonpath()})
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"network namespace: `{' '.join(cmd)}` could not run: {exc}"
    if r.returncode != 0:
        return False, (f"network namespace: `{' '.join(cmd[:3])} ...` failed with status {r.returncode}: "
                       f"{(r.stderr or r.stdout).strip()[-300:]}")
    return True, ""


def _pythonpath() -> str:
    from pathlib import Path

    root = str(Path(__file__).resolve().parent.parent)
    old = os.environ.get("PYTHONPATH")
    return root if not old else f"{root}{os.pathsep}{old}"


def child_env() -> dict:
    """The environment for processes of the run: the repository on PYTHONPATH."""
    return {**os.environ, "PYTHONPATH": _pythonpath(), "PYTHONUNBUFFERED": "1"}


def boost(pid: int = 0, priority: int = 10) -> str:
    """Give a bench process real-time scheduling (SCHED_RR at `priority`), else nice -10, else
    nothing; returns what was done ("rr", "nice", "none"). The bench and the gateway sleep most of
    each period, so this only shortens their wake-up latency on a loaded machine (the kernel's RT
    throttling still leaves 5 % to everything else)."""
    try:
        os.sched_setscheduler(pid, os.SCHED_RR, os.sched_param(priority))
        return "rr"
    except (OSError, AttributeError):
        pass
    try:
        if pid == 0:
            os.nice(-10)
        else:
            os.setpriority(os.PRIO_PROCESS, pid, -10)
        return "nice"
    except OSError:
        return "none"


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "--":
        argv = argv[1:]
    if not argv:
        print("usage: python -m hil.netns -- COMMAND ...", file=sys.stderr)
        return 2
    try:
        setup_loopback()
    except UVMSError as exc:
        print(f"hil.netns: error: {exc}", file=sys.stderr)
        return 2
    os.execvp(argv[0], argv)
    return 127  # not reached


if __name__ == "__main__":
    sys.exit(main())
