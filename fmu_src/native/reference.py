"""Where the reference (pythonfmu) FMUs keep what the native build derives from.

The variable tables, the value checks and the cores of the pythonfmu FMUs are the one truth of
names, units, starts and accepted values. This module finds them in the ``fullcar.fmi`` adapter
package, so the rest of the native build imports them from one place.
"""
from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType
from typing import Any, Callable


def variables_module() -> ModuleType:
    """The module with ``plant_vars``, ``road_vars`` ... and ``DISPLAY_UNITS``."""
    return importlib.import_module("fullcar.fmi.variables")


def coerce() -> Callable[[Any, Any], Any]:
    """The reference FMUs' check of one incoming value against its variable (type, finite, range)."""
    return importlib.import_module("fullcar.fmi.values").coerce


def core_class(name: str) -> type:
    """The core class ``name`` (e.g. ``PlantCore``) of the reference FMUs, from its module of
    ``fullcar.fmi.cores`` (one core module per FMU)."""
    package = importlib.import_module("fullcar.fmi.cores")
    for info in pkgutil.iter_modules(package.__path__):
        module = importlib.import_module(f"{package.__name__}.{info.name}")
        if isinstance(getattr(module, name, None), type):
            return getattr(module, name)
    raise ImportError(f"no reference core class {name!r} in fullcar.fmi.cores")


def lqg_settings_module() -> ModuleType:
    """The module with ``LqgSettings`` and ``SENSOR_NAMES``."""
    return importlib.import_module("fullcar.lqg_settings")
