"""Native FMUs for the tests, each built on first use into a temporary folder and kept for the
session (tests/conftest.py puts fmu_src on sys.path, so ``native`` and ``fullcar`` import)."""
import sys
import warnings
from pathlib import Path

import pytest

_HERE = str(Path(__file__).resolve().parent)
if _HERE not in sys.path:
    sys.path.insert(0, _HERE)


class _Built:
    """``native_fmus[version][name]``: the path of that native FMU, built when first asked for."""

    def __init__(self, factory):
        self._factory = factory
        self._paths = {}

    def __getitem__(self, version):
        built = self

        class _Version:
            def __getitem__(self, name):
                key = (version, name)
                if key not in built._paths:
                    from native.build import NativeBuildWarning, build_native

                    folder = built._factory.mktemp(f"native{version}-{name}")
                    with warnings.catch_warnings():
                        # the sources compile warning-free (-Wall -Wextra) with this machine's compiler
                        warnings.simplefilter("error", NativeBuildWarning)
                        built._paths[key] = build_native(folder, fmi_version=version, fmus=[name])[0]
                return built._paths[key]
        return _Version()


@pytest.fixture(scope="session")
def native_fmus(tmp_path_factory):
    """Native FMUs by FMI version and name, e.g. ``native_fmus[3]["VehiclePlant"]``."""
    return _Built(tmp_path_factory)
