"""The native binaries need no Python: no undefined Py* symbol, exactly the FMI functions exported,
and a plain C host runs them from an empty environment with the same results as FMPy.

Sources of truth: the FMI headers FMPy ships (the functions a binary must export), the dynamic
symbol tables (binutils nm, and LIEF where installed), and FMPy running the same binary.
"""
from __future__ import annotations

import math
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from native.build import SPECS, fmi_headers_dir, host_library_suffix, platform_folder
from native_helpers import OK, NativeInstance

HERE = Path(__file__).resolve().parent
_FAST = {(2, "VehiclePlant"), (3, "VehiclePlant")}
CASES = [(v, n) if (v, n) in _FAST else pytest.param(v, n, marks=pytest.mark.slow) for v in (2, 3) for n in SPECS]


def _standard_functions(version: int) -> set[str]:
    """Every function the FMI header declares for export."""
    header = (fmi_headers_dir() / f"fmi{version}Functions.h").read_text()
    return set(re.findall(rf"FMI{version}_Export\s+fmi{version}\w+TYPE\s+(fmi{version}\w+)\s*;", header))


def _binary(fmu: Path, version: int, tmp_path: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        name = f"binaries/{platform_folder(version)}/{fmu.stem}{host_library_suffix()}"
        target = tmp_path / f"{fmu.stem}{version}{host_library_suffix()}"
        target.write_bytes(z.read(name))
    return target


def _nm(binary: Path, *flags: str) -> list[str]:
    done = subprocess.run(["nm", "-D", *flags, str(binary)], capture_output=True, text=True, check=True)
    return [line.split()[-1] for line in done.stdout.splitlines() if line.strip()]


@pytest.mark.parametrize("version,name", CASES)
def test_exports_and_imports(native_fmus, tmp_path, version, name):
    """Exported: exactly the standard's FMI functions; undefined: C library only, no Py* symbol."""
    if shutil.which("nm") is None:
        pytest.skip("binutils nm is not installed")
    binary = _binary(native_fmus[version][name], version, tmp_path)
    exported = {s for s in _nm(binary, "--defined-only") if not s.startswith("_")}
    assert exported == _standard_functions(version)
    undefined = [s.split("@")[0] for s in _nm(binary, "--undefined-only")]
    assert not [s for s in undefined if s.lstrip("_").startswith("Py")]
    ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
    assert "libpython" not in ldd


@pytest.mark.parametrize("version", (2, 3))
def test_exports_seen_by_lief(native_fmus, tmp_path, version):
    """LIEF's reading of the binary agrees: the standard's functions exported, nothing from Python."""
    lief = pytest.importorskip("lief")
    binary = lief.parse(str(_binary(native_fmus[version]["VehiclePlant"], version, tmp_path)))
    exported = {f.name for f in binary.exported_functions if not f.name.startswith("_")}
    assert exported == _standard_functions(version)
    imported = {s.name for s in binary.imported_symbols}
    assert not [s for s in imported if s.lstrip("_").startswith("Py")]
    assert not [lib for lib in binary.libraries if "python" in lib]


@pytest.fixture(scope="module")
def c_host(tmp_path_factory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no system C compiler for the C host")
    exe = tmp_path_factory.mktemp("c_host") / "c_host"
    subprocess.run([cc, "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers_dir()}", "-o", str(exe),
                    str(HERE / "c_host.c"), "-ldl", "-lm"], check=True, capture_output=True)
    return exe


@pytest.mark.parametrize("version", (2, 3))
def test_plain_c_host_with_empty_environment(native_fmus, c_host, tmp_path, version):
    """The C host dlopen()s the plant's binary with no environment at all (no LD_PRELOAD,
    PYTHONHOME, PYTHONPATH), runs 500 steps, exits normally (no _exit), and prints the same
    numbers, bit for bit, as FMPy driving the same binary with the same inputs."""
    fmu = native_fmus[version]["VehiclePlant"]
    binary = _binary(fmu, version, tmp_path)
    ref = NativeInstance(fmu)
    inputs = ["z01", "z02", "z03", "z04", "u1", "u2", "u3", "u4"]
    outputs = ["z1", "z5", "z6", "z7", "acc5", "Ft1"]
    args = [f"in:{ref.vr(n)}" for n in inputs] + [f"out:{ref.vr(n)}" for n in outputs]
    run = subprocess.run([str(c_host), str(binary), str(version), ref.md.guid, "500", *args], env={},
                         capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert len(lines) == 500
    assert ref.init() == OK
    for k, line in enumerate(lines):
        ref.set_many(inputs, [0.01 * math.sin(7.0 * k * 1e-3 + ref.vr(n)) for n in inputs])
        assert ref.step(k * 1e-3, 1e-3) == OK
        host = [float(x) for x in line.split()[1:]]
        assert host == ref.get_many(outputs)[1], k
    assert any(abs(x) > 0 for x in host)
    ref.free()
