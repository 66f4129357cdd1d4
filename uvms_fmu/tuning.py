"""The fair comparison protocol: every controller's gains come from one scalar bandwidth w (rad/s)
through fixed, documented ratios, and w is chosen for each controller by the same grid search on the
undisturbed ("calm") scenarios, with the same cost. The tuned values are written to
`uvms_fmu/scenarios/tuned_gains.toml`, which `uvms compare` and `uvms demo` use.

Gain families (n task axes; every gain is per axis and the same on all axes, because the laws are
scaled by the controller's inertia M):
- dob / no_observer: C1 = 2 w, C2 = w^2, Kp = w, sigma = 0.05 w, phi = 0.05, observer K_bw = 4 w
  (the same w for both: the ablation differs only by d_hat = 0);
- smc: lambda = w, Ks = 0.3 w (m/s^2 per unit sign), phi = 0 (the classic sign function);
- smc_bl: the same with the paper's law's boundary layer phi = 0.05 (sat(s / phi));
- pid: triple pole at -w on the nominal diagonal inertia: Kd = 3 w m_ii, Kp = 3 w^2 m_ii, Ki = w^3 m_ii.

Cost of one run (undisturbed scenario): J = sum over the six vehicle axes and the joints of
RMS(e_i) / scale_i  +  0.02 * chattering index  +  0.002 * mean total thrust (N),
with scale = 0.05 m for positions, 2 deg for angles, 2 deg for joints; a run that diverges or
leaves the thrusters' range costs infinity.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

from .controllers import CONTROLLERS, Gains
from .errors import ConfigError, UVMSError

TUNED_GAINS = Path(__file__).parent / "scenarios" / "tuned_gains.toml"
GRID = (0.5, 0.7, 1.0, 1.4, 2.0, 2.8, 4.0, 5.6)
TUNING_SCENARIOS = ("exp1_heading_calm", "exp2_end_effector_calm")


def family(controller: str, w: float) -> dict:
    """The gains of `controller` for bandwidth w (rad/s)."""
    if controller in ("dob", "no_observer"):
        return {"C1": 2 * w, "C2": w * w, "Kp": w, "sigma": 0.05 * w, "phi": 0.05, "K_bw": 4 * w}
    if controller == "smc":
        return {"smc_lambda": w, "smc_Ks": 0.3 * w, "smc_phi": 0.0}
    if controller == "smc_bl":
        return {"smc_lambda": w, "smc_Ks": 0.3 * w, "phi": 0.05}
    if controller == "pid":
        return {"pid_wn": w}
    raise UVMSError(f"controller '{controller}': expected one of {sorted(CONTROLLERS)}")


def cost(run) -> float:
    from .metrics import chattering_index

    if not np.all(np.isfinite(run.e)) or np.max(np.abs(run.e[:, 0:3])) > 5.0:
        return math.inf
    scale = np.array([0.05] * 3 + [math.radians(2)] * 3 + [math.radians(2)] * (run.e.shape[1] - 6))
    rms = np.sqrt(np.mean(run.e ** 2, axis=0))
    effort = float(np.mean(np.sum(np.abs(run.thrust), axis=1)))
    return float(np.sum(rms / scale) + 0.02 * chattering_index(run) + 0.002 * effort)


def tune(controllers=tuple(CONTROLLERS), scenarios=TUNING_SCENARIOS, grid=GRID, duration=None,
         progress=print) -> dict[str, dict]:
    """Grid search of w per controller; returns {controller: {'w': w, 'cost': J, **gains}}."""
    from .scenario import load_scenario
    from .simulate import run

    out = {}
    scs = [load_scenario(s) for s in scenarios]
    for c in controllers:
        best = (math.inf, None)
        for w in grid:
            J = 0.0
            for sc in scs:
                try:
                    r = run(sc, c, gains=sc.make_gains(overrides=family(c, w)), duration=duration)
                    J += cost(r)
                except (np.linalg.LinAlgError, FloatingPointError, UVMSError):
                    J = math.inf
            progress(f"tune {c:12s} w = {w:4.2f} rad/s  cost = {J:.4g}")
            if J < best[0]:
                best = (J, w)
        if best[1] is None:
            raise UVMSError(f"tuning {c}: every bandwidth of the grid {grid} diverged")
        out[c] = {"w": best[1], "cost": best[0], **family(c, best[1])}
    return out


def write_tuned(tuned: dict[str, dict], path: Path = TUNED_GAINS, note: str = "") -> Path:
    lines = ["# Written by uvms_fmu.tuning.tune + write_tuned (what `uvms tune-grid --write` runs), the fair comparison protocol.",
             f"# {note}".rstrip(), ""]
    for c, vals in tuned.items():
        lines.append(f"[{c}]")
        for k, v in vals.items():
            lines.append(f"{k} = {float(v)!r}")
        lines.append("")
    path.write_text("\n".join(lines))
    return path


def load_tuned(controller: str, path: Path = TUNED_GAINS) -> dict:
    """Gain overrides for `controller` from the tuned-gains file ({} if it has none)."""
    if not path.exists():
        return {}
    with open(path, "rb") as fh:
        data = tomllib.load(fh)
    vals = dict(data.get(controller, {}))
    vals.pop("w", None)
    vals.pop("cost", None)
    known = set(Gains.__dataclass_fields__)
    for k in vals:
        if k not in known:
            raise ConfigError(str(path), f"{controller}.{k}", f"one of the gain names {sorted(known)}", k)
    return vals
