"""Native helpers of the Python side (not FMUs): the co-simulation master's inner loop in C.

``cosim_loop()`` compiles ``cosim_loop.c`` with gcc on first use (cached by the source's hash in
``~/.cache/uvms/native``) and returns its ``uvms_cosim_loop`` as a ctypes function, or raises
``NativeUnavailable`` (no compiler, a failed build) so that callers can fall back to Python.
"""

from __future__ import annotations

import ctypes as C
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "cosim_loop.c"
CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror", "-fvisibility=hidden")


class NativeUnavailable(RuntimeError):
    """The native loop cannot be built or loaded here (the message says why)."""


class FmuCalls(C.Structure):
    _fields_ = [("c", C.c_void_p), ("get", C.c_void_p), ("set", C.c_void_p), ("step", C.c_void_p)]


class Io(C.Structure):
    _fields_ = [("vr", C.c_void_p), ("n", C.c_size_t), ("offset", C.c_size_t), ("n_short", C.c_size_t)]


_LOADED: dict[str, object] = {}


def cache_dir() -> Path:
    return Path(os.environ.get("UVMS_NATIVE_CACHE", Path.home() / ".cache" / "uvms" / "native"))


def cosim_loop(cc: str = "gcc"):
    """The compiled ``uvms_cosim_loop`` (see cosim_loop.c), with its ctypes signature."""
    src = SOURCE.read_bytes()
    key = hashlib.sha256(src + " ".join(CFLAGS).encode() + cc.encode()).hexdigest()[:16]
    if key in _LOADED:
        return _LOADED[key]
    lib_path = cache_dir() / f"cosim_loop_{key}.so"
    if not lib_path.exists():
        if shutil.which(cc) is None:
            raise NativeUnavailable(f"no C compiler {cc!r} on PATH to build {SOURCE.name}")
        lib_path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib_path.parent) as tmp:
            out = Path(tmp) / lib_path.name
            res = subprocess.run([cc, *CFLAGS, "-o", str(out), str(SOURCE)], capture_output=True, text=True)
            if res.returncode != 0:
                raise NativeUnavailable(f"building {SOURCE.name} failed: {res.stderr.strip()[-2000:]}")
            os.replace(out, lib_path)  # atomic: concurrent builders each install a whole library
    try:
        lib = C.CDLL(str(lib_path))
    except OSError as exc:
        raise NativeUnavailable(f"loading {lib_path}: {exc}") from exc
    f = lib.uvms_cosim_loop
    P = C.POINTER
    f.restype = C.c_int
    f.argtypes = [C.c_int, P(FmuCalls), P(FmuCalls), P(FmuCalls), P(Io), P(Io), P(Io), P(Io), P(Io),
                  C.c_void_p, C.c_size_t, C.c_long, C.c_long, C.c_long, C.c_long, C.c_long, C.c_double,
                  P(C.c_long)]
    _LOADED[key] = f
    return f
