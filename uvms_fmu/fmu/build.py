"""`uvms build`: variable tables -> generated files -> gcc -> .fmu files.

Layout of an FMU (FMI 2: binaries/linux64, FMI 3: binaries/x86_64-linux):

    modelDescription.xml
    binaries/<platform>/<model>.so
    sources/            everything needed to compile the binary elsewhere, flat: the core
                        (fmus/core), the shared wrappers (fmus/src), the model glue (fmus/<model>),
                        the generated config.h and model_vars.c, the FMI headers, and for FMI 3
                        buildDescription.xml (FMI 2 lists the files in <SourceFiles>)

The binary is compiled from that same flat sources/ folder (what ships is what was compiled), with
gcc -std=c99 -O2 -funroll-loops -fno-math-errno -fPIC -fvisibility=hidden -Wall -Wextra -Wpedantic -Werror, linked -shared
-Wl,-z,defs -lm. The core's objects are compiled once per build and shared by every FMU (they do
not depend on the model's config.h).

Generated files are never committed: they exist only under the output folder (default build/fmus/,
git-ignored); tests check that generation is deterministic instead.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import threading
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from ..cparams import OPT_FLAGS
from ..errors import UVMSError
from . import generate
from .variables import FMUTable

ROOT = Path(__file__).resolve().parents[2]
FMUS_DIR = ROOT / "fmus"
CORE_DIR = FMUS_DIR / "core"
SRC_DIR = FMUS_DIR / "src"
DEFAULT_OUT = ROOT / "build" / "fmus"

PLATFORM = {2: "linux64", 3: "x86_64-linux"}
COMMON_SOURCES = ("fmu_common.c",)
COMMON_HEADERS = ("fmu_common.h", "fmu_model.h", "fmu_vars.h")
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
CFLAGS = ("-std=c99", *OPT_FLAGS, "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra", "-Wpedantic",
          "-Werror")
LDFLAGS = ("-shared", "-Wl,-z,defs")
LIBS = ("-lm",)
#: fixed timestamp of every zip member (deterministic archives)
ZIP_DATE = (2024, 1, 1, 0, 0, 0)


def fmi_header_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


_MAIN_RE = re.compile(r"^\s*int\s+main\s*\(", re.M)


def core_sources() -> list[Path]:
    """The core's library files: every fmus/core/*.c except programs (a file defining main())."""
    return sorted(p for p in CORE_DIR.glob("*.c") if not _MAIN_RE.search(p.read_text(errors="replace")))


def core_headers() -> list[Path]:
    return sorted(CORE_DIR.glob("*.h"))


@dataclass
class Built:
    model_identifier: str
    fmi_version: int
    path: Path  # the .fmu
    stage: Path  # the unzipped FMU


def _run(cmd: list[str], what: str) -> None:
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise UVMSError(f"{what} failed (exit {r.returncode}):\n{' '.join(cmd)}\n{r.stderr.strip()}")


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def source_list(t: FMUTable, fmi_version: int) -> list[str]:
    """The .c files of one FMU, in compile order (the names inside sources/)."""
    return ([p.name for p in core_sources()] + list(COMMON_SOURCES) + [f"fmi{fmi_version}Functions.c"]
            + list(t.glue_sources) + ["model_vars.c"])


def stage_sources(t: FMUTable, fmi_version: int, dest: Path) -> list[str]:
    """Write the flat sources/ folder of one FMU; returns its .c files."""
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    glue = FMUS_DIR / t.model_identifier
    files = ([*core_sources(), *core_headers()]
             + [SRC_DIR / f for f in (*COMMON_SOURCES, *COMMON_HEADERS, f"fmi{fmi_version}Functions.c")]
             + [glue / f for f in (*t.glue_sources, *t.glue_headers)]
             + [fmi_header_dir() / h for h in FMI_HEADERS[fmi_version]])
    for f in files:
        if not f.exists():
            raise UVMSError(f"{t.model_identifier}: source file {f} is missing")
        if (dest / f.name).exists():
            raise UVMSError(f"{t.model_identifier}: two source files named {f.name}")
        shutil.copy2(f, dest / f.name)
    _write(dest / "config.h", generate.config_h(t))
    _write(dest / "model_vars.c", generate.model_vars_c(t))
    sources = source_list(t, fmi_version)
    if fmi_version == 3:
        _write(dest / "buildDescription.xml", generate.build_description(t, sources))
    return sources


def _zip(stage: Path, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(stage.rglob("*")):
            if p.is_file():
                info = zipfile.ZipInfo(p.relative_to(stage).as_posix(), ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, p.read_bytes())
    os.replace(tmp, out)


_INCLUDE_RE = re.compile(r'^\s*#\s*include\s*"([^"]+)"', re.M)


def _local_includes(src: Path, include_dir: Path) -> set[Path]:
    """The headers of include_dir that src includes, transitively."""
    seen: set[Path] = set()
    todo = [src]
    while todo:
        for name in _INCLUDE_RE.findall(todo.pop().read_text(errors="replace")):
            for d in (src.parent, include_dir):
                p = d / name
                if p.exists() and p not in seen:
                    seen.add(p)
                    todo.append(p)
                    break
    return seen


def _cached_compile(src: Path, include_dir: Path, cache: Path, cc: str, what: str) -> Path:
    """Compile src with CFLAGS -I include_dir into cache/<hash>.o; the hash covers the compiler,
    the flags, the source and every header of include_dir, so a stale object is never reused."""
    h = hashlib.sha256()
    h.update(" ".join((cc, *CFLAGS)).encode())
    h.update(src.read_bytes())
    for hdr in sorted(_local_includes(src, include_dir)):
        h.update(hdr.name.encode())
        h.update(hdr.read_bytes())
    obj = cache / f"{src.stem}-{h.hexdigest()[:20]}.o"
    if not obj.exists():
        cache.mkdir(parents=True, exist_ok=True)
        # unique per thread too: FMI 2 and FMI 3 may compile the same source (same hash) at once
        tmp = obj.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        _run([cc, *CFLAGS, "-I", str(include_dir), "-c", str(src), "-o", str(tmp)], what)
        os.replace(tmp, obj)
    return obj


def build_fmus(tables: list[FMUTable], fmi_versions=(2, 3), out: Path = DEFAULT_OUT,
               cc: str = "gcc", jobs: int = 2, cache: Path | None = None) -> list[Built]:
    """Generate, compile and zip every table in every FMI version into out/fmi<v>/<model>.fmu.

    cache: folder of compiled objects keyed by content (default out/.work/obj); safe to share
    between builds and processes."""
    out = Path(out)
    cache = Path(cache) if cache is not None else out / ".work" / "obj"
    stage_root = out / ".stage"
    core = core_sources()
    if not core:
        raise UVMSError(f"no C core in {CORE_DIR}: nothing to link the FMUs against")
    core_names = {p.name for p in core}
    plans = []
    for t in tables:
        for v in fmi_versions:
            stage = stage_root / f"fmi{v}" / t.model_identifier
            if stage.exists():
                shutil.rmtree(stage)
            src_dir = stage / "sources"
            sources = stage_sources(t, v, src_dir)
            _write(stage / "modelDescription.xml", generate.model_description(t, v, sources))
            plans.append((t, v, stage, src_dir, sources))
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        core_jobs = [pool.submit(_cached_compile, src, CORE_DIR, cache, cc, f"compiling {src.name}")
                     for src in core]
        # the same file in the FMI 2 and FMI 3 sources of one model is compiled once (the cache key
        # is its content and the headers next to it)
        obj_jobs = {}
        for t, v, stage, src_dir, sources in plans:
            jl = []
            for s in sources:
                if s in core_names:
                    continue
                jl.append(pool.submit(_cached_compile, src_dir / s, src_dir, cache / t.model_identifier,
                                      cc, f"{t.model_identifier} FMI {v}: compiling {s}"))
            obj_jobs[(t.model_identifier, v)] = jl
        core_objs = [j.result() for j in core_jobs]
        link_jobs = []
        for t, v, stage, src_dir, sources in plans:
            objs = [j.result() for j in obj_jobs[(t.model_identifier, v)]]
            bin_dir = stage / "binaries" / PLATFORM[v]
            bin_dir.mkdir(parents=True, exist_ok=True)
            so = bin_dir / f"{t.model_identifier}.so"
            cmd = [cc, *LDFLAGS, "-o", str(so), *map(str, objs), *map(str, core_objs), *LIBS]
            link_jobs.append(pool.submit(_run, cmd, f"{t.model_identifier} FMI {v}: linking"))
        for j in link_jobs:
            j.result()
    built: list[Built] = []
    for t, v, stage, _, _ in plans:
        fmu = out / f"fmi{v}" / f"{t.model_identifier}.fmu"
        _zip(stage, fmu)
        docs = out / "docs"
        _write(docs / f"{t.model_identifier}.md", generate.markdown(t))
        _write(docs / f"{t.model_identifier}.json", generate.names_json(t))
        built.append(Built(t.model_identifier, v, fmu, stage))
    return built


def default_tables(vehicle: str = "bluerov2_heavy", arm: str = "alpha5") -> list[FMUTable]:
    from ..preset import load_uvms
    from .variables import tables

    return tables(load_uvms(vehicle, arm))


def build(fmi: str = "both", vehicle: str = "bluerov2_heavy", arm: str = "alpha5",
          out: Path = DEFAULT_OUT, cache: Path | None = None) -> list[Built]:
    versions = {"2": (2,), "3": (3,), "both": (2, 3)}.get(str(fmi))
    if versions is None:
        raise UVMSError(f"--fmi: expected 2, 3 or both, got {fmi!r}")
    return build_fmus(default_tables(vehicle, arm), versions, Path(out), cache=cache)
