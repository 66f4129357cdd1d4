"""Native helpers of the Python side (not FMUs): the co-simulation master's inner loop in C.

``cosim_loop()`` compiles ``cosim_loop.c`` with gcc on first use (cached by the source's hash in
``~/.cache/uvms/native``) and returns its ``uvms_cosim_loop`` as a ctypes function, or raises
``NativeUnavailable`` (no compiler, a failed build) so that callers can fall back to Python.
``cached_build()`` is that cache, also used for the C core's shared library (uvms_fmu.truth).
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


def cached_build(stem: str, key: str, cc: str, what: str, build) -> Path:
    """cache_dir()/<stem>_<key>.so; when missing, ``build(tmp_dir, out_path)`` compiles it (raising
    NativeUnavailable on failure) into a temporary folder of the cache, and it is moved in place
    (atomic: concurrent builders each install a whole library). ``what`` names the sources in the
    message when there is no compiler."""
    lib_path = cache_dir() / f"{stem}_{key}.so"
    if not lib_path.exists():
        if shutil.which(cc) is None:
            raise NativeUnavailable(f"no C compiler {cc!r} on PATH to build {what}")
        lib_path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib_path.parent) as tmp:
            out = build(Path(tmp), Path(tmp) / lib_path.name)
            os.replace(out, lib_path)
    return lib_path


def cosim_loop(cc: str = "gcc"):
    """The compiled ``uvms_cosim_loop`` (see cosim_loop.c), with its ctypes signature."""
    src = SOURCE.read_bytes()
    key = hashlib.sha256(src + " ".join(CFLAGS).encode() + cc.encode()).hexdigest()[:16]
    if key in _LOADED:
        return _LOADED[key]

    def build(tmp: Path, out: Path) -> Path:
        res = subprocess.run([cc, *CFLAGS, "-o", str(out), str(SOURCE)], capture_output=True, text=True)
        if res.returncode != 0:
            raise NativeUnavailable(f"building {SOURCE.name} failed: {res.stderr.strip()[-2000:]}")
        return out

    lib_path = cached_build("cosim_loop", key, cc, SOURCE.name, build)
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
