"""The closed loop as one FMU: fmpy's container FMU (fmpy.container_fmu, fmpy >= 0.3.26) holding
the planner, controller and plant FMUs, connected inside the container's native code.

    write_container("build/container/exp1.fmu", sc, "dob", gains, fmi=3)

Layout (what fmpy.container_fmu.cli.create_container_fmu writes, done here directly because fmpy
0.3.32's write_configuration labels FMI 2 connections "Real", which its container rejects):

    modelDescription.xml            modelIdentifier container_fmu, fixedInternalStepSize = step
    binaries/<platform>/container_fmu.so|dll|dylib   fmpy's prebuilt container (Rust)
    resources/container.json        components, connections (Float64 vectors), variables
    resources/<Model>/              the unzipped component FMUs

The container is a Jacobi master with a fixed step: at each step every component steps with the
values the connections copied at the end of the previous step (so the controller -> plant path has
one step of delay), and the connections are first copied at ExitInitializationMode, *before* the
components leave initialisation: the controller's first step sees the plant's and planner's
outputs as 0 (as under fmpy's SSP master). A doStep of the container runs communicationStepSize /
step fixed steps natively; no Python is involved inside.

Container variables: the recorded outputs (controller.e[i], plant.eta_true[i], plant.q_true[j],
plant.ee[i]) and, as parameters with start values, the scenario's FMU parameters that differ from
the FMUs' start values (set by the container at instantiation).
"""

from __future__ import annotations

import json
import shutil
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from ..errors import UVMSError

COMPONENTS = (("planner", "UVMSPlanner"), ("controller", "UVMSController"), ("plant", "UVMSPlant"))
CONNECTIONS = (("planner", ("xi_d", "xidot_d", "xiddot_d"), "controller", ("xi_d", "xidot_d", "xiddot_d")),
               ("plant", ("eta", "nu", "q", "qdot"), "controller", ("eta", "nu", "q", "qdot")),
               ("controller", ("esc", "tau_q"), "plant", ("esc", "tau_q")))
RECORDED = (("controller", "e"), ("plant", "eta_true"), ("plant", "q_true"), ("plant", "ee"))
_BIN = {"x86_64-linux": ("linux64", "container_fmu.so"), "x86_64-windows": ("win64", "container_fmu.dll"),
        "x86_64-darwin": ("darwin64", "container_fmu.dylib"), "aarch64-darwin": (None, "container_fmu.dylib")}


def _a(**attrs) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in attrs.items() if v is not None)


def _vector(t, prefix: str):
    import re

    pat = re.compile(re.escape(prefix) + r"\[[0-9]+\]$")
    return [v for v in t.variables if pat.match(v.name)]


def _model_description(fmi: int, token: str, step: float, stop: float, variables: list[dict]) -> str:
    if fmi == 3:
        lines = ['<?xml version="1.0" encoding="UTF-8"?>',
                 f'<fmiModelDescription{_a(fmiVersion="3.0", modelName="UVMSClosedLoop", instantiationToken=token, description="UVMS planner + controller + plant in fmpy container FMU", generationTool="uvms_fmu.fmu.container")}>',
                 f'  <CoSimulation{_a(modelIdentifier="container_fmu", canHandleVariableCommunicationStepSize="true", fixedInternalStepSize=repr(step))}/>',
                 f'  <DefaultExperiment{_a(startTime="0.0", stopTime=repr(stop), stepSize=repr(step))}/>',
                 "  <ModelVariables>",
                 '    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>']
        tag = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
        for i, v in enumerate(variables, start=1):
            if v["causality"] == "output":
                lines.append(f'    <{tag[v["type"]]}{_a(name=v["name"], valueReference=i, causality="output", variability="continuous" if v["type"] == "Real" else "discrete")}/>')
            else:
                lines.append(f'    <{tag[v["type"]]}{_a(name=v["name"], valueReference=i, causality="parameter", variability="fixed", start=v["start"])}/>')
        lines.append("  </ModelVariables>")
        lines.append("  <ModelStructure>")
        outs = [i for i, v in enumerate(variables, start=1) if v["causality"] == "output"]
        lines += [f'    <Output valueReference="{i}"/>' for i in outs]
        lines += [f'    <InitialUnknown valueReference="{i}"/>' for i in outs]
        lines += ["  </ModelStructure>", "</fmiModelDescription>"]
    else:
        lines = ['<?xml version="1.0" encoding="UTF-8"?>',
                 f'<fmiModelDescription{_a(fmiVersion="2.0", modelName="UVMSClosedLoop", guid=token, description="UVMS planner + controller + plant in fmpy container FMU", generationTool="uvms_fmu.fmu.container", variableNamingConvention="structured")}>',
                 f'  <CoSimulation{_a(modelIdentifier="container_fmu", canHandleVariableCommunicationStepSize="true")}/>',
                 f'  <DefaultExperiment{_a(startTime="0.0", stopTime=repr(stop), stepSize=repr(step))}/>',
                 "  <ModelVariables>",
                 '    <ScalarVariable name="time" valueReference="0" causality="independent" variability="continuous"><Real/></ScalarVariable>']
        outs = []
        for i, v in enumerate(variables, start=1):
            if v["causality"] == "output":
                outs.append(i + 1)  # 1-based index into ModelVariables
                var = "continuous" if v["type"] == "Real" else "discrete"
                lines.append(f'    <ScalarVariable{_a(name=v["name"], valueReference=i, causality="output", variability=var)}><{v["type"]}/></ScalarVariable>')
            else:
                lines.append(f'    <ScalarVariable{_a(name=v["name"], valueReference=i, causality="parameter", variability="fixed")}><{v["type"]}{_a(start=v["start"])}/></ScalarVariable>')
        lines.append("  </ModelVariables>")
        lines.append("  <ModelStructure>")
        lines.append("    <Outputs>")
        lines += [f'      <Unknown index="{k}"/>' for k in outs]
        lines += ["    </Outputs>", "    <InitialUnknowns>"]
        lines += [f'      <Unknown index="{k}"/>' for k in outs]
        lines += ["    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>"]
    return "\n".join(lines) + "\n"


def write_container(path, sc=None, controller: str = "dob", gains=None, fmi: int = 3, step: float | None = None,
                    stop: float | None = None, fmu_dir=None, vehicle: str | None = None,
                    arm: str | None = None) -> Path:
    """Write the container FMU of the closed loop (components of FMI version fmi, from fmu_dir,
    built if missing). With a scenario, its parameters that differ from the FMUs' start values are
    container parameters (start values); step defaults to the scenario's dt (else 0.01 s) and must
    be a multiple of the FMUs' internal steps."""
    import fmpy.container_fmu as cf
    from fmpy import platform_tuple

    from ..cosim import ensure_fmus, scenario_parameters, scenario_tables
    from .build import default_tables

    if fmi not in (2, 3):
        raise UVMSError(f"container: FMI version 2 or 3, got {fmi!r}")
    if sc is not None:
        vehicle, arm = sc.vehicle.source, sc.arm.source
        if sc.events:
            raise UVMSError(f"scenario '{sc.name}': the container FMU holds no events (use `uvms cosim`)")
    vehicle, arm = vehicle or "bluerov2_heavy", arm or "alpha5"
    paths = ensure_fmus(vehicle, arm, fmi, fmu_dir)
    tables = {t.model_identifier: t for t in default_tables(vehicle, arm)}
    comp_tables = {c: tables[m] for c, m in COMPONENTS}
    step = step or (sc.dt if sc is not None else 0.01)
    stop = stop or (sc.duration if sc is not None else 10.0)
    index = {c: i for i, (c, _) in enumerate(COMPONENTS)}
    connections = []
    for a, outs, b, ins in CONNECTIONS:
        src = [v.vr for o in outs for v in _vector(comp_tables[a], o)]
        dst = [v.vr for i in ins for v in _vector(comp_tables[b], i)]
        if len(src) != len(dst):
            raise UVMSError(f"container: {a} {outs} and {b} {ins} differ in size")
        connections.append({"variableType": "Float64", "srcComponent": index[a], "srcValueReferences": src,
                            "dstComponent": index[b], "dstValueReferences": dst, "size": len(src)})
    variables = []
    for comp, prefix in RECORDED:
        for v in _vector(comp_tables[comp], prefix):
            variables.append({"name": f"{comp}.{v.name}", "type": "Real", "causality": "output",
                              "mapping": (index[comp], v.vr), "start": None})
    if sc is not None:
        st = scenario_tables(sc, controller, gains)
        for model, var in (("UVMSController", "h"), ("UVMSPlant", "dt_internal"), ("UVMSPlanner", "h")):
            h = st[model][var].start
            if round(step / h) < 1 or abs(round(step / h) * h - step) > 1e-9 * step:
                raise UVMSError(f"container step {step} s: not a multiple of {model}.{var} = {h} s")
        values = scenario_parameters(sc, controller, gains, st)
        for comp, model in COMPONENTS:
            t = tables[model]
            for name, val in values[model].items():
                v = t[name]
                if v.variability == "constant":
                    continue
                same = (float(val) == float(v.start)) if v.type == "Real" else (int(val) == int(v.start))
                if same:
                    continue
                text = (repr(float(val)) if v.type == "Real" else str(int(val)) if v.type == "Integer"
                        else ("true" if val else "false"))
                variables.append({"name": f"{comp}.{name}", "type": v.type, "causality": "parameter",
                                  "mapping": (index[comp], v.vr), "start": text})
    token = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, json.dumps([connections, variables], default=str))) + "}"
    json_type = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}
    config = {"containerVersion": cf.__version__, "instantiationToken": token, "fixedStepSize": step,
              "parallelDoStep": False,
              "variables": [{"variableType": json_type[v["type"]],
                             "mappings": [{"component": v["mapping"][0], "valueReference": v["mapping"][1]}],
                             **({"start": [v["start"]]} if v["start"] is not None else {})} for v in variables],
              "components": [{"fmiMajorVersion": str(fmi), "name": c, "modelIdentifier": m, "path": m,
                              "instantiationToken": tables[m].token} for c, m in COMPONENTS],
              "connections": connections}
    path = Path(path)
    stage = path.with_suffix(".stage")
    if stage.exists():
        shutil.rmtree(stage)
    (stage / "resources").mkdir(parents=True)
    for _, m in COMPONENTS:
        with zipfile.ZipFile(paths[m]) as zf:
            zf.extractall(stage / "resources" / m)
    (stage / "resources" / "container.json").write_text(json.dumps(config, indent=1))
    (stage / "modelDescription.xml").write_text(_model_description(fmi, token, step, stop, variables))
    bin_root = Path(cf.__file__).parent / "binaries"
    if platform_tuple not in _BIN:
        raise UVMSError(f"fmpy's container FMU has no binary for {platform_tuple}")
    for tup, (fmi2_platform, lib) in _BIN.items():
        src = bin_root / tup / lib
        plat = tup if fmi == 3 else fmi2_platform
        if src.exists() and plat:
            (stage / "binaries" / plat).mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, stage / "binaries" / plat / lib)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for p in sorted(stage.rglob("*")):
            if p.is_file():
                zf.write(p, p.relative_to(stage).as_posix())
    tmp.replace(path)
    shutil.rmtree(stage)
    return path
