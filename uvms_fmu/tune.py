"""`uvms tune`: gain tuning with scipy.optimize, the same procedure for every controller.

    res = tune(["dob", "pid"], ("exp1_heading_calm", "exp2_end_effector_calm"), budget=24)
    write_parameter_files(res, "build/tuned")         # build/tuned/dob.toml, build/tuned/pid.toml
    controller, overrides = read_parameter_file("build/tuned/dob.toml")

The search space of each controller is a few *knobs* (uvms_fmu.tuning's gain families, opened up):
the bandwidth w (rad/s), shared by every controller, and the ratios the grid protocol keeps fixed:

    dob          w, sigma / w, K_bw / w    (C1 = 2 w, C2 = w^2, Kp = w, phi = 0.05)
    no_observer  w, sigma / w              (the law without its observer has no K_bw)
    smc          w, Ks / w                 (lambda = w, phi = 0: the sign function)
    smc_bl       w, Ks / w                 (lambda = w, phi = 0.05)
    pid          w                         (triple pole at -w; the controller has no other gain)

The procedure is the same for every controller:
- the same bounds: w in [0.3, 8] rad/s; every ratio within [1/4, 4] x its grid-protocol value;
- the same start: w = 1 rad/s and the grid protocol's ratios (docs/controllers.md section 7);
- the same optimiser and budget: scipy.optimize.minimize(method="COBYQA") in normalised
  log-coordinates (each knob's log-range mapped to [0, 1]), stopped after exactly `budget` cost
  evaluations (the best evaluated point is kept);
- the same cost: the sum over the scenarios of `weighted_cost` (the co-simulation of the FMUs,
  uvms_fmu.cosim): sum_i RMS(e_i) / scale_i (5 cm, 2 deg) + w_chatter * chattering index (1/s)
  + w_effort * mean total thrust (N), the grid protocol's cost (uvms_fmu.tuning.cost) with its
  weights 0.02 and 0.002 by default. A run that fails or diverges costs PENALTY.

The result is written as one parameter file per controller (`<controller>.toml`): a table
`[fmu.parameters]` with `controller_type` and every gain of the UVMSController FMU by its FMU name
(`C1[1]` .. `C1[n]`, ..., `obs_cross`, `adaptive`). That table is accepted unchanged by the FMU
(Slave.initialize), by the co-simulation (`read_parameter_file` -> gain overrides for
`Scenario.make_gains`, or `uvms campaign` with `gains = "<folder>"`) and by the gateway (paste it
as the gateway TOML's `[fmu.parameters]`, adding `h`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError, UVMSError

SCENARIOS = ("exp1_heading_calm", "exp2_end_effector_calm")
BUDGET = 24
PENALTY = 1.0e4
W_BOUNDS = (0.3, 8.0)
W_START = 1.0
RATIO_SPAN = 4.0  # every ratio within [x0 / 4, 4 x0]


@dataclass(frozen=True)
class Weights:
    """Weights of the cost (the grid protocol's by default, uvms_fmu.tuning.cost)."""

    position_scale: float = 0.05  # m
    angle_scale: float = math.radians(2)  # rad, vehicle angles and joints
    chatter: float = 0.02  # per (1/s) of chattering index
    effort: float = 0.002  # per N of mean total thrust


def weighted_cost(run, weights: Weights = Weights()) -> float:
    """J = sum_i RMS(e_i) / scale_i + w_chatter * chatter + w_effort * mean |thrust| sum; inf if
    the run diverged (non-finite error or more than 5 m off)."""
    from .metrics import chattering_index

    if not np.all(np.isfinite(run.e)) or np.max(np.abs(run.e[:, 0:3])) > 5.0:
        return math.inf
    n = run.e.shape[1]
    scale = np.array([weights.position_scale] * 3 + [weights.angle_scale] * (n - 3))
    rms = np.sqrt(np.mean(run.e ** 2, axis=0))
    effort = float(np.mean(np.sum(np.abs(run.thrust), axis=1)))
    return float(np.sum(rms / scale) + weights.chatter * chattering_index(run) + weights.effort * effort)


# --------------------------------------------------------------------------- knobs
@dataclass(frozen=True)
class Knob:
    name: str
    lo: float
    hi: float
    start: float


def knobs(controller: str) -> tuple[Knob, ...]:
    """The controller's search space (same w bounds and start for all; ratios +-4x the grid's)."""
    from .controllers import CONTROLLERS

    w = Knob("w", W_BOUNDS[0], W_BOUNDS[1], W_START)

    def ratio(name, x0):
        return Knob(name, x0 / RATIO_SPAN, x0 * RATIO_SPAN, x0)

    table = {"dob": (w, ratio("sigma_ratio", 0.05), ratio("K_ratio", 4.0)),
             "no_observer": (w, ratio("sigma_ratio", 0.05)),
             "smc": (w, ratio("Ks_ratio", 0.3)),
             "smc_bl": (w, ratio("Ks_ratio", 0.3)),
             "pid": (w,)}
    if controller not in table:
        raise UVMSError(f"controller '{controller}': expected one of {sorted(CONTROLLERS)}")
    return table[controller]


def gains_of(controller: str, values: dict) -> dict:
    """Gain overrides (uvms_fmu.controllers.Gains fields) of the knob values."""
    from .tuning import family

    w = values["w"]
    g = family(controller, w)
    g.pop("cost", None)
    if "sigma_ratio" in values:
        g["sigma"] = values["sigma_ratio"] * w
    if "K_ratio" in values:
        g["K_bw"] = values["K_ratio"] * w
    if "Ks_ratio" in values:
        g["smc_Ks"] = values["Ks_ratio"] * w
    if controller == "no_observer":
        g.pop("K_bw", None)  # unused without the observer
    return g


def _to_values(ks, u) -> dict:
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    return {k.name: float(math.exp(math.log(k.lo) + ui * (math.log(k.hi) - math.log(k.lo))))
            for k, ui in zip(ks, u)}


def _to_u(ks) -> np.ndarray:
    return np.array([(math.log(k.start) - math.log(k.lo)) / (math.log(k.hi) - math.log(k.lo)) for k in ks])


# --------------------------------------------------------------------------- the search
@dataclass
class TuneResult:
    controller: str
    knobs: dict  # best knob values
    gains: dict  # the Gains overrides
    cost: float
    evaluations: int
    history: list = field(default_factory=list)  # [(knob values, cost)] in evaluation order
    scenarios: tuple = ()


class _Exhausted(Exception):
    pass


def evaluate(controller: str, gains: dict, scenarios, duration=None, fmu_dir=None,
             weights: Weights = Weights()) -> float:
    """Sum over the scenarios of weighted_cost of one co-simulation each (PENALTY if one fails)."""
    from .cosim import run

    J = 0.0
    for sc in scenarios:
        try:
            r = run(sc, controller, gains=sc.make_gains(overrides=gains), duration=duration, fmu_dir=fmu_dir,
                    truth=False, build_missing=False)
            c = weighted_cost(r, weights)
        except UVMSError:
            c = math.inf
        J += c if math.isfinite(c) else PENALTY
    return J


def tune_one(controller: str, scenarios, budget: int = BUDGET, duration=None, fmu_dir=None,
             weights: Weights = Weights(), progress=None, cost_fn=None) -> TuneResult:
    """The same procedure for every controller (see the module doc). cost_fn(controller, gains)
    replaces the co-simulation (tests of the procedure itself)."""
    from scipy.optimize import Bounds, minimize

    if not (isinstance(budget, int) and budget >= 1):
        raise UVMSError(f"--budget: expected an integer >= 1, got {budget!r}")
    ks = knobs(controller)
    hist: list = []
    cache: dict = {}

    def f(u):
        vals = _to_values(ks, u)
        key = tuple(round(v, 12) for v in vals.values())
        if key in cache:
            return cache[key]
        if len(hist) >= budget:
            raise _Exhausted
        g = gains_of(controller, vals)
        J = cost_fn(controller, g) if cost_fn else evaluate(controller, g, scenarios, duration, fmu_dir, weights)
        hist.append((vals, J))
        cache[key] = J
        if progress:
            shown = ", ".join(f"{k} = {v:.4g}" for k, v in vals.items())
            progress(f"tune {controller:12s} [{len(hist):3d}/{budget}] {shown}: cost {J:.5g}")
        return J

    u0 = _to_u(ks)
    try:
        if len(ks) == 1:  # COBYQA needs n >= 1 too, but a bounded scalar search is its 1-D analogue
            from scipy.optimize import minimize_scalar

            f(u0)
            minimize_scalar(lambda x: f([x]), bounds=(0.0, 1.0), method="bounded",
                            options={"xatol": 1e-3, "maxiter": budget})
        else:
            minimize(f, u0, method="COBYQA", bounds=Bounds(np.zeros(len(ks)), np.ones(len(ks))),
                     options={"maxfev": budget, "initial_tr_radius": 0.25, "final_tr_radius": 1e-3})
    except _Exhausted:
        pass
    best = min(range(len(hist)), key=lambda i: hist[i][1])
    vals, J = hist[best]
    return TuneResult(controller, vals, gains_of(controller, vals), J, len(hist), hist,
                      tuple(s.name for s in scenarios))


def tune(controllers, scenarios=SCENARIOS, budget: int = BUDGET, duration=None, fmu_dir=None,
         weights: Weights = Weights(), progress=print) -> dict[str, TuneResult]:
    from .cosim import ensure_fmus
    from .scenario import load_scenario

    scs = [load_scenario(s) for s in scenarios]
    for sc in scs:
        ensure_fmus(sc.vehicle.source, sc.arm.source, 2, fmu_dir, True, progress)
    return {c: tune_one(c, scs, budget, duration, fmu_dir, weights, progress) for c in controllers}


# --------------------------------------------------------------------------- parameter files
def controller_parameters(controller: str, gains, n: int) -> dict:
    """{UVMSController FMU parameter name: value}: controller_type and every gain, per axis."""
    from .controllers import _vec
    from .fmu.variables import CONTROLLER_TYPES, GAIN_SPECS

    out = {"controller_type": CONTROLLER_TYPES.index(controller)}
    for f, *_ in GAIN_SPECS:
        v = getattr(gains, f)
        if f == "adaptive":
            out[f] = bool(v)
        elif f == "obs_cross":
            out[f] = float(v)
        else:
            for i, x in enumerate(_vec(v, n, f)):
                out[f"{f}[{i + 1}]"] = float(x)
    return out


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def write_parameter_file(path, controller: str, gains, n: int, header: str = "") -> Path:
    """Write `[fmu.parameters]` (controller_type + every gain by its FMU name) to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += ["# The UVMSController FMU's parameters: accepted by the FMU, by the co-simulation",
              "# (uvms_fmu.tune.read_parameter_file, `uvms campaign` gains = \"<folder>\") and by the gateway",
              "# (as the [fmu.parameters] table of its TOML; add h there).", "", "[fmu.parameters]"]
    for k, v in controller_parameters(controller, gains, n).items():
        key = k if k.replace("_", "").isalnum() else f'"{k}"'
        lines.append(f"{key} = {_toml_value(v)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_parameter_files(results: dict[str, TuneResult], out, note: str = "") -> list[Path]:
    from .scenario import load_scenario

    out = Path(out)
    paths = []
    for c, r in results.items():
        sc = load_scenario(r.scenarios[0]) if r.scenarios else load_scenario(SCENARIOS[0])
        gains = sc.make_gains(overrides=r.gains)
        knob_text = ", ".join(f"{k} = {v:.6g}" for k, v in r.knobs.items())
        header = (f"Tuned gains of `{c}`, written by `uvms tune` (uvms_fmu/tune.py). {note}\n"
                  f"knobs: {knob_text}; cost {r.cost:.6g} after {r.evaluations} evaluations")
        paths.append(write_parameter_file(out / f"{c}.toml", c, gains, sc.arm.n_joints + 6, header))
    return paths


def read_parameter_file(path) -> tuple[str, dict]:
    """(controller name, Gains overrides) of a parameter file; ConfigError naming the field."""
    from .fmu.variables import CONTROLLER_TYPES, GAIN_SPECS
    from .preset import _read_toml

    path = Path(path)
    src = str(path)
    data = _read_toml(path)
    p = data.get("fmu", {}).get("parameters") if isinstance(data.get("fmu"), dict) else None
    if not isinstance(p, dict):
        raise ConfigError(src, "fmu.parameters", "a table [fmu.parameters]", p)
    ct = p.get("controller_type")
    if not (isinstance(ct, int) and not isinstance(ct, bool) and 0 <= ct < len(CONTROLLER_TYPES)):
        raise ConfigError(src, "fmu.parameters.controller_type",
                          f"an integer 0..{len(CONTROLLER_TYPES) - 1} ({', '.join(CONTROLLER_TYPES)})", ct)
    specs = {f for f, *_ in GAIN_SPECS}
    vec: dict[str, dict[int, float]] = {}
    out: dict = {}
    for k, v in p.items():
        fld = f"fmu.parameters.{k}"
        if k in ("controller_type", "h"):
            continue
        base, _, idx = k.partition("[")
        if base not in specs:
            raise ConfigError(src, fld, f"controller_type, h or a gain of UVMSController ({sorted(specs)})", k)
        if base == "adaptive":
            if not isinstance(v, bool):
                raise ConfigError(src, fld, "true or false", v)
            out[base] = v
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ConfigError(src, fld, "a finite number >= 0", v)
        if base == "obs_cross":
            out[base] = float(v)
            continue
        if not (idx.endswith("]") and idx[:-1].isdigit() and int(idx[:-1]) >= 1):
            raise ConfigError(src, fld, f"an indexed name such as '{base}[1]'", k)
        vec.setdefault(base, {})[int(idx[:-1])] = float(v)
    for base, d in vec.items():
        n = max(d)
        if sorted(d) != list(range(1, n + 1)):
            missing = [i for i in range(1, n + 1) if i not in d]
            raise ConfigError(src, f"fmu.parameters.{base}[{missing[0]}]", f"every index 1..{n}", "missing")
        vals = [d[i] for i in range(1, n + 1)]
        out[base] = vals[0] if all(x == vals[0] for x in vals) else vals
    return CONTROLLER_TYPES[ct], out
