"""Test slave: output y(t) = offset + slope * t, plus a step counter and its parity.

No inputs, so no direct feedthrough. ``t`` is the end of the last step (the start
time before the first step), so after each step y equals f(current_time + step_size).
``reads`` counts how often it has been read: an output that never settles.
"""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class MasterTestSource(Fmi2Slave):
    """Ramp source for the master tests."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.slope = 2.0
        self.offset = 1.0
        self.t = 0.0
        self.n = 0
        self._reads = 0
        self.register_variable(Real("slope", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("offset", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    getter=lambda: self.offset + self.slope * self.t))
        self.register_variable(Integer("n", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: self.n % 2 == 1))
        self.register_variable(Real("reads", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    getter=self._read))

    def _read(self):
        self._reads += 1
        return float(self._reads)

    def setup_experiment(self, start_time, stop_time, tolerance):
        self.t = start_time

    def do_step(self, current_time, step_size):
        self.t = current_time + step_size
        self.n += 1
        return True
