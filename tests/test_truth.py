"""d_true after a run (uvms_fmu.truth): the C core's nominal model and mass matrix give the numpy
reference's lumped disturbance, sample by sample, including a payload event's model swap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uvms_fmu import truth
from uvms_fmu.kinematics import J_k
from uvms_fmu.plant import PlantModel
from uvms_fmu.preset import load_uvms


def _log(params, n_log, rng):
    n, m, nt = params.n, params.n_joints, params.vehicle.n_thrusters
    eta = np.column_stack((rng.normal(0, 1, (n_log, 3)), rng.normal(0, 0.3, (n_log, 2)),
                           rng.uniform(-math.pi, math.pi, n_log)))
    q = params.arm.home + rng.normal(0, 0.4, (n_log, m))
    xi = np.hstack((eta, q))
    zeta = rng.normal(0, 0.3, (n_log, n))
    xidot = np.array([J_k(x[0:6], m) @ z for x, z in zip(xi, zeta)])
    zetadot = rng.normal(0, 0.5, (n_log, n))
    tau_q = rng.normal(0, 2.0, (n_log, m))
    tau_q_prev = tau_q + rng.normal(0, 0.5, (n_log, m)) * (rng.random((n_log, 1)) < 0.7)  # some equal
    tau_q_prev[0] = 1e3  # beyond the effort: both are clipped
    thrust = rng.normal(0, 10.0, (n_log, nt))
    return xi, xidot, zeta, zetadot, tau_q, tau_q_prev, thrust


def test_c_and_numpy_give_the_same_d_true_through_a_payload_swap():
    params = load_uvms("bluerov2_heavy", "alpha5")
    nominal_params = params
    plant = PlantModel(params)
    models = [(-math.inf, plant), (0.25, plant.with_payload(1.2))]
    rng = np.random.default_rng(3)
    dt, n_log = 0.01, 60
    t = np.arange(n_log) * dt
    log = _log(params, n_log, rng)
    want = truth.lumped_disturbance_series(nominal_params, models, t, dt, *log, backend="numpy")
    got = truth.lumped_disturbance_series(nominal_params, models, t, dt, *log, backend="c")
    assert np.all(np.isfinite(want))
    err = np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want)))
    assert err < 1e-9, err
    # the swap matters (else the test above would not see the payload model): the same log with
    # one model differs after the event, where the joint torques changed
    one = truth.lumped_disturbance_series(nominal_params, models[:1], t, dt, *log, backend="c")
    k = int(round(0.25 / dt)) + 1
    changed = np.any(log[4][k:] != log[5][k:], axis=1)
    assert changed.any()
    assert np.max(np.abs(one[k:][changed] - got[k:][changed])) > 1e-6
    assert np.array_equal(one[:k], got[:k])


def test_unknown_backend_is_named():
    params = load_uvms("bluerov2_heavy", "alpha5")
    with pytest.raises(ValueError, match="backend: expected one of .*'fortran'"):
        truth.lumped_disturbance_series(params, [(-math.inf, PlantModel(params))], np.zeros(1), 0.01,
                                        *(np.zeros((1, k)) for k in (10, 10, 10, 10, 4, 4, 8)),
                                        backend="fortran")


def test_core_library_is_built_once_into_its_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("UVMS_NATIVE_CACHE", str(tmp_path))
    monkeypatch.setattr(truth, "_LIB", {})
    lib = truth.core_library()
    built = list(tmp_path.glob("uvms_core_*.so"))
    assert len(built) == 1
    mtime = built[0].stat().st_mtime_ns
    assert truth.core_library() is lib
    monkeypatch.setattr(truth, "_LIB", {})  # a new process: loads the cached file, no rebuild
    truth.core_library()
    assert built[0].stat().st_mtime_ns == mtime and len(list(tmp_path.glob("uvms_core_*.so"))) == 1


def test_without_a_compiler_the_core_is_unavailable(tmp_path, monkeypatch):
    monkeypatch.setenv("UVMS_NATIVE_CACHE", str(tmp_path))
    monkeypatch.setattr(truth, "_LIB", {})
    with pytest.raises(truth.CoreUnavailable, match="no C compiler 'no-such-cc'"):
        truth.core_library(cc="no-such-cc")


@pytest.mark.parametrize("backend", truth.BACKENDS)
def test_a_sample_at_the_pitch_singularity_is_a_state_error_in_both(backend):
    from uvms_fmu.errors import StateError

    params = load_uvms("bluerov2_heavy", "alpha5")
    log = list(_log(params, 5, np.random.default_rng(8)))
    log[0][3, 4] = math.radians(89.5)  # the 4th sample's pitch
    with pytest.raises(StateError, match="pitch"):
        truth.lumped_disturbance_series(params, [(-math.inf, PlantModel(params))], np.arange(5) * 0.01, 0.01,
                                        *log, backend=backend)
