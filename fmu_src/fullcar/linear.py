"""The vehicle linearized about static equilibrium, derived analytically.

Only the linear terms of eqs. (4)-(6) survive at equilibrium (zero deflections and rates):
the quadratic tire term, the cubic terms and k2 * v * |v| all have zero slope there.
With the stiffness and damping matrices C, K, Ka (diagonal, per corner)

    M q'' = -(T^T C T + E^T Ka E) q - T^T K T q' - T^T u + E^T Ka z0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import N_CORNER, N_DOF, N_STATE, corner_coefficients, deflection_matrix, mass_diagonal, wheel_matrix
from .params import VehicleParams

# Plant outputs in the order of the FMU contract, and the sizes of each group.
OUTPUT_GROUPS: tuple[tuple[str, int], ...] = (
    ("z", N_DOF), ("v", N_DOF), ("acc", N_DOF), ("zr", N_CORNER), ("vr", N_CORNER), ("Ft", N_CORNER),
)
OUTPUT_NAMES: tuple[str, ...] = tuple(f"{g}{i + 1}" for g, n in OUTPUT_GROUPS for i in range(n))
ROAD_INPUTS: tuple[str, ...] = tuple(f"z0{i + 1}" for i in range(N_CORNER))
FORCE_INPUTS: tuple[str, ...] = tuple(f"u{i + 1}" for i in range(N_CORNER))
STATE_NAMES: tuple[str, ...] = tuple(f"z{i + 1}" for i in range(N_DOF)) + tuple(f"v{i + 1}" for i in range(N_DOF))


@dataclass(frozen=True)
class LinearModel:
    """x' = A x + Br z0 + Bu u and y = C x + Dr z0 + Du u (y: the plant outputs, OUTPUT_NAMES)."""

    A: np.ndarray
    Br: np.ndarray
    Bu: np.ndarray
    C: np.ndarray
    Dr: np.ndarray
    Du: np.ndarray

    def output_rows(self, names) -> list[int]:
        """Row indices of the named outputs in C, Dr, Du."""
        return [OUTPUT_NAMES.index(n) for n in names]


def linearize(p: VehicleParams) -> LinearModel:
    """Analytic linearization of the full-car model about equilibrium.

    Examples
    --------
    >>> lm = linearize(VehicleParams())
    >>> lm.A.shape, lm.Bu.shape
    ((14, 14), (14, 4))
    """
    c = corner_coefficients(p)
    T, E = deflection_matrix(p), wheel_matrix()
    minv = np.diag(1.0 / mass_diagonal(p))
    stiffness = T.T @ np.diag(c.spring1) @ T + E.T @ np.diag(c.tire1) @ E
    damping = T.T @ np.diag(c.damper1) @ T

    A = np.zeros((N_STATE, N_STATE))
    A[:N_DOF, N_DOF:] = np.eye(N_DOF)
    A[N_DOF:, :N_DOF] = -minv @ stiffness
    A[N_DOF:, N_DOF:] = -minv @ damping
    Br = np.zeros((N_STATE, N_CORNER))
    Br[N_DOF:] = minv @ E.T @ np.diag(c.tire1)
    Bu = np.zeros((N_STATE, N_CORNER))
    Bu[N_DOF:] = -minv @ T.T

    zeros = np.zeros((N_CORNER, N_DOF))
    C = np.vstack((
        np.hstack((np.eye(N_DOF), np.zeros((N_DOF, N_DOF)))),
        np.hstack((np.zeros((N_DOF, N_DOF)), np.eye(N_DOF))),
        A[N_DOF:],
        np.hstack((T, zeros)),
        np.hstack((zeros, T)),
        np.hstack((np.diag(c.tire1) @ E, zeros)),
    ))
    n_out = len(OUTPUT_NAMES)
    Dr = np.zeros((n_out, N_CORNER))
    Du = np.zeros((n_out, N_CORNER))
    acc = slice(2 * N_DOF, 3 * N_DOF)
    Dr[acc] = Br[N_DOF:]
    Du[acc] = Bu[N_DOF:]
    Dr[-N_CORNER:] = -np.diag(c.tire1)
    return LinearModel(A=A, Br=Br, Bu=Bu, C=C, Dr=Dr, Du=Du)
