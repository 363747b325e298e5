"""Test slave that fails on purpose, to test error reporting and cleanup.

do_step raises once the step starts at or after ``fail_time`` (pythonfmu answers
fmi2Fatal) and returns False once it starts at or after ``refuse_time`` (a non-fatal
failure status).
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class MasterTestFaulty(Fmi2Slave):
    """Fails on purpose."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_time = 1e300
        self.refuse_time = 1e300
        self.y = 0.0
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("refuse_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time:
            raise RuntimeError(f"deliberate failure at t={current_time}")
        if current_time >= self.refuse_time:
            self.log(f"refusing the step at t={current_time}")
            return False
        self.y = current_time + step_size
        return True
