"""PassiveController FMU: zero actuator force, with LqgController's exact interface.

It accepts and validates the same parameters, so a system swaps one for the other with no
other change.
"""
from fullcar.fmi.slave import FullcarSlave


class PassiveController(FullcarSlave):
    """Passive suspension: the actuators apply no force."""

    description = "Passive suspension (zero actuator force); interface identical to LqgController"
    core_path = "sampled:PassiveCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
