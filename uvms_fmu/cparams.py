"""ctypes mirror of the C core's structs (fmus/core/uvms_core.h) and converters from the numpy
reference's parameter objects.

- :class:`uvms_params`, :class:`uvms_gains`, ... : ``ctypes.Structure`` s with the C layout
  (``check_layout(lib)`` compares every size with the C ``sizeof``).
- :func:`params_from_uvms` (``UVMSParams -> uvms_params``) and :func:`gains_from`
  (``Gains, n -> uvms_gains``): the only place where the Python presets become C parameters; the
  FMU builder uses them too.
- :func:`build_test_library`: compiles fmus/core/*.c into a shared library (core API visible) for
  the tests; :func:`load_library` declares the prototypes.
- :func:`dump_params`: the binary parameter file read by fmus/core/bench_core.c.
"""

from __future__ import annotations

import ctypes as C
import struct
import subprocess
from pathlib import Path

import numpy as np

MAX_JOINTS = 8
MAX_N = 6 + MAX_JOINTS
MAX_THRUSTERS = 12
MAX_CURVE = 16
MAX_SEGMENTS = 16

OK, E_PARAM, E_STATE, E_NONFINITE, E_SINGULAR = 0, 1, 2, 3, 4
CONTROLLER_TYPES = {"dob": 0, "no_observer": 1, "smc": 2, "smc_bl": 3, "pid": 4}
SEGMENT_KINDS = {"hold": 0, "quintic": 1, "sine": 2}

CORE_DIR = Path(__file__).resolve().parent.parent / "fmus" / "core"
#: optimisation of every build of the C core (FMUs, test library, harness). -funroll-loops and
#: -fno-math-errno leave every result bit for bit as at -O2 (no reassociation; sqrt is correctly
#: rounded either way, only without the errno branch) and cut the closed-loop step's instructions
#: by ~5 % (docs/performance.md)
OPT_FLAGS = ("-O2", "-funroll-loops", "-fno-math-errno")
#: flags of the rules of the issue (-ffp-contract=off: no FMA contraction, like numpy's own loops)
CFLAGS = ["-std=c11", *OPT_FLAGS, "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-fvisibility=hidden",
          "-fPIC", "-ffp-contract=off"]
NOT_CORE = ("bench_core.c",)  # sources under fmus/core that are not part of the library

_D, _I = C.c_double, C.c_int


def _a(t, *dims):
    for d in reversed(dims):
        t = t * d
    return t


# --------------------------------------------------------------------------- structs
class uvms_body(C.Structure):
    _fields_ = [("mass", _D), ("com", _a(_D, 3)), ("inertia", _a(_D, 3, 3)), ("volume", _D),
                ("cob", _a(_D, 3)), ("seg_a", _a(_D, 3)), ("seg_b", _a(_D, 3)), ("diameter", _D),
                ("drag_cd", _D)]


class uvms_joint(C.Structure):
    _fields_ = [("axis", _a(_D, 3)), ("xyz", _a(_D, 3)), ("rpy", _a(_D, 3)), ("lower", _D),
                ("upper", _D), ("effort", _D), ("velocity", _D), ("armature", _D), ("friction", _D),
                ("link", uvms_body)]


class uvms_params(C.Structure):
    _fields_ = [("mass", _D), ("volume", _D), ("r_g", _a(_D, 3)), ("r_b", _a(_D, 3)),
                ("inertia", _a(_D, 3, 3)), ("added_mass", _a(_D, 6)), ("linear_damping", _a(_D, 6)),
                ("quadratic_damping", _a(_D, 6)), ("n_thr", _I),
                ("thr_position", _a(_D, MAX_THRUSTERS, 3)), ("thr_direction", _a(_D, MAX_THRUSTERS, 3)),
                ("thruster_lag", _D), ("n_curve", _I), ("curve_pwm", _a(_D, MAX_CURVE)),
                ("curve_force", _a(_D, MAX_CURVE)), ("m", _I), ("mount_xyz", _a(_D, 3)),
                ("mount_rpy", _a(_D, 3)), ("ee_xyz", _a(_D, 3)), ("ee_rpy", _a(_D, 3)),
                ("home", _a(_D, MAX_JOINTS)), ("base", uvms_body), ("joint", _a(uvms_joint, MAX_JOINTS)),
                ("rho", _D), ("g", _D), ("payload_mass", _D)]


class uvms_hydro(C.Structure):
    _fields_ = [("mass", _D), ("com", _a(_D, 3)), ("volume", _D), ("cob", _a(_D, 3))]


class uvms_chain(C.Structure):
    _fields_ = [("m", _I), ("inertia", _a(_D, MAX_JOINTS + 1, 6, 6)),
                ("fixed_R", _a(_D, MAX_JOINTS, 3, 3)), ("fixed_p", _a(_D, MAX_JOINTS, 3)),
                ("axis", _a(_D, MAX_JOINTS, 3)), ("armature", _a(_D, MAX_JOINTS)),
                ("friction", _a(_D, MAX_JOINTS)), ("n_hydro", _a(_I, MAX_JOINTS + 1)),
                ("hydro", _a(uvms_hydro, MAX_JOINTS + 1, 2)), ("drag", _a(uvms_body, MAX_JOINTS + 1)),
                ("ee_R", _a(_D, 3, 3)), ("ee_p", _a(_D, 3))]


class uvms_plant_switches(C.Structure):
    _fields_ = [("damping", _I), ("hydrostatics", _I), ("added_mass", _I)]


class uvms_link_pair(C.Structure):
    _fields_ = [("m", _a(_D, 2)), ("h", _a(_D, 3, 2)), ("u1", _a(_D, 3, 2)), ("b1", _a(_D, 2)),
                ("u2", _a(_D, 3, 2)), ("b2", _a(_D, 2)), ("ra", _a(_D, 2)), ("kf", _a(_D, 2)),
                ("rh", _a(_D, 3, 2)), ("mid", _a(_D, 3, 2)), ("u", _a(_D, 3, 2)), ("kd", _a(_D, 2))]


class uvms_plant_consts(C.Structure):
    _fields_ = [("Fd", _a(_D, MAX_JOINTS, 3, 3)), ("pd", _a(_D, MAX_JOINTS, 3)),
                ("lm", _a(_D, MAX_JOINTS + 1)),
                ("lh", _a(_D, MAX_JOINTS + 1, 3)), ("lI", _a(_D, MAX_JOINTS + 1, 3, 3)),
                ("mid", _a(_D, MAX_JOINTS + 1, 3)), ("u", _a(_D, MAX_JOINTS + 1, 3)),
                ("kd", _a(_D, MAX_JOINTS + 1)), ("kf", _a(_D, MAX_JOINTS + 1)),
                ("rh", _a(_D, MAX_JOINTS + 1, 3)), ("slope", _a(_D, MAX_CURVE)),
                ("ra", _a(_D, MAX_JOINTS + 1)), ("rb", _a(_D, MAX_JOINTS + 1, 2)),
                ("ru", _a(_D, MAX_JOINTS + 1, 2, 3)), ("lp", _a(uvms_link_pair, MAX_JOINTS // 2)),
                ("rn", _a(_I, MAX_JOINTS + 1)), ("rn2", _a(_I, MAX_JOINTS // 2)), ("ee_e", _a(_D, 3))]


class uvms_plant_model(C.Structure):
    _fields_ = [("p", uvms_params), ("sw", uvms_plant_switches), ("chain", uvms_chain),
                ("B", _a(_D, 6, MAX_THRUSTERS)), ("k", uvms_plant_consts)]


class uvms_plant_state(C.Structure):
    _fields_ = [("eta", _a(_D, 6)), ("q", _a(_D, MAX_JOINTS)), ("nu", _a(_D, 6)),
                ("qd", _a(_D, MAX_JOINTS)), ("c_act", _a(_D, MAX_THRUSTERS)),
                ("seg", _a(_I, MAX_THRUSTERS))]


class uvms_task(C.Structure):
    _fields_ = [("M", _a(_D, MAX_N, MAX_N)), ("f", _a(_D, MAX_N)), ("J", _a(_D, MAX_N, MAX_N)),
                ("J_inv", _a(_D, MAX_N, MAX_N)), ("G", _a(_D, MAX_N))]


class uvms_nominal(C.Structure):
    _fields_ = [("p", uvms_params), ("chain", uvms_chain), ("k", uvms_plant_consts)]


_GAIN_VECTORS = ("C1", "C2", "Kp", "sigma", "phi", "K_bw", "int_limit", "gamma", "lam", "sigma_min",
                 "sigma_max", "smc_lambda", "smc_Ks", "smc_phi", "pid_wn")


class uvms_gains(C.Structure):
    _fields_ = ([(k, _a(_D, MAX_N)) for k in ("C1", "C2", "Kp", "sigma", "phi", "K_bw", "int_limit")]
                + [("obs_cross", _D), ("adaptive", _I)]
                + [(k, _a(_D, MAX_N)) for k in ("gamma", "lam", "sigma_min", "sigma_max", "smc_lambda",
                                                 "smc_Ks", "smc_phi", "pid_wn")])


class uvms_ctrl(C.Structure):
    _fields_ = [("type", _I), ("h", _D), ("nominal", uvms_nominal), ("gains", uvms_gains),
                ("B", _a(_D, 6, MAX_THRUSTERS)), ("f_min", _D), ("f_max", _D),
                ("weights", _a(_D, MAX_THRUSTERS)), ("alloc_ok", _I), ("alloc_Li", _a(_D, 6, 6))]


class uvms_ctrl_state(C.Structure):
    _fields_ = ([("started", _I), ("enabled", _a(_I, MAX_THRUSTERS))]
                + [(k, _a(_D, MAX_N)) for k in ("int_e", "rho", "sigma", "K", "pid_Kp", "pid_Ki",
                                                 "pid_Kd")])


class uvms_ctrl_input(C.Structure):
    _fields_ = [("xi_d", _a(_D, MAX_N)), ("xidot_d", _a(_D, MAX_N)), ("xiddot_d", _a(_D, MAX_N)),
                ("eta", _a(_D, 6)), ("nu", _a(_D, 6)), ("q", _a(_D, MAX_JOINTS)),
                ("qdot", _a(_D, MAX_JOINTS))]


class uvms_ctrl_output(C.Structure):
    _fields_ = [("tau", _a(_D, MAX_N)), ("tau_b", _a(_D, MAX_N)), ("thrust", _a(_D, MAX_THRUSTERS)),
                ("esc", _a(_D, MAX_THRUSTERS)), ("tau_q", _a(_D, MAX_JOINTS)), ("d_hat", _a(_D, MAX_N)),
                ("e", _a(_D, MAX_N)), ("U", _a(_D, MAX_N))]


class uvms_segment(C.Structure):
    _fields_ = [("axis", _I), ("kind", _I), ("t0", _D), ("T", _D), ("target", _D), ("amplitude", _D),
                ("omega", _D), ("phase", _D)]


class uvms_traj_planner(C.Structure):
    _fields_ = [("n", _I), ("n_seg", _I), ("xi0", _a(_D, MAX_N)), ("seg", _a(uvms_segment, MAX_SEGMENTS)),
                ("order", _a(_I, MAX_SEGMENTS)), ("start", _a(_D, MAX_SEGMENTS))]


_EE_OPTIONS = ("near_radius", "band", "K_clik", "damping", "arm_weight_far", "arm_weight_near",
               "vehicle_weight_far", "vehicle_weight_near", "limit_margin", "limit_gain")


class uvms_ee_options(C.Structure):
    _fields_ = [(k, _D) for k in _EE_OPTIONS]


class uvms_ee_planner(C.Structure):
    _fields_ = [("m", _I), ("chain", uvms_chain), ("opt", uvms_ee_options), ("xi0", _a(_D, MAX_N)),
                ("goal", _a(_D, 3)), ("t0", _D), ("T", _D), ("lower", _a(_D, MAX_JOINTS)),
                ("upper", _a(_D, MAX_JOINTS)), ("vmax", _a(_D, MAX_JOINTS)), ("p0", _a(_D, 3)),
                ("attitude0", _a(_D, 3))]


class uvms_ee_state(C.Structure):
    _fields_ = [("started", _I), ("t_last", _D), ("xi_d", _a(_D, MAX_N)), ("xidot_prev", _a(_D, MAX_N)),
                ("alpha", _D), ("distance", _D), ("task_error", _a(_D, 6))]


STRUCTS = (uvms_body, uvms_joint, uvms_params, uvms_hydro, uvms_chain, uvms_plant_switches,
           uvms_plant_consts, uvms_plant_model, uvms_plant_state, uvms_task, uvms_nominal, uvms_gains, uvms_ctrl,
           uvms_ctrl_state, uvms_ctrl_input, uvms_ctrl_output, uvms_segment, uvms_traj_planner,
           uvms_ee_options, uvms_ee_planner, uvms_ee_state)


# --------------------------------------------------------------------------- array helpers
def view(field) -> np.ndarray:
    """A numpy view (shared memory) of a ctypes array field, e.g. view(p.inertia)[:] = I."""
    return np.ctypeslib.as_array(field)


def _put(field, values, name: str) -> None:
    arr = np.asarray(values, dtype=float)
    dst = view(field)
    if arr.ndim != dst.ndim or any(a > d for a, d in zip(arr.shape, dst.shape)):
        raise ValueError(f"{name}: shape {arr.shape} does not fit the C field's {dst.shape}")
    dst[tuple(slice(0, s) for s in arr.shape)] = arr


def _body(dst: uvms_body, b) -> None:
    dst.mass = float(b.mass)
    _put(dst.com, b.com, "com")
    _put(dst.inertia, b.inertia, "inertia")
    dst.volume = float(b.volume)
    _put(dst.cob, b.cob, "cob")
    _put(dst.seg_a, b.seg_a, "seg_a")
    _put(dst.seg_b, b.seg_b, "seg_b")
    dst.diameter = float(b.diameter)
    dst.drag_cd = float(b.drag_cd)


# --------------------------------------------------------------------------- converters
def params_from_uvms(params) -> uvms_params:
    """The C parameters of a :class:`uvms_fmu.preset.UVMSParams` (vehicle, arm, environment,
    payload). Raises ValueError if the model exceeds the C core's UVMS_MAX_* bounds."""
    v, arm, env = params.vehicle, params.arm, params.env
    nt, m, nc = len(v.thrusters), len(arm.joints), len(v.curve_pwm)
    if not 1 <= nt <= MAX_THRUSTERS:
        raise ValueError(f"{nt} thrusters: the C core takes 1..{MAX_THRUSTERS} (UVMS_MAX_THRUSTERS)")
    if not 1 <= m <= MAX_JOINTS:
        raise ValueError(f"{m} joints: the C core takes 1..{MAX_JOINTS} (UVMS_MAX_JOINTS)")
    if not 2 <= nc <= MAX_CURVE or len(v.curve_force) != nc:
        raise ValueError(f"thrust curve of {nc} points: the C core takes 2..{MAX_CURVE} (UVMS_MAX_CURVE)")
    p = uvms_params()
    p.mass, p.volume = float(v.mass), float(v.volume)
    _put(p.r_g, v.r_g, "r_g")
    _put(p.r_b, v.r_b, "r_b")
    _put(p.inertia, v.inertia, "inertia")
    _put(p.added_mass, v.added_mass, "added_mass")
    _put(p.linear_damping, v.linear_damping, "linear_damping")
    _put(p.quadratic_damping, v.quadratic_damping, "quadratic_damping")
    p.n_thr = nt
    _put(p.thr_position, [t.position for t in v.thrusters], "thr_position")
    _put(p.thr_direction, [t.direction for t in v.thrusters], "thr_direction")
    p.thruster_lag = float(v.thruster_lag)
    p.n_curve = nc
    _put(p.curve_pwm, v.curve_pwm, "curve_pwm")
    _put(p.curve_force, v.curve_force, "curve_force")
    p.m = m
    _put(p.mount_xyz, arm.mount_xyz, "mount_xyz")
    _put(p.mount_rpy, arm.mount_rpy, "mount_rpy")
    _put(p.ee_xyz, arm.ee_xyz, "ee_xyz")
    _put(p.ee_rpy, arm.ee_rpy, "ee_rpy")
    _put(p.home, arm.home, "home")
    _body(p.base, arm.base)
    for i, j in enumerate(arm.joints):
        cj = p.joint[i]
        _put(cj.axis, j.axis, "axis")
        _put(cj.xyz, j.xyz, "xyz")
        _put(cj.rpy, j.rpy, "rpy")
        cj.lower, cj.upper = float(j.lower), float(j.upper)
        cj.effort, cj.velocity = float(j.effort), float(j.velocity)
        cj.armature, cj.friction = float(j.armature), float(j.friction)
        _body(cj.link, j.link)
    p.rho, p.g = float(env.rho), float(env.g)
    p.payload_mass = float(params.payload_mass)
    return p


def _gain_vector(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        return np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"gain '{name}': expected a scalar or {n} values, got shape {a.shape}")
    return a


def gains_from(gains, n: int) -> uvms_gains:
    """The C gains of a :class:`uvms_fmu.controllers.Gains` for n = 6 + m task axes (scalars are
    broadcast, as the controllers' _vec does)."""
    if not 1 <= n <= MAX_N:
        raise ValueError(f"n = {n}: the C core takes 1..{MAX_N} task axes (UVMS_MAX_N)")
    g = uvms_gains()
    for k in _GAIN_VECTORS:
        _put(getattr(g, k), _gain_vector(getattr(gains, k), n, k), k)
    g.obs_cross = float(gains.obs_cross)
    g.adaptive = 1 if gains.adaptive else 0
    return g


def ee_options_from(**kw) -> uvms_ee_options:
    """uvms_ee_options from EndEffectorPlanner's keyword arguments (defaults for the others)."""
    import inspect

    from .planner import EndEffectorPlanner

    sig = inspect.signature(EndEffectorPlanner.__init__).parameters
    o = uvms_ee_options()
    for k in _EE_OPTIONS:
        val = kw.pop(k, sig[k].default)
        setattr(o, k, float(val))
    if kw:
        raise ValueError(f"unknown EndEffectorPlanner options {sorted(kw)}")
    return o


def segments_from(segments) -> C.Array:
    """A uvms_segment array from planner.Segment objects."""
    segs = list(segments)
    if len(segs) > MAX_SEGMENTS:
        raise ValueError(f"{len(segs)} segments: the C core takes at most {MAX_SEGMENTS}")
    arr = (uvms_segment * max(len(segs), 1))()
    for i, s in enumerate(segs):
        if s.kind not in SEGMENT_KINDS:
            raise ValueError(f"segment kind {s.kind!r}: expected one of {sorted(SEGMENT_KINDS)}")
        arr[i] = uvms_segment(int(s.axis), SEGMENT_KINDS[s.kind], float(s.t0), float(s.T),
                              float(s.target), float(s.amplitude), float(s.omega), float(s.phase))
    return arr


# --------------------------------------------------------------------------- the library
def core_sources(core_dir: Path | None = None) -> list[Path]:
    core_dir = Path(core_dir) if core_dir is not None else CORE_DIR
    return sorted(p for p in core_dir.glob("*.c") if p.name not in NOT_CORE)


def build_test_library(out_dir, core_dir: Path | None = None, cc: str = "gcc") -> Path:
    """Compile fmus/core/*.c (without bench_core.c) with the core's warning flags into
    out_dir/libuvms_core_test.so, with the API visible (-DUVMS_BUILD_TEST). Returns its path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "libuvms_core_test.so"
    cmd = [cc, *CFLAGS, "-DUVMS_BUILD_TEST", "-shared", "-o", str(out),
           *map(str, core_sources(core_dir)), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"building the C core failed:\n{' '.join(cmd)}\n{res.stderr}")
    return out


def build_bench(out_dir, core_dir: Path | None = None, cc: str = "gcc") -> Path:
    """Compile fmus/core/bench_core.c with the core into out_dir/bench_core. Returns its path."""
    core_dir = Path(core_dir) if core_dir is not None else CORE_DIR
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / "bench_core"
    cmd = [cc, *CFLAGS, "-o", str(out), str(core_dir / "bench_core.c"),
           *map(str, core_sources(core_dir)), "-lm"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"building bench_core failed:\n{' '.join(cmd)}\n{res.stderr}")
    return out


_P = C.POINTER
_DP = _P(_D)
_MSG = [C.c_char_p, C.c_size_t]

_PROTOTYPES = {
    "uvms_sizeof": (C.c_size_t, [C.c_char_p]),
    "uvms_params_check": (_I, [_P(uvms_params)] + _MSG),
    "uvms_chain_build": (None, [_P(uvms_params), _P(uvms_chain)]),
    "uvms_crba": (None, [_P(uvms_chain), _DP, _DP]),
    "uvms_rnea": (None, [_P(uvms_chain), _DP, _DP, _DP, _DP, _DP, _DP, _DP]),
    "uvms_end_effector": (None, [_P(uvms_chain), _DP, _DP, _DP]),
    "uvms_ee_position_ned": (None, [_P(uvms_chain), _DP, _DP]),
    "uvms_allocation_matrix": (None, [_P(uvms_params), _DP]),
    "uvms_force_from_command": (_D, [_P(uvms_params), _D]),
    "uvms_command_from_force": (_D, [_P(uvms_params), _D]),
    "uvms_allocate": (None, [_DP, _I, _DP, _D, _D, _P(_I), _DP, _DP]),
    "uvms_plant_init": (_I, [_P(uvms_params), uvms_plant_switches, _P(uvms_plant_model)] + _MSG),
    "uvms_plant_dynamics": (_I, [_P(uvms_plant_model), _P(uvms_plant_state), _DP, _DP, _DP, _DP] + _MSG),
    "uvms_plant_step": (_I, [_P(uvms_plant_model), _P(uvms_plant_state), _D, _DP, _DP, _DP] + _MSG),
    "uvms_plant_trim": (_I, [_P(uvms_plant_model), _DP, _DP, _DP, _DP] + _MSG),
    "uvms_plant_ee_position_ned": (_I, [_P(uvms_plant_model), _DP, _DP]),
    "uvms_nominal_init": (_I, [_P(uvms_params), _P(uvms_nominal)] + _MSG),
    "uvms_nominal_task": (_I, [_P(uvms_nominal), _DP, _DP, _P(uvms_task)] + _MSG),
    "uvms_gains_default": (None, [_I, _P(uvms_gains)]),
    "uvms_ctrl_init": (_I, [_P(uvms_params), _P(uvms_gains), _I, _D, _P(uvms_ctrl),
                            _P(uvms_ctrl_state)] + _MSG),
    "uvms_ctrl_reset": (None, [_P(uvms_ctrl), _P(uvms_ctrl_state)]),
    "uvms_ctrl_step": (_I, [_P(uvms_ctrl), _P(uvms_ctrl_state), _P(uvms_ctrl_input), _D,
                            _P(uvms_ctrl_output)] + _MSG),
    "uvms_planner_traj_init": (_I, [_I, _DP, _I, _P(uvms_segment), _P(uvms_traj_planner)] + _MSG),
    "uvms_planner_traj_reference": (_I, [_P(uvms_traj_planner), _D, _DP, _DP, _DP] + _MSG),
    "uvms_ee_options_default": (None, [_P(uvms_ee_options)]),
    "uvms_planner_ee_init": (_I, [_P(uvms_params), _DP, _DP, _D, _D, _P(uvms_ee_options),
                                  _P(uvms_ee_planner), _P(uvms_ee_state)] + _MSG),
    "uvms_planner_ee_reset": (None, [_P(uvms_ee_planner), _P(uvms_ee_state)]),
    "uvms_planner_ee_step": (_I, [_P(uvms_ee_planner), _P(uvms_ee_state), _D, _D, _DP, _DP, _DP] + _MSG),
    "uvms_gauss_markov_std": (_D, [_D, _D, _D]),
    "uvms_gauss_markov_step": (_I, [_I, _DP, _DP, _DP, _DP, _DP, _DP, _D, _DP, _DP] + _MSG),
    "uvms_current_ned": (None, [_D, _D, _D, _DP]),
}


def load_library(path) -> C.CDLL:
    """Load a library built by :func:`build_test_library` and declare its prototypes."""
    lib = C.CDLL(str(path))
    for name, (res, args) in _PROTOTYPES.items():
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args
    return lib


def check_layout(lib) -> dict[str, tuple[int, int]]:
    """{name: (ctypes size, C size)} for every mirrored struct whose sizes differ (empty = OK)."""
    bad = {}
    for s in STRUCTS:
        c_size = lib.uvms_sizeof(s.__name__.encode())
        if c_size != C.sizeof(s):
            bad[s.__name__] = (C.sizeof(s), c_size)
    return bad


def dptr(a: np.ndarray):
    """A double* into a C-contiguous float64 numpy array (keep the array alive)."""
    if a.dtype != np.float64 or not a.flags.c_contiguous:
        raise ValueError("dptr: expected a C-contiguous float64 array")
    return a.ctypes.data_as(_DP)


# --------------------------------------------------------------------------- bench dump
DUMP_MAGIC = b"UVMSDMP1"


def dump_params(path, params, gains=None, controller: str = "dob", h: float = 0.01) -> Path:
    """Write the parameter file of fmus/core/bench_core.c: magic 'UVMSDMP1', uint32
    sizeof(uvms_params), uint32 sizeof(uvms_gains), the uvms_params bytes, the uvms_gains bytes,
    int32 controller type, float64 h (native byte order and layout: the same machine's compiler).

    params: a UVMSParams or a uvms_params; gains: a Gains, a uvms_gains or None (the defaults)."""
    from .controllers import Gains

    p = params if isinstance(params, uvms_params) else params_from_uvms(params)
    if gains is None:
        gains = Gains()
    g = gains if isinstance(gains, uvms_gains) else gains_from(gains, 6 + p.m)
    if controller not in CONTROLLER_TYPES:
        raise ValueError(f"controller {controller!r}: expected one of {sorted(CONTROLLER_TYPES)}")
    path = Path(path)
    with open(path, "wb") as fh:
        fh.write(DUMP_MAGIC)
        fh.write(struct.pack("=II", C.sizeof(uvms_params), C.sizeof(uvms_gains)))
        fh.write(bytes(p))
        fh.write(bytes(g))
        fh.write(struct.pack("=id", CONTROLLER_TYPES[controller], float(h)))
    return path
