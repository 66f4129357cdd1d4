"""The planner FMU through fmpy against uvms_fmu/planner.py: per-axis segments
(TrajectoryPlanner) and the end-effector goal by CLIK (EndEffectorPlanner)."""

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from uvms_fmu import planner as pl
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.preset import load_uvms
from uvms_fmu.rigidbody import build_chain

PARAMS = load_uvms()
N = PARAMS.n
XI0 = np.concatenate(([0.2, 0.1, 1.0, 0.0, 0.0, 0.3], PARAMS.arm.home))
DT = 0.01


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


def _xi0():
    return {f"xi0[{i + 1}]": x for i, x in enumerate(XI0)}


def _ref(s):
    return np.concatenate([s.vector(p) for p in ("xi_d", "xidot_d", "xiddot_d")])


@pytest.mark.parametrize("version", (2, 3))
def test_trajectory_mode_equals_trajectory_planner(fmus, version):
    segs = [pl.Segment(axis=5, kind="quintic", t0=0.05, T=0.3, target=1.2),
            pl.Segment(axis=5, kind="quintic", t0=0.4, T=0.2, target=0.9),
            pl.Segment(axis=9, kind="sine", t0=0.0, T=math.inf, amplitude=0.4, omega=3.0, phase=0.2),
            pl.Segment(axis=0, kind="sine", t0=0.1, T=0.5, amplitude=0.1, omega=2.0)]
    kinds = {"hold": 0, "quintic": 1, "sine": 2}
    params = {"mode": 0, "n_segments": len(segs), **_xi0()}
    for k, sg in enumerate(segs):
        p = f"segment[{k + 1}]."
        params.update({p + "axis": sg.axis + 1, p + "kind": kinds[sg.kind], p + "t0": sg.t0,
                       p + "T": 0.0 if math.isinf(sg.T) else sg.T, p + "target": sg.target,
                       p + "amplitude": sg.amplitude, p + "omega": sg.omega, p + "phase": sg.phase})
    want = pl.TrajectoryPlanner(XI0, segs)
    chain = build_chain(PARAMS)
    s = Slave(str(fmus["UVMSPlanner", version]))
    try:
        s.initialize(params)
        for k in range(70):
            t = k * DT
            if k:
                s.step(t - DT, DT)
            r = want.reference(t)
            assert np.allclose(_ref(s), np.concatenate((r.xi_d, r.xidot_d, r.xiddot_d)),
                               rtol=1e-12, atol=1e-12), t
        assert np.allclose(s.vector("ee_d"), pl.ee_position_ned(chain, r.xi_d), rtol=1e-12)
    finally:
        s.free()


@pytest.mark.parametrize("version,dt", ((2, 0.01), (3, 0.02)))
def test_end_effector_mode_equals_end_effector_planner(fmus, version, dt):
    h = 0.01
    chain = build_chain(PARAMS)
    delta = np.array([0.6, 0.4, -0.1])
    goal = pl.ee_position_ned(chain, XI0) + delta
    want = pl.EndEffectorPlanner(PARAMS, XI0, goal, 0.0, 2.0, near_radius=0.3)
    s = Slave(str(fmus["UVMSPlanner", version]))
    try:
        s.initialize({"mode": 1, "h": h, "ee.T": 2.0, "ee.near_radius": 0.3, **_xi0(),
                      **{f"ee.goal[{i + 1}]": x for i, x in enumerate(delta)}})
        r = want.step(0.0, h)
        steps = int(round(dt / h))
        for k in range(1, 120):
            got = _ref(s)
            assert np.allclose(got, np.concatenate((r.xi_d, r.xidot_d, r.xiddot_d)), rtol=1e-9,
                               atol=1e-10), k
            t = (k - 1) * dt
            s.step(t, dt)
            for j in range(1, steps + 1):
                r = want.step(t + j * h, h)
        assert s["ee.distance"] == pytest.approx(want.distance, rel=1e-9)
        assert s["ee.alpha"] == pytest.approx(want.alpha, rel=1e-9, abs=1e-12)
    finally:
        s.free()


def test_planner_refusals(fmus):
    path = str(fmus["UVMSPlanner", 2])
    for params, text in (({"n_segments": 1, "segment[1].axis": 11}, "'segment[1].axis' = 11"),
                         ({"n_segments": 1, "segment[1].kind": 5}, "'segment[1].kind' = 5"),
                         ({"n_segments": 1, "segment[1].kind": 1}, "'segment[1].T' = 0"),
                         ({"mode": 2}, "'mode' = 2"),
                         ({"mode": 1, "ee.T": -1.0}, "'ee.T' = -1"),
                         ({"mode": 1, "xi0[7]": -1.0}, "xi0")):
        s = Slave(path)
        with pytest.raises(FMICallException):
            s.initialize(params)
        assert text in s.errors()[-1], (params, s.errors())
        s.free()
    s = Slave(path)
    try:
        s.initialize({"mode": 1, "h": 0.02})
        with pytest.raises(FMICallException):
            s.step(0.0, 0.01)
        assert "multiple of the planner step h = 0.02" in s.errors()[-1]
    finally:
        s.free()
