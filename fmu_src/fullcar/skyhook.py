"""Karnopp's skyhook and groundhook damping at each corner, ideal (active) or semi-active.

Signs, from DESIGN.md's convention: the actuator force ``u_i`` acts in parallel with spring i
with the spring force's sign, ``Fc_i = spring + damper + u_i``, the body feels
``m z5'' = -sum Fc_i`` (and the matching pitch and roll moments) and wheel i feels
``m_i z_i'' = Fc_i - Ft_i``. So

* **skyhook** (a damper from the body to the sky, force ``-c_sky v_body_i`` on the body at corner
  i, with ``v_body_i = v5 + x_i v6 + y_i v7`` the corner's body velocity) is ``u_i = +c_sky v_body_i``;
* **groundhook** (a damper from the wheel to the ground, force ``-c_ground v_i`` on wheel i) is
  ``u_i = -c_ground v_i``;

and the law is their sum, ``u_i = c_sky v_body_i - c_ground v_i``.

Power: by virtual work the forces u do the work ``-T' u`` on the coordinates, so the power they
put into the vehicle is ``P = -sum u_i vr_i`` with ``vr_i`` the suspension deflection rate (a
passive damper, force ``k vr_i``, has ``u_i vr_i = k vr_i^2 >= 0``: it takes power out). A
semi-active device (a variable damper in parallel with the passive one) can only take power
out: ``u_i vr_i >= 0``, and ``|u_i| <= c_max |vr_i|`` for its largest damping coefficient
``c_max``. In ``semi_active`` mode the desired force is clipped to that interval (zero when
its sign would inject power); in ``active`` mode it is applied as it is. Both modes clip at
``+-u_max`` (clipping toward zero keeps a force dissipative). (The issue's "force times
deflection rate <= 0" is the same statement for the opposite sign of the force.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .laws import SampledLaw
from .model import N_CORNER, N_DOF, lever_arms
from .params import ParameterError, VehicleParams

SKYHOOK_MODES: tuple[str, ...] = ("active", "semi_active")
# Measurements of the law, named as the plant outputs: velocities and deflection rates.
SKYHOOK_INPUTS: tuple[str, ...] = (tuple(f"v{i + 1}" for i in range(N_DOF))
                                   + tuple(f"vr{i + 1}" for i in range(N_CORNER)))


@dataclass(frozen=True)
class SkyhookSettings:
    """Gains, mode and limits of the skyhook/groundhook controller."""

    c_sky: float = 6000.0  # [N s/m] skyhook damping per corner (about critical for a body corner)
    c_ground: float = 0.0  # [N s/m] groundhook damping per corner
    mode: str = "active"  # "active" (ideal force) or "semi_active" (dissipative only)
    c_max: float = 20000.0  # [N s/m] semi_active: largest damping coefficient of the device
    u_max: float = 5000.0  # [N] actuator force limit (saturation)
    sample_period: float = 1e-3  # [s]

    def __post_init__(self) -> None:
        if self.mode not in SKYHOOK_MODES:
            raise ParameterError(f"parameter mode = {self.mode!r} must be one of {', '.join(SKYHOOK_MODES)}")
        for f in fields(self):
            if f.name == "mode":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ParameterError(f"parameter {f.name} = {value!r} is not a finite number")
            if f.name in ("c_sky", "c_ground") and value < 0.0:
                raise ParameterError(f"parameter {f.name} = {value!r} must be >= 0 [N.s/m]")
            if f.name not in ("c_sky", "c_ground") and value <= 0.0:
                raise ParameterError(f"parameter {f.name} = {value!r} must be > 0")


def skyhook_gain(p: VehicleParams, c_sky: float, c_ground: float) -> np.ndarray:
    """G (4 x 11) with the desired force u = G m, m = (v1..v7, vr1..vr4) (SKYHOOK_INPUTS).

    Examples
    --------
    >>> G = skyhook_gain(VehicleParams(), 1000.0, 0.0)
    >>> G[0, 4:7].tolist()     # corner 1: c_sky * (v5 + a v6 - s v7)
    [1000.0, 1800.0, -750.0]
    """
    x, y = lever_arms(p)
    G = np.zeros((N_CORNER, len(SKYHOOK_INPUTS)))
    for i in range(N_CORNER):
        G[i, 4], G[i, 5], G[i, 6] = c_sky, c_sky * x[i], c_sky * y[i]
        G[i, i] = -c_ground
    return G


def dissipative_clip(u: np.ndarray, vr: np.ndarray, c_max: float) -> np.ndarray:
    """The force closest to ``u`` that a damper of coefficient 0..c_max gives at rates ``vr``.

    Each ``u_i`` is clipped to ``[min(0, c_max vr_i), max(0, c_max vr_i)]``, so ``u_i vr_i >= 0``.
    """
    bound = c_max * np.asarray(vr, dtype=float)
    return np.clip(u, np.minimum(0.0, bound), np.maximum(0.0, bound))


class SkyhookRuntime(SampledLaw):
    """The sampled skyhook/groundhook law with the semi-active clipping and the u_max limit."""

    def __init__(self, p: VehicleParams, s: SkyhookSettings):
        super().__init__(N_CORNER, s.u_max)
        self.settings = s
        self.G = skyhook_gain(p, s.c_sky, s.c_ground)

    def law(self, m: np.ndarray) -> np.ndarray:
        """Desired force for the measurement ``m`` (SKYHOOK_INPUTS order), clipped if semi-active."""
        u = self.G @ m
        if self.settings.mode == "semi_active":
            u = dissipative_clip(u, m[N_DOF:], self.settings.c_max)
        return u
