"""Test configuration: make the bundled physics package importable as ``fullcar``."""
import sys
from pathlib import Path

_FMU_SRC = str(Path(__file__).resolve().parent.parent / "fmu_src")
if _FMU_SRC not in sys.path:
    sys.path.insert(0, _FMU_SRC)

import pytest

from harness.cosim.fmi import keep_libraries_loaded

# FMPy unloads an FMU's shared library in freeInstance (simulate_fmu does so at its end).
# Unloading a pythonfmu library corrupts the heap at interpreter exit ("corrupted
# double-linked list", exit code 134): see docs/reliability.md. Libraries stay loaded here,
# as in the harness's master.
keep_libraries_loaded()


@pytest.fixture(scope="session")
def fmus():
    """The four FMUs, built by build_fmu.py (a no-op when the sources are unchanged)."""
    import build_fmu

    paths = build_fmu.build_all()
    return {p.stem: p for p in paths}
