"""OutputFeedbackController FMU: optimal static output feedback u = -Kc y on LqgController's sensors.

Reads zr1..zr4, acc5, v6, v7 (the same sensors, so it swaps in for LqgController with no other
change) and commands u1..u4 [N]. Kc minimizes the same expected cost J as the LQG design, on the
same sampled design model, road model and sensor noise (``fullcar.feedback``); it is computed at
initialization (a few tenths of a second), and an initialization whose design finds no
stabilizing gain is refused with the reason.
"""
from pythonfmu import Fmi2Slave

from fullcar.binding import attach
from fullcar.cores import OutputFeedbackCore


class OutputFeedbackController(Fmi2Slave):
    """Active suspension controller: static output feedback minimizing the LQG cost J."""

    description = "Sampled optimal static output feedback active suspension controller (LqgController's sensors)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.binding = attach(self, OutputFeedbackCore())

    def do_step(self, current_time, step_size):
        return self.binding.do_step(current_time, step_size)
