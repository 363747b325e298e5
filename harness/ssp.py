"""The shipped vehicle systems (``harness/systems/*.ssd``), and SSP 1.0 under its former module.

The SSP reader and writer are the engine's (:mod:`harness.cosim.ssp`, re-exported here:
``write_ssd``, ``export_ssp``, ``read_ssd``, ``read_ssp``, ``load_system``); this module adds
what knows the car: the ``passive`` and ``active`` systems of the RoadInput, VehiclePlant and
controller FMUs built into ``artifacts/fmus``.

Public API
----------
``shipped_system(name)``, ``shipped_system_definition(name)``, ``write_shipped_systems()``
    The ``passive`` and ``active`` systems shipped in ``harness/systems/``.
"""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from urllib.parse import quote

from .cosim.errors import SystemStructureError
from .cosim.ssp import (FMU_MIME_TYPE, SSD_FILE_NAME, STEPPING_ANNOTATION, FmuSource, export_ssp, load_system,
                        read_ssd, read_ssp, write_ssd)
from .cosim.system import Component, Connection, System

__all__ = [
    "FMU_DIR",
    "FMU_MIME_TYPE",
    "FmuSource",
    "SHIPPED_SYSTEMS",
    "SSD_FILE_NAME",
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

SYSTEMS_DIR = Path(__file__).resolve().parent / "systems"
"""Folder of the shipped system definitions (``passive.ssd``, ``active.ssd``)."""

FMU_DIR = Path(__file__).resolve().parent.parent / "artifacts" / "fmus"
"""Where ``build_fmu.py`` puts the FMUs; the shipped systems refer to them."""

SHIPPED_SYSTEMS = {"passive": "PassiveController", "active": "LqgController"}
"""Shipped system name -> FMU (model name) of its ``controller`` component."""

# How the shipped .ssd files refer to the FMUs: relative to harness/systems/, so a tool that
# loads harness/systems/active.ssd directly (libcosim does) finds artifacts/fmus/ in a checkout.
_SHIPPED_SOURCE_PREFIX = "../../artifacts/fmus/"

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
