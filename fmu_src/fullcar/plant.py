"""The plant's integrator: advances the vehicle over one communication step.

Inputs are held constant over a step, as a co-simulation master applies them. The
nonlinear model is integrated with classical Runge-Kutta 4 on equal substeps no longer
than ``max_substep``; the linear model is advanced exactly by its zero-order-hold
transition matrix.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.linalg import expm

from .linear import OUTPUT_NAMES, linearize
from .model import N_CORNER, N_DOF, N_STATE, FullCarModel
from .params import VehicleParams

# A deflection beyond this [m] means the run has left any physical meaning.
DIVERGENCE_LIMIT = 1e3


class DivergenceError(ArithmeticError):
    """The plant state became non-finite or left the physical range."""


@dataclass(frozen=True)
class PlantSettings:
    """Options of the plant integrator."""

    linear: bool = False
    max_substep: float = 1e-3  # [s] RK4 substep bound; agrees to ~1e-8 m with a tight reference at 1 ms steps

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_substep) and self.max_substep > 0.0):
            raise ValueError(f"max_substep = {self.max_substep!r} must be a positive finite time [s]")


class Plant:
    """State and stepping of the vehicle plant.

    Examples
    --------
    >>> plant = Plant(VehicleParams())
    >>> plant.step(1e-3, np.full(4, 0.01), np.zeros(4))
    >>> bool(plant.state[0] > 0.0)
    True
    """

    def __init__(self, params: VehicleParams, settings: PlantSettings = PlantSettings()):
        self.params = params
        self.settings = settings
        self.model = FullCarModel(params, linear=settings.linear)
        self.state = np.zeros(N_STATE)
        self._linear = linearize(params) if settings.linear else None

    def step(self, dt: float, z0: np.ndarray, u: np.ndarray) -> None:
        """Advance the state by ``dt`` with road ``z0`` and forces ``u`` held constant."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"step size {dt!r} must be a positive finite time [s]")
        if self._linear is not None:
            phi, gam = _zoh(self._linear.A.tobytes(), np.hstack((self._linear.Br, self._linear.Bu)).tobytes(), dt)
            x = phi @ self.state + gam @ np.concatenate((z0, u))
        else:
            x = self._rk4(dt, z0, u)
        if not np.all(np.isfinite(x)) or np.max(np.abs(x)) > DIVERGENCE_LIMIT:
            raise DivergenceError("plant state diverged (non-finite or beyond 1e3 in SI units)")
        self.state = x

    def _rk4(self, dt: float, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
        n = max(1, math.ceil(dt / self.settings.max_substep - 1e-9))
        h = dt / n
        f = self.model.derivatives
        x = self.state
        for _ in range(n):
            k1 = f(x, z0, u)
            k2 = f(x + 0.5 * h * k1, z0, u)
            k3 = f(x + 0.5 * h * k2, z0, u)
            k4 = f(x + h * k3, z0, u)
            x = x + (h / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        return x

    def outputs(self, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """All plant outputs (OUTPUT_NAMES order) at the current state with inputs z0, u."""
        x = self.state
        zr, vr, _, ft = self.model.corner_forces(x, z0, u)
        acc = self.model.accelerations(x, z0, u)
        return np.concatenate((x[:N_DOF], x[N_DOF:], acc, zr, vr, ft))



@lru_cache(maxsize=16)
def _zoh(a_bytes: bytes, b_bytes: bytes, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (cached on the matrices' bytes and the step)."""
    A = np.frombuffer(a_bytes).reshape(N_STATE, N_STATE)
    B = np.frombuffer(b_bytes).reshape(N_STATE, -1)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A * dt
    block[:n, n:] = B * dt
    e = expm(block)
    return e[:n, :n].copy(), e[:n, n:].copy()
