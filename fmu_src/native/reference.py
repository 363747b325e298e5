"""Where the reference (pythonfmu) FMUs keep what the native build derives from.

The variable tables, the value checks and the cores of the pythonfmu FMUs are the one truth of
names, units, starts and accepted values. This module finds them in the package layout of
``fullcar`` (the ``fullcar.fmi`` adapter package, or the flat modules it grew from), so the rest
of the native build imports them from one place.
"""
from __future__ import annotations

import importlib
import pkgutil
from types import ModuleType
from typing import Any, Callable


def _first(*names: str) -> ModuleType:
    errors = []
    for name in names:
        try:
            return importlib.import_module(name)
        except ImportError as exc:
            errors.append(f"{name}: {exc}")
    raise ImportError("none of " + ", ".join(names) + " imports:\n  " + "\n  ".join(errors))


def variables_module() -> ModuleType:
    """The module with ``plant_vars``, ``road_vars`` ... and ``DISPLAY_UNITS``."""
    return _first("fullcar.fmi.variables", "fullcar.interface")


def coerce() -> Callable[[Any, Any], Any]:
    """The reference FMUs' check of one incoming value against its variable (type, finite, range)."""
    try:
        return importlib.import_module("fullcar.fmi.values").coerce
    except (ImportError, AttributeError):
        return importlib.import_module("fullcar.binding")._coerce


def core_class(name: str) -> type:
    """The core class ``name`` (e.g. ``PlantCore``) of the reference FMUs."""
    errors = []
    for package in ("fullcar.fmi.cores", "fullcar.cores"):
        try:
            module = importlib.import_module(package)
        except ImportError as exc:
            errors.append(f"{package}: {exc}")
            continue
        if hasattr(module, name):
            return getattr(module, name)
        for info in pkgutil.iter_modules(getattr(module, "__path__", [])):
            sub = importlib.import_module(f"{package}.{info.name}")
            if hasattr(sub, name):
                return getattr(sub, name)
    raise ImportError(f"no reference core class {name!r} in fullcar.fmi.cores or fullcar.cores" +
                      "".join(f"\n  {e}" for e in errors))


def lqg_settings_module() -> ModuleType:
    """The module with ``LqgSettings`` and ``SENSOR_NAMES``."""
    return _first("fullcar.lqg_settings", "fullcar.design")
