"""The LqgController core: the sampled LQG designed at initialization (``fullcar.design``)."""
from __future__ import annotations

from ...design import design_lqg
from ...lqg_runtime import LqgRuntime
from .sampled import ControllerCore, RuntimeOutputs


class LqgCore(RuntimeOutputs, ControllerCore):
    """Sampled LQG: at the first sample instant in a step, measure and compute u; hold it."""

    def __init__(self) -> None:
        super().__init__()
        self.runtime: LqgRuntime | None = None

    def build(self) -> None:
        settings, vehicle = self.design_inputs()
        # design errors (not observable, not stabilizing) propagate with their message
        self.runtime = LqgRuntime(design_lqg(vehicle, settings))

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
