"""The behaviour behind each FMU: parameters in, physics stepped, outputs out.

A core knows nothing of FMI call order or pythonfmu (``binding`` does); it holds the
variable values, validates each one as it is set, builds its model from the parameters
and steps it.
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np

from .design import SENSOR_NAMES, LqgRuntime, LqgSettings, design_lqg
from .interface import controller_vars, plant_vars, road_vars
from .linear import FORCE_INPUTS, OUTPUT_NAMES, ROAD_INPUTS
from .params import PARAMETER_NAMES, VehicleParams
from .plant import Plant, PlantSettings
from .road import RoadProfile, RoadSettings

_LQG_FIELDS = tuple(f.name for f in fields(LqgSettings))
_ROAD_FIELDS = tuple(f.name for f in fields(RoadSettings))


class Core:
    """Values by name, validation on set, and a model rebuilt only when parameters change."""

    variables: list = []

    def __init__(self) -> None:
        self.values: dict[str, Any] = {v.name: v.start for v in self.variables if v.causality != "output"}
        self.start_time = 0.0
        self._built_from: dict[str, Any] | None = None

    def start(self, start_time: float) -> None:
        """The experiment starts at ``start_time``."""
        self.start_time = start_time

    def parameters(self) -> dict[str, Any]:
        """Current parameter values by name."""
        return {v.name: self.values[v.name] for v in self.variables if v.causality == "parameter"}

    def set_value(self, name: str, value: Any) -> None:
        """Validate and store one value (the subclass checks parameters as a whole)."""
        old = self.values[name]
        self.values[name] = value
        try:
            self.check()
        except Exception:
            self.values[name] = old
            raise

    def check(self) -> None:
        """Raise if the current parameter values are invalid (overridden)."""

    def setup(self) -> None:
        """(Re)build the model if the parameters changed since the last build."""
        params = self.parameters()
        if params != self._built_from:
            self.build()
            self._built_from = params

    def build(self) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def get_state(self) -> dict:
        return {}

    def set_state(self, state: dict) -> None:
        pass


def _vehicle(values: dict[str, Any]) -> VehicleParams:
    return VehicleParams(**{n: values[n] for n in PARAMETER_NAMES})


class PlantCore(Core):
    """The vehicle: inputs z0i and ui held over each step, outputs of the contract."""

    variables = plant_vars()

    def __init__(self) -> None:
        super().__init__()
        self.plant: Plant | None = None
        self._z0 = np.zeros(4)
        self._u = np.zeros(4)
        self._inputs = {n: (self._z0, i) for i, n in enumerate(ROAD_INPUTS)}
        self._inputs.update({n: (self._u, i) for i, n in enumerate(FORCE_INPUTS)})
        self._index = {n: i for i, n in enumerate(OUTPUT_NAMES)}
        self._out: np.ndarray | None = None

    def set_value(self, name: str, value: Any) -> None:
        slot = self._inputs.get(name)
        if slot is not None:
            # finiteness is checked by the binding; inputs need no model check
            self.values[name] = value
            slot[0][slot[1]] = value
            self._out = None
            return
        super().set_value(name, value)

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

    def output(self, name: str) -> float:
        if self._out is None:
            self.setup()
            self._out = self.plant.outputs(self._z0, self._u)
        return float(self._out[self._index[name]])

    def step(self, t: float, h: float) -> None:
        self.plant.step(h, self._z0, self._u)
        self._out = None

    def get_state(self) -> dict:
        return {"x": self.plant.state.tolist()}

    def set_state(self, state: dict) -> None:
        for n, (arr, i) in self._inputs.items():
            arr[i] = self.values[n]
        self.plant.state = np.array(state["x"], dtype=float)
        self._out = None


class ControllerCore(Core):
    """Shared by both controllers: same variables, settings validation and sampling clock."""

    variables = controller_vars()

    def __init__(self) -> None:
        super().__init__()
        self._y = np.zeros(len(SENSOR_NAMES))
        self._sensor_index = {n: i for i, n in enumerate(SENSOR_NAMES)}
        self.next_sample = 0  # index j of the next sample instant t0 + j*Ts

    def settings(self) -> LqgSettings:
        return LqgSettings(**{n: self.values[n] for n in _LQG_FIELDS})

    def check(self) -> None:
        self.settings()
        _vehicle(self.values)

    def set_value(self, name: str, value: Any) -> None:
        i = self._sensor_index.get(name)
        if i is not None:
            self.values[name] = value
            self._y[i] = value
            return
        super().set_value(name, value)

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

    def set_state(self, state: dict) -> None:
        for n, i in self._sensor_index.items():
            self._y[i] = self.values[n]
        self.next_sample = int(state["next_sample"])


class LqgCore(ControllerCore):
    """Sampled LQG: at the first sample instant in a step, measure and compute u; hold it."""

    def __init__(self) -> None:
        super().__init__()
        self.runtime: LqgRuntime | None = None

    def build(self) -> None:
        # design errors (not observable, not stabilizing) propagate with their message
        self.runtime = LqgRuntime(design_lqg(_vehicle(self.values), self.settings()))

    def output(self, name: str) -> Any:
        if self.runtime is None:
            self.setup()
        if name == "saturated_samples":
            return self.runtime.saturated_samples
        return float(self.runtime.u[int(name[1:]) - 1])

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

    def step(self, t: float, h: float) -> None:
        self.sample_count(t, h)


class RoadCore(Core):
    """Road elevations under the four wheels at the FMU's current time."""

    variables = road_vars()

    def __init__(self) -> None:
        super().__init__()
        self.profile: RoadProfile | None = None
        self.time = 0.0
        self._z: np.ndarray | None = None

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

    def output(self, name: str) -> float:
        if self._z is None:
            self.setup()
            self._z = self.profile.elevations(self.time)
        return float(self._z[int(name[2:]) - 1])

    def step(self, t: float, h: float) -> None:
        self.time = t + h
        self._z = None

    def get_state(self) -> dict:
        return {"time": self.time}

    def set_state(self, state: dict) -> None:
        self.time = float(state["time"])
        self._z = None
