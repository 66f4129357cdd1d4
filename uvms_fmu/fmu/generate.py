"""Generators: one FMU variable table -> every file that depends on it.

    model_description(table, 2 | 3, sources)  modelDescription.xml (FMI 2.0 or 3.0 co-simulation)
    build_description(table, sources)         sources/buildDescription.xml (FMI 3.0)
    config_h(table)                           config.h: ids, VR_* macros, sizes, ModelData
    model_vars_c(table)                       model_vars.c: fmu_vars[] and fmu_start_values()
    names_json(table)                         name -> value reference, name -> C field
    markdown(table)                           the table for the docs

Every output is a pure function of the table (no dates, no paths, sorted where order is free), so
two generations are byte-identical; the tests check that.
"""

from __future__ import annotations

import json
import re
from xml.sax.saxutils import quoteattr

from .variables import UNITS, FMUTable, Variable

GENERATION_TOOL = "uvms_fmu.fmu (uvms build)"

LOG_CATEGORIES = (
    ("logEvents", "mode changes, reset, FMU state save and restore"),
    ("logStatusWarning", "calls that return Warning"),
    ("logStatusDiscard", "calls that return Discard"),
    ("logStatusError", "calls that return Error (on by default)"),
    ("logStatusFatal", "calls that return Fatal (on by default)"),
)

_BASE_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _a(**attrs) -> str:
    """XML attributes in the given order, None skipped."""
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in attrs.items() if v is not None)


def _start(v: Variable) -> str | None:
    if v.start is None:
        return None
    if v.type == "Boolean":
        return "true" if v.start else "false"
    if v.type == "Integer":
        return str(int(v.start))
    return repr(float(v.start))


def _units_xml(t: FMUTable, indent: str = "  ") -> list[str]:
    used = sorted({v.unit for v in t.variables if v.unit})
    out = [f"{indent}<UnitDefinitions>"]
    for u in used:
        exps, factor = UNITS[u]
        attrs = {k: exps[k] for k in _BASE_KEYS if k in exps}
        if factor != 1.0:
            attrs["factor"] = repr(factor)
        out.append(f"{indent}  <Unit{_a(name=u)}>")
        out.append(f"{indent}    <BaseUnit{_a(**attrs)}/>")
        out.append(f"{indent}  </Unit>")
    out.append(f"{indent}</UnitDefinitions>")
    return out


def _log_categories_xml(indent: str = "  ") -> list[str]:
    out = [f"{indent}<LogCategories>"]
    out += [f"{indent}  <Category{_a(name=n, description=d)}/>" for n, d in LOG_CATEGORIES]
    out.append(f"{indent}</LogCategories>")
    return out


def _default_experiment(t: FMUTable) -> str:
    return f"  <DefaultExperiment{_a(startTime='0.0', stopTime=repr(t.default_stop), stepSize=repr(t.default_step))}/>"


def _variable_step(t: FMUTable) -> str:
    """canHandleVariableCommunicationStepSize: the controller is a sampled-data law of period h (a
    doStep must be a multiple of h), so it declares 'false' and masters keep its step fixed; the
    plant takes a shorter last RK4 step and the planner's trajectory mode any step: 'true'."""
    return "false" if t.model_identifier == "UVMSController" else "true"


def model_description(t: FMUTable, fmi_version: int, sources: list[str] = ()) -> str:
    if fmi_version == 2:
        return _md2(t, sources)
    if fmi_version == 3:
        return _md3(t)
    raise ValueError(f"fmi_version: expected 2 or 3, got {fmi_version}")


def _md2(t: FMUTable, sources) -> str:
    L = ['<?xml version="1.0" encoding="UTF-8"?>']
    L.append(f"<fmiModelDescription{_a(fmiVersion='2.0', modelName=t.model_identifier, guid=t.token, description=t.description, generationTool=GENERATION_TOOL, variableNamingConvention='structured', numberOfEventIndicators='0')}>")
    L.append(f"  <CoSimulation{_a(modelIdentifier=t.model_identifier, canHandleVariableCommunicationStepSize=_variable_step(t), canInterpolateInputs='false', maxOutputDerivativeOrder='0', canRunAsynchronuously='false', canBeInstantiatedOnlyOncePerProcess='false', canNotUseMemoryManagementFunctions='true', canGetAndSetFMUstate='true', canSerializeFMUstate='true', providesDirectionalDerivative='false')}>")
    if sources:
        L.append("    <SourceFiles>")
        L += [f"      <File{_a(name=s)}/>" for s in sources]
        L.append("    </SourceFiles>")
    L.append("  </CoSimulation>")
    L += _units_xml(t)
    L += _log_categories_xml()
    L.append(_default_experiment(t))
    L.append("  <ModelVariables>")
    for v in t.variables:
        L.append(f"    <!-- index {v.vr + 1} -->")
        L.append(f"    <ScalarVariable{_a(name=v.name, valueReference=v.vr, description=v.description, causality=v.causality, variability=v.variability)}>")
        if v.type == "Real":
            L.append(f"      <Real{_a(unit=v.unit, start=_start(v))}/>")
        elif v.type == "Integer":
            L.append(f"      <Integer{_a(min=v.min, max=v.max, start=_start(v))}/>")
        else:
            L.append(f"      <Boolean{_a(start=_start(v))}/>")
        L.append("    </ScalarVariable>")
    L.append("  </ModelVariables>")
    L.append("  <ModelStructure>")
    outputs = t.select("output")
    L.append("    <Outputs>")
    L += [f'      <Unknown index="{v.vr + 1}" dependencies=""/>' for v in outputs]
    L.append("    </Outputs>")
    L.append("    <InitialUnknowns>")
    L += [f'      <Unknown index="{v.vr + 1}"/>' for v in outputs]
    L.append("    </InitialUnknowns>")
    L.append("  </ModelStructure>")
    L.append("</fmiModelDescription>")
    return "\n".join(L) + "\n"


_FMI3_TYPE = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def _md3(t: FMUTable) -> str:
    L = ['<?xml version="1.0" encoding="UTF-8"?>']
    L.append(f"<fmiModelDescription{_a(fmiVersion='3.0', modelName=t.model_identifier, instantiationToken=t.token, description=t.description, generationTool=GENERATION_TOOL, variableNamingConvention='structured')}>")
    L.append(f"  <CoSimulation{_a(modelIdentifier=t.model_identifier, canHandleVariableCommunicationStepSize=_variable_step(t), canGetAndSetFMUState='true', canSerializeFMUState='true', providesDirectionalDerivatives='false', providesAdjointDerivatives='false', canBeInstantiatedOnlyOncePerProcess='false', maxOutputDerivativeOrder='0', hasEventMode='false', providesIntermediateUpdate='false', canReturnEarlyAfterIntermediateUpdate='false')}/>")
    L += _units_xml(t)
    L += _log_categories_xml()
    L.append(_default_experiment(t))
    L.append("  <ModelVariables>")
    for v in t.variables:
        tag = _FMI3_TYPE[v.type]
        extra = {}
        if v.type == "Real":
            extra = dict(unit=v.unit)
        elif v.type == "Integer":
            extra = dict(min=v.min, max=v.max)
        L.append(f"    <{tag}{_a(name=v.name, valueReference=v.vr, description=v.description, causality=v.causality, variability=v.variability, start=_start(v), **extra)}/>")
    L.append("  </ModelVariables>")
    L.append("  <ModelStructure>")
    outputs = t.select("output")
    L += [f'    <Output valueReference="{v.vr}" dependencies=""/>' for v in outputs]
    L += [f'    <InitialUnknown valueReference="{v.vr}"/>' for v in outputs]
    L.append("  </ModelStructure>")
    L.append("</fmiModelDescription>")
    return "\n".join(L) + "\n"


def build_description(t: FMUTable, sources: list[str]) -> str:
    """sources/buildDescription.xml (FMI 3.0): every .c file of the FMU, compiled together."""
    L = ['<?xml version="1.0" encoding="UTF-8"?>', '<fmiBuildDescription fmiVersion="3.0">']
    L.append(f"  <BuildConfiguration{_a(modelIdentifier=t.model_identifier, description='gcc/clang/MSVC: compile every file, link libm')}>")
    L.append('    <SourceFileSet language="C99">')
    L += [f"      <SourceFile{_a(name=s)}/>" for s in sources]
    L.append("    </SourceFileSet>")
    L.append('    <Library name="m"/>')
    L.append("  </BuildConfiguration>")
    L.append("</fmiBuildDescription>")
    return "\n".join(L) + "\n"


# --------------------------------------------------------------------------- C
_HEADER = "/* Generated by uvms_fmu.fmu.generate from the {m} variable table\n" \
          " * (uvms_fmu/fmu/variables.py): do not edit. Token {tok} */\n"


def _c_double(x: float) -> str:
    s = repr(float(x))
    return s if any(c in s for c in ".en") else s + ".0"


def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _vector_groups(t: FMUTable) -> list[tuple[str, int, int]]:
    """(macro base, first vr, count) of every contiguous 1-D vector name[1..k]."""
    groups: dict[str, list[int]] = {}
    for v in t.variables:
        m = re.match(r"^(.*)\[([0-9]+)\]$", v.name)
        if m:
            groups.setdefault(m.group(1), []).append(v.vr)
    out = []
    for base, vrs in groups.items():
        if vrs == list(range(vrs[0], vrs[0] + len(vrs))):
            macro = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", base)).strip("_")
            out.append((macro, vrs[0], len(vrs)))
    return out


def config_h(t: FMUTable) -> str:
    L = [_HEADER.format(m=t.model_identifier, tok=t.token).rstrip("\n")]
    L += ["#ifndef UVMS_FMU_CONFIG_H", "#define UVMS_FMU_CONFIG_H", ""]
    L += [f'#include "{h}"' for h in t.c_includes]
    L += ["", f"#define MODEL_IDENTIFIER {t.model_identifier}",
          f'#define MODEL_IDENTIFIER_STRING "{t.model_identifier}"',
          f'#define INSTANTIATION_TOKEN "{t.token}"', f"#define N_VARIABLES {len(t.variables)}",
          f"#define N_REAL_INPUTS {sum(v.type == 'Real' and v.causality == 'input' for v in t.variables)}",
          f"#define N_REAL_OUTPUTS {sum(v.type == 'Real' and v.causality == 'output' for v in t.variables)}"]
    for k, val in sorted(t.sizes.items()):
        L.append(f"#define MODEL_{k.upper()} {val}")
    L += ["", "/* value references */"]
    L += [f"#define {v.c_macro} {v.vr}" for v in t.variables]
    L += ["", "/* vectors: first value reference and length */"]
    for macro, first, count in _vector_groups(t):
        L.append(f"#define VR_{macro}_FIRST {first}")
        L.append(f"#define N_{macro} {count}")
    L += ["", "/* every variable of the FMU; plain data (no pointers): an FMU state is a copy */",
          "typedef struct {"]
    L += [f"    {ctype} {decl};" for ctype, decl in t.c_members]
    L += ["} ModelData;", "", "#endif", ""]
    return "\n".join(L)


_C_TYPE = {"Real": "FMU_REAL", "Integer": "FMU_INTEGER", "Boolean": "FMU_BOOLEAN"}
_C_CAUS = {"parameter": "FMU_PARAMETER", "input": "FMU_INPUT", "output": "FMU_OUTPUT",
           "local": "FMU_LOCAL", "independent": "FMU_INDEPENDENT"}
_C_VARI = {"constant": "FMU_CONSTANT", "fixed": "FMU_FIXED", "tunable": "FMU_TUNABLE",
           "discrete": "FMU_DISCRETE", "continuous": "FMU_CONTINUOUS"}
_C_RULE = {None: "FMU_RULE_NONE", "> 0": "FMU_RULE_POSITIVE", ">= 0": "FMU_RULE_NONNEG"}


def model_vars_c(t: FMUTable) -> str:
    L = [_HEADER.format(m=t.model_identifier, tok=t.token).rstrip("\n")]
    L += ["#include <stddef.h>", "#include <string.h>", "", '#include "fmu_vars.h"', "",
          "const FmuVar fmu_vars[N_VARIABLES] = {"]
    for v in t.variables:
        L.append(f"    /* {v.vr} */ {{{_c_str(v.name)}, {_C_TYPE[v.type]}, {_C_CAUS[v.causality]}, "
                 f"{_C_VARI[v.variability]}, {_C_RULE[v.rule]}, offsetof(ModelData, {v.c_field})}},")
    L += ["};", ""]
    # the Real inputs and outputs, checked for finiteness around every doStep
    # (their value references, for the messages, and their offsets in ModelData, for the check)
    for caus, arr in (("input", "fmu_real_inputs"), ("output", "fmu_real_outputs")):
        vs = [v for v in t.variables if v.type == "Real" and v.causality == caus]
        vrs = [v.vr for v in vs]
        offs = [f"offsetof(ModelData, {v.c_field})" for v in vs]
        L.append(f"const unsigned {arr}[{len(vrs) or 1}] = {{{', '.join(map(str, vrs or [0]))}}};")
        L.append(f"const size_t {arr}_offset[{len(offs) or 1}] = {{{', '.join(offs or ['0'])}}};")
        L.append(f"const unsigned {arr}_count = N_REAL_{caus.upper()}S;")
    # GetReal / SetReal's fast pass: the offset of every Real (of every Real input), else -1
    for arr, ok in (("fmu_real_get_offset", lambda v: v.type == "Real"),
                    ("fmu_real_set_offset", lambda v: v.type == "Real" and v.causality == "input")):
        offs = [f"(int)offsetof(ModelData, {v.c_field})" if ok(v) else "-1" for v in t.variables]
        L.append(f"const int {arr}[N_VARIABLES] = {{{', '.join(offs)}}};")
    L += ["", "void fmu_start_values(ModelData *d)", "{", "    memset(d, 0, sizeof *d);"]
    for v in t.variables:
        if v.start is None:
            continue
        if v.type == "Real":
            val = _c_double(v.start)
        elif v.type == "Boolean":
            val = "1" if v.start else "0"
        else:
            val = str(int(v.start))
        L.append(f"    d->{v.c_field} = {val};")
    L += ["}", ""]
    return "\n".join(L)


# --------------------------------------------------------------------------- Python, docs
def names_json(t: FMUTable) -> str:
    data = {"model_identifier": t.model_identifier, "instantiation_token": t.token,
            "sizes": t.sizes, "value_references": t.names, "c_fields": t.fields}
    return json.dumps(data, indent=1, sort_keys=False) + "\n"


def markdown(t: FMUTable) -> str:
    """A Markdown table of the FMU's interface (vectors folded into one row)."""
    rows, seen = [], {}
    for v in t.variables:
        m = re.match(r"^(.*)\[([0-9,]+)\]$", v.name)
        key = m.group(1) if m else v.name
        idx = [int(i) for i in m.group(2).split(",")] if m else []
        if key in seen:
            r = seen[key]
            r["count"] += 1
            r["last_vr"] = v.vr
            r["dims"] = [max(a, b) for a, b in zip(r["dims"], idx)]
            if v.unit and v.unit not in r["units"]:
                r["units"].append(v.unit)
            continue
        r = {"name": key, "count": 1, "vr": v.vr, "last_vr": v.vr, "type": v.type,
             "causality": v.causality, "variability": v.variability,
             "units": [v.unit] if v.unit else [], "rule": v.rule or "",
             "description": re.sub(r"(, element \([0-9,]+\)| \([^)]*\))$", "", v.description) if m else v.description,
             "vector": bool(m), "dims": idx}
        seen[key] = r
        rows.append(r)
    L = [f"# {t.model_identifier}", "", t.description, "",
         f"Instantiation token `{t.token}`; sizes " + ", ".join(f"{k} = {v}" for k, v in t.sizes.items()),
         "", "| name | value refs | type | causality | variability | unit | rule | description |",
         "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["vector"]:
            name = r["name"] + "[" + ",".join(f"1..{d}" if d > 1 else "1" for d in r["dims"]) + "]"
        else:
            name = r["name"]
        vrs = f"{r['vr']}..{r['last_vr']}" if r["count"] > 1 else str(r["vr"])
        L.append(f"| `{name}` | {vrs} | {r['type']} | {r['causality']} | {r['variability']} | "
                 f"{', '.join(r['units'])} | {r['rule']} | {r['description']} |")
    return "\n".join(L) + "\n"
