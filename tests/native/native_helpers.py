"""Low-level FMPy access to native FMUs, FMI 2.0 or 3.0, co-simulation or model exchange.

One class for both FMI versions, with the FMU's log captured, raw statuses returned (no
exception for a refused call) and values set and read by name with the setter of their type.
"""
from __future__ import annotations

import ctypes
import itertools
import math
from ctypes import byref
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Model, FMU2Slave, fmi2Boolean, fmi2EventInfo, fmi2FMUstate, fmi2Integer, fmi2Real,
                       fmi2ValueReference)
from fmpy.fmi3 import (FMU3Model, FMU3Slave, fmi3Boolean, fmi3Byte, fmi3FMUState, fmi3Float64, fmi3Int32,
                       fmi3Int64, fmi3ValueReference)

from harness.cosim.fmi import fmi2_callbacks, keep_libraries_loaded

STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3

keep_libraries_loaded()  # many instances share a library in a test process
_EXTRACTED: dict[tuple, str] = {}
_COUNT = itertools.count()


def extracted(path: Path) -> str:
    """One extraction per FMU file version."""
    stat = Path(path).stat()
    key = (str(Path(path).resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _EXTRACTED:
        _EXTRACTED[key] = extract(str(path))
    return _EXTRACTED[key]


class NativeInstance:
    """An instance of a native FMU with its log in ``log`` (``[STATUS] message`` lines).

    Every call returns the FMI status as an int; refused calls do not raise.
    """

    def __init__(self, path: Path, kind: str = "CoSimulation", name: str = "instance", token: str | None = None,
                 logging_on: bool = True):
        self.path = Path(path)
        self.md = read_model_description(str(path))
        self.version = 2 if self.md.fmiVersion == "2.0" else 3
        self.kind = kind
        name = f"{name}-{next(_COUNT)}"
        self.log: list[str] = []
        self.vars = {v.name: v for v in self.md.modelVariables}
        ident = (self.md.coSimulation or self.md.modelExchange).modelIdentifier
        cls = {(2, "CoSimulation"): FMU2Slave, (2, "ModelExchange"): FMU2Model,
               (3, "CoSimulation"): FMU3Slave, (3, "ModelExchange"): FMU3Model}[(self.version, kind)]
        self.fmu = cls(guid=token if token is not None else self.md.guid, unzipDirectory=extracted(path),
                       modelIdentifier=ident, instanceName=name)
        if self.version == 2:
            self._callbacks = fmi2_callbacks(
                logger=lambda status, category, message: self.log.append(f"[{STATUS[status]}] {message}"))
            try:
                self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
            except Exception:
                self.fmu.component = None
        else:
            def log_message(env, status, category, message):
                self.log.append(f"[{STATUS[status]}] {message.decode('utf-8', 'replace')}")
            try:
                self.fmu.instantiate(loggingOn=logging_on, logMessage=log_message)
            except Exception:
                self.fmu.component = None

    @property
    def ok(self) -> bool:
        """The instance exists (instantiation was not refused)."""
        return bool(self.fmu.component)

    # -- raw calls ----------------------------------------------------------------
    def _f(self, name: str):
        # the raw ctypes function: FMPy's wrapper would raise on a refusal, the tests want its status
        full = ("fmi2" if self.version == 2 else "fmi3") + name
        if full in self.fmu._functions:
            return self.fmu._functions[full]
        function = getattr(self.fmu.dll, full)  # one FMPy did not load for this interface
        function.restype = ctypes.c_int
        return function

    def call(self, name: str, *args) -> int:
        """Call the FMI function ``fmi2<name>`` / ``fmi3<name>`` on the instance; its status."""
        return int(self._f(name)(ctypes.c_void_p(self.fmu.component), *args))

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def set(self, name: str, value) -> int:
        """Set one variable with the setter of its type (Enumeration: the item's value)."""
        var = self.vars[name]
        vr = (fmi2ValueReference if self.version == 2 else fmi3ValueReference) * 1
        if self.version == 2:
            kind = {"Real": ("SetReal", fmi2Real), "Integer": ("SetInteger", fmi2Integer),
                    "Enumeration": ("SetInteger", fmi2Integer), "Boolean": ("SetBoolean", fmi2Boolean)}[var.type]
            return self.call(kind[0], vr(var.valueReference), 1, (kind[1] * 1)(value))
        kind = {"Float64": ("SetFloat64", fmi3Float64), "Int32": ("SetInt32", fmi3Int32),
                "Enumeration": ("SetInt64", fmi3Int64), "Boolean": ("SetBoolean", fmi3Boolean)}[var.type]
        return self.call(kind[0], vr(var.valueReference), 1, (kind[1] * 1)(value), 1)

    def set_many(self, names, values) -> int:
        """Set Real (Float64) variables in one call."""
        n = len(names)
        refs = [self.vr(x) for x in names]
        if self.version == 2:
            return self.call("SetReal", (fmi2ValueReference * n)(*refs), n, (fmi2Real * n)(*values))
        return self.call("SetFloat64", (fmi3ValueReference * n)(*refs), n, (fmi3Float64 * n)(*values), n)

    def get_many(self, names) -> tuple[int, list[float]]:
        """Read Real (Float64) variables in one call: (status, values)."""
        n = len(names)
        refs = [self.vr(x) for x in names]
        out = ((fmi2Real if self.version == 2 else fmi3Float64) * n)()
        if self.version == 2:
            status = self.call("GetReal", (fmi2ValueReference * n)(*refs), n, out)
        else:
            status = self.call("GetFloat64", (fmi3ValueReference * n)(*refs), n, out, n)
        return status, list(out)

    def get(self, name: str):
        """One value with the getter of its type (raises if the call is refused)."""
        var = self.vars[name]
        vr = ((fmi2ValueReference if self.version == 2 else fmi3ValueReference) * 1)(var.valueReference)
        if self.version == 2:
            kind = {"Real": ("GetReal", fmi2Real), "Integer": ("GetInteger", fmi2Integer),
                    "Enumeration": ("GetInteger", fmi2Integer), "Boolean": ("GetBoolean", fmi2Boolean)}[var.type]
            out = (kind[1] * 1)()
            status = self.call(kind[0], vr, 1, out)
        else:
            kind = {"Float64": ("GetFloat64", fmi3Float64), "Int32": ("GetInt32", fmi3Int32),
                    "Enumeration": ("GetInt64", fmi3Int64), "Boolean": ("GetBoolean", fmi3Boolean)}[var.type]
            out = (kind[1] * 1)()
            status = self.call(kind[0], vr, 1, out, 1)
        if status > WARNING:
            raise RuntimeError(f"get {name}: status {STATUS[status]}: {self.log[-3:]}")
        return out[0]

    # -- phases -------------------------------------------------------------------
    def enter_init(self, start: float = 0.0) -> int:
        if self.version == 2:
            status = self.call("SetupExperiment", 0, ctypes.c_double(0.0), ctypes.c_double(start), 0,
                               ctypes.c_double(0.0))
            return max(status, self.call("EnterInitializationMode"))
        return self.call("EnterInitializationMode", 0, ctypes.c_double(0.0), ctypes.c_double(start), 0,
                         ctypes.c_double(0.0))

    def exit_init(self) -> int:
        return self.call("ExitInitializationMode")

    def init(self, start: float = 0.0) -> int:
        return max(self.enter_init(start), self.exit_init())

    def step(self, t: float, h: float) -> int:
        if self.version == 2:
            return self.call("DoStep", ctypes.c_double(t), ctypes.c_double(h), 1)
        flags = [fmi3Boolean() for _ in range(3)]
        last = fmi3Float64()
        return self.call("DoStep", ctypes.c_double(t), ctypes.c_double(h), fmi3Boolean(True), byref(flags[0]),
                         byref(flags[1]), byref(flags[2]), byref(last))

    def terminate(self) -> int:
        return self.call("Terminate")

    def free(self) -> None:
        if self.fmu.component:
            self._f("FreeInstance")(self.fmu.component)
            self.fmu.component = None

    # -- model exchange -------------------------------------------------------------
    def enter_continuous_time(self) -> int:
        """From Event Mode after initialization into Continuous-Time Mode."""
        if self.version == 2:
            info = fmi2EventInfo()
            status = self.call("NewDiscreteStates", byref(info))
        else:
            flags = [fmi3Boolean() for _ in range(5)]
            status = self.call("UpdateDiscreteStates", *[byref(f) for f in flags], byref(fmi3Float64()))
        return max(status, self.call("EnterContinuousTimeMode"))

    def set_states(self, x) -> int:
        n = len(x)
        return self.call("SetContinuousStates", ((fmi2Real if self.version == 2 else fmi3Float64) * n)(*x), n)

    def derivatives(self, n: int = 14) -> tuple[int, list[float]]:
        out = ((fmi2Real if self.version == 2 else fmi3Float64) * n)()
        status = self.call("GetDerivatives" if self.version == 2 else "GetContinuousStateDerivatives", out, n)
        return status, list(out)

    # -- FMU state -----------------------------------------------------------------
    def get_state(self):
        state = (fmi2FMUstate if self.version == 2 else fmi3FMUState)()
        status = self.call("GetFMUstate" if self.version == 2 else "GetFMUState", byref(state))
        assert status == OK, self.log[-3:]
        return state

    def set_state(self, state) -> int:
        return self.call("SetFMUstate" if self.version == 2 else "SetFMUState", state)

    def free_state(self, state) -> int:
        return self.call("FreeFMUstate" if self.version == 2 else "FreeFMUState", byref(state))

    def serialize(self, state) -> bytes:
        size = ctypes.c_size_t()
        v2 = self.version == 2
        assert self.call("SerializedFMUstateSize" if v2 else "SerializedFMUStateSize", state, byref(size)) == OK
        buf = ((ctypes.c_char if v2 else fmi3Byte) * size.value)()
        assert self.call("SerializeFMUstate" if v2 else "SerializeFMUState", state, buf, size) == OK
        return bytes(buf)

    def deserialize(self, data: bytes):
        """(status, state) of deserializing ``data``."""
        state = (fmi2FMUstate if self.version == 2 else fmi3FMUState)()
        byte = ctypes.c_char if self.version == 2 else fmi3Byte
        buf = (byte * max(1, len(data))).from_buffer_copy(data or b"\0")
        name = "DeSerializeFMUstate" if self.version == 2 else "DeserializeFMUState"
        status = self.call(name, buf, ctypes.c_size_t(len(data)), byref(state))
        return status, state


def relative_rms(a, b) -> float:
    """RMS of ``a - b`` over the RMS of ``b`` (0 when both are zero)."""
    import numpy as np

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ref = math.sqrt(float(np.mean(b * b)))
    err = math.sqrt(float(np.mean((a - b) ** 2)))
    return 0.0 if ref == 0.0 and err == 0.0 else err / (ref if ref > 0 else 1.0)
