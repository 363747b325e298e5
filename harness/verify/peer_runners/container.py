"""An fmu-manipulation-toolbox container FMU: built by ``fmucontainer``, run by ``fmpy.simulate_fmu``.

``python -m harness.verify.peer_runners.container build DESCRIPTION.json`` runs the toolbox's
``fmucontainer`` command on a JSON description in the current folder (which holds the FMUs:
``-fmu-directory .``); the container FMU is written next to it.

``python -m harness.verify.peer_runners.container REQUEST.json`` runs a container FMU.
Request: ``fmu``, ``start_time``, ``stop_time``, ``step`` (the output interval, one row per
communication point from t = start) and ``variables`` (None: every output). The FMU's log
messages come back as notes. The container is unpacked into the private FMU cache
(:func:`harness.archives.unpack`) and ``simulate_fmu`` runs that folder: unpacked under a
``TMPDIR`` whose path pythonfmu cannot take, the FMUs inside would crash the process.
"""
from __future__ import annotations

import sys
import time

from .protocol import RunnerResult, fmi2_phase_marks, keep_libraries_loaded, main


def build(description: str) -> int:
    """``fmucontainer -container DESCRIPTION -fmu-directory .``; its exit status."""
    from fmu_manipulation_toolbox.cli.fmucontainer import fmucontainer

    sys.argv = ["fmucontainer", "-container", description, "-fmu-directory", "."]
    result = fmucontainer()
    return result if isinstance(result, int) else 0


def run(request: dict) -> RunnerResult:
    """Run the request (see the module docstring); timings ``run_total``, ``run_phase`` (+ CPU)."""
    keep_libraries_loaded()
    import fmpy

    from harness.archives import unpack

    messages: list[str] = []

    def logger(component, instance, status, category, message):
        messages.append(f"[{status}] {message.decode(errors='replace')}")

    marks = fmi2_phase_marks()
    started = time.perf_counter()
    variables = request.get("variables")
    result = fmpy.simulate_fmu(str(unpack(request["fmu"], "fmu")), start_time=float(request.get("start_time", 0.0)),
                               stop_time=float(request["stop_time"]), output_interval=float(request["step"]),
                               output=list(variables) if variables else None, fmi_type="CoSimulation",
                               debug_logging=False, fmi_call_logger=None, logger=logger)
    total = time.perf_counter() - started
    timings = {"run_total": total, "run_phase": marks["terminate"] - marks["initialized"],
               "run_phase_cpu": marks["terminate_cpu"] - marks["initialized_cpu"], "steps": int(len(result)) - 1}
    return RunnerResult(result, timings, messages)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "build":
        raise SystemExit(build(sys.argv[2]))
    raise SystemExit(main(run))
