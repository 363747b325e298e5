"""Test slave with direct feedthrough: y = k*u, m2 = 2*m, nflag = not flag.

The outputs are computed in their getters from the current inputs, so they change
as soon as an input is set, without a step.
"""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class MasterTestGain(Fmi2Slave):
    """Static gain for the master tests."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        self.m = 0
        self.flag = False
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    getter=lambda: self.k * self.u))
        self.register_variable(Integer("m", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("m2", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: 2 * self.m))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("nflag", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                       variability=Fmi2Variability.discrete,
                                       getter=lambda: not self.flag))

    def do_step(self, current_time, step_size):
        return True
