"""A native FMU rebuilt by FMPy from the sources it carries (FMI 2.0 SourceFiles, FMI 3.0
buildDescription.xml) alone gives the results of the shipped binary.

Source of truth: FMPy's source-FMU build (fmpy.build, CMake) and the shipped binary's results.
"""
from __future__ import annotations

import math
import shutil
import zipfile
from pathlib import Path

import pytest

from native_helpers import OK, NativeInstance

INPUTS = ["z01", "z02", "z03", "z04", "u1", "u2", "u3", "u4"]
OUTPUTS = ["z1", "z3", "z5", "z6", "z7", "acc5", "Ft2"]


def _run(fmu: Path) -> list[list[float]]:
    inst = NativeInstance(fmu)
    assert inst.init() == OK
    rows = []
    for k in range(400):
        inst.set_many(INPUTS, [0.01 * math.sin(5.0 * k * 1e-3 + j) for j in range(8)])
        assert inst.step(k * 1e-3, 1e-3) == OK
        rows.append(inst.get_many(OUTPUTS)[1])
    inst.free()
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("version", (2, 3))
def test_fmpy_rebuilds_from_the_carried_sources(native_fmus, tmp_path, version):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed (fmpy.build needs it)")
    from fmpy.build import build_platform_binary

    original = native_fmus[version]["VehiclePlant"]
    unzipped = tmp_path / "unzipped"
    with zipfile.ZipFile(original) as z:
        z.extractall(unzipped)
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    rebuilt = tmp_path / "VehiclePlant.fmu"
    with zipfile.ZipFile(rebuilt, "w") as z:
        for path in sorted(p for p in unzipped.rglob("*") if p.is_file()):
            z.write(path, path.relative_to(unzipped).as_posix())
    a, b = _run(original), _run(rebuilt)
    scale = max(abs(x) for row in a for x in row)
    assert max(abs(x - y) for ra, rb in zip(a, b) for x, y in zip(ra, rb)) <= 1e-12 * scale
