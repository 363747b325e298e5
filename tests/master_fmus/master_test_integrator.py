"""Test slave without direct feedthrough: x(t+h) = x(t) + h*u, u held over the step.

That is the exact integral of a held input, so a loop x' = k*x through a gain runs the
scheme x_{n+1} = (1 + k*h) x_n.
"""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class MasterTestIntegrator(Fmi2Slave):
    """Integrator for the master tests."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x0 = 1.0
        self.u = 0.0
        self.x = 1.0
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def enter_initialization_mode(self):
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.u
        return True
