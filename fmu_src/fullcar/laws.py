"""Memoryless sampled control laws u = law(y) with the actuator limit, as the controller FMUs run them.

The runtime side only (numpy): the gains come from the designs (``fullcar.design``,
``fullcar.feedback``) or from a closed form (``fullcar.skyhook``), so an FMU whose law needs no
design loads none of the design code.
"""
from __future__ import annotations

import numpy as np


class SampledLaw:
    """A memoryless sampled control law u = law(y), clipped at +-u_max (each clipping sample counted).

    Subclasses define ``law``; the FMU cores call ``sample`` at each sample instant.
    """

    def __init__(self, n_inputs: int, u_max: float):
        self.u_max = float(u_max)
        self.u = np.zeros(n_inputs)
        self.saturated_samples = 0
        self.samples = 0

    def law(self, y: np.ndarray) -> np.ndarray:  # pragma: no cover - overridden
        raise NotImplementedError

    def sample(self, y: np.ndarray, enabled: bool = True) -> np.ndarray:
        """The force for measurement ``y`` (zero when not ``enabled``)."""
        u = self.law(y) if enabled else np.zeros_like(self.u)
        if np.any(np.abs(u) > self.u_max):
            self.saturated_samples += 1
            u = np.clip(u, -self.u_max, self.u_max)
        self.samples += 1
        self.u = u
        return u

    def get_state(self) -> dict:
        """Internal state for FMU get/set state."""
        return {"u": self.u.tolist(), "saturated_samples": self.saturated_samples, "samples": self.samples}

    def set_state(self, state: dict) -> None:
        """Restore what ``get_state`` returned."""
        self.u = np.array(state["u"], dtype=float)
        self.saturated_samples = int(state["saturated_samples"])
        self.samples = int(state["samples"])


class StaticGainRuntime(SampledLaw):
    """u = -K y (the LQR on the measured state, the output feedback on the sensors)."""

    def __init__(self, K: np.ndarray, u_max: float):
        self.K = np.asarray(K, dtype=float)
        super().__init__(self.K.shape[0], u_max)

    def law(self, y: np.ndarray) -> np.ndarray:
        return -self.K @ y
