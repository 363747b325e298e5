"""The plant's integrator: advances the vehicle over one communication step.

Inputs are held constant over a step, as a co-simulation master applies them. The
nonlinear model is integrated with classical Runge-Kutta 4 on equal substeps no longer
than ``max_substep`` (numpy only); the linear model is advanced exactly by its zero-order-hold
transition matrix (``fullcar.zoh``, which needs scipy).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .linear import linearize
from .model import N_DOF, N_STATE, FullCarModel
from .params import VehicleParams
from .zoh import expm_function, zoh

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
        self._linear = linearize(params) if settings.linear else None
        if settings.linear:
            expm_function()  # ImportError now, when the plant is built, if scipy is missing
        self._transitions: dict[float, tuple[np.ndarray, np.ndarray]] = {}  # step -> (Phi, Gamma), linear
        self._x: list[float] = [0.0] * N_STATE  # the state as floats: the integrator's working form
        self._state: np.ndarray | None = None

    @property
    def state(self) -> np.ndarray:
        """x = (q, dq/dt), 14 entries, read-only (assign a new array to change it)."""
        if self._state is None:
            self._state = np.array(self._x)
            self._state.flags.writeable = False
        return self._state

    @state.setter
    def state(self, x) -> None:
        values = np.asarray(x, dtype=float)
        if values.shape != (N_STATE,):
            raise ValueError(f"the plant state has {N_STATE} entries, got shape {values.shape}")
        self._x = values.tolist()
        self._state = None

    def step(self, dt: float, z0, u) -> None:
        """Advance the state by ``dt`` with road ``z0`` and forces ``u`` (4 values each) held constant."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"step size {dt!r} must be a positive finite time [s]")
        if self._linear is not None:
            phi, gam = self._transition(dt)
            x = (phi @ self._x + gam @ np.concatenate((z0, u))).tolist()
        else:
            x = self._rk4(dt, _floats(z0), _floats(u))
        total = sum(x)  # NaN if any entry is NaN, +-inf or NaN if any is infinite
        if not total - total == 0.0 or max(x) > DIVERGENCE_LIMIT or min(x) < -DIVERGENCE_LIMIT:
            raise DivergenceError("plant state diverged (non-finite or beyond 1e3 in SI units)")
        self._x = x
        self._state = None

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        phi_gam = self._transitions.get(dt)
        if phi_gam is None:
            phi_gam = _zoh(self._linear.A.tobytes(), np.hstack((self._linear.Br, self._linear.Bu)).tobytes(), dt)
            self._transitions[dt] = phi_gam
        return phi_gam

    def _rk4(self, dt: float, z0: list[float], u: list[float]) -> list[float]:
        """Classical RK4 on Python floats (q' = v, v' = acc(q, v)), ``n`` equal substeps."""
        n = max(1, math.ceil(dt / self.settings.max_substep - 1e-9))
        h = dt / n
        hh, h6 = 0.5 * h, h / 6.0
        acc = self.model.stage_acceleration  # acc(q, dq, c, v, ...): q'' at (q + c dq, v)
        q, v = self._x[:N_DOF], self._x[N_DOF:]
        for _ in range(n):
            a1 = acc(q, q, 0.0, v, z0, u)
            v2 = [a + hh * b for a, b in zip(v, a1)]
            a2 = acc(q, v, hh, v2, z0, u)  # at (q + hh v, v2)
            v3 = [a + hh * b for a, b in zip(v, a2)]
            a3 = acc(q, v2, hh, v3, z0, u)  # at (q + hh v2, v3)
            v4 = [a + h * b for a, b in zip(v, a3)]
            a4 = acc(q, v3, h, v4, z0, u)  # at (q + h v3, v4)
            q, v = ([a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(q, v, v2, v3, v4)],
                    [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(v, a1, a2, a3, a4)])
        return q + v

    def outputs(self, z0, u) -> np.ndarray:
        """All plant outputs (OUTPUT_NAMES order) at the current state with inputs z0, u."""
        return np.array(self.model.output_list(self._x, _floats(z0), _floats(u)))

    def output_list(self, z0, u) -> list[float]:
        """:meth:`outputs` as a list of floats (the FMU's hot path)."""
        return self.model.output_list(self._x, _floats(z0), _floats(u))


def _floats(values) -> list:
    """Four inputs as a list (an array's values as Python floats; a list as it is)."""
    if isinstance(values, list):
        return values
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


@lru_cache(maxsize=16)
def _zoh(a_bytes: bytes, b_bytes: bytes, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (cached on the matrices' bytes and the step)."""
    return zoh(np.frombuffer(a_bytes).reshape(N_STATE, N_STATE), np.frombuffer(b_bytes).reshape(N_STATE, -1), dt)
