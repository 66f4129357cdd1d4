"""Comparison report of several runs: PNG plots in the style of Wang et al. 2023, Figs. 2-3, and a
Markdown page with the metrics tables.

Plots are drawn on matplotlib `Figure` objects rendered by the Agg canvas (no pyplot, no display,
no global backend change). Runs are grouped by scenario; every figure of a scenario overlays all
its controllers, one colour per controller. Angles are plotted in degrees (unwrapped, so a heading
near +-180 deg draws continuously), positions in m, forces in N and moments in N m.

Files written in `out_dir` per scenario <s> (a name made file-safe):

    <s>_attitude.png      heading psi and pitch theta with their references (Fig. 2 a, b)
    <s>_ee.png            end-effector x, y with their goal and |ee - ee_d| (Fig. 3 a, b);
                          only when some run has an end-effector goal
    <s>_errors.png        tracking errors of x, y, z, phi, theta, psi
    <s>_esc.png           ESC commands of all thrusters, one panel per controller (chattering)
    <s>_disturbance.png   d_hat vs d_true on the six vehicle axes for the observer controllers;
                          only when the scenario has one

and once: summary.csv (metrics.write_summary_csv) and report.md (tables + image links).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import metrics
from .results import LINEAR_AXES, VEHICLE_AXES, RunResult

#: Columns of the report's two tables.
TRACKING_KEYS = ("rms_x", "rms_y", "rms_z", "rms_phi", "rms_theta", "rms_psi",
                 "max_theta", "max_psi", "settle_psi", "ee_final", "ee_rms", "ee_max")
EFFORT_KEYS = ("effort_mean", "effort_rms", "effort_energy", "chatter")
OBSERVER_KEYS = ("obs_rms_x", "obs_rms_y", "obs_rms_z", "obs_rms_phi", "obs_rms_theta", "obs_rms_psi")

_DPI = 110
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
           "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


def safe_name(name: str) -> str:
    """`name` with every character outside [A-Za-z0-9._-] replaced by '_' (for file names)."""
    s = re.sub(r"[^A-Za-z0-9._-]", "_", str(name))
    return s or "_"


def _new_figure(nrows: int, ncols: int, height_per_row: float = 2.4, width: float = 9.0,
                hspace: float = 0.3):
    """A figure of nrows x ncols panels sharing the time axis, with fixed margins (in inches, so
    that they do not depend on the figure size; cheaper than tight_layout)."""
    height = height_per_row * nrows + 1.6
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False)
    fig.subplots_adjust(left=0.9 / width, right=1 - 0.25 / width, bottom=0.55 / height,
                        top=1 - 1.05 / height, hspace=hspace, wspace=0.28 if ncols > 1 else 0.2)
    return fig, axes


def _legend_above(ax) -> None:
    """The figure's legend (the entries of `ax`) in one or two rows above `ax`, outside the data."""
    n = len(ax.get_legend_handles_labels()[1])
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.02), ncol=min(max(n, 1), 6), fontsize=8,
              frameon=False, borderaxespad=0.0)


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=_DPI, metadata={"Software": None})
    return path


def _deg(a: np.ndarray) -> np.ndarray:
    """rad -> deg, unwrapped over the finite samples (plot only)."""
    a = np.asarray(a, dtype=float).copy()
    ok = np.isfinite(a)
    if ok.any():
        a[ok] = np.unwrap(a[ok])
    return np.degrees(a)


def _colors(runs: list[RunResult]) -> dict[str, str]:
    """One colour per controller, in order of first appearance."""
    out: dict[str, str] = {}
    for r in runs:
        out.setdefault(r.controller, _COLORS[len(out) % len(_COLORS)])
    return out


def _plot_reference(ax, runs: list[RunResult], values, colors) -> None:
    """The reference of the first run in black dashes; other runs' references only where they differ."""
    first = values(runs[0])
    ax.plot(runs[0].t, first, "k--", lw=1.2, label="reference")
    for r in runs[1:]:
        v = values(r)
        same = v.shape == first.shape and np.allclose(v, first, equal_nan=True)
        if not same:
            ax.plot(r.t, v, "--", color=colors[r.controller], lw=1.0, label=f"reference ({r.controller})")


# --------------------------------------------------------------------------- figures
def plot_attitude(runs: list[RunResult], path: Path, title: str) -> Path:
    """Heading psi (a) and pitch theta (b) vs time with their references (deg)."""
    colors = _colors(runs)
    fig, axes = _new_figure(2, 1, 2.8)
    for ax, axis, label in ((axes[0, 0], "psi", "heading psi"), (axes[1, 0], "theta", "pitch theta")):
        for r in runs:
            ax.plot(r.t, _deg(r.xi[:, r.axis(axis)]), color=colors[r.controller], lw=1.4, label=r.controller)
        _plot_reference(ax, runs, lambda r: _deg(r.xi_d[:, r.axis(axis)]), colors)
        ax.set_ylabel(f"{label} (deg)")
        ax.grid(True, alpha=0.3)
    _legend_above(axes[0, 0])
    fig.suptitle(f"{title}: attitude (a) heading, (b) pitch")
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)


def plot_end_effector(runs: list[RunResult], path: Path, title: str) -> Path:
    """End-effector x (a) and y (b) vs time with their goal, and |ee - ee_d| (m)."""
    colors = _colors(runs)
    fig, axes = _new_figure(3, 1, 2.5)
    for row, (j, name) in enumerate(((0, "x"), (1, "y"))):
        ax = axes[row, 0]
        for r in runs:
            ax.plot(r.t, r.ee[:, j], color=colors[r.controller], lw=1.4, label=r.controller)
        _plot_reference(ax, runs, lambda r: r.ee_d[:, j], colors)
        ax.set_ylabel(f"end effector {name} (m)")
    ax = axes[2, 0]
    for r in runs:
        ax.plot(r.t, metrics.ee_error_norm(r), color=colors[r.controller], lw=1.4, label=r.controller)
    ax.set_ylabel("|ee - ee_d| (m)")
    for a in axes[:, 0]:
        a.grid(True, alpha=0.3)
    _legend_above(axes[0, 0])
    fig.suptitle(f"{title}: end-effector trajectory (a) x, (b) y (NED)")
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)


def plot_errors(runs: list[RunResult], path: Path, title: str) -> Path:
    """Tracking errors e of x, y, z (m) and phi, theta, psi (deg), one panel per axis."""
    colors = _colors(runs)
    fig, axes = _new_figure(3, 2, 2.3, width=11.0)
    for j, axis in enumerate(VEHICLE_AXES):
        ax = axes[j % 3, j // 3]
        linear = axis in LINEAR_AXES
        for r in runs:
            e = r.e[:, r.axis(axis)]
            ax.plot(r.t, e if linear else np.degrees(e), color=colors[r.controller], lw=1.2,
                    label=r.controller)
        ax.set_ylabel(f"e_{axis} ({'m' if linear else 'deg'})")
        ax.grid(True, alpha=0.3)
    _legend_above(axes[0, 0])
    fig.suptitle(f"{title}: tracking errors xi_d - xi")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return _save(fig, path)


def plot_esc(runs: list[RunResult], path: Path, title: str) -> Path:
    """Normalised ESC commands of all thrusters, one panel per run (shows chattering)."""
    fig, axes = _new_figure(len(runs), 1, 2.2, hspace=0.45)
    for ax, r in zip(axes[:, 0], runs):
        for i, name in enumerate(r.thruster_names):
            ax.plot(r.t, r.esc[:, i], lw=0.8, label=name)
        ax.set_ylim(-1.08, 1.08)
        ax.set_ylabel("ESC command (1)")
        ax.set_title(f"{r.controller}: chattering index {metrics.chattering_index(r):.3g} 1/s", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=min(len(r.thruster_names), 8))
    fig.suptitle(f"{title}: thruster commands")
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)


def plot_disturbance(runs: list[RunResult], path: Path, title: str) -> Path:
    """Estimated d_hat (solid) vs true d_true (dashed) lumped disturbance on the six vehicle axes
    (N for x, y, z; N m for phi, theta, psi), for the given (observer) runs."""
    colors = _colors(runs)
    fig, axes = _new_figure(3, 2, 2.3, width=11.0)
    for j, axis in enumerate(VEHICLE_AXES):
        ax = axes[j % 3, j // 3]
        for r in runs:
            i = r.axis(axis)
            c = colors[r.controller]
            ax.plot(r.t, r.d_hat[:, i], color=c, lw=1.3, label=f"{r.controller} d_hat")
            ax.plot(r.t, r.d_true[:, i], "--", color=c, lw=1.0, alpha=0.8, label=f"{r.controller} d_true")
        ax.set_ylabel(f"d_{axis} ({'N' if axis in LINEAR_AXES else 'N m'})")
        ax.grid(True, alpha=0.3)
    _legend_above(axes[0, 0])
    fig.suptitle(f"{title}: estimated vs true lumped disturbance")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    return _save(fig, path)


# --------------------------------------------------------------------------- report
def _table_keys(runs: list[RunResult], keys) -> list[str]:
    """The keys with a finite value in at least one run (drops e.g. ee_* without an EE goal)."""
    sums = [metrics.summary(r) for r in runs]
    return [k for k in keys if any(k in s and np.isfinite(s[k]) for s in sums)]


def write_report(runs: list[RunResult], out_dir, title: str = "UVMS controller comparison") -> list[Path]:
    """Write the plots of every scenario, summary.csv and report.md into `out_dir` (created).

    Returns the paths written, in order: per scenario (in order of first appearance) its PNGs, then
    summary.csv, then report.md. File names are deterministic (see the module docstring).
    """
    if not runs:
        raise ValueError("write_report: expected at least one run, got none")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    scenarios: dict[str, list[RunResult]] = {}
    for r in runs:
        scenarios.setdefault(r.scenario, []).append(r)

    written: list[Path] = []
    md = [f"# {title}", "",
          "Generated by `uvms_fmu.report`. Units are SI; angles are in degrees in the tables and plots "
          "(rad inside the runs and in summary.csv). Settling band: max("
          f"{metrics.DEFAULT_ABS_TOL} m or rad, {metrics.DEFAULT_REL_TOL:.0%} of the step). "
          "All metrics are over the whole run.", ""]
    for scen, group in scenarios.items():
        s = safe_name(scen)
        t = f"{title} - {scen}"
        images = [("attitude", "Heading and pitch", plot_attitude(group, out_dir / f"{s}_attitude.png", t))]
        if any(np.isfinite(r.ee_d).all(axis=1).any() for r in group):
            images.append(("ee", "End-effector trajectory",
                           plot_end_effector(group, out_dir / f"{s}_ee.png", t)))
        images.append(("errors", "Tracking errors", plot_errors(group, out_dir / f"{s}_errors.png", t)))
        images.append(("esc", "Thruster commands", plot_esc(group, out_dir / f"{s}_esc.png", t)))
        observers = [r for r in group if r.has_observer]
        if observers:
            images.append(("disturbance", "Estimated vs true disturbance",
                           plot_disturbance(observers, out_dir / f"{s}_disturbance.png", t)))
        written += [p for *_, p in images]

        md += [f"## Scenario `{scen}`", "",
               "Controllers: " + ", ".join(f"`{r.controller}`" for r in group), "",
               "Tracking (angles in deg):", "", "```",
               metrics.table(group, _table_keys(group, TRACKING_KEYS) or ["rms_psi"]).rstrip("\n"), "```", "",
               "Effort and chattering:", "", "```",
               metrics.table(group, EFFORT_KEYS).rstrip("\n"), "```", ""]
        if observers:
            md += ["Observer error RMS(d_hat - d_true), observer controllers only:", "", "```",
                   metrics.table(observers, OBSERVER_KEYS).rstrip("\n"), "```", ""]
        for _, caption, p in images:
            md += [f"![{caption}]({p.name})", ""]

    written.append(metrics.write_summary_csv(runs, out_dir / "summary.csv"))
    md += ["All metrics of all runs: [summary.csv](summary.csv).", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(md))
    written.append(report)
    return written
