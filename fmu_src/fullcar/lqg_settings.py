"""The settings of the LQG controller family and the sensors it reads.

Apart from the design (``fullcar.design``, which needs python-control) because every controller
FMU declares and checks these settings, also those that design nothing (PassiveController,
SkyhookController).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .params import ParameterError
from .road import ISO8608_N0 as ISO_N0

SENSOR_NAMES: tuple[str, ...] = ("zr1", "zr2", "zr3", "zr4", "acc5", "v6", "v7")


@dataclass(frozen=True)
class LqgSettings:
    """Weights, sampling, design road model, noise and actuator limit of the LQG controller.

    Sensor noise values are standard deviations of the sampled measurement noise.
    """

    q1: float = 0.1  # weight on body heave acceleration^2 [1/(m/s2)^2 per s]
    q2: float = 9.0  # weight on each suspension deflection^2
    q3: float = 3600.0  # weight on each tire deflection^2
    q4: float = 2.25e-6  # weight on each actuator force^2
    sample_period: float = 1e-3  # [s]
    speed: float = 20.0  # [m/s] speed of the design road model
    road_roughness: float = 256e-6  # [m^3] Gd(n0) of the design road model (ISO 8608 class C)
    road_cutoff: float = 0.01  # [cycles/m] corner n_c of the road shaping filter
    noise_zr: float = 1e-4  # [m] suspension deflection sensor
    noise_acc: float = 0.05  # [m/s2] body heave accelerometer
    noise_rate: float = 1e-3  # [rad/s] pitch and roll rate gyros
    u_max: float = 5000.0  # [N] actuator force limit (saturation)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise ParameterError(f"parameter {f.name} = {value!r} is not a finite number")
            if f.name in ("q1", "q2", "q3") and value < 0.0:
                raise ParameterError(f"parameter {f.name} = {value!r} must be >= 0")
            if f.name not in ("q1", "q2", "q3") and value <= 0.0:
                raise ParameterError(f"parameter {f.name} = {value!r} must be > 0")
            if abs(value) > 1e12:
                # beyond this the discretization overflows and the error would name something else
                raise ParameterError(f"parameter {f.name} = {value!r} is implausibly large (> 1e12)")

    @property
    def road_intensity(self) -> float:
        """White-noise intensity W [m^2/s] of the road shaping filter at the design speed."""
        return 2.0 * math.pi**2 * self.road_roughness * ISO_N0**2 * self.speed

    @property
    def road_corner(self) -> float:
        """Corner wc [rad/s] of the road shaping filter."""
        return 2.0 * math.pi * self.speed * self.road_cutoff
