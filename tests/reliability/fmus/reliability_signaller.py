"""Test slave that sends a chosen signal to its own process while its do_step runs.

At the step that starts at ``signal_time`` it sends signal ``signal_number`` (SIGTERM, SIGHUP,
SIGINT ...) to its own process and goes on computing, as when a service manager or a closed
terminal ends a run while an FMU's Python code is busy.
"""
import os

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class ReliabilitySignaller(Fmi2Slave):
    """Signals its own process once."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.signal_time = 1e300
        self.signal_number = 15
        self.y = 0.0
        self.register_variable(Real("signal_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Integer("signal_number", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if abs(current_time - self.signal_time) < 0.5 * step_size:
            os.kill(os.getpid(), self.signal_number)
            total = 0
            for i in range(100000):  # the handler runs between these bytecodes
                total += i
        self.y = current_time + step_size
        return True
