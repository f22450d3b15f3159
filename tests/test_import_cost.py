"""The command line does not load the heavy optional modules a run does not use."""

import subprocess
import sys

import pytest

HEAVY = ("osqp", "scipy.optimize", "scipy.fft", "scipy.special", "scipy.io")


@pytest.mark.parametrize("module", ["reatool.cli", "reatool.cli.evaluate", "reatool"])
def test_heavy_modules_load_on_first_use(module):
    code = (f"import sys, {module}; "
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == ""

