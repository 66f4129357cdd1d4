"""The three FMUs in a closed loop (planner -> controller -> plant, fmpy as the master) follow the
same loop written with the numpy reference: the FMUs' interface (names, units, the order of a
co-simulation step) is the contract the gateway and the HIL bench use."""

import numpy as np
import pytest

from uvms_fmu import planner as pl
from uvms_fmu.controllers import Allocator, Gains, Measurement, make_controller
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.nominal import NominalModel
from uvms_fmu.plant import Plant, PlantModel
from uvms_fmu.preset import load_uvms

PARAMS = load_uvms()
DT = 0.01


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


@pytest.mark.parametrize("version", (2, 3))
def test_closed_loop_of_fmus_equals_numpy_loop(fmus, version):
    xi0 = np.concatenate(([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], PARAMS.arm.home))
    seg = pl.Segment(axis=5, kind="quintic", t0=0.0, T=0.4, target=0.3)
    planner = Slave(str(fmus["UVMSPlanner", version]), name="planner")
    ctrl = Slave(str(fmus["UVMSController", version]), name="controller")
    plant = Slave(str(fmus["UVMSPlant", version]), name="plant")
    try:
        planner.initialize({"n_segments": 1, "segment[1].axis": 6, "segment[1].kind": 1,
                            "segment[1].T": 0.4, "segment[1].target": 0.3,
                            **{f"xi0[{i + 1}]": x for i, x in enumerate(xi0)}})
        ctrl.initialize({"controller_type": 0, "h": DT})
        # start off the reference, so that the loop moves from the first step (started on it, the
        # runs match as well: tests/test_cosim.py test_runs_started_on_the_reference_match)
        eta0 = np.array([-0.1, 0.05, 0.55, 0.02, -0.01, -0.05])
        plant.initialize({"dt_internal": DT, **{f"eta0[{i + 1}]": x for i, x in enumerate(eta0)}})
        np_plan = pl.TrajectoryPlanner(xi0, [seg])
        np_ctrl = make_controller("dob", NominalModel(PARAMS), Gains(), Allocator(PARAMS.vehicle), DT)
        np_plant = Plant(PlantModel(PARAMS), eta0, xi0[6:])
        for k in range(40):
            t = k * DT
            for a, b in (("xi_d", "xi_d"), ("xidot_d", "xidot_d"), ("xiddot_d", "xiddot_d")):
                ctrl.set_vector(a, planner.vector(b))
            for name in ("eta", "nu", "q", "qdot"):
                ctrl.set_vector(name, plant.vector(name))
            ctrl.step(t, DT)
            plant.set_vector("esc", ctrl.vector("esc"))
            plant.set_vector("tau_q", ctrl.vector("tau_q"))
            plant.step(t, DT)
            planner.step(t, DT)
            ref = np_plan.reference(t)
            out = np_ctrl.step(ref, Measurement(np_plant.eta, np_plant.nu, np_plant.q, np_plant.qd), DT)
            np_plant.step(DT, out.esc, out.tau_q)
        got = np.concatenate([plant.vector(p) for p in ("eta", "nu", "q", "qdot")])
        want = np.concatenate((np_plant.eta, np_plant.nu, np_plant.q, np_plant.qd))
        assert np.max(np.abs(got - want)) < 1e-9 * max(1.0, np.max(np.abs(want)))
        assert plant["eta[6]"] > 0.0  # the heading moved towards the planned 0.3 rad
    finally:
        for s in (planner, ctrl, plant):
            s.free()
