"""The true lumped disturbance of a co-simulated run, computed after the run.

d_true = M(xi) xiddot + f(xi, xidot) - J^-T tau_b: the controller's nominal task model (M, f)
evaluated on the plant's true state and acceleration, minus the generalised force the thrusters
and joints applied (nominal.lumped_disturbance). The co-simulation master logs what it needs (the
plant FMU's true state, nudot / qddot, thrusts, joint torques); :func:`lumped_disturbance_series`
turns the log into d_true.

Two implementations of the same sums: ``"numpy"`` (NominalModel and PlantModel, the readable
reference) and ``"c"``: the nominal model and the plant's mass matrix from the C core
(uvms_nominal_task, uvms_crba: the functions the FMUs run, checked against numpy in
tests/test_core_c.py), compiled once into a cached shared library. The C path is ~10x faster
(a 60 s run at 10 ms: ~1 s instead of ~10 s) and agrees with numpy to ~1e-12
(tests/test_truth.py); it is used when a C compiler is there, numpy otherwise.
"""

from __future__ import annotations

import ctypes as C
import hashlib
from pathlib import Path

import numpy as np

from . import cparams as cp
from .errors import StateError
from .native import NativeUnavailable, cached_build

BACKENDS = ("c", "numpy")
_LIB: dict[str, C.CDLL] = {}

#: the C core cannot be built or loaded here (the message says why)
CoreUnavailable = NativeUnavailable


def core_library(cc: str = "gcc") -> C.CDLL:
    """The C core as a shared library with its API visible (cparams.build_test_library), built once
    per content of fmus/core and compiler flags and cached (UVMS_NATIVE_CACHE, default
    ~/.cache/uvms/native). Raises CoreUnavailable without a compiler or when the build fails."""
    h = hashlib.sha256(" ".join((cc, *cp.CFLAGS)).encode())
    for p in sorted(cp.CORE_DIR.glob("*.[ch]")):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    key = h.hexdigest()[:16]
    if key in _LIB:
        return _LIB[key]

    def build(tmp: Path, out: Path) -> Path:
        try:
            return cp.build_test_library(tmp, cc=cc)
        except RuntimeError as exc:
            raise CoreUnavailable(str(exc)[-2000:]) from exc

    path = cached_build("uvms_core", key, cc, "the C core", build)
    try:
        lib = cp.load_library(path)
    except OSError as exc:
        raise CoreUnavailable(f"loading {path}: {exc}") from exc
    bad = cp.check_layout(lib)
    if bad:
        raise CoreUnavailable(f"{path}: ctypes and C struct sizes differ: {bad}")
    _LIB[key] = lib
    return lib


def lumped_disturbance_series(nominal_params, plant_models, t, dt, xi, xidot, zeta, zetadot, tau_q,
                              tau_q_prev, thrust, backend: str = "c") -> np.ndarray:
    """d_true at each logged sample (rows of the arrays).

    plant_models: [(t_from, PlantModel)] in time order (a payload event swaps the plant's model;
    the first t_from is -inf); zetadot: the plant's true [nudot, qddot] at each sample, computed with
    the previous step's joint torques tau_q_prev, so the acceleration of the torque the controller
    sends at t is zetadot + M(q)^-1 [0; clip(tau_q) - clip(tau_q_prev)] (M of the plant's model of
    the step before t); the thrusts are the plant's."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {BACKENDS}, got {backend!r}")
    from .controllers import Allocator
    from .kinematics import J_k_dot
    from .nominal import NominalModel, lumped_disturbance

    n_log, n = xi.shape
    m = n - 6
    effort = plant_models[0][1].effort
    B_nom = Allocator(nominal_params.vehicle).B
    if backend == "c":
        task_of, mass_of = _c_models(nominal_params, plant_models, n)
    else:
        nominal = NominalModel(nominal_params)
        task_of = nominal.task
        mass_of = lambda k, q: plant_models[k][1].mass_matrix(q)  # noqa: E731
    out = np.full((n_log, n), np.nan)
    for i in range(n_log):
        k = next(j for j in range(len(plant_models) - 1, -1, -1) if plant_models[j][0] <= t[i] - dt + 1e-12)
        dtau = np.concatenate((np.zeros(6), np.clip(tau_q[i], -effort, effort)
                               - np.clip(tau_q_prev[i], -effort, effort)))
        tau_b = np.concatenate((B_nom @ thrust[i], tau_q[i]))
        try:
            tm = task_of(xi[i], xidot[i])
        except StateError as exc:  # (pitch +-89 deg: J_k singular)
            raise StateError(f"d_true at t = {t[i]:g} s: {exc}") from None
        zd = zetadot[i] + (np.linalg.solve(mass_of(k, xi[i, 6:]), dtau) if dtau.any() else 0.0)
        xiddot = tm.J @ zd + J_k_dot(xi[i, 0:6], zeta[i], m) @ zeta[i]
        out[i] = lumped_disturbance(tm, xiddot, tm.J_inv.T @ tau_b)
    return out


def _c_models(nominal_params, plant_models, n):
    """(task_of(xi, xidot) -> TaskModel, mass_of(k, q) -> M of plant_models[k]) from the C core: the
    nominal model's uvms_nominal_task and the plant's uvms_crba (+ M_A, + the armatures, as
    PlantModel.mass_matrix). The TaskModel's arrays are views of one C struct: valid until the next
    call."""
    from .nominal import TaskModel

    lib = core_library()
    msg = C.create_string_buffer(256)
    nm = cp.uvms_nominal()
    if lib.uvms_nominal_init(C.byref(cp.params_from_uvms(nominal_params)), C.byref(nm), msg, len(msg)):
        raise CoreUnavailable(f"uvms_nominal_init: {msg.value.decode()}")
    chains = []
    for _, model in plant_models:
        ch = cp.uvms_chain()
        lib.uvms_chain_build(C.byref(cp.params_from_uvms(model.params)), C.byref(ch))
        chains.append(ch)
    task = cp.uvms_task()
    tm = TaskModel(cp.view(task.M)[:n, :n], cp.view(task.f)[:n], cp.view(task.J)[:n, :n],
                   cp.view(task.J_inv)[:n, :n], cp.view(task.G)[:n])
    x_c, xd_c, q_c, M = np.zeros(n), np.zeros(n), np.zeros(n - 6), np.zeros(n * n)

    def task_of(xi, xidot):
        x_c[:] = xi
        xd_c[:] = xidot
        if lib.uvms_nominal_task(C.byref(nm), cp.dptr(x_c), cp.dptr(xd_c), C.byref(task), msg, len(msg)) != cp.OK:
            raise StateError(msg.value.decode())  # as the numpy model, at the same states
        return tm

    def mass_of(k, q):
        q_c[:] = q
        lib.uvms_crba(C.byref(chains[k]), cp.dptr(q_c), cp.dptr(M))
        model = plant_models[k][1]
        Mp = M.reshape(n, n).copy()
        Mp[0:6, 0:6] += model.M_A
        Mp[6:, 6:] += np.diag(model.chain.armature)
        return Mp

    return task_of, mass_of


def available() -> str:
    """'c' when the C core library builds and loads here, else 'numpy'."""
    try:
        core_library()
        return "c"
    except CoreUnavailable:
        return "numpy"

