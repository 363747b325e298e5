"""LqgController FMU: sampled LQR + Kalman filter, designed at initialization.

Reads the sensors a car can have (zr1..zr4, acc5, v6, v7) and commands u1..u4 [N].
The design (``fullcar.design``) uses the FMU's own parameters: weights, vehicle data,
sample period, road model, sensor noise and actuator limit.
"""
from fullcar.fmi.slave import FullcarSlave


class LqgController(FullcarSlave):
    """Active suspension controller: discrete LQG on the linearized vehicle and road model."""

    description = "Sampled LQG active suspension controller (LQR + Kalman filter with road shaping filter)"
    core_path = "lqg:LqgCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
