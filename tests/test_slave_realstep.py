"""uvms_fmu.fmu.slave.RealStep / RawCalls: the direct-call step the gateway and the co-simulation
master use equals fmpy's set / doStep / get path bit for bit, and fails with the FMU's message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uvms_fmu.errors import UVMSError
from uvms_fmu.fmu.slave import RealStep, Slave
from uvms_fmu.fmu.testing import build_once

DT = 0.01


@pytest.fixture(scope="module")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


def _names(s: Slave, *prefixes):
    return [n for p in prefixes for n in s.names(p)]


@pytest.mark.parametrize("version", (2, 3))
def test_realstep_equals_fmpy_set_step_get(fmus, version):
    path = str(fmus[("UVMSController", version)])
    a, b = Slave(path, name="a"), Slave(path, name="b")
    try:
        for s in (a, b):
            s.initialize({"h": DT})
        ins = _names(a, "xi_d", "eta", "nu", "q", "qdot")
        outs = _names(a, "esc", "tau_q", "d_hat", "e")
        io = RealStep(b, ins, outs)
        rng = np.random.default_rng(7)
        home = a.get(_names(a, "xi_d"))
        for k in range(30):
            vals = list(np.concatenate([np.asarray(home) + rng.normal(0, 0.05, len(home)),
                                        rng.normal(0, 0.05, len(ins) - len(home))]))
            a.set(dict(zip(ins, vals)))
            a.step(k * DT, DT)
            want = a.get(outs)
            got = io.step(vals, k * DT, DT)
            assert got == want  # the same FMU code on the same inputs: identical, not close
        assert any(abs(x) > 0 for x in got)
    finally:
        a.free()
        b.free()


@pytest.mark.parametrize("version", (2, 3))
def test_realstep_nan_input_raises_with_the_fmus_message(fmus, version):
    s = Slave(str(fmus[("UVMSController", version)]))
    try:
        s.initialize({"h": DT})
        io = RealStep(s, ["eta[1]"], ["esc[1]"])
        with pytest.raises(UVMSError) as ei:
            io.step([math.nan], 0.0, DT)
        msg = str(ei.value)
        assert "UVMSController" in msg and "t = 0 s" in msg and "eta[1]" in msg, msg
    finally:
        s.free()


def test_realstep_refuses_a_variable_that_is_not_real(fmus):
    s = Slave(str(fmus[("UVMSController", 2)]))
    try:
        with pytest.raises(UVMSError, match=r"thruster_enabled\[1\] is Boolean, expected a Real"):
            RealStep(s, ["thruster_enabled[1]"], ["esc[1]"])
    finally:
        s.free()
