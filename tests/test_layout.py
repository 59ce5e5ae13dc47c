"""The one-way flow of ARCHITECTURE.md, as far as imports show it: what formats, draws and
reads a result folder loads no kinematics and no numba."""

import subprocess
import sys

import pytest


@pytest.mark.parametrize("module", ["wscli.report", "wscli.results", "wscli.render",
                                    "wscli.cli", "wscli.mesh", "wscli.grid",
                                    "wscli.analysis.symmetry"])
def test_folder_side_loads_no_kinematics(module):
    code = (f"import sys, {module}; "
            "bad = sorted(m for m in sys.modules if m == 'numba' or m.startswith('numba.') "
            "or m.startswith('wscli.kinematics') or m.startswith('wscli.sweep')); "
            "print(','.join(bad))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "", f"importing {module} loads {out}"
