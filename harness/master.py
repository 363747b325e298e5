"""Co-simulation master for FMI 2.0 co-simulation FMUs, on FMPy's low-level API.

The master knows FMI, not vehicles: it takes a :class:`~harness.system.System`
(components and connections), :class:`RunSettings` and scenario :class:`Event` s, and
drives every FMU through the same lifecycle::

    validate system -> extract + load -> fmi2Instantiate -> set parameter start values
    -> fmi2SetupExperiment -> fmi2EnterInitializationMode -> exchange connected values
    until they settle -> fmi2ExitInitializationMode -> observers.start
    -> macro steps (events, set inputs, fmi2DoStep, get outputs, observers.step)
    -> fmi2Terminate -> fmi2FreeInstance -> observers.finish

Terminate and free happen on every path, also after an error; a cleanup error never
hides the error that caused it. SIGINT, SIGTERM and SIGHUP during a run stop it between
two macro steps through the same path (:class:`~harness.errors.RunInterrupted`, which
carries the signal number). FMUs are unpacked, once per content, into the private cache
of :mod:`harness.archives` (a per-user folder, not one per run in the temporary directory),
after their archives pass its size and name checks. Exceptions, as FMI 2.0 demands: after fmi2Error an
instance is freed without fmi2Terminate, and after fmi2Fatal no function is called on
any instance of that FMU again (they are abandoned, their library stays loaded).

Time is ``t_k = start_time + k * step`` from the integer step counter ``k``, so the
communication points never drift. A component with ``step_multiple = N`` steps only
when ``k % N == 0``, with step size ``N * step`` (shortened so it never passes the stop
time); its outputs are held in between and nothing is called on it.

Gauss-Seidel order
------------------
Unless ``RunSettings.order`` gives it explicitly:

1. Components are nodes and each connection an edge source -> target. Strongly connected
   components (cycles) are sorted topologically, sources before targets; ties keep the
   order of ``System.components``.
2. Inside a cycle, the components with no direct feedthrough within the cycle step first:
   none of their outputs that feed the cycle depends on one of their inputs fed by it
   (per ``ModelStructure/Outputs/Unknown/@dependencies``; a missing ``dependencies``
   attribute means "depends on every input"). The remaining members are ordered by the
   same rule, recursively; if none qualifies, the system's component order breaks the tie.

A cycle in which every link passes through direct feedthrough (``a.y -> b.u``, ``b.u``
feeds ``b.y``, ``b.y -> a.u``, ``a.u`` feeds ``a.y``) is an algebraic loop; it raises
:class:`~harness.errors.AlgebraicLoopError` at setup, in both algorithms.

What observers (the recorder) see after a macro step to ``t_{k+1}``
------------------------------------------------------------------
* **Gauss-Seidel**: every stepped component's outputs at ``t_{k+1}``, with inputs up to
  date: after all components stepped, a component whose input came from a component that
  stepped after it has its inputs set again (and its outputs re-read) when that input
  feeds through to an observed output or is itself observed. So a direct-feedthrough
  output is consistent with the recorded values it depends on (``y_gain(t_k) = K*f(t_k)``).
* **Jacobi**: outputs as they are after every component stepped from inputs set at
  ``t_k``; a direct-feedthrough output reflects the inputs of ``t_k``
  (``y_gain(t_k) = K*f(t_{k-1})``) and a connected input lags its source by one step.
* At ``t_0`` (``observers.start``): the values after initialization. Events at ``t_0``
  are applied after that sample, before the first step.

Example
-------
>>> from harness.master import Master, RunSettings          # doctest: +SKIP
>>> result = Master(system, RunSettings(stop_time=1.0, step=1e-3),
...                 observers=[Recorder(["plant.z5"])]).run()  # doctest: +SKIP
>>> result.data["plant.z5"]                                    # doctest: +SKIP
"""
from __future__ import annotations

import ctypes
import heapq
import itertools
import logging
import math
import os
import signal
import threading
import time as _time
import zipfile
from collections import deque
from xml.etree import ElementTree
from ctypes import POINTER, byref, c_double, c_int, c_uint
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Sequence, Union

import fmpy
import numpy as np
from fmpy import calloc, free
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.model_description import ModelDescription, ValidationError, read_model_description

from .archives import check_archive, unpack
from .errors import (AlgebraicLoopError, ArchiveError, CacheError, FmuError, InitializationError, RunInterrupted,
                     ScenarioError, SystemStructureError)
from .system import Component, Connection, System

if TYPE_CHECKING:
    from .observers import Observer

__all__ = [
    "Event",
    "Master",
    "RunInfo",
    "RunResult",
    "RunSettings",
    "RunSummary",
    "ValueReader",
    "VariableInfo",
    "gauss_seidel_order",
    "find_algebraic_loop",
    "load_model_description",
    "simulate",
    "validate_system",
]

_log = logging.getLogger("harness.master")

GAUSS_SEIDEL = "gauss-seidel"
JACOBI = "jacobi"
_GRID_RTOL = 1e-9

EventValue = Union[float, int, bool, str]

# --------------------------------------------------------------------------------------
# Settings, events, results
# --------------------------------------------------------------------------------------


def _grid_count(length: float, step: float, what: str) -> int:
    """``length / step`` as an integer, or ScenarioError when it is not one (1e-9 relative)."""
    n = round(length / step)
    if n < 0 or abs(n * step - length) > _GRID_RTOL * max(abs(length), step):
        raise ScenarioError(f"{what} = {length!r} is not an integer multiple of step = {step!r}")
    return int(n)


@dataclass(frozen=True, kw_only=True)
class RunSettings:
    """Settings of one co-simulation run.

    Parameters
    ----------
    start_time, stop_time : float
        Simulated interval; ``stop_time - start_time`` must be an integer multiple of ``step``.
    step : float
        Base communication step ``h`` (> 0).
    algorithm : {"gauss-seidel", "jacobi"}
        Coupling scheme (see the module docstring).
    output_interval : float, optional
        Default recorder interval, an integer multiple of ``step``; defaults to ``step``.
    order : sequence of str, optional
        Explicit Gauss-Seidel order of all components; overrides the derived order.
    init_tolerance : float
        Initialization exchange stops when no connected value changes by more than
        ``init_tolerance * (1 + |value|)`` in one sweep.
    init_max_iterations : int
        Sweeps allowed before :class:`~harness.errors.InitializationError`.
    logging_on : bool
        ``loggingOn`` passed to ``fmi2Instantiate``.

    Raises
    ------
    ScenarioError
        A value is out of range; the message names it.

    Examples
    --------
    >>> RunSettings(stop_time=1.0, step=0.25).n_steps
    4
    """

    start_time: float = 0.0
    stop_time: float
    step: float
    algorithm: str = GAUSS_SEIDEL
    output_interval: float | None = None
    order: Sequence[str] | None = None
    init_tolerance: float = 1e-10
    init_max_iterations: int = 50
    logging_on: bool = True

    def __post_init__(self) -> None:
        for name in ("start_time", "stop_time", "step"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ScenarioError(f"{name} must be a finite number, got {value!r}")
        if self.step <= 0:
            raise ScenarioError(f"step must be > 0, got {self.step!r}")
        if self.stop_time <= self.start_time:
            raise ScenarioError(
                f"stop_time = {self.stop_time!r} must be greater than start_time = {self.start_time!r}"
            )
        if self.algorithm not in (GAUSS_SEIDEL, JACOBI):
            raise ScenarioError(f"algorithm must be {GAUSS_SEIDEL!r} or {JACOBI!r}, got {self.algorithm!r}")
        _grid_count(self.stop_time - self.start_time, self.step, "stop_time - start_time")
        if self.output_interval is not None:
            if not self.output_interval > 0:
                raise ScenarioError(f"output_interval must be > 0, got {self.output_interval!r}")
            if _grid_count(self.output_interval, self.step, "output_interval") < 1:
                raise ScenarioError(f"output_interval = {self.output_interval!r} is shorter than step")
        if not self.init_tolerance > 0:
            raise ScenarioError(f"init_tolerance must be > 0, got {self.init_tolerance!r}")
        if isinstance(self.init_max_iterations, bool) or not isinstance(self.init_max_iterations, int) \
                or self.init_max_iterations < 1:
            raise ScenarioError(f"init_max_iterations must be an integer >= 1, got {self.init_max_iterations!r}")
        if self.order is not None:
            object.__setattr__(self, "order", tuple(self.order))

    @property
    def n_steps(self) -> int:
        """Number of base steps from start to stop time."""
        return _grid_count(self.stop_time - self.start_time, self.step, "stop_time - start_time")

    @property
    def interval(self) -> float:
        """The output interval, ``step`` when not given."""
        return self.step if self.output_interval is None else self.output_interval


@dataclass(frozen=True)
class Event:
    """Set ``component.variable`` to ``value`` before the step that starts at ``time``.

    Allowed on tunable parameters and on inputs that no connection drives; ``time`` must
    be on the step grid inside ``[start_time, stop_time)``.
    """

    time: float
    component: str
    variable: str
    value: EventValue


@dataclass(frozen=True)
class RunSummary:
    """What a run did.

    Attributes
    ----------
    status : {"completed", "failed", "interrupted"}
    steps_taken : int
        Macro steps completed.
    n_steps : int
        Macro steps planned.
    end_time : float
        Simulation time reached, ``start_time + steps_taken * step``.
    wall_time : float
        Seconds from instantiation to the end of cleanup.
    error : str or None
        The message of the exception that ended the run.
    """

    status: str
    steps_taken: int
    n_steps: int
    end_time: float
    wall_time: float
    error: str | None = None


@dataclass(frozen=True)
class RunResult:
    """Summary and the results of every :class:`~harness.observers.Recorder` observer, in order."""

    summary: RunSummary
    recordings: tuple[np.ndarray, ...] = ()

    @property
    def data(self) -> np.ndarray:
        """The only recording (``ValueError`` if there is not exactly one)."""
        if len(self.recordings) != 1:
            raise ValueError(f"the run has {len(self.recordings)} recordings, not one")
        return self.recordings[0]


# --------------------------------------------------------------------------------------
# FMU files: model descriptions and extraction, cached by path + mtime
# --------------------------------------------------------------------------------------

_cache_lock = threading.Lock()
_model_descriptions: dict[tuple, ModelDescription] = {}
_extracted: dict[tuple, str] = {}


def _file_key(path: Path) -> tuple:
    st = path.stat()
    return (str(path.resolve()), st.st_mtime_ns, st.st_size)


def load_model_description(path: str | os.PathLike) -> ModelDescription:
    """The FMU's model description, read once per file version (path + mtime + size).

    The archive is checked against :data:`harness.archives.DEFAULT_LIMITS` first, so a
    compressed bomb is refused (:class:`~harness.errors.ArchiveError`) before anything in it
    is decompressed.
    """
    key = _file_key(Path(path))
    with _cache_lock:
        md = _model_descriptions.get(key)
        if md is None:
            check_archive(path)
            md = read_model_description(str(path))
            _model_descriptions[key] = md
        return md


def _extract(path: Path) -> str:
    """The FMU unpacked into the private cache (:func:`harness.archives.unpack`), once per file version.

    The cache is content-addressed and checked against the archive before use; it lives
    outside the temporary directory when it can and persists between runs, so a run that
    ends (or is ended by a signal) leaves no unpacked copy behind in the temporary directory.
    """
    key = _file_key(path)
    with _cache_lock:
        unzipdir = _extracted.get(key)
        if unzipdir is None or not os.path.isdir(unzipdir):
            unzipdir = str(unpack(path, "fmu"))
            _extracted[key] = unzipdir
        return unzipdir


# --------------------------------------------------------------------------------------
# Variables and per-FMU structure
# --------------------------------------------------------------------------------------

# How a type is exchanged: the group shares get/set functions and buffer dtype.
_GROUP_OF_TYPE = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}
_GROUPS = ("Real", "Integer", "Boolean")
_CTYPE = {"Real": c_double, "Integer": c_int, "Boolean": c_int}
_NP_DTYPE = {"Real": np.float64, "Integer": np.int32, "Boolean": np.int32}
_STATUS_LABEL = ("ok", "warning", "discard", "error", "fatal", "pending")


@dataclass(frozen=True)
class VariableInfo:
    """One FMU variable of a component, as the model description declares it."""

    component: str
    name: str
    type: str
    causality: str
    variability: str
    value_reference: int
    unit: str | None = None  # of the variable, or of its declared type; None: not declared

    @property
    def qualified(self) -> str:
        """``component.variable``."""
        return f"{self.component}.{self.name}"

    @property
    def group(self) -> str | None:
        """Real, Integer or Boolean: how the value is exchanged (None for String)."""
        return _GROUP_OF_TYPE.get(self.type)


_SI_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _unit_of(variable) -> str | None:
    """The unit FMI 2.0 gives ``variable``: its own ``unit``, else its declared type's."""
    unit = getattr(variable, "unit", None)
    if unit is None and variable.declaredType is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or None


class _ComponentModel:
    """A component with its model description: variables, dependencies, parameter values."""

    def __init__(self, component: Component, md: ModelDescription) -> None:
        self.component = component
        self.name = component.name
        self.path = Path(component.fmu)
        self.md = md
        self.multiple = component.step_multiple
        self.variables: dict[str, VariableInfo] = {
            v.name: VariableInfo(component.name, v.name, v.type, v.causality or "local",
                                 v.variability or "continuous", v.valueReference, _unit_of(v))
            for v in md.modelVariables
        }
        # unit name -> its SI definition (exponents, factor, offset), for units that give one
        self.base_units: dict[str, tuple] = {}
        for u in md.unitDefinitions:
            b = u.baseUnit
            if b is not None:
                self.base_units[u.name] = (tuple(getattr(b, k) for k in _SI_BASE), b.factor, b.offset)
        inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        # FMI 2.0: an output without a dependencies attribute depends on every input.
        # Only inputs matter for feedthrough; dependencies on states are dropped.
        self.dependencies: dict[str, frozenset[str]] = {}
        for unknown in md.outputs:
            deps = unknown.dependencies
            names = inputs if deps is None else [d.name for d in deps if d.causality == "input"]
            self.dependencies[unknown.variable.name] = frozenset(names)
        for v in md.modelVariables:
            if v.causality == "output" and v.name not in self.dependencies:
                self.dependencies[v.name] = frozenset(inputs)
        self.parameter_values: dict[str, Any] = {}

    def depends(self, output: str, input_: str) -> bool:
        """Whether ``output`` depends directly on ``input_``."""
        return input_ in self.dependencies.get(output, ())


_INT32 = (-(2**31), 2**31 - 1)


def _coerce(value: Any, type_: str) -> Any:
    """``value`` as the Python value FMI type ``type_`` takes; ValueError if it does not fit.

    What reaches an FMU through ctypes must fit its C type exactly, or ctypes changes it without
    a word: an Integer (and an Enumeration) must be in int32 range (``4294967301`` would arrive
    as ``5``), a Boolean is ``True``/``False`` or the integers 0 and 1, a Real is finite (an FMU
    input or parameter that is NaN or infinite has no meaning), a String holds no NUL (C would
    cut it there) and is valid UTF-8.
    """
    if type_ == "Real":
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise ValueError(f"expected a Real (number), got {value!r}")
        try:
            number = float(value)
        except OverflowError:
            raise ValueError(f"the Real {value!r} is beyond the range of a double") from None
        if not math.isfinite(number):
            raise ValueError(f"expected a finite Real, got {value!r}")
        return number
    if type_ in ("Integer", "Enumeration"):
        if isinstance(value, (bool, np.bool_)):
            raise ValueError(f"expected an Integer, got {value!r}")
        if isinstance(value, (int, np.integer)):
            number = int(value)
        elif isinstance(value, (float, np.floating)) and float(value).is_integer():
            number = int(value)
        else:
            raise ValueError(f"expected an Integer, got {value!r}")
        if not _INT32[0] <= number <= _INT32[1]:
            raise ValueError(f"the {type_} value {number} is outside the 32-bit range "
                             f"[{_INT32[0]}, {_INT32[1]}] of FMI 2.0")
        return number
    if type_ == "Boolean":
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        if isinstance(value, (int, np.integer)) and value in (0, 1):
            return bool(value)
        raise ValueError(f"expected a Boolean (true, false, 0 or 1), got {value!r}")
    if type_ == "String":
        if not isinstance(value, str):
            raise ValueError(f"expected a String, got {value!r}")
        if "\x00" in value:
            raise ValueError(f"the String {value!r} holds a NUL character, where C would cut it")
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            raise ValueError(f"the String {value!r} is not valid Unicode (it cannot be UTF-8)") from None
        return value
    raise ValueError(f"variables of type {type_} are not supported")


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


def _fmi_version(xml) -> str | None:
    """The root's fmiVersion, read before FMPy validates against the schema of that version."""
    try:
        for _, element in ElementTree.iterparse(xml, events=("start",)):
            return element.get("fmiVersion")
    except ElementTree.ParseError:
        return None
    return None


def _check_fmu_file(comp: Component) -> tuple[ModelDescription | None, list[str]]:
    where = f"component {comp.name!r}"
    path = Path(comp.fmu)
    if not path.is_file():
        return None, [f"{where}: FMU file {str(path)!r} does not exist"]
    if not zipfile.is_zipfile(path):
        return None, [f"{where}: {str(path)!r} is not an FMU (not a zip archive)"]
    try:
        # sizes and names from the zip's directory only: a bomb is refused undecompressed
        names = {info.filename for info in check_archive(path)}
    except ArchiveError as exc:
        return None, [f"{where}: {exc}"]
    if "modelDescription.xml" not in names:
        return None, [f"{where}: {str(path)!r} has no modelDescription.xml"]
    try:
        unzipdir = _extract(path)  # checks every member's CRC as it unpacks
    except ArchiveError as exc:
        return None, [f"{where}: {exc}"]
    with open(Path(unzipdir, "modelDescription.xml"), "rb") as xml:
        version = _fmi_version(xml)
    if version is None:
        return None, [f"{where}: the modelDescription.xml of {str(path)!r} is not XML with an fmiVersion"]
    if version != "2.0":
        return None, [f"{where}: {str(path)!r} is FMI {version}, the master supports FMI 2.0 only"]
    try:
        md = load_model_description(path)
    except ValidationError as exc:
        return None, [f"{where}: invalid modelDescription.xml in {str(path)!r}: " + "; ".join(exc.problems)]
    except Exception as exc:  # lxml and FMPy raise plain exceptions on unreadable XML
        return None, [f"{where}: cannot read modelDescription.xml of {str(path)!r}: {exc}"]
    if md.coSimulation is None:
        return None, [f"{where}: {str(path)!r} does not support co-simulation (model exchange only)"]
    binary = f"binaries/{fmpy.platform}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if binary not in names:
        return None, [f"{where}: {str(path)!r} has no binary {binary!r} for this platform"]
    return md, []


def _check_parameters(model: _ComponentModel) -> list[str]:
    problems = []
    for name, value in model.component.parameters.items():
        where = f"component {model.name!r}, parameter {name!r}"
        var = model.variables.get(name)
        if var is None:
            problems.append(f"{where}: the FMU has no variable {name!r}")
            continue
        if var.causality not in ("parameter", "input") or var.variability == "constant":
            problems.append(f"{where}: cannot set a start value on a {var.variability} {var.causality}")
            continue
        try:
            model.parameter_values[name] = _coerce(value, var.type)
        except ValueError as exc:
            problems.append(f"{where}: {exc}")
    return problems


def _check_connection(con: Connection, models: dict[str, _ComponentModel], names: set[str]) -> list[str]:
    problems = []
    ends = (("source", con.source, con.source_variable, "output"),
            ("target", con.target, con.target_variable, "input"))
    found = []
    for role, comp, var_name, causality in ends:
        if comp not in names:
            problems.append(f"connection {con}: {role} component {comp!r} is not in the system")
            continue
        model = models.get(comp)
        if model is None:  # its FMU file is already reported
            continue
        var = model.variables.get(var_name)
        if var is None:
            problems.append(f"connection {con}: component {comp!r} has no variable {var_name!r}")
        elif var.causality != causality:
            problems.append(f"connection {con}: {comp}.{var_name} is a {var.causality}, "
                            f"a connection {role} must be an {causality}")
        else:
            found.append(var)
    if len(found) == 2:
        src, tgt = found
        if src.type != tgt.type:
            problems.append(f"connection {con}: type mismatch, {src.qualified} is {src.type} "
                            f"but {tgt.qualified} is {tgt.type}")
        elif src.group is None:
            problems.append(f"connection {con}: {src.type} connections are not supported")
        elif not _same_unit(src, models[con.source], tgt, models[con.target]):
            problems.append(f"connection {con}: unit mismatch, {src.qualified} is in {src.unit!r} "
                            f"but {tgt.qualified} is in {tgt.unit!r} (the master does not convert units)")
    return problems


def _same_unit(a: VariableInfo, model_a: _ComponentModel, b: VariableInfo, model_b: _ComponentModel) -> bool:
    """Whether a value in ``a``'s unit means the same in ``b``'s (a missing unit matches any).

    Two unit names are the same unit when they are equal, or when both FMUs define them with
    the same SI base unit, factor and offset (``N`` and ``kg.m/s2``).
    """
    if a.unit is None or b.unit is None or a.unit == b.unit:
        return True
    base_a, base_b = model_a.base_units.get(a.unit), model_b.base_units.get(b.unit)
    return base_a is not None and base_a == base_b


def _build_models(system: System) -> tuple[dict[str, _ComponentModel], list[str]]:
    problems: list[str] = []
    models: dict[str, _ComponentModel] = {}
    for comp in system.components:
        if comp.name in models or not comp.name:
            problems.append(f"component name {comp.name!r} is empty or not unique")
            continue
        if isinstance(comp.step_multiple, bool) or not isinstance(comp.step_multiple, int) \
                or comp.step_multiple < 1:
            problems.append(f"component {comp.name!r}: step_multiple must be an integer >= 1, "
                            f"got {comp.step_multiple!r}")
        md, file_problems = _check_fmu_file(comp)
        problems += file_problems
        if md is not None:
            models[comp.name] = _ComponentModel(comp, md)
            problems += _check_parameters(models[comp.name])
    names = {c.name for c in system.components}
    driven: dict[tuple[str, str], Connection] = {}
    for con in system.connections:
        problems += _check_connection(con, models, names)
        key = (con.target, con.target_variable)
        if key in driven:
            problems.append(f"input {con.target}.{con.target_variable} is driven twice: "
                            f"by {driven[key]} and by {con}")
        driven[key] = con
    return models, problems


def validate_system(system: System) -> list[str]:
    """Every structural problem of ``system``, as readable lines (empty when it is fine).

    Checks FMU files (exist, zip, within :data:`harness.archives.DEFAULT_LIMITS`, safe member
    names, modelDescription, FMI 2.0 co-simulation, binary for this platform; each FMU is
    unpacked into the private cache, which checks every member's CRC), parameter names,
    causalities and values (of the variable's type and range: int32, bool, finite Real), and
    connections (components and variables exist, output -> input, equal types, equal units,
    no input driven twice).
    Algebraic loops are checked separately, see :func:`find_algebraic_loop`.
    """
    return _build_models(system)[1]


# --------------------------------------------------------------------------------------
# Graph analysis: algebraic loops and Gauss-Seidel order
# --------------------------------------------------------------------------------------


def find_algebraic_loop(models: dict[str, _ComponentModel], connections: Sequence[Connection]) -> list[str] | None:
    """A cycle of direct feedthrough as ``["a.y", "b.u", "b.y", "a.u", "a.y"]``, or None.

    Nodes are connected variables; edges are the connections (output -> input) and each
    FMU's declared dependencies (input -> output it feeds through to).
    """
    succ: dict[tuple[str, str], list[tuple[str, str]]] = {}
    inputs_of: dict[str, list[str]] = {}
    outputs_of: dict[str, list[str]] = {}
    for con in connections:
        succ.setdefault((con.source, con.source_variable), []).append((con.target, con.target_variable))
        inputs_of.setdefault(con.target, []).append(con.target_variable)
        outputs_of.setdefault(con.source, []).append(con.source_variable)
    for comp, ins in inputs_of.items():
        for i in ins:
            succ[(comp, i)] = [(comp, o) for o in outputs_of.get(comp, ()) if models[comp].depends(o, i)]

    state: dict[tuple[str, str], int] = {}  # 1 on the DFS stack, 2 done
    stack: list[tuple[str, str]] = []

    def visit(node: tuple[str, str]) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in succ.get(node, ()):
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                return [f"{c}.{v}" for c, v in cycle]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in list(succ):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def _strongly_connected(nodes: Sequence[str], succ: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's algorithm; members of each component in ``nodes`` order."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    result: list[list[str]] = []
    rank = {n: i for i, n in enumerate(nodes)}

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(succ.get(v, ()), key=rank.__getitem__):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            members = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                members.append(w)
                if w == v:
                    break
            result.append(sorted(members, key=rank.__getitem__))

    for v in nodes:
        if v not in index:
            visit(v)
    return result


def gauss_seidel_order(models: dict[str, _ComponentModel], connections: Sequence[Connection],
                       names: Sequence[str] | None = None) -> list[str]:
    """The Gauss-Seidel stepping order of the components ``names`` (the rule: module docstring)."""
    names = list(models) if names is None else list(names)
    members = set(names)
    rank = {n: i for i, n in enumerate(names)}
    links = [c for c in connections if c.source in members and c.target in members]
    succ: dict[str, set[str]] = {n: set() for n in names}
    for con in links:
        succ[con.source].add(con.target)

    sccs = _strongly_connected(names, succ)
    scc_of = {n: i for i, scc in enumerate(sccs) for n in scc}
    indegree = [0] * len(sccs)
    dag: list[set[int]] = [set() for _ in sccs]
    for con in links:
        a, b = scc_of[con.source], scc_of[con.target]
        if a != b and b not in dag[a]:
            dag[a].add(b)
            indegree[b] += 1
    ready = [(rank[scc[0]], i) for i, scc in enumerate(sccs) if indegree[i] == 0]
    heapq.heapify(ready)
    order: list[str] = []
    while ready:
        _, i = heapq.heappop(ready)
        order += _order_cycle(sccs[i], models, links)
        for j in dag[i]:
            indegree[j] -= 1
            if indegree[j] == 0:
                heapq.heappush(ready, (rank[sccs[j][0]], j))
    return order


def _order_cycle(scc: list[str], models: dict[str, _ComponentModel], links: list[Connection]) -> list[str]:
    if len(scc) == 1:
        return list(scc)
    inside = set(scc)

    def feeds_through(name: str) -> bool:
        ins = [c.target_variable for c in links if c.target == name and c.source in inside]
        outs = [c.source_variable for c in links if c.source == name and c.target in inside]
        return any(models[name].depends(o, i) for o in outs for i in ins)

    first = [n for n in scc if not feeds_through(n)] or scc[:1]
    rest = [n for n in scc if n not in first]
    return first + gauss_seidel_order(models, links, rest)


# --------------------------------------------------------------------------------------
# FMU logging: one native logger for every instance, dispatched by componentEnvironment
# --------------------------------------------------------------------------------------

_LEVEL_OF_STATUS = (logging.INFO, logging.WARNING, logging.WARNING, logging.ERROR, logging.ERROR, logging.DEBUG)
_log_sinks: dict[int, "_FmuLog"] = {}
_abandoned: list[FMU2Slave] = []  # instances left alone after fmi2Fatal (see _Instance.close)
_next_environment = itertools.count(1)


class _FmuLog:
    """Forwards one instance's log lines to ``logging`` and keeps the recent ones for errors.

    ``clock`` returns the master's macro step counter, so an error message can quote
    what the FMU said during the failing step (pythonfmu logs a slave's message at OK).
    """

    def __init__(self, component: str, clock: Callable[[], int] | None = None) -> None:
        self.logger = logging.getLogger(f"harness.fmu.{component}")
        self.clock = clock
        self.recent: deque[tuple[int | None, int, str]] = deque(maxlen=20)
        # An FMU may refuse a call in its log while returning OK (our pythonfmu FMUs must:
        # pythonfmu cannot return fmi2Error); the master treats such a line as a failed call.
        self.pending = False

    def emit(self, status: int, category: str | None, message: str) -> None:
        level = _LEVEL_OF_STATUS[status] if 0 <= status < len(_LEVEL_OF_STATUS) else logging.ERROR
        if category:
            self.logger.log(level, "[%s] %s", category, message)
        else:
            self.logger.log(level, "%s", message)
        self.recent.append((self.clock() if self.clock else None, status, message))
        if status >= 3:
            self.pending = True

    def take_errors(self) -> list[str]:
        """Lines with a failure status, and every line of the current step; then forget them."""
        now = self.clock() if self.clock else None
        lines = [m for when, status, m in self.recent if status >= 2 or when == now]
        self.recent.clear()
        self.pending = False
        return lines


def _dispatch_log(environment, instance_name, status, category, message) -> None:
    # An exception must never cross back into the FMU's C code.
    try:
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else None
        sink = _log_sinks.get(environment or 0)
        if sink is None:
            name = instance_name.decode("utf-8", "replace") if instance_name else "unknown"
            sink = _FmuLog(name)
        sink.emit(int(status), cat, text)
    except Exception:  # noqa: BLE001
        pass


_LOGGER_CALLBACK = fmi2CallbackLoggerTYPE(_dispatch_log)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


def _callbacks(environment: int) -> fmi2CallbackFunctions:
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER_CALLBACK
    cb.allocateMemory = _ALLOCATE
    cb.freeMemory = _FREE
    cb.componentEnvironment = environment
    try:
        from fmpy.logging import addLoggerProxy

        # The native proxy formats printf-style messages, which ctypes cannot pass on.
        addLoggerProxy(byref(cb))
    except Exception as exc:  # noqa: BLE001
        _log.debug("FMPy logger proxy unavailable (%s); FMU messages are passed unformatted", exc)
    return cb


# --------------------------------------------------------------------------------------
# Runtime: FMU instances and the value exchange
# --------------------------------------------------------------------------------------


def _pointer(array: np.ndarray, offset: int, ctype) -> Any:
    return ctypes.cast(array.ctypes.data + offset * array.itemsize, POINTER(ctype))


class _Instance:
    """One instantiated FMU and the prebuilt calls the macro step makes on it."""

    def __init__(self, model: _ComponentModel) -> None:
        self.model = model
        self.name = model.name
        self.multiple = model.multiple
        self.log = _FmuLog(model.name)
        self.environment = next(_next_environment)
        self.fmu: FMU2Slave | None = None
        self.handle: Any = None
        self.state = "new"  # new -> loaded -> instantiated -> initializing -> stepping; failed, fatal
        self.set_ops: list[tuple] = []
        self.get_ops: list[tuple] = []
        self.do_step: Callable | None = None
        self.raw: dict[str, tuple[Callable, Callable]] = {}
        self._callbacks = None
        self.library: str | None = None

    # ---- lifecycle -------------------------------------------------------------------

    def load(self, logging_on: bool) -> None:
        md = self.model.md
        try:
            unzipdir = self.library = _extract(self.model.path)
        except CacheError:
            raise
        except (ArchiveError, zipfile.BadZipFile, OSError, EOFError) as exc:
            raise FmuError(f"component {self.name!r}: cannot extract {str(self.model.path)!r}: {exc}") from exc
        try:
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                                 modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        except Exception as exc:  # FMPy raises plain Exception when the library does not load
            raise FmuError(f"component {self.name!r}: cannot load the FMU binary of "
                           f"{str(self.model.path)!r}: {exc}") from exc
        self.state = "loaded"
        _log_sinks[self.environment] = self.log
        self._callbacks = _callbacks(self.environment)
        try:
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except FMICallException as exc:
            raise self.error("fmi2Instantiate", exc.status, None) from exc
        except Exception as exc:  # FMPy: "Failed to instantiate model" when it returns NULL
            raise self.error("fmi2Instantiate", None, None) from exc
        self.handle = self.fmu.component
        self.state = "instantiated"
        functions = self.fmu._functions  # the raw ctypes functions: no per-call wrapping
        self.do_step = functions["fmi2DoStep"]
        self.raw = {g: (functions[f"fmi2Get{g}"], functions[f"fmi2Set{g}"]) for g in _GROUPS}

    def call(self, function: str, t: float | str | None, method: Callable, *args) -> Any:
        """``method(*args)``: an FMPy high-level call, with its failure as FmuError."""
        try:
            result = method(*args)
        except FMICallException as exc:
            raise self.error(function, exc.status, t) from exc
        if self.log.pending:
            raise self.error(function, None, t)
        return result

    def set_value(self, var: VariableInfo, value: Any, t: float | str | None) -> None:
        """Set one variable of any type (parameters and events; not the hot path)."""
        fmu = self.fmu
        setters = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Enumeration": fmu.setInteger,
                   "Boolean": fmu.setBoolean, "String": fmu.setString}
        if var.type == "Boolean":
            value = int(bool(value))
        self.call(f"fmi2Set{'Integer' if var.type == 'Enumeration' else var.type}", t,
                  setters[var.type], [var.value_reference], [value])

    def close(self, abandon: bool = False) -> None:
        """Terminate (when it was stepping) and free the instance; the library stays loaded.

        With ``abandon`` nothing is called: after fmi2Fatal, FMI 2.0 (section 2.1.3) allows
        no further call on any instance of that FMU, so the instance and its library are
        left as they are (pythonfmu 0.7 would even release its Python objects twice).
        """
        fmu, state = self.fmu, self.state
        if fmu is None:
            return
        self.fmu = None
        try:
            if abandon:
                _abandoned.append(fmu)
                return
            try:
                if state == "stepping":
                    self.call("fmi2Terminate", None, fmu.terminate)
            finally:
                if self.handle is not None:
                    fmu.fmi2FreeInstance(self.handle)
                # The library stays loaded: unloading a pythonfmu FMU's library (FMPy's
                # freeInstance does) corrupts the heap at interpreter exit ("corrupted
                # double-linked list"), see docs/reliability.md. The OS frees it at exit.
        finally:
            _log_sinks.pop(self.environment, None)
            self.state = "closed"

    # ---- errors ----------------------------------------------------------------------

    def error(self, function: str, status: int | None, t: float | str | None) -> FmuError:
        """FmuError for a failed call, with the FMU's recent error log lines."""
        if status is not None and status >= 3:
            self.state = "fatal" if status == 4 else "failed"
        label = _STATUS_LABEL[status] if status is not None and 0 <= status < 6 else status
        when = "" if t is None else f" {t}" if isinstance(t, str) else f" at t={t:.12g}"
        text = f"component {self.name!r}: {function} failed"
        text += f" with status {label}" if status is not None else " (the FMU logged an error)"
        text += when
        lines = self.log.take_errors()
        if lines:
            text += "\nFMU log:\n  " + "\n  ".join(line.replace("\n", "\n  ") for line in lines)
        return FmuError(text)


class _Exchange:
    """Per run: the signal buffers of connected outputs and each instance's get/set calls.

    Each connected output has a slot in the buffer of its type group, slots grouped by
    source component, so one ``fmi2Get<group>`` per source writes straight into the
    buffer. A target's inputs are sorted by slot; when they are a contiguous run of
    slots the ``fmi2Set<group>`` reads the buffer in place, else one ``take``
    gathers them first.

    ``observed`` variables (those of readers that read after every step, of components that
    step every base step) get slots after their component's connected outputs, so the same
    get call fetches them too: one ``fmi2Get<group>`` per component and group, whatever is
    connected or recorded.
    """

    def __init__(self, instances: dict[str, _Instance], connections: Sequence[Connection],
                 order: Sequence[str], observed: Iterable[VariableInfo] = ()) -> None:
        self.signals: dict[str, np.ndarray] = {}
        self.slot_of: dict[tuple[str, str], tuple[str, int]] = {}
        self.slot_names: dict[str, list[str]] = {g: [] for g in _GROUPS}
        sources: dict[tuple[str, str], list[VariableInfo]] = {}
        connected = [instances[con.source].model.variables[con.source_variable] for con in connections]
        for var in [*connected, *observed]:
            bucket = sources.setdefault((var.component, var.group), [])
            if var not in bucket:
                bucket.append(var)
        for group in _GROUPS:
            for name in order:
                for var in sources.get((name, group), ()):
                    self.slot_of[(name, var.name)] = (group, len(self.slot_names[group]))
                    self.slot_names[group].append(var.qualified)
            self.signals[group] = np.zeros(max(1, len(self.slot_names[group])), _NP_DTYPE[group])
        self._keep: list[Any] = []  # buffers and arrays the pointers refer to
        for name in order:
            inst = instances[name]
            inst.get_ops = self._get_ops(inst, sources)
            inst.set_ops = self._set_ops(inst, [c for c in connections if c.target == name])

    def _get_ops(self, inst: _Instance, sources) -> list[tuple]:
        ops = []
        for group in _GROUPS:
            variables = sources.get((inst.name, group), ())
            if variables:
                first = self.slot_of[(inst.name, variables[0].name)][1]
                vrs = (c_uint * len(variables))(*[v.value_reference for v in variables])
                ptr = _pointer(self.signals[group], first, _CTYPE[group])
                self._keep.append(vrs)
                ops.append((inst.raw[group][0], vrs, len(variables), ptr, f"fmi2Get{group}"))
        return ops

    def _set_ops(self, inst: _Instance, incoming: list[Connection]) -> list[tuple]:
        ops = []
        for group in _GROUPS:
            pairs = []
            for con in incoming:
                slot_group, slot = self.slot_of[(con.source, con.source_variable)]
                if slot_group == group:
                    pairs.append((slot, inst.model.variables[con.target_variable].value_reference))
            if not pairs:
                continue
            pairs.sort()
            slots = [s for s, _ in pairs]
            vrs = (c_uint * len(pairs))(*[vr for _, vr in pairs])
            signal = self.signals[group]
            if slots == list(range(slots[0], slots[0] + len(slots))):
                source = index = out = None
                ptr = _pointer(signal, slots[0], _CTYPE[group])
            else:
                source, index = signal.take, np.array(slots, dtype=np.intp)
                out = np.zeros(len(slots), _NP_DTYPE[group])
                ptr = _pointer(out, 0, _CTYPE[group])
            self._keep += [vrs, index, out]
            ops.append((inst.raw[group][1], vrs, len(pairs), ptr, source, index, out, f"fmi2Set{group}"))
        return ops


def _set_inputs(inst: _Instance, t: float) -> None:
    handle = inst.handle
    for fn, vrs, n, ptr, take, index, out, name in inst.set_ops:
        if take is not None:
            take(index, None, out, "clip")
        status = fn(handle, vrs, n, ptr)
        if status > 1:
            raise inst.error(name, status, t)
    if inst.log.pending:
        raise inst.error("fmi2Set (inputs)", None, t)


def _get_outputs(inst: _Instance, t: float) -> None:
    handle = inst.handle
    for fn, vrs, n, ptr, name in inst.get_ops:
        status = fn(handle, vrs, n, ptr)
        if status > 1:
            raise inst.error(name, status, t)
    if inst.log.pending:
        raise inst.error("fmi2Get (outputs)", None, t)


# --------------------------------------------------------------------------------------
# Reading values for observers
# --------------------------------------------------------------------------------------


class ValueReader:
    """Reads a fixed list of variables after a step, as cheaply as possible.

    Variables the master exchanges come from the values it already read this step: the
    connected outputs, and every variable of a reader made with ``every=1`` (the master
    then fetches them with its own get of their component, see ``_Exchange``). Any
    other variable costs one ``fmi2Get<type>`` per component and type at :meth:`read`.
    After :meth:`read`, ``values[group]`` holds the variables of that group (Real,
    Integer, Boolean) in request order, and ``layout[i]`` says where variable ``i`` is;
    the ``values`` arrays stay the same objects for the whole run.
    Create readers in ``Observer.start``.
    """

    def __init__(self, run: "_Run", variables: Sequence[VariableInfo]) -> None:
        self.variables = list(variables)
        self.layout: list[tuple[str, int]] = []
        self.values: dict[str, np.ndarray] = {}
        self._run = run
        self._by_group: dict[str, list[VariableInfo]] = {g: [] for g in _GROUPS}
        for var in self.variables:
            if var.group is None:
                raise SystemStructureError(f"cannot read {var.qualified}: {var.type} variables are not supported")
            self.layout.append((var.group, len(self._by_group[var.group])))
            self._by_group[var.group].append(var)
        for group, group_vars in self._by_group.items():
            self.values[group] = np.zeros(len(group_vars), _NP_DTYPE[group])
        self.plan()

    def plan(self) -> None:
        """Work out the reads against the run's current exchange (again when it changes)."""
        # Per group, values land in a pool (already-read ones first, then one block per
        # component), which is then put in request order unless it already is.
        self._gathers: list[tuple[Callable, np.ndarray, np.ndarray]] = []  # (source.take, index, out)
        self._gets: list[tuple[_Instance, Callable, Any, int, Any, str]] = []
        self._reorders: list[tuple[Callable, np.ndarray, np.ndarray]] = []
        for group, group_vars in self._by_group.items():
            self._plan_group(group, group_vars, self.values[group])

    def _plan_group(self, group: str, group_vars: list[VariableInfo], values: np.ndarray) -> None:
        exchange = self._run.exchange
        slot_of = exchange.slot_of
        already = [i for i, v in enumerate(group_vars) if (v.component, v.name) in slot_of]
        extra: dict[str, list[int]] = {}
        for i, v in enumerate(group_vars):
            if (v.component, v.name) not in slot_of:
                extra.setdefault(v.component, []).append(i)
        if not extra:  # all exchanged: one gather, straight into request order
            if already:
                index = np.array([slot_of[(v.component, v.name)][1] for v in group_vars], dtype=np.intp)
                self._gathers.append((exchange.signals[group].take, index, values))
            return
        # the pool: the exchanged values first, then one block per component
        pool_order = already + [i for items in extra.values() for i in items]
        in_order = pool_order == list(range(len(group_vars)))
        pool = values if in_order else np.zeros(len(group_vars), _NP_DTYPE[group])
        if already:
            index = np.array([slot_of[(group_vars[i].component, group_vars[i].name)][1] for i in already],
                             dtype=np.intp)
            self._gathers.append((exchange.signals[group].take, index, pool[:len(already)]))
        offset = len(already)
        for comp, items in extra.items():
            inst = self._run.instances[comp]
            vrs = (c_uint * len(items))(*[group_vars[i].value_reference for i in items])
            ptr = _pointer(pool, offset, _CTYPE[group])
            self._gets.append((inst, inst.raw[group][0], vrs, len(items), ptr, f"fmi2Get{group}"))
            offset += len(items)
        if not in_order:
            position = [0] * len(group_vars)
            for p, i in enumerate(pool_order):
                position[i] = p
            self._reorders.append((pool.take, np.array(position, dtype=np.intp), values))

    def read(self) -> None:
        """Fill ``values`` with the variables' current values."""
        # (bound ndarray.take: numpy's np.take wrapper costs more than the copy of a few values)
        for take, index, out in self._gathers:
            take(index, None, out, "clip")
        for inst, fn, vrs, n, ptr, name in self._gets:
            status = fn(inst.handle, vrs, n, ptr)
            if status > 1:
                raise inst.error(name, status, self._run.time)
        for take, index, out in self._reorders:
            take(index, None, out, "clip")

    def row(self) -> tuple:
        """The values in request order as Python scalars (after :meth:`read`)."""
        values = self.values
        return tuple(values[g][i].item() for g, i in self.layout)


class RunInfo:
    """What an observer gets in ``start``: the run's grid, variables and value readers."""

    def __init__(self, run: "_Run") -> None:
        self._run = run
        settings = run.settings
        self.system_name: str = run.system.name
        self.start_time: float = settings.start_time
        self.stop_time: float = settings.stop_time
        self.step: float = settings.step
        self.n_steps: int = run.n_steps
        self.output_interval: float = settings.interval
        self.algorithm: str = settings.algorithm
        self.components: tuple[str, ...] = tuple(run.order)

    def steps_per(self, interval: float, what: str = "interval") -> int:
        """``interval / step`` as an integer >= 1 (ScenarioError otherwise)."""
        m = _grid_count(interval, self.step, what)
        if m < 1:
            raise ScenarioError(f"{what} = {interval!r} is shorter than step = {self.step!r}")
        return m

    def variable(self, qualified: str) -> VariableInfo:
        """The variable called ``component.variable`` (SystemStructureError if none)."""
        models = self._run.models
        for comp in sorted(models, key=len, reverse=True):
            if qualified.startswith(comp + "."):
                var = models[comp].variables.get(qualified[len(comp) + 1:])
                if var is None:
                    raise SystemStructureError(f"component {comp!r} has no variable "
                                               f"{qualified[len(comp) + 1:]!r} (asked for {qualified!r})")
                return var
        raise SystemStructureError(f"{qualified!r} names no component of system {self.system_name!r} "
                                   f"(expected 'component.variable')")

    def reader(self, variables: Iterable[str | VariableInfo], every: int | None = None) -> ValueReader:
        """A :class:`ValueReader` for ``variables`` (names or :class:`VariableInfo`).

        ``every``: how many steps apart the reader will read, if known. With ``every=1``
        the master fetches the variables with its own get call of each component after
        each step (no extra FMI call per step); otherwise :meth:`ValueReader.read` makes
        one get per component and type when it is called.
        """
        infos = [v if isinstance(v, VariableInfo) else self.variable(v) for v in variables]
        return self._run.add_reader(infos, every)


# --------------------------------------------------------------------------------------
# The master
# --------------------------------------------------------------------------------------


@dataclass
class _Plan:
    """What one macro step does, for one pattern of stepping components."""

    steps: list[tuple[_Instance, int]]
    refresh: list[_Instance] = field(default_factory=list)


class _Run:
    """State of one run: instances, exchange, plans, time. Built by :meth:`Master.run`."""

    def __init__(self, master: "Master") -> None:
        self.system = master.system
        self.settings = master.settings
        self.models = master.models
        self.order = master.order
        self.connections = master.system.connections
        self.n_steps = master.settings.n_steps
        self.instances: dict[str, _Instance] = {n: _Instance(master.models[n]) for n in self.order}
        for inst in self.instances.values():
            inst.log.clock = lambda: self.steps_taken
        self.exchange: _Exchange | None = None
        self.observed: set[tuple[str, str]] = {(c.source, c.source_variable) for c in self.connections}
        self.readers: list[ValueReader] = []
        self.every_step_variables: list[VariableInfo] = []  # fetched by the exchange's gets
        self.period = math.lcm(*[i.multiple for i in self.instances.values()])
        self.plans: dict[int, _Plan] = {}
        self.time = self.settings.start_time
        self.interrupted = 0  # the signal number the handler caught; checked between macro steps
        self.steps_taken = 0

    def add_reader(self, variables: list[VariableInfo], every: int | None = None) -> ValueReader:
        self.observed |= {(v.component, v.name) for v in variables}
        self.plans.clear()
        if every == 1:
            # components that step every base step only: a slower one is read as it is when read,
            # which an event may have changed since its last step
            new = [v for v in variables if v.group is not None and self.instances[v.component].multiple == 1
                   and (v.component, v.name) not in self.exchange.slot_of]
            if new:
                # the exchange's gets now fetch these too: rebuild it, refill it, re-plan the readers
                self.every_step_variables += new
                self.exchange = _Exchange(self.instances, self.connections, self.order, self.every_step_variables)
                for name in self.order:
                    _get_outputs(self.instances[name], self.time)
                for reader in self.readers:
                    reader.plan()
        reader = ValueReader(self, variables)
        self.readers.append(reader)
        return reader

    # ---- plans -----------------------------------------------------------------------

    def plan(self, phase: int) -> _Plan:
        active = [self.instances[n] for n in self.order if phase % self.instances[n].multiple == 0]
        plan = _Plan([(inst, inst.multiple) for inst in active])
        if self.settings.algorithm == GAUSS_SEIDEL:
            plan.refresh = self._refresh_list(active)
        self.plans[phase] = plan
        return plan

    def _refresh_list(self, active: list[_Instance]) -> list[_Instance]:
        """Instances to give their inputs again after a Gauss-Seidel sweep (module docstring).

        Replays the sweep with logical clocks: an input is stale when its source output
        changed after the input was set; an instance is refreshed when a stale input is
        observed or feeds through to an observed output. Terminates because feedthrough
        paths are acyclic (algebraic loops are rejected).
        """
        clock = itertools.count(1)
        input_time: dict[str, int] = {}
        output_time: dict[tuple[str, str], int] = {}
        incoming = {inst.name: [c for c in self.connections if c.target == inst.name] for inst in active}
        for inst in active:
            input_time[inst.name] = next(clock)
            stamp = next(clock)
            for out in inst.model.dependencies:
                output_time[(inst.name, out)] = stamp
        refresh: list[_Instance] = []
        for _ in range(2 * len(active) + 2):
            changed = False
            for inst in active:
                stale = {c.target_variable for c in incoming[inst.name]
                         if output_time.get((c.source, c.source_variable), 0) > input_time[inst.name]}
                if not stale:
                    continue
                model = inst.model
                affected = [o for o in model.dependencies if (inst.name, o) in self.observed
                            and model.dependencies[o] & stale]
                if not affected and not any((inst.name, i) in self.observed for i in stale):
                    continue
                input_time[inst.name] = next(clock)
                stamp = next(clock)
                for out in affected:
                    output_time[(inst.name, out)] = stamp
                refresh.append(inst)
                changed = True
            if not changed:
                break
        return refresh

    # ---- phases ----------------------------------------------------------------------

    def instantiate(self) -> None:
        for name in self.order:
            inst = self.instances[name]
            inst.load(self.settings.logging_on)
            for var_name, value in inst.model.parameter_values.items():
                inst.set_value(inst.model.variables[var_name], value, f"setting start value {var_name!r}")
        self.exchange = _Exchange(self.instances, self.connections, self.order)

    def initialize(self) -> None:
        s = self.settings
        t0 = s.start_time
        for inst in self.instances.values():
            inst.call("fmi2SetupExperiment", t0, inst.fmu.setupExperiment, None, t0, s.stop_time)
        for inst in self.instances.values():
            inst.call("fmi2EnterInitializationMode", t0, inst.fmu.enterInitializationMode)
            inst.state = "initializing"
        self._exchange_initial_values()
        for inst in self.instances.values():
            inst.call("fmi2ExitInitializationMode", t0, inst.fmu.exitInitializationMode)
            inst.state = "stepping"
        for inst in self.instances.values():
            _get_outputs(inst, t0)

    def _exchange_initial_values(self) -> None:
        s = self.settings
        t0 = s.start_time
        order = [self.instances[n] for n in self.order]
        signals = self.exchange.signals
        for inst in order:
            _get_outputs(inst, t0)
        for _ in range(s.init_max_iterations):
            before = {g: a.astype(np.float64) for g, a in signals.items()}
            for inst in order:
                _set_inputs(inst, t0)
                _get_outputs(inst, t0)
            changing = self._changing(before)
            if not changing:
                return
        raise InitializationError(
            f"initialization of system {self.system.name!r} did not converge in {s.init_max_iterations} "
            f"sweeps (init_tolerance={s.init_tolerance!r}); still changing: " + ", ".join(changing))

    def _changing(self, before: dict[str, np.ndarray]) -> list[str]:
        changing = []
        for group, names in self.exchange.slot_names.items():
            now = self.exchange.signals[group][:len(names)].astype(np.float64)
            old = before[group][:len(names)]
            tolerance = self.settings.init_tolerance * (1.0 + np.abs(now))
            with np.errstate(invalid="ignore"):
                moved = ~(np.abs(now - old) <= tolerance)
            moved &= ~(np.isnan(now) & np.isnan(old))
            changing += [f"{names[i]} ({old[i]!r} -> {now[i]!r})" for i in np.flatnonzero(moved)]
        return changing

    def apply_events(self, events: list[tuple[Event, VariableInfo, Any]], t: float) -> None:
        for event, var, value in events:
            self.instances[event.component].set_value(var, value, t)

    def check_interrupt(self) -> None:
        """Raise RunInterrupted if SIGINT, SIGTERM or SIGHUP came since the run started."""
        if self.interrupted:
            signum = self.interrupted
            raise RunInterrupted(signum, f"interrupted ({_signal_name(signum)}) at t = {self.time!r}")

    def close(self) -> list[BaseException]:
        errors: list[BaseException] = []
        corrupted = {i.library for i in self.instances.values() if i.state == "fatal"}
        for name in reversed(self.order):
            inst = self.instances[name]
            try:
                inst.close(abandon=inst.library in corrupted)
            except BaseException as exc:  # noqa: BLE001 - every instance must still be freed
                errors.append(exc)
        return errors


_INTERRUPT_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                           if hasattr(signal, name))
"""Signals that end a run through its cleanup (:class:`~harness.errors.RunInterrupted`)."""


def _signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def _catch_signals(run: "_Run") -> dict[int, Any]:
    """Turn SIGINT, SIGTERM and SIGHUP into a flag the step loop checks between FMU calls.

    The FMUs' Python code runs in this thread: an exception raised inside it would become
    fmi2Fatal (and free the instance), and the default action of SIGTERM and SIGHUP ends
    the process with no cleanup at all (no partial results, instances not freed). The loop
    raises :class:`~harness.errors.RunInterrupted` between macro steps instead; a second
    signal interrupts at once. A signal that is ignored (``nohup`` ignores SIGHUP) stays
    ignored. Returns the handlers to restore, empty when not in the main thread (signals can
    only be handled there).
    """
    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum, frame):
        if run.interrupted:
            raise RunInterrupted(signum, f"interrupted again ({_signal_name(signum)})")
        run.interrupted = signum

    previous: dict[int, Any] = {}
    for signum in _INTERRUPT_SIGNALS:
        try:
            if signal.getsignal(signum) == signal.SIG_IGN:
                continue
            before = signal.signal(signum, handler)
        except (ValueError, OSError):
            continue
        # None means a handler installed outside Python: restore the default then
        previous[signum] = signal.SIG_DFL if before is None else before
    return previous


def _restore_signals(previous: dict[int, Any]) -> None:
    for signum, handler in previous.items():
        signal.signal(signum, handler)


class Master:
    """Co-simulation master for one system: validates it, then runs it (as often as asked).

    Parameters
    ----------
    system : System
        Components and connections.
    settings : RunSettings
        Time grid, algorithm, initialization, logging.
    events : sequence of Event
        Scenario events, applied before the step that starts at their time.
    observers : sequence of Observer
        Told ``start(info)`` after initialization, ``step(k, t)`` after each macro step,
        ``finish(summary)`` at the end (also after a failure).

    Raises
    ------
    SystemStructureError
        The system is malformed; the message lists every problem found.
    AlgebraicLoopError
        Connections form a loop of direct feedthrough; the message lists its variables.
    ScenarioError
        An event or the explicit order is invalid.

    Examples
    --------
    >>> master = Master(system, RunSettings(stop_time=2.0, step=0.01))  # doctest: +SKIP
    >>> result = master.run()                                           # doctest: +SKIP
    >>> result.summary.status                                           # doctest: +SKIP
    'completed'
    """

    def __init__(self, system: System, settings: RunSettings, *, events: Sequence[Event] = (),
                 observers: Sequence["Observer"] = ()) -> None:
        self.system = system
        self.settings = settings
        self.observers = list(observers)
        self.models, problems = _build_models(system)
        if problems:
            raise SystemStructureError(f"system {system.name!r} is invalid:\n  " + "\n  ".join(problems))
        loop = find_algebraic_loop(self.models, system.connections)
        if loop:
            raise AlgebraicLoopError(f"system {system.name!r} has an algebraic loop: " + " -> ".join(loop))
        self.order = self._order()
        self.events = self._check_events(events)
        self.summary: RunSummary | None = None

    def _order(self) -> list[str]:
        names = [c.name for c in self.system.components]
        if self.settings.order is None:
            return gauss_seidel_order(self.models, self.system.connections, names)
        order = list(self.settings.order)
        missing = [n for n in names if n not in order]
        unknown = [n for n in order if n not in names]
        repeated = sorted({n for n in order if order.count(n) > 1})
        if missing or unknown or repeated:
            raise ScenarioError(f"order {order!r} must list every component of system {self.system.name!r} "
                                f"once: missing {missing}, unknown {unknown}, repeated {repeated}")
        return order

    def _check_events(self, events: Sequence[Event]) -> dict[int, list[tuple[Event, VariableInfo, Any]]]:
        s = self.settings
        driven = {(c.target, c.target_variable): c for c in self.system.connections}
        n_steps = s.n_steps
        by_step: dict[int, list[tuple[Event, VariableInfo, Any]]] = {}
        for event in sorted(events, key=lambda e: e.time):
            where = f"event at t={event.time!r} on {event.component}.{event.variable}"
            model = self.models.get(event.component)
            if model is None:
                raise ScenarioError(f"{where}: system {self.system.name!r} has no component {event.component!r}")
            var = model.variables.get(event.variable)
            if var is None:
                raise ScenarioError(f"{where}: component {event.component!r} has no variable {event.variable!r}")
            if (event.component, event.variable) in driven:
                raise ScenarioError(f"{where}: the input is driven by connection "
                                    f"{driven[(event.component, event.variable)]}; an event cannot override it")
            if not (var.causality == "input" or (var.causality == "parameter" and var.variability == "tunable")):
                raise ScenarioError(f"{where}: only tunable parameters and unconnected inputs can change "
                                    f"during a run, this is a {var.variability} {var.causality}")
            try:
                value = _coerce(event.value, var.type)
            except ValueError as exc:
                raise ScenarioError(f"{where}: {exc}") from None
            k = _grid_count(event.time - s.start_time, s.step, f"{where}: time - start_time")
            if not 0 <= k < n_steps:
                raise ScenarioError(f"{where}: time must be in [start_time, stop_time) = "
                                    f"[{s.start_time!r}, {s.stop_time!r})")
            by_step.setdefault(k, []).append((event, var, value))
        return by_step

    # ---- running ---------------------------------------------------------------------

    def run(self) -> RunResult:
        """Instantiate, initialize and step every component to the stop time.

        Returns
        -------
        RunResult
            The summary and each Recorder observer's result.

        Raises
        ------
        FmuError, InitializationError
            After every instance was terminated and freed and observers were told
            ``finish`` (a Recorder keeps its rows and has ``complete == False``).
        RunInterrupted
            SIGINT, SIGTERM or SIGHUP came during the run (``signum`` says which; a
            KeyboardInterrupt): raised between two macro steps, with the same cleanup.
            A signal that comes after the last check is raised again, once the handlers
            the run replaced are back, for them to act on.
        """
        from .observers import Recorder

        run = _Run(self)
        wall = _time.perf_counter()
        started: list[Any] = []
        failure: BaseException | None = None
        previous_handlers = _catch_signals(run)
        try:
            run.instantiate()
            run.check_interrupt()
            run.initialize()
            run.check_interrupt()
            info = RunInfo(run)
            for observer in self.observers:
                observer.start(info)
                started.append(observer)
            self._step_loop(run, started)
        except BaseException as exc:
            failure = exc
            raise
        finally:
            _restore_signals(previous_handlers)
            try:
                self._finish(run, started, failure, wall)
            finally:
                if run.interrupted and not isinstance(failure, RunInterrupted):
                    # it came after the last check: give it to the handler it was meant for
                    signal.raise_signal(run.interrupted)
        return RunResult(self.summary, tuple(o.result() for o in self.observers if isinstance(o, Recorder)))

    def _finish(self, run: _Run, started: list, failure: BaseException | None, wall: float) -> None:
        cleanup_errors = run.close()
        s = self.settings
        ending = failure if failure is not None else cleanup_errors[0] if cleanup_errors else None
        status = ("completed" if ending is None else
                  "interrupted" if isinstance(ending, KeyboardInterrupt) else "failed")
        self.summary = RunSummary(status=status, steps_taken=run.steps_taken, n_steps=run.n_steps,
                                  end_time=s.start_time + run.steps_taken * s.step,
                                  wall_time=_time.perf_counter() - wall,
                                  error=None if ending is None else str(ending))
        for observer in started:
            try:
                observer.finish(self.summary)
            except BaseException as exc:  # noqa: BLE001 - the other observers still finish
                cleanup_errors.append(exc)
        if failure is not None:
            for exc in cleanup_errors:
                _log.warning("cleanup after the failure of system %r also failed: %s", self.system.name, exc)
        elif cleanup_errors:
            raise cleanup_errors[0]

    def _step_loop(self, run: _Run, observers: list) -> None:
        s = self.settings
        start, h, n = s.start_time, s.step, run.n_steps
        period, plans = run.period, run.plans
        events = self.events
        gauss_seidel = s.algorithm == GAUSS_SEIDEL
        observer_steps = [o.step for o in observers]
        for k in range(n):
            if run.interrupted:
                run.check_interrupt()
            t = start + k * h
            t_next = start + (k + 1) * h
            run.time = t
            if k in events:
                run.apply_events(events[k], t)
            plan = plans.get(k % period) or run.plan(k % period)
            for inst, m in plan.steps:
                _set_inputs(inst, t)
                status = inst.do_step(inst.handle, t, m * h if k + m <= n else (n - k) * h, 1)
                if status > 1 or inst.log.pending:  # neither OK nor warning, or an error logged
                    raise inst.error("fmi2DoStep", status if status > 1 else None, t)
                if gauss_seidel:
                    _get_outputs(inst, t_next)
            if gauss_seidel:
                for inst in plan.refresh:
                    _set_inputs(inst, t_next)
                    _get_outputs(inst, t_next)
            else:
                for inst, _ in plan.steps:
                    _get_outputs(inst, t_next)
            run.steps_taken = k + 1
            run.time = t_next
            for step in observer_steps:
                step(k + 1, t_next)


def simulate(system: System, settings: RunSettings, *, events: Sequence[Event] = (),
             observers: Sequence["Observer"] = (), variables: Sequence[str] | None = None) -> RunResult:
    """Run ``system`` once; with ``variables``, record them every ``settings.output_interval``.

    Examples
    --------
    >>> result = simulate(system, RunSettings(stop_time=1.0, step=0.01),
    ...                   variables=["gain.y"])     # doctest: +SKIP
    >>> result.data["time"][-1]                    # doctest: +SKIP
    1.0
    """
    from .observers import Recorder

    observers = list(observers)
    if variables is not None:
        observers.insert(0, Recorder(list(variables)))
    return Master(system, settings, events=events, observers=observers).run()
