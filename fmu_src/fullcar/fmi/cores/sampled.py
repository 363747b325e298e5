"""What every controller core shares (its measured inputs, the sample clock), LqgController's
parameters, the outputs of runtime-backed controllers, and PassiveController."""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from ...assembly import settings_from_parameters
from ...lqg_settings import SENSOR_NAMES, LqgSettings
from ...params import VehicleParams
from ..fmu_state import StateRefused, count
from ..variables import controller_vars, passive_controller_vars
from .base import Core, slice_store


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
        return slice_store([(self._y, self._sensor_index[n]) for n in names], names, self.values)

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
    """A design's parameters (the LqgSettings fields it declares, validated as LqgSettings), the
    design model's vehicle and ``active``; variables and sensors of LqgController unless a
    subclass declares its own."""

    variables = controller_vars()
    input_names = SENSOR_NAMES
    # parameters that are no field of the settings: the switch read at each sample
    _SWITCHES = ("active",)

    def design_inputs(self) -> tuple[LqgSettings, VehicleParams]:
        """The design settings and the design model's vehicle, from the parameters."""
        return settings_from_parameters(self.parameters(), LqgSettings, VehicleParams, ignore=self._SWITCHES)

    def settings(self) -> LqgSettings:
        return self.design_inputs()[0]

    def check(self) -> None:
        self.design_inputs()


class RuntimeOutputs:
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


class PassiveCore(SampledControllerCore):
    """Zero actuator force; keeps the sample clock so its FMU state matches a controller's."""

    variables = passive_controller_vars()
    input_names = SENSOR_NAMES

    def check(self) -> None:
        # sample_period is an LqgSettings field: validated by the same rule as LqgController's
        settings_from_parameters(self.parameters(), LqgSettings)

    def build(self) -> None:
        pass

    def output(self, name: str) -> Any:
        return 0 if name == "saturated_samples" else 0.0

    def output_values(self) -> list:
        return [0.0, 0.0, 0.0, 0.0, 0]  # u1..u4, saturated_samples

    def step(self, t: float, h: float) -> None:
        self.sample_count(t, h)


class SampledLawCore(RuntimeOutputs, ControllerCore):
    """A memoryless sampled law (``fullcar.laws.SampledLaw``): at the first sample instant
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
