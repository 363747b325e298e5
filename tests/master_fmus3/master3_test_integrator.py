"""FMI 3.0 test slave without direct feedthrough: x(t+h) = x(t) + h*u, u held over the step.

That is the exact integral of a held input (forward Euler is exact for x' = u under a
zero-order hold), so a loop x' = k*x through a gain runs the scheme x_{n+1} = (1 + k*h) x_n.
Until initialization ends x reads x0, so x0 may be set up to fmi3ExitInitializationMode.
"""
from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability, Float64


class MasterTest3Integrator(Fmi3Slave):
    """Integrator for the FMI 3.0 master tests."""

    dependencies = {"x": ("x0",)}  # see master3_test_source.py

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.x0 = 1.0
        self.u = 0.0
        self._x = 1.0
        self._started = False
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("x0", causality=Fmi3Causality.parameter, variability=Fmi3Variability.fixed))
        self.register_variable(Float64("u", causality=Fmi3Causality.input))
        self.register_variable(Float64("x", causality=Fmi3Causality.output, initial=Fmi3Initial.calculated,
                                       getter=lambda: self._x if self._started else self.x0))

    def exit_initialization_mode(self):
        self._x = self.x0
        self._started = True

    def do_step(self, current_time, step_size):
        self._x = self._x + step_size * self.u
        self.time = current_time + step_size
        return True

    def _get_fmu_state(self):
        return {"time": self.time, "x0": self.x0, "u": self.u, "x": self._x, "started": self._started}

    def _set_fmu_state(self, state):
        self.time, self.x0, self.u = state["time"], state["x0"], state["u"]
        self._x, self._started = state["x"], state["started"]
