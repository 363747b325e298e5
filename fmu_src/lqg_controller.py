"""LqgController FMU: sampled LQR + Kalman filter, designed at initialization.

Reads the sensors a car can have (zr1..zr4, acc5, v6, v7) and commands u1..u4 [N].
The design (``fullcar.design``) uses the FMU's own parameters: weights, vehicle data,
sample period, road model, sensor noise and actuator limit.
"""
from pythonfmu import Fmi2Slave

from fullcar.binding import attach
from fullcar.cores import LqgCore


class LqgController(Fmi2Slave):
    """Active suspension controller: discrete LQG on the linearized vehicle and road model."""

    description = "Sampled LQG active suspension controller (LQR + Kalman filter with road shaping filter)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.binding = attach(self, LqgCore())

    def do_step(self, current_time, step_size):
        return self.binding.do_step(current_time, step_size)
