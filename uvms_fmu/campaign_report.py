"""The report of a campaign (uvms_fmu.campaign): per scenario and controller, the distributions of
the metrics (box plots), the success rates against the SPEC's thresholds, the worst samples with
their parameters, and the paired comparison of the paper's law (`dob`) with every other controller
on the same samples.

    text = write_report(load_spec("campaigns/paper_experiments.toml"), into=Path("docs/campaigns.md"))

Only *complete* samples enter the statistics of a scenario: those that every controller of the
campaign has finished (a partial campaign still compares like with like). A run that failed
(status 'error': the co-simulation stopped, e.g. the plant's state became invalid) counts as a
failure against every threshold and as the worst value (+inf) of every metric in the paired
comparison.

Paired comparison of dob against a controller X on a metric: over the complete samples, the
fraction where dob's value is lower ("dob wins"), the median ratio dob / X over the samples where
both are finite and positive, and a two-sided sign test (scipy.stats.binomtest) on the wins and
losses (ties left out). The verdict is "better" when dob wins in more than half the samples with
p < 0.01, "worse" when it loses so, "no clear difference" otherwise.

Pure functions (`complete_samples`, `success_rates`, `paired`, `worst`, `split_by_parameter`)
work on the table's rows (uvms_fmu.campaign.read_table); `write_report` does the I/O.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from .campaign import PARAMETERS, CampaignSpec, read_table, success
from .metrics import key_units

BEGIN = "<!-- campaign-report:begin -->"
END = "<!-- campaign-report:end -->"
REFERENCE = "dob"
ALPHA = 0.01
EXTRA_METRICS = ("chatter", "effort_mean", "cost")


# --------------------------------------------------------------------------- analysis
def complete_samples(rows: list[dict], scenario: str, controllers) -> list[int]:
    """Sample ids of `scenario` that every controller has finished (in the table)."""
    have: dict[int, set] = {}
    for r in rows:
        if r["scenario"] == scenario:
            have.setdefault(r["sample"], set()).add(r["controller"])
    return sorted(s for s, cs in have.items() if set(controllers) <= cs)


def by_key(rows, scenario, samples) -> dict[tuple[str, int], dict]:
    keep = set(samples)
    return {(r["controller"], r["sample"]): r for r in rows if r["scenario"] == scenario and r["sample"] in keep}


def value(row: dict, metric: str) -> float:
    """The metric of a run; +inf for a failed run or a missing / nan value (worst)."""
    if row.get("status") != "ok":
        return math.inf
    v = row.get(metric, math.nan)
    return float(v) if isinstance(v, float) and not math.isnan(v) else math.inf


def success_rates(rows_by: dict, controllers, samples, limits: dict) -> dict[str, dict]:
    """{controller: {'n', 'finished', 'success', <metric>: pass fraction}}."""
    out = {}
    for c in controllers:
        rs = [rows_by[(c, s)] for s in samples]
        n = len(rs)
        d = {"n": n, "finished": sum(r["status"] == "ok" for r in rs) / n if n else math.nan,
             "success": sum(success(r, limits) for r in rs) / n if n else math.nan}
        for k, lim in limits.items():
            d[k] = sum(value(r, k) <= lim for r in rs) / n if n else math.nan
        out[c] = d
    return out


def paired(rows_by: dict, a: str, b: str, samples, metric: str) -> dict:
    """a against b on `metric` over the same samples: wins (a lower), losses, ties, median ratio
    a / b (finite positive pairs), sign-test p value and the verdict for a."""
    from scipy.stats import binomtest

    va = np.array([value(rows_by[(a, s)], metric) for s in samples])
    vb = np.array([value(rows_by[(b, s)], metric) for s in samples])
    wins, losses = int(np.sum(va < vb)), int(np.sum(va > vb))
    ties = len(samples) - wins - losses
    ok = np.isfinite(va) & np.isfinite(vb) & (va > 0) & (vb > 0)
    ratio = float(np.exp(np.median(np.log(va[ok] / vb[ok])))) if ok.any() else math.nan
    p = float(binomtest(wins, wins + losses).pvalue) if wins + losses else 1.0
    n = wins + losses + ties
    verdict = ("better" if p < ALPHA and wins > losses else "worse" if p < ALPHA and losses > wins
               else "no clear difference")
    return {"n": n, "wins": wins, "losses": losses, "ties": ties, "win_frac": wins / n if n else math.nan,
            "ratio": ratio, "p": p, "verdict": verdict}


def worst(rows_by: dict, controller: str, samples, metric: str = "cost", k: int = 3) -> list[dict]:
    rs = [rows_by[(controller, s)] for s in samples]
    return sorted(rs, key=lambda r: value(r, metric), reverse=True)[:k]


def split_by_parameter(rows_by: dict, a: str, b: str, samples, metric: str, param: str) -> list[tuple]:
    """The fraction of samples where a beats b on `metric`, in two groups of the parameter: its
    lower and upper half (median split), or for failed_thruster 'none' against any failure.
    Returns [(label, n, win fraction)]."""
    vals = [rows_by[(a, s)].get(param) for s in samples]
    if param == "failed_thruster":
        groups = [("no failure", [s for s, v in zip(samples, vals) if v == "none"]),
                  ("a thruster fails", [s for s, v in zip(samples, vals) if v != "none"])]
    else:
        x = np.array([float(v) for v in vals])
        med = float(np.median(x))
        unit = "" if PARAMETERS[param].unit == "1" else PARAMETERS[param].unit
        groups = [(f"<= {med:.3g} {unit}".rstrip(), [s for s, v in zip(samples, x) if v <= med]),
                  (f"> {med:.3g} {unit}".rstrip(), [s for s, v in zip(samples, x) if v > med])]
    out = []
    for label, ss in groups:
        if not ss:
            out.append((label, 0, math.nan))
            continue
        wins = sum(value(rows_by[(a, s)], metric) < value(rows_by[(b, s)], metric) for s in ss)
        out.append((label, len(ss), wins / len(ss)))
    return out


# --------------------------------------------------------------------------- formatting
def _unit(metric: str) -> tuple[str, float]:
    if metric == "cost":
        return "", 1.0
    _, u, f = key_units(metric)
    return u, f


def _label(metric: str) -> str:
    u, _ = _unit(metric)
    return f"{metric} [{u}]" if u else metric


def _fmt(x: float, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    if math.isinf(x):
        return "failed" if x > 0 else "-inf"
    return f"{x:.{digits}g}"


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def _pval(p: float) -> str:
    return f"{p:.1g}" if p >= 1e-300 else "< 1e-300"


def metrics_of(spec: CampaignSpec, scenario: str) -> list[str]:
    lims = list(spec.thresholds.get(scenario, {}))
    return lims + [m for m in EXTRA_METRICS if m not in lims]


def _param_text(row: dict, spec: CampaignSpec) -> str:
    parts = []
    for name in spec.parameter_names:
        v = row.get(name)
        if name in ("failure_time", "failure_detect_delay") and row.get("failed_thruster") == "none":
            continue
        if isinstance(v, float):
            parts.append(f"{name} {v:.3g}")
        else:
            parts.append(f"{name} {v}")
    return ", ".join(parts)


# --------------------------------------------------------------------------- plots
def box_plot(rows_by: dict, controllers, samples, metrics: list[str], title: str, path: Path,
             limits: dict | None = None) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ncol = min(3, len(metrics))
    nrow = math.ceil(len(metrics) / ncol)
    fig = Figure(figsize=(4.2 * ncol, 3.2 * nrow), dpi=100)
    FigureCanvasAgg(fig)
    for i, m in enumerate(metrics):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        _, f = _unit(m)
        data, fails = [], []
        for c in controllers:
            v = np.array([value(rows_by[(c, s)], m) for s in samples]) * f
            ok = v[np.isfinite(v)]
            fails.append(len(v) - len(ok))
            data.append(ok if len(ok) else np.array([np.nan]))
        pos = [d[d > 0] if np.any(d > 0) else np.array([np.nan]) for d in data]
        ax.boxplot(pos, whis=(5, 95), showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(controllers) + 1))
        ax.set_xticklabels([f"{c}\n({k} failed)" if k else c for c, k in zip(controllers, fails)], fontsize=7)
        ax.set_yscale("log")
        ax.set_title(_label(m), fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        lim = (limits or {}).get(m)
        if lim:
            ax.axhline(lim * f, color="tab:red", lw=0.8, ls="--")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


# --------------------------------------------------------------------------- the report
def report_text(spec: CampaignSpec, rows: list[dict], img_dir: Path | None, link_base: Path | None) -> str:
    ctrls = list(spec.controllers)
    others = [c for c in ctrls if c != REFERENCE]
    L = [f"## Campaign `{spec.name}`", "",
         f"{spec.description}. SPEC: `{_rel(Path(spec.source))}`; table: `{_rel(spec.table_path)}`.", ""]
    total = spec.samples * len(spec.scenarios) * len(ctrls)
    L += [f"{len(rows)} of {total} runs in the table ({spec.samples} samples x {len(spec.scenarios)} "
          f"scenarios x {len(ctrls)} controllers), gains: {spec.gains}.", ""]
    verdicts = []
    for scen in spec.scenario_names:
        samples = complete_samples(rows, scen, ctrls)
        L += [f"### {scen}", ""]
        if not samples:
            L += ["No complete sample yet.", ""]
            continue
        rb = by_key(rows, scen, samples)
        lims = spec.thresholds.get(scen, {})
        mets = metrics_of(spec, scen)
        L += [f"{len(samples)} complete samples (every controller ran each of them, same parameters "
              f"and seeds).", ""]
        # success rates
        if lims:
            lim_txt = ", ".join(f"{k} <= {_fmt(v * _unit(k)[1])} {_unit(k)[0]}".rstrip() for k, v in lims.items())
            L += [f"**Success rates** (a run succeeds when it finishes and {lim_txt}):", ""]
            sr = success_rates(rb, ctrls, samples, lims)
            head = ["controller", "finished", "success"] + [f"{k} ok" for k in lims]
            L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for c in ctrls:
                d = sr[c]
                L.append("| " + " | ".join([c, _pct(d["finished"]), f"**{_pct(d['success'])}**"]
                                             + [_pct(d[k]) for k in lims]) + " |")
            L.append("")
        # distributions
        L += ["**Distributions** (median / 90th percentile / worst finished run; `failed` runs are "
              "counted separately):", ""]
        head = ["controller"] + [_label(m) for m in mets] + ["failed runs"]
        L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for c in ctrls:
            cells = [c]
            for m in mets:
                _, f = _unit(m)
                v = np.array([value(rb[(c, s)], m) for s in samples]) * f
                ok = v[np.isfinite(v)]
                cells.append(" / ".join(_fmt(x) for x in (np.median(ok), np.percentile(ok, 90), ok.max()))
                             if len(ok) else "n/a")
            cells.append(str(sum(rb[(c, s)]["status"] != "ok" for s in samples)))
            L.append("| " + " | ".join(cells) + " |")
        L.append("")
        if img_dir is not None:
            p = box_plot(rb, ctrls, samples, mets, f"{spec.name}: {scen} ({len(samples)} samples)",
                         img_dir / f"campaign_{spec.name}_{scen}.png", lims)
            link = os.path.relpath(p, link_base) if link_base is not None else str(p)
            L += [f"![{scen}: distributions per controller]({link})", "",
                  "Boxes: quartiles and median; whiskers: 5th and 95th percentiles; dots: the rest; "
                  "log scale; dashed red: the threshold; failed runs are left out of the boxes.", ""]
        # paired comparison
        if REFERENCE in ctrls and others:
            L += [f"**Paired comparison of `{REFERENCE}` with each controller** (same samples; "
                  f"wins: fraction of samples where {REFERENCE}'s value is lower; ratio: median of "
                  f"{REFERENCE} / other; p: sign test):", ""]
            head = ["metric"] + others
            L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for m in mets:
                cells = [m]
                for o in others:
                    r = paired(rb, REFERENCE, o, samples, m)
                    verdicts.append((scen, o, m, r))
                    cells.append(f"{r['verdict']}: wins {_pct(r['win_frac'])}, ratio {_fmt(r['ratio'], 2)}, "
                                 f"p {_pval(r['p'])}")
                L.append("| " + " | ".join(cells) + " |")
            L.append("")
            # where: split by each sampled parameter, on the cost
            L += [f"**Where `{REFERENCE}` wins on the cost**, by parameter: the fraction of samples where "
                  f"its cost is lower than the other's, in the lower / upper half of each parameter "
                  f"(split at its median; failed_thruster: no failure / a failure):", ""]
            head = ["parameter (split)"] + others
            L += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
            for param in spec.parameter_names:
                if param in ("failure_time", "failure_detect_delay"):
                    continue
                vals = {rb[(REFERENCE, s)].get(param) for s in samples}
                if len(vals) < 2:
                    continue
                splits = [split_by_parameter(rb, REFERENCE, o, samples, "cost", param) for o in others]
                (la, na, _), (lb, nb, _) = splits[0]
                where = "none / failed" if param == "failed_thruster" else la.replace("<= ", "")
                cells = [f"{param} ({where}; n {na} / {nb})"]
                cells += [f"{_pct(sp[0][2])} / {_pct(sp[1][2])}" for sp in splits]
                L.append("| " + " | ".join(cells) + " |")
            L.append("")
        # worst samples
        L += ["**Worst samples** (highest cost; parameters of the sample):", ""]
        L += ["| controller | sample | cost | status | parameters |", "|---|---|---|---|---|"]
        for c in ctrls:
            for r in worst(rb, c, samples):
                err = r["error"].replace("UVMSError: ", "")[:70] if r["status"] != "ok" else "ok"
                L.append(f"| {c} | {r['sample']} | {_fmt(value(r, 'cost'))} | {err} | {_param_text(r, spec)} |")
        L.append("")
    L += _verdict_summary(verdicts)
    return "\n".join(L).rstrip() + "\n"


def _verdict_summary(verdicts) -> list[str]:
    """Per scenario and controller: the metrics where dob is better, worse, not clearly different."""
    if not verdicts:
        return []
    L = [f"### Where `{REFERENCE}` is better, and where it is not (computed)", "",
         f"Per scenario and controller X, the metrics where `{REFERENCE}` is better / worse than X "
         f"(sign test p < {ALPHA}; in brackets the median ratio {REFERENCE} / X and the fraction of "
         f"samples where {REFERENCE} is lower), and those without a clear difference.", ""]
    scen = []
    for s, *_ in verdicts:
        if s not in scen:
            scen.append(s)
    for s in scen:
        L.append(f"- **{s}**")
        others = []
        for s2, o, *_ in verdicts:
            if s2 == s and o not in others:
                others.append(o)
        for o in others:
            items = [(m, r) for s2, o2, m, r in verdicts if s2 == s and o2 == o]
            parts = []
            for kind in ("better", "worse", "no clear difference"):
                ms = [f"{m} ({_fmt(r['ratio'], 2)}, {_pct(r['win_frac'])})" for m, r in items if r["verdict"] == kind]
                if ms:
                    parts.append(f"{kind}: " + ", ".join(ms))
            L.append(f"  - vs {o}: " + "; ".join(parts))
    L.append("")
    return L


def _rel(p: Path) -> str:
    try:
        return str(Path(p).resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(p)


def write_report(spec: CampaignSpec, into: Path | None = None, img_dir: Path | None = None) -> str:
    """The report's Markdown; with `into`, written into that file between the campaign-report
    markers (appended with them if the file has none). Plots go to img_dir (default
    <into's folder>/img; no plots without into or img_dir)."""
    rows = read_table(spec.table_path)
    if into is not None and img_dir is None:
        img_dir = Path(into).parent / "img"
    text = report_text(spec, rows, img_dir, Path(into).parent if into is not None else None)
    if into is not None:
        into = Path(into)
        block = f"{BEGIN}\n{text}{END}\n"
        old = into.read_text() if into.exists() else ""
        if BEGIN in old and END in old:
            head, rest = old.split(BEGIN, 1)
            tail = rest.split(END, 1)[1].lstrip("\n")
            new = head + block + tail
        else:
            new = old + ("\n" if old and not old.endswith("\n") else "") + block
        into.write_text(new)
    return text
