"""Energy conservation of the plant (RK4 of Plant.step) with every dissipative and active input off.

With PlantSwitches(damping=False), zero thruster commands (and c_act = 0, so the T200 curve gives
exactly zero thrust), zero joint torque and no current, the plant is a conservative system: the total
energy

    E = 1/2 zeta^T M(q) zeta  (PlantModel.kinetic_energy: rigid body + added mass + armature)
        + U(eta, q)           (rigidbody.potential_energy: weight and buoyancy, 0 if switched off)

is constant. Added mass conserves energy only in the Coriolis form nu x* (M_A nu) (power
nu . (nu x* f) = 0), so these tests also guard that form. The numerical drift of RK4 must stay below
1e-6 of the initial kinetic energy K0 over 10 s. K0 is used as the scale, rather than |E0|, because
the potential's zero (the NED origin) is arbitrary; K0 is also the stricter of the two here.

Steps (chosen from a step-size sweep from this initial state; max |E - E0| / K0 over 10 s, alpha5):
- hydrostatics off:        dt = 10 ms  (7e-11)
- exactly neutral vehicle: dt = 8 ms   (1.2e-7; 2.9e-7 at 10 ms, 1.8e-8 at 5 ms)
- stock preset, which is negatively buoyant (sinks ~16 m in 10 s, kinetic energy grows to ~150 J
  so the motion speeds up and needs a finer step): dt = 2 ms (2.6e-7; 7.4e-7 at
  2.5 ms, 2.0e-5 at 5 ms: high-order convergence to zero, no drift floor). That run costs ~25 s on an
  idle core (about a minute on a loaded machine), so it is marked slow; a 3 s version of it at the
  same step runs under -m "not slow".
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uvms_fmu.plant import Plant, PlantModel, PlantSwitches
from uvms_fmu.preset import UVMSParams, load_uvms
from uvms_fmu.rigidbody import potential_energy

REL_TOL = 1e-6
DURATION = 10.0  # s

ETA0 = np.array([0.1, -0.2, 1.0, 0.05, -0.04, 0.3])  # small roll and pitch
NU0 = np.array([0.2, -0.15, 0.1, 0.3, -0.25, 0.3])  # m/s, rad/s


def _qd0(m: int) -> np.ndarray:
    return 0.3 * np.array([(-1.0) ** i for i in range(m)])  # rad/s


def neutral(params: UVMSParams) -> UVMSParams:
    """The same UVMS with the vehicle's volume set so that total buoyancy equals total weight."""
    arm = params.arm
    mass = (params.vehicle.mass + arm.base.mass + sum(j.link.mass for j in arm.joints)
            + params.payload_mass)
    arm_volume = arm.base.volume + sum(j.link.volume for j in arm.joints)
    volume = mass / params.env.rho - arm_volume
    assert volume > 0
    return dataclasses.replace(params, vehicle=dataclasses.replace(params.vehicle, volume=volume))


def _total_weight_minus_buoyancy(params: UVMSParams) -> float:
    arm = params.arm
    mass = (params.vehicle.mass + arm.base.mass + sum(j.link.mass for j in arm.joints)
            + params.payload_mass)
    volume = params.vehicle.volume + arm.base.volume + sum(j.link.volume for j in arm.joints)
    return (mass - params.env.rho * volume) * params.env.g


def simulate_energy(params: UVMSParams, switches: PlantSwitches, dt: float, duration: float):
    """Run Plant.step with zero inputs; return (kinetic, potential) energy at every step."""
    model = PlantModel(params, switches)
    m = model.m
    plant = Plant(model, ETA0, params.arm.home, NU0, _qd0(m))
    assert np.all(plant.c_act == 0.0)
    c_cmd, tau_q = np.zeros(plant.nt), np.zeros(m)
    g, rho = params.env.g, params.env.rho

    def energies():
        K = model.kinetic_energy(plant.q, plant.nu, plant.qd)
        U = potential_energy(model.chain, plant.eta, plant.q, g, rho) if switches.hydrostatics else 0.0
        return K, U

    n = int(round(duration / dt))
    K, U = np.empty(n + 1), np.empty(n + 1)
    K[0], U[0] = energies()
    for k in range(1, n + 1):
        out = plant.step(dt, c_cmd, tau_q)
        if k == 1:
            assert np.all(out.thrust == 0.0) and np.all(out.tau_thrusters == 0.0)
        K[k], U[k] = energies()
    return K, U


def _check_conserved(K: np.ndarray, U: np.ndarray, what: str) -> float:
    E = K + U
    drift = float(np.max(np.abs(E - E[0])) / K[0])
    print(f"\n{what}: K0 = {K[0]:.4f} J, E0 = {E[0]:.4f} J, K in [{K.min():.3f}, {K.max():.3f}] J, "
          f"max |E - E0| / K0 = {drift:.2e}")
    assert drift < REL_TOL, f"{what}: energy drift {drift:.3e} of K0 exceeds {REL_TOL:g}"
    return drift


CONSERVATIVE = PlantSwitches(damping=False, hydrostatics=True, added_mass=True)


@pytest.fixture(scope="module")
def alpha5() -> UVMSParams:
    return load_uvms("bluerov2_heavy", "alpha5")


def test_energy_conserved_without_hydrostatics(alpha5):
    K, U = simulate_energy(alpha5, dataclasses.replace(CONSERVATIVE, hydrostatics=False),
                           dt=0.010, duration=DURATION)
    assert np.all(U == 0.0)
    _check_conserved(K, U, "hydrostatics off, dt = 10 ms")


def test_energy_conserved_neutral_buoyancy(alpha5):
    params = neutral(alpha5)
    assert abs(_total_weight_minus_buoyancy(params)) < 1e-9
    K, U = simulate_energy(params, CONSERVATIVE, dt=0.008, duration=DURATION)
    # Weight and buoyancy still exchange energy through the righting moment and the arm's swing.
    assert np.ptp(U) > 0.1 * K[0]
    _check_conserved(K, U, "neutral buoyancy, dt = 8 ms")


def test_energy_conserved_stock_hydrostatics_short(alpha5):
    """The stock (negatively buoyant) preset over its first 3 s; the full 10 s run is slow."""
    assert _total_weight_minus_buoyancy(alpha5) > 1.0
    K, U = simulate_energy(alpha5, CONSERVATIVE, dt=0.002, duration=3.0)
    _check_conserved(K, U, "stock preset, 3 s, dt = 2 ms")


@pytest.mark.slow
def test_energy_conserved_stock_hydrostatics(alpha5):
    K, U = simulate_energy(alpha5, CONSERVATIVE, dt=0.002, duration=DURATION)
    assert K[-1] > 10 * K[0]  # it sinks: potential energy really is converted
    _check_conserved(K, U, "stock preset, 10 s, dt = 2 ms")


def test_energy_decreases_with_damping(alpha5):
    """Damping, link drag and joint friction on; no thrust, no current, hydrostatics off."""
    switches = PlantSwitches(damping=True, hydrostatics=False, added_mass=True)
    K, U = simulate_energy(alpha5, switches, dt=0.010, duration=2.0)
    dE = np.diff(K + U)
    print(f"\ndamping on: E from {K[0]:.4f} J to {K[-1]:.4f} J in 2 s, "
          f"largest step change {dE.max():.2e} J")
    assert np.all(dE < 0.0), f"energy rose at step {int(np.argmax(dE))} by {dE.max():.3e} J"
    assert K[-1] < 0.5 * K[0]
