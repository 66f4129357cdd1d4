"""The fair comparison protocol's pieces: gain families, the committed tuned gains, the cost."""

import math

import numpy as np
import pytest

from uvms_fmu.controllers import CONTROLLERS, Gains
from uvms_fmu.errors import ConfigError, UVMSError
from uvms_fmu.tuning import TUNED_GAINS, family, load_tuned


def test_every_controller_has_a_family_of_real_gain_names():
    known = set(Gains.__dataclass_fields__)
    for c in CONTROLLERS:
        g = family(c, 1.0)
        assert g and set(g) <= known
        # the family scales with the bandwidth
        assert family(c, 2.0) != g
    with pytest.raises(UVMSError):
        family("mpc", 1.0)


def test_dob_and_ablation_share_gains_so_the_ablation_differs_only_by_the_observer():
    assert family("dob", 1.3) == family("no_observer", 1.3)


def test_committed_tuned_gains_cover_every_controller_and_are_the_family_values():
    import tomllib

    data = tomllib.loads(TUNED_GAINS.read_text())
    for c in CONTROLLERS:
        assert c in data, c
        w = data[c]["w"]
        fam = family(c, w)
        got = load_tuned(c)
        assert set(got) == set(fam)
        for k in fam:
            assert math.isclose(got[k], fam[k], rel_tol=1e-12)


def test_tuned_gains_file_with_an_unknown_gain_is_rejected(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text("[dob]\nw = 1.0\nC9 = 2.0\n")
    with pytest.raises(ConfigError, match="C9"):
        load_tuned("dob", p)
