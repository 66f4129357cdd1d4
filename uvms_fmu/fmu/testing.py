"""Helpers for the FMU tests: one build per process (pytest session), shared by every module.

    fmus = build_once(tmp_path_factory.getbasetemp() / "fmus")
    fmus["UVMSController", 2]  -> Path of the FMI 2 controller .fmu

Compiled objects are cached by content in build/fmus/.work/obj (git-ignored), so a test session
recompiles only what changed.
"""

from __future__ import annotations

from pathlib import Path

from .build import DEFAULT_OUT, build

_BUILT: dict[tuple, dict[tuple[str, int], Path]] = {}
SHARED_CACHE = DEFAULT_OUT / ".work" / "obj"


def build_once(out: Path, vehicle: str = "bluerov2_heavy", arm: str = "alpha5") -> dict[tuple[str, int], Path]:
    key = (str(out), vehicle, arm)
    if key not in _BUILT:
        built = build("both", vehicle, arm, Path(out), cache=SHARED_CACHE)
        _BUILT[key] = {(b.model_identifier, b.fmi_version): b.path for b in built}
    return _BUILT[key]
