"""uvms_fmu.rng.PlantRNG is the plant FMU's generator: the FMU's noisy outputs at t = 0 are its draws."""

import numpy as np
import pytest

from uvms_fmu.errors import ConfigError
from uvms_fmu.fmu.slave import Slave
from uvms_fmu.fmu.testing import build_once
from uvms_fmu.preset import load_uvms
from uvms_fmu.rng import PlantRNG, splitmix64

M = load_uvms().n_joints


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    return build_once(tmp_path_factory.getbasetemp() / "fmus")


def test_splitmix64_known_values():
    # splitmix64 from state 0 (Vigna's reference implementation): first two outputs
    x, a = splitmix64(0)
    _, b = splitmix64(x)
    assert (a, b) == (0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4)


def test_draws_do_not_depend_on_how_they_are_split():
    a, b = PlantRNG(11), PlantRNG(11)
    assert np.array_equal(np.concatenate((a.standard_normal(3), a.standard_normal(5))), b.standard_normal(8))
    assert not np.array_equal(PlantRNG(12).standard_normal(8), PlantRNG(11).standard_normal(8))


def test_normals_look_normal():
    x = PlantRNG(3).standard_normal(20000)
    assert abs(x.mean()) < 0.03 and abs(x.std() - 1.0) < 0.03
    assert abs(np.mean(x ** 3)) < 0.1 and abs(np.mean(x ** 4) - 3.0) < 0.2


@pytest.mark.parametrize("seed", (0, 5, 2**31 - 1))  # noise.seed is an FMI Integer (32 bits)
def test_the_plant_fmu_draws_the_same_numbers(fmus, seed):
    s = Slave(str(fmus["UVMSPlant", 2]))
    try:
        s.initialize({"noise.seed": seed, **{f"noise.eta[{i}]": 1.0 for i in range(1, 7)},
                      **{f"noise.nu[{i}]": 1.0 for i in range(1, 7)}, "noise.q": 1.0, "noise.qdot": 1.0})
        got = np.concatenate([s.vector(n) - s.vector(n + "_true") for n in ("eta", "nu", "q", "qdot")])
    finally:
        s.free()
    want = PlantRNG(seed).standard_normal(12 + 2 * M)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)  # truth + noise - truth: round-off only


def test_bad_seed_is_refused():
    with pytest.raises(ConfigError, match="seed"):
        PlantRNG(-1)
