"""Fixtures shared by the test modules (pytest loads this file before them).

- ``dialect``: our MAVLink dialect (gateway.mavlink.load_dialect: generated once, then cached);
- ``fmu_dir``: the folder of the FMUs built once per session from the sources (both FMI versions);
- ``fmu``: the controller FMU (FMI 2) in it, the one the gateway hosts.
A module that needs something else defines its own fixture of the same name, which wins there.
"""

from __future__ import annotations

import pytest

from uvms_fmu.fmu.testing import build_once


@pytest.fixture(scope="session")
def dialect():
    from gateway import mavlink as gm

    return gm.load_dialect()


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.getbasetemp() / "fmus"
    build_once(out)
    return out


@pytest.fixture(scope="session")
def fmu(fmu_dir):
    return build_once(fmu_dir)[("UVMSController", 2)]
