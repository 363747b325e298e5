"""LqrController FMU: full-state sampled LQR, the ideal the other controllers are measured against.

Inputs: the 14 plant states z1..z7, v1..v7 (plant outputs) and the road elevations z01..z04
under the wheels (RoadInput outputs); outputs u1..u4 [N] and saturated_samples.

Why the road is an input. LqgController's cost J weights the tire deflection z_i - z0_i,
and its design model carries the road as four shaping-filter states; its regulator gain K
(``fullcar.design.lqr_gain``) acts on all 18 states. Full-state feedback with "the same cost J
and sampled-data design" is that very K with the true state in place of the Kalman estimate,
so u = -K (x, z0) needs z0. The alternative, a design on the vehicle-only model, cannot weight
tire deflection except as z_i (it would be a different J) and is not the LQG's regulator, so
J(LQR) <= J(LQG) would not hold by construction. The road here is measured, not previewed: only
its present value under each wheel (what the plant's tire deflection z_i - z0_i needs; a car
could estimate it from the wheel and tire states). The sensor noise parameters are accepted
(so scenarios written for LqgController run unchanged) and unused: the state is exact.
The gain is designed at initialization from the FMU's parameters (``fullcar.design.design_lqr``).
"""
from fullcar.fmi.slave import FullcarSlave


class LqrController(FullcarSlave):
    """Active suspension controller: discrete full-state LQR on the vehicle state and road."""

    description = "Sampled full-state LQR active suspension controller (vehicle state and road under the wheels)"
    core_path = "lqr:LqrCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
