"""RoadInput FMU: road elevation under the four wheels.

Profiles zero, white_noise, iso8608, bump and sine (``fullcar.road``); rear wheels see
the front track delayed by wheelbase / speed. Seeded and reproducible.
"""
from fullcar.fmi.slave import FullcarSlave


class RoadInput(FullcarSlave):
    """Road excitation z01..z04 for the full-vehicle plant."""

    description = "Road profile under the four wheels (white noise, ISO 8608, bump, sine, zero)"
    core_path = "road:RoadCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
