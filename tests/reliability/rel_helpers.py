"""Shared helpers of the reliability campaign: subprocesses, reference runs, scenarios.

Anything that could crash the host (a pythonfmu bug, undefined behaviour in FMI, a call in a
state the FMU might not survive) runs in a child Python process through :func:`run_python`,
so a crash is an observed return code, not the end of pytest.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmu_helpers import open_fmu

ROOT = Path(__file__).resolve().parents[2]
TESTS = ROOT / "tests"
HERE = Path(__file__).resolve().parent

# What every child process needs on sys.path: the repository (harness, build_fmu), the
# physics package (fullcar), tests/ (fmu_helpers) and this folder (rel_helpers).
CHILD_PATH = os.pathsep.join(str(p) for p in (ROOT, ROOT / "fmu_src", TESTS, HERE))

# Prepended to every child script: keep FMU libraries loaded as the harness and
# tests/conftest.py do (unloading a pythonfmu library corrupts the heap at exit).
KEEP_LIBRARIES = "from harness.cosim.fmi import keep_libraries_loaded\nkeep_libraries_loaded()\n"


@dataclass(frozen=True)
class Child:
    """Outcome of a child process."""

    returncode: int | None  # None: killed after the timeout
    stdout: str
    stderr: str
    seconds: float

    @property
    def signal_name(self) -> str | None:
        """``SIGSEGV`` etc. when the child died of a signal."""
        if self.returncode is not None and self.returncode < 0:
            return signal.Signals(-self.returncode).name
        return None

    def describe(self) -> str:
        what = ("timed out" if self.returncode is None else
                f"died of {self.signal_name}" if self.signal_name else f"exited {self.returncode}")
        return (f"child {what} after {self.seconds:.1f} s\n--- stdout\n{self.stdout[-3000:]}"
                f"\n--- stderr\n{self.stderr[-3000:]}")


def child_env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = CHILD_PATH + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("MPLBACKEND", "Agg")
    env.update(extra)
    return env


# Appended to child scripts that are not about exit: leave without interpreter finalization, where
# pythonfmu 0.7 now and then corrupts the heap (measured on its own in test_heap_at_exit.py).
EXIT_NOW = "\nimport os as _os, sys as _sys\n_sys.stdout.flush(); _sys.stderr.flush(); _os._exit(0)\n"


def run_python(code: str, timeout: float = 60.0, keep_libraries: bool = True, args: tuple[str, ...] = (),
               cwd: Path | None = None, exit_now: bool = True) -> Child:
    """Run ``code`` in a fresh interpreter; a timeout kills it (returncode None).

    With ``exit_now`` the child ends with ``os._exit(0)`` once the code has run (not after an
    exception, which exits 1 as usual).
    """
    script = (KEEP_LIBRARIES if keep_libraries else "") + textwrap.dedent(code) + (EXIT_NOW if exit_now else "")
    return run_command([sys.executable, "-c", script, *args], timeout=timeout, cwd=cwd)


def run_command(cmd: list[str], timeout: float = 120.0, cwd: Path | None = None) -> Child:
    """Run a command with the children's environment; a timeout kills it (returncode None)."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=child_env(), cwd=cwd or ROOT)
    try:
        out, err = proc.communicate(timeout=timeout)
        code = proc.returncode
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        code = None
    return Child(code, out, err, time.perf_counter() - start)


def fullcar_command(*args: str) -> list[str]:
    """The ``fullcar`` console script, run by this interpreter (``python -m harness``)."""
    return [sys.executable, "-m", "harness", *args]


# ----------------------------------------------------------------------------------------
# Reference runs: what a pristine instance of each FMU produces. An abused instance (or the
# next instance after an abuse) must reproduce them bit for bit.
# ----------------------------------------------------------------------------------------

PLANT_INPUTS = {"z01": 0.01, "z02": 0.02, "z03": -0.01, "z04": 0.0, "u1": 100.0, "u2": 0.0, "u3": -50.0, "u4": 0.0}
PLANT_STATE = [f"z{i}" for i in range(1, 8)] + [f"v{i}" for i in range(1, 8)]
SENSORS = ("zr1", "zr2", "zr3", "zr4", "acc5", "v6", "v7")
SENSOR_VALUES = {"zr1": 0.003, "zr2": -0.002, "zr3": 0.001, "zr4": 0.0, "acc5": 0.5, "v6": 0.01, "v7": -0.02}
H = 1e-3


_UNZIPPED: dict[tuple, str] = {}


def open_once(path: Path, instance: str = "instance"):
    """:func:`fmu_helpers.open_fmu` on the FMU unpacked as the harness does it, looked up once per
    FMU file version.

    :func:`harness.archives.unpack` gives one folder per archive content, at a path pythonfmu
    can take whatever the temporary directory, so the process loads one copy of each pythonfmu
    library (with many copies the interpreter aborts at exit, "corrupted double-linked list",
    docs/reliability.md).
    """
    from harness.archives import unpack

    st = Path(path).stat()
    key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)
    if key not in _UNZIPPED or not Path(_UNZIPPED[key]).is_dir():
        _UNZIPPED[key] = str(unpack(path, "fmu"))
    return open_fmu(path, instance, unzipdir=_UNZIPPED[key])


def outputs_of(f) -> list[str]:
    return [v.name for v in f.md.modelVariables if v.causality == "output"]


def inputs_of(f) -> list[str]:
    return [v.name for v in f.md.modelVariables if v.causality == "input"]


def drive(f, steps: int = 20, t0: float = 0.0) -> np.ndarray:
    """Give ``f`` (initialized) its reference inputs and step it; rows of every output."""
    names = inputs_of(f)
    values = {n: PLANT_INPUTS.get(n, SENSOR_VALUES.get(n, 0.0)) for n in names}
    if values:
        f.set(**values)
    rows = []
    for k in range(steps):
        f.fmu.doStep(t0 + k * H, H)
        rows.append([float(x) for x in f.get(*outputs_of(f))])
    return np.array(rows)


def prepare(name: str, f) -> None:
    """Parameters of the reference run (a road that is not flat)."""
    if name == "RoadInput":
        f.set(profile="iso8608", iso_class="D", seed=3)


def reference_run(path: Path, name: str, instance: str = "reference") -> np.ndarray:
    """A fresh instance of ``path``: reference parameters, initialized, 20 steps."""
    f = open_once(path, instance)
    try:
        prepare(name, f)
        f.init()
        rows = drive(f)
        errors = [line for line in f.log if line.startswith("[ERROR]") or line.startswith("[FATAL]")]
        assert not errors, errors
        return rows
    finally:
        f.close()


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal bit for bit (NaN equal to NaN)."""
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def errors(f, since: int = 0) -> list[str]:
    """Log lines with status Error or Fatal, from index ``since``."""
    return [line for line in f.log[since:] if line.startswith(("[ERROR]", "[FATAL]"))]


def finite(values) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in values)


def write_scenario(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text))
    return path
