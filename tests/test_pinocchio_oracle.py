"""Pinocchio as an independent oracle of the rigid-body algorithms in uvms_fmu.rigidbody.

The Pinocchio model is built here from the preset parameters (UVMSParams), never from our Chain:

- root: JointModelFreeFlyer carrying the vehicle's inertia, plus the arm's base link appended at the
  mount placement SE3(rpy(mount_rpy), mount_xyz);
- then one JointModelRevoluteUnaligned(axis) per arm joint, placed at SE3(rpy(rpy), xyz) in its
  parent (the first joint's placement composed with the mount placement), each link's Inertia
  appended; an optional payload point mass at the end-effector placement on the last joint;
- model.armature = [0]*6 + joint armatures.

Free-flyer configuration: [x, y, z, quaternion (x, y, z, w) of R_nb = Rz(psi) Ry(theta) Rx(phi)] +
joint angles; its velocity (local linear; angular) is exactly our nu and its acceleration our nudot.
"""

from __future__ import annotations

import numpy as np
import pytest

pin = pytest.importorskip("pinocchio")

from uvms_fmu.kinematics import rot_rpy  # noqa: E402
from uvms_fmu.plant import PlantModel  # noqa: E402
from uvms_fmu.preset import UVMSParams, load_uvms  # noqa: E402
from uvms_fmu.rigidbody import (body_poses, build_chain, crba, hydrostatic_wrenches,  # noqa: E402
                                rnea)

N_STATES = 25
TOL = 1e-9
PAYLOAD = 0.5  # kg

CASES = [("alpha5", 0.0), ("alpha5", PAYLOAD), ("bravo7_like", 0.0), ("bravo7_like", PAYLOAD)]
IDS = [f"{arm}-payload{mass:g}" for arm, mass in CASES]

_PARAMS: dict = {}


def _params(arm: str, payload: float) -> UVMSParams:
    key = (arm, payload)
    if key not in _PARAMS:
        _PARAMS[key] = load_uvms("bluerov2_heavy", arm).with_payload(payload)
    return _PARAMS[key]


def _se3(rpy, xyz) -> "pin.SE3":
    # Pinocchio's own rpy -> matrix (Rz Ry Rx), so the oracle does not lean on our rot_rpy.
    return pin.SE3(pin.rpy.rpyToMatrix(np.asarray(rpy, dtype=float)), np.asarray(xyz, dtype=float))


def pinocchio_model(params: UVMSParams) -> "pin.Model":
    v, arm = params.vehicle, params.arm
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "vehicle")
    model.appendBodyToJoint(root, pin.Inertia(v.mass, v.r_g, v.inertia), pin.SE3.Identity())
    mount = _se3(arm.mount_rpy, arm.mount_xyz)
    b = arm.base
    model.appendBodyToJoint(root, pin.Inertia(b.mass, b.com, b.inertia), mount)
    parent = root
    for i, j in enumerate(arm.joints):
        placement = _se3(j.rpy, j.xyz)
        if i == 0:
            placement = mount * placement
        parent = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.asarray(j.axis, float)),
                                placement, j.name)
        L = j.link
        model.appendBodyToJoint(parent, pin.Inertia(L.mass, L.com, L.inertia), pin.SE3.Identity())
    if params.payload_mass > 0:
        model.appendBodyToJoint(parent, pin.Inertia(params.payload_mass, np.zeros(3), np.zeros((3, 3))),
                                _se3(arm.ee_rpy, arm.ee_xyz))
    model.armature = np.concatenate((np.zeros(6), [j.armature for j in arm.joints]))
    return model


def pin_q(eta: np.ndarray, q: np.ndarray) -> np.ndarray:
    R = pin.rpy.rpyToMatrix(np.asarray(eta[3:6], dtype=float))
    quat = pin.Quaternion(R).coeffs()  # (x, y, z, w)
    return np.concatenate((eta[0:3], quat, q))


def random_states(params: UVMSParams, seed: int, n: int = N_STATES):
    rng = np.random.default_rng(seed)
    m = params.n_joints
    for _ in range(n):
        eta = np.concatenate((rng.uniform(-2, 2, 3),
                              [rng.uniform(-np.pi, np.pi), rng.uniform(-1.3, 1.3),
                               rng.uniform(-np.pi, np.pi)]))
        q = rng.uniform(-np.pi, np.pi, m)
        nu = np.concatenate((rng.normal(0, 0.5, 3), rng.normal(0, 0.8, 3)))
        qd = rng.normal(0, 1.0, m)
        a0 = np.concatenate((rng.normal(0, 1.0, 3), rng.normal(0, 2.0, 3)))
        qdd = rng.normal(0, 2.0, m)
        yield eta, q, nu, qd, a0, qdd


@pytest.fixture(params=CASES, ids=IDS)
def case(request):
    arm, payload = request.param
    params = _params(arm, payload)
    model = pinocchio_model(params)
    return params, build_chain(params), model, model.createData()


def test_model_sizes(case):
    params, chain, model, _ = case
    assert model.nq == 7 + params.n_joints
    assert model.nv == 6 + params.n_joints == chain.m + 6
    # Total mass agrees (sanity check that no body was lost on either side).
    mass_pin = sum(model.inertias[i].mass for i in range(model.njoints))
    mass_ours = (params.vehicle.mass + params.arm.base.mass
                 + sum(j.link.mass for j in params.arm.joints) + params.payload_mass)
    assert mass_pin == pytest.approx(mass_ours, abs=1e-12)
    assert sum(I[0, 0] for I in chain.inertia) == pytest.approx(mass_ours, abs=1e-12)


def test_quaternion_convention():
    """pin_q's quaternion is R_nb = Rz(psi) Ry(theta) Rx(phi), our rot_rpy, body -> NED."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        eta = np.concatenate((rng.normal(size=3), rng.uniform(-1.3, 1.3, 3)))
        qv = pin_q(eta, np.zeros(0))
        R = pin.Quaternion(qv[6], *qv[3:6]).toRotationMatrix()  # Quaternion(w, x, y, z)
        np.testing.assert_allclose(R, rot_rpy(eta[3:6]), atol=1e-14)


def test_mass_matrix_matches_pinocchio(case):
    params, chain, model, data = case
    arm_diag = np.diag(np.concatenate((np.zeros(6), chain.armature)))
    for k, (eta, q, *_rest) in enumerate(random_states(params, seed=1)):
        M_pin = pin.crba(model, data, pin_q(eta, q)).copy()
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T  # Pinocchio fills the upper triangle only
        M_ours = crba(chain, q) + arm_diag
        np.testing.assert_allclose(M_ours, M_pin, rtol=0, atol=TOL, err_msg=f"state {k}")
        # Exact symmetry is not expected: the vehicle block X^T I X is summed in floating point.
        assert np.max(np.abs(M_ours - M_ours.T)) <= 1e-12


def test_bias_matches_pinocchio_nonlinear_effects(case):
    params, chain, model, data = case
    model.gravity = pin.Motion.Zero()
    m = chain.m
    for k, (eta, q, nu, qd, *_rest) in enumerate(random_states(params, seed=2)):
        h_pin = pin.nonLinearEffects(model, data, pin_q(eta, q), np.concatenate((nu, qd)))
        h_ours = rnea(chain, q, nu, qd, np.zeros(6), np.zeros(m))
        np.testing.assert_allclose(h_ours, h_pin, rtol=0, atol=TOL, err_msg=f"state {k}")


def test_inverse_dynamics_matches_pinocchio_rnea(case):
    """Full RNEA with accelerations, zero gravity: ours == pinocchio.rnea."""
    params, chain, model, data = case
    model.gravity = pin.Motion.Zero()
    for k, (eta, q, nu, qd, a0, qdd) in enumerate(random_states(params, seed=3)):
        tau_pin = pin.rnea(model, data, pin_q(eta, q), np.concatenate((nu, qd)),
                           np.concatenate((a0, qdd)))
        tau_ours = rnea(chain, q, nu, qd, a0, qdd)
        # pinocchio.rnea includes armature * ddq on the joint rows (Pinocchio >= 3); ours does not.
        tau_ours = tau_ours + np.concatenate((np.zeros(6), chain.armature * qdd))
        np.testing.assert_allclose(tau_ours, tau_pin, rtol=0, atol=TOL, err_msg=f"state {k}")


def _ned_gravity(g: float) -> "pin.Motion":
    # NED world frame: z points down, so the gravitational acceleration is +g along z.
    return pin.Motion(np.array([0.0, 0.0, g]), np.zeros(3))


def test_generalised_gravity_matches_pinocchio(case):
    """Weight only (rho = 0): rnea(q, 0, 0, 0, 0, f_ext=weights) == computeGeneralizedGravity.

    Sign convention: Pinocchio's g(q) is the generalised force that balances gravity
    (M a + C v + g = tau), i.e. g = -J^T (m g_vec). Our rnea subtracts f_ext, and the weight
    wrenches are the forces gravity applies, so rnea(..., f_ext=w) = -J^T w = g(q) with no extra sign.
    """
    params, chain, model, data = case
    g = params.env.g
    model.gravity = _ned_gravity(g)
    m = chain.m
    for k, (eta, q, *_rest) in enumerate(random_states(params, seed=4)):
        w = hydrostatic_wrenches(chain, rot_rpy(eta[3:6]), body_poses(chain, q), g, rho=0.0)
        g_ours = rnea(chain, q, np.zeros(6), np.zeros(m), np.zeros(6), np.zeros(m), f_ext=w)
        g_pin = pin.computeGeneralizedGravity(model, data, pin_q(eta, q))
        np.testing.assert_allclose(g_ours, g_pin, rtol=0, atol=TOL, err_msg=f"state {k}")
        # Physical sanity: the base force rows, rotated to NED, are minus the total weight.
        total = sum(I[0, 0] for I in chain.inertia)
        f_ned = rot_rpy(eta[3:6]) @ g_ours[0:3]
        np.testing.assert_allclose(f_ned, [0.0, 0.0, -total * g], atol=1e-9)


def test_hydrostatics_as_external_forces_match_pinocchio(case):
    """Weight + buoyancy (rho = 1000) as per-joint external wrenches: ours == pinocchio.rnea(fext).

    Our body b's frame is Pinocchio's joint b frame (body 0 = the free flyer), so the wrenches can be
    handed over unchanged; Pinocchio also subtracts J^T fext.
    """
    params, chain, model, data = case
    env = params.env
    model.gravity = pin.Motion.Zero()
    for k, (eta, q, nu, qd, a0, qdd) in enumerate(random_states(params, seed=5)):
        w = hydrostatic_wrenches(chain, rot_rpy(eta[3:6]), body_poses(chain, q), env.g, env.rho)
        fext = [pin.Force.Zero()] + [pin.Force(wb[0:3], wb[3:6]) for wb in w]
        tau_pin = pin.rnea(model, data, pin_q(eta, q), np.concatenate((nu, qd)),
                           np.concatenate((a0, qdd)), fext)
        tau_ours = rnea(chain, q, nu, qd, a0, qdd, f_ext=w)
        tau_ours = tau_ours + np.concatenate((np.zeros(6), chain.armature * qdd))
        np.testing.assert_allclose(tau_ours, tau_pin, rtol=0, atol=TOL, err_msg=f"state {k}")


def test_rnea_equals_crba_times_acceleration_plus_bias(case):
    """Our inverse dynamics against our own mass matrix: rnea(a) = M_RB a + rnea(0)."""
    params, chain, _, _ = case
    m = chain.m
    for k, (eta, q, nu, qd, a0, qdd) in enumerate(random_states(params, seed=6)):
        bias = rnea(chain, q, nu, qd, np.zeros(6), np.zeros(m))
        tau = rnea(chain, q, nu, qd, a0, qdd)
        np.testing.assert_allclose(tau, crba(chain, q) @ np.concatenate((a0, qdd)) + bias,
                                   rtol=0, atol=TOL, err_msg=f"state {k}")


@pytest.mark.parametrize("arm,payload", CASES, ids=IDS)
def test_plant_mass_matrix_symmetric_positive_definite(arm, payload):
    model = PlantModel(_params(arm, payload))
    rng = np.random.default_rng(7)
    for k in range(200):
        q = rng.uniform(-np.pi, np.pi, model.m)
        M = model.mass_matrix(q)
        assert np.max(np.abs(M - M.T)) <= 1e-12, f"state {k}"
        eig = np.linalg.eigvalsh(0.5 * (M + M.T))
        assert eig.min() > 0, f"state {k}: smallest eigenvalue {eig.min()}"
        # Added mass only makes the vehicle block heavier than the rigid body's.
        assert np.all(np.linalg.eigvalsh(M - crba(model.chain, q)) >= -1e-12)
