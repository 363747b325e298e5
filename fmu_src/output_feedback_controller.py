"""OutputFeedbackController FMU: optimal static output feedback u = -Kc y on LqgController's sensors.

Reads zr1..zr4, acc5, v6, v7 (the same sensors, so it swaps in for LqgController with no other
change) and commands u1..u4 [N]. Kc minimizes the same expected cost J as the LQG design, on the
same sampled design model, road model and sensor noise (``fullcar.feedback``); it is computed at
initialization (a few tenths of a second), and an initialization whose design finds no
stabilizing gain is refused with the reason.
"""
from fullcar.fmi.slave import FullcarSlave


class OutputFeedbackController(FullcarSlave):
    """Active suspension controller: static output feedback minimizing the LQG cost J."""

    description = "Sampled optimal static output feedback active suspension controller (LqgController's sensors)"
    core_path = "output_feedback:OutputFeedbackCore"  # fullcar.fmi.cores: imported at instantiation, after the requirement check
