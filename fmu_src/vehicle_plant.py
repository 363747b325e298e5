"""VehiclePlant FMU: the 7-DOF full vehicle (nonlinear, or linearized with ``linear``).

Inputs road z01..z04 [m] and actuator forces u1..u4 [N]; outputs displacements, velocities,
accelerations, suspension deflections and rates, and tire forces. Physics: ``fullcar``.
"""
from pythonfmu import Fmi2Slave

from fullcar.binding import attach
from fullcar.cores import PlantCore


class VehiclePlant(Fmi2Slave):
    """Full-vehicle suspension plant (Likaj et al., 7 DOF)."""

    description = "7-DOF full-vehicle suspension plant (nonlinear tires, springs and dampers)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.binding = attach(self, PlantCore())

    def do_step(self, current_time, step_size):
        return self.binding.do_step(current_time, step_size)
