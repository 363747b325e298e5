"""PassiveController FMU: zero actuator force, with LqgController's exact interface.

It accepts and validates the same parameters, so a system swaps one for the other with no
other change.
"""
from pythonfmu import Fmi2Slave

from fullcar.binding import attach
from fullcar.cores import PassiveCore


class PassiveController(Fmi2Slave):
    """Passive suspension: the actuators apply no force."""

    description = "Passive suspension (zero actuator force); interface identical to LqgController"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.binding = attach(self, PassiveCore())

    def do_step(self, current_time, step_size):
        return self.binding.do_step(current_time, step_size)
