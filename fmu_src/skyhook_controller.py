"""SkyhookController FMU: Karnopp skyhook and groundhook damping at each corner.

Reads v1..v7 and vr1..vr4 (plant outputs) and commands
u_i = c_sky (v5 + x_i v6 + y_i v7) - c_ground v_i [N], ideal (``mode = active``) or clipped to
what a variable damper can give (``mode = semi_active``: u_i vr_i >= 0, |u_i| <= c_max |vr_i|).
Signs and the power argument: ``fullcar.skyhook``. It also accepts LqgController's parameters
(unused except u_max and sample_period), so it swaps into systems and scenarios written for it.
"""
from fullcar.fmi.slave import FullcarSlave


class SkyhookController(FullcarSlave):
    """Skyhook/groundhook suspension control, active or semi-active."""

    description = "Sampled skyhook/groundhook suspension controller, active or semi-active"
    core_path = "skyhook:SkyhookCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
