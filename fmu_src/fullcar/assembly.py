"""Parameter values by name -> the settings objects of the physics, in one place.

An FMU core, the monolithic benchmark loop and the verification's reference all start from
parameter values by name (an FMU's parameters, a scenario's component table) and need the
dataclasses of the physics (``VehicleParams``, ``PlantSettings``, ``LqgSettings``,
``RoadSettings``, ``SkyhookSettings``). Each name goes to every dataclass that has a field of
that name (``u_max`` and ``sample_period`` are shared by LqgSettings and SkyhookSettings), and
fields not given keep their defaults. The dataclasses validate their own values.
"""
from __future__ import annotations

from dataclasses import fields
from typing import Any, Iterable, Mapping

from .params import ParameterError


def settings_from_parameters(params: Mapping[str, Any], *kinds: type, ignore: Iterable[str] = ()) -> tuple:
    """One instance of each dataclass in ``kinds``, from the values of ``params`` named as its fields.

    Parameters
    ----------
    params : mapping
        Parameter values by name.
    *kinds : dataclass types
        The settings to build, in the order they are built (and validated) and returned.
    ignore : iterable of str
        Names in ``params`` that belong to none of ``kinds`` and are not an error (e.g. ``active``).

    Returns
    -------
    tuple
        ``(kinds[0](...), kinds[1](...), ...)``.

    Raises
    ------
    ParameterError
        If a name in ``params`` is a field of none of ``kinds`` and not in ``ignore``; or from a
        dataclass whose values are out of range (its message names the parameter).

    Examples
    --------
    >>> from fullcar.params import VehicleParams
    >>> from fullcar.plant import PlantSettings
    >>> vehicle, plant = settings_from_parameters({"m": 1600.0, "linear": True}, VehicleParams, PlantSettings)
    >>> vehicle.m, plant.linear
    (1600.0, True)
    """
    names = [{f.name for f in fields(kind)} for kind in kinds]
    unknown = sorted(set(params) - set().union(*names) - set(ignore))
    if unknown:
        taken = ", ".join(kind.__name__ for kind in kinds)
        raise ParameterError(f"unknown parameter(s) {', '.join(unknown)} (not a field of {taken})")
    return tuple(kind(**{n: v for n, v in params.items() if n in own}) for kind, own in zip(kinds, names))
