"""FMI 3.0 test slave: y(t) = b + a*t, and a step counter n in every type pythonfmu3 can declare.

No inputs, so no direct feedthrough. ``time`` is the end of the last step: after each step
y = b + a*(current_time + step_size). pythonfmu3 0.3.4 does not pass the start time of
fmi3EnterInitializationMode to the slave, so before the first step ``time`` is 0 whatever the
start time; the closed forms below hold for runs that start at t = 0.

After n steps: ``n`` (Int32) = n, ``odd`` (Boolean) = n odd, ``label`` (String) = "step n",
``big`` (Int64) = n * 2**40, ``ubig`` (UInt64) = 2**63 + n, ``phase`` (Enumeration Phase)
= 1 + n % 2. ``reads`` counts how often it has been read: an output that never settles.
"""
from enum import IntEnum

from pythonfmu3 import (Boolean, Enumeration, EnumerationType, Fmi3Causality, Fmi3Initial, Fmi3Slave,
                        Fmi3Variability, Float64, Int32, Int64, String, UInt64)


class _ScalarEnumeration(Enumeration):
    """pythonfmu3 0.3.4's Enumeration lacks the array interface its Int64 get/set use."""

    dimensions = ()

    def size(self, variables):
        return 1


class Phase(IntEnum):
    even = 1
    odd = 2


class MasterTest3Source(Fmi3Slave):
    """Ramp source for the FMI 3.0 master tests."""

    # Output -> the variables it depends on (inputs for ModelStructure/Output, parameters
    # too for InitialUnknown); read by tests/fmu3_helpers.py when it builds the FMU.
    dependencies = {"y": ("a", "b"), "n": (), "odd": (), "label": (), "big": (), "ubig": (),
                    "phase": (), "reads": ()}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.a = 2.0
        self.b = 1.0
        self.n = 0
        self._reads = 0
        calculated = dict(causality=Fmi3Causality.output, initial=Fmi3Initial.calculated)
        discrete = dict(calculated, variability=Fmi3Variability.discrete)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("a", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable))
        self.register_variable(Float64("b", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable))
        self.register_variable(Float64("y", **calculated, getter=lambda: self.b + self.a * self.time))
        self.register_variable(Int32("n", **discrete))
        self.register_variable(Boolean("odd", **discrete, getter=lambda: self.n % 2 == 1))
        self.register_variable(String("label", **discrete, getter=lambda: f"step {self.n}"))
        self.register_variable(Int64("big", **discrete, getter=lambda: self.n * 2**40))
        self.register_variable(UInt64("ubig", **discrete, getter=lambda: 2**63 + self.n))
        self.register_variable(_ScalarEnumeration("phase", **discrete, getter=lambda: 1 + self.n % 2),
                               var_type=EnumerationType("Phase", values=Phase))
        self.register_variable(Float64("reads", **calculated, getter=self._read))

    def _read(self):
        self._reads += 1
        return float(self._reads)

    def do_step(self, current_time, step_size):
        self.time = current_time + step_size
        self.n += 1
        return True

    # pythonfmu3's default state calls every getter (``reads`` would count) and keeps no
    # unregistered attribute: the state is written out instead.
    def _get_fmu_state(self):
        return {"time": self.time, "a": self.a, "b": self.b, "n": self.n, "reads": self._reads}

    def _set_fmu_state(self, state):
        self.time, self.a, self.b, self.n, self._reads = (
            state["time"], state["a"], state["b"], state["n"], state["reads"])
