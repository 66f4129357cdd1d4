"""The closed loop as an SSP (System Structure and Parameterization 1.0) file: planner, controller
and plant (FMI 2.0 FMUs of `uvms build`) and their connections, generated from the variable tables.

    write_ssp("build/ssp/uvms.ssp")                          station keeping at the FMUs' defaults
    write_ssp("exp1.ssp", load_scenario("exp1_heading"), "dob", gains)   a scenario's parameters
    simulate("exp1.ssp", stop_time=10.0)                     fmpy.ssp.simulation.simulate_ssp

Layout of the .ssp (a zip):

    SystemStructure.ssd          the system "UVMS": components planner, controller, plant; units;
                                 connections planner.{xi_d, xidot_d, xiddot_d}[i] -> controller,
                                 plant.{eta, nu, q, qdot}[i] -> controller, controller.{esc, tau_q}[i]
                                 -> plant; a few more outputs recorded (controller.e, plant.eta_true,
                                 plant.ee); DefaultExperiment (start, stop; SSP 1.0 has no step
                                 size: the communication step is the importer's, see simulate())
    resources/UVMSPlanner.fmu, resources/UVMSController.fmu, resources/UVMSPlant.fmu
    resources/parameters.ssv     (with a scenario) the scenario's parameters that differ from the
                                 FMUs' start values, bound at system level ("plant.eta0[1]", ...)

fmpy specifics (fmpy 0.3.32, documented in docs/fmus.md): simulate_ssp runs FMI 1 / 2 only, is a
Jacobi master (every component steps with the connector values of the previous communication
point: the controller -> plant path has one step of delay) and sets every connector to 0.0 at the
start, so at t = 0 the controller sees eta = q = xi_d = 0 (a consistent "at rest on the reference"
input: the error is 0 and the observer starts from zero velocity), and from t = dt the real values.
It does not apply the SSD's ParameterBindings itself: simulate() reads the bound parameter set and
passes it as simulate_ssp's parameter_set. Its Boolean parameter parsing takes the string "false"
as true, so the parameter set holds no Booleans: a scenario whose Boolean parameters differ from
the FMUs' start values is refused.
Only Real connectors are declared (fmpy would set an unconnected Boolean input connector to
false: thruster_enabled stays at its start value true).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..errors import UVMSError
from .variables import UNITS, FMUTable

COMPONENTS = (("planner", "UVMSPlanner"), ("controller", "UVMSController"), ("plant", "UVMSPlant"))
#: (from component, output vector, to component, input vector)
CONNECTIONS = (("planner", "xi_d", "controller", "xi_d"), ("planner", "xidot_d", "controller", "xidot_d"),
               ("planner", "xiddot_d", "controller", "xiddot_d"), ("plant", "eta", "controller", "eta"),
               ("plant", "nu", "controller", "nu"), ("plant", "q", "controller", "q"),
               ("plant", "qdot", "controller", "qdot"), ("controller", "esc", "plant", "esc"),
               ("controller", "tau_q", "plant", "tau_q"))
#: unconnected outputs declared as connectors, so that simulate_ssp records them
RECORDED = (("controller", "e"), ("controller", "thrust"), ("plant", "eta_true"), ("plant", "ee"))
PARAMETERS = "resources/parameters.ssv"
NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"')
ZIP_DATE = (2024, 1, 1, 0, 0, 0)
_BASE_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _a(**attrs) -> str:
    return "".join(f" {k.rstrip('_')}={quoteattr(str(v))}" for k, v in attrs.items() if v is not None)


def _vector(t: FMUTable, prefix: str):
    import re

    pat = re.compile(re.escape(prefix) + r"\[[0-9]+\]$")
    return [v for v in t.variables if pat.match(v.name)]


def _fmt(v, value) -> tuple[str, str]:
    if v.type == "Real":
        return "Real", repr(float(value))
    if v.type == "Integer":
        return "Integer", str(int(value))
    return "Boolean", "true" if value else "false"


def ssd(tables: dict[str, FMUTable], stop: float, with_parameters: bool) -> str:
    """SystemStructure.ssd of the three components (tables: model identifier -> table)."""
    by_comp = {c: tables[m] for c, m in COMPONENTS}
    conns: dict[str, list[tuple[str, str, str | None]]] = {c: [] for c, _ in COMPONENTS}
    for a, out, b, inp in CONNECTIONS:
        for v in _vector(by_comp[a], out):
            conns[a].append((v.name, "output", v.unit))
        for v in _vector(by_comp[b], inp):
            conns[b].append((v.name, "input", v.unit))
    for a, out in RECORDED:
        for v in _vector(by_comp[a], out):
            conns[a].append((v.name, "output", v.unit))
    units = sorted({u for c in conns.values() for _, _, u in c if u})
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription {NS}{_a(version="1.0", name="UVMS")}>',
             f'  <ssd:System{_a(name="UVMS", description="UVMS closed loop: planner -> controller -> plant -> controller")}>']
    if with_parameters:
        lines += ["    <ssd:ParameterBindings>",
                  f"      <ssd:ParameterBinding{_a(source=PARAMETERS)}/>",
                  "    </ssd:ParameterBindings>"]
    lines.append("    <ssd:Elements>")
    for comp, model in COMPONENTS:
        lines.append(f"      <ssd:Component{_a(name=comp, type='application/x-fmu-sharedlibrary', source=f'resources/{model}.fmu')}>")
        lines.append("        <ssd:Connectors>")
        for name, kind, unit in conns[comp]:
            lines.append(f"          <ssd:Connector{_a(name=name, kind=kind)}><ssc:Real{_a(unit=unit)}/></ssd:Connector>")
        lines.append("        </ssd:Connectors>")
        lines.append("      </ssd:Component>")
    lines.append("    </ssd:Elements>")
    lines.append("    <ssd:Connections>")
    for a, out, b, inp in CONNECTIONS:
        for va, vb in zip(_vector(by_comp[a], out), _vector(by_comp[b], inp), strict=True):
            lines.append(f"      <ssd:Connection{_a(startElement=a, startConnector=va.name, endElement=b, endConnector=vb.name)}/>")
    lines.append("    </ssd:Connections>")
    lines.append("  </ssd:System>")
    lines.append("  <ssd:Units>")
    for u in units:
        exps, factor = UNITS[u]
        attrs = {k: exps[k] for k in _BASE_KEYS if k in exps}
        if factor != 1.0:
            attrs["factor"] = repr(factor)
        lines.append(f"    <ssc:Unit{_a(name=u)}><ssc:BaseUnit{_a(**attrs)}/></ssc:Unit>")
    lines.append("  </ssd:Units>")
    lines.append(f"  <ssd:DefaultExperiment{_a(startTime=0.0, stopTime=float(stop))}/>")
    lines.append("</ssd:SystemStructureDescription>")
    return "\n".join(lines) + "\n"


def ssv(name: str, values: dict[str, dict], tables: dict[str, FMUTable]) -> str:
    """The parameter set: {component: {variable: value}} as system-level names 'component.variable'."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
             f'{_a(version="1.0", name=name)}>', "  <ssv:Parameters>"]
    for comp, model in COMPONENTS:
        t = tables[model]
        for var, value in values.get(comp, {}).items():
            kind, text = _fmt(t[var], value)
            lines.append(f"    <ssv:Parameter{_a(name=f'{comp}.{var}')}><ssv:{kind}{_a(value=text)}/></ssv:Parameter>")
    lines += ["  </ssv:Parameters>", "</ssv:ParameterSet>"]
    return "\n".join(lines) + "\n"


def scenario_differences(sc, controller: str, gains, tables: dict[str, FMUTable]) -> dict[str, dict]:
    """{component: {parameter: value}} of the scenario's FMU parameters that differ from the
    FMUs' start values (tables: the tables the FMUs were built from)."""
    from ..cosim import check_supported, scenario_parameters

    check_supported(sc)
    if sc.events:
        raise UVMSError(f"scenario '{sc.name}': the SSP holds no events (thruster failures need a "
                        f"master that switches inputs: use `uvms cosim`)")
    values = scenario_parameters(sc, controller, gains)
    out = {}
    for comp, model in COMPONENTS:
        t = tables[model]
        diff = {}
        for name, val in values[model].items():
            v = t[name]
            if v.variability == "constant":
                continue
            if v.type == "Real" and float(val) == float(v.start):
                continue
            if v.type != "Real" and int(val) == int(v.start):
                continue
            if v.type == "Boolean":
                raise UVMSError(f"scenario '{sc.name}': {comp}.{name} = {bool(val)} differs from the FMU's "
                                f"start value; fmpy's simulate_ssp cannot set Boolean parameters from a "
                                f"parameter set (it reads 'false' as true)")
            diff[name] = val
        out[comp] = diff
    return out


def write_ssp(path, sc=None, controller: str = "dob", gains=None, fmu_dir=None, step: float | None = None,
              vehicle: str | None = None, arm: str | None = None) -> Path:
    """Write the .ssp of the closed loop (FMI 2 FMUs from fmu_dir, built if missing) and return its
    path. With a scenario, its parameters (those differing from the FMUs' start values) go into
    resources/parameters.ssv, bound at system level; the scenario's dt is the suggested step."""
    from ..cosim import ensure_fmus
    from .build import default_tables

    if sc is not None:
        vehicle, arm = sc.vehicle.source, sc.arm.source
    vehicle, arm = vehicle or "bluerov2_heavy", arm or "alpha5"
    paths = ensure_fmus(vehicle, arm, 2, fmu_dir)
    tables = {t.model_identifier: t for t in default_tables(vehicle, arm)}
    step = step or (sc.dt if sc is not None else 0.01)
    stop = sc.duration if sc is not None else 10.0
    params = None
    if sc is not None:
        from ..cosim import scenario_tables

        params = scenario_differences(sc, controller, gains, tables)
        # the FMU's internal steps must divide the communication step
        st = scenario_tables(sc, controller, gains)
        for model, var in (("UVMSController", "h"), ("UVMSPlant", "dt_internal"), ("UVMSPlanner", "h")):
            h = st[model][var].start
            if abs(round(step / h) * h - step) > 1e-9 * step or round(step / h) < 1:
                raise UVMSError(f"SSP step {step} s: not a multiple of {model}.{var} = {h} s")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".ssp.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        def put(name, data):
            info = zipfile.ZipInfo(name, ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data)

        put("SystemStructure.ssd", ssd(tables, stop, params is not None))
        for _, model in COMPONENTS:
            put(f"resources/{model}.fmu", paths[model].read_bytes())
        if params is not None:
            put(PARAMETERS, ssv(sc.name, params, tables))
    tmp.replace(path)
    return path


def simulate(path, stop_time: float | None = None, step_size: float = 0.01):
    """fmpy.ssp.simulation.simulate_ssp on the file, with its bound parameter set (fmpy does not
    apply the SSD's ParameterBindings itself). Returns simulate_ssp's structured array."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssd, read_ssv

    path = str(path)
    ssd_ = read_ssd(path)
    pset = None
    for b in ssd_.system.parameterBindings:
        if b.source:
            pset = read_ssv(path, resource=b.source)
    if stop_time is None:
        with zipfile.ZipFile(path) as zf:
            import re

            m = re.search(r'stopTime="([^"]+)"', zf.read("SystemStructure.ssd").decode())
        stop_time = float(m.group(1)) if m else 10.0
    return simulate_ssp(path, stop_time=stop_time, step_size=step_size, parameter_set=pset)
