"""RoadInput FMU: road elevation under the four wheels.

Profiles zero, white_noise, iso8608, bump and sine (``fullcar.road``); rear wheels see
the front track delayed by wheelbase / speed. Seeded and reproducible.
"""
from pythonfmu import Fmi2Slave

from fullcar.binding import attach
from fullcar.cores import RoadCore


class RoadInput(Fmi2Slave):
    """Road excitation z01..z04 for the full-vehicle plant."""

    description = "Road profile under the four wheels (white noise, ISO 8608, bump, sine, zero)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.binding = attach(self, RoadCore())

    def do_step(self, current_time, step_size):
        return self.binding.do_step(current_time, step_size)
