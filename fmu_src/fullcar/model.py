"""Equations of motion of the 7-DOF full vehicle (the paper's eqs. 1-7).

Generalized coordinates q = (z1, z2, z3, z4, z5, z6, z7): four wheel displacements, body
heave, pitch and roll, all deviations from static equilibrium. The state is
x = (q, dq/dt), 14 entries.

With the lever-arm matrix T (4 x 7), the suspension deflections are zr = T q, the
suspension forces Fc = spring + damper + actuator act along zr, and the tire forces Ft
act on the wheels. By virtual work

    M q'' = -T^T Fc(T q, T q', u) - E^T Ft(E q - z0)

with E selecting the wheel coordinates. Expanded, this is eq. (7) with DESIGN.md's
convention (z6 pitch with arms a, b; z7 roll with arm s).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import VehicleParams

N_DOF = 7
N_STATE = 14
N_CORNER = 4


@dataclass(frozen=True)
class CornerCoefficients:
    """Force-law coefficients per corner (front values on corners 1, 2; rear on 3, 4)."""

    tire1: np.ndarray
    tire2: np.ndarray
    tire3: np.ndarray
    spring1: np.ndarray
    spring3: np.ndarray
    damper1: np.ndarray
    damper2: np.ndarray


def corner_coefficients(p: VehicleParams) -> CornerCoefficients:
    """Spread the axle coefficients of ``p`` over the four corners."""

    def axle(front: float, rear: float) -> np.ndarray:
        return np.array([front, front, rear, rear])

    return CornerCoefficients(
        tire1=axle(p.a11, p.a31), tire2=axle(p.a12, p.a32), tire3=axle(p.a13, p.a33),
        spring1=axle(p.c11, p.c31), spring3=axle(p.c12, p.c32),
        damper1=axle(p.k11, p.k31), damper2=axle(p.k12, p.k32),
    )


def lever_arms(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Longitudinal and lateral positions (x_i, y_i) of corners 1..4 relative to the CG."""
    return np.array([p.a, p.a, -p.b, -p.b]), np.array([-p.s, p.s, -p.s, p.s])


def deflection_matrix(p: VehicleParams) -> np.ndarray:
    """T with zr = T q: zr_i = z5 + x_i z6 + y_i z7 - z_i."""
    x, y = lever_arms(p)
    T = np.zeros((N_CORNER, N_DOF))
    T[:, :4] = -np.eye(4)
    T[:, 4] = 1.0
    T[:, 5] = x
    T[:, 6] = y
    return T


def wheel_matrix() -> np.ndarray:
    """E with (z1..z4) = E q."""
    E = np.zeros((N_CORNER, N_DOF))
    E[:, :4] = np.eye(4)
    return E


def mass_diagonal(p: VehicleParams) -> np.ndarray:
    """Diagonal of the mass matrix M (wheels, body mass, pitch and roll inertia)."""
    return np.array([p.m1, p.m1, p.m2, p.m2, p.m, p.J6, p.J7])


def tire_force(c: CornerCoefficients, zt: np.ndarray) -> np.ndarray:
    """Eq. (4): tire force from the tire deflection zt = z_i - z0_i."""
    return zt * (c.tire1 + zt * (c.tire2 - zt * c.tire3))


def spring_force(c: CornerCoefficients, zr: np.ndarray) -> np.ndarray:
    """Eq. (5): spring force from the suspension deflection."""
    return zr * (c.spring1 + c.spring3 * zr * zr)


def damper_force(c: CornerCoefficients, vr: np.ndarray) -> np.ndarray:
    """Eq. (6): damper force; k2 * v^2 * sign(v) written as k2 * v * |v|."""
    return vr * (c.damper1 + c.damper2 * np.abs(vr))


@dataclass(frozen=True)
class FullCarModel:
    """The vehicle's equations of motion, nonlinear or linearized about equilibrium.

    Examples
    --------
    >>> model = FullCarModel(VehicleParams())
    >>> xdot = model.derivatives(np.zeros(14), np.zeros(4), np.zeros(4))
    >>> float(abs(xdot).max())
    0.0
    """

    params: VehicleParams
    linear: bool = False

    def __post_init__(self) -> None:
        p = self.params
        object.__setattr__(self, "coef", corner_coefficients(p))
        object.__setattr__(self, "T", deflection_matrix(p))
        object.__setattr__(self, "inv_mass", 1.0 / mass_diagonal(p))
        # -M^-1 T^T and M^-1 E^T, the maps from corner forces to accelerations
        object.__setattr__(self, "body_map", -(self.inv_mass[:, None] * self.T.T))
        object.__setattr__(self, "wheel_map", -(self.inv_mass[:, None] * wheel_matrix().T))

    def corner_forces(self, x: np.ndarray, z0: np.ndarray, u: np.ndarray):
        """Suspension deflection, its rate, suspension force and tire force at each corner.

        Returns
        -------
        zr, vr, fc, ft : ndarray
            Each of length 4.
        """
        q, dq = x[:N_DOF], x[N_DOF:]
        zr = self.T @ q
        vr = self.T @ dq
        zt = q[:4] - z0
        c = self.coef
        if self.linear:
            fc = c.spring1 * zr + c.damper1 * vr + u
            ft = c.tire1 * zt
        else:
            fc = spring_force(c, zr) + damper_force(c, vr) + u
            ft = tire_force(c, zt)
        return zr, vr, fc, ft

    def accelerations(self, x: np.ndarray, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """q'' (7 entries) for state x, road z0 and actuator forces u."""
        _, _, fc, ft = self.corner_forces(x, z0, u)
        return self.body_map @ fc + self.wheel_map @ ft

    def derivatives(self, x: np.ndarray, z0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """dx/dt (14 entries)."""
        return np.concatenate((x[N_DOF:], self.accelerations(x, z0, u)))
