"""10,000 instantiate / initialise / step / state / free cycles of the controller FMU (FMI 2 and 3)
under valgrind --leak-check=full: 'definitely lost: 0' and no memory errors. Slow (minutes under
valgrind), so it runs only when asked for: `pytest -m slow tests/test_fmu_valgrind.py` or
UVMS_VALGRIND=1. The same check as a script: benchmarks/valgrind_instantiate.py."""

import os
import shutil
import sys
from pathlib import Path

import pytest

from uvms_fmu.fmu.testing import build_once

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("valgrind") is None, reason="valgrind not installed")
@pytest.mark.parametrize("version", (2, 3))
def test_controller_instantiate_free_cycles_leak_nothing(request, tmp_path_factory, tmp_path, version):
    if "slow" not in (request.config.option.markexpr or "") and not os.environ.get("UVMS_VALGRIND"):
        pytest.skip("valgrind run: select with -m slow or UVMS_VALGRIND=1")
    import valgrind_instantiate as vi

    fmus = build_once(tmp_path_factory.getbasetemp() / "fmus")
    ok, summary = vi.check(fmus["UVMSController", version], version, 10000, tmp_path)
    assert ok, summary
    assert "definitely lost: 0" in summary
