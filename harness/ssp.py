"""SSP 1.0 system structure files: read and write :class:`~harness.system.System` s.

A system is stored as an SSP 1.0 ``SystemStructure.ssd`` (``ssd:SystemStructureDescription``)
so that other tools load the same system: FMPy's SSP reader, libcosim (``libcosimpy``) and
any SSP 1.0 importer. XML is read and written through ``pyssp_standard`` (its ``SSD``,
``System``, ``Component``, ``Connector``, ``Connection``, ``ParameterBinding``, ``SSVElem``,
``Annotation``, ``Units`` and ``SSP`` classes), never assembled by hand.

Public API
----------
``write_ssd(system, path, fmu_source=None)``
    A bare ``.ssd`` whose component sources are paths (relative to the file) or ``file:`` URIs.
``read_ssd(path, base_dir=None)``, ``read_ssp(path, cache_dir=None, self_contained=False)``, ``load_system(path)``
    Back to a :class:`~harness.system.System`; ``load_system`` takes ``.ssd``, ``.ssp`` or a
    folder holding ``SystemStructure.ssd``.
``export_ssp(system, path)``
    A self-contained ``.ssp`` zip: ``SystemStructure.ssd`` plus ``resources/<Name>.fmu``.
``shipped_system(name)``, ``shipped_system_definition(name)``, ``write_shipped_systems()``
    The ``passive`` and ``active`` systems shipped in ``harness/systems/``.

What is written
---------------
* One ``ssd:Component`` per component (``type="application/x-fmu-sharedlibrary"``) with an
  ``ssd:Connector`` for **every input and output** of its FMU, typed ``ssc:Real`` (unit: see
  below), ``ssc:Integer``, ``ssc:Boolean`` or ``ssc:String``, in modelDescription order,
  as read by ``fmpy.read_model_description``. Parameters get no connectors: SSP only needs
  connectors for connections, and libcosim applies parameter bindings by FMU variable name.
  Enumeration variables get no connector (libcosim cannot handle them).
* Units: a Real connector carries the FMU variable's unit, and ``ssd:Units`` its definition,
  only if the FMU's ``UnitDefinitions`` give that unit a ``BaseUnit``. SSP requires a
  ``ssc:BaseUnit`` for every unit and a unit name to refer to ``ssd:Units``; an empty one
  would declare the unit dimensionless, which is wrong for ``m`` or ``N``. Our FMUs (as
  built now) define units by name only, so no units are written.
* ``ssd:Connections``, ``startElement.startConnector`` = an output, ``endElement.endConnector``
  = an input.
* Parameter values as **one inline** ``ssd:ParameterBindings/ssd:ParameterBinding/
  ssd:ParameterValues/ssv:ParameterSet`` per component that has any (none otherwise). Inline
  rather than ``resources/*.ssv``: pyssp-standard writes it as part of the SSD, FMPy and
  libcosim read it, and one set per component is what libcosim applies (it only uses the
  *first* binding of a component for its default parameter set). Each value is written with
  the type of the FMU variable it sets (``ssv:Real``, ``ssv:Integer``, ``ssv:Boolean``,
  ``ssv:String``): ``m = 1600`` becomes ``<ssv:Real value="1600.0"/>`` for a Real ``m``. That
  matters to libcosim, which silently drops (logs a warning for) a value whose type differs
  from the variable's. Reals are written with ``repr`` (exact round trip); ``inf``/``nan`` as
  the XML Schema ``INF``/``-INF``/``NaN``; Booleans as ``true``/``false``.
* ``step_multiple`` is not part of SSP 1.0. It is stored in a system annotation, one entry
  per component::

      <ssd:Annotations>
        <ssc:Annotation type="org.fullcar.stepping">
          <Stepping>
            <Component name="plant" stepMultiple="1"/>
            ...

  Readers that do not know the type ignore it (libcosim reads only annotations of type
  ``com.opensimulationplatform``; FMPy none). A component without an entry reads as 1. It
  is a system-level annotation because pyssp-standard reads and writes ``ssd:Annotations``
  of ``ssd:System`` but neither reads nor writes those of ``ssd:Component``. libcosim's own
  per-component ``osp:StepSizeHint`` needs a step size in seconds, which a
  :class:`~harness.system.System` does not know, so it is not written: libcosim steps every
  component at the execution's step size.
* No ``ssd:DefaultExperiment`` (the run settings live in scenarios), no time stamp
  (``generationDateAndTime``) so that writing the same system twice gives the same bytes.

What is read
------------
The file is validated against the SSP 1.0 XML schema (the XSDs bundled with pyssp-standard,
the same as FMPy's) and then read with pyssp-standard. Every problem raises
:class:`~harness.errors.SystemStructureError` naming the file and the element: missing file,
XML that is not well formed or not valid SSD, nested systems or signal dictionaries,
non-FMU components, duplicate component names, a connection to an unknown component or
to a connector the component does not declare, a connection from a non-output or to a
non-input, connected connectors of different types or of different units (unless ``ssd:Units``
defines both alike), two connections into one input, an ``ssv:Integer`` outside 32 bits,
parameter bindings with a prefix, a parameter mapping, an ``ssv:Enumeration`` or
``ssv:Binary`` value, and a malformed ``org.fullcar.stepping`` annotation. Several
parameter bindings of one component are merged in document order, later values winning.
External ``.ssv`` bindings (``source`` attribute, relative to the ``.ssd``) are read too.
Component sources resolve relative to ``base_dir`` (default: the ``.ssd`` file's folder);
``file:`` URIs are accepted, other URI schemes are not. Existence of the FMU files is not
checked here; the master checks it when it loads a system. Units on ``ssv:Real`` values are
not converted (nor compared with the FMU's). ``write_ssd`` and ``export_ssp`` refuse a connection
between FMU variables whose units differ (as the master does).

An ``.ssp`` is checked and unpacked by :mod:`harness.archives` (size, count and ratio limits from
the zip directory, safe member names, CRCs, a private per-user cache checked against the archive
before each use). A component or parameter-file reference that leaves the archive is logged as a
warning on the ``harness.ssp`` logger, or refused with ``read_ssp(..., self_contained=True)``.

Peer tools (checked in ``tests/test_ssp.py``)
----------------------------------------------
* ``fmpy.ssp.ssd.read_ssd`` reads an exported ``.ssp`` (it validates against the schema).
* libcosim (libcosimpy 0.0.6, ``CosimExecution.from_ssp_file(path, step_size_ns)``) loads an
  exported ``.ssp``, runs it and applies the Real, Integer, Boolean and String parameter
  values written here (it also loads a ``.ssd`` path, e.g. ``harness/systems/active.ssd`` in
  a checkout, or an unpacked folder; checked by hand, not in the tests). Its parser matches the
  literal prefixes ``ssd:``, ``ssc:`` and ``ssv:``, which is what pyssp-standard writes.
  It must be given a step size: without ``DefaultExperiment/osp:Algorithm`` it has none.

pyssp-standard 0.9.1 workarounds
--------------------------------
* A Real parameter value without a unit crashes ``ParameterType.element()`` (it passes
  ``unit=None`` to lxml); the ``None`` entries are removed from ``ParameterType.parameter``.
* ``TopLevelMetaData.generationDateAndTime`` defaults to the import time of the module; it is
  cleared so the output is reproducible.
* ``SSD.__write__`` puts ``DefaultExperiment`` before ``Units``, against the schema's order;
  no ``DefaultExperiment`` is written.
* ``SSP`` unpacks an archive into a temporary folder it deletes on exit, so :func:`read_ssp`
  unpacks with :func:`harness.archives.unpack` into the persistent, content-addressed private
  cache instead (the returned system's FMU paths point into it).
* ``System.check_connections`` fails with ``KeyError`` on an undeclared connector, so the
  connectors of every connection are checked before it is called.
"""
from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import numbers
import os
import re
import zipfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable, Iterable
from urllib.parse import quote, unquote, urlsplit
from urllib.request import url2pathname

import numpy as np
from fmpy import read_model_description
from lxml import etree
from pyssp_standard.common_content_ssc import (
    Annotation,
    TypeBoolean,
    TypeInteger,
    TypeReal,
    TypeString,
)
from pyssp_standard.parameter_types import ParameterType
from pyssp_standard.ssd import SSD
from pyssp_standard.ssd import Component as SspComponent
from pyssp_standard.ssd import Connection as SspConnection
from pyssp_standard.ssd import Connector as SspConnector
from pyssp_standard.ssd import ParameterBinding as SspParameterBinding
from pyssp_standard.ssd import System as SspSystem
from pyssp_standard.ssp import SSP
from pyssp_standard.ssv import SSV, SSVElem
from pyssp_standard.standard import ModelicaStandard
from pyssp_standard.unit import BaseUnit, Unit, Units

from .archives import DEFAULT_LIMITS, ArchiveLimits, check_archive, unpack
from .errors import ArchiveError, SystemStructureError
from .system import Component, Connection, ParameterValue, System

__all__ = [
    "FMU_DIR",
    "SHIPPED_SYSTEMS",
    "STEPPING_ANNOTATION",
    "SYSTEMS_DIR",
    "export_ssp",
    "load_system",
    "read_ssd",
    "read_ssp",
    "shipped_system",
    "shipped_system_definition",
    "write_shipped_systems",
    "write_ssd",
]

STEPPING_ANNOTATION = "org.fullcar.stepping"
"""``ssc:Annotation/@type`` of the annotation that stores ``step_multiple``."""

FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
SSD_FILE_NAME = "SystemStructure.ssd"

SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"
"""Folder of the shipped system definitions (``passive.ssd``, ``active.ssd``)."""

FMU_DIR = Path(__file__).resolve().parent.parent / "artifacts" / "fmus"
"""Where ``build_fmu.py`` puts the FMUs; the shipped systems refer to them."""

SHIPPED_SYSTEMS = {"passive": "PassiveController", "active": "LqgController"}
"""Shipped system name -> FMU (model name) of its ``controller`` component."""

# How the shipped .ssd files refer to the FMUs: relative to harness/systems/, so a tool that
# loads harness/systems/active.ssd directly (libcosim does) finds artifacts/fmus/ in a checkout.
_SHIPPED_SOURCE_PREFIX = "../../artifacts/fmus/"
_SSP_TYPES = ("Real", "Integer", "Boolean", "String")
_INT32 = (-(2**31), 2**31 - 1)
_XML_INVALID = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")

FmuSource = Callable[[Component], str]

_log = logging.getLogger("harness.ssp")


# --------------------------------------------------------------------------------------
# FMU interfaces
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Variable:
    name: str
    causality: str
    type: str
    unit: str | None


@dataclass(frozen=True)
class _Interface:
    """What the SSD needs from one FMU's modelDescription."""

    variables: dict[str, _Variable]
    units: dict[str, dict[str, float]]  # unit name -> base unit exponents/factor/offset

    def connectors(self) -> list[_Variable]:
        return [v for v in self.variables.values()
                if v.causality in ("input", "output") and v.type in _SSP_TYPES]


def _interface(fmu: Path, where: str) -> _Interface:
    path = Path(fmu)
    if not path.is_file():
        raise SystemStructureError(f"{where}: FMU file {str(path)!r} does not exist")
    stat = path.stat()
    try:
        check_archive(path)  # limits first: FMPy would decompress a bomb of a modelDescription.xml
    except ArchiveError as exc:
        raise ArchiveError(f"{where}: {exc}") from None
    except OSError as exc:
        raise SystemStructureError(f"{where}: cannot read FMU file {str(path)!r}: {exc}") from exc
    try:
        return _read_interface(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    except Exception as exc:  # FMPy raises plain exceptions on unreadable model descriptions
        raise SystemStructureError(
            f"{where}: cannot read the modelDescription.xml of {str(path)!r}: {exc}") from exc


@lru_cache(maxsize=64)
def _read_interface(path: str, mtime_ns: int, size: int) -> _Interface:
    md = read_model_description(path, validate=False)
    variables = {}
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        variables[v.name] = _Variable(v.name, v.causality or "local", v.type, unit or None)
    units = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        if b is not None:  # a unit without BaseUnit has no SSP definition (ssc:BaseUnit is required)
            exponents = {k: getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")}
            units[u.name] = {k: e for k, e in exponents.items() if e}  # SSP defaults: 0, factor 1, offset 0
            if b.factor != 1.0:
                units[u.name]["factor"] = b.factor
            if b.offset != 0.0:
                units[u.name]["offset"] = b.offset
    return _Interface(variables, units)


# --------------------------------------------------------------------------------------
# Parameter values
# --------------------------------------------------------------------------------------


def _coerce(value: object, type_: str) -> ParameterValue:
    """``value`` as the Python value of FMI type ``type_``; ValueError if it does not fit."""
    if type_ == "Real":
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
            raise ValueError(f"expected a Real (a number), got {value!r}")
        return float(value)
    if type_ == "Integer":
        if isinstance(value, (bool, np.bool_)):
            raise ValueError(f"expected an Integer, got {value!r}")
        if isinstance(value, numbers.Integral):
            number = int(value)
        elif isinstance(value, numbers.Real) and float(value).is_integer():
            number = int(value)
        else:
            raise ValueError(f"expected an Integer, got {value!r}")
        if not _INT32[0] <= number <= _INT32[1]:
            raise ValueError(f"Integer {number} does not fit in 32 bits")
        return number
    if type_ == "Boolean":
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, numbers.Integral) and value in (0, 1)):
            return bool(value)
        raise ValueError(f"expected a Boolean, got {value!r}")
    if type_ == "String":
        if not isinstance(value, str):
            raise ValueError(f"expected a String, got {value!r}")
        if _XML_INVALID.search(value):
            raise ValueError(f"the String {value!r} holds characters XML cannot store")
        return value
    raise ValueError(f"variables of type {type_} are not supported")


def _same_unit(unit_a: str | None, defs_a: dict, unit_b: str | None, defs_b: dict) -> bool:
    """Whether values in ``unit_a`` mean the same in ``unit_b`` (a missing unit matches any).

    Equal names, or two names both defined (``defs``: name -> SI exponents, factor, offset)
    the same way.
    """
    if unit_a is None or unit_b is None or unit_a == unit_b:
        return True
    a, b = defs_a.get(unit_a), defs_b.get(unit_b)
    return a is not None and a == b


def _si_definition(base: BaseUnit | None) -> dict | None:
    """A pyssp-standard BaseUnit as the dict :class:`_Interface` keeps (defaults left out)."""
    if base is None:
        return None
    definition = {k: float(getattr(base, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                  if getattr(base, k, None)}
    if base.factor is not None and float(base.factor) != 1.0:
        definition["factor"] = float(base.factor)
    if base.offset is not None and float(base.offset) != 0.0:
        definition["offset"] = float(base.offset)
    return definition


def _format(value: ParameterValue, type_: str) -> str:
    if type_ == "Real":
        if math.isnan(value):
            return "NaN"
        if math.isinf(value):
            return "INF" if value > 0 else "-INF"
        return repr(float(value))
    if type_ == "Boolean":
        return "true" if value else "false"
    return str(value)


def _parse(text: str | None, type_: str) -> ParameterValue:
    """The Python value of an ``ssv:<type_> value="text"``; ValueError if malformed."""
    if text is None:
        raise ValueError("has no value attribute")
    if type_ == "Real":
        return float(text.strip())
    if type_ == "Integer":
        number = int(text.strip())
        if not _INT32[0] <= number <= _INT32[1]:
            raise ValueError(f"Integer {number} does not fit in 32 bits")
        return number
    if type_ == "Boolean":
        word = text.strip()
        if word in ("true", "1"):
            return True
        if word in ("false", "0"):
            return False
        raise ValueError(f"{text!r} is not an xs:boolean")
    if type_ == "String":
        return text
    raise ValueError(f"ssv:{type_} values are not supported")


def _parameter_type(type_: str, text: str) -> ParameterType:
    entry = ParameterType(type_, {"value": text})
    # pyssp-standard 0.9.1 passes unit=None to lxml for a Real without unit: drop the Nones.
    entry.parameter = {k: v for k, v in entry.parameter.items() if v is not None}
    return entry


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def _relative_source(fmu: Path, base_dir: Path) -> str:
    """``fmu`` as a URI reference relative to ``base_dir``; a ``file:`` URI if impossible."""
    target = Path(fmu).resolve()
    try:
        rel = os.path.relpath(target, Path(base_dir).resolve())
    except ValueError:  # another drive (Windows)
        return target.as_uri()
    return quote(Path(rel).as_posix())


def _build(system: System, fmu_source: FmuSource) -> tuple[SspSystem, Units]:
    """The pyssp-standard objects of ``system``; SystemStructureError if it is inconsistent.

    Everything is checked here, before a file is opened: pyssp-standard writes its file in
    ``__exit__`` even when the ``with`` block raised.
    """
    where_sys = f"system {system.name!r}"
    if not system.name:
        raise SystemStructureError(f"{where_sys}: a system needs a non-empty name")
    interfaces: dict[str, _Interface] = {}
    for comp in system.components:
        where = f"{where_sys}, component {comp.name!r}"
        if not comp.name:
            raise SystemStructureError(f"{where_sys}: a component needs a non-empty name")
        if comp.name in interfaces:
            raise SystemStructureError(f"{where_sys}: two components are called {comp.name!r}")
        if (isinstance(comp.step_multiple, bool) or not isinstance(comp.step_multiple, int)
                or comp.step_multiple < 1):
            raise SystemStructureError(
                f"{where}: step_multiple must be an integer >= 1, got {comp.step_multiple!r}")
        interfaces[comp.name] = _interface(comp.fmu, where)

    ssp_system = SspSystem(name=system.name)
    units = Units()
    used_units: dict[str, str] = {}  # unit name -> component that uses it (first)
    stepping = etree.Element("Stepping")  # ssc:Annotation allows one child element
    for comp in system.components:
        where = f"{where_sys}, component {comp.name!r}"
        iface = interfaces[comp.name]
        element = SspComponent()
        element.name = comp.name
        element.component_type = FMU_MIME_TYPE
        source = fmu_source(comp)
        element.source = source.as_posix() if isinstance(source, Path) else str(source)
        for var in iface.connectors():
            unit = var.unit if var.type == "Real" and var.unit in iface.units else None
            type_ = TypeReal(unit) if var.type == "Real" else {
                "Integer": TypeInteger, "Boolean": TypeBoolean, "String": TypeString}[var.type]()
            element.connectors.append(SspConnector(name=var.name, kind=var.causality, type_=type_))
            if unit is not None:
                definition = BaseUnit(iface.units[unit])
                if unit not in used_units:
                    used_units[unit] = comp.name
                    units.add_unit(Unit(unit, definition))
                elif units[unit].base_unit != definition:
                    raise SystemStructureError(
                        f"{where}: unit {unit!r} is defined differently by the FMU of "
                        f"component {used_units[unit]!r}")
        if comp.parameters:
            values = SSVElem(name=comp.name)
            for name, value in comp.parameters.items():
                var = iface.variables.get(name)
                if var is None:
                    raise SystemStructureError(f"{where}: parameter {name!r}: the FMU has no such variable")
                if var.causality not in ("parameter", "input"):
                    raise SystemStructureError(
                        f"{where}: parameter {name!r}: a start value can only be bound to a "
                        f"parameter or an input, the FMU's {name!r} is {var.causality}")
                try:
                    typed = _coerce(value, var.type)
                except ValueError as exc:
                    raise SystemStructureError(
                        f"{where}: parameter {name!r} ({var.type}): {exc}") from exc
                values.parameters.append({"name": name, "type_name": var.type,
                                          "type_value": _parameter_type(var.type, _format(typed, var.type))})
            element.parameter_bindings = [SspParameterBinding(ssv=values)]
        etree.SubElement(stepping, "Component", name=comp.name, stepMultiple=str(comp.step_multiple))
        ssp_system.elements.append(element)

    driven: dict[tuple[str, str], Connection] = {}
    for conn in system.connections:
        where = f"{where_sys}, connection {conn}"
        ends = ((conn.source, conn.source_variable, "output"), (conn.target, conn.target_variable, "input"))
        types = []
        for comp_name, var_name, kind in ends:
            if comp_name not in interfaces:
                raise SystemStructureError(f"{where}: no component {comp_name!r}")
            var = interfaces[comp_name].variables.get(var_name)
            if var is None:
                raise SystemStructureError(f"{where}: the FMU of {comp_name!r} has no variable {var_name!r}")
            if var.causality != kind:
                raise SystemStructureError(
                    f"{where}: {comp_name}.{var_name} must be an {kind}, it is {var.causality}")
            if var.type not in _SSP_TYPES:
                raise SystemStructureError(f"{where}: {comp_name}.{var_name} has unsupported type {var.type}")
            types.append(var)
        source, target = types
        if source.type != target.type:
            raise SystemStructureError(f"{where}: connects a {source.type} to a {target.type}")
        if not _same_unit(source.unit, interfaces[conn.source].units, target.unit, interfaces[conn.target].units):
            raise SystemStructureError(
                f"{where}: unit mismatch, {conn.source}.{conn.source_variable} is in {source.unit!r} but "
                f"{conn.target}.{conn.target_variable} is in {target.unit!r}")
        key = (conn.target, conn.target_variable)
        if key in driven:
            raise SystemStructureError(
                f"{where}: {conn.target}.{conn.target_variable} is already driven by {driven[key]}")
        driven[key] = conn
        ssp_system.connections.append(SspConnection(
            start_element=conn.source, start_connector=conn.source_variable,
            end_element=conn.target, end_connector=conn.target_variable))
    if system.components:
        annotation = Annotation(STEPPING_ANNOTATION)
        annotation.add_element(stepping)
        ssp_system.annotations.add_annotation(annotation)
    return ssp_system, units


def _save(ssp_system: SspSystem, units: Units, path: Path) -> None:
    with SSD(path, mode="w") as ssd:
        ssd.name = ssp_system.name
        ssd.version = "1.0"
        ssd.top_level_metadata.generationTool = "fullcar harness.ssp (pyssp-standard)"
        ssd.top_level_metadata.generationDateAndTime = ""  # reproducible output
        ssd.system = ssp_system
        ssd.units = units


def write_ssd(system: System, path: str | os.PathLike, fmu_source: FmuSource | None = None) -> Path:
    """Write ``system`` as an SSP 1.0 system structure description (``.ssd``).

    Parameters
    ----------
    system : System
        The system; every component's FMU must exist (its connectors and parameter types
        are read from its modelDescription).
    path : path-like
        The ``.ssd`` file to write (parent folders are created).
    fmu_source : callable, optional
        ``fmu_source(component) -> str``: the ``source`` attribute (a URI reference) of each
        component. Default: the FMU's path relative to the folder of ``path`` (percent-
        encoded, ``/``-separated), or a ``file:`` URI if there is no relative path.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SystemStructureError
        A missing or unreadable FMU, an unknown parameter or one whose value does not fit
        the FMU variable's type, a connection between unknown variables or of the wrong
        causality, two connections into one input, a ``step_multiple`` below 1.

    Notes
    -----
    See the module docstring for the exact content. ``step_multiple`` goes into an
    ``org.fullcar.stepping`` annotation; parameter values are converted to the FMU
    variable's type (an ``int`` for a Real becomes a ``float``).

    Examples
    --------
    >>> from harness.ssp import shipped_system, write_ssd, read_ssd   # doctest: +SKIP
    >>> system = shipped_system("active")                               # doctest: +SKIP
    >>> system.component("road").parameters["profile"] = "bump"         # doctest: +SKIP
    >>> read_ssd(write_ssd(system, "bump/active.ssd")) == system        # doctest: +SKIP
    True
    """
    path = Path(path)
    if fmu_source is None:
        base = path.parent
        fmu_source = lambda c: _relative_source(c.fmu, base)  # noqa: E731
    ssp_system, units = _build(system, fmu_source)
    path.parent.mkdir(parents=True, exist_ok=True)
    _save(ssp_system, units, path)
    return path


def export_ssp(system: System, path: str | os.PathLike) -> Path:
    """Write ``system`` as a self-contained SSP archive (``.ssp``).

    The archive holds ``SystemStructure.ssd`` (as :func:`write_ssd` writes it, with the
    parameter values inline) and each FMU as ``resources/<file name>``, referenced as
    ``source="resources/<file name>"``. Components sharing one FMU file share the resource.

    Parameters
    ----------
    system : System
        The system; its FMUs must exist.
    path : path-like
        The ``.ssp`` file to write (replaced if it exists; parent folders are created).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    SystemStructureError
        As :func:`write_ssd`; also when two different FMU files have the same file name.

    Examples
    --------
    >>> from harness.ssp import export_ssp, read_ssp, shipped_system   # doctest: +SKIP
    >>> archive = export_ssp(shipped_system("passive"), "passive.ssp")  # doctest: +SKIP
    >>> [c.fmu.name for c in read_ssp(archive).components]              # doctest: +SKIP
    ['RoadInput.fmu', 'VehiclePlant.fmu', 'PassiveController.fmu']
    """
    path = Path(path)
    resources: dict[str, Path] = {}
    for comp in system.components:
        fmu = Path(comp.fmu)
        other = resources.setdefault(fmu.name, fmu)
        if other.resolve() != fmu.resolve() and not (
                other.is_file() and fmu.is_file() and _same_content(other, fmu)):
            raise SystemStructureError(
                f"system {system.name!r}: the FMUs {str(other)!r} and {str(fmu)!r} would both "
                f"be resources/{fmu.name} in the archive")
    ssp_system, units = _build(system, lambda c: "resources/" + quote(Path(c.fmu).name))
    path.parent.mkdir(parents=True, exist_ok=True)
    with SSP(path, mode="w") as archive:
        for fmu in resources.values():
            archive.add_resource(fmu, overwrite=True)
        _save(ssp_system, units, archive.unpacked_path / SSD_FILE_NAME)
    return path


def _same_content(a: Path, b: Path) -> bool:
    return a.stat().st_size == b.stat().st_size and _digest(a) == _digest(b)


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


@lru_cache(maxsize=1)
def _ssd_schema() -> etree.XMLSchema:
    return etree.XMLSchema(file=str(ModelicaStandard.schemas["ssd"]))


def _resolve_source(source: str, base_dir: Path, where: str) -> Path:
    parts = urlsplit(source)
    if parts.scheme == "file":
        path = Path(url2pathname(parts.path))
        if parts.netloc and parts.netloc != "localhost":
            path = Path(f"//{parts.netloc}") / path
    elif len(parts.scheme) > 1:  # a single letter is a Windows drive, not a scheme
        raise SystemStructureError(
            f"{where}: source {source!r}: only relative references and file: URIs are supported")
    else:
        path = Path(url2pathname(unquote(source)) if os.name == "nt" else unquote(source))
        if not path.is_absolute():
            path = base_dir / path
    return Path(os.path.normpath(path))


def _read_values(ssv: SSVElem, where: str) -> dict[str, ParameterValue]:
    values: dict[str, ParameterValue] = {}
    for parameter in ssv.parameters:
        name = parameter["name"]
        type_ = parameter["type_name"]
        entry = parameter["type_value"].parameter or {}
        try:
            values[name] = _parse(entry.get("value"), type_)
        except ValueError as exc:
            raise SystemStructureError(f"{where}, <ssv:Parameter name={name!r}> ssv:{type_}: {exc}") from exc
    return values


class _References:
    """Where the sources of a system read from an archive point: inside it, or not.

    A reference is external when it is a ``file:`` URI, an absolute path, or a relative path
    that leads out of the unpacked archive (``..``). External references are logged as a
    warning, or refused when the archive must be self-contained.
    """

    def __init__(self, archive: Path | None, label: str, self_contained: bool) -> None:
        self.archive = archive
        self.label = label
        self.self_contained = self_contained

    def check(self, source: str, resolved: Path, what: str) -> None:
        if self.archive is None:
            return
        parts = urlsplit(source)
        external = parts.scheme == "file" or Path(unquote(parts.path)).is_absolute() or len(parts.scheme) == 1
        if not external:
            try:
                resolved.relative_to(self.archive)
            except ValueError:
                external = True
        if not external:
            return
        text = (f"{self.label}: {what} refers to {source!r} ({str(resolved)!r}), outside the archive: "
                "the archive is not self-contained")
        if self.self_contained:
            raise SystemStructureError(text)
        _log.warning("%s", text)


def _read_bindings(element: SspComponent, ssd_dir: Path, where: str,
                   references: _References | None = None) -> dict[str, ParameterValue]:
    values: dict[str, ParameterValue] = {}
    for binding in element.parameter_bindings or []:
        here = f"{where}, <ssd:ParameterBinding>"
        if binding.type != "application/x-ssp-parameter-set":
            raise SystemStructureError(f"{here}: unsupported type {binding.type!r}")
        if binding.prefix:
            raise SystemStructureError(f"{here}: prefix={binding.prefix!r} is not supported")
        if binding.parameter_mapping is not None:
            raise SystemStructureError(f"{here}: ssd:ParameterMapping is not supported")
        if binding.source is not None:
            if binding.source_base != "SSD":
                raise SystemStructureError(f"{here}: sourceBase={binding.source_base!r} is not supported")
            ssv_path = _resolve_source(binding.source, ssd_dir, here)
            if references is not None:
                references.check(binding.source, ssv_path,
                                 f"the parameter binding of component {element.name!r}")
            if not ssv_path.is_file():
                raise SystemStructureError(f"{here}: parameter file {str(ssv_path)!r} does not exist")
            try:
                ssv = SSV(ssv_path).ssv_elem
            except Exception as exc:
                raise SystemStructureError(f"{here}: cannot read {str(ssv_path)!r}: {exc}") from exc
            values.update(_read_values(ssv, f"{here} -> {ssv_path.name}"))
        if binding.ssv is not None:
            values.update(_read_values(binding.ssv, f"{here}, <ssd:ParameterValues>"))
    return values


def _read_stepping(ssp_system: SspSystem, names: Iterable[str], where: str) -> dict[str, int]:
    names = set(names)
    multiples: dict[str, int] = {}
    here = f"{where}, <ssc:Annotation type={STEPPING_ANNOTATION!r}>"
    for annotation in ssp_system.annotations.root:
        if not isinstance(annotation.tag, str) or annotation.get("type") != STEPPING_ANNOTATION:
            continue
        for container in annotation:
            if not isinstance(container.tag, str):
                continue
            if etree.QName(container).localname != "Stepping":
                raise SystemStructureError(
                    f"{here}: expected <Stepping>, found <{etree.QName(container).localname}>")
            for entry in container:
                if not isinstance(entry.tag, str):
                    continue
                if etree.QName(entry).localname != "Component":
                    raise SystemStructureError(
                        f"{here}: unexpected element <{etree.QName(entry).localname}> in <Stepping>")
                comp, value = entry.get("name"), entry.get("stepMultiple")
                if comp not in names:
                    raise SystemStructureError(f"{here}: <Component name={comp!r}>: no such component")
                try:
                    multiple = int(value)
                except (TypeError, ValueError):
                    multiple = 0
                if multiple < 1:
                    raise SystemStructureError(
                        f"{here}: <Component name={comp!r} stepMultiple={value!r}>: not an integer >= 1")
                multiples[comp] = multiple
    return multiples


def _read_ssd_file(path: Path, base_dir: Path | None, label: str,
                   references: _References | None = None) -> System:
    if not path.is_file():
        raise SystemStructureError(f"{label}: no such SSD file")
    try:
        tree = etree.parse(str(path))
    except etree.XMLSyntaxError as exc:
        raise SystemStructureError(f"{label}: not well-formed XML: {exc}") from exc
    schema = _ssd_schema()
    if not schema.validate(tree):
        problems = [f"line {e.line}: {e.message}" for e in schema.error_log][:5]
        raise SystemStructureError(f"{label}: not a valid SSP 1.0 SSD: " + "; ".join(problems))
    try:
        ssd = SSD(path, mode="r")
    except Exception as exc:  # pyssp-standard raises whatever its parsing code hits
        raise SystemStructureError(f"{label}: pyssp-standard cannot read it: {exc!r}") from exc

    ssp_system = ssd.system
    where_sys = f"{label}: <ssd:System name={ssp_system.name!r}>"
    ssd_dir = path.resolve().parent
    base = ssd_dir if base_dir is None else Path(base_dir).resolve()
    if ssp_system.parameter_bindings:
        raise SystemStructureError(f"{where_sys}: system-level ssd:ParameterBindings are not supported")

    components: list[Component] = []
    elements: dict[str, SspComponent] = {}
    for element in ssp_system.elements:
        if not isinstance(element, SspComponent):
            if isinstance(element, SspSystem):  # pyssp-standard parses a nested system
                tag, name = "System", element.name
            else:  # and leaves other elements (SignalDictionaryReference) as lxml elements
                tag, name = etree.QName(element).localname, element.get("name")
            raise SystemStructureError(
                f"{where_sys}: <ssd:{tag} name={name!r}> in ssd:Elements is not supported "
                "(only ssd:Component)")
        where = f"{where_sys}, <ssd:Component name={element.name!r}>"
        if element.name in elements:
            raise SystemStructureError(f"{where}: a second component of that name")
        if element.component_type not in (None, FMU_MIME_TYPE):
            raise SystemStructureError(f"{where}: type {element.component_type!r} is not an FMU")
        if element.implementation not in (None, "any", "CoSimulation"):
            raise SystemStructureError(
                f"{where}: implementation {element.implementation!r}: only co-simulation is supported")
        elements[element.name] = element
        fmu = _resolve_source(element.source, base, where)
        if references is not None:
            references.check(element.source, fmu, f"component {element.name!r}")
        components.append(Component(
            name=element.name,
            fmu=fmu,
            parameters=_read_bindings(element, ssd_dir, where, references),
        ))

    connectors = {(e.name, c.name): c for e in elements.values() for c in e.connectors}
    unit_definitions = {name: _si_definition(unit.base_unit)
                        for name, unit in (ssd.units.units if ssd.units is not None else {}).items()}
    connections: list[Connection] = []
    for item in ssp_system.connections:
        text = f"{item.start_element}.{item.start_connector} -> {item.end_element}.{item.end_connector}"
        where = f"{where_sys}, <ssd:Connection {text}>"
        found = []
        for comp, name, kind in ((item.start_element, item.start_connector, "output"),
                                 (item.end_element, item.end_connector, "input")):
            if comp is None:
                raise SystemStructureError(f"{where}: connections to system connectors are not supported")
            if comp not in elements:
                raise SystemStructureError(f"{where}: no component {comp!r}")
            connector = connectors.get((comp, name))
            if connector is None:
                raise SystemStructureError(
                    f"{where}: component {comp!r} declares no connector {name!r} in its ssd:Connectors")
            if connector.kind != kind:
                raise SystemStructureError(
                    f"{where}: {comp}.{name} must be an {kind} connector, it is {connector.kind!r}")
            found.append(connector)
        types = [type(c.type_).__name__ for c in found]
        if None not in (found[0].type_, found[1].type_) and types[0] != types[1]:
            raise SystemStructureError(
                f"{where}: connects {types[0].removeprefix('Type')} to {types[1].removeprefix('Type')}")
        units = [getattr(c.type_, "unit", None) or None for c in found]
        if not _same_unit(units[0], unit_definitions, units[1], unit_definitions):
            raise SystemStructureError(
                f"{where}: unit mismatch, {item.start_element}.{item.start_connector} is in {units[0]!r} "
                f"but {item.end_element}.{item.end_connector} is in {units[1]!r}")
        connections.append(Connection(item.start_element, item.start_connector,
                                      item.end_element, item.end_connector))
    problems = ssp_system.check_connections(unallowed_connections=True, ambiguous_data_flow=True)
    if problems:
        raise SystemStructureError(f"{where_sys}: " + "; ".join(problems))

    multiples = _read_stepping(ssp_system, elements, where_sys)
    components = [dataclasses.replace(c, step_multiple=multiples.get(c.name, 1)) for c in components]
    return System(name=ssp_system.name or ssd.name, components=components, connections=connections)


def read_ssd(path: str | os.PathLike, base_dir: str | os.PathLike | None = None) -> System:
    """Read a system from an SSP 1.0 system structure description (``.ssd``).

    Parameters
    ----------
    path : path-like
        The ``.ssd`` file.
    base_dir : path-like, optional
        Folder that relative component sources resolve against; default: the folder of
        ``path``. (External ``.ssv`` parameter files always resolve against that folder.)

    Returns
    -------
    System
        Components in document order with absolute, normalized FMU paths (not checked for
        existence), typed parameter values (float, int, bool, str) and ``step_multiple``
        from the ``org.fullcar.stepping`` annotation (1 where absent); connections in
        document order.

    Raises
    ------
    SystemStructureError
        The file is missing, not well-formed XML, not valid SSP 1.0, or uses what this
        reader does not support; the message names the file and the element.

    Examples
    --------
    >>> from harness.ssp import SYSTEMS_DIR, read_ssd                 # doctest: +SKIP
    >>> [c.name for c in read_ssd(SYSTEMS_DIR / "active.ssd").components]  # doctest: +SKIP
    ['road', 'plant', 'controller']
    """
    path = Path(path)
    return _read_ssd_file(path, None if base_dir is None else Path(base_dir), str(path))


def read_ssp(path: str | os.PathLike, cache_dir: str | os.PathLike | None = None, *,
             self_contained: bool = False, limits: ArchiveLimits = DEFAULT_LIMITS) -> System:
    """Read the ``SystemStructure.ssd`` of an SSP archive (``.ssp``).

    The archive is checked against ``limits`` from its zip directory alone (nothing is
    decompressed before), then unpacked with :func:`harness.archives.unpack` into
    ``<cache>/ssp/<sha256 of the archive>/`` of the private per-user cache, which is kept, so
    the FMU paths of the returned system stay valid. An unchanged archive is not unpacked
    again, and what is found there is used only if it matches the archive file for file.

    Component and parameter-file references that leave the archive (``file:`` URIs, absolute
    paths, ``..`` out of it) are logged as a warning on the ``harness.ssp`` logger, or refused
    with ``self_contained=True``.

    Parameters
    ----------
    path : path-like
        The ``.ssp`` file.
    cache_dir : path-like, optional
        A private folder (mode 0700, created if missing) to use as the cache root instead of
        the per-user one.
    self_contained : bool
        Refuse an archive whose system refers to files outside it.
    limits : ArchiveLimits
        What the archive may hold (members, total size, compression ratio).

    Returns
    -------
    System
        As :func:`read_ssd`, with FMU paths inside the unpacked folder.

    Raises
    ------
    SystemStructureError
        Missing file, not a zip archive, no ``SystemStructure.ssd`` in it, a reference outside
        the archive with ``self_contained``, or any problem :func:`read_ssd` reports (named as
        ``<archive> (SystemStructure.ssd)``).
    ArchiveError
        (a SystemStructureError) The archive breaks a limit, has an unsafe member name or a
        member that fails its CRC check.
    CacheError
        No private cache folder could be used.

    Examples
    --------
    >>> from harness.ssp import read_ssp                                # doctest: +SKIP
    >>> read_ssp("artifacts/active.ssp").component("plant").fmu.name    # doctest: +SKIP
    'VehiclePlant.fmu'
    """
    path = Path(path)
    if not path.is_file():
        raise SystemStructureError(f"{path}: no such SSP archive")
    if not zipfile.is_zipfile(path):
        raise SystemStructureError(f"{path}: not an SSP archive (not a zip file)")
    try:
        names = {info.filename for info in check_archive(path, limits)}
    except OSError as exc:
        raise SystemStructureError(f"{path}: cannot read the SSP archive: {exc}") from exc
    if SSD_FILE_NAME not in names:
        raise SystemStructureError(f"{path}: the archive has no {SSD_FILE_NAME}")
    target = unpack(path, "ssp", limits=limits, cache_dir=cache_dir)
    label = f"{path} ({SSD_FILE_NAME})"
    return _read_ssd_file(target / SSD_FILE_NAME, None, label, _References(target, label, self_contained))


def load_system(path: str | os.PathLike) -> System:
    """Read a system from a ``.ssp`` archive, a ``.ssd`` file or a folder with ``SystemStructure.ssd``.

    Parameters
    ----------
    path : path-like
        The archive, file or folder.

    Returns
    -------
    System
        See :func:`read_ssd` and :func:`read_ssp`.

    Raises
    ------
    SystemStructureError
        As :func:`read_ssd` and :func:`read_ssp`.

    Examples
    --------
    >>> from harness.ssp import load_system                           # doctest: +SKIP
    >>> load_system("harness/systems/passive.ssd").name               # doctest: +SKIP
    'passive'
    """
    path = Path(path)
    if path.is_dir():
        return read_ssd(path / SSD_FILE_NAME)
    if path.suffix.lower() == ".ssp":
        return read_ssp(path)
    return read_ssd(path)


# --------------------------------------------------------------------------------------
# Shipped systems
# --------------------------------------------------------------------------------------

_PLANT_SENSORS = ("zr1", "zr2", "zr3", "zr4", "acc5", "v6", "v7")


def shipped_system_definition(name: str, fmu_dir: str | os.PathLike = FMU_DIR) -> System:
    """The shipped system ``name`` as defined in code (the source of ``harness/systems/<name>.ssd``).

    Components ``road`` (RoadInput), ``plant`` (VehiclePlant) and ``controller``
    (PassiveController for ``passive``, LqgController for ``active``); connections
    ``road.z0i -> plant.z0i``, the plant's sensor outputs ``zr1..zr4, acc5, v6, v7`` to the
    controller inputs of the same names, ``controller.ui -> plant.ui``; no parameter values,
    every ``step_multiple`` 1.

    Parameters
    ----------
    name : str
        ``"passive"`` or ``"active"``.
    fmu_dir : path-like
        Folder of the FMUs (default: ``artifacts/fmus`` of the repository).

    Returns
    -------
    System

    Raises
    ------
    SystemStructureError
        ``name`` is not a shipped system.
    """
    if name not in SHIPPED_SYSTEMS:
        raise SystemStructureError(
            f"no shipped system {name!r}; the shipped systems are {', '.join(SHIPPED_SYSTEMS)}")
    fmu_dir = Path(fmu_dir)
    components = [
        Component("road", fmu_dir / "RoadInput.fmu"),
        Component("plant", fmu_dir / "VehiclePlant.fmu"),
        Component("controller", fmu_dir / f"{SHIPPED_SYSTEMS[name]}.fmu"),
    ]
    connections = [Connection("road", f"z0{i}", "plant", f"z0{i}") for i in range(1, 5)]
    connections += [Connection("plant", v, "controller", v) for v in _PLANT_SENSORS]
    connections += [Connection("controller", f"u{i}", "plant", f"u{i}") for i in range(1, 5)]
    return System(name=name, components=components, connections=connections)


def write_shipped_systems(dest_dir: str | os.PathLike = SYSTEMS_DIR,
                          fmu_dir: str | os.PathLike = FMU_DIR) -> list[Path]:
    """(Re)generate ``passive.ssd`` and ``active.ssd`` from :func:`shipped_system_definition`.

    The component sources are written as ``../../artifacts/fmus/<Name>.fmu`` whatever
    ``dest_dir`` is: relative to ``harness/systems/``, where the files are shipped. The
    connectors come from the FMUs in ``fmu_dir``, so regenerate after an FMU interface change::

        python -c "from harness.ssp import write_shipped_systems; write_shipped_systems()"

    Parameters
    ----------
    dest_dir : path-like
        Output folder (default: ``harness/systems``).
    fmu_dir : path-like
        Folder of the built FMUs (default: ``artifacts/fmus``).

    Returns
    -------
    list of Path
        The files written.
    """
    dest_dir = Path(dest_dir)
    written = []
    for name in SHIPPED_SYSTEMS:
        system = shipped_system_definition(name, fmu_dir)
        written.append(write_ssd(system, dest_dir / f"{name}.ssd",
                                 fmu_source=lambda c: _SHIPPED_SOURCE_PREFIX + quote(Path(c.fmu).name)))
    return written


def shipped_system(name: str, fmu_dir: str | os.PathLike | None = None) -> System:
    """Read the shipped system ``harness/systems/<name>.ssd`` with its FMUs in ``fmu_dir``.

    Parameters
    ----------
    name : str
        ``"passive"`` or ``"active"``.
    fmu_dir : path-like, optional
        Folder of the FMUs; default ``artifacts/fmus`` next to the ``harness`` package
        (``Path(harness.__file__).parent.parent / "artifacts" / "fmus"``), where
        ``python build_fmu.py`` builds them.

    Returns
    -------
    System
        The system read from the shipped file, each component's FMU at
        ``fmu_dir / <file name of its source>``. A fresh object on every call, so a
        caller may set parameters on it.

    Raises
    ------
    SystemStructureError
        ``name`` is not a shipped system, or its file is malformed.

    Examples
    --------
    >>> from harness.ssp import shipped_system                        # doctest: +SKIP
    >>> shipped_system("passive").component("controller").fmu.name    # doctest: +SKIP
    'PassiveController.fmu'
    """
    if name not in SHIPPED_SYSTEMS:
        raise SystemStructureError(
            f"no shipped system {name!r}; the shipped systems are {', '.join(SHIPPED_SYSTEMS)}")
    fmu_dir = FMU_DIR if fmu_dir is None else Path(fmu_dir)
    system = read_ssd(SYSTEMS_DIR / f"{name}.ssd")
    system.components = [dataclasses.replace(c, fmu=fmu_dir / Path(c.fmu).name) for c in system.components]
    return system
