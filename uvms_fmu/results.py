"""The record of one closed-loop run (one scenario, one controller) and its CSV + JSON files.

A `RunResult` holds the logged signals of one simulation, sampled at the logging step `dt`:
sample k is at time `t[k]`. Task axes are xi = [x, y, z, phi, theta, psi, q_1 .. q_m]
(NED position in m, Euler angles in rad, joint angles in rad); n = 6 + m.

Files: `to_csv(path)` writes one wide CSV (one header row, then one row per sample, floats in
'%.17g' so that reading back is bit-exact) and a sidecar JSON next to it (`path` with the suffix
`.json`) holding scenario, controller, dt, the axis and thruster names and `meta`.
`RunResult.from_csv(path)` reads both back.

CSV columns, in this order (a = axis name, T = thruster name, j = joint name):

    t                      s
    <a>        xi          m | rad
    <a>_d      xi_d        m | rad
    <a>_dot    xidot       m/s | rad/s
    <a>_dot_d  xidot_d     m/s | rad/s
    e_<a>      e           m | rad      (xi_d - xi, angles phi, theta, psi wrapped)
    thrust_<T> thrust      N
    esc_<T>    esc         1            (normalised ESC command in [-1, 1])
    tau_<j>    tau_q       N m
    dhat_<a>   d_hat       N | N m      (estimated lumped disturbance, task space)
    dtrue_<a>  d_true      N | N m      (true lumped disturbance, task space)
    ee_x ee_y ee_z         m            (end-effector position, NED)
    ee_d_x ee_d_y ee_d_z   m            (desired end-effector position; nan where no EE goal)
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import ConfigError

#: The six vehicle axes, always the first six task axes.
VEHICLE_AXES = ("x", "y", "z", "phi", "theta", "psi")
#: Task axes measured in m (the others are angles in rad).
LINEAR_AXES = ("x", "y", "z")
#: Task axes whose error is wrapped to (-pi, pi].
WRAPPED_AXES = ("phi", "theta", "psi")
EE_AXES = ("x", "y", "z")

FORMAT_NAME = "uvms_fmu.RunResult"
FORMAT_VERSION = 1

# (field, column prefix, column suffix, which names): the CSV layout, in order, after 't'.
_LAYOUT = (
    ("xi", "", "", "axis"),
    ("xi_d", "", "_d", "axis"),
    ("xidot", "", "_dot", "axis"),
    ("xidot_d", "", "_dot_d", "axis"),
    ("e", "e_", "", "axis"),
    ("thrust", "thrust_", "", "thruster"),
    ("esc", "esc_", "", "thruster"),
    ("tau_q", "tau_", "", "joint"),
    ("d_hat", "dhat_", "", "axis"),
    ("d_true", "dtrue_", "", "axis"),
    ("ee", "ee_", "", "ee"),
    ("ee_d", "ee_d_", "", "ee"),
)
_ARRAY_FIELDS = ("t",) + tuple(f for f, *_ in _LAYOUT)


def sidecar_path(path) -> Path:
    """The JSON file that goes with the CSV `path`: the same path with the suffix '.json'."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        raise ValueError(f"run file {p}: expected a CSV path (not .json, which is the sidecar's suffix)")
    return p.with_suffix(".json")


def _json_default(obj):
    """Make numpy values and paths JSON-serialisable (arrays become lists)."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (set, frozenset)):
        return sorted(obj)
    raise TypeError(f"meta: value of type {type(obj).__name__} is not JSON-serialisable: {obj!r}")


@dataclass
class RunResult:
    """The logged signals of one closed-loop run; N samples, n = 6 + m task axes.

    Fields (arrays are float, indexed by sample k first):
        scenario, controller: names of the scenario and of the controller.
        axis_names: the n task-axis names: 'x', 'y', 'z', 'phi', 'theta', 'psi', then the joints.
        thruster_names: the n_thr thruster names (e.g. 'T1' .. 'T8').
        dt: logging step (s).
        t (N,): time (s).
        xi, xi_d (N, n): task pose and its reference (m, rad).
        xidot, xidot_d (N, n): task velocity and its reference (m/s, rad/s).
        e (N, n): tracking error xi_d - xi, phi/theta/psi wrapped to (-pi, pi] (m, rad).
        thrust (N, n_thr): thruster forces (N).
        esc (N, n_thr): normalised ESC commands in [-1, 1] (1).
        tau_q (N, m): joint torques (N m).
        d_hat (N, n): estimated lumped task-space disturbance (N, N m); zeros without observer.
        d_true (N, n): true lumped task-space disturbance (N, N m).
        ee, ee_d (N, 3): end-effector position and its goal in NED (m); ee_d is nan where the
            scenario has no end-effector goal.
        meta: free-form, JSON-serialisable run information (seed, parameters, ...).

    Lists are accepted for the arrays and converted to float numpy arrays; shapes are checked.
    """

    scenario: str
    controller: str
    axis_names: list[str]
    thruster_names: list[str]
    dt: float
    t: np.ndarray
    xi: np.ndarray
    xi_d: np.ndarray
    xidot: np.ndarray
    xidot_d: np.ndarray
    e: np.ndarray
    thrust: np.ndarray
    esc: np.ndarray
    tau_q: np.ndarray
    d_hat: np.ndarray
    d_true: np.ndarray
    ee: np.ndarray
    ee_d: np.ndarray
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.scenario = str(self.scenario)
        self.controller = str(self.controller)
        self.axis_names = [str(a) for a in self.axis_names]
        self.thruster_names = [str(a) for a in self.thruster_names]
        self.dt = float(self.dt)
        if self.meta is None:
            self.meta = {}
        if tuple(self.axis_names[:6]) != VEHICLE_AXES:
            raise ValueError(f"RunResult.axis_names: expected the first six to be {list(VEHICLE_AXES)}, "
                             f"got {self.axis_names[:6]}")
        for f in _ARRAY_FIELDS:
            setattr(self, f, np.asarray(getattr(self, f), dtype=float))
        if self.t.ndim != 1:
            raise ValueError(f"RunResult.t: expected shape (N,), got {self.t.shape}")
        N = self.t.shape[0]
        widths = {"axis": self.n, "thruster": len(self.thruster_names), "joint": self.m, "ee": 3}
        for f, _, _, kind in _LAYOUT:
            a = getattr(self, f)
            if a.shape != (N, widths[kind]):
                raise ValueError(f"RunResult.{f}: expected shape ({N}, {widths[kind]}), got {a.shape}")
        cols = self.columns()
        if len(set(cols)) != len(cols):
            dup = sorted({c for c in cols if cols.count(c) > 1})
            raise ValueError(f"RunResult: axis/thruster names give duplicate CSV columns {dup}")
        bad = [c for c in cols if any(ch in c for ch in ',"\n\r') or not c]
        if bad:
            raise ValueError(f"RunResult: names must be non-empty and free of commas, quotes and "
                             f"newlines, got columns {bad}")

    # ------------------------------------------------------------------ sizes and names
    @property
    def n(self) -> int:
        """Number of task axes (6 + m)."""
        return len(self.axis_names)

    @property
    def m(self) -> int:
        """Number of arm joints."""
        return len(self.axis_names) - 6

    @property
    def n_samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def joint_names(self) -> list[str]:
        return list(self.axis_names[6:])

    @property
    def duration(self) -> float:
        """t[-1] - t[0] (s); 0 for fewer than two samples."""
        return float(self.t[-1] - self.t[0]) if self.n_samples > 1 else 0.0

    @property
    def has_observer(self) -> bool:
        """Whether the controller estimates the disturbance: meta['uses_observer'] if given, else
        whether any finite d_hat sample is non-zero."""
        if "uses_observer" in self.meta:
            return bool(self.meta["uses_observer"])
        d = self.d_hat[np.isfinite(self.d_hat)]
        return bool(np.any(d != 0.0))

    def axis(self, name: str) -> int:
        """Index of the task axis `name` in xi."""
        try:
            return self.axis_names.index(name)
        except ValueError:
            raise KeyError(f"run {self.scenario}/{self.controller}: no task axis {name!r}; "
                           f"axes are {self.axis_names}") from None

    def columns(self) -> list[str]:
        """The CSV header, in column order (see the module docstring)."""
        names = {"axis": self.axis_names, "thruster": self.thruster_names,
                 "joint": self.joint_names, "ee": list(EE_AXES)}
        cols = ["t"]
        for _, pre, suf, kind in _LAYOUT:
            cols += [f"{pre}{a}{suf}" for a in names[kind]]
        return cols

    def to_array(self) -> np.ndarray:
        """All signals side by side, (N, len(columns())), in CSV column order."""
        return np.column_stack([self.t[:, None]] + [getattr(self, f) for f, *_ in _LAYOUT])

    # ------------------------------------------------------------------ construction
    @classmethod
    def zeros(cls, scenario: str, controller: str, axis_names, thruster_names, t,
              dt: float | None = None, meta: dict | None = None) -> RunResult:
        """A run with every signal zero (ee_d nan), sized from `t` (s); fill it in afterwards.

        dt defaults to t[1] - t[0] (or nan for a single sample).
        """
        t = np.asarray(t, dtype=float)
        N, n, k = t.shape[0], len(axis_names), len(thruster_names)
        if dt is None:
            dt = float(t[1] - t[0]) if N > 1 else math.nan
        z = lambda w: np.zeros((N, w))  # noqa: E731
        return cls(scenario, controller, list(axis_names), list(thruster_names), dt, t.copy(),
                   z(n), z(n), z(n), z(n), z(n), z(k), z(k), z(max(n - 6, 0)), z(n), z(n), z(3),
                   np.full((N, 3), np.nan), dict(meta or {}))

    # ------------------------------------------------------------------ files
    def to_csv(self, path) -> Path:
        """Write the CSV at `path` and the sidecar JSON at `path` with suffix .json.

        Floats are written with '%.17g' (nan, inf as 'nan', 'inf'), which reads back bit-exactly.
        Returns the CSV path.
        """
        path = Path(path)
        side = sidecar_path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        data = self.to_array()
        with open(path, "w", newline="") as fh:
            fh.write(",".join(self.columns()) + "\n")
            if data.size:
                np.savetxt(fh, data, fmt="%.17g", delimiter=",")
        info = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "csv": path.name,
            "scenario": self.scenario,
            "controller": self.controller,
            "dt": self.dt,
            "axis_names": self.axis_names,
            "thruster_names": self.thruster_names,
            "n_samples": self.n_samples,
            "meta": self.meta,
        }
        side.write_text(json.dumps(info, indent=2, default=_json_default) + "\n")
        return path

    @classmethod
    def from_csv(cls, path) -> RunResult:
        """Read a run written by `to_csv` (the CSV and its sidecar JSON).

        Array values come back bit-exactly; `meta` comes back as JSON gives it (numpy arrays and
        tuples written by `to_csv` come back as lists). Raises ConfigError for a missing or
        inconsistent file.
        """
        path = Path(path)
        side = sidecar_path(path)
        if not path.is_file():
            raise ConfigError(str(path), "(file)", "an existing run CSV", "no such file")
        if not side.is_file():
            raise ConfigError(str(side), "(file)", f"the sidecar JSON of {path.name}", "no such file")
        try:
            info = json.loads(side.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(str(side), "(file)", "valid JSON", str(exc)) from exc
        for key in ("scenario", "controller", "dt", "axis_names", "thruster_names"):
            if key not in info:
                raise ConfigError(str(side), key, "present", "missing")
        if info.get("format", FORMAT_NAME) != FORMAT_NAME:
            raise ConfigError(str(side), "format", repr(FORMAT_NAME), info.get("format"))

        with open(path, newline="") as fh:
            header = fh.readline().rstrip("\r\n").split(",")
            rows = [line for line in fh.read().splitlines() if line.strip()]
        # Check the header against the names before building anything from the numbers.
        probe = cls.zeros(info["scenario"], info["controller"], info["axis_names"],
                          info["thruster_names"], np.zeros(0), dt=info["dt"])
        expected = probe.columns()
        if header != expected:
            diff = next((i for i, (a, b) in enumerate(zip(header, expected)) if a != b),
                        min(len(header), len(expected)))
            raise ConfigError(str(path), "header", f"{len(expected)} columns matching {side.name} "
                              f"(column {diff}: {expected[diff:diff + 1]})",
                              f"{len(header)} columns (column {diff}: {header[diff:diff + 1]})")
        ncol = len(expected)
        data = np.empty((len(rows), ncol))
        for k, line in enumerate(rows):
            vals = line.split(",")
            if len(vals) != ncol:
                raise ConfigError(str(path), f"row {k + 2}", f"{ncol} values", f"{len(vals)} values")
            try:
                data[k] = [float(v) for v in vals]
            except ValueError as exc:
                raise ConfigError(str(path), f"row {k + 2}", "numbers", str(exc)) from exc

        arrays, c = {"t": data[:, 0]}, 1
        widths = {"axis": probe.n, "thruster": len(probe.thruster_names), "joint": probe.m, "ee": 3}
        for f, _, _, kind in _LAYOUT:
            w = widths[kind]
            arrays[f] = data[:, c:c + w].copy()
            c += w
        return cls(info["scenario"], info["controller"], info["axis_names"], info["thruster_names"],
                   info["dt"], meta=info.get("meta") or {}, **arrays)
