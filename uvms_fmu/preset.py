"""Vehicle and arm presets: TOML files -> validated, immutable parameter objects.

Every number the dynamics use comes from here. Loading checks every field (type, sign, size, known
keys, positive-definite inertias, thruster count against the geometry) and raises
:class:`~uvms_fmu.errors.ConfigError` naming the file, the field, the expected and the actual value.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .errors import ConfigError

PRESET_DIR = Path(__file__).parent / "presets"

#: Environment defaults (von Benzon 2022: pool water, g as in their Table A1).
RHO_WATER = 1000.0  # kg/m^3
GRAVITY = 9.82  # m/s^2


# --------------------------------------------------------------------------- parameter objects
@dataclass(frozen=True)
class Thruster:
    name: str
    position: np.ndarray  # (3,) m, body frame
    direction: np.ndarray  # (3,) unit, body frame; force for a positive command


@dataclass(frozen=True)
class VehicleParams:
    name: str
    mass: float  # kg
    volume: float  # m^3
    r_g: np.ndarray  # (3,) m
    r_b: np.ndarray  # (3,) m
    inertia: np.ndarray  # (3, 3) kg m^2 about the CG
    added_mass: np.ndarray  # (6,) magnitudes
    linear_damping: np.ndarray  # (6,)
    quadratic_damping: np.ndarray  # (6,)
    thrusters: tuple[Thruster, ...]
    thruster_lag: float  # s
    curve_pwm: np.ndarray  # us
    curve_force: np.ndarray  # N
    source: str = ""

    @property
    def n_thrusters(self) -> int:
        return len(self.thrusters)


@dataclass(frozen=True)
class Body:
    """A rigid link: inertial, hydrostatic and drag data in its own (joint) frame."""

    name: str
    mass: float  # kg
    com: np.ndarray  # (3,) m
    inertia: np.ndarray  # (3, 3) kg m^2 about the COM
    volume: float  # m^3
    cob: np.ndarray  # (3,) m
    seg_a: np.ndarray  # (3,) m, drag segment start
    seg_b: np.ndarray  # (3,) m, drag segment end
    diameter: float  # m
    drag_cd: float
    estimated: bool


@dataclass(frozen=True)
class Joint:
    name: str
    axis: np.ndarray  # (3,) unit, in the joint frame
    xyz: np.ndarray  # (3,) offset from the parent frame
    rpy: np.ndarray  # (3,) fixed rotation after the offset
    lower: float
    upper: float
    effort: float  # N m
    velocity: float  # rad/s
    armature: float  # kg m^2
    friction: float  # N m s/rad
    link: Body


@dataclass(frozen=True)
class ArmParams:
    name: str
    mount_xyz: np.ndarray
    mount_rpy: np.ndarray
    home: np.ndarray  # (m,)
    ee_xyz: np.ndarray
    ee_rpy: np.ndarray
    base: Body  # fixed to the vehicle
    joints: tuple[Joint, ...]
    wrist_twist: int  # index of the joint driven in the paper's experiment 1
    source: str = ""

    @property
    def n_joints(self) -> int:
        return len(self.joints)


@dataclass(frozen=True)
class Environment:
    rho: float = RHO_WATER
    g: float = GRAVITY


@dataclass(frozen=True)
class UVMSParams:
    """Everything the dynamics need: vehicle, arm, water, and an optional payload in the jaws."""

    vehicle: VehicleParams
    arm: ArmParams
    env: Environment = field(default_factory=Environment)
    payload_mass: float = 0.0  # kg, a point mass at the end effector (no volume)

    @property
    def n_joints(self) -> int:
        return self.arm.n_joints

    @property
    def n(self) -> int:
        return 6 + self.arm.n_joints

    def with_payload(self, mass: float) -> "UVMSParams":
        return replace(self, payload_mass=float(mass))


# --------------------------------------------------------------------------- field reader
class _Table:
    """Reads one TOML table, checking each field; `close()` rejects keys nobody asked for."""

    def __init__(self, source: str, data: object, path: str):
        if not isinstance(data, dict):
            raise ConfigError(source, path, "a table", data)
        self.source, self.data, self.path, self.used = source, data, path, set()

    def _name(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def _get(self, key: str, default):
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise ConfigError(self.source, self._name(key), "a value (missing)", None)
            return default
        return self.data[key]

    def number(self, key: str, *, positive=False, nonneg=False, default=None) -> float:
        v = self._get(key, _REQUIRED if default is None else default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(self.source, self._name(key), "a finite number", v)
        if positive and not v > 0:
            raise ConfigError(self.source, self._name(key), "a number > 0", v)
        if nonneg and not v >= 0:
            raise ConfigError(self.source, self._name(key), "a number >= 0", v)
        return float(v)

    def vector(self, key: str, n: int | None, *, nonneg=False, default=None) -> np.ndarray:
        v = self._get(key, _REQUIRED if default is None else default)
        what = f"a list of {n} numbers" if n is not None else "a list of numbers"
        if not isinstance(v, list) or (n is not None and len(v) != n):
            raise ConfigError(self.source, self._name(key), what, v)
        for x in v:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ConfigError(self.source, self._name(key), what + " (finite)", v)
            if nonneg and x < 0:
                raise ConfigError(self.source, self._name(key), what + " (each >= 0)", v)
        return np.array(v, dtype=float)

    def string(self, key: str, default=None) -> str:
        v = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(v, str) or not v:
            raise ConfigError(self.source, self._name(key), "a non-empty string", v)
        return v

    def boolean(self, key: str, default=None) -> bool:
        v = self._get(key, _REQUIRED if default is None else default)
        if not isinstance(v, bool):
            raise ConfigError(self.source, self._name(key), "true or false", v)
        return v

    def table(self, key: str) -> "_Table":
        return _Table(self.source, self._get(key, _REQUIRED), self._name(key))

    def tables(self, key: str) -> list["_Table"]:
        v = self._get(key, _REQUIRED)
        if not isinstance(v, list) or not v:
            raise ConfigError(self.source, self._name(key), "a non-empty array of tables", v)
        return [_Table(self.source, t, f"{self._name(key)}[{i}]") for i, t in enumerate(v)]

    def close(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigError(self.source, self._name(unknown[0]),
                              f"one of the known keys {sorted(self.used)}", unknown[0])


_REQUIRED = object()


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(str(path), "<file>", "an existing TOML file", "no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "<syntax>", "valid TOML", str(exc)) from None


def _unit(t: _Table, key: str) -> np.ndarray:
    v = t.vector(key, 3)
    norm = float(np.linalg.norm(v))
    if abs(norm - 1.0) > 1e-6:
        raise ConfigError(t.source, t._name(key), "a unit vector (norm 1 within 1e-6)", v.tolist())
    return v / norm


def _check_inertia(t: _Table, key: str, inertia: np.ndarray) -> None:
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if not np.allclose(inertia, inertia.T) or eig.min() <= 0:
        raise ConfigError(t.source, t._name(key), "a symmetric positive definite inertia",
                          inertia.tolist())


def _inertia(t: _Table, key: str) -> np.ndarray:
    """Either the three principal moments [Ix, Iy, Iz] or a full 3x3 matrix."""
    raw = t.data.get(key)
    if isinstance(raw, list) and raw and isinstance(raw[0], list):
        t.used.add(key)
        try:
            inertia = np.array(raw, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(t.source, t._name(key), "a 3x3 matrix of numbers", raw) from None
        if inertia.shape != (3, 3):
            raise ConfigError(t.source, t._name(key), "a 3x3 matrix", raw)
    else:
        inertia = np.diag(t.vector(key, 3))
    _check_inertia(t, key, inertia)
    return inertia


# --------------------------------------------------------------------------- vehicle
def load_vehicle(path: str | Path) -> VehicleParams:
    path = _resolve(path, "vehicles")
    src = str(path)
    root = _Table(src, _read_toml(path), "")
    v = root.table("vehicle")
    th = root.table("thrusters")
    root.close()

    name = v.string("name")
    mass = v.number("mass", positive=True)
    volume = v.number("volume", positive=True)
    r_g, r_b = v.vector("r_g", 3), v.vector("r_b", 3)
    inertia = _inertia(v, "inertia")
    added = v.vector("added_mass", 6, nonneg=True)
    lin = v.vector("linear_damping", 6, nonneg=True)
    quad = v.vector("quadratic_damping", 6, nonneg=True)
    v.close()

    count = th.number("count", positive=True)
    lag = th.number("lag", positive=True)
    pwm = th.vector("curve_pwm", None)
    force = th.vector("curve_force", None)
    units = th.tables("unit")
    thrusters = []
    for u in units:
        thrusters.append(Thruster(u.string("name"), u.vector("position", 3), _unit(u, "direction")))
        u.close()
    th.close()
    if int(count) != count or int(count) != len(thrusters):
        raise ConfigError(src, "thrusters.count",
                          f"the number of [[thrusters.unit]] tables ({len(thrusters)})", count)
    if len(pwm) != len(force) or len(pwm) < 2:
        raise ConfigError(src, "thrusters.curve_force",
                          f"{len(pwm)} values, one per curve_pwm point", force.tolist())
    if np.any(np.diff(pwm) <= 0):
        raise ConfigError(src, "thrusters.curve_pwm", "strictly increasing values", pwm.tolist())
    if np.any(np.diff(force) < 0) or not force[0] < 0 < force[-1]:
        raise ConfigError(src, "thrusters.curve_force",
                          "non-decreasing values from negative to positive", force.tolist())
    if pwm[0] < 1100.0 - 1e-9 or pwm[-1] > 1900.0 + 1e-9:
        raise ConfigError(src, "thrusters.curve_pwm", "values within 1100..1900 us", pwm.tolist())
    params = VehicleParams(name, mass, volume, r_g, r_b, inertia, added, lin, quad, tuple(thrusters),
                           lag, pwm, force, source=src)
    from .thrusters import allocation_matrix  # local: thrusters imports this module

    rank = np.linalg.matrix_rank(allocation_matrix(params))
    if rank != 6:
        raise ConfigError(src, "thrusters.unit",
                          "a geometry that actuates all 6 degrees of freedom (rank 6)",
                          f"rank {rank}")
    return params


# --------------------------------------------------------------------------- arm
def _cylinder_body(t: _Table) -> Body:
    name = t.string("name")
    mass = t.number("mass", positive=True)
    seg = t._get("segment", _REQUIRED)
    if (not isinstance(seg, list) or len(seg) != 2
            or not all(isinstance(p, list) and len(p) == 3 for p in seg)):
        raise ConfigError(t.source, t._name("segment"), "two points [[x,y,z],[x,y,z]]", seg)
    a, b = np.array(seg[0], dtype=float), np.array(seg[1], dtype=float)
    diameter = t.number("diameter", positive=True)
    cd = t.number("drag_cd", nonneg=True)
    estimated = t.boolean("estimated", default=False)
    length = float(np.linalg.norm(b - a))
    if length <= 0:
        raise ConfigError(t.source, t._name("segment"), "two distinct points", seg)
    com = t.vector("com", 3, default=list(0.5 * (a + b)))
    if "inertia" in t.data:
        inertia = _inertia(t, "inertia")
    else:
        # Solid cylinder of the segment's length and the given diameter, axis along the segment.
        r = 0.5 * diameter
        i_ax = 0.5 * mass * r * r
        i_tr = mass * (3 * r * r + length * length) / 12.0
        u = (b - a) / length
        inertia = i_tr * np.eye(3) + (i_ax - i_tr) * np.outer(u, u)
    volume = t.number("volume", nonneg=True, default=math.pi * 0.25 * diameter ** 2 * length)
    cob = t.vector("cob", 3, default=list(0.5 * (a + b)))
    t.close()
    return Body(name, mass, com, inertia, volume, cob, a, b, diameter, cd, estimated)


def load_arm(path: str | Path) -> ArmParams:
    path = _resolve(path, "arms")
    src = str(path)
    root = _Table(src, _read_toml(path), "")
    t = root.table("arm")
    root.close()
    name = t.string("name")
    mount_xyz, mount_rpy = t.vector("mount_xyz", 3), t.vector("mount_rpy", 3)
    ee_xyz, ee_rpy = t.vector("ee_xyz", 3), t.vector("ee_rpy", 3)
    wrist = t.string("wrist_twist")
    base = _cylinder_body(t.table("base"))
    joints = []
    for j in t.tables("joint"):
        jtype = j.string("type")
        if jtype != "revolute":
            raise ConfigError(src, j._name("type"), "'revolute' (the only joint type modelled)", jtype)
        jn = j.string("name")
        axis = _unit(j, "axis")
        xyz, rpy = j.vector("xyz", 3), j.vector("rpy", 3)
        lower, upper = j.number("lower"), j.number("upper")
        if not upper > lower:
            raise ConfigError(src, j._name("upper"), f"a limit above lower ({lower})", upper)
        effort = j.number("effort", positive=True)
        vel = j.number("velocity", positive=True)
        armature = j.number("armature", nonneg=True, default=0.0)
        friction = j.number("friction", nonneg=True, default=0.0)
        link = _cylinder_body(j.table("link"))
        j.close()
        joints.append(Joint(jn, axis, xyz, rpy, lower, upper, effort, vel, armature, friction, link))
    home = t.vector("home", len(joints))
    t.close()
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise ConfigError(src, "arm.joint.name", "unique joint names", names)
    if wrist not in names:
        raise ConfigError(src, "arm.wrist_twist", f"one of the joint names {names}", wrist)
    for i, (jt, qh) in enumerate(zip(joints, home)):
        if not jt.lower <= qh <= jt.upper:
            raise ConfigError(src, f"arm.home[{i}]",
                              f"a value within {jt.name}'s limits [{jt.lower}, {jt.upper}]", qh)
    return ArmParams(name, mount_xyz, mount_rpy, home, ee_xyz, ee_rpy, base, tuple(joints),
                     names.index(wrist), source=src)


def _resolve(path: str | Path, kind: str) -> Path:
    """A path, or the name of a shipped preset (e.g. 'bluerov2_heavy')."""
    p = Path(path)
    if p.suffix != ".toml" and not p.exists():
        shipped = PRESET_DIR / kind / f"{p.name}.toml"
        if shipped.exists():
            return shipped
        known = sorted(x.stem for x in (PRESET_DIR / kind).glob("*.toml"))
        raise ConfigError(str(path), "<preset>", f"a TOML file or one of {known}", str(path))
    return p


def load_uvms(vehicle: str | Path = "bluerov2_heavy", arm: str | Path = "alpha5",
              env: Environment | None = None, payload_mass: float = 0.0) -> UVMSParams:
    return UVMSParams(load_vehicle(vehicle), load_arm(arm), env or Environment(), payload_mass)
