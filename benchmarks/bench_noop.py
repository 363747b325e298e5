"""An FMU that does nothing (built by the floor benchmark): what pythonfmu's glue costs per call."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BenchNoop(Fmi2Slave):
    """Does nothing: what pythonfmu's C++ glue costs per call."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range(40):
            setattr(self, f"u{i}", 0.0)
            self.register_variable(Real(f"u{i}", causality=Fmi2Causality.input))
        for i in range(40):
            setattr(self, f"y{i}", 0.0)
            self.register_variable(Real(f"y{i}", causality=Fmi2Causality.output))
        zeros = [0.0] * 80
        self.get_real = lambda vrs: zeros[:len(vrs)]
        self.set_real = lambda vrs, values: None

    def do_step(self, current_time, step_size):
        return True
