"""The variable tables of the native FMUs: the single definition of every FMU variable.

One table per FMU (UVMSController, UVMSPlant, UVMSPlanner). Each row is a scalar FMI variable:
name, type (Real / Integer / Boolean), causality, variability, start value, unit, description, the
C lvalue it lives in (a field of the FMU's plain `ModelData` struct, which embeds the core's own
structs such as `uvms_params`, so that the field path is also the mapping to the core), an optional
rule checked at initialisation, and a value reference.

Everything else is generated from these tables (uvms_fmu.fmu.generate): modelDescription.xml for
FMI 2.0 and 3.0, the C value-reference macros, `ModelData`, the get/set table and the start-value
initialiser, the Python name -> value-reference dict and a Markdown table for the docs.

Conventions
- Vector quantities are indexed scalars with structured names, 1-based: `xi_d[1]`..`xi_d[n]` with
  n = 6 + m (m joints of the arm preset), matrices `inertia[i,j]`; the C field is 0-based.
- Value references: 0 is `time` (causality independent); the others are 1, 2, ... in table order,
  so a table (and thus the FMU) is a deterministic function of the presets and gains it was built
  from. The instantiation token (GUID) is a hash of the table, so an FMU built from other presets
  cannot be mistaken for this one.
- Units SI, angles in rad (`rad`, `rad/s`); dimensionless variables have no unit.
- Task axes xi = [x y z phi theta psi q_1..q_m]: linear axes in m, the others in rad.
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..controllers import Gains, _vec
from ..errors import UVMSError
from ..preset import Body, UVMSParams

#: UVMS_CTRL_* of fmus/core/uvms_core.h, in enum order
CONTROLLER_TYPES = ("dob", "no_observer", "smc", "smc_bl", "pid")
VEHICLE_AXES = ("x", "y", "z", "phi", "theta", "psi")

TYPES = ("Real", "Integer", "Boolean")
CAUSALITIES = ("parameter", "input", "output", "local", "independent")
VARIABILITIES = ("constant", "fixed", "tunable", "discrete", "continuous")
RULES = (None, "> 0", ">= 0")

#: Units used by the tables: name -> (SI base-unit exponents, factor). Exponent keys as in FMI's
#: <BaseUnit>: kg, m, s, A, K, mol, cd, rad.
UNITS: dict[str, tuple[dict[str, int], float]] = {
    "s": ({"s": 1}, 1.0),
    "us": ({"s": 1}, 1e-6),
    "m": ({"m": 1}, 1.0),
    "m.s": ({"m": 1, "s": 1}, 1.0),
    "m/s": ({"m": 1, "s": -1}, 1.0),
    "m/s2": ({"m": 1, "s": -2}, 1.0),
    "m2/s3": ({"m": 2, "s": -3}, 1.0),
    "m3": ({"m": 3}, 1.0),
    "rad": ({"rad": 1}, 1.0),
    "rad.s": ({"rad": 1, "s": 1}, 1.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "rad/s2": ({"rad": 1, "s": -2}, 1.0),
    "rad2/s": ({"rad": 2, "s": -1}, 1.0),
    "1/s": ({"s": -1}, 1.0),
    "1/s2": ({"s": -2}, 1.0),
    "kg": ({"kg": 1}, 1.0),
    "kg/m": ({"kg": 1, "m": -1}, 1.0),
    "kg/m3": ({"kg": 1, "m": -3}, 1.0),
    "kg/s": ({"kg": 1, "s": -1}, 1.0),
    "kg.m2": ({"kg": 1, "m": 2}, 1.0),
    "kg.m2/s": ({"kg": 1, "m": 2, "s": -1}, 1.0),
    "N": ({"kg": 1, "m": 1, "s": -2}, 1.0),
    "N.m": ({"kg": 1, "m": 2, "s": -2}, 1.0),
    "N.m.s/rad": ({"kg": 1, "m": 2, "s": -1, "rad": -1}, 1.0),
}

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?"
                      r"(\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+(,[0-9]+)*\])?)*$")


@dataclass(frozen=True)
class Variable:
    name: str
    vr: int
    type: str  # Real | Integer | Boolean
    causality: str  # parameter | input | output | local | independent
    variability: str  # constant | fixed | tunable | discrete | continuous
    start: float | int | bool | None
    unit: str | None
    description: str
    c_field: str  # lvalue inside ModelData (0-based indices)
    rule: str | None = None  # checked at ExitInitializationMode: "> 0" or ">= 0" (Real parameters)
    min: float | int | None = None
    max: float | int | None = None

    @property
    def c_macro(self) -> str:
        """VR_ macro of the C header: 'nominal.arm.joint[2].axis[1]' -> VR_nominal_arm_joint_2_axis_1."""
        return "VR_" + re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", self.name)).strip("_")

    @property
    def has_start(self) -> bool:
        return self.causality in ("parameter", "input") or self.variability == "constant"


@dataclass(frozen=True)
class FMUTable:
    model_identifier: str
    description: str
    variables: tuple[Variable, ...]
    c_includes: tuple[str, ...]  # headers config.h includes before ModelData
    c_members: tuple[tuple[str, str], ...]  # (C type, declarator) of ModelData, in order
    sizes: dict = field(default_factory=dict)  # m, n, n_thr, n_curve of the presets
    default_step: float = 0.01
    default_stop: float = 10.0
    glue_sources: tuple[str, ...] = ("model.c",)  # hand-written files in fmus/<model_identifier>/
    glue_headers: tuple[str, ...] = ("model_types.h",)

    def __post_init__(self):
        check_table(self)

    @property
    def names(self) -> dict[str, int]:
        """name -> value reference."""
        return {v.name: v.vr for v in self.variables}

    @property
    def fields(self) -> dict[str, str]:
        """name -> C lvalue in ModelData (the mapping to the core's struct fields)."""
        return {v.name: v.c_field for v in self.variables}

    def __getitem__(self, name: str) -> Variable:
        for v in self.variables:
            if v.name == name:
                return v
        raise KeyError(f"{self.model_identifier}: no variable {name!r}")

    def vrs(self, prefix: str) -> list[int]:
        """Value references of the vector `prefix` (e.g. 'xi_d' -> vr of xi_d[1]..xi_d[n])."""
        pat = re.compile(re.escape(prefix) + r"\[[0-9]+\]$")
        return [v.vr for v in self.variables if pat.match(v.name)]

    def select(self, causality: str) -> list[Variable]:
        return [v for v in self.variables if v.causality == causality]

    def canonical(self) -> str:
        """A text form of everything that defines the FMU's interface (hashed into its token)."""
        rows = [f"{self.model_identifier}|{self.description}"]
        for v in self.variables:
            rows.append("|".join(str(x) for x in (v.vr, v.name, v.type, v.causality, v.variability,
                                                   _fmt(v.start), v.unit, v.c_field, v.rule, v.min,
                                                   v.max, v.description)))
        return "\n".join(rows)

    @property
    def token(self) -> str:
        h = hashlib.sha256(self.canonical().encode()).hexdigest()
        return "{" + f"{h[0:8]}-{h[8:12]}-{h[12:16]}-{h[16:20]}-{h[20:32]}" + "}"


def _fmt(x) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    return str(x)


def check_table(t: FMUTable) -> None:
    """Rules every table obeys (a bug in a table builder raises here, at build time)."""
    seen_names, seen_fields = set(), set()
    for i, v in enumerate(t.variables):
        where = f"{t.model_identifier} variable {v.name!r}"
        if v.vr != i:
            raise UVMSError(f"{where}: value reference {v.vr}, expected {i} (table order)")
        if not _NAME_RE.match(v.name):
            raise UVMSError(f"{where}: not a structured FMI name")
        if v.name in seen_names:
            raise UVMSError(f"{where}: duplicate name")
        if v.c_field in seen_fields:
            raise UVMSError(f"{where}: C field {v.c_field} used twice")
        seen_names.add(v.name)
        seen_fields.add(v.c_field)
        if v.type not in TYPES or v.causality not in CAUSALITIES or v.variability not in VARIABILITIES:
            raise UVMSError(f"{where}: bad type/causality/variability {v.type}/{v.causality}/{v.variability}")
        if v.unit is not None and v.unit not in UNITS:
            raise UVMSError(f"{where}: unit {v.unit!r} not in UNITS")
        if v.rule not in RULES or (v.rule and (v.type != "Real" or v.causality != "parameter")):
            raise UVMSError(f"{where}: rule {v.rule!r} only on Real parameters")
        if not v.description:
            raise UVMSError(f"{where}: no description")
        if v.has_start != (v.start is not None):
            raise UVMSError(f"{where}: start value {'missing' if v.has_start else 'not allowed'}")
        if v.type == "Real" and v.start is not None and not math.isfinite(v.start):
            raise UVMSError(f"{where}: start {v.start} is not finite")
        ok = {"parameter": ("fixed", "tunable"), "input": ("discrete", "continuous"),
              "output": ("discrete", "continuous"), "local": ("constant", "discrete", "continuous"),
              "independent": ("continuous",)}[v.causality]
        if v.variability not in ok:
            raise UVMSError(f"{where}: causality {v.causality} with variability {v.variability}")
        if v.type != "Real" and v.variability == "continuous":
            raise UVMSError(f"{where}: {v.type} variables cannot be continuous")
    if t.variables[0].name != "time" or t.variables[0].causality != "independent":
        raise UVMSError(f"{t.model_identifier}: value reference 0 must be 'time' (independent)")


# --------------------------------------------------------------------------- table builder
class _Builder:
    def __init__(self):
        self.rows: list[dict] = []

    def add(self, name, type_, causality, variability, start, unit, description, c_field, rule=None,
            min=None, max=None):
        if type_ == "Real" and start is not None:
            start = float(start)
        elif type_ == "Integer" and start is not None:
            start = int(start)
        elif type_ == "Boolean" and start is not None:
            start = bool(start)
        self.rows.append(dict(name=name, type=type_, causality=causality, variability=variability,
                              start=start, unit=unit, description=description, c_field=c_field,
                              rule=rule, min=min, max=max))

    def param(self, name, c_field, value, unit, description, rule=None, type_="Real", **kw):
        self.add(name, type_, "parameter", "fixed", value, unit, description, c_field, rule, **kw)

    def const(self, name, c_field, value, description):
        self.add(name, "Integer", "local", "constant", value, None, description, c_field)

    def vec(self, name, c_field, values, units, description, labels=None, causality="parameter",
            variability="fixed", rule=None, type_="Real", start=True):
        """Indexed scalars name[1..k] -> c_field[0..k-1]. units: one unit or one per element."""
        values = list(values)
        if isinstance(units, str) or units is None:
            units = [units] * len(values)
        for i, val in enumerate(values):
            label = f" ({labels[i]})" if labels else ""
            st = val if (start and causality in ("parameter", "input")) else None
            self.add(f"{name}[{i + 1}]", type_, causality, variability, st, units[i],
                     f"{description}{label}", f"{c_field}[{i}]", rule)

    def mat(self, name, c_field, matrix, unit, description, rule=None):
        a = np.asarray(matrix, dtype=float)
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                self.param(f"{name}[{i + 1},{j + 1}]", f"{c_field}[{i}][{j}]", a[i, j], unit,
                           f"{description}, element ({i + 1},{j + 1})", rule)

    def table(self, model_identifier, description, **kw) -> FMUTable:
        time = Variable("time", 0, "Real", "independent", "continuous", None, "s",
                        "simulation time", "time")
        vs = [time] + [Variable(vr=i + 1, **r) for i, r in enumerate(self.rows)]
        return FMUTable(model_identifier, description, tuple(vs), **kw)


XYZ = ("x", "y", "z")
RPY = ("roll", "pitch", "yaw")


def axis_names(params: UVMSParams) -> list[str]:
    return list(VEHICLE_AXES) + [j.name for j in params.arm.joints]


def _axis_units(params: UVMSParams, suffix: str) -> list[str]:
    """Per task axis: 'm' + suffix for x, y, z, 'rad' + suffix for the others."""
    return [("m" if i < 3 else "rad") + suffix for i in range(params.n)]


def _body(b: _Builder, name: str, cf: str, body: Body, who: str) -> None:
    b.param(f"{name}.mass", f"{cf}.mass", body.mass, "kg", f"{who}: mass of {body.name}", "> 0")
    b.vec(f"{name}.com", f"{cf}.com", body.com, "m", f"{who}: centre of mass of {body.name} in its joint frame", XYZ)
    b.mat(f"{name}.inertia", f"{cf}.inertia", body.inertia, "kg.m2",
          f"{who}: inertia of {body.name} about its centre of mass")
    b.param(f"{name}.volume", f"{cf}.volume", body.volume, "m3", f"{who}: displaced volume of {body.name}", ">= 0")
    b.vec(f"{name}.cob", f"{cf}.cob", body.cob, "m", f"{who}: centre of buoyancy of {body.name}", XYZ)
    b.vec(f"{name}.seg_a", f"{cf}.seg_a", body.seg_a, "m", f"{who}: start of the drag segment of {body.name}", XYZ)
    b.vec(f"{name}.seg_b", f"{cf}.seg_b", body.seg_b, "m", f"{who}: end of the drag segment of {body.name}", XYZ)
    b.param(f"{name}.diameter", f"{cf}.diameter", body.diameter, "m",
            f"{who}: drag cylinder diameter of {body.name}", "> 0")
    b.param(f"{name}.drag_cd", f"{cf}.drag_cd", body.drag_cd, None,
            f"{who}: drag coefficient of {body.name} (Morison, normal flow)", ">= 0")


def params_variables(b: _Builder, p: UVMSParams, name_prefix: str, c_prefix: str, who: str,
                     payload_tunable: bool = False) -> None:
    """Every field of the core's uvms_params (fmus/core/uvms_core.h), from a preset.
    payload_tunable: payload_mass may change between steps (the plant: a pick-up mid-run)."""
    v, a = p.vehicle, p.arm
    N = lambda s: f"{name_prefix}{s}"  # noqa: E731
    C = lambda s: f"{c_prefix}.{s}"  # noqa: E731
    # vehicle
    b.param(N("vehicle.mass"), C("mass"), v.mass, "kg", f"{who}: vehicle mass", "> 0")
    b.param(N("vehicle.volume"), C("volume"), v.volume, "m3", f"{who}: vehicle displaced volume", "> 0")
    b.vec(N("vehicle.r_g"), C("r_g"), v.r_g, "m", f"{who}: vehicle centre of gravity, body frame", XYZ)
    b.vec(N("vehicle.r_b"), C("r_b"), v.r_b, "m", f"{who}: vehicle centre of buoyancy, body frame", XYZ)
    b.mat(N("vehicle.inertia"), C("inertia"), v.inertia, "kg.m2", f"{who}: vehicle inertia about the CG")
    dof = list(VEHICLE_AXES)
    b.vec(N("vehicle.added_mass"), C("added_mass"), v.added_mass, ["kg"] * 3 + ["kg.m2"] * 3,
          f"{who}: vehicle added mass magnitude", dof, rule=">= 0")
    b.vec(N("vehicle.linear_damping"), C("linear_damping"), v.linear_damping,
          ["kg/s"] * 3 + ["kg.m2/s"] * 3, f"{who}: vehicle linear damping magnitude", dof, rule=">= 0")
    b.vec(N("vehicle.quadratic_damping"), C("quadratic_damping"), v.quadratic_damping,
          ["kg/m"] * 3 + ["kg.m2"] * 3, f"{who}: vehicle quadratic damping magnitude", dof, rule=">= 0")
    b.const(N("vehicle.n_thr"), C("n_thr"), v.n_thrusters, f"{who}: number of thrusters (fixed at build)")
    for i, t in enumerate(v.thrusters):
        b.vec(N(f"vehicle.thruster[{i + 1}].position"), C(f"thr_position[{i}]"), t.position, "m",
              f"{who}: position of thruster {t.name}, body frame", XYZ)
        b.vec(N(f"vehicle.thruster[{i + 1}].direction"), C(f"thr_direction[{i}]"), t.direction, None,
              f"{who}: unit force direction of thruster {t.name} for a positive command", XYZ)
    b.param(N("vehicle.thruster_lag"), C("thruster_lag"), v.thruster_lag, "s",
            f"{who}: first-order lag of the thruster command", "> 0")
    b.const(N("vehicle.n_curve"), C("n_curve"), len(v.curve_pwm), f"{who}: points of the thrust curve (fixed at build)")
    b.vec(N("vehicle.curve_pwm"), C("curve_pwm"), v.curve_pwm, "us", f"{who}: thrust curve, PWM pulse width")
    b.vec(N("vehicle.curve_force"), C("curve_force"), v.curve_force, "N", f"{who}: thrust curve, force")
    # arm
    b.const(N("arm.m"), C("m"), a.n_joints, f"{who}: number of arm joints (fixed at build)")
    b.vec(N("arm.mount_xyz"), C("mount_xyz"), a.mount_xyz, "m", f"{who}: arm base position on the vehicle", XYZ)
    b.vec(N("arm.mount_rpy"), C("mount_rpy"), a.mount_rpy, "rad", f"{who}: arm base orientation on the vehicle", RPY)
    b.vec(N("arm.ee_xyz"), C("ee_xyz"), a.ee_xyz, "m", f"{who}: end effector in the last joint frame", XYZ)
    b.vec(N("arm.ee_rpy"), C("ee_rpy"), a.ee_rpy, "rad", f"{who}: end-effector orientation in the last joint frame", RPY)
    b.vec(N("arm.home"), C("home"), a.home, "rad", f"{who}: arm home pose", [j.name for j in a.joints])
    _body(b, N("arm.base"), C("base"), a.base, who)
    for j, jt in enumerate(a.joints):
        jn, jc = N(f"arm.joint[{j + 1}]"), C(f"joint[{j}]")
        w = f"{who}: joint {jt.name}"
        b.vec(f"{jn}.axis", f"{jc}.axis", jt.axis, None, f"{w} unit rotation axis in its frame", XYZ)
        b.vec(f"{jn}.xyz", f"{jc}.xyz", jt.xyz, "m", f"{w} offset from the parent frame", XYZ)
        b.vec(f"{jn}.rpy", f"{jc}.rpy", jt.rpy, "rad", f"{w} fixed rotation after the offset", RPY)
        b.param(f"{jn}.lower", f"{jc}.lower", jt.lower, "rad", f"{w} lower limit")
        b.param(f"{jn}.upper", f"{jc}.upper", jt.upper, "rad", f"{w} upper limit")
        b.param(f"{jn}.effort", f"{jc}.effort", jt.effort, "N.m", f"{w} torque limit", "> 0")
        b.param(f"{jn}.velocity", f"{jc}.velocity", jt.velocity, "rad/s", f"{w} velocity limit", "> 0")
        b.param(f"{jn}.armature", f"{jc}.armature", jt.armature, "kg.m2", f"{w} reflected actuator inertia", ">= 0")
        b.param(f"{jn}.friction", f"{jc}.friction", jt.friction, "N.m.s/rad", f"{w} viscous friction", ">= 0")
        _body(b, f"{jn}.link", f"{jc}.link", jt.link, who)
    # environment and payload
    b.param(N("env.rho"), C("rho"), p.env.rho, "kg/m3", f"{who}: water density", "> 0")
    b.param(N("env.g"), C("g"), p.env.g, "m/s2", f"{who}: gravity", "> 0")
    if payload_tunable:
        b.add(N("payload_mass"), "Real", "parameter", "tunable", p.payload_mass, "kg",
              f"{who}: point mass in the jaws at the end effector (tunable: may be set between steps, "
              f"a pick-up or a release)", C("payload_mass"), ">= 0")
    else:
        b.param(N("payload_mass"), C("payload_mass"), p.payload_mass, "kg",
                f"{who}: point mass in the jaws at the end effector", ">= 0")


def _sizes(p: UVMSParams) -> dict:
    return {"m": p.n_joints, "n": p.n, "n_thr": p.vehicle.n_thrusters, "n_curve": len(p.vehicle.curve_pwm)}


def _check_bounds(p: UVMSParams) -> None:
    bounds = {"joints": (p.n_joints, 8), "thrusters": (p.vehicle.n_thrusters, 12),
              "curve points": (len(p.vehicle.curve_pwm), 16)}
    for what, (k, kmax) in bounds.items():
        if k > kmax:
            raise UVMSError(f"preset has {k} {what}: the C core supports at most {kmax} "
                            f"(UVMS_MAX_* in fmus/core/uvms_core.h)")


# --------------------------------------------------------------------------- UVMSController
#: Gains fields in uvms_gains order: (field, unit (L = m or rad per axis), rule, description)
GAIN_SPECS = (
    ("C1", "1/s", "> 0", "the law's error gain C1 in U = edot + C1 e + C2 int(e)"),
    ("C2", "1/s2", ">= 0", "the law's integral gain C2 in U = edot + C1 e + C2 int(e)"),
    ("Kp", "1/s", "> 0", "the law's feedback gain on U"),
    ("sigma", "L/s2", ">= 0", "the law's switching gain (initial value when adaptive)"),
    ("phi", "L/s", ">= 0", "boundary layer of sat(U / phi) (0: sign), also smc_bl's layer"),
    ("K_bw", "1/s", "> 0", "observer bandwidth: K = K_bw diag(M(xi_0))"),
    ("int_limit", "L.s", ">= 0", "anti-windup clamp of int(e)"),
    ("obs_cross", None, ">= 0", "weight gamma of the observer's -M^-1 U term (paper: 1)"),
    ("adaptive", "bool", None, "adapt the switching gain sigma"),
    ("gamma", "1/s2", ">= 0", "adaptation rate of sigma"),
    ("lam", "1/s", ">= 0", "leakage of the sigma adaptation"),
    ("sigma_min", "L/s2", ">= 0", "lower bound of the adapted sigma"),
    ("sigma_max", "L/s2", ">= 0", "upper bound of the adapted sigma"),
    ("smc_lambda", "1/s", "> 0", "SMC sliding-surface slope"),
    ("smc_Ks", "L/s2", ">= 0", "SMC switching gain"),
    ("smc_phi", "L/s", ">= 0", "SMC boundary layer (0: sign)"),
    ("pid_wn", "1/s", "> 0", "PID bandwidth (triple pole at -wn)"),
)


def _gain_units(params: UVMSParams, u: str | None) -> list[str | None]:
    if u is None or "L" not in u:
        return [u] * params.n
    return [u.replace("L", "m" if i < 3 else "rad") for i in range(params.n)]


def controller_table(params: UVMSParams, gains: Gains | None = None, h: float = 0.001,
                     controller: str = "dob") -> FMUTable:
    """The controller FMU: the numpy Controller.step behind FMI (fmus/UVMSController/)."""
    _check_bounds(params)
    gains = gains or Gains()
    if controller not in CONTROLLER_TYPES:
        raise UVMSError(f"controller '{controller}': expected one of {list(CONTROLLER_TYPES)}")
    n, m, nt = params.n, params.n_joints, params.vehicle.n_thrusters
    ax = axis_names(params)
    thr = [t.name for t in params.vehicle.thrusters]
    b = _Builder()
    # inputs
    x0 = np.concatenate((np.zeros(6), params.arm.home))
    b.vec("xi_d", "in.xi_d", x0, _axis_units(params, ""), "desired task vector xi_d", ax,
          causality="input", variability="continuous")
    b.vec("xidot_d", "in.xidot_d", np.zeros(n), _axis_units(params, "/s"), "desired task velocity",
          ax, causality="input", variability="continuous")
    b.vec("xiddot_d", "in.xiddot_d", np.zeros(n), _axis_units(params, "/s2"),
          "desired task acceleration", ax, causality="input", variability="continuous")
    b.vec("eta", "in.eta", np.zeros(6), ["m"] * 3 + ["rad"] * 3,
          "measured vehicle pose eta (NED position, roll pitch yaw)", VEHICLE_AXES,
          causality="input", variability="continuous")
    b.vec("nu", "in.nu", np.zeros(6), ["m/s"] * 3 + ["rad/s"] * 3,
          "measured body velocity nu", ("u", "v", "w", "p", "q", "r"), causality="input",
          variability="continuous")
    b.vec("q", "in.q", params.arm.home, "rad", "measured joint angle", ax[6:], causality="input",
          variability="continuous")
    b.vec("qdot", "in.qdot", np.zeros(m), "rad/s", "measured joint rate", ax[6:], causality="input",
          variability="continuous")
    b.vec("thruster_enabled", "thruster_enabled", [True] * nt, None,
          "thruster usable by the allocation (false: failed, excluded)", thr, causality="input",
          variability="discrete", type_="Boolean")
    # outputs (computed by doStep from the inputs at the step's start)
    out = dict(causality="output", variability="discrete")
    b.vec("thrust", "out.thrust", np.zeros(nt), "N", "commanded thruster force", thr, **out)
    b.vec("esc", "out.esc", np.zeros(nt), None, "normalised ESC command in [-1, 1]", thr, **out)
    b.vec("tau_q", "out.tau_q", np.zeros(m), "N.m", "joint torque command (clipped to effort)", ax[6:], **out)
    force_units = ["N"] * 3 + ["N.m"] * (n - 3)
    b.vec("d_hat", "out.d_hat", np.zeros(n), force_units,
          "estimated lumped disturbance, task space (0 without observer)", ax, **out)
    b.vec("e", "out.e", np.zeros(n), _axis_units(params, ""), "tracking error xi_d - xi (angles wrapped)", ax, **out)
    b.vec("U", "out.U", np.zeros(n), _axis_units(params, "/s"),
          "augmented error U (sliding variable s for SMC)", ax, **out)
    # parameters
    b.param("controller_type", "controller_type", CONTROLLER_TYPES.index(controller), None,
            "control law: " + ", ".join(f"{i} {c}" for i, c in enumerate(CONTROLLER_TYPES)),
            type_="Integer", min=0, max=len(CONTROLLER_TYPES) - 1)
    b.param("h", "h", h, "s", "internal integration step of the observer and integrators "
            "(must divide the communication step)", "> 0")
    for f, unit, rule, desc in GAIN_SPECS:
        val = getattr(gains, f)
        if f == "adaptive":
            b.param("adaptive", "gains.adaptive", bool(val), None, desc, type_="Boolean")
        elif f == "obs_cross":
            b.param("obs_cross", "gains.obs_cross", float(val), None, desc, rule)
        else:
            b.vec(f, f"gains.{f}", _vec(val, n, f), _gain_units(params, unit), desc, ax, rule=rule)
    params_variables(b, params, "nominal.", "nominal", "nominal model")
    return b.table(
        "UVMSController",
        f"UVMS task-space controller (dob, no_observer, smc, smc_bl, pid) with disturbance observer "
        f"and thruster allocation; nominal model {params.vehicle.name} + {params.arm.name}",
        c_includes=("uvms_core.h", "model_types.h"),
        c_members=(("double", "time"), ("uvms_ctrl_input", "in"),
                   ("int", "thruster_enabled[UVMS_MAX_THRUSTERS]"), ("uvms_ctrl_output", "out"),
                   ("int", "controller_type"), ("double", "h"), ("uvms_gains", "gains"),
                   ("uvms_params", "nominal")),
        sizes=_sizes(params), default_step=0.01, default_stop=10.0)


# --------------------------------------------------------------------------- UVMSPlant
def plant_table(params: UVMSParams, dt_internal: float = 0.001, eta0=None, q0=None) -> FMUTable:
    """The plant FMU: coupled vehicle + arm truth dynamics, currents, sensors (fmus/UVMSPlant/)."""
    _check_bounds(params)
    m, nt = params.n_joints, params.vehicle.n_thrusters
    ax = axis_names(params)
    thr = [t.name for t in params.vehicle.thrusters]
    joints = ax[6:]
    nu_names = ("u", "v", "w", "p", "q", "r")
    eta0 = np.zeros(6) if eta0 is None else np.asarray(eta0, float)
    q0 = params.arm.home if q0 is None else np.asarray(q0, float)
    b = _Builder()
    # inputs
    b.vec("esc", "u.esc", np.zeros(nt), None, "normalised ESC command in [-1, 1]", thr,
          causality="input", variability="continuous")
    b.vec("tau_q", "u.tau_q", np.zeros(m), "N.m", "joint torque command", joints, causality="input",
          variability="continuous")
    b.vec("thruster_failed", "u.failed", [False] * nt, None,
          "thruster failed: its command and actuator state are forced to 0", thr,
          causality="input", variability="discrete", type_="Boolean")
    # outputs
    out = dict(causality="output", variability="continuous")
    b.vec("eta", "y.eta", np.zeros(6), ["m"] * 3 + ["rad"] * 3,
          "measured vehicle pose (truth + sensor noise)", VEHICLE_AXES, **out)
    b.vec("nu", "y.nu", np.zeros(6), ["m/s"] * 3 + ["rad/s"] * 3,
          "measured body velocity (truth + sensor noise)", nu_names, **out)
    b.vec("q", "y.q", np.zeros(m), "rad", "measured joint angle (truth + sensor noise)", joints, **out)
    b.vec("qdot", "y.qdot", np.zeros(m), "rad/s", "measured joint rate (truth + sensor noise)", joints, **out)
    b.vec("eta_true", "y.eta_true", np.zeros(6), ["m"] * 3 + ["rad"] * 3, "true vehicle pose", VEHICLE_AXES, **out)
    b.vec("nu_true", "y.nu_true", np.zeros(6), ["m/s"] * 3 + ["rad/s"] * 3, "true body velocity", nu_names, **out)
    b.vec("q_true", "y.q_true", np.zeros(m), "rad", "true joint angle", joints, **out)
    b.vec("qdot_true", "y.qdot_true", np.zeros(m), "rad/s", "true joint rate", joints, **out)
    b.vec("thrust", "y.thrust", np.zeros(nt), "N", "thruster force (after the lag)", thr, **out)
    b.vec("tau_thr", "y.tau_thr", np.zeros(6), ["N"] * 3 + ["N.m"] * 3,
          "body wrench of the thrusters B f", ("X", "Y", "Z", "K", "M", "N"), **out)
    b.vec("nudot", "y.nudot", np.zeros(6), ["m/s2"] * 3 + ["rad/s2"] * 3,
          "true body acceleration (dynamics at the step's end, inputs held)", nu_names, **out)
    b.vec("qddot", "y.qddot", np.zeros(m), "rad/s2", "true joint acceleration", joints, **out)
    b.vec("v_c", "y.v_c", np.zeros(3), "m/s", "ocean current velocity in NED", ("north", "east", "down"), **out)
    b.vec("ee", "y.ee", np.zeros(3), "m", "true end-effector position in NED", ("north", "east", "down"), **out)
    # parameters: model, switches, current, sensors, initial state, step
    params_variables(b, params, "", "params", "plant", payload_tunable=True)
    b.param("switches.damping", "sw.damping", True, None,
            "plant: vehicle damping, link drag and joint friction on", type_="Boolean")
    b.param("switches.hydrostatics", "sw.hydrostatics", True, None, "plant: weight and buoyancy on",
            type_="Boolean")
    b.param("switches.added_mass", "sw.added_mass", True, None, "plant: added mass on", type_="Boolean")
    cur = "current (bounded Gauss-Markov, uvms_fmu.currents)"
    b.param("current.mean_speed", "current.mean_speed", 0.0, "m/s", f"{cur}: mean speed Vc", ">= 0")
    b.param("current.mean_alpha", "current.mean_alpha", 0.0, "rad", f"{cur}: mean vertical flow angle alpha_c")
    b.param("current.mean_beta", "current.mean_beta", 0.0, "rad", f"{cur}: mean horizontal flow angle beta_c")
    comp = ("speed", "alpha", "beta")
    b.vec("current.mu", "current.mu", (0.1, 0.1, 0.1), "1/s", f"{cur}: inverse time constant", comp, rule=">= 0")
    b.vec("current.q", "current.q", (0.0, 0.0, 0.0), ["m2/s3", "rad2/s", "rad2/s"],
          f"{cur}: white-noise intensity (0: the component stays at its mean)", comp, rule=">= 0")
    b.param("current.speed_min", "current.speed_min", 0.0, "m/s", f"{cur}: lower speed bound", ">= 0")
    b.param("current.speed_max", "current.speed_max", 0.5, "m/s", f"{cur}: upper speed bound", ">= 0")
    b.param("current.angle_bound", "current.angle_bound", math.pi / 2, "rad",
            f"{cur}: both angles clamped to +-angle_bound", ">= 0")
    b.param("current.seed", "current.seed", 1, None, f"{cur}: random seed (>= 0)", type_="Integer", min=0)
    sen = "sensor noise (white, Gaussian)"
    b.vec("noise.eta", "noise.eta", np.zeros(6), ["m"] * 3 + ["rad"] * 3, f"{sen}: std of eta", VEHICLE_AXES, rule=">= 0")
    b.vec("noise.nu", "noise.nu", np.zeros(6), ["m/s"] * 3 + ["rad/s"] * 3, f"{sen}: std of nu", nu_names, rule=">= 0")
    b.param("noise.q", "noise.q", 0.0, "rad", f"{sen}: std of every joint angle", ">= 0")
    b.param("noise.qdot", "noise.qdot", 0.0, "rad/s", f"{sen}: std of every joint rate", ">= 0")
    b.param("noise.seed", "noise.seed", 0, None, f"{sen}: random seed (>= 0)", type_="Integer", min=0)
    b.vec("eta0", "x0.eta", eta0, ["m"] * 3 + ["rad"] * 3, "initial vehicle pose", VEHICLE_AXES)
    b.vec("nu0", "x0.nu", np.zeros(6), ["m/s"] * 3 + ["rad/s"] * 3, "initial body velocity", nu_names)
    b.vec("q0", "x0.q", q0, "rad", "initial joint angle", joints)
    b.vec("qdot0", "x0.qd", np.zeros(m), "rad/s", "initial joint rate", joints)
    b.vec("c_act0", "x0.c_act", np.zeros(nt), None, "initial actuator state (lagged command)", thr)
    b.param("dt_internal", "dt_internal", dt_internal, "s",
            "RK4 step of the plant (must divide the communication step)", "> 0")
    return b.table(
        "UVMSPlant",
        f"UVMS plant: coupled {params.vehicle.name} + {params.arm.name} dynamics (RK4), thrusters, "
        f"ocean current, sensor noise",
        c_includes=("uvms_core.h", "model_types.h"),
        c_members=(("double", "time"), ("plant_inputs", "u"), ("plant_outputs", "y"),
                   ("uvms_params", "params"), ("uvms_plant_switches", "sw"),
                   ("plant_current", "current"), ("plant_noise", "noise"),
                   ("uvms_plant_state", "x0"), ("double", "dt_internal")),
        sizes=_sizes(params), default_step=0.01, default_stop=10.0)


# --------------------------------------------------------------------------- UVMSPlanner
#: uvms_segment kinds of fmus/core/uvms_core.h (UVMS_SEG_*)
SEGMENT_KINDS = ("hold", "quintic", "sine")
MAX_SEGMENTS = 16  # UVMS_MAX_SEGMENTS

#: EndEffectorPlanner keyword arguments (uvms_ee_options): (name, unit, rule, description)
EE_OPTIONS = (
    ("near_radius", "m", "> 0", "distance to the goal where the arm takes over"),
    ("band", "m", "> 0", "width of the far/near blend"),
    ("K_clik", "1/s", "> 0", "CLIK gain on the task error"),
    ("damping", None, ">= 0", "damping of the pseudo-inverse"),
    ("arm_weight_far", None, "> 0", "arm weight far from the goal"),
    ("arm_weight_near", None, "> 0", "arm weight near the goal"),
    ("vehicle_weight_far", None, "> 0", "vehicle weight far from the goal"),
    ("vehicle_weight_near", None, "> 0", "vehicle weight near the goal"),
    ("limit_margin", "rad", "> 0", "joint-limit band where a joint becomes expensive"),
    ("limit_gain", None, ">= 0", "weight increase at a joint limit"),
)


def ee_option_defaults() -> dict[str, float]:
    """EndEffectorPlanner's defaults, read from its signature (one source of truth)."""
    import inspect

    from ..planner import EndEffectorPlanner

    sig = inspect.signature(EndEffectorPlanner.__init__).parameters
    return {name: float(sig[name].default) for name, *_ in EE_OPTIONS}


def planner_table(params: UVMSParams, h: float = 0.01) -> FMUTable:
    """The planner FMU: TrajectoryPlanner (segments) or EndEffectorPlanner (CLIK) (fmus/UVMSPlanner/)."""
    _check_bounds(params)
    n = params.n
    ax = axis_names(params)
    b = _Builder()
    out = dict(causality="output", variability="continuous")
    b.vec("xi_d", "y.xi_d", np.zeros(n), _axis_units(params, ""), "desired task vector xi_d", ax, **out)
    b.vec("xidot_d", "y.xidot_d", np.zeros(n), _axis_units(params, "/s"), "desired task velocity", ax, **out)
    b.vec("xiddot_d", "y.xiddot_d", np.zeros(n), _axis_units(params, "/s2"), "desired task acceleration", ax, **out)
    b.vec("ee_d", "y.ee_d", np.zeros(3), "m", "end-effector position of xi_d in NED",
          ("north", "east", "down"), **out)
    b.add("ee.distance", "Real", "output", "continuous", None, "m",
          "end-effector mode: remaining distance to the goal (0 in trajectory mode)", "y.distance")
    b.add("ee.alpha", "Real", "output", "continuous", None, None,
          "end-effector mode: far/near blend, 0 far .. 1 near (0 in trajectory mode)", "y.alpha")
    b.param("mode", "mode", 0, None, "0 trajectory (segments per task axis), 1 end-effector goal (CLIK)",
            type_="Integer", min=0, max=1)
    b.param("h", "h", h, "s", "end-effector mode: planner step (must divide the communication step)", "> 0")
    b.vec("xi0", "xi0", np.concatenate((np.zeros(6), params.arm.home)), _axis_units(params, ""),
          "initial task vector (held by axes without segments)", ax)
    b.param("n_segments", "n_segments", 0, None,
            f"trajectory mode: number of segments used (0..{MAX_SEGMENTS})", type_="Integer",
            min=0, max=MAX_SEGMENTS)
    kinds = ", ".join(f"{i} {k}" for i, k in enumerate(SEGMENT_KINDS))
    for k in range(MAX_SEGMENTS):
        sn, sc = f"segment[{k + 1}]", f"seg[{k}]"
        w = f"trajectory segment {k + 1}"
        b.param(f"{sn}.axis", f"{sc}.axis", 1, None, f"{w}: task axis 1..{n} (xi_d index)",
                type_="Integer", min=1, max=n)
        b.param(f"{sn}.kind", f"{sc}.kind", 0, None, f"{w}: {kinds}", type_="Integer", min=0,
                max=len(SEGMENT_KINDS) - 1)
        b.param(f"{sn}.t0", f"{sc}.t0", 0.0, "s", f"{w}: start time")
        b.param(f"{sn}.T", f"{sc}.T", 0.0, "s",
                f"{w}: duration (> 0 for quintic; sine and hold: 0 = for ever)", ">= 0")
        b.param(f"{sn}.target", f"{sc}.target", 0.0, None, f"{w}: quintic target (m or rad, per axis)")
        b.param(f"{sn}.amplitude", f"{sc}.amplitude", 0.0, None, f"{w}: sine amplitude (m or rad, per axis)")
        b.param(f"{sn}.omega", f"{sc}.omega", 0.0, "rad/s", f"{w}: sine angular frequency")
        b.param(f"{sn}.phase", f"{sc}.phase", 0.0, "rad", f"{w}: sine phase")
    b.vec("ee.goal", "ee.goal", np.zeros(3), "m", "end-effector mode: goal in NED (or offset, see goal_relative)",
          ("north", "east", "down"))
    b.param("ee.goal_relative", "ee.goal_relative", True, None,
            "end-effector mode: the goal is an offset from the initial end-effector position",
            type_="Boolean")
    b.param("ee.t0", "ee.t0", 0.0, "s", "end-effector mode: start of the straight-line move")
    b.param("ee.T", "ee.T", 40.0, "s", "end-effector mode: duration of the move", "> 0")
    defaults = ee_option_defaults()
    for name, unit, rule, desc in EE_OPTIONS:
        b.param(f"ee.{name}", f"ee_opt.{name}", defaults[name], unit, f"end-effector mode: {desc}", rule)
    params_variables(b, params, "model.", "model", "planner model")
    return b.table(
        "UVMSPlanner",
        f"UVMS reference planner: quintic / sine segments per task axis, or an end-effector goal by "
        f"weighted damped CLIK; model {params.vehicle.name} + {params.arm.name}",
        c_includes=("uvms_core.h", "model_types.h"),
        c_members=(("double", "time"), ("planner_outputs", "y"), ("int", "mode"), ("double", "h"),
                   ("double", "xi0[UVMS_MAX_N]"), ("int", "n_segments"),
                   ("uvms_segment", "seg[UVMS_MAX_SEGMENTS]"), ("planner_ee", "ee"),
                   ("uvms_ee_options", "ee_opt"), ("uvms_params", "model")),
        sizes=_sizes(params), default_step=0.01, default_stop=10.0)


def tables(params: UVMSParams) -> list[FMUTable]:
    """All FMU tables for one preset pair."""
    return [controller_table(params), plant_table(params), planner_table(params)]
