"""The FMU variable tables and their generators (no compiler needed).

Generated files are not committed (they live in build/fmus/); instead these tests check that the
generators are deterministic and that every table maps onto the core's structs and the presets."""

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from uvms_fmu.controllers import Gains, _vec
from uvms_fmu.fmu import generate
from uvms_fmu.fmu.variables import (CONTROLLER_TYPES, UNITS, controller_table, planner_table,
                                    plant_table, tables)
from uvms_fmu.preset import load_uvms

PARAMS = load_uvms()


@pytest.fixture(scope="module")
def all_tables():
    return tables(PARAMS)


def _generate_all(t):
    srcs = ["a.c", "b.c"]
    return (generate.model_description(t, 2, srcs), generate.model_description(t, 3),
            generate.build_description(t, srcs), generate.config_h(t), generate.model_vars_c(t),
            generate.names_json(t), generate.markdown(t))


def test_generation_is_deterministic(all_tables):
    again = tables(load_uvms())
    for t1, t2 in zip(all_tables, again):
        assert t1.token == t2.token
        assert _generate_all(t1) == _generate_all(t2)


def test_value_references_are_contiguous_in_table_order(all_tables):
    for t in all_tables:
        assert [v.vr for v in t.variables] == list(range(len(t.variables)))
        assert t.variables[0].name == "time" and t.variables[0].causality == "independent"
        assert len(set(t.names)) == len(t.variables)


def test_every_variable_has_description_and_known_unit(all_tables):
    for t in all_tables:
        for v in t.variables:
            assert v.description, v.name
            assert v.unit is None or v.unit in UNITS, (v.name, v.unit)
            if v.type == "Real" and v.causality in ("input", "output", "parameter"):
                # dimensionless reals are the normalised ESC commands, unit vectors, weights, ...
                if v.unit is None:
                    assert re.search(r"esc|direction|axis|drag_cd|obs_cross|weight|damping|gain|"
                                     r"alpha|target|amplitude|c_act|ee\.alpha", v.name), v.name


def test_vector_sizes_follow_the_presets():
    for arm in ("alpha5", "bravo7_like"):
        p = load_uvms(arm=arm)
        n, nt = p.n, p.vehicle.n_thrusters
        c = controller_table(p)
        assert len(c.vrs("xi_d")) == n and len(c.vrs("d_hat")) == n and len(c.vrs("C1")) == n
        assert len(c.vrs("thrust")) == nt and len(c.vrs("thruster_enabled")) == nt
        assert len(c.vrs("tau_q")) == p.n_joints
        pl = plant_table(p)
        assert len(pl.vrs("esc")) == nt and len(pl.vrs("q")) == p.n_joints
        assert len(planner_table(p).vrs("xi_d")) == n
        assert c.sizes == {"m": p.n_joints, "n": n, "n_thr": nt, "n_curve": len(p.vehicle.curve_pwm)}
    assert controller_table(load_uvms(arm="alpha5")).token != controller_table(load_uvms(arm="bravo7_like")).token


def test_controller_table_contents():
    t = controller_table(PARAMS)
    caus = {v.name: v.causality for v in t.variables}
    for name in ("xi_d[1]", "xidot_d[10]", "xiddot_d[3]", "eta[6]", "nu[1]", "q[4]", "qdot[1]",
                 "thruster_enabled[8]"):
        assert caus[name] == "input", name
    for name in ("thrust[1]", "esc[8]", "tau_q[4]", "d_hat[10]", "e[1]", "U[10]"):
        assert caus[name] == "output", name
    assert t["controller_type"].type == "Integer"
    assert (t["controller_type"].min, t["controller_type"].max) == (0, len(CONTROLLER_TYPES) - 1)
    assert t["thruster_enabled[1]"].type == "Boolean"
    assert t["thrust[1]"].unit == "N" and t["tau_q[1]"].unit == "N.m" and t["esc[1]"].unit is None
    assert t["e[1]"].unit == "m" and t["e[4]"].unit == "rad" and t["U[7]"].unit == "rad/s"
    assert t["h"].rule == "> 0" and t["nominal.vehicle.mass"].rule == "> 0"


def test_start_values_are_the_presets_and_gains():
    g = Gains(C1=[1.0 + 0.1 * i for i in range(PARAMS.n)], sigma=0.07)
    t = controller_table(PARAMS, g, h=0.002, controller="pid")
    assert t["controller_type"].start == CONTROLLER_TYPES.index("pid")
    assert t["h"].start == 0.002
    for f in ("C1", "C2", "Kp", "sigma", "phi", "K_bw", "smc_Ks", "pid_wn"):
        assert [t[f"{f}[{i + 1}]"].start for i in range(PARAMS.n)] == list(_vec(getattr(g, f), PARAMS.n, f))
    v, a = PARAMS.vehicle, PARAMS.arm
    assert t["nominal.vehicle.mass"].start == v.mass
    assert t["nominal.vehicle.inertia[3,3]"].start == v.inertia[2, 2]
    assert t["nominal.vehicle.thruster[8].direction[3]"].start == v.thrusters[7].direction[2]
    assert t["nominal.arm.joint[4].link.inertia[1,2]"].start == a.joints[3].link.inertia[0, 1]
    assert t["nominal.arm.home[2]"].start == a.home[1]
    assert t["q[3]"].start == a.home[2]  # inputs start at the home pose
    assert t["nominal.vehicle.n_thr"].start == 8 and t["nominal.vehicle.n_thr"].variability == "constant"


def _resolve(obj, path: str):
    """Evaluate a C field path such as 'joint[2].link.inertia[0][1]' on a ctypes struct."""
    for part in re.findall(r"[A-Za-z_][A-Za-z0-9_]*|\[[0-9]+\]", path):
        obj = obj[int(part[1:-1])] if part.startswith("[") else getattr(obj, part)
    return obj


def test_c_fields_map_onto_the_cores_structs_as_cparams_converts_them():
    """The table's C fields and start values agree with uvms_fmu.cparams (the core's Python
    binding): same field, same number, for every nominal-model and gain variable."""
    cparams = pytest.importorskip("uvms_fmu.cparams")
    g = Gains()
    t = controller_table(PARAMS, g)
    cp = cparams.params_from_uvms(PARAMS)
    cg = cparams.gains_from(g, PARAMS.n)
    checked = 0
    for v in t.variables:
        for prefix, struct in (("nominal.", cp), ("gains.", cg)):
            if v.c_field.startswith(prefix):
                val = _resolve(struct, v.c_field[len(prefix):])
                assert float(val) == float(v.start), (v.name, v.c_field, val, v.start)
                checked += 1
    assert checked > 400


def test_structs_named_in_the_tables_exist_in_the_cores_header():
    header = (Path(__file__).resolve().parents[1] / "fmus" / "core" / "uvms_core.h").read_text()
    for t in tables(PARAMS):
        for ctype, _ in t.c_members:
            if ctype.startswith("uvms_"):
                assert re.search(r"}\s*" + ctype + r"\s*;", header), ctype


def test_model_description_structure(all_tables):
    for t in all_tables:
        root2 = ET.fromstring(generate.model_description(t, 2, ["x.c"]))
        assert root2.get("fmiVersion") == "2.0" and root2.get("guid") == t.token
        cs = root2.find("CoSimulation")
        assert cs.get("canGetAndSetFMUstate") == "true" and cs.get("canSerializeFMUstate") == "true"
        assert [f.get("name") for f in cs.find("SourceFiles")] == ["x.c"]
        svs = root2.find("ModelVariables").findall("ScalarVariable")
        assert [int(s.get("valueReference")) for s in svs] == list(range(len(t.variables)))
        outs = [int(u.get("index")) for u in root2.find("ModelStructure/Outputs")]
        assert outs == [v.vr + 1 for v in t.select("output")]
        root3 = ET.fromstring(generate.model_description(t, 3))
        assert root3.get("fmiVersion") == "3.0" and root3.get("instantiationToken") == t.token
        cs3 = root3.find("CoSimulation")
        assert cs3.get("canGetAndSetFMUState") == "true" and cs3.get("canSerializeFMUState") == "true"
        assert len(root3.find("ModelVariables")) == len(t.variables)
        units = {u.get("name") for u in root3.find("UnitDefinitions")}
        assert units == {v.unit for v in t.variables if v.unit}


def test_c_header_has_a_macro_per_variable_and_a_plain_struct(all_tables):
    for t in all_tables:
        h = generate.config_h(t)
        for v in t.variables:
            assert f"#define {v.c_macro} {v.vr}\n" in h
        assert "*" not in h.split("typedef struct {")[1].split("} ModelData;")[0]  # no pointers
        c = generate.model_vars_c(t)
        table = c.split("const FmuVar fmu_vars[N_VARIABLES] = {")[1].split("};")[0]
        assert table.count("offsetof(ModelData,") == len(t.variables)
        # the finiteness checks' lists: the Real inputs / outputs, by value reference and by offset
        for caus, arr in (("input", "fmu_real_inputs"), ("output", "fmu_real_outputs")):
            vs = [v for v in t.variables if v.type == "Real" and v.causality == caus]
            vr_list = re.search(rf"const unsigned {arr}\[\d+\] = {{([^}}]*)}};", c).group(1)
            off_list = re.search(rf"const size_t {arr}_offset\[\d+\] = {{([^}}]*)}};", c).group(1)
            if vs:
                assert [int(x) for x in vr_list.split(",")] == [v.vr for v in vs]
                assert off_list == ", ".join(f"offsetof(ModelData, {v.c_field})" for v in vs)
        # every start value is written with enough digits to round-trip
        for v in t.variables:
            if v.type == "Real" and v.start is not None:
                lit = re.search(r"d->" + re.escape(v.c_field) + r" = ([^;]+);", c).group(1)
                assert float(lit) == v.start


def test_table_rejects_inconsistent_rows():
    from uvms_fmu.errors import UVMSError
    from uvms_fmu.fmu.variables import FMUTable, Variable

    time = Variable("time", 0, "Real", "independent", "continuous", None, "s", "t", "time")
    bad = Variable("x", 1, "Real", "output", "continuous", 1.0, None, "an output with a start", "x")
    with pytest.raises(UVMSError, match="start value not allowed"):
        FMUTable("M", "d", (time, bad), (), ())
    bad = Variable("y", 1, "Real", "parameter", "fixed", math.nan, None, "nan", "y")
    with pytest.raises(UVMSError, match="not finite"):
        FMUTable("M", "d", (time, bad), (), ())
