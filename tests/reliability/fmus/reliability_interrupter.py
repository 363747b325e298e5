"""Test slave that receives a Ctrl-C (SIGINT) while its do_step runs, as a host's FMU does most of the time.

At the step that starts at ``interrupt_time`` it sends SIGINT to its own process and goes on
computing, so Python's KeyboardInterrupt is raised inside do_step, in pythonfmu's call.
"""
import os
import signal

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class ReliabilityInterrupter(Fmi2Slave):
    """Interrupts its own process once."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.interrupt_time = 1e300
        self.y = 0.0
        self.register_variable(Real("interrupt_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if abs(current_time - self.interrupt_time) < 0.5 * step_size:
            os.kill(os.getpid(), signal.SIGINT)
            total = 0
            for i in range(100000):  # the handler runs between these bytecodes
                total += i
        self.y = current_time + step_size
        return True
