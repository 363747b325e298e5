"""The VehiclePlant core: inputs z0i and ui held over each step, outputs of the contract."""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ...assembly import settings_from_parameters
from ...linear import FORCE_INPUTS, OUTPUT_NAMES, ROAD_INPUTS
from ...params import VehicleParams
from ...plant import DIVERGENCE_LIMIT, Plant, PlantSettings
from ..fmu_state import StateRefused
from ..variables import plant_vars
from .base import Core, slice_store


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
            # finiteness is checked by the slave; inputs need no model check
            self.values[name] = value
            slot[0][slot[1]] = value
            self._out = None
            return
        super().set_value(name, value)

    def input_setter(self, names) -> Callable[[list], None]:
        store = slice_store([self._inputs[n] for n in names], names, self.values)

        def store_and_invalidate(values) -> None:
            store(values)
            self._out = None
        return store_and_invalidate

    def settings(self) -> tuple[VehicleParams, PlantSettings]:
        """The vehicle and the integrator options, from the parameters."""
        return settings_from_parameters(self.parameters(), VehicleParams, PlantSettings)

    def check(self) -> None:
        self.settings()

    def build(self) -> None:
        state = None if self.plant is None else self.plant.state
        self.plant = Plant(*self.settings())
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
