"""Binds a model core to a pythonfmu slave: variables, FMI call order, errors, FMU state.

pythonfmu 0.7's glue code turns a Python exception into fmi2Fatal and, worse, frees the
Python instance while doing so (``handle_py_exception`` calls ``cleanPyObject``): the next
call on that instance dereferences freed memory and can crash the host. So no exception
may leave this module. Every refusal is logged with status Error and a message naming
the variable or the cause, and then:

- a refused ``fmi2Set*`` keeps the previous, valid value; the instance will not step
  (``fmi2DoStep`` returns Discard, logging why) until the variable gets a valid value;
- a refused initialization (e.g. a controller design that is not stabilizing) makes
  every later ``fmi2DoStep`` return Discard with the reason;
- a refused ``fmi2DoStep`` returns Discard and leaves the state at the start of the step;
- a get or set on an unknown value reference is logged and ignored (NaN for a Real get);
- a refused ``fmi2SetFMUstate`` (a state of another FMU, or content this FMU can never be in:
  ``check_state``) keeps the instance as it was; bytes that are not a state deserialize to a
  state that ``fmi2SetFMUstate`` refuses, naming why (``fullcar.fmu_state``).

Fast paths. pythonfmu's own ``get_real``/``set_real`` call one Python getter or setter per
variable; a master calls them every step. So a get that asks only for outputs of one type
is answered from the core's ``output_values()`` list, indexed by value reference, and a
set of Real inputs without a range goes to the core's ``input_setter`` once its values are
checked finite; both remember what they worked out per list of value references. Anything else (another reference, a non-finite value, a failing output,
after terminate) takes the checked path above, which refuses and logs as described.

A host that wants the refusal as a status must watch for log messages with status Error
(the fullcar harness does; FMPy forwards them when instantiated with ``loggingOn``).
"""
from __future__ import annotations

import math
from operator import itemgetter
from typing import Any, Callable

from . import fmu_state
from .fmu_state import StateRefused
from .interface import Var

_FALLBACK = {"Real": float("nan"), "Integer": 0, "Boolean": False, "String": ""}
_PLAN_CACHE = 64  # reference lists remembered per FMI function (a master uses a few, every step)


class CallRefused(Exception):
    """An FMI call was refused; the message says why."""


def _coerce(var: Var, value: Any) -> Any:
    """Check an incoming value against the variable's type and range."""
    if var.type == "Real":
        x = float(value)
        if not math.isfinite(x):
            raise CallRefused(f"{var.name} = {value!r} is not finite")
        if var.min is not None and x < var.min:
            raise CallRefused(f"{var.name} = {x!r} is below its minimum {var.min!r}")
        if var.max is not None and x > var.max:
            raise CallRefused(f"{var.name} = {x!r} is above its maximum {var.max!r}")
        return x
    if var.type == "Integer":
        return int(value)
    if var.type == "Boolean":
        return bool(value)
    return str(value)


class Binding:
    """The FMI-facing side of a core (see ``fullcar.cores``) inside a pythonfmu slave."""

    def __init__(self, slave: Any, core: Any):
        # pythonfmu types are imported here so the physics package never needs pythonfmu
        from pythonfmu import Boolean, Integer, Real, String
        from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability

        self.slave = slave
        self.core = core
        self.phase = "instantiated"
        self.time = 0.0
        self._error_status = Fmi2Status.error
        self.refused: dict[str, str] = {}  # variable -> why its last value was refused
        self.failure: str | None = None  # why initialization failed, if it did
        kinds = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}
        for var in core.variables:
            initial = Fmi2Initial.calculated if var.causality == "output" else None
            getter = self._getter(var)
            setter = None if var.causality == "output" else self._setter(var)
            slave.register_variable(kinds[var.type](
                var.name, causality=Fmi2Causality[var.causality],
                variability=Fmi2Variability[var.resolved_variability], initial=initial,
                description=var.description or None, getter=getter, setter=setter))
        for kind in ("Real", "Integer", "Boolean", "String"):
            for verb in ("get", "set"):
                name = f"{verb}_{kind.lower()}"
                setattr(slave, name, self._safe_access(getattr(slave, name), kind))
        self._install_fast_paths(slave)

    # -- logging -----------------------------------------------------------------
    def refuse(self, message: str) -> None:
        """Log ``message`` with status Error, so the host sees why the call failed."""
        # the host's logger takes the message as a printf format: a '%' in a quoted value
        # would make it read arguments that are not there (a crash with '%s%n')
        text = f"{self.slave.instance_name}: {message}".replace("%", "%%")
        self.slave.log(text, self._error_status)

    def _guard(self, what: str, fn: Callable[[], Any], fallback: Any = None) -> Any:
        try:
            return fn()
        except Exception as exc:  # nothing may propagate into pythonfmu's glue (see module doc)
            self.refuse(f"{what}: {exc}")
            return fallback

    # -- variables ---------------------------------------------------------------
    def _getter(self, var: Var) -> Callable[[], Any]:
        core, name = self.core, var.name
        if var.causality != "output":
            return lambda: core.values[name]
        fallback = _FALLBACK[var.type]

        def get_output() -> Any:
            try:
                return core.output(name)
            except Exception as exc:
                self.refuse(f"get {name}: {exc}")
                return fallback
        return get_output

    def _setter(self, var: Var) -> Callable[[Any], None]:
        def set_value(value: Any) -> None:
            # a call in the wrong phase is refused but changes nothing, so it does not block stepping
            if self.phase == "terminated":
                self.refuse(f"set {var.name}: refused after terminate")
                return
            if self.phase == "stepping" and var.causality == "parameter" and var.resolved_variability == "fixed":
                self.refuse(f"set {var.name}: a fixed parameter cannot change after initialization; "
                            f"kept at {self.core.values[var.name]!r}")
                return
            try:
                self.core.set_value(var.name, _coerce(var, value))
            except Exception as exc:
                self.refused[var.name] = f"{exc} (value refused, {var.name} kept at {self.core.values[var.name]!r})"
                self.refuse(f"set {var.name}: {self.refused[var.name]}")
                return
            self.refused.pop(var.name, None)
        return set_value

    def _safe_access(self, original: Callable, kind: str) -> Callable:
        """Wrap pythonfmu's get_*/set_* so that unknown or mistyped references are refused, not raised."""
        fallback = _FALLBACK[kind]

        def access(vrs, *values):
            try:
                return original(vrs, *values)
            except Exception as exc:
                self.refuse(f"{original.__name__} on value references {list(vrs)}: {exc!r}")
                return None if values else [fallback] * len(vrs)
        return access

    def _install_fast_paths(self, slave: Any) -> None:
        """Route gets of outputs and sets of plain Real inputs around the per-variable path."""
        core = self.core
        vr_of = {v.name: vr for vr, v in slave.vars.items()}
        output_values = getattr(core, "output_values", None)
        if output_values is not None:
            outputs = [v for v in core.variables if v.causality == "output"]
            for kind in ("Real", "Integer"):
                positions = {vr_of[v.name]: i for i, v in enumerate(outputs) if v.type == kind}
                if positions:
                    name = f"get_{kind.lower()}"
                    setattr(slave, name, self._fast_get(output_values, positions, getattr(slave, name)))
        inputs = {vr_of[v.name]: v.name for v in core.variables
                  if v.causality == "input" and v.type == "Real" and v.min is None and v.max is None}
        if inputs:
            slave.set_real = self._fast_set_real(inputs, slave.set_real)

    @staticmethod
    def _fast_get(output_values: Callable[[], list], positions: dict[int, int], checked: Callable) -> Callable:
        pickers: dict[tuple, Callable[[list], list]] = {}  # per list of references: its picker

        def get(vrs):
            try:
                key = tuple(vrs)
                pick = pickers.get(key)
                if pick is None:
                    pick = _picker([positions[vr] for vr in key])
                    if len(pickers) < _PLAN_CACHE:
                        pickers[key] = pick
                return pick(output_values())
            except Exception:  # another reference or a failing output: the checked path logs it
                return checked(vrs)
        return get

    def _fast_set_real(self, inputs: dict[int, str], checked: Callable) -> Callable:
        core, refused = self.core, self.refused
        plans: dict[tuple, tuple[tuple[str, ...], Callable]] = {}  # per list of references

        def set_real(vrs, values):
            try:
                if self.phase != "terminated":
                    key = tuple(vrs)
                    plan = plans.get(key)
                    if plan is None:
                        names = tuple(inputs[vr] for vr in key)
                        plan = (names, core.input_setter(names))
                        if len(plans) < _PLAN_CACHE:
                            plans[key] = plan
                    total = sum(values)  # NaN if a value is NaN, +-inf or NaN if one is infinite
                    if total - total == 0.0:
                        names, store = plan
                        store(values)
                        if refused:
                            for name in names:
                                refused.pop(name, None)
                        return None
            except Exception:  # another reference or an unexpected value: the checked path
                pass
            return checked(vrs, values)  # refuses a non-finite value by name
        return set_real

    # -- FMI calls ---------------------------------------------------------------
    def setup_experiment(self, start_time: float) -> None:
        """Remember the start time; the first step must begin there."""
        if self.phase != "instantiated":
            self.refuse(f"setupExperiment in phase {self.phase}: ignored (the FMU stays at t = {self.time!r})")
            return
        if not math.isfinite(start_time):
            self.failure = f"setupExperiment with start time {start_time!r}: must be finite"
            self.refuse(self.failure)
            return
        self.time = float(start_time)
        self.core.start(self.time)

    def enter_initialization_mode(self) -> None:
        """Build the model from the parameters set so far (outputs are then available)."""
        if self.phase != "instantiated":
            self.refuse(f"enterInitializationMode in phase {self.phase}: ignored")
            return
        self.phase = "initialization"
        self._initialize("enterInitializationMode")

    def exit_initialization_mode(self) -> None:
        """Finish the model with the final parameters (controller design happens here)."""
        if self.phase != "initialization":
            self.refuse(f"exitInitializationMode in phase {self.phase}: ignored")
            return
        self.phase = "stepping"
        self._initialize("exitInitializationMode")

    def _initialize(self, what: str) -> None:
        try:
            self.core.setup()
            self.failure = None
        except Exception as exc:
            self.failure = f"{what} failed: {exc}"
            self.refuse(self.failure)

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance the core; on any refusal log it and report Discard."""
        try:
            if self.failure:
                raise CallRefused(self.failure)
            if self.refused:
                raise CallRefused("refused values not corrected: " + "; ".join(self.refused.values()))
            if self.phase != "stepping":
                raise CallRefused(f"doStep in phase {self.phase} (initialization not finished)")
            if not (step_size > 0.0 and math.isfinite(step_size)):
                raise CallRefused(f"doStep with step size {step_size!r}: must be positive and finite")
            # written so that a NaN on either side fails the test
            if not abs(current_time - self.time) <= 1e-9 * max(1.0, abs(self.time)) + 1e-6 * step_size:
                raise CallRefused(f"doStep at t = {current_time!r} but the FMU is at t = {self.time!r}")
            limit = self.core.max_step()
            if step_size > limit:
                # the work grows with the step (substeps, samples): refuse rather than hang
                raise CallRefused(f"doStep with step size {step_size!r} s: longer than this FMU's "
                                  f"limit {limit!r} s (10^6 internal steps); use shorter steps")
            self.core.step(self.time, step_size)
        except Exception as exc:
            self.refuse(f"doStep at t = {current_time!r}: {exc}")
            return False
        self.time = current_time + step_size
        return True

    def terminate(self) -> None:
        """Enter the terminated phase (a second terminate is harmless)."""
        self.phase = "terminated"

    def get_state(self) -> dict:
        """The whole internal state, JSON-serializable (before initialization too); see ``fullcar.fmu_state``."""
        self.core.setup()
        return {"format": fmu_state.FORMAT, "fmu": type(self.slave).__name__, "phase": self.phase,
                "time": self.time, "start_time": self.core.start_time, "values": dict(self.core.values),
                "core": self.core.get_state()}

    def check_state(self, state: Any) -> None:
        """Raise StateRefused unless ``state`` is a state this FMU could have been in.

        The structure must be this FMU's (the keys, list lengths and kinds of its own current
        state), every number finite, every value of the type and range of its variable, and the
        clocks consistent (``time >= start_time``; each core checks its own, ``Core.check_state``).
        """
        if not isinstance(state, dict):
            raise StateRefused(f"a state is an object, not {type(state).__name__}")
        if fmu_state.REFUSED in state:
            raise StateRefused(str(state[fmu_state.REFUSED]))
        problem = fmu_state.key_problems("not a state of this FMU", state, fmu_state.KEYS)
        if problem:
            raise StateRefused(problem)
        name = type(self.slave).__name__
        if state["fmu"] != name:
            raise StateRefused(f"fmu = {state['fmu']!r}: a state of another FMU, not of this {name}")
        if state["format"] != fmu_state.FORMAT:
            raise StateRefused(f"format = {state['format']!r}: this {name} reads format {fmu_state.FORMAT}")
        if state["phase"] not in fmu_state.PHASES:
            raise StateRefused(f"phase {state['phase']!r} is not one of {', '.join(fmu_state.PHASES)}")
        time = fmu_state.real(state["time"], "time")
        start = fmu_state.real(state["start_time"], "start_time")
        if time < start:
            raise StateRefused(f"time = {time!r} is before start_time = {start!r}")
        if state["phase"] in ("instantiated", "initialization") and time != start:
            raise StateRefused(f"phase {state['phase']} at time = {time!r}: nothing steps before "
                               f"start_time = {start!r}")
        values = state["values"]
        if not isinstance(values, dict):
            raise StateRefused(f"values is a {type(values).__name__}, expected an object")
        problem = fmu_state.key_problems("values", values, self.core.values)
        if problem:
            raise StateRefused(problem)
        for var in self.core.variables:
            if var.name in values:
                _check_state_value(var, values[var.name])
        fmu_state.same_shape(state["core"], self.core.get_state(), "core")

    def set_state(self, state: dict) -> None:
        """Restore what ``get_state`` returned; a state that is refused changes nothing."""
        kept = (self.phase, self.time, self.failure, dict(self.core.values), self.core.start_time, dict(self.refused))
        try:
            before = self.get_state()
        except Exception:  # noqa: BLE001 - an instance whose model cannot be built has no core state to keep
            before = None

        def restore(snapshot: dict) -> None:
            self.core.values.update(snapshot["values"])
            self.core.check()
            self.core.setup()
            self.core.start(float(snapshot["start_time"]))
            self.core.check_state(snapshot["core"], float(snapshot["time"]))
            self.core.set_state(snapshot["core"])
            self.phase = snapshot["phase"]
            self.time = float(snapshot["time"])
            self.refused.clear()
            self.failure = None

        try:
            self.check_state(state)
            restore(state)
            return
        except Exception as exc:  # noqa: BLE001 - nothing may propagate into pythonfmu
            reason = str(exc) if isinstance(exc, (StateRefused, CallRefused)) else repr(exc)
            self.refuse(f"setFMUstate refused: {reason}; the instance keeps its previous state")
        try:
            self.core.values.clear()
            self.core.values.update(kept[3])
            if before is not None:
                restore(before)
            else:
                self.core.start(kept[4])
        except Exception as again:  # noqa: BLE001
            self.failure = f"setFMUstate failed and the previous state could not be restored: {again!r}"
            self.refuse(self.failure)
            return
        self.phase, self.time, self.failure = kept[0], kept[1], kept[2]
        self.refused.clear()
        self.refused.update(kept[5])


def _check_state_value(var: Var, value: Any) -> None:
    """A restored value must be what a set of that variable could have stored."""
    if var.type == "Real":
        x = fmu_state.real(value, f"values.{var.name}")
        if (var.min is not None and x < var.min) or (var.max is not None and x > var.max):
            raise StateRefused(f"values.{var.name} = {x!r} is outside its range [{var.min}, {var.max}]")
    elif var.type == "Integer":
        if isinstance(value, bool) or not isinstance(value, int) or not -2**31 <= value < 2**31:
            raise StateRefused(f"values.{var.name} = {value!r} is not a 32-bit integer")
    elif var.type == "Boolean":
        if not isinstance(value, bool):
            raise StateRefused(f"values.{var.name} = {value!r} is not a boolean")
    elif not isinstance(value, str):
        raise StateRefused(f"values.{var.name} = {value!r} is not a string")


def _picker(positions: list[int]) -> Callable[[list], list]:
    """``pick(values)``: ``[values[i] for i in positions]``, by a slice or itemgetter when it can."""
    first = positions[0]
    if positions == list(range(first, first + len(positions))):
        last = first + len(positions)
        return lambda values: values[first:last]
    if len(positions) == 1:
        return lambda values: [values[first]]
    getter = itemgetter(*positions)
    return lambda values: list(getter(values))


def attach(slave: Any, core: Any) -> Binding:
    """Bind ``core`` to ``slave`` and route the slave's FMI methods through the binding.

    The FMU class keeps only what pythonfmu requires in its own source (a direct
    ``Fmi2Slave`` subclass and ``do_step``); the rest is set on the instance here.
    """
    binding = Binding(slave, core)
    slave.setup_experiment = lambda start_time, stop_time=None, tolerance=None: binding.setup_experiment(start_time)
    slave.enter_initialization_mode = binding.enter_initialization_mode
    slave.exit_initialization_mode = binding.exit_initialization_mode
    slave.terminate = binding.terminate
    slave._get_fmu_state = lambda: binding._guard("getFMUstate", binding.get_state,
                                                  fallback=fmu_state.refused("getFMUstate failed"))
    slave._set_fmu_state = binding.set_state
    # pythonfmu calls these two on the class (not the instance); they must never raise
    cls = type(slave)
    cls._fmu_state_to_bytes = staticmethod(fmu_state.to_bytes)
    cls._fmu_state_from_bytes = staticmethod(fmu_state.from_bytes)
    return binding
