"""The package's public names."""

from __future__ import annotations

import subprocess
import sys

import hfo_analysis


def test_every_exported_name_resolves_once():
    assert len(hfo_analysis.__all__) == len(set(hfo_analysis.__all__))
    for name in hfo_analysis.__all__:
        assert getattr(hfo_analysis, name) is not None, name


def test_importing_the_package_does_not_import_dask():
    code = "import sys, hfo_analysis; print('dask' in sys.modules or 'distributed' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
