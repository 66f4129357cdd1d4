"""Scenarios are data files (TOML under uvms_fmu/scenarios/ or any path): this module reads and
validates them. Units SI and radians; fields ending in `_deg` take degrees (user-facing edge).

    [scenario]  name, description, duration (s), dt (communication/control step, s), dt_plant (s,
                divides dt), h (controller internal step, s, divides dt), seed, log_every (steps)
    [model]     vehicle, arm (plant presets); nominal_vehicle, nominal_arm (the controller's model);
                nominal_added_mass_scale, nominal_damping_scale (mismatch knobs)
    [initial]   eta (6, m and rad), q (m, rad; default the arm's home)
    [current]   optional: mean_speed (m/s), mean_alpha_deg, mean_beta_deg, mu (3, 1/s), q (3)
    [[segment]] trajectory in xi: axis (x y z phi theta psi or a joint name), kind (quintic | sine),
                t0, T, target | target_deg | delta | delta_deg (quintic), amplitude | amplitude_deg,
                omega (rad/s), phase (sine: added to the axis)
    [goal]      optional end-effector goal: delta (3, m, NED, from the initial end-effector position),
                t0, T, near_radius (m)
    [[event]]   kind = "payload" (t, mass kg) | "thruster_failure" (t, thruster name, detect_delay s)
    [gains]     optional overrides of uvms_fmu.controllers.Gains fields
    [sensors]   optional white measurement noise std: eta (6), nu (6), q, qdot (scalars)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from .controllers import Gains
from .currents import CurrentParams
from .errors import ConfigError
from .preset import _Table, _read_toml, load_arm, load_vehicle, ArmParams, VehicleParams

SCENARIO_DIR = Path(__file__).parent / "scenarios"
VEHICLE_AXES = ("x", "y", "z", "phi", "theta", "psi")


@dataclass(frozen=True)
class SegmentSpec:
    axis: int
    kind: str
    t0: float
    T: float
    target: float | None = None  # absolute (quintic)
    delta: float | None = None  # relative to the axis' value at t0 (quintic)
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0


@dataclass(frozen=True)
class GoalSpec:
    delta: np.ndarray
    t0: float
    T: float
    near_radius: float


@dataclass(frozen=True)
class EventSpec:
    kind: str
    t: float
    mass: float = 0.0
    thruster: int = -1
    detect_delay: float = 0.0


@dataclass(frozen=True)
class SensorNoise:
    eta: np.ndarray = field(default_factory=lambda: np.zeros(6))
    nu: np.ndarray = field(default_factory=lambda: np.zeros(6))
    q: float = 0.0
    qdot: float = 0.0


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    source: str
    duration: float
    dt: float
    dt_plant: float
    h: float
    seed: int
    log_every: int
    vehicle: VehicleParams
    arm: ArmParams
    nominal_vehicle: VehicleParams
    nominal_arm: ArmParams
    nominal_added_mass_scale: float
    nominal_damping_scale: float
    eta0: np.ndarray
    q0: np.ndarray
    current: CurrentParams | None
    segments: tuple[SegmentSpec, ...]
    goal: GoalSpec | None
    events: tuple[EventSpec, ...]
    gains: dict
    sensors: SensorNoise

    @property
    def axis_names(self) -> list[str]:
        return list(VEHICLE_AXES) + [j.name for j in self.arm.joints]

    def make_gains(self, base: Gains | None = None, overrides: dict | None = None) -> Gains:
        """The scenario's gains on top of `base`, then `overrides` (e.g. tuned gains)."""
        g = base or Gains()
        values = {f.name: getattr(g, f.name) for f in fields(Gains)}
        values.update(self.gains)
        values.update(overrides or {})
        return Gains(**values)


def _divides(small: float, big: float) -> bool:
    k = round(big / small)
    return k >= 1 and abs(k * small - big) <= 1e-9 * big


def resolve_scenario(path: str | Path) -> Path:
    p = Path(path)
    if p.exists():
        return p
    shipped = SCENARIO_DIR / f"{p.stem}.toml"
    if shipped.exists() and p.stem not in NOT_SCENARIOS:
        return shipped
    known = list_scenarios()
    raise ConfigError(str(path), "<scenario>", f"a scenario file or one of {known}", str(path))


NOT_SCENARIOS = {"tuned_gains"}  # other data kept beside the scenarios


def list_scenarios() -> list[str]:
    return sorted(x.stem for x in SCENARIO_DIR.glob("*.toml") if x.stem not in NOT_SCENARIOS)


def load_scenario(path: str | Path) -> Scenario:
    path = resolve_scenario(path)
    src = str(path)
    root = _Table(src, _read_toml(path), "")
    s = root.table("scenario")
    name = s.string("name")
    description = s.string("description", default=name)
    duration = s.number("duration", positive=True)
    dt = s.number("dt", positive=True, default=0.01)
    dt_plant = s.number("dt_plant", positive=True, default=dt)
    h = s.number("h", positive=True, default=dt)
    seed = s.number("seed", nonneg=True, default=0)
    if seed != int(seed):
        raise ConfigError(src, "scenario.seed", "a non-negative integer", seed)
    log_every = s.number("log_every", positive=True, default=1)
    if log_every != int(log_every):
        raise ConfigError(src, "scenario.log_every", "a positive integer", log_every)
    s.close()
    for key, val in (("dt_plant", dt_plant), ("h", h)):
        if not _divides(val, dt):
            raise ConfigError(src, f"scenario.{key}", f"a step that divides dt = {dt} s", val)

    mt = root.table("model") if "model" in root.data else _Table(src, {}, "model")

    def preset(loader, key, default):
        name = mt.string(key, default=default)
        try:
            return loader(name)
        except ConfigError as exc:
            if exc.field == "<preset>":  # an unknown name: say where it was asked for
                raise ConfigError(src, f"model.{key}", exc.expected, name) from None
            raise

    vehicle = preset(load_vehicle, "vehicle", "bluerov2_heavy")
    arm = preset(load_arm, "arm", "alpha5")
    nominal_vehicle = preset(load_vehicle, "nominal_vehicle", vehicle.source)
    nominal_arm = preset(load_arm, "nominal_arm", arm.source)
    am_scale = mt.number("nominal_added_mass_scale", positive=True, default=1.0)
    d_scale = mt.number("nominal_damping_scale", nonneg=True, default=1.0)
    mt.close()
    if nominal_arm.n_joints != arm.n_joints:
        raise ConfigError(src, "model.nominal_arm", f"an arm with {arm.n_joints} joints like the plant's",
                          nominal_arm.n_joints)
    axes = list(VEHICLE_AXES) + [j.name for j in arm.joints]

    it = root.table("initial") if "initial" in root.data else _Table(src, {}, "initial")
    eta0 = it.vector("eta", 6, default=[0.0] * 6)
    q0 = it.vector("q", arm.n_joints, default=list(arm.home))
    it.close()
    if not abs(eta0[4]) < math.radians(89):
        raise ConfigError(src, "initial.eta[4]", "|pitch| < 89 deg (J_k is singular at +-90 deg)",
                          eta0[4])

    current = None
    if "current" in root.data:
        ct = root.table("current")
        try:
            current = CurrentParams(
                mean_speed=ct.number("mean_speed", nonneg=True),
                mean_alpha=math.radians(ct.number("mean_alpha_deg", default=0.0)),
                mean_beta=math.radians(ct.number("mean_beta_deg", default=0.0)),
                mu=tuple(ct.vector("mu", 3, nonneg=True, default=[0.1, 0.1, 0.1])),
                q=tuple(ct.vector("q", 3, nonneg=True, default=[1e-4, 1e-5, 1e-5])))
        except ConfigError as exc:
            raise ConfigError(src, exc.field if exc.source == src else f"current.{exc.field}", exc.expected, exc.actual) from None
        ct.close()

    segments = []
    for sg in (root.tables("segment") if "segment" in root.data else []):
        axis_name = sg.string("axis")
        if axis_name not in axes:
            raise ConfigError(src, sg._name("axis"), f"one of {axes}", axis_name)
        kind = sg.string("kind")
        t0 = sg.number("t0", nonneg=True, default=0.0)
        T = sg.number("T", positive=True)
        if kind == "quintic":
            vals = {k: sg.data[k] for k in ("target", "target_deg", "delta", "delta_deg") if k in sg.data}
            if len(vals) != 1:
                raise ConfigError(src, sg._name("target"),
                                  "exactly one of target, target_deg, delta, delta_deg", sorted(vals))
            key = next(iter(vals))
            v = sg.number(key)
            v = math.radians(v) if key.endswith("_deg") else v
            seg = SegmentSpec(axes.index(axis_name), kind, t0, T,
                              target=v if key.startswith("target") else None,
                              delta=v if key.startswith("delta") else None)
        elif kind == "sine":
            if "amplitude_deg" in sg.data:
                amp = math.radians(sg.number("amplitude_deg"))
            else:
                amp = sg.number("amplitude")
            seg = SegmentSpec(axes.index(axis_name), kind, t0, T, amplitude=amp,
                              omega=sg.number("omega", positive=True),
                              phase=sg.number("phase", default=0.0))
        else:
            raise ConfigError(src, sg._name("kind"), "'quintic' or 'sine'", kind)
        sg.close()
        segments.append(seg)

    goal = None
    if "goal" in root.data:
        gt = root.table("goal")
        goal = GoalSpec(gt.vector("delta", 3), gt.number("t0", nonneg=True, default=0.0),
                        gt.number("T", positive=True), gt.number("near_radius", positive=True, default=0.2))
        gt.close()

    events = []
    names = [t.name for t in vehicle.thrusters]
    for ev in (root.tables("event") if "event" in root.data else []):
        kind = ev.string("kind")
        t = ev.number("t", nonneg=True)
        if kind == "payload":
            events.append(EventSpec(kind, t, mass=ev.number("mass", nonneg=True)))
        elif kind == "thruster_failure":
            th = ev.string("thruster")
            if th not in names:
                raise ConfigError(src, ev._name("thruster"), f"one of {names}", th)
            events.append(EventSpec(kind, t, thruster=names.index(th),
                                    detect_delay=ev.number("detect_delay", nonneg=True, default=0.0)))
        else:
            raise ConfigError(src, ev._name("kind"), "'payload' or 'thruster_failure'", kind)
        ev.close()

    gains = {}
    if "gains" in root.data:
        gains = dict(root.data["gains"])
        root.used.add("gains")
        known = {f.name for f in fields(Gains)}
        for k, v in gains.items():
            if k not in known:
                raise ConfigError(src, f"gains.{k}", f"one of the gain names {sorted(known)}", k)
            if k == "adaptive":
                ok = isinstance(v, bool)
            else:
                items = v if isinstance(v, list) else [v]
                ok = bool(items) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                         and math.isfinite(x) and x >= 0 for x in items)
            if not ok:
                raise ConfigError(src, f"gains.{k}", "true/false" if k == "adaptive" else
                                  "a number >= 0 or a list of numbers >= 0", v)

    sensors = SensorNoise()
    if "sensors" in root.data:
        st = root.table("sensors")
        sensors = SensorNoise(st.vector("eta", 6, nonneg=True, default=[0.0] * 6),
                              st.vector("nu", 6, nonneg=True, default=[0.0] * 6),
                              st.number("q", nonneg=True, default=0.0),
                              st.number("qdot", nonneg=True, default=0.0))
        st.close()
    root.close()
    return Scenario(name, description, src, duration, dt, dt_plant, h, int(seed), int(log_every),
                    vehicle, arm, nominal_vehicle, nominal_arm, am_scale, d_scale, eta0, q0, current,
                    tuple(segments), goal, tuple(events), gains, sensors)
