"""The behaviour behind each FMU: parameters in, physics stepped, outputs out.

A core knows nothing of FMI call order or pythonfmu (``binding`` does); it holds the
variable values, validates each one as it is set, builds its model from the parameters
and steps it.
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Any, Callable

import numpy as np

from .design import SENSOR_NAMES, LqgRuntime, LqgSettings, design_lqg, design_lqr
from .feedback import StaticGainRuntime, design_output_feedback
from .fmu_state import StateRefused, count
from .interface import (controller_vars, lqr_controller_vars, output_feedback_controller_vars, plant_vars,
                        road_vars, skyhook_controller_vars)
from .linear import FORCE_INPUTS, OUTPUT_NAMES, ROAD_INPUTS, STATE_NAMES
from .params import PARAMETER_NAMES, VehicleParams
from .plant import DIVERGENCE_LIMIT, Plant, PlantSettings
from .road import RoadProfile, RoadSettings
from .skyhook import SKYHOOK_INPUTS, SkyhookRuntime, SkyhookSettings

_LQG_FIELDS = tuple(f.name for f in fields(LqgSettings))
_ROAD_FIELDS = tuple(f.name for f in fields(RoadSettings))


class Core:
    """Values by name, validation on set, and a model rebuilt only when parameters change.

    A core may also define ``output_values()``: every output's current value, in the order
    of its output variables (floats for Real, ints for Integer). The binding then answers
    a get of outputs with one call instead of one ``output(name)`` per variable.
    """

    variables: list = []

    def __init__(self) -> None:
        self.values: dict[str, Any] = {v.name: v.start for v in self.variables if v.causality != "output"}
        self.start_time = 0.0
        self._built_from: dict[str, Any] | None = None
        self._stale = True  # a parameter may have changed since the last setup()

    def start(self, start_time: float) -> None:
        """The experiment starts at ``start_time``."""
        self.start_time = start_time

    def parameters(self) -> dict[str, Any]:
        """Current parameter values by name."""
        return {v.name: self.values[v.name] for v in self.variables if v.causality == "parameter"}

    def set_value(self, name: str, value: Any) -> None:
        """Validate and store one value (the subclass checks parameters as a whole)."""
        self._stale = True
        old = self.values[name]
        self.values[name] = value
        try:
            self.check()
        except Exception:
            self.values[name] = old
            raise

    def check(self) -> None:
        """Raise if the current parameter values are invalid (overridden)."""

    def input_setter(self, names) -> Callable[[list], None]:
        """``store(values)`` for the inputs ``names`` in that order, values already checked by
        the binding (finite, variables without a range). Here one ``set_value`` per input;
        cores that keep their inputs in lists or arrays store them by slices."""
        def store(values) -> None:
            for name, value in zip(names, values):
                self.set_value(name, value)
        return store

    def setup(self) -> None:
        """(Re)build the model if the parameters changed since the last build."""
        params = self.parameters()
        if params != self._built_from:
            self.build()
            self._built_from = params
        self._stale = False

    def ensure_built(self) -> None:
        """:meth:`setup`, skipped when no parameter was set since the last one (the hot path)."""
        if self._stale or self._built_from is None:
            self.setup()

    def build(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass

    def check_state(self, state: dict, time: float) -> None:
        """Raise StateRefused if ``state`` (shaped like ``get_state()``'s, numbers finite) is not one
        this core can be in at ``time``, with the parameters and start time already in place."""

    def max_step(self) -> float:
        """Longest communication step this core accepts [s] (work grows with the step)."""
        return math.inf


def _slice_store(slots: list[tuple[Any, int]], names, stored: dict[str, Any]) -> Callable[[list], None]:
    """``store(values)``: ``values[k]`` into ``slots[k] = (list or array, index)`` and into ``stored``
    by name; consecutive slots of one target are written as one slice."""
    runs: list[list] = []  # [target, start, stop, first value]
    for k, (target, i) in enumerate(slots):
        if runs and runs[-1][0] is target and runs[-1][2] == i:
            runs[-1][2] += 1
        else:
            runs.append([target, i, i + 1, k])
    runs_t = [(target, a, b, first, first + b - a) for target, a, b, first in runs]
    names = tuple(names)

    def store(values) -> None:
        for target, a, b, first, last in runs_t:
            target[a:b] = values[first:last]
        stored.update(zip(names, values))
    return store


def _vehicle(values: dict[str, Any]) -> VehicleParams:
    return VehicleParams(**{n: values[n] for n in PARAMETER_NAMES})


class PlantCore(Core):
    """The vehicle: inputs z0i and ui held over each step, outputs of the contract."""

    variables = plant_vars()

    def max_step(self) -> float:
        return 1e6 * self.values["max_substep"]

    def __init__(self) -> None:
        super().__init__()
        self.plant: Plant | None = None
        # inputs held over a step, as Python floats (the integrator works on floats)
        self._z0 = [0.0] * len(ROAD_INPUTS)
        self._u = [0.0] * len(FORCE_INPUTS)
        self._inputs = {n: (self._z0, i) for i, n in enumerate(ROAD_INPUTS)}
        self._inputs.update({n: (self._u, i) for i, n in enumerate(FORCE_INPUTS)})
        self._index = {n: i for i, n in enumerate(OUTPUT_NAMES)}
        self._out: list[float] | None = None  # outputs at the current state and inputs

    def set_value(self, name: str, value: Any) -> None:
        slot = self._inputs.get(name)
        if slot is not None:
            # finiteness is checked by the binding; inputs need no model check
            self.values[name] = value
            slot[0][slot[1]] = value
            self._out = None
            return
        super().set_value(name, value)

    def input_setter(self, names) -> Callable[[list], None]:
        store = _slice_store([self._inputs[n] for n in names], names, self.values)

        def store_and_invalidate(values) -> None:
            store(values)
            self._out = None
        return store_and_invalidate

    def check(self) -> None:
        _vehicle(self.values)
        PlantSettings(linear=self.values["linear"], max_substep=self.values["max_substep"])

    def build(self) -> None:
        state = None if self.plant is None else self.plant.state
        settings = PlantSettings(linear=bool(self.values["linear"]), max_substep=self.values["max_substep"])
        self.plant = Plant(_vehicle(self.values), settings)
        if state is not None:
            self.plant.state = state
        self._out = None

    def output_values(self) -> list[float]:
        if self._out is None:
            self.ensure_built()
            self._out = self.plant.output_list(self._z0, self._u)
        return self._out

    def output(self, name: str) -> float:
        return self.output_values()[self._index[name]]

    def step(self, t: float, h: float) -> None:
        self.plant.step(h, self._z0, self._u)
        self._out = None

    def get_state(self) -> dict:
        return {"x": self.plant.state.tolist()}

    def check_state(self, state: dict, time: float) -> None:
        for i, x in enumerate(state["x"]):
            if abs(x) > DIVERGENCE_LIMIT:
                raise StateRefused(f"core.x[{i}] = {x!r} is beyond the plant's divergence limit {DIVERGENCE_LIMIT!r}")

    def set_state(self, state: dict) -> None:
        for n, (arr, i) in self._inputs.items():
            arr[i] = self.values[n]
        self.plant.state = np.array(state["x"], dtype=float)
        self._out = None


class SampledControllerCore(Core):
    """What every controller shares: its measured inputs and the sampling clock.

    ``input_names`` are the inputs in the order the control law reads them (a subclass sets
    them with its variable table). Samples are at ``t0 + j * sample_period``.
    """

    input_names: tuple[str, ...] = ()

    def __init__(self) -> None:
        super().__init__()
        self._y = np.zeros(len(self.input_names))
        self._sensor_index = {n: i for i, n in enumerate(self.input_names)}
        self.next_sample = 0  # index j of the next sample instant t0 + j*Ts

    def set_value(self, name: str, value: Any) -> None:
        i = self._sensor_index.get(name)
        if i is not None:
            self.values[name] = value
            self._y[i] = value
            return
        super().set_value(name, value)

    def input_setter(self, names) -> Callable[[list], None]:
        return _slice_store([(self._y, self._sensor_index[n]) for n in names], names, self.values)

    def max_step(self) -> float:
        return 1e6 * self.values["sample_period"]

    def sample_count(self, t: float, h: float) -> int:
        """Sample instants in [t, t + h) (with a tolerance for rounding); advances the clock."""
        ts = self.values["sample_period"]
        eps = 1e-6 * ts
        end = int(math.floor((t + h - eps - self.start_time) / ts)) + 1
        first = max(self.next_sample, int(math.ceil((t - eps - self.start_time) / ts)))
        self.next_sample = max(self.next_sample, end)
        return max(0, end - first)

    def get_state(self) -> dict:
        return {"next_sample": self.next_sample}

    def samples_before(self, t: float) -> int:
        """Index of the first sample instant at or after ``t`` (the clock's tolerance applied)."""
        ts = self.values["sample_period"]
        return max(0, int(math.floor((t - 1e-6 * ts - self.start_time) / ts)) + 1)

    def check_state(self, state: dict, time: float) -> None:
        j = count(state["next_sample"], "core.next_sample")
        ts = self.values["sample_period"]
        lo, hi = self.samples_before(time - 1e-6 * ts), self.samples_before(time + 1e-6 * ts)
        if not lo <= j <= hi:
            raise StateRefused(f"core.next_sample = {j} does not fit time = {time!r}: the sample clock "
                               f"(period {ts!r} s from {self.start_time!r} s) is at {lo} there")
        runtime = state.get("runtime")
        if runtime is not None:
            samples = count(runtime["samples"], "core.runtime.samples")
            saturated = count(runtime["saturated_samples"], "core.runtime.saturated_samples")
            if samples > j:
                raise StateRefused(f"core.runtime.samples = {samples} exceeds the {j} sample instants so far")
            if saturated > samples:
                raise StateRefused(f"core.runtime.saturated_samples = {saturated} exceeds "
                                   f"core.runtime.samples = {samples}")
            u_max = self.values["u_max"]
            for i, u in enumerate(runtime["u"]):
                if abs(u) > u_max:
                    raise StateRefused(f"core.runtime.u[{i}] = {u!r} exceeds u_max = {u_max!r}")

    def set_state(self, state: dict) -> None:
        for n, i in self._sensor_index.items():
            self._y[i] = self.values[n]
        self.next_sample = int(state["next_sample"])


class ControllerCore(SampledControllerCore):
    """LqgController's parameters (validated as LqgSettings) and the vehicle; its variables and
    sensors are those of LqgController and PassiveController, which other controllers replace."""

    variables = controller_vars()
    input_names = SENSOR_NAMES

    def settings(self) -> LqgSettings:
        return LqgSettings(**{n: self.values[n] for n in _LQG_FIELDS})

    def check(self) -> None:
        self.settings()
        _vehicle(self.values)


class _RuntimeOutputs:
    """Outputs of a controller core whose ``runtime`` holds ``u`` and ``saturated_samples``."""

    runtime: Any

    def output(self, name: str) -> Any:
        if self.runtime is None:
            self.setup()
        if name == "saturated_samples":
            return self.runtime.saturated_samples
        return float(self.runtime.u[int(name[1:]) - 1])

    def output_values(self) -> list:
        if self.runtime is None:
            self.setup()
        return self.runtime.u.tolist() + [self.runtime.saturated_samples]  # u1..u4, saturated_samples


class LqgCore(_RuntimeOutputs, ControllerCore):
    """Sampled LQG: at the first sample instant in a step, measure and compute u; hold it."""

    def __init__(self) -> None:
        super().__init__()
        self.runtime: LqgRuntime | None = None

    def build(self) -> None:
        # design errors (not observable, not stabilizing) propagate with their message
        self.runtime = LqgRuntime(design_lqg(_vehicle(self.values), self.settings()))

    def step(self, t: float, h: float) -> None:
        n = self.sample_count(t, h)
        if n == 0:
            return
        # the measurement exists only at the step's start; later samples inside the same
        # step can only predict, and u stays what the plant is given for the whole step
        self.runtime.sample(self._y, enabled=bool(self.values["active"]))
        for _ in range(n - 1):
            self.runtime.predict()

    def get_state(self) -> dict:
        return {**super().get_state(), "runtime": self.runtime.get_state()}

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.runtime.set_state(state["runtime"])


class PassiveCore(ControllerCore):
    """Zero actuator force. Accepts (and validates) the LQG parameters so it swaps in unchanged."""

    def build(self) -> None:
        pass

    def output(self, name: str) -> Any:
        return 0 if name == "saturated_samples" else 0.0

    def output_values(self) -> list:
        return [0.0, 0.0, 0.0, 0.0, 0]  # u1..u4, saturated_samples

    def step(self, t: float, h: float) -> None:
        self.sample_count(t, h)


class SampledLawCore(_RuntimeOutputs, ControllerCore):
    """A memoryless sampled law (``fullcar.feedback.SampledLaw``): at the first sample instant
    in a step it reads the inputs and sets u, held until the next sample.

    Several sample instants inside one communication step have only the step's start
    measurement, so the law is evaluated once; u stays what the plant is given for the step.
    """

    def __init__(self) -> None:
        super().__init__()
        self.runtime = None

    def step(self, t: float, h: float) -> None:
        if self.sample_count(t, h):
            self.runtime.sample(self._y, enabled=bool(self.values["active"]))

    def get_state(self) -> dict:
        return {**super().get_state(), "runtime": self.runtime.get_state()}

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.runtime.set_state(state["runtime"])


class LqrCore(SampledLawCore):
    """Full-state LQR u = -K (x, z0) on the measured vehicle state and road (``design_lqr``)."""

    variables = lqr_controller_vars()
    input_names = STATE_NAMES + ROAD_INPUTS

    def build(self) -> None:
        s = self.settings()
        self.runtime = StaticGainRuntime(design_lqr(_vehicle(self.values), s).K, s.u_max)


class OutputFeedbackCore(SampledLawCore):
    """Optimal static output feedback u = -Kc y on LqgController's sensors (``design_output_feedback``)."""

    variables = output_feedback_controller_vars()
    input_names = SENSOR_NAMES

    def build(self) -> None:
        s = self.settings()
        # a design that finds no stabilizing gain raises DesignError with its reason
        self.runtime = StaticGainRuntime(design_output_feedback(_vehicle(self.values), s).K, s.u_max)


_SKYHOOK_FIELDS = tuple(f.name for f in fields(SkyhookSettings))


class SkyhookCore(SampledLawCore):
    """Skyhook/groundhook damping, active or semi-active (``fullcar.skyhook``)."""

    variables = skyhook_controller_vars()
    input_names = SKYHOOK_INPUTS

    def skyhook_settings(self) -> SkyhookSettings:
        return SkyhookSettings(**{n: self.values[n] for n in _SKYHOOK_FIELDS})

    def check(self) -> None:
        super().check()  # the LqgController parameters it accepts are validated alike
        self.skyhook_settings()

    def build(self) -> None:
        self.runtime = SkyhookRuntime(_vehicle(self.values), self.skyhook_settings())


class RoadCore(Core):
    """Road elevations under the four wheels at the FMU's current time."""

    variables = road_vars()

    def __init__(self) -> None:
        super().__init__()
        self.profile: RoadProfile | None = None
        self.time = 0.0
        self._z: list[float] | None = None

    def settings(self) -> RoadSettings:
        return RoadSettings(**{n: self.values[n] for n in _ROAD_FIELDS})

    def check(self) -> None:
        self.settings()

    def build(self) -> None:
        self.profile = RoadProfile(self.settings())
        self._z = None

    def start(self, start_time: float) -> None:
        super().start(start_time)
        self.time = start_time
        self._z = None

    def output_values(self) -> list[float]:
        if self._z is None:
            self.ensure_built()
            self._z = self.profile.elevations(self.time).tolist()
        return self._z

    def output(self, name: str) -> float:
        return self.output_values()[int(name[2:]) - 1]

    def step(self, t: float, h: float) -> None:
        self.time = t + h
        self._z = None

    def get_state(self) -> dict:
        return {"time": self.time}

    def check_state(self, state: dict, time: float) -> None:
        if not abs(state["time"] - time) <= 1e-9 * max(1.0, abs(time)):
            raise StateRefused(f"core.time = {state['time']!r} differs from the FMU's time {time!r}")

    def set_state(self, state: dict) -> None:
        self.time = float(state["time"])
        self._z = None
