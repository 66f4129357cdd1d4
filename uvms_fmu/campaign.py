"""Monte Carlo robustness campaigns: many closed-loop co-simulations of the FMUs, on Dask.

    spec  = load_spec("campaigns/paper_experiments.toml")     # SPEC (TOML) -> CampaignSpec
    tasks = make_tasks(spec)                                   # one per (sample, scenario, controller)
    stats = execute(spec, tasks, workers=2)                    # Dask LocalCluster (or scheduler=...)
    rows  = read_table(spec.table_path)                        # every task's parameters and metrics

A *sample* is one draw of the spec's distributions (current, model mismatch, payload, sensor noise,
a failed thruster) plus one random seed for the plant's current and sensor noise. Every sample is
run for every scenario and every controller of the spec, with the same parameters and the same seed:
the comparison between controllers is paired. Each run is `uvms_fmu.cosim.run` (the planner,
controller and plant FMUs through fmpy), summarised by `uvms_fmu.metrics.summary` and the tuning
cost (`uvms_fmu.tuning.cost`).

Reproducible and resumable:
- sample i's parameters depend only on (seed, i, the parameter's name): a campaign with more samples
  or one more distribution keeps the other draws;
- every task has a key, a hash of everything its result depends on (the scenario file's content,
  the controller, the gains, the sampled parameters and seed, duration, FMI version); finished tasks
  are appended, one JSON line each, to `<out>/<name>.samples.jsonl`; a run skips the keys already
  there, so an interrupted campaign continues where it stopped (a half-written last line, from a
  kill, is dropped); the keys in the table count as finished too (a kept table without its log);
- the table `<out>/<name>.csv` is rewritten from the JSON lines after each run, ordered by
  scenario, controller and sample (the spec's order), so it does not depend on the engine, the
  number of workers or the completion order. Timing is kept in the JSON lines only.

Spec (units SI except fields ending in `_deg`; the reference is docs/campaigns.md):

    [campaign]   name, description, scenarios (list of names or files), controllers (list),
                 samples (> 0), seed (>= 0), duration (s, optional override), gains ("tuned":
                 tuned_gains.toml as `uvms compare` | "scenario": the scenarios' own | a folder of
                 `uvms tune` parameter files), fmi (2 | 3), truth (d_true and the observer metrics)
    [distributions]   parameter = number | string | {dist = "uniform", low, high}
                 | {dist = "normal", mean, std, low?, high?}  (clipped to [low, high])
                 | {dist = "lognormal", median, sigma} | {dist = "choice", values, weights?}
                 | {dist = "fixed", value}
    [thresholds.<scenario name>]   metric = limit (a run succeeds when every metric <= its limit;
                 `_deg` after a metric's name gives its limit in degrees)
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import ConfigError, UVMSError

FORMAT = "uvms_fmu.campaign/2"
DISTRIBUTIONS = ("fixed", "uniform", "normal", "lognormal", "choice")
CONNECT_TIMEOUT = "10s"  # to an existing Dask scheduler


# --------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Param:
    unit: str
    lo: float  # allowed range of the parameter (inclusive unless lo_open)
    hi: float
    description: str
    lo_open: bool = False
    kind: str = "number"  # number | thruster


#: Every parameter a campaign can sample, with its unit and allowed range.
PARAMETERS: dict[str, Param] = {
    "current_speed": Param("m/s", 0.0, 2.0, "mean current speed Vc"),
    "current_direction_deg": Param("deg", -180.0, 180.0,
                                   "mean horizontal flow angle beta_c (from north towards east)"),
    "current_alpha_deg": Param("deg", -90.0, 90.0, "mean vertical flow angle alpha_c (positive: down)"),
    "current_mu": Param("1/s", 0.0, math.inf, "Gauss-Markov inverse time constant of speed and angles"),
    "current_noise_speed": Param("(m/s)^2/s", 0.0, math.inf, "Gauss-Markov white-noise intensity of the speed"),
    "current_noise_angle": Param("rad^2/s", 0.0, math.inf, "Gauss-Markov white-noise intensity of both angles"),
    "damping_scale": Param("1", 0.0, math.inf, "controller's model: vehicle damping x this (plant: x 1)"),
    "added_mass_scale": Param("1", 0.0, math.inf, "controller's model: vehicle added mass x this",
                              lo_open=True),
    "payload_mass": Param("kg", 0.0, 10.0, "point mass in the jaws from t = 0 (plant only; no volume)"),
    "noise_position": Param("m", 0.0, math.inf, "sensor noise std of x, y, z"),
    "noise_attitude_deg": Param("deg", 0.0, math.inf, "sensor noise std of roll, pitch, yaw"),
    "noise_velocity": Param("m/s", 0.0, math.inf, "sensor noise std of u, v, w"),
    "noise_rate_deg": Param("deg/s", 0.0, math.inf, "sensor noise std of p, q, r"),
    "noise_joint_deg": Param("deg", 0.0, math.inf, "sensor noise std of every joint angle"),
    "noise_joint_rate_deg": Param("deg/s", 0.0, math.inf, "sensor noise std of every joint rate"),
    "failed_thruster": Param("", 0.0, 0.0, "thruster that fails ('none' or a thruster name)",
                             kind="thruster"),
    "failure_time": Param("s", 0.0, math.inf, "time of the thruster failure (default 10 s)"),
    "failure_detect_delay": Param("s", 0.0, math.inf,
                                  "delay before the controller excludes the thruster (default 0.2 s)"),
}
DEFAULT_FAILURE_TIME = 10.0
DEFAULT_DETECT_DELAY = 0.2


@dataclass(frozen=True)
class Distribution:
    name: str  # the parameter
    dist: str
    args: dict

    def support(self) -> tuple[float, float]:
        a = self.args
        if self.dist == "fixed":
            return a["value"], a["value"]
        if self.dist == "uniform":
            return a["low"], a["high"]
        if self.dist == "normal":
            return a.get("low", -math.inf), a.get("high", math.inf)
        if self.dist == "lognormal":
            return (a["median"], a["median"]) if a["sigma"] == 0 else (0.0, math.inf)
        return min(a["values"]), max(a["values"])

    def draw(self, rng: np.random.Generator):
        a = self.args
        if self.dist == "fixed":
            return a["value"]
        if self.dist == "uniform":
            return float(rng.uniform(a["low"], a["high"]))
        if self.dist == "normal":
            x = float(rng.normal(a["mean"], a["std"]))
            return float(min(max(x, a.get("low", -math.inf)), a.get("high", math.inf)))
        if self.dist == "lognormal":
            return float(a["median"] * math.exp(a["sigma"] * rng.standard_normal()))
        values, w = a["values"], np.asarray(a["weights"], float)
        return values[int(rng.choice(len(values), p=w / w.sum()))]


# --------------------------------------------------------------------------- the spec
@dataclass(frozen=True)
class CampaignSpec:
    name: str
    description: str
    source: str
    scenarios: tuple[str, ...]  # resolved scenario files
    scenario_names: tuple[str, ...]
    controllers: tuple[str, ...]
    samples: int
    seed: int
    duration: float | None
    gains: str  # "tuned" | "scenario" | a folder of parameter files
    fmi: int
    truth: bool
    distributions: tuple[Distribution, ...]
    thresholds: dict = field(default_factory=dict)  # {scenario name: {metric: limit (SI)}}
    out: Path = Path("campaigns/results")

    @property
    def table_path(self) -> Path:
        return self.out / f"{self.name}.csv"

    @property
    def log_path(self) -> Path:
        return self.out / f"{self.name}.samples.jsonl"

    @property
    def parameter_names(self) -> list[str]:
        return [d.name for d in self.distributions]

    def canonical(self) -> dict:
        """What the results depend on (thresholds and the output folder do not)."""
        return {"format": FORMAT, "scenarios": [_file_hash(s) for s in self.scenarios],
                "controllers": list(self.controllers), "samples": self.samples, "seed": self.seed,
                "duration": self.duration, "gains": self.gains, "fmi": self.fmi, "truth": self.truth,
                "distributions": [[d.name, d.dist, d.args] for d in self.distributions]}

    @property
    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.canonical(), sort_keys=True).encode()).hexdigest()[:16]


def _file_hash(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _metric_keys(axis_names: list[str]) -> set[str]:
    keys = {f"{p}_{a}" for p in ("rms", "max", "settle", "obs_rms") for a in axis_names}
    return keys | {"ee_final", "ee_rms", "ee_max", "effort_mean", "effort_rms", "effort_energy",
                   "chatter", "cost"}


def _parse_distribution(src: str, name: str, raw, thrusters: list[str]) -> Distribution:
    fld = f"distributions.{name}"
    if name not in PARAMETERS:
        raise ConfigError(src, fld, f"a parameter name, one of {sorted(PARAMETERS)}", name)
    p = PARAMETERS[name]
    if not isinstance(raw, dict):  # a bare value: fixed
        raw = {"dist": "fixed", "value": raw}
    raw = dict(raw)
    dist = raw.pop("dist", None)
    if dist not in DISTRIBUTIONS:
        raise ConfigError(src, f"{fld}.dist", f"one of {list(DISTRIBUTIONS)}", dist)
    need = {"fixed": ("value",), "uniform": ("low", "high"), "normal": ("mean", "std"),
            "lognormal": ("median", "sigma"), "choice": ("values",)}[dist]
    optional = {"normal": ("low", "high"), "choice": ("weights",)}.get(dist, ())
    for k in need:
        if k not in raw:
            raise ConfigError(src, f"{fld}.{k}", f"a value (missing; dist = '{dist}' needs {list(need)})", None)
    for k in raw:
        if k not in need + optional:
            raise ConfigError(src, f"{fld}.{k}", f"one of the keys of dist = '{dist}': "
                              f"{list(need + optional)}", k)
    if p.kind == "thruster":
        allowed = ["none"] + thrusters
        if dist == "fixed":
            raw = {"values": [raw["value"]], "weights": [1.0]}
            dist = "choice"
        if dist != "choice":
            raise ConfigError(src, f"{fld}.dist", "'choice' (or a fixed thruster name)", dist)
        vals = raw["values"]
        if not isinstance(vals, list) or not vals:
            raise ConfigError(src, f"{fld}.values", f"a non-empty list of names from {allowed}", vals)
        for v in vals:
            if v not in allowed:
                raise ConfigError(src, f"{fld}.values", f"names from {allowed}", v)
    else:
        for k, v in raw.items():
            if k in ("values", "weights"):
                continue
            if not _is_number(v):
                raise ConfigError(src, f"{fld}.{k}", "a finite number", v)
            raw[k] = float(v)
        if dist == "uniform" and not raw["low"] <= raw["high"]:
            raise ConfigError(src, f"{fld}.high", f"a number >= low ({raw['low']:g})", raw["high"])
        if dist == "normal" and not raw["std"] >= 0:
            raise ConfigError(src, f"{fld}.std", "a number >= 0", raw["std"])
        if dist == "normal" and raw.get("low", -math.inf) > raw.get("high", math.inf):
            raise ConfigError(src, f"{fld}.high", f"a number >= low ({raw['low']:g})", raw["high"])
        if dist == "lognormal" and not (raw["median"] > 0 and raw["sigma"] >= 0):
            bad = "median" if not raw["median"] > 0 else "sigma"
            raise ConfigError(src, f"{fld}.{bad}", "a number > 0" if bad == "median" else "a number >= 0",
                              raw[bad])
        if dist == "choice":
            vals = raw["values"]
            if not isinstance(vals, list) or not vals or not all(_is_number(v) for v in vals):
                raise ConfigError(src, f"{fld}.values", "a non-empty list of finite numbers", vals)
            raw["values"] = [float(v) for v in vals]
    if dist == "choice":
        n = len(raw["values"])
        w = raw.get("weights", [1.0] * n)
        if (not isinstance(w, list) or len(w) != n or not all(_is_number(x) and x >= 0 for x in w)
                or not sum(w) > 0):
            raise ConfigError(src, f"{fld}.weights", f"{n} numbers >= 0 with a positive sum", w)
        raw["weights"] = [float(x) for x in w]
    d = Distribution(name, dist, raw)
    if p.kind == "number":
        lo, hi = d.support()
        ok_lo = lo > p.lo if p.lo_open else lo >= p.lo
        if not (ok_lo and hi <= p.hi):
            rng = f"{'(' if p.lo_open else '['}{p.lo:g}, {p.hi:g}]"
            raise ConfigError(src, fld, f"a distribution within {rng} {p.unit} ({p.description})"
                              + ("; give low/high to clip a normal" if dist == "normal" else ""),
                              f"values in [{lo:g}, {hi:g}]")
    return d


def load_spec(path, out: Path | None = None) -> CampaignSpec:
    """Read and validate a campaign SPEC (TOML). Every error is a ConfigError naming the field."""
    from .controllers import CONTROLLERS
    from .preset import _read_toml
    from .scenario import load_scenario, resolve_scenario

    path = Path(path)
    src = str(path)
    data = _read_toml(path)
    for k in data:
        if k not in ("campaign", "distributions", "thresholds"):
            raise ConfigError(src, k, "one of the tables [campaign], [distributions], [thresholds]", k)
    c = data.get("campaign")
    if not isinstance(c, dict):
        raise ConfigError(src, "campaign", "a table [campaign]", c)
    known = ("name", "description", "scenarios", "controllers", "samples", "seed", "duration", "gains",
             "fmi", "truth")
    for k in c:
        if k not in known:
            raise ConfigError(src, f"campaign.{k}", f"one of {list(known)}", k)

    def get(k, check, expected, default=ConfigError):
        if k not in c:
            if default is ConfigError:
                raise ConfigError(src, f"campaign.{k}", f"{expected} (missing)", None)
            return default
        if not check(c[k]):
            raise ConfigError(src, f"campaign.{k}", expected, c[k])
        return c[k]

    name = get("name", lambda v: isinstance(v, str) and v and all(ch.isalnum() or ch in "_-." for ch in v),
               "a non-empty name of letters, digits, '_', '-', '.'")
    desc = get("description", lambda v: isinstance(v, str), "a string", name)
    scen = get("scenarios", lambda v: isinstance(v, list) and v and all(isinstance(x, str) and x for x in v),
               "a non-empty list of scenario names or files")
    if len(set(scen)) != len(scen):
        raise ConfigError(src, "campaign.scenarios", "distinct scenarios", scen)
    ctrls = get("controllers", lambda v: isinstance(v, list) and v and all(isinstance(x, str) for x in v),
                "a non-empty list of controller names", list(CONTROLLERS))
    for x in ctrls:
        if x not in CONTROLLERS:
            raise ConfigError(src, "campaign.controllers", f"names from {list(CONTROLLERS)}", x)
    if len(set(ctrls)) != len(ctrls):
        raise ConfigError(src, "campaign.controllers", "distinct controllers", ctrls)
    samples = get("samples", lambda v: isinstance(v, int) and not isinstance(v, bool) and v > 0,
                  "an integer > 0")
    seed = get("seed", lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 0,
               "an integer >= 0")
    duration = get("duration", lambda v: _is_number(v) and v > 0, "a duration > 0 (s)", None)
    gains = get("gains", lambda v: isinstance(v, str) and v, "'tuned', 'scenario' or a folder of "
                "`uvms tune` parameter files", "tuned")
    if gains not in ("tuned", "scenario"):
        gdir = Path(gains) if Path(gains).is_absolute() else path.parent / gains
        if not gdir.is_dir():
            raise ConfigError(src, "campaign.gains", "'tuned', 'scenario' or an existing folder of "
                              "`uvms tune` parameter files", gains)
        gains = str(gdir.resolve())
    fmi = get("fmi", lambda v: v in (2, 3) and not isinstance(v, bool), "2 or 3", 2)
    truth = get("truth", lambda v: isinstance(v, bool), "true or false", False)

    files, names, thrusters, axes = [], [], None, {}
    for s in scen:
        try:
            f = resolve_scenario(s if Path(s).is_absolute() or not (path.parent / s).exists()
                                 else path.parent / s)
            sc = load_scenario(f)
        except ConfigError as exc:
            raise ConfigError(src, "campaign.scenarios", f"loadable scenarios ({exc})", s) from None
        files.append(str(Path(f).resolve()))
        names.append(sc.name)
        axes[sc.name] = sc.axis_names
        th = [t.name for t in sc.vehicle.thrusters]
        thrusters = th if thrusters is None else [t for t in thrusters if t in th]
    if len(set(names)) != len(names):
        raise ConfigError(src, "campaign.scenarios", "scenarios with distinct names", names)

    dists = data.get("distributions", {})
    if not isinstance(dists, dict):
        raise ConfigError(src, "distributions", "a table [distributions]", dists)
    distributions = tuple(_parse_distribution(src, k, v, thrusters) for k, v in dists.items())
    dn = {d.name for d in distributions}
    if "payload_mass" in dn:
        from .cosim import check_supported
        from .scenario import EventSpec

        try:
            check_supported(replace(sc, events=(EventSpec("payload", 0.0, mass=1.0),)))
        except UVMSError as exc:
            raise ConfigError(src, "distributions.payload_mass", "a co-simulation that can set the plant's "
                              "payload_mass (payload events)", str(exc)) from None
    for k in ("failure_time", "failure_detect_delay"):
        if k in dn and "failed_thruster" not in dn:
            raise ConfigError(src, f"distributions.{k}", "a failed_thruster distribution beside it", None)

    thresholds = {}
    th = data.get("thresholds", {})
    if not isinstance(th, dict):
        raise ConfigError(src, "thresholds", "a table [thresholds.<scenario name>]", th)
    for sname, table in th.items():
        if sname not in names:
            raise ConfigError(src, f"thresholds.{sname}", f"a scenario name of the campaign, one of {names}", sname)
        if not isinstance(table, dict) or not table:
            raise ConfigError(src, f"thresholds.{sname}", "a table of metric = limit", table)
        keys = _metric_keys(axes[sname])
        lims = {}
        for k, v in table.items():
            metric, deg = (k[:-4], True) if k.endswith("_deg") else (k, False)
            if metric not in keys:
                raise ConfigError(src, f"thresholds.{sname}.{k}", "a metric of uvms_fmu.metrics.summary "
                                  "(e.g. rms_psi_deg, max_theta_deg, ee_final, chatter) or cost", k)
            if not (_is_number(v) and v >= 0):
                raise ConfigError(src, f"thresholds.{sname}.{k}", "a finite limit >= 0", v)
            lims[metric] = math.radians(v) if deg else float(v)
        thresholds[sname] = lims
    out = Path(out) if out is not None else path.parent / "results"
    return CampaignSpec(name, desc, src, tuple(files), tuple(names), tuple(ctrls), samples, seed, duration,
                        gains, fmi, truth, distributions, thresholds, out)


# --------------------------------------------------------------------------- sampling
def _stream(seed: int, sample: int, name: str) -> np.random.Generator:
    return np.random.default_rng([seed, sample, zlib.crc32(name.encode())])


def draw_sample(spec: CampaignSpec, i: int) -> tuple[dict, int]:
    """(parameters, seed) of sample i: each parameter from its own stream (seed, i, name)."""
    params = {d.name: d.draw(_stream(spec.seed, i, d.name)) for d in spec.distributions}
    seed = int(_stream(spec.seed, i, "<seed>").integers(0, 2 ** 31 - 1))
    return params, seed


def apply_sample(sc, params: dict, seed: int):
    """The scenario `sc` with the sampled parameters (see PARAMETERS) and seed."""
    from .currents import CurrentParams
    from .scenario import EventSpec, SensorNoise

    sc = replace(sc, seed=int(seed))
    cur_keys = [k for k in params if k.startswith("current_")]
    if cur_keys:
        base = sc.current or CurrentParams(mean_speed=0.0)
        speed = params.get("current_speed", base.mean_speed)
        beta = math.radians(params["current_direction_deg"]) if "current_direction_deg" in params else base.mean_beta
        alpha = math.radians(params["current_alpha_deg"]) if "current_alpha_deg" in params else base.mean_alpha
        mu = (params["current_mu"],) * 3 if "current_mu" in params else base.mu
        q = list(base.q)
        if "current_noise_speed" in params:
            q[0] = params["current_noise_speed"]
        if "current_noise_angle" in params:
            q[1] = q[2] = params["current_noise_angle"]
        bound = base.angle_bound
        if "current_direction_deg" in params or "current_alpha_deg" in params:
            bound = math.pi
        sc = replace(sc, current=CurrentParams(
            mean_speed=speed, mean_alpha=alpha, mean_beta=beta, mu=tuple(mu), q=tuple(q),
            speed_bounds=(min(base.speed_bounds[0], speed), max(base.speed_bounds[1], 2 * speed)),
            angle_bound=bound))
    if "damping_scale" in params:
        sc = replace(sc, nominal_damping_scale=sc.nominal_damping_scale * params["damping_scale"])
    if "added_mass_scale" in params:
        sc = replace(sc, nominal_added_mass_scale=sc.nominal_added_mass_scale * params["added_mass_scale"])
    events = list(sc.events)
    if params.get("payload_mass", 0.0) > 0:  # the plant's payload_mass from t = 0 (the controller's model: none)
        events.insert(0, EventSpec("payload", 0.0, mass=float(params["payload_mass"])))
    s = sc.sensors
    eta, nu = s.eta.copy(), s.nu.copy()
    if "noise_position" in params:
        eta[0:3] = params["noise_position"]
    if "noise_attitude_deg" in params:
        eta[3:6] = math.radians(params["noise_attitude_deg"])
    if "noise_velocity" in params:
        nu[0:3] = params["noise_velocity"]
    if "noise_rate_deg" in params:
        nu[3:6] = math.radians(params["noise_rate_deg"])
    qn = math.radians(params["noise_joint_deg"]) if "noise_joint_deg" in params else s.q
    qdn = math.radians(params["noise_joint_rate_deg"]) if "noise_joint_rate_deg" in params else s.qdot
    sc = replace(sc, sensors=SensorNoise(eta, nu, qn, qdn))
    th = params.get("failed_thruster", "none")
    if th != "none":
        names = [t.name for t in sc.vehicle.thrusters]
        ev = EventSpec("thruster_failure", float(params.get("failure_time", DEFAULT_FAILURE_TIME)),
                       thruster=names.index(th),
                       detect_delay=float(params.get("failure_detect_delay", DEFAULT_DETECT_DELAY)))
        events.append(ev)
    return replace(sc, events=tuple(events))


# --------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class Task:
    key: str
    sample: int
    scenario: str  # file
    scenario_name: str
    controller: str
    params: dict
    seed: int
    gains: dict  # overrides of the scenario's gains
    duration: float | None
    fmi: int
    fmu_dir: str | None
    truth: bool


def _jsonable(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def gain_overrides(spec: CampaignSpec, controller: str) -> dict:
    """The gains every run of `controller` uses on top of the scenario's: spec.gains decides."""
    if spec.gains == "scenario":
        return {}
    if spec.gains == "tuned":
        from .tuning import load_tuned

        return _jsonable(load_tuned(controller))
    from .tune import read_parameter_file

    f = Path(spec.gains) / f"{controller}.toml"
    if not f.exists():
        raise ConfigError(spec.source, "campaign.gains", f"a folder with {controller}.toml "
                          f"(written by `uvms tune`)", str(f))
    got, overrides = read_parameter_file(f)
    if got != controller:
        raise ConfigError(str(f), "fmu.parameters.controller_type", f"the controller {controller!r}", got)
    return _jsonable(overrides)


def make_tasks(spec: CampaignSpec, fmu_dir: Path | None = None) -> list[Task]:
    """Every (sample, scenario, controller) of the campaign, sample-major (a partial campaign
    holds complete pairs)."""
    gains = {c: gain_overrides(spec, c) for c in spec.controllers}
    hashes = {f: _file_hash(f) for f in spec.scenarios}
    tasks = []
    for i in range(spec.samples):
        params, seed = draw_sample(spec, i)
        for f, sname in zip(spec.scenarios, spec.scenario_names):
            for c in spec.controllers:
                ident = {"format": FORMAT, "scenario": hashes[f], "controller": c, "gains": gains[c],
                         "params": params, "seed": seed, "duration": spec.duration, "fmi": spec.fmi,
                         "truth": spec.truth}
                key = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()[:20]
                tasks.append(Task(key, i, f, sname, c, params, seed, gains[c], spec.duration, spec.fmi,
                                  None if fmu_dir is None else str(fmu_dir), spec.truth))
    return tasks


_SCENARIOS: dict = {}


def _scenario(path: str):
    from .scenario import load_scenario

    if path not in _SCENARIOS:
        _SCENARIOS[path] = load_scenario(path)
    return _SCENARIOS[path]


def is_run_failure(exc: BaseException) -> bool:
    """A failure of the run itself (a result of the sample): the co-simulation stopped during the
    loop (an FMU refused a step: its state became invalid), the state left the model's domain, or
    the numbers diverged. Anything else (FMUs missing or stale, ...) is a failure of the set-up."""
    from .errors import StateError

    if isinstance(exc, (StateError, np.linalg.LinAlgError, FloatingPointError, OverflowError)):
        return True
    return isinstance(exc, UVMSError) and " at t = " in str(exc)


def run_task(task: Task) -> dict:
    """One co-simulation; returns the record (never raises for a failing run: status 'error')."""
    from . import metrics
    from .cosim import run
    from .tuning import cost

    t0 = time.perf_counter()
    rec = {"key": task.key, "sample": task.sample, "scenario": task.scenario_name,
           "controller": task.controller, "seed": task.seed, **task.params}
    try:
        sc = apply_sample(_scenario(task.scenario), task.params, task.seed)
        r = run(sc, task.controller, gains=sc.make_gains(overrides=task.gains), duration=task.duration,
                fmi=task.fmi, fmu_dir=Path(task.fmu_dir) if task.fmu_dir else None, truth=task.truth,
                build_missing=False)
        m = metrics.summary(r)
        if not task.truth:
            m = {k: v for k, v in m.items() if not k.startswith("obs_rms_")}
        rec.update(status="ok", error="", cost=cost(r), **m)
        rec["_timing"] = r.meta["timing"]
        rec["_fmus"] = r.meta["fmus"]
    except Exception as exc:
        if not is_run_failure(exc):
            raise  # the set-up failed (FMUs missing or stale, ...): not a result, redone next time
        rec.update(status="error", error=f"{type(exc).__name__}: {exc}"[:500], cost=math.inf)
    rec["_wall_s"] = time.perf_counter() - t0
    rec["_pid"] = os.getpid()
    return rec


# --------------------------------------------------------------------------- the per-sample log
def read_log(path: Path) -> dict[str, dict]:
    """{key: record} of a per-sample log; a torn last line (a killed run) is ignored."""
    out = {}
    path = Path(path)
    if not path.exists():
        return out
    with open(path, "rb") as fh:
        for line in fh:
            if not line.endswith(b"\n"):
                break
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            out[rec["key"]] = rec
    return out


def _repair_tail(path: Path) -> None:
    """Cut a half-written last line (no newline) so appends start on a fresh line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, "rb+") as fh:
        fh.seek(-1, os.SEEK_END)
        if fh.read(1) == b"\n":
            return
        fh.seek(0)
        data = fh.read()
        fh.truncate(data.rfind(b"\n") + 1)


class _Log:
    def __init__(self, path: Path, spec_hash: str):
        path.parent.mkdir(parents=True, exist_ok=True)
        _repair_tail(path)
        self.fh = open(path, "a")
        self.spec_hash = spec_hash

    def append(self, rec: dict) -> None:
        self.fh.write(json.dumps({**rec, "_spec": self.spec_hash}, allow_nan=True) + "\n")
        self.fh.flush()

    def close(self) -> None:
        self.fh.close()


# --------------------------------------------------------------------------- the table
def table_columns(spec: CampaignSpec, records: list[dict]) -> list[str]:
    cols = ["sample", "scenario", "controller", "seed"] + spec.parameter_names + ["status", "error", "cost"]
    for r in records:
        cols += [k for k in r if k not in cols and not k.startswith("_") and k != "key"]
    return cols + ["key"]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return "%.17g" % v
    return str(v)


def write_table(spec: CampaignSpec, tasks: list[Task], log: dict[str, dict], path: Path) -> int:
    """The table (CSV) of every finished task, in task order (scenario, controller, sample)."""
    import csv

    order = {(s, c): (i, j) for i, s in enumerate(spec.scenario_names) for j, c in enumerate(spec.controllers)}
    recs = [log[t.key] for t in tasks if t.key in log]
    recs.sort(key=lambda r: (*order[(r["scenario"], r["controller"])], r["sample"]))
    cols = table_columns(spec, recs)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(cols)
        for r in recs:
            w.writerow([_cell(r.get(c)) for c in cols])
    os.replace(tmp, path)
    return len(recs)


def read_table(path, keep_empty: bool = True) -> list[dict]:
    """Rows of a campaign table; numbers as float (sample, seed as int), the rest as strings; an
    empty cell is nan (a number) or "" (keep_empty=False: left out of the row)."""
    import csv

    path = Path(path)
    if not path.exists():
        raise UVMSError(f"campaign table {path}: no such file (run `uvms campaign SPEC` first)")
    rows = []
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for k, v in r.items():
                if v == "" and not keep_empty:
                    continue
                if k in ("sample", "seed"):
                    row[k] = int(v)
                elif k in ("scenario", "controller", "status", "error", "key", "failed_thruster"):
                    row[k] = v
                else:
                    try:
                        row[k] = float(v) if v != "" else math.nan
                    except ValueError:
                        row[k] = v
            rows.append(row)
    return rows


# --------------------------------------------------------------------------- execution
@dataclass
class ExecStats:
    total: int  # tasks of the campaign
    already_done: int  # found in the log
    executed: int  # run now
    failed_runs: int  # of those, status 'error'
    engine_errors: int  # tasks lost to the engine (a dead worker), not logged: redone next time
    wall_s: float
    workers: int
    table: Path | None = None
    pids: set = field(default_factory=set)
    first_engine_error: str = ""


def _progress(total: int, initial: int, enabled: bool):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, initial=initial, unit="run", desc="campaign", file=sys.stderr,
                dynamic_ncols=True, smoothing=0.05)


def prepare_fmus(spec: CampaignSpec, fmu_dir: Path | None = None, progress=None) -> Path:
    """The FMUs of the campaign: built for the scenarios' presets if needed (once, before the
    workers start), then copied to a private folder named by their content,
    <fmu_dir>/../campaign_fmus/<hash>/ (build/campaign_fmus/... by default), which the workers use:
    a rebuild of build/fmus during a long campaign does not change the campaign's FMUs."""
    import shutil

    from .cosim import ensure_fmus, fmu_paths

    for f in spec.scenarios:
        sc = _scenario(f)
        ensure_fmus(sc.vehicle.source, sc.arm.source, spec.fmi, fmu_dir, True, progress)
    paths = fmu_paths(spec.fmi, fmu_dir)
    h = hashlib.sha256(b"".join(p.read_bytes() for p in paths.values())).hexdigest()[:12]
    root = paths["UVMSPlant"].parent.parent.resolve()
    private = root.parent / "campaign_fmus" / h
    dest = private / f"fmi{spec.fmi}"
    if not all((dest / p.name).exists() for p in paths.values()):
        dest.mkdir(parents=True, exist_ok=True)
        for p in paths.values():
            tmp = dest / (p.name + ".tmp")
            shutil.copyfile(p, tmp)
            os.replace(tmp, dest / p.name)
    return private


def execute(spec: CampaignSpec, tasks: list[Task] | None = None, *, workers: int = 2,
            scheduler: str | None = None, serial: bool = False, limit: int | None = None,
            progress: bool = True, fmu_dir: Path | None = None, on_record=None) -> ExecStats:
    """Run the tasks not yet in the log: serially in this process, on an embedded Dask
    LocalCluster of `workers` processes (default), or on the Dask scheduler at `scheduler`
    (tcp://host:port; its workers must see the same files: the scenarios, the FMU folder).
    `limit`: run at most that many new tasks (then stop, as if interrupted). Writes the table."""
    t0 = time.perf_counter()
    fmus = prepare_fmus(spec, fmu_dir)
    if tasks is None:
        tasks = make_tasks(spec, fmus)
    else:
        tasks = [replace(t, fmu_dir=str(fmus)) for t in tasks]
    done = read_log(spec.log_path)
    if spec.table_path.exists():  # runs kept only in the table (a log not committed or lost)
        for row in read_table(spec.table_path, keep_empty=False):
            if row.get("key") and row["key"] not in done:
                done[row["key"]] = row
    todo = [t for t in tasks if t.key not in done]
    already = len(tasks) - len(todo)
    if limit is not None:
        todo = todo[:max(0, int(limit))]
    stats = ExecStats(len(tasks), already, 0, 0, 0, 0.0, 0 if serial else workers)
    log = _Log(spec.log_path, spec.hash)
    bar = _progress(len(tasks), already, progress)

    def record(rec):
        log.append(rec)
        done[rec["key"]] = rec
        stats.executed += 1
        stats.failed_runs += rec["status"] != "ok"
        stats.pids.add(rec.get("_pid"))
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{rec['scenario']}/{rec['controller']} #{rec['sample']}", refresh=False)
        if on_record is not None:
            on_record(rec)

    try:
        if serial:
            for t in todo:
                try:
                    rec = run_task(t)
                except Exception as exc:  # the set-up failed: not logged, redone next time
                    stats.engine_errors += 1
                    stats.first_engine_error = stats.first_engine_error or f"{type(exc).__name__}: {exc}"
                    continue
                record(rec)
        elif todo:
            _run_dask(todo, record, stats, workers, scheduler)
    finally:
        log.close()
        if bar is not None:
            bar.close()
        stats.table = spec.table_path
        write_table(spec, tasks, done, spec.table_path)
        stats.wall_s = time.perf_counter() - t0
    return stats


def _run_dask(todo: list[Task], record, stats: ExecStats, workers: int, scheduler: str | None) -> None:
    import logging

    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise UVMSError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
        stats.workers = len(client.scheduler_info().get("workers", {}))
    else:
        if not (isinstance(workers, int) and workers >= 1):
            raise UVMSError(f"--workers: expected an integer >= 1, got {workers!r}")
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR, memory_limit=0)
        client = Client(cluster)
    try:
        futures = client.map(run_task, todo, key=[f"uvms-{t.key}" for t in todo], pure=False, retries=0)
        for fut in as_completed(futures):
            try:
                rec = fut.result()
            except Exception as exc:  # set-up failure or a lost worker: not logged, redone next time
                stats.engine_errors += 1
                stats.first_engine_error = stats.first_engine_error or f"{type(exc).__name__}: {exc}"
                continue
            record(rec)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def success(row: dict, limits: dict) -> bool:
    """A run succeeds when it finished and every thresholded metric is <= its limit."""
    if row.get("status") != "ok":
        return False
    for k, lim in limits.items():
        v = row.get(k, math.nan)
        if not (isinstance(v, float) and v <= lim):
            return False
    return True
