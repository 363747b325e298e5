"""VehiclePlant FMU: the 7-DOF full vehicle (nonlinear, or linearized with ``linear``).

Inputs road z01..z04 [m] and actuator forces u1..u4 [N]; outputs displacements, velocities,
accelerations, suspension deflections and rates, and tire forces. Physics: ``fullcar``.
"""
from fullcar.fmi.slave import FullcarSlave


class VehiclePlant(FullcarSlave):
    """Full-vehicle suspension plant (Likaj et al., 7 DOF)."""

    description = "7-DOF full-vehicle suspension plant (nonlinear tires, springs and dampers)"
    core_path = "plant:PlantCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
