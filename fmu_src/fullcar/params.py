"""Vehicle parameters: the one place where names, paper defaults, units and meaning live.

Defaults are Tables 1 and 2 of Likaj et al., "Design and control of full vehicle
suspension system", in SI units. Front-axle coefficients serve corners 1 and 2, rear-axle
coefficients corners 3 and 4 (the equalities under Table 2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

GRAVITY = 9.80665


class ParameterError(ValueError):
    """A parameter value is outside its physical range."""


@dataclass(frozen=True)
class ParamInfo:
    """Metadata of one vehicle parameter."""

    name: str
    default: float
    unit: str
    description: str
    positive: bool = True  # strictly positive; else only non-negative


# Order matters only for display; lookups are by name.
PARAMETER_TABLE: tuple[ParamInfo, ...] = (
    ParamInfo("m1", 40.0, "kg", "unsprung mass of each front wheel (corners 1, 2)"),
    ParamInfo("m2", 35.5, "kg", "unsprung mass of each rear wheel (corners 3, 4)"),
    ParamInfo("m", 1460.0, "kg", "sprung (body) mass"),
    ParamInfo("J6", 2460.0, "kg.m2", "body pitch moment of inertia (the paper's I6)"),
    ParamInfo("J7", 460.0, "kg.m2", "body roll moment of inertia (the paper's I7)"),
    ParamInfo("a", 1.8, "m", "distance from the centre of gravity to the front axle"),
    ParamInfo("b", 1.0, "m", "distance from the centre of gravity to the rear axle"),
    ParamInfo("s", 0.75, "m", "half track: lateral distance from the centre of gravity to each wheel"),
    ParamInfo("a11", 80000.0, "N/m", "front tire stiffness, linear term"),
    ParamInfo("a12", 40000.0, "N/m2", "front tire stiffness, quadratic term", positive=False),
    ParamInfo("a13", 20000.0, "N/m3", "front tire stiffness, cubic term (softening)", positive=False),
    ParamInfo("a31", 80000.0, "N/m", "rear tire stiffness, linear term"),
    ParamInfo("a32", 40000.0, "N/m2", "rear tire stiffness, quadratic term", positive=False),
    ParamInfo("a33", 20000.0, "N/m3", "rear tire stiffness, cubic term (softening)", positive=False),
    ParamInfo("c11", 30000.0, "N/m", "front spring stiffness, linear term"),
    ParamInfo("c12", 6000.0, "N/m3", "front spring stiffness, cubic term", positive=False),
    ParamInfo("c31", 30000.0, "N/m", "rear spring stiffness, linear term"),
    ParamInfo("c32", 6000.0, "N/m3", "rear spring stiffness, cubic term", positive=False),
    ParamInfo("k11", 4000.0, "N.s/m", "front damper, linear coefficient"),
    ParamInfo("k12", 800.0, "N.s2/m2", "front damper, quadratic coefficient", positive=False),
    ParamInfo("k31", 4000.0, "N.s/m", "rear damper, linear coefficient"),
    ParamInfo("k32", 800.0, "N.s2/m2", "rear damper, quadratic coefficient", positive=False),
)

PARAMETER_INFO: dict[str, ParamInfo] = {p.name: p for p in PARAMETER_TABLE}
PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in PARAMETER_TABLE)


def check_value(name: str, value: Any) -> float:
    """Return ``value`` as float if it is a valid value of parameter ``name``.

    Raises
    ------
    ParameterError
        If the value is not a finite number in the parameter's range.
    """
    info = PARAMETER_INFO[name]
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"parameter {name} = {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"parameter {name} = {value!r} is not finite")
    if info.positive and x <= 0.0:
        raise ParameterError(f"parameter {name} = {x!r} must be > 0 [{info.unit}]")
    if x < 0.0:
        raise ParameterError(f"parameter {name} = {x!r} must be >= 0 [{info.unit}]")
    if abs(x) > 1e12:
        raise ParameterError(f"parameter {name} = {x!r} is implausibly large [{info.unit}]")
    return x


@dataclass(frozen=True)
class VehicleParams:
    """Full-vehicle parameters (defaults: the paper's Tables 1 and 2, SI units).

    Examples
    --------
    >>> p = VehicleParams(m=1600.0)
    >>> p.wheelbase
    2.8
    """

    m1: float = PARAMETER_INFO["m1"].default
    m2: float = PARAMETER_INFO["m2"].default
    m: float = PARAMETER_INFO["m"].default
    J6: float = PARAMETER_INFO["J6"].default
    J7: float = PARAMETER_INFO["J7"].default
    a: float = PARAMETER_INFO["a"].default
    b: float = PARAMETER_INFO["b"].default
    s: float = PARAMETER_INFO["s"].default
    a11: float = PARAMETER_INFO["a11"].default
    a12: float = PARAMETER_INFO["a12"].default
    a13: float = PARAMETER_INFO["a13"].default
    a31: float = PARAMETER_INFO["a31"].default
    a32: float = PARAMETER_INFO["a32"].default
    a33: float = PARAMETER_INFO["a33"].default
    c11: float = PARAMETER_INFO["c11"].default
    c12: float = PARAMETER_INFO["c12"].default
    c31: float = PARAMETER_INFO["c31"].default
    c32: float = PARAMETER_INFO["c32"].default
    k11: float = PARAMETER_INFO["k11"].default
    k12: float = PARAMETER_INFO["k12"].default
    k31: float = PARAMETER_INFO["k31"].default
    k32: float = PARAMETER_INFO["k32"].default

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, check_value(f.name, getattr(self, f.name)))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "VehicleParams":
        """Build from a mapping of parameter names; unknown names are an error."""
        unknown = sorted(set(values) - set(PARAMETER_NAMES))
        if unknown:
            raise ParameterError(f"unknown vehicle parameter(s): {', '.join(unknown)}")
        return cls(**dict(values))

    def as_dict(self) -> dict[str, float]:
        """Parameter values by name."""
        return {name: getattr(self, name) for name in PARAMETER_NAMES}

    def with_values(self, **changes: float) -> "VehicleParams":
        """A copy with some values changed (validated)."""
        return replace(self, **changes)

    @property
    def wheelbase(self) -> float:
        """Distance between the axles, a + b [m]."""
        return self.a + self.b

    def static_wheel_loads(self) -> tuple[float, float, float, float]:
        """Static vertical tire load of corners 1..4 [N] (body weight split by the lever rule)."""
        front = self.m * GRAVITY * self.b / self.wheelbase / 2.0 + self.m1 * GRAVITY
        rear = self.m * GRAVITY * self.a / self.wheelbase / 2.0 + self.m2 * GRAVITY
        return (front, front, rear, rear)
