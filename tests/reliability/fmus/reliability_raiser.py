"""Test slave that raises a Python exception on purpose (pythonfmu 0.7 frees the instance then)."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class ReliabilityRaiser(Fmi2Slave):
    """Raises in do_step once the step starts at or after ``raise_time``."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.raise_time = 1e300
        self.y = 0.0
        self.register_variable(Real("raise_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if current_time >= self.raise_time:
            raise RuntimeError(f"deliberate exception at t={current_time}")
        self.y = current_time + step_size
        return True
