"""The request/result files of a peer runner, and the launcher of its child process.

A runner's ``run(request) -> RunnerResult`` does the work; :func:`main` is its command line
(``python -m harness.verify.peer_runners.<tool> REQUEST.json``): it reads the request, calls
``run`` and saves the result next to ``request["out"]``. :func:`launch` is the parent's side;
it gives the child a ``TMPDIR`` of its own at a path pythonfmu can take
(:mod:`harness.verify.tool_temp`), since libcosim and ``simulate_ssp`` unpack FMUs there;
:func:`main` makes sure of it when the runner was started some other way.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ... import paths
from ...cosim.fmi import keep_libraries_loaded  # noqa: F401 - the runners call it from here
from ..tool_temp import plain_process_temp, tool_env, tool_temp_dir

# The folder that holds the ``harness`` package: put on the child's PYTHONPATH so that
# ``python -m harness...`` works from a plain checkout too.
PACKAGE_ROOT = paths.import_root()


@dataclass
class RunnerResult:
    """What one tool run produced: the recording (or None), timings [s] and notes."""

    data: np.ndarray | None
    timings: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def fmi2_phase_marks() -> dict[str, float]:
    """Timestamps (wall and CPU) of FMPy's last ``exitInitializationMode`` and first ``terminate``.

    Filled in while the tool runs: ``initialized``, ``initialized_cpu``, ``terminate``,
    ``terminate_cpu``; the run phase is the time between the two.
    """
    from fmpy.fmi2 import FMU2Slave

    marks: dict[str, float] = {}
    exit_init, terminate = FMU2Slave.exitInitializationMode, FMU2Slave.terminate

    def timed_exit(self, *a, **k):
        r = exit_init(self, *a, **k)
        marks["initialized"] = time.perf_counter()
        marks["initialized_cpu"] = time.process_time()
        return r

    def timed_terminate(self, *a, **k):
        marks.setdefault("terminate", time.perf_counter())
        marks.setdefault("terminate_cpu", time.process_time())
        return terminate(self, *a, **k)

    FMU2Slave.exitInitializationMode = timed_exit
    FMU2Slave.terminate = timed_terminate
    return marks


def _fsynced(path: Path, write: Callable[[Any], None], mode: str) -> None:
    with open(path, mode) as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())


def save(result: RunnerResult, out: str | os.PathLike, wall: float) -> None:
    """``out`` (.npy, when there is a recording) and ``out.json`` (wall, timings, notes), fsynced."""
    if result.data is not None:
        _fsynced(Path(out), lambda f: np.save(f, result.data), "wb")
    meta = {"wall": wall, "timings": result.timings, "notes": list(result.notes)}
    _fsynced(Path(f"{out}.json"), lambda f: json.dump(meta, f), "w")


def main(run: Callable[[dict], RunnerResult], argv: list[str] | None = None) -> int:
    """Command line of a runner: ``REQUEST.json``; the request names its ``out`` file."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m harness.verify.peer_runners.<tool> REQUEST.json", file=sys.stderr)
        return 2
    started = time.perf_counter()
    request = json.loads(Path(argv[0]).read_text())
    with plain_process_temp():
        result = run(request)
    save(result, request["out"], time.perf_counter() - started)
    return 0


@dataclass
class Launched:
    """A finished child process: exit status, output, the parent's wall time, the result files."""

    returncode: int
    stdout: str
    stderr: str
    wall: float
    out: Path

    @property
    def written(self) -> bool:
        return self.out.with_name(self.out.name + ".json").is_file()

    def meta(self) -> dict:
        return json.loads(self.out.with_name(self.out.name + ".json").read_text())

    def data(self) -> np.ndarray | None:
        return np.load(self.out) if self.out.is_file() else None


def child_env() -> dict[str, str]:
    """This process's environment with the package root first on PYTHONPATH."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(PACKAGE_ROOT)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    return env


def launch(module: str, request: dict, request_path: Path, out: Path, timeout: float,
           cwd: Path) -> Launched:
    """Write ``request`` (plus ``out``) to ``request_path`` and run ``python -m <module>`` on it.

    The child runs with a fresh private ``TMPDIR`` (removed afterwards, also when the child
    crashed). Stale result files are removed first; ``subprocess.TimeoutExpired`` propagates.
    """
    for stale in (out, out.with_name(out.name + ".json")):
        stale.unlink(missing_ok=True)
    request_path.write_text(json.dumps({**request, "out": str(out)}))
    with tool_temp_dir(module.rsplit(".", 1)[-1] + "-") as temp:
        env = tool_env(temp, child_env())
        started = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", module, str(request_path)], capture_output=True, text=True,
                              timeout=timeout, cwd=cwd, env=env)
        wall = time.perf_counter() - started
    return Launched(proc.returncode, proc.stdout, proc.stderr, wall, out)
