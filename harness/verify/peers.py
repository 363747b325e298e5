"""Peer master algorithms on the same FMUs and the same SSP file (verification section 2).

Three independent co-simulation masters run the ``active`` system (RoadInput + VehiclePlant +
LqgController) with the same FMU files and parameters as our master, and their samples are
compared with ours one by one:

* **OSP libcosim** (``libcosimpy``), fixed-step algorithm, on the ``.ssp`` that
  :func:`harness.ssp.export_ssp` writes (libcosim applies its parameter bindings);
* an **FMU container** built by fmu-manipulation-toolbox's ``fmucontainer`` from a JSON
  description (the three FMUs, the system's 15 links, the parameters as start values, the
  recorded variables as container outputs), run with ``fmpy.simulate_fmu``;
* **FMPy's SSP runner** ``fmpy.ssp.simulation.simulate_ssp`` on the same ``.ssp``.

Every peer runs in its own subprocess (a script written to the work folder; arguments in a
JSON file, results back as ``.npy``): a process that ran pythonfmu FMUs in both libcosim and
FMPy has crashed at exit, and unloading a pythonfmu library (FMPy's ``freeInstance`` calls
``freeLibrary``) corrupts the heap at interpreter exit. The FMPy scripts therefore set
``fmpy.fmi1._FMU.freeLibrary = lambda self: None`` before running. The container unloads
its embedded libraries itself; an exit status of 134 (SIGABRT) *after* the results were
written and fsynced would be tolerated and reported (it has not occurred).

The FMUs are built if needed and copied into the work folder first, so that every run of one
comparison uses the same bytes even if ``artifacts/fmus/`` is rebuilt meanwhile.

Public API
----------
``peer_scenario(road, stop_time, step)``          the scenario compared (ISO 8608 class C by default)
``snapshot_fmus(dest)`` / ``peer_system(scenario, fmu_dir)``   the FMUs and the system run
``run_ours(system, scenario, algorithm)``         our master, in this process
``run_libcosim(system, scenario, workdir)``       libcosim on the exported ``.ssp``
``build_container(system, path, step, ...)`` / ``run_container(fmu, scenario, workdir)``
``run_simulate_ssp(ssp, scenario, workdir, parameter_set=..., initial_exchange=...)``
``compare(ours, peer, shift)``                    per-variable max abs / relative difference
``libcosim_time_grid(step_ns, n)``                where libcosim's double times differ from ours
``max_abs_difference(ours, peer, shift)``         the same as a plain dict
``make_section(figures_dir, quick)``              runs everything, returns the markdown

Each ``run_*`` returns a :class:`PeerRun`: a structured array with ``time`` and one column
per recorded variable (``component.variable``), stamped as the tool stamps it, plus notes.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time as _time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from harness.errors import HarnessError
from harness.master import Master
from harness.observers import Recorder
from harness.scenario import Scenario, from_data
from harness.ssp import export_ssp
from harness.system import System

__all__ = [
    "EXACT_STEP",
    "RECORDED",
    "Comparison",
    "PeerRun",
    "PeerToolError",
    "VariableDifference",
    "bindings_of",
    "build_container",
    "compare",
    "container_description",
    "differing_bindings",
    "libcosim_time_grid",
    "make_section",
    "max_abs_difference",
    "peer_scenario",
    "peer_system",
    "run_container",
    "run_libcosim",
    "run_ours",
    "run_simulate_ssp",
    "snapshot_fmus",
]

RECORDED: tuple[str, ...] = (
    tuple(f"road.z0{i}" for i in range(1, 5))
    + tuple(f"plant.z{i}" for i in range(1, 8))
    + tuple(f"controller.u{i}" for i in range(1, 5))
)
"""What every peer records: road elevations, the 7 DOFs, the actuator forces."""

EXACT_STEP = 2.0 ** -9
"""1953125 ns = 0.001953125 s: a whole number of nanoseconds (libcosim's clock) *and* exact in
binary, so ``k*h``, ``k*h_ns/1e9``, a sum of ``h``'s and ``t_{k+1} - t_k`` are all the same double.
On this grid every tool passes the FMUs bit-identical times and step sizes."""

_FMU_NAMES = ("RoadInput", "VehiclePlant", "LqgController", "PassiveController")
_UNITS = {"z0": "m", "z1": "m", "z2": "m", "z3": "m", "z4": "m", "z5": "m", "z6": "rad", "z7": "rad", "u": "N"}
_TIMEOUT = 600.0
_ABORT_CODES = (134, -6)  # SIGABRT: heap corruption at exit after unloading a pythonfmu library


class PeerToolError(HarnessError, RuntimeError):
    """A peer tool failed (the tool, its exit status and the end of its stderr in the message)."""


# --------------------------------------------------------------------------------------
# What is run
# --------------------------------------------------------------------------------------


def peer_scenario(road: str = "iso8608", stop_time: float = 2.0, step: float = 1e-3,
                  algorithm: str = "jacobi") -> Scenario:
    """The scenario of the comparison.

    ``road="iso8608"``: ISO 8608 class C at 20 m/s, seed 1, left/right coherence 0.5 (the
    ``iso8608-C-20ms`` road). Its elevation at t = 0 is not zero, so a master that does not
    pass the road to the plant during initialization shows it. ``road="bump"``: only
    ``profile = "bump"`` differs from the FMU defaults (a 50 mm, 1 m cosine bump 10 m ahead at
    20 m/s). The controller samples every ``step`` (its ``sample_period``).

    Examples
    --------
    >>> peer_scenario(stop_time=0.5).run_settings().n_steps
    500
    """
    roads = {
        "iso8608": {"profile": "iso8608", "iso_class": "C", "speed": 20.0, "seed": 1, "coherence": 0.5},
        "bump": {"profile": "bump"},
    }
    if road not in roads:
        raise ValueError(f"road must be one of {sorted(roads)}, got {road!r}")
    data = {"description": f"peer comparison, {road} road", "controllers": ["lqg"], "stop_time": stop_time,
            "step": step, "output_interval": step, "algorithm": algorithm, "record": list(RECORDED),
            "road": roads[road], "controller": {"sample_period": step}}
    return from_data(data, f"peers-{road}", "<harness.verify.peers>")


def snapshot_fmus(dest: str | os.PathLike) -> Path:
    """Build the FMUs if needed (``build_fmu.build_all``) and copy them into ``dest``."""
    from harness.run import ensure_fmus

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    for path in ensure_fmus():
        if path.stem in _FMU_NAMES:
            shutil.copy2(path, dest / path.name)
    return dest


def peer_system(scenario: Scenario, fmu_dir: str | os.PathLike, controller: str = "lqg") -> System:
    """:func:`harness.run.system_for` with every component's FMU taken from ``fmu_dir``."""
    from harness.run import system_for

    system = system_for(scenario, controller)
    for comp in system.components:
        comp.fmu = Path(fmu_dir) / Path(comp.fmu).name
    return system


def differing_bindings(system: System) -> dict[str, tuple[Any, Any]]:
    """``component.parameter -> (bound value, FMU default)`` for bindings that change a default."""
    from fmpy import read_model_description

    caster = {"Real": float, "Integer": int, "String": str, "Boolean": lambda s: str(s).lower() in ("true", "1")}
    out = {}
    for comp in system.components:
        variables = {v.name: v for v in read_model_description(str(comp.fmu)).modelVariables}
        for name, value in comp.parameters.items():
            var = variables[name]
            default = caster[var.type](var.start)
            if default != value:
                out[f"{comp.name}.{name}"] = (value, default)
    return out


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PeerRun:
    """One run of one tool: ``data`` (``time`` + recorded columns, as the tool stamps them)."""

    tool: str
    data: np.ndarray
    wall_time: float
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class VariableDifference:
    """Largest difference of one variable; ``max_rel`` is ``max_abs / max|ours|`` over the run."""

    name: str
    max_abs: float
    max_rel: float
    scale: float
    first_row: int | None  # our row index of the first differing sample, None if identical


@dataclass(frozen=True)
class Comparison:
    """A peer run against ours after alignment: peer row ``i`` is our row ``i + shift``."""

    shift: int
    rows: int
    time_offset: float  # max |t_peer[i] - t_ours[i + shift]|
    variables: tuple[VariableDifference, ...]

    @property
    def max_rel(self) -> float:
        return max(v.max_rel for v in self.variables)

    @property
    def max_abs(self) -> dict[str, float]:
        return {v.name: v.max_abs for v in self.variables}

    @property
    def identical(self) -> bool:
        """Bit for bit: every aligned sample equal."""
        return all(v.max_abs == 0.0 for v in self.variables)

    def variable(self, name: str) -> VariableDifference:
        return next(v for v in self.variables if v.name == name)


def compare(ours: np.ndarray, peer: np.ndarray, shift: int = 0,
            variables: Sequence[str] | None = None) -> Comparison:
    """Compare peer row ``i`` with our row ``i + shift`` for ``i`` where both exist.

    ``shift = 0``: the peer stamps the values at ``t_k`` with ``t_k`` (libcosim, the
    container under ``simulate_fmu``). ``shift = 1``: the peer's row ``i`` holds the values
    after the step from ``t_i`` to ``t_{i+1}`` but is stamped ``t_i`` (``simulate_ssp``).

    Examples
    --------
    >>> a = np.array([(0.0, 1.0), (1.0, 2.0)], dtype=[("time", float), ("x", float)])
    >>> compare(a, a).identical
    True
    """
    names = [n for n in (variables or peer.dtype.names) if n != "time"]
    rows = min(len(peer), len(ours) - shift)
    if rows <= 0:
        raise ValueError(f"nothing to compare: {len(peer)} peer rows, {len(ours)} of ours, shift {shift}")
    p, o = peer[:rows], ours[shift:shift + rows]
    diffs = []
    for name in names:
        d = np.abs(p[name].astype(float) - o[name].astype(float))
        scale = float(np.max(np.abs(ours[name])))
        nonzero = np.flatnonzero(d)
        max_abs = float(d.max())
        diffs.append(VariableDifference(name, max_abs, max_abs / scale if scale > 0 else (0.0 if max_abs == 0 else math.inf),
                                        scale, int(nonzero[0]) + shift if len(nonzero) else None))
    offset = float(np.max(np.abs(p["time"] - o["time"])))
    return Comparison(shift, rows, offset, tuple(diffs))


def max_abs_difference(ours: np.ndarray, peer: np.ndarray, shift: int = 0) -> dict[str, float]:
    """Max absolute difference per variable after alignment (see :func:`compare`)."""
    return compare(ours, peer, shift).max_abs


def libcosim_time_grid(step_ns: int, n_steps: int, start_time: float = 0.0) -> dict[str, int]:
    """How libcosim's double times differ from ours (``t_k = start + k*h``) on one grid.

    libcosim (``cosim/time.hpp``) keeps time in integer nanoseconds and gives an FMU
    ``to_double_time_point(t_k) = k*h_ns / 1e9`` and ``to_double_duration(h, t_k) =
    t_{k+1} - t_k`` (the difference of the two doubles), while our master gives ``k*h`` and
    ``h``. Returns how many communication points and step sizes differ.
    """
    h = step_ns / 1e9
    k = np.arange(n_steps + 1)
    theirs = (k * step_ns) / 1e9
    ours = start_time + k * h
    steps = np.diff(theirs)
    return {"points": int(np.sum(theirs != ours)), "steps": int(np.sum(steps != h)), "n": n_steps,
            "max_point_error": float(np.max(np.abs(theirs - ours))),
            "max_step_error": float(np.max(np.abs(steps - h)))}


# --------------------------------------------------------------------------------------
# Subprocess plumbing
# --------------------------------------------------------------------------------------

_PRELUDE = textwrap.dedent("""
    import json, os, sys, time
    import numpy as np
    ARGS = json.load(open(sys.argv[1]))

    def save(arr, notes=()):
        with open(ARGS["out"], "wb") as f:
            np.save(f, arr)
            f.flush(); os.fsync(f.fileno())
        with open(ARGS["out"] + ".json", "w") as f:
            json.dump({"wall": time.perf_counter() - T0, "notes": list(notes)}, f)
            f.flush(); os.fsync(f.fileno())

    T0 = time.perf_counter()
""")

_FMPY_PATCH = textwrap.dedent("""
    # Unloading a pythonfmu library corrupts the heap at interpreter exit: keep it loaded.
    from fmpy.fmi1 import _FMU
    _FMU.freeLibrary = lambda self: None
""")

_LIBCOSIM_SCRIPT = _PRELUDE + textwrap.dedent("""
    from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_uint32
    from libcosimpy._internal import libcosimc, wrap_function
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    names, step, n = ARGS["variables"], ARGS["step_ns"], ARGS["n_steps"]
    execution = CosimExecution.from_ssp_file(ARGS["ssp"], step_size=step)
    index = {s.name.decode(): s.index for s in execution.slave_infos()}
    refs = {c: {v.name.decode(): v.reference for v in execution.slave_variables(i)} for c, i in index.items()}
    series = CosimObserver.create_time_series()
    execution.add_observer(series)
    for q in names:
        c, v = q.split(".")
        series.start_time_series(index[c], refs[c][v], CosimVariableType.REAL)
    if not execution.simulate_until(n * step):
        raise SystemExit("libcosim: simulate_until returned false")
    # libcosimpy 0.0.6's time_series_real_samples trims its result by counting step numbers
    # equal to 0, which also counts the genuine sample of step 0, so it loses the LAST
    # sample. Call the C function and use the count it returns.
    m = n + 8
    get = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples",
                        argtypes=[POINTER(CosimObserver), c_int, c_uint32, c_int64, c_size_t,
                                  c_double * m, c_int64 * m, c_int64 * m], restype=c_int64)
    columns, grid = {}, None
    for q in names:
        c, v = q.split(".")
        values, steps, times = (c_double * m)(), (c_int64 * m)(), (c_int64 * m)()
        count = get(series.ptr(), index[c], refs[c][v], 0, m, values, steps, times)
        if count < 0:
            raise SystemExit(f"libcosim: no samples of {q}")
        this = (list(times[:count]), list(steps[:count]))
        if grid is None:
            grid = this
        elif this != grid:
            raise SystemExit(f"libcosim: {q} is sampled on a different grid")
        columns[q] = values[:count]
    arr = np.zeros(len(grid[0]), dtype=[("time", "f8"), ("step", "i8"), ("time_ns", "i8")] + [(q, "f8") for q in names])
    arr["time_ns"], arr["step"] = grid
    arr["time"] = arr["time_ns"] / 1e9
    for q in names:
        arr[q] = columns[q]
    save(arr)
""")

_CONTAINER_SCRIPT = _PRELUDE + _FMPY_PATCH + textwrap.dedent("""
    import fmpy
    messages = []
    def logger(component, instance, status, category, message):
        messages.append(f"[{status}] {message.decode(errors='replace')}")
    result = fmpy.simulate_fmu(ARGS["fmu"], start_time=ARGS["start_time"], stop_time=ARGS["stop_time"],
                               output_interval=ARGS["step"], output=ARGS["variables"],
                               debug_logging=False, fmi_call_logger=None, logger=logger)
    save(result, messages)
""")

_SIMULATE_SSP_SCRIPT = _PRELUDE + _FMPY_PATCH + textwrap.dedent("""
    import fmpy.ssp.simulation as sim
    from fmpy.ssp.ssd import Parameter, ParameterSet

    notes, pset = [], None
    if ARGS["parameter_set"] is not None:
        # simulate_ssp's set_value knows Real, Integer, Enumeration and Boolean only; the road
        # profile is a String. This adds String (fmi2SetString) and delegates the rest.
        original_set_value = sim.set_value
        def set_value(component, name, value):
            variable = component.variables[name]
            if variable.type == "String":
                component.fmu.setString([variable.valueReference], [str(value)])
            else:
                original_set_value(component, name, value)
        sim.set_value = set_value
        pset = ParameterSet(parameters=[Parameter(name=k, value=v) for k, v in ARGS["parameter_set"].items()])
        notes.append("set_value extended to String")
    if ARGS["initial_exchange"]:
        # Not simulate_ssp's behaviour: before its first doStep, exchange the connected values
        # as our master (and libcosim) do during initialization, to show that this alone
        # explains the remaining difference.
        original_do_step = sim.do_step
        done = []
        def do_step(component, time, step_size):
            if not done:
                system = component.parent
                components, links = sim.find_components(system), sim.get_connections(system)
                for _ in range(2):
                    for c in components:
                        for con in c.connectors:
                            if con.kind == "input":
                                sim.set_value(c, con.name, con.value)
                        for con in c.connectors:
                            if con.kind == "output":
                                con.value = sim.get_value(c, con.name)
                    for a, b in links:
                        b.value = a.value
                done.append(True)
            original_do_step(component, time, step_size)
        sim.do_step = do_step
        notes.append("initial exchange emulated")
    result = sim.simulate_ssp(ARGS["ssp"], start_time=ARGS["start_time"], stop_time=ARGS["stop_time"],
                              step_size=ARGS["step"], parameter_set=pset)
    save(result[["time"] + ARGS["variables"]], notes)
""")


def _run_script(tool: str, script: str, args: dict, workdir: Path, timeout: float) -> PeerRun:
    workdir.mkdir(parents=True, exist_ok=True)
    tag = args.pop("tag")
    script_path = workdir / f"{tag}.py"
    script_path.write_text(script)
    out = workdir / f"{tag}.npy"
    for stale in (out, Path(f"{out}.json")):
        stale.unlink(missing_ok=True)
    args_path = workdir / f"{tag}.args.json"
    args_path.write_text(json.dumps({**args, "out": str(out)}))
    started = _time.perf_counter()
    try:
        proc = subprocess.run([sys.executable, str(script_path), str(args_path)], capture_output=True,
                              text=True, timeout=timeout, cwd=workdir)
    except subprocess.TimeoutExpired as exc:
        raise PeerToolError(f"{tool}: no result within {timeout:.0f} s ({script_path})") from exc
    wall = _time.perf_counter() - started
    meta = Path(f"{out}.json")
    written = out.is_file() and meta.is_file()
    notes = []
    if proc.returncode != 0:
        if not (written and proc.returncode in _ABORT_CODES):
            raise PeerToolError(f"{tool}: exit status {proc.returncode} ({script_path}):\n{proc.stderr[-3000:]}")
        notes.append(f"exit status {proc.returncode} after the results were written (tolerated)")
    if not written:
        raise PeerToolError(f"{tool}: exit status 0 but no results ({script_path}):\n{proc.stderr[-3000:]}")
    info = json.loads(meta.read_text())
    data = np.load(out)
    return PeerRun(tool, data, wall, tuple(info["notes"]) + tuple(notes))


def _workdir(workdir: str | os.PathLike | None) -> Path:
    return Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="fullcar_peers_"))


def _n_steps(scenario: Scenario) -> int:
    return scenario.run_settings().n_steps


# --------------------------------------------------------------------------------------
# The runs
# --------------------------------------------------------------------------------------


def run_ours(system: System, scenario: Scenario, algorithm: str | None = None,
             variables: Sequence[str] = RECORDED) -> PeerRun:
    """Our master, in this process (``algorithm`` overrides the scenario's)."""
    settings = scenario.run_settings()
    if algorithm is not None:
        settings = replace(settings, algorithm=algorithm)
    recorder = Recorder(list(variables), settings.step)
    started = _time.perf_counter()
    Master(system, settings, events=scenario.events, observers=[recorder]).run()
    return PeerRun(f"ours ({settings.algorithm})", recorder.result(), _time.perf_counter() - started)


def run_libcosim(system: System, scenario: Scenario, workdir: str | os.PathLike | None = None,
                 variables: Sequence[str] = RECORDED, timeout: float = _TIMEOUT) -> PeerRun:
    """libcosim's fixed-step algorithm on ``export_ssp(system)``, every step recorded.

    The step must be a whole number of nanoseconds. The result has ``time`` (libcosim's
    ``time_ns / 1e9``), ``step``, ``time_ns`` and the variables, from step 0 (the values after
    initialization) to the last step.
    """
    workdir = _workdir(workdir)
    step_ns = round(scenario.step * 1e9)
    if abs(step_ns - scenario.step * 1e9) > 1e-6:
        raise ValueError(f"libcosim needs a step of whole nanoseconds, got {scenario.step!r} s")
    if scenario.start_time != 0.0:
        raise ValueError("the libcosim run starts at t = 0")
    ssp = export_ssp(system, workdir / f"{system.name}.ssp")
    args = {"tag": f"libcosim_{system.name}_{step_ns}", "ssp": str(ssp), "step_ns": step_ns,
            "n_steps": _n_steps(scenario), "variables": list(variables)}
    return _run_script("libcosim", _LIBCOSIM_SCRIPT, args, workdir, timeout)


def _start_value(value: Any) -> Any:
    if isinstance(value, bool):
        return value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str) and " " in value:
        raise ValueError(f"fmucontainer splits start values at spaces; cannot pass the String {value!r}")
    return str(value)


def container_description(system: System, name: str, step: float, sequential: bool = False,
                          order: Sequence[str] | None = None,
                          variables: Sequence[str] = RECORDED) -> dict[str, Any]:
    """The fmucontainer JSON description of ``system``.

    FMUs in ``order`` (component names; default: the system's order), the system's
    connections as links, every parameter binding as a start value, ``variables`` exposed as
    container outputs named ``component.variable``; nothing automatic (``auto_*`` off).
    """
    file_of = {c.name: Path(c.fmu).name for c in system.components}
    if len(set(file_of.values())) != len(file_of):
        raise ValueError("each component needs its own FMU file in a container")
    names = list(order) if order is not None else [c.name for c in system.components]
    outputs = []
    for q in variables:
        comp, var = q.split(".")
        outputs.append([file_of[comp], var, q])
    return {
        "name": name, "step_size": step, "mt": False, "profiling": False, "sequential": sequential,
        "auto_link": False, "auto_input": False, "auto_output": False, "auto_parameter": False,
        "auto_local": False,
        "fmu": [file_of[n] for n in names],
        "link": [[file_of[c.source], c.source_variable, file_of[c.target], c.target_variable]
                 for c in system.connections],
        "output": outputs,
        "start": [[file_of[c.name], k, _start_value(v)] for c in system.components for k, v in c.parameters.items()],
    }


def build_container(system: System, path: str | os.PathLike, step: float, sequential: bool = False,
                    order: Sequence[str] | None = None, variables: Sequence[str] = RECORDED,
                    timeout: float = _TIMEOUT) -> Path:
    """Merge the system's FMUs into one FMU with ``fmucontainer`` (in a subprocess).

    The FMU files are copied next to the JSON description in ``path``'s folder, which is
    fmucontainer's ``-fmu-directory``. ``sequential=False`` is the container's default
    parallel mode; ``sequential=True`` steps the FMUs one after the other in ``order``.
    """
    path = Path(path)
    folder = path.parent
    folder.mkdir(parents=True, exist_ok=True)
    for comp in system.components:
        if Path(comp.fmu).resolve() != (folder / Path(comp.fmu).name).resolve():
            shutil.copy2(comp.fmu, folder / Path(comp.fmu).name)
    description = folder / f"{path.stem}.json"
    description.write_text(json.dumps(container_description(system, path.name, step, sequential, order, variables),
                                      indent=1))
    path.unlink(missing_ok=True)
    code = ("import sys; from fmu_manipulation_toolbox.cli.fmucontainer import fmucontainer; "
            "sys.argv[0] = 'fmucontainer'; fmucontainer()")
    proc = subprocess.run([sys.executable, "-c", code, "-container", description.name, "-fmu-directory", "."],
                          capture_output=True, text=True, timeout=timeout, cwd=folder)
    if proc.returncode != 0 or not path.is_file():
        raise PeerToolError(f"fmucontainer: exit status {proc.returncode}, {path.name} "
                            f"{'written' if path.is_file() else 'not written'}:\n{(proc.stdout + proc.stderr)[-3000:]}")
    return path


def run_container(container: str | os.PathLike, scenario: Scenario, workdir: str | os.PathLike | None = None,
                  variables: Sequence[str] = RECORDED, timeout: float = _TIMEOUT) -> PeerRun:
    """``fmpy.simulate_fmu`` on a container FMU, output every ``scenario.step``."""
    workdir = _workdir(workdir)
    args = {"tag": f"container_{Path(container).stem}", "fmu": str(container), "start_time": scenario.start_time,
            "stop_time": scenario.stop_time, "step": scenario.step, "variables": list(variables)}
    return _run_script("fmu container", _CONTAINER_SCRIPT, args, workdir, timeout)


def run_simulate_ssp(ssp: str | os.PathLike, scenario: Scenario, workdir: str | os.PathLike | None = None,
                     parameter_set: Mapping[str, Any] | None = None, initial_exchange: bool = False,
                     variables: Sequence[str] = RECORDED, timeout: float = _TIMEOUT) -> PeerRun:
    """``fmpy.ssp.simulation.simulate_ssp`` on ``ssp`` (which ignores the file's bindings).

    ``parameter_set``: ``{"component.parameter": value}`` passed as its ``parameter_set``
    argument (Strings supported by a small extension of its ``set_value``).
    ``initial_exchange=True`` adds an exchange of connected values before the first step
    (not FMPy's behaviour; used to prove what the difference is).
    """
    workdir = _workdir(workdir)
    tag = f"simulate_ssp_{Path(ssp).stem}_{'p' if parameter_set is not None else 'n'}{'i' if initial_exchange else ''}"
    args = {"tag": tag, "ssp": str(ssp), "start_time": scenario.start_time, "stop_time": scenario.stop_time,
            "step": scenario.step, "variables": list(variables),
            "parameter_set": dict(parameter_set) if parameter_set is not None else None,
            "initial_exchange": initial_exchange}
    return _run_script("simulate_ssp", _SIMULATE_SSP_SCRIPT, args, workdir, timeout)


def bindings_of(system: System) -> dict[str, Any]:
    """The system's parameter bindings as ``{"component.parameter": value}``."""
    return {f"{c.name}.{k}": v for c in system.components for k, v in c.parameters.items()}


# --------------------------------------------------------------------------------------
# The section
# --------------------------------------------------------------------------------------


@dataclass
class _Study:
    """Everything the section runs and shows."""

    scenario: Scenario
    exact: Scenario
    runs: dict[str, PeerRun] = field(default_factory=dict)
    comparisons: dict[str, Comparison] = field(default_factory=dict)
    facts: dict[str, Any] = field(default_factory=dict)


def _study(workdir: Path, quick: bool) -> _Study:
    stop = 0.5 if quick else 2.0
    scenario = peer_scenario("iso8608", stop_time=stop, step=1e-3)
    exact = peer_scenario("iso8608", stop_time=stop, step=EXACT_STEP)
    study = _Study(scenario, exact)
    fmu_dir = snapshot_fmus(workdir / "fmus")
    system = peer_system(scenario, fmu_dir)
    system_exact = peer_system(exact, fmu_dir)
    system_exact.name += "-exact"
    r, c = study.runs, study.comparisons

    r["ours J"] = run_ours(system, scenario, "jacobi")
    r["ours GS"] = run_ours(system, scenario, "gauss-seidel")
    r["ours J exact"] = run_ours(system_exact, exact, "jacobi")
    study.facts["gs_order"] = Master(system, scenario.run_settings()).order

    r["libcosim"] = run_libcosim(system, scenario, workdir / "libcosim")
    r["libcosim exact"] = run_libcosim(system_exact, exact, workdir / "libcosim")
    c["libcosim"] = compare(r["ours J"].data, r["libcosim"].data, 0, RECORDED)
    c["libcosim exact"] = compare(r["ours J exact"].data, r["libcosim exact"].data, 0, RECORDED)
    c["libcosim vs GS"] = compare(r["ours GS"].data, r["libcosim"].data, 0, RECORDED)
    study.facts["libcosim grid"] = libcosim_time_grid(round(scenario.step * 1e9), _n_steps(scenario))

    cdir = workdir / "container"
    parallel = build_container(system, cdir / "fullcar_parallel.fmu", scenario.step)
    r["container"] = run_container(parallel, scenario, cdir)
    c["container"] = compare(r["ours J"].data, r["container"].data, 0, RECORDED)
    c["container vs GS"] = compare(r["ours GS"].data, r["container"].data, 0, RECORDED)
    sequential = build_container(system, cdir / "fullcar_sequential.fmu", scenario.step, sequential=True,
                                 order=study.facts["gs_order"])
    r["container seq"] = run_container(sequential, scenario, cdir)
    c["container seq"] = compare(r["ours GS"].data, r["container seq"].data, 0, RECORDED)
    study.facts["container description"] = json.loads((cdir / "fullcar_parallel.json").read_text())

    sdir = workdir / "simulate_ssp"
    ssp = export_ssp(system, sdir / f"{system.name}.ssp")
    ssp_exact = export_ssp(system_exact, sdir / f"{system_exact.name}.ssp")
    study.facts["differing bindings"] = differing_bindings(system)
    r["ssp as is"] = run_simulate_ssp(ssp, scenario, sdir)
    r["ssp"] = run_simulate_ssp(ssp, scenario, sdir, parameter_set=bindings_of(system))
    r["ssp exact"] = run_simulate_ssp(ssp_exact, exact, sdir, parameter_set=bindings_of(system_exact))
    r["ssp exact init"] = run_simulate_ssp(ssp_exact, exact, sdir, parameter_set=bindings_of(system_exact),
                                           initial_exchange=True)
    c["ssp as is"] = compare(r["ours J"].data, r["ssp as is"].data, 1, RECORDED)
    c["ssp"] = compare(r["ours J"].data, r["ssp"].data, 1, RECORDED)
    c["ssp shift 0"] = compare(r["ours J"].data, r["ssp"].data, 0, RECORDED)
    c["ssp exact"] = compare(r["ours J exact"].data, r["ssp exact"].data, 1, RECORDED)
    c["ssp exact init"] = compare(r["ours J exact"].data, r["ssp exact init"].data, 1, RECORDED)
    k = np.arange(len(r["ssp"].data))
    study.facts["ssp drift"] = float(np.max(np.abs(r["ssp"].data["time"] - (scenario.start_time + k * scenario.step))))
    return study


# ---- markdown --------------------------------------------------------------------------


def _unit(name: str) -> str:
    var = name.split(".")[1]
    return _UNITS.get(var[:2], _UNITS.get(var[:1], ""))


def _e(x: float) -> str:
    if x == 0.0:
        return "0"
    if not math.isfinite(x):
        return str(x)
    return f"{x:.1e}"


def _table(columns: Sequence[tuple[str, Comparison, str]], step: float | Sequence[float]) -> str:
    """Per-variable rows; each column group: max abs, max rel (or first differing row)."""
    head = ["variable", "unit"]
    for title, _, kind in columns:
        head += [f"{title}: max abs", f"{title}: max rel"] if kind == "absrel" else [f"{title}: max abs"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in RECORDED:
        cells = [f"`{name}`", _unit(name)]
        for _, comp, kind in columns:
            v = comp.variable(name)
            cells += [_e(v.max_abs), _e(v.max_rel)] if kind == "absrel" else [_e(v.max_abs)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _section_text(study: _Study, figure: str, runtime: float) -> str:
    s, x, r, c, f = study.scenario, study.exact, study.runs, study.comparisons, study.facts
    n = _n_steps(s)
    nx = _n_steps(x)
    grid = f["libcosim grid"]
    order = " → ".join(f["gs_order"])
    lc, lcx = c["libcosim"], c["libcosim exact"]
    ct, cts = c["container"], c["container seq"]
    sp, spx, spi, spn = c["ssp"], c["ssp exact"], c["ssp exact init"], c["ssp as is"]
    worst = max(lc.variables, key=lambda v: v.max_rel)
    ssp_rows = len(r["ssp"].data)
    ssp_last = float(r["ssp"].data["time"][-1])
    differing = ", ".join(f"`{k}` = {v[0]!r} (default {v[1]!r})" for k, v in f["differing bindings"].items())
    first_ssp = min(v.first_row for v in spx.variables if v.first_row is not None)
    road_same = all(spx.variable(q).max_abs == 0.0 for q in RECORDED if q.startswith("road."))
    z5_end = abs(float(r["ssp exact"].data["plant.z5"][-1] - r["ours J exact"].data["plant.z5"][-1]))
    notes = sorted({note for run in r.values() for note in run.notes if "tolerated" in note})
    as_is_max = max(float(np.max(np.abs(r["ssp as is"].data[q]))) for q in RECORDED)
    extra = ssp_rows - n
    steps_text = (f"ran {ssp_rows} steps instead of {n} (the accumulated time before the last one, "
                  f"{ssp_last!r}, is below the stop time; that row holds values at ≈ {ssp_last + s.step:.4f} s)"
                  if extra > 0 else f"ran {ssp_rows} steps (last stamp {ssp_last!r})")

    def summary_row(peer: str, scheme: str, alignment: str, comp: Comparison, verdict: str) -> str:
        return f"| {peer} | {scheme} | {alignment} | {_e(comp.max_rel)} | {verdict} |"

    text = f"""
Three independent masters run the same three FMU files (copied once, so every run uses the same
bytes) with the same parameters, and their samples are compared with ours one by one. Scenario:
ISO 8608 class C road at 20 m/s (seed 1, left/right coherence 0.5), LQG controller, {s.stop_time:g} s
at h = 1 ms ({n} steps); its elevation at t = 0 is not zero (z01(0) = {float(r['ours J'].data['road.z01'][0]):.4f} m),
so a master that does not pass the road to the plant during initialization shows it. The
*exact-grid* runs repeat it at h = 2⁻⁹ s = 1 953 125 ns ({nx} steps; the controller samples at
the same period): a whole number of nanoseconds and exact in binary, so there `k·h`,
`k·h_ns/10⁹`, a running sum of h and `t_(k+1) − t_k` are the same double and every tool hands the
FMUs bit-identical times and step sizes. Relative differences are `max|peer − ours| / max|ours|`
over the run, per variable. Each peer runs in its own subprocess; the FMPy-based ones set
`fmpy.fmi1._FMU.freeLibrary = lambda self: None` first (unloading a pythonfmu library corrupts
the heap at interpreter exit). Code: `harness/verify/peers.py`; tests: `tests/verification/test_peers.py`.

| peer | its coupling scheme | alignment (peer row i ↔ our row) | max rel. difference (1 ms) | result |
|---|---|---|---|---|
{summary_row("OSP libcosim (libcosimpy 0.0.6), fixed step", "Jacobi, values exchanged during initialization", "i ↔ i (both from t = 0)", lc, "identical on the exact grid; rounding of the time at 1 ms")}
{summary_row("fmu-manipulation-toolbox 2.0 container, parallel mode, under `fmpy.simulate_fmu`", "Jacobi", "i ↔ i", ct, "bit-identical")}
{summary_row("same, `sequential` mode, FMUs in our order " + order, "Gauss-Seidel in the listed order", "i ↔ i (vs our Gauss-Seidel)", cts, "bit-identical")}
{summary_row("FMPy 0.3.32 `simulate_ssp` with the bindings passed as `parameter_set`", "Jacobi, no initialization exchange", "i ↔ i + 1 (stamped before the step)", sp, "explained: initialization + stamping + drifting time")}

![z5 from our master and each peer](figures/{figure})

### OSP libcosim

`CosimExecution.from_ssp_file(ssp, step_size=1 000 000 ns)` on the `.ssp` from
`harness.ssp.export_ssp(harness.run.system_for(scenario, "lqg"), path)`; a time-series observer
records every step. **Alignment:** libcosim's sample of step k is the value after the step to
`t_k = k·h` (its observer also stores step 0, the values after initialization), exactly as our
recorder's row k: {lc.rows} rows each, time stamps equal to within {_e(lc.time_offset)} s, no shift.
libcosim exchanges connected values during initialization as we do: the first rows
(t = 0 and after the first step, where the plant integrates the road's nonzero z0(0)) agree.

{_table([("1 ms", lc, "absrel"), ("exact grid", lcx, "abs")], s.step)}

**Why 1 ms is not bit-identical** ({worst.name}: {_e(worst.max_rel)} relative): libcosim keeps time in integer
nanoseconds and gives an FMU `t_k = k·10⁶ ns / 10⁹` and the step `t_(k+1) − t_k` as a difference of
doubles (`to_double_time_point`, `to_double_duration` in `cosim/time.hpp`); our master gives
`t_k = k·0.001` and `h = 0.001`. On this grid {grid['points']} of the {grid['n'] + 1} communication points
differ from ours in the last bit (≤ {_e(grid['max_point_error'])} s) and {grid['steps']} of the {grid['n']} step sizes differ
from 0.001 by up to {_e(grid['max_step_error'])} s (the spacing of doubles near t). The road FMU evaluates its profile
at `t + h` and the plant integrates over the step it is given, so the values differ at the 10⁻¹⁶
level and the closed loop carries that to ≤ {_e(lc.max_rel)}. On the exact grid the times agree and the runs
are **identical bit for bit** ({lcx.rows} rows, all {len(RECORDED)} variables), so nothing else differs: not
the order in which inputs are set, not the initialization. (For contrast, against our
Gauss-Seidel run libcosim differs by {_e(c['libcosim vs GS'].max_rel)}: it is a Jacobi master.)

Peer-tool quirk: libcosimpy's `time_series_real_samples` trims its result by counting step
numbers equal to 0, which also counts the genuine sample of step 0; called with `from_step=0` it
therefore returns steps 0 … n−1 and loses the **last** sample (not step 0). We call the C
function `cosim_observer_slave_get_real_samples` through libcosimpy's `wrap_function` and use the
count it returns. libcosim needs the step size from us: our `.ssp` has no
`DefaultExperiment/osp:Algorithm`.

### fmu-manipulation-toolbox container

`fmucontainer -container fullcar_parallel.json -fmu-directory .` with a JSON description: the
three FMUs, the system's {len(f['container description']['link'])} connections as `link`s, all
{len(f['container description']['start'])} parameter bindings as `start` values (the container sets
them on the embedded FMUs during its own initialization), the {len(RECORDED)} recorded variables as container `output`s named
`component.variable`, nothing automatic, `step_size` = h. The container is run with
`fmpy.simulate_fmu(output_interval=h)`. It hosts our pythonfmu FMUs without trouble: its C code
loads their libraries into the same (Python) process, where libpython is already loaded.
**Its scheme:** per internal step it sets all inputs, steps every FMU at
`t = start + n·time_step` with `time_step`, then reads all outputs (`-sequential` off: Jacobi), or,
with `-sequential`, each FMU in the configuration order takes the outputs just computed by
those before it (Gauss-Seidel). For the sequential container we list the FMUs in our master's
Gauss-Seidel order ({order}: the controller has no direct feedthrough, so it steps before the
plant; checked by hand on a bump road: with the order road → plant → controller the plant's z are
bit-identical too, but u comes out one step ahead, because the controller then measures the plant
already stepped to t_(k+1) and its u is stamped t_(k+1)). At initialization it propagates the links once in topological order (warning "Loop of
links through the embedded FMU ...: it is initialized without the values its inputs get from
the loop"); the values cut at the loop are the controller's u = 0 at t = 0, which is also what our
iteration converges to. **Alignment:** `simulate_fmu` stamps `t_k = start + k·h` after the step to
`t_k` and records t = 0: i ↔ i, {ct.rows} rows.

{_table([("parallel vs our Jacobi", ct, "abs"), ("sequential vs our Gauss-Seidel", cts, "abs"), ("parallel vs our Gauss-Seidel", c['container vs GS'], "absrel")], s.step)}

Both containers are **identical bit for bit** to the matching algorithm of ours at h = 1 ms: the
container passes the sub-FMUs its own `time_step` and a time computed from a step counter, the
same doubles as our master. The last column shows that the choice of scheme matters at the
percent level (one step of lag in the loop), far above the differences between tools. Cosmetic: the
container logs "Solver configure...." with status Error at instantiation although nothing
fails (it has no Model-Exchange FMU to solve for).

### FMPy's `simulate_ssp`

On the same exported `.ssp`. **It ignores the file's parameter bindings**: run as is, every
FMU keeps its defaults, here the road profile `zero`, and every recorded variable is
identically zero (max over all {len(RECORDED)} variables and {len(r['ssp as is'].data)} rows: {_e(as_is_max)}; ours reaches
|z5| = {_e(spn.variable('plant.z5').scale)} m).
The bindings that change an FMU default are {differing}, and the String `profile` cannot be
avoided (it is what selects a road at all). Its own `parameter_set` argument cannot set it
either: its `set_value` knows Real, Integer, Enumeration and Boolean and raises
`Exception("Unsupported type: String")`. So for the comparison we pass all bindings as
`parameter_set` (names `component.parameter`) and extend `set_value` by four lines that call
`fmi2SetString`; the rest is FMPy's own code. What remains, and why:

* **Stamping.** Its loop sets the inputs, steps every component, applies the connections and
  then appends the row with the time *before* the step: row i holds the values at `t_(i+1)`
  stamped `t_i`, and there is no row for t = 0 (the values after initialization). Aligned
  i ↔ i + 1; without the shift the difference is {_e(c['ssp shift 0'].max_rel)} (relative, worst variable).
* **Time.** `time += step_size` drifts: the stamps differ from `k·h` by up to {_e(f['ssp drift'])} s, the
  drifted time is what the FMUs get as `currentCommunicationPoint`, and `while time < stop_time`
  {steps_text}; we compare the {sp.rows} rows both have.
* **Initialization.** It connects nothing before the first step: all connectors start at 0.0 and
  `fmi2EnterInitializationMode`/`fmi2ExitInitializationMode` are called back to back, so in the
  first step the plant integrates with z01..z04 = 0 instead of the road's z0(0) ≠ 0. Everything
  else the first step uses is the same as ours (the plant starts at rest, so the controller's
  inputs and its u are 0 at t = 0 in both).

{_table([("1 ms", sp, "absrel"), ("exact grid", spx, "absrel"), ("exact grid + initial exchange", spi, "abs")], s.step)}

On the exact grid (no time drift; {len(r['ssp exact'].data)} rows, stamps `t_i` equal to ours) the road columns are
{'identical' if road_same else 'NOT identical'} and the first differing sample of the plant is row {first_ssp} of ours, i.e. the state
after the very first step; the difference then decays with the suspension's damping (|Δz5| = {_e(z5_end)} m at
the end). Adding an exchange of the connected values before the first step (two sweeps of set
inputs → get outputs → apply connections, as our master's initialization does) makes the run
**identical bit for bit** (last column): the missing initialization exchange, the stamping and the
drifting time explain the whole difference. At 1 ms the initialization difference dominates the
plant and the controller; the drifting time shows alone in the road columns
(≤ {_e(max(sp.variable(q).max_rel for q in RECORDED if q.startswith('road.')))} relative, growing with t).

{('Exit status notes: ' + '; '.join(notes)) if notes else 'Every peer subprocess exited with status 0 (none needed the tolerance for exit status 134).'}
Runtime of this section: {runtime:.0f} s (our runs {sum(v.wall_time for k, v in r.items() if k.startswith('ours')):.1f} s in
process; peer subprocesses {sum(v.wall_time for k, v in r.items() if not k.startswith('ours')):.1f} s, most of it process start-up and
FMU instantiation: each pythonfmu FMU imports numpy/scipy/control, and the controller designs its LQG).
"""
    return textwrap.dedent(text).strip()


def _figure(study: _Study, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    r = study.runs
    ours = r["ours J"].data
    fig = Figure(figsize=(8.0, 6.0), dpi=120, layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    top.plot(ours["time"], ours["plant.z5"] * 1e3, color="k", linewidth=2.4, label="ours (Jacobi)")
    # simulate_ssp: drawn at the time its values belong to (t_{i+1}), not its stamp
    ssp = r["ssp"].data
    ssp_time = ours["time"][1:1 + len(ssp)]
    peers = [("libcosim", r["libcosim"].data["time"], r["libcosim"].data, "C0", "--", study.comparisons["libcosim"]),
             ("fmucontainer (parallel)", r["container"].data["time"], r["container"].data, "C1", ":",
              study.comparisons["container"]),
             ("simulate_ssp (+ parameter_set)", ssp_time, ssp[:len(ssp_time)], "C3", "-.", study.comparisons["ssp"])]
    for label, t, data, color, style, _ in peers:
        top.plot(t, data["plant.z5"] * 1e3, color=color, linestyle=style, linewidth=1.2, label=label)
    as_is = r["ssp as is"].data
    top.plot(ours["time"][1:1 + len(as_is)], as_is["plant.z5"][:len(ours) - 1] * 1e3, color="0.6", linewidth=1.0,
             label="simulate_ssp as is (bindings ignored: road 'zero')")
    top.set_ylabel("body heave z5 [mm]")
    top.set_title(f"z5 on an ISO 8608 class C road, h = {study.scenario.step * 1e3:g} ms, LQG")
    top.legend(loc="best", fontsize=8)
    top.grid(True, alpha=0.3)
    for label, t, data, color, style, comp in peers:
        n = comp.rows
        o = ours["plant.z5"][comp.shift:comp.shift + n]
        d = np.abs(data["plant.z5"][:n] - o)
        tt = t[:n]
        if np.all(d == 0):
            bottom.plot([], [], color=color, linestyle=style, label=f"{label}: 0 at every sample")
            continue
        shown = np.where(d > 0, d, np.nan)  # equal samples leave gaps (log scale)
        bottom.semilogy(tt, shown, color=color, linestyle=style, linewidth=1.0,
                        label=f"{label}: max {d.max():.1e} m" + (", gaps: equal" if np.any(d == 0) else ""))
    bottom.set_yscale("log")
    bottom.set_ylabel("|peer − ours| [m]")
    bottom.set_xlabel("time [s]")
    bottom.legend(loc="center right", fontsize=8)
    bottom.grid(True, alpha=0.3, which="both")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    fig.clear()
    return path


def make_section(figures_dir: str | os.PathLike, quick: bool = False) -> str:
    """Run the three peer comparisons; write ``figures_dir/peers_z5.png``; return markdown.

    ``quick`` shortens the runs from 2 s to 0.5 s (same checks).
    """
    started = _time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fullcar_peers_") as tmp:
        study = _study(Path(tmp), quick)
        figure = _figure(study, Path(figures_dir) / "peers_z5.png")
        return _section_text(study, figure.name, _time.perf_counter() - started)
