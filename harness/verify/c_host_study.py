"""Verification section 6 as data: the C host built, run in every setup, and compared with FMPy.

:func:`run_study` compiles ``host.c`` (plain and linked against libpython), shows what goes
wrong without the environment a C host needs, runs every :data:`CASES` entry in the C host
and in FMPy, and counts how often each way of ending the process fails. It returns a
:class:`CHostStudy`; :mod:`harness.verify.c_host_report` writes the section.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .c_host import (HOST_C, SENSORS, CHostError, HostRun, PLANT_OUTPUTS, ROAD_OUTPUTS, CONTROL_OUTPUTS, EMBED_C,
                     agreement, compile_embed, compile_host, libpython, python_env, run_fmpy, run_host, unzipped)

__all__ = ["CASES", "CHostStudy", "Case", "CaseResult", "compare_case", "exit_trials", "needed", "run_study"]

SCIPY_IMPORT = "import numpy, scipy.integrate"  # what the embedding program without FMI runs


@dataclass(frozen=True)
class Case:
    """One FMU run compared between the C host and FMPy."""

    label: str
    fmu: str
    outputs: tuple[str, ...]
    params: tuple[tuple[str, object], ...] = ()
    inputs: tuple[tuple[str, object], ...] = ()
    stop: float = 1.0
    step: float = 1e-3


CASES: tuple[Case, ...] = (
    Case("plant, road 0.01 m on all wheels", "VehiclePlant", tuple(PLANT_OUTPUTS) + ("Ft1",),
         params=(("m", 1600.0), ("linear", False)),
         inputs=tuple((f"z0{i}", 0.01) for i in range(1, 5)) + tuple((f"u{i}", 0.0) for i in range(1, 5))),
    Case("road, profile bump", "RoadInput", tuple(ROAD_OUTPUTS), params=(("profile", "bump"), ("seed", 3))),
    Case("LQG controller, zero inputs", "LqgController", tuple(CONTROL_OUTPUTS),
         inputs=tuple((s, 0.0) for s in SENSORS)),
    Case("LQG controller, constant sensors", "LqgController", tuple(CONTROL_OUTPUTS),
         inputs=(("zr1", 0.002), ("zr2", -0.001), ("zr3", 0.001), ("zr4", 0.0), ("acc5", 0.3),
                 ("v6", 0.01), ("v7", -0.02))),
    Case("passive controller, constant sensors", "PassiveController", tuple(CONTROL_OUTPUTS),
         inputs=(("zr1", 0.002), ("zr2", -0.001), ("zr3", 0.001), ("zr4", 0.0), ("acc5", 0.3),
                 ("v6", 0.01), ("v7", -0.02))),
)


@dataclass(frozen=True)
class CaseResult:
    """One case in the C host and in FMPy: the host run, the agreement, the FMPy wall time."""

    case: Case
    run: HostRun
    diff: float  # max |C host - FMPy| over every output
    same: int  # bit-identical samples
    total: int
    scale: float  # largest |value|
    time_diff: float
    fmpy_seconds: float


def compare_case(case: Case, host: Path, fmus: Mapping[str, Path], unzipped: Mapping[str, Path],
                 env: Mapping[str, str]) -> CaseResult:
    """Run ``case`` in the C host and in FMPy; the numbers for the section's table."""
    fmu, folder = fmus[case.fmu], unzipped[case.fmu]
    kw = dict(params=dict(case.params), inputs=dict(case.inputs), outputs=list(case.outputs),
              stop=case.stop, step=case.step)
    run = run_host(host, fmu, folder, env=env, **kw)
    if not run.ok:
        raise CHostError(f"C host failed on {case.label}: {run.describe()}")
    t0 = _time.perf_counter()
    times, ref = run_fmpy(fmu, folder, **kw)
    fmpy_seconds = _time.perf_counter() - t0
    diff, same, total, scale = agreement(run.values, ref)
    return CaseResult(case, run, diff, same, total, scale, float(np.max(np.abs(run.time - times))), fmpy_seconds)




def needed(binary: Path) -> list[str]:
    """The ``NEEDED`` entries of an ELF binary (empty without readelf)."""
    if shutil.which("readelf") is None:
        return []
    out = subprocess.run(["readelf", "-d", str(binary)], capture_output=True, text=True).stdout
    return [ln.split("[", 1)[1].rstrip("]") for ln in out.splitlines() if "(NEEDED)" in ln]


def exit_trials(host: Path, fmu: Path, folder: Path, env: Mapping[str, str], n: int,
                extra: Sequence[str]) -> tuple[int, list[int]]:
    """(nonzero exits, exit codes) of ``n`` short plant runs ended with ``extra``'s options."""
    codes = [run_host(host, fmu, folder, outputs=["z1"], stop=0.002, env=env, extra=extra).returncode
             for _ in range(n)]
    return sum(c != 0 for c in codes), codes


@dataclass
class CHostStudy:
    """Everything section 6 ran: the setups without the recipe, the cases, the exit trials."""

    work: Path  # the (removed) work folder, to strip from messages
    build_seconds: float
    env: dict[str, str]
    unzipped: dict[str, Path] = field(default_factory=dict)  # FMU name -> its folder in the FMU cache
    setups: dict[str, HostRun] = field(default_factory=dict)  # situation -> the short plant run
    needed_linked: list[str] = field(default_factory=list)
    needed_plain: list[str] = field(default_factory=list)
    results: list[CaseResult] = field(default_factory=list)
    trials: int = 0
    exits: dict[str, tuple[int, list[int]]] = field(default_factory=dict)  # "_exit", "exit", "dlclose"
    still_loaded: bool = False
    embed_atexit: int = 0  # nonzero exits of the FMI-free program finalizing from an exit handler
    embed_main: int = 0  # ... finalizing before main returns
    host_lines: int = 0
    embed_lines: int = 0
    ld_version: str = ""
    system_python: bool = False  # /usr/bin/python3 exists


def run_study(work: Path, fmus: Mapping[str, Path], quick: bool) -> CHostStudy:
    """Every run of the section, in ``work`` (the FMUs are copied there first)."""
    snap = work / "fmus"
    snap.mkdir()
    fmus = {name: Path(shutil.copy2(path, snap / path.name)) for name, path in fmus.items()}
    t_build = _time.perf_counter()
    host = compile_host(work)
    study = CHostStudy(work, _time.perf_counter() - t_build, python_env())
    env = study.env
    unpacked = study.unzipped = {name: unzipped(path) for name, path in fmus.items()}
    plant, plant_dir = fmus["VehiclePlant"], unpacked["VehiclePlant"]
    short = dict(outputs=["z1"], stop=0.002)
    s = study.setups

    # what goes wrong without the recipe
    s["bare"] = run_host(host, plant, plant_dir, env=python_env(preload=False), **short)
    linked_plain = compile_host(work, "host_as_needed", link_python="as-needed")
    linked = compile_host(work, "host_linked", link_python="no-as-needed")
    s["plain link"] = run_host(linked_plain, plant, plant_dir, env=python_env(preload=False), **short)
    s["linked"] = run_host(linked, plant, plant_dir, env=python_env(preload=False), **short)
    s["dlopen"] = run_host(host, plant, plant_dir, env=python_env(preload=False),
                           extra=["-P", str(libpython())], **short)
    s["wrong home"] = run_host(host, plant, plant_dir, env=dict(env, PYTHONHOME="/nonexistent-python-home"), **short)
    system_path = {k: v for k, v in env.items() if k not in ("PYTHONHOME", "PYTHONPATH")}
    system_path["PATH"] = "/usr/bin:/bin"
    s["system path"] = run_host(host, plant, plant_dir, env=system_path, **short)
    venv = work / "venv"
    if subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)],
                      capture_output=True, text=True).returncode == 0:
        in_venv = {k: v for k, v in env.items() if k not in ("PYTHONHOME", "PYTHONPATH")}
        in_venv["PATH"] = f"{venv / 'bin'}{os.pathsep}{os.environ.get('PATH', '')}"
        in_venv["VIRTUAL_ENV"] = str(venv)
        s["venv"] = run_host(host, plant, plant_dir, env=in_venv, **short)
        s["venv fixed"] = run_host(host, plant, plant_dir, env=dict(in_venv, PYTHONHOME=env["PYTHONHOME"],
                                                                    PYTHONPATH=env["PYTHONPATH"]), **short)
    study.needed_linked, study.needed_plain = needed(linked), needed(linked_plain)

    # agreement with FMPy
    study.results = [compare_case(case, host, fmus, unpacked, env) for case in CASES]

    # ending the process: _exit (default) against exit() with and without dlclose
    study.trials = trials = 4 if quick else 12
    study.exits["exit"] = exit_trials(host, plant, plant_dir, env, trials, ["-e"])
    study.exits["dlclose"] = exit_trials(host, plant, plant_dir, env, trials, ["-c", "-e"])
    study.exits["_exit"] = exit_trials(host, plant, plant_dir, env, trials, [])
    dlclose_run = run_host(host, plant, plant_dir, env=env, extra=["-c"], **short)
    study.still_loaded = "still loaded" in dlclose_run.stderr
    embed = compile_embed(work)
    embed_env = python_env(preload=False)

    def embed_trials(mode: str) -> int:
        return sum(subprocess.run([str(embed), mode, SCIPY_IMPORT], env=embed_env,
                                  capture_output=True).returncode != 0 for _ in range(trials))

    study.embed_atexit, study.embed_main = embed_trials("atexit"), embed_trials("main")
    study.host_lines = len(HOST_C.read_text().splitlines())
    study.embed_lines = len(EMBED_C.strip().splitlines())
    study.ld_version = str(sysconfig.get_config_var("LDVERSION"))
    study.system_python = Path("/usr/bin/python3").exists()
    return study
