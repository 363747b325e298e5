"""Every native FMU's sources built with -Wall -Wextra -Werror -fsanitize=address,undefined into a
plain C host (sanitizer_host.c) that makes good and bad calls: no warning, no sanitizer report.

Source of truth: the compilers' sanitizers (AddressSanitizer, LeakSanitizer, UBSan).
"""
from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from native.build import SPECS, stage_sources
from native.variables import CHOICES

HERE = Path(__file__).resolve().parent
# settings that reach the interesting code: the FFT synthesis, semi-active clipping, the linear plant
SETTINGS = {
    "RoadInput": {"profile": "iso8608", "road_length": 200.0, "spatial_step": 0.05, "seed": 3, "coherence": 0.5},
    "SkyhookController": {"mode": "semi_active"},
    "VehiclePlant": {},
}


def _sanitizer_flags() -> list[str]:
    return ["-std=c99", "-g", "-O1", "-fno-omit-frame-pointer", "-fsanitize=address,undefined",
            "-fno-sanitize-recover=undefined", "-Wall", "-Wextra", "-Werror"]


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SPECS))
def test_sanitized_host_runs_clean(tmp_path, name):
    """Compiles warning-free and runs the good and bad calls without a sanitizer report."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no system C compiler with sanitizers")
    spec = SPECS[name]
    src = tmp_path / "src"
    c_files = stage_sources(spec, 2, src, token="{sanitizer-test}")
    shutil.copyfile(HERE / "sanitizer_host.c", src / "sanitizer_host.c")
    exe = tmp_path / "host"
    build = subprocess.run([cc, *_sanitizer_flags(), "-I.", "-o", str(exe), *c_files, "sanitizer_host.c", "-lm"],
                           cwd=src, capture_output=True, text=True)
    assert build.returncode == 0 and not build.stderr.strip(), build.stderr
    from native.build import variable_table

    vr = {v.name: v.vr for v in variable_table(spec)}
    args = []
    for key, value in SETTINGS.get(name, {}).items():
        value = CHOICES[key].index(value) + 1 if key in CHOICES else value
        args.append(f"{vr[key]}={value}")
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0", "UBSAN_OPTIONS": "print_stacktrace=1",
           "PATH": os.environ.get("PATH", "")}
    run = subprocess.run([str(exe), *args], capture_output=True, text=True, env=env, timeout=300)
    report = run.stdout + run.stderr
    assert run.returncode == 0, report[-4000:]
    assert "done" in run.stdout and "failures 0" in run.stdout, report[-4000:]
    for marker in ("runtime error", "AddressSanitizer", "LeakSanitizer"):
        assert marker not in report, report[-4000:]
