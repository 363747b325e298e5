"""FMI 3.0 test slave with direct feedthrough, one input and one output per type.

y = k*u (Float64), m2 = 2*m (Int32), nflag = not flag (Boolean), s2 = s + s (String),
l2 = 2*l (Int64), w2 = w + 1 (UInt64), e2 = 3 - e (Enumeration Phase: the other phase).
The outputs are computed in their getters from the current inputs, so they change as soon
as an input is set, without a step. Inputs whose result leaves its type's range are the
caller's mistake (pythonfmu3 wraps Int32 and UInt64 silently).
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


class MasterTest3Gain(Fmi3Slave):
    """Static gain for the FMI 3.0 master tests."""

    # Output -> the variables it depends on (see master3_test_source.py).
    dependencies = {"y": ("k", "u"), "m2": ("m",), "nflag": ("flag",), "s2": ("s",), "l2": ("l",),
                    "w2": ("w",), "e2": ("e",)}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.k = 1.0
        self.u = 0.0
        self.m = 0
        self.flag = False
        self.s = ""
        self.l = 0
        self.w = 0
        self.e = 1
        inp = dict(causality=Fmi3Causality.input, variability=Fmi3Variability.discrete)
        out = dict(causality=Fmi3Causality.output, initial=Fmi3Initial.calculated)
        out_d = dict(out, variability=Fmi3Variability.discrete)
        phase = EnumerationType("Phase", values=Phase)
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("k", causality=Fmi3Causality.parameter, variability=Fmi3Variability.tunable))
        self.register_variable(Float64("u", causality=Fmi3Causality.input))
        self.register_variable(Float64("y", **out, getter=lambda: self.k * self.u))
        self.register_variable(Int32("m", **inp))
        self.register_variable(Int32("m2", **out_d, getter=lambda: 2 * self.m))
        self.register_variable(Boolean("flag", **inp))
        self.register_variable(Boolean("nflag", **out_d, getter=lambda: not self.flag))
        self.register_variable(String("s", **inp))
        self.register_variable(String("s2", **out_d, getter=lambda: self.s + self.s))
        self.register_variable(Int64("l", **inp))
        self.register_variable(Int64("l2", **out_d, getter=lambda: 2 * self.l))
        self.register_variable(UInt64("w", **inp))
        self.register_variable(UInt64("w2", **out_d, getter=lambda: self.w + 1))
        self.register_variable(_ScalarEnumeration("e", **inp), var_type=phase)
        self.register_variable(_ScalarEnumeration("e2", **out_d, getter=lambda: 3 - self.e), var_type=phase)

    def do_step(self, current_time, step_size):
        self.time = current_time + step_size
        return True

    def _get_fmu_state(self):
        return {name: getattr(self, name) for name in ("time", "k", "u", "m", "flag", "s", "l", "w", "e")}

    def _set_fmu_state(self, state):
        for name, value in state.items():
            setattr(self, name, value)
