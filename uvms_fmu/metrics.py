"""Performance metrics of one run (`RunResult`), a flat summary and a comparison table.

Every metric is a pure function of a RunResult (no I/O, except `write_summary_csv`). Units are SI
and angles are in rad everywhere, except in `table`, which reports angles in degrees (its header
says 'deg'). Task-axis metrics are per axis, in the order of `run.axis_names`.

Time window: every metric takes `t_from`, `t_to` (s) and uses the samples with
t_from <= t[k] <= t_to; the defaults are the whole run. A window without samples raises ValueError.
Time averages are sample means (the logging step is uniform); integrals use the trapezoidal rule.
NaN samples are ignored by the RMS / max / mean metrics (an axis with no finite sample gives nan).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from .results import LINEAR_AXES, WRAPPED_AXES, RunResult

#: Columns `table` shows by default.
DEFAULT_TABLE_KEYS = (
    "rms_x", "rms_y", "rms_z", "rms_phi", "rms_theta", "rms_psi",
    "max_theta", "max_psi", "settle_psi",
    "ee_final", "ee_rms", "effort_mean", "chatter",
)

#: Default settling band: abs_tol (m for x, y, z; rad for the angles and joints) and rel_tol (1).
DEFAULT_ABS_TOL = 0.01
DEFAULT_REL_TOL = 0.02


# --------------------------------------------------------------------------- helpers
def window(run: RunResult, t_from: float | None = None, t_to: float | None = None) -> np.ndarray:
    """Indices of the samples with t_from <= t <= t_to (s); None means the run's start / end."""
    lo = -math.inf if t_from is None else float(t_from)
    hi = math.inf if t_to is None else float(t_to)
    idx = np.flatnonzero((run.t >= lo) & (run.t <= hi))
    if idx.size == 0:
        span = f"[{run.t[0]}, {run.t[-1]}] s" if run.n_samples else "no samples"
        raise ValueError(f"run {run.scenario}/{run.controller}: window [{t_from}, {t_to}] s holds no "
                         f"samples (the run covers {span})")
    return idx


def _nanrms(a: np.ndarray) -> np.ndarray:
    """RMS along axis 0 over the non-nan entries; nan where a column has none."""
    a = np.asarray(a, dtype=float)
    ok = ~np.isnan(a)
    cnt = ok.sum(axis=0)
    ssq = np.where(ok, a * a, 0.0).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, np.sqrt(ssq / np.maximum(cnt, 1)), np.nan)


def _nanmaxabs(a: np.ndarray) -> np.ndarray:
    """max |a| along axis 0 over the non-nan entries; nan where a column has none."""
    a = np.abs(np.asarray(a, dtype=float))
    ok = ~np.isnan(a)
    m = np.where(ok, a, -np.inf).max(axis=0, initial=-np.inf)
    return np.where(ok.any(axis=0), m, np.nan)


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    """Trapezoidal integral of y(t); 0 for fewer than two samples."""
    if y.shape[0] < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _wrap(a):
    """Wrap angles to (-pi, pi] (rad)."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    return np.where(w == -math.pi, math.pi, w)


# --------------------------------------------------------------------------- task axes
def rms_error(run: RunResult, t_from=None, t_to=None) -> np.ndarray:
    """RMS of the tracking error e per task axis over the window, (n,) (m or rad)."""
    return _nanrms(run.e[window(run, t_from, t_to)])


def max_abs_error(run: RunResult, t_from=None, t_to=None) -> np.ndarray:
    """max |e| per task axis over the window, (n,) (m or rad)."""
    return _nanmaxabs(run.e[window(run, t_from, t_to)])


def step_size(run: RunResult, t_from=None, t_to=None) -> np.ndarray:
    """Size of the commanded move per task axis, (n,) (m or rad): |xi_d(last) - xi(first)| over the
    window, wrapped to (-pi, pi] for phi, theta, psi.

    This is the reference's step when the reference starts at the current pose (a planned move) and
    also when the reference jumps at the window's start (a pure step).
    """
    idx = window(run, t_from, t_to)
    d = run.xi_d[idx[-1]] - run.xi[idx[0]]
    for i, a in enumerate(run.axis_names):
        if a in WRAPPED_AXES:
            d[i] = _wrap(d[i])
    return np.abs(d)


def settling_band(run: RunResult, t_from=None, t_to=None, abs_tol=DEFAULT_ABS_TOL,
                  rel_tol=DEFAULT_REL_TOL) -> np.ndarray:
    """The settling band per task axis, (n,): max(abs_tol, rel_tol * step_size) (m or rad).

    abs_tol is a scalar or (n,) values in the axes' units; rel_tol is a fraction (0.02 = 2 %).
    """
    abs_tol = np.broadcast_to(np.asarray(abs_tol, dtype=float), (run.n,))
    return np.maximum(abs_tol, float(rel_tol) * step_size(run, t_from, t_to))


def settling_time(run: RunResult, t_from=None, t_to=None, abs_tol=DEFAULT_ABS_TOL,
                  rel_tol=DEFAULT_REL_TOL) -> np.ndarray:
    """Settling time per task axis, (n,) (s).

    Definition: with band = max(abs_tol, rel_tol * |step size|) (see `settling_band`, `step_size`),
    the settling time is the first time t_s after which |e| <= band holds at every later sample of
    the window, measured from the window's start (t_from if given, else t[0]):

    - if |e| is within the band at every sample of the window, t_s = 0;
    - if the last sample of the window is outside the band (or nan), the axis never settled: nan;
    - otherwise t_s is the crossing of the band between the last sample outside and the next one
      inside, found by linear interpolation of |e| (so it is not quantised to the logging step).
    """
    idx = window(run, t_from, t_to)
    t0 = float(run.t[idx[0]]) if t_from is None else float(t_from)
    tt = run.t[idx]
    ae = np.abs(run.e[idx])
    band = settling_band(run, t_from, t_to, abs_tol, rel_tol)
    out = np.full(run.n, np.nan)
    for i in range(run.n):
        outside = ~(ae[:, i] <= band[i])  # nan counts as outside
        if outside[-1]:
            continue
        if not outside.any():
            out[i] = 0.0
            continue
        k = int(np.flatnonzero(outside)[-1])  # last sample outside; k + 1 is inside
        a0, a1 = ae[k, i], ae[k + 1, i]
        frac = (a0 - band[i]) / (a0 - a1) if np.isfinite(a0) and a0 > a1 else 1.0
        out[i] = tt[k] + frac * (tt[k + 1] - tt[k]) - t0
    return out


# --------------------------------------------------------------------------- end effector
def ee_error_norm(run: RunResult) -> np.ndarray:
    """|ee - ee_d| per sample, (N,) (m); nan where ee_d (or ee) is not finite."""
    ok = np.all(np.isfinite(run.ee_d), axis=1) & np.all(np.isfinite(run.ee), axis=1)
    err = np.full(run.n_samples, np.nan)
    err[ok] = np.linalg.norm(run.ee[ok] - run.ee_d[ok], axis=1)
    return err


def ee_error(run: RunResult, t_from=None, t_to=None) -> dict[str, float]:
    """End-effector position error |ee - ee_d| (m) over the window's samples where ee_d is finite.

    Returns {'final': at the last such sample, 'rms': RMS, 'max': maximum}; all nan when the window
    has no end-effector goal.
    """
    err = ee_error_norm(run)[window(run, t_from, t_to)]
    err = err[np.isfinite(err)]
    if err.size == 0:
        return {"final": math.nan, "rms": math.nan, "max": math.nan}
    return {"final": float(err[-1]), "rms": float(np.sqrt(np.mean(err ** 2))), "max": float(err.max())}


# --------------------------------------------------------------------------- actuation
def control_effort(run: RunResult, t_from=None, t_to=None) -> dict[str, float]:
    """Thruster effort over the window, with S(t) = sum_i |thrust_i(t)| (N):

    'mean': time mean of S (N); 'rms': RMS over time of S (N);
    'energy': integral of sum_i thrust_i^2 dt (N^2 s, trapezoidal rule).
    """
    idx = window(run, t_from, t_to)
    f = run.thrust[idx]
    s = np.nansum(np.abs(f), axis=1)
    return {"mean": float(np.mean(s)), "rms": float(np.sqrt(np.mean(s ** 2))),
            "energy": _trapz(np.nansum(f ** 2, axis=1), run.t[idx])}


def esc_total_variation(run: RunResult, t_from=None, t_to=None) -> np.ndarray:
    """Total variation of each ESC command over the window, sum_k |esc[k+1,i] - esc[k,i]|, (n_thr,) (1)."""
    esc = run.esc[window(run, t_from, t_to)]
    if esc.shape[0] < 2:
        return np.zeros(esc.shape[1])
    return np.nansum(np.abs(np.diff(esc, axis=0)), axis=0)


def chattering_index(run: RunResult, t_from=None, t_to=None) -> float:
    """Chattering index (1/s): total variation of all ESC commands per second,
    sum_k sum_i |esc[k+1,i] - esc[k,i]| / (t_last - t_first) over the window; nan for zero duration.

    A thruster reversing between -1 and +1 once per second adds 2 / s per reversal.
    """
    idx = window(run, t_from, t_to)
    duration = float(run.t[idx[-1]] - run.t[idx[0]])
    if not duration > 0:
        return math.nan
    return float(esc_total_variation(run, t_from, t_to).sum() / duration)


# --------------------------------------------------------------------------- observer
def observer_rms_error(run: RunResult, t_from=None, t_to=None) -> np.ndarray:
    """RMS of d_hat - d_true per task axis over the window, (n,) (N for x, y, z; N m otherwise).

    NaN samples are skipped. Meaningful for observer controllers only; for the others (d_hat = 0)
    it is the RMS of the true disturbance, returned anyway.
    """
    idx = window(run, t_from, t_to)
    return _nanrms(run.d_hat[idx] - run.d_true[idx])


# --------------------------------------------------------------------------- summary
def summary(run: RunResult, t_from=None, t_to=None, *, abs_tol=DEFAULT_ABS_TOL,
            rel_tol=DEFAULT_REL_TOL) -> dict[str, float]:
    """All metrics of one run as a flat dict of floats (SI units, angles in rad), in this order:

        rms_<a>, max_<a>, settle_<a>   for every task axis a (m or rad; s)
        ee_final, ee_rms, ee_max        end-effector error (m; nan without EE goal)
        effort_mean, effort_rms (N), effort_energy (N^2 s)
        chatter                         (1/s)
        obs_rms_<a>                     for every task axis a (N or N m)

    `key_units(key)` gives each key's unit.
    """
    out: dict[str, float] = {}
    rms, mx = rms_error(run, t_from, t_to), max_abs_error(run, t_from, t_to)
    st = settling_time(run, t_from, t_to, abs_tol, rel_tol)
    for name, values in (("rms", rms), ("max", mx), ("settle", st)):
        for a, v in zip(run.axis_names, values):
            out[f"{name}_{a}"] = float(v)
    for k, v in ee_error(run, t_from, t_to).items():
        out[f"ee_{k}"] = v
    for k, v in control_effort(run, t_from, t_to).items():
        out[f"effort_{k}"] = v
    out["chatter"] = chattering_index(run, t_from, t_to)
    for a, v in zip(run.axis_names, observer_rms_error(run, t_from, t_to)):
        out[f"obs_rms_{a}"] = float(v)
    return out


def key_units(key: str) -> tuple[str, str, float]:
    """(SI unit, table unit, factor from SI to the table unit) of a summary key.

    Angular errors (rms_/max_ of phi, theta, psi and the joints, all revolute) are rad in the
    summary and deg in the table; everything else keeps its SI unit.
    """
    for prefix in ("rms_", "max_"):
        if key.startswith(prefix):
            if key[len(prefix):] in LINEAR_AXES:
                return "m", "m", 1.0
            return "rad", "deg", 180.0 / math.pi
    if key.startswith("settle_"):
        return "s", "s", 1.0
    if key.startswith("obs_rms_"):
        u = "N" if key[len("obs_rms_"):] in LINEAR_AXES else "N m"
        return u, u, 1.0
    fixed = {"ee_final": "m", "ee_rms": "m", "ee_max": "m", "effort_mean": "N", "effort_rms": "N",
             "effort_energy": "N^2 s", "chatter": "1/s"}
    u = fixed.get(key, "")
    return u, u, 1.0


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    v = float(v)
    return "nan" if math.isnan(v) else f"{v:.4g}"


def table(runs: list[RunResult], keys=DEFAULT_TABLE_KEYS, t_from=None, t_to=None, *,
          abs_tol=DEFAULT_ABS_TOL, rel_tol=DEFAULT_REL_TOL) -> str:
    """A plain-text comparison table: one row per run (labelled by its controller, and by its
    scenario too when the runs span several), one column per summary key.

    The header gives each column's unit in brackets. Angles are reported in DEGREES here
    ('[deg]' in the header: rms_/max_ of phi, theta, psi and the joints), although the summary
    holds them in rad. A key a run does not have shows 'n/a'; a key no run has raises KeyError.
    """
    if not runs:
        raise ValueError("table: expected at least one run, got none")
    keys = list(keys)
    sums = [summary(r, t_from, t_to, abs_tol=abs_tol, rel_tol=rel_tol) for r in runs]
    unknown = [k for k in keys if all(k not in s for s in sums)]
    if unknown:
        raise KeyError(f"table: unknown summary keys {unknown}; known keys are {list(sums[0])}")
    multi = len({r.scenario for r in runs}) > 1
    header = (["scenario"] if multi else []) + ["controller"]
    header += [f"{k} [{key_units(k)[1]}]" if key_units(k)[1] else k for k in keys]
    rows = []
    for r, s in zip(runs, sums):
        label = ([r.scenario] if multi else []) + [r.controller]
        rows.append(label + [_fmt(s[k] * key_units(k)[2]) if k in s else "n/a" for k in keys])
    nlab = 2 if multi else 1
    widths = [max(len(row[j]) for row in [header] + rows) for j in range(len(header))]

    def line(cells):
        return "  ".join(c.ljust(w) if j < nlab else c.rjust(w)
                         for j, (c, w) in enumerate(zip(cells, widths))).rstrip()

    out = [line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    return "\n".join(out) + "\n"


def write_summary_csv(runs: list[RunResult], path, t_from=None, t_to=None, *,
                      abs_tol=DEFAULT_ABS_TOL, rel_tol=DEFAULT_REL_TOL) -> Path:
    """Write every run's `summary` to one CSV: columns scenario, controller, then the union of
    the summary keys (in order of first appearance); SI units, angles in rad (see `key_units`);
    floats in '%.17g', empty where a run lacks a key. Returns the path.
    """
    path = Path(path)
    sums = [summary(r, t_from, t_to, abs_tol=abs_tol, rel_tol=rel_tol) for r in runs]
    keys: list[str] = []
    for s in sums:
        keys += [k for k in s if k not in keys]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["scenario", "controller"] + keys)
        for r, s in zip(runs, sums):
            w.writerow([r.scenario, r.controller] + ["%.17g" % s[k] if k in s else "" for k in keys])
    return path
