"""Cross-compiled binaries (ziglang): each platform's library exports exactly the standard's FMI
functions, imports nothing of Python, is of the right format and architecture, and builds
reproducibly. Only x86_64 Linux binaries are run on this project's machines.

Sources of truth: the FMI headers (the functions to export) and LIEF's reading of each binary.
"""
from __future__ import annotations

import re
import zipfile

import pytest

from native.build import CROSS_TARGETS, build_native, fmi_headers_dir

pytestmark = pytest.mark.slow


def _standard(version: int) -> set[str]:
    header = (fmi_headers_dir() / f"fmi{version}Functions.h").read_text()
    return set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;", header))


@pytest.mark.parametrize("version", (2, 3))
def test_cross_compiled_binaries(tmp_path, version):
    pytest.importorskip("ziglang")
    lief = pytest.importorskip("lief")
    cross = tuple(CROSS_TARGETS)
    a = build_native(tmp_path / "a", version, ["VehiclePlant"], cross=cross)[0]
    b = build_native(tmp_path / "b", version, ["VehiclePlant"], cross=cross)[0]
    assert a.read_bytes() == b.read_bytes()
    expected = {t.folder(version) for t in CROSS_TARGETS.values()} - {None}
    arch = {"x86_64": {"x86_64", "x86-64", "AMD64", "X86_64"}, "aarch64": {"aarch64", "AARCH64", "ARM64"}}
    with zipfile.ZipFile(a) as z:
        binaries = {n.split("/")[1]: z.read(n) for n in z.namelist() if n.startswith("binaries/")}
    assert set(binaries) == expected
    for folder, data in binaries.items():
        binary = lief.parse(list(data))
        assert binary is not None, folder
        exported = {f.name.lstrip("_") for f in binary.exported_functions}
        assert {e for e in exported if e.startswith(f"fmi{version}")} == _standard(version), folder
        imported = {f.name for f in binary.imported_functions}
        assert not [s for s in imported if s.lstrip("_").startswith("Py")], folder
        target = next(t for t in CROSS_TARGETS.values() if t.folder(version) == folder)
        fmt = {".so": lief.ELF.Binary, ".dll": lief.PE.Binary, ".dylib": lief.MachO.Binary}[target.suffix]
        assert isinstance(binary, fmt), folder
        machine = str(binary.header.machine_type if target.suffix == ".so" else
                      binary.header.machine if target.suffix == ".dll" else binary.header.cpu_type).split(".")[-1]
        assert machine in arch[target.triple.split("-")[0]], (folder, machine)
