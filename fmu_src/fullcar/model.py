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


def tire_force(zt, a1, a2, a3):
    """Eq. (4): tire force from the tire deflection zt = z_i - z0_i (floats or arrays)."""
    return zt * (a1 + zt * (a2 - zt * a3))


def spring_force(zr, c1, c2):
    """Eq. (5): spring force from the suspension deflection."""
    return zr * (c1 + c2 * zr * zr)


def damper_force(vr, k1, k2):
    """Eq. (6): damper force; k2 * v^2 * sign(v) written as k2 * v * |v|."""
    return vr * (k1 + k2 * abs(vr))


@dataclass(frozen=True)
class FullCarModel:
    """The vehicle's equations of motion, nonlinear or linearized about equilibrium.

    The right-hand side is evaluated corner by corner on Python floats: for 14 states
    that is several times cheaper than small numpy arrays, and it is the plant's hot path.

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
        p, c = self.params, corner_coefficients(self.params)
        zero = [0.0] * N_CORNER
        x, y = lever_arms(p)
        corners = tuple(zip(
            x.tolist(), y.tolist(), c.tire1.tolist(), (zero if self.linear else c.tire2.tolist()),
            (zero if self.linear else c.tire3.tolist()), c.spring1.tolist(),
            (zero if self.linear else c.spring3.tolist()), c.damper1.tolist(),
            (zero if self.linear else c.damper2.tolist()), (1.0 / mass_diagonal(p))[:4].tolist()))
        object.__setattr__(self, "_corners", corners)
        object.__setattr__(self, "_inv_body", (1.0 / p.m, 1.0 / p.J6, 1.0 / p.J7))

    def corner_forces(self, x, z0, u):
        """Suspension deflection, its rate, suspension force and tire force at each corner.

        Returns
        -------
        zr, vr, fc, ft : ndarray
            Each of length 4.
        """
        rows = [self._corner(i, x, z0, u) for i in range(N_CORNER)]
        return tuple(np.array(col) for col in zip(*rows))

    def _corner(self, i, x, z0, u):
        cx, cy, t1, t2, t3, s1, s3, d1, d2, _ = self._corners[i]
        zr = x[4] + cx * x[5] + cy * x[6] - x[i]
        vr = x[11] + cx * x[12] + cy * x[13] - x[7 + i]
        fc = spring_force(zr, s1, s3) + damper_force(vr, d1, d2) + u[i]
        return zr, vr, fc, tire_force(x[i] - z0[i], t1, t2, t3)

    def acceleration_at(self, q, dq, c, v, z0, u) -> list[float]:
        """q'' (7 floats) at displacements ``q + c * dq`` and velocities ``v`` (sequences of 7).

        The plant integrator's inner loop: a Runge-Kutta stage is evaluated without building
        its displacement list first, and the force laws of eqs. (4)-(6) are written out with
        the same operations in the same order as ``tire_force``, ``spring_force`` and
        ``damper_force`` (so the results are the same) to save three calls per corner.
        """
        acc = []
        heave = pitch = roll = 0.0
        z5, z6, z7 = q[4] + c * dq[4], q[5] + c * dq[5], q[6] + c * dq[6]
        w5, w6, w7 = v[4], v[5], v[6]
        for (cx, cy, t1, t2, t3, s1, s3, d1, d2, inv_m), qi, dqi, wi, z0i, ui in zip(
                self._corners, q, dq, v, z0, u):
            zi = qi + c * dqi
            zr = z5 + cx * z6 + cy * z7 - zi
            vr = w5 + cx * w6 + cy * w7 - wi
            fc = zr * (s1 + s3 * zr * zr) + vr * (d1 + d2 * abs(vr)) + ui
            zt = zi - z0i
            acc.append((fc - zt * (t1 + zt * (t2 - zt * t3))) * inv_m)
            heave += fc
            pitch += cx * fc
            roll += cy * fc
        im, ij6, ij7 = self._inv_body
        acc += (-heave * im, -pitch * ij6, -roll * ij7)
        return acc

    def acceleration_qv(self, q, v, z0, u) -> list[float]:
        """q'' (7 floats) for displacements q and velocities v (sequences of 7), road z0, forces u."""
        return self.acceleration_at(q, q, 0.0, v, z0, u)

    def acceleration_list(self, x, z0, u) -> list[float]:
        """q'' (7 floats) for state x (any sequence of 14 floats), road z0 and forces u."""
        return self.acceleration_qv(x[:N_DOF], x[N_DOF:], z0, u)

    def output_list(self, x, z0, u) -> list[float]:
        """Every plant output in ``linear.OUTPUT_NAMES`` order (q, q', q'', zr, vr, Ft) as floats.

        One pass over the corners, with the same arithmetic as ``corner_forces`` and
        ``acceleration_list``.
        """
        q, v = list(x[:N_DOF]), list(x[N_DOF:])
        acc, zrs, vrs, fts = [], [], [], []
        heave = pitch = roll = 0.0
        z5, z6, z7, w5, w6, w7 = q[4], q[5], q[6], v[4], v[5], v[6]
        for (cx, cy, t1, t2, t3, s1, s3, d1, d2, inv_m), zi, wi, z0i, ui in zip(self._corners, q, v, z0, u):
            zr = z5 + cx * z6 + cy * z7 - zi
            vr = w5 + cx * w6 + cy * w7 - wi
            fc = zr * (s1 + s3 * zr * zr) + vr * (d1 + d2 * abs(vr)) + ui
            zt = zi - z0i
            ft = zt * (t1 + zt * (t2 - zt * t3))
            acc.append((fc - ft) * inv_m)
            zrs.append(zr)
            vrs.append(vr)
            fts.append(ft)
            heave += fc
            pitch += cx * fc
            roll += cy * fc
        im, ij6, ij7 = self._inv_body
        acc += (-heave * im, -pitch * ij6, -roll * ij7)
        return q + v + acc + zrs + vrs + fts

    def accelerations(self, x, z0, u) -> np.ndarray:
        """q'' (7 entries) for state x, road z0 and actuator forces u."""
        return np.array(self.acceleration_list(x, z0, u))

    def derivatives(self, x, z0, u) -> np.ndarray:
        """dx/dt (14 entries)."""
        return np.concatenate((np.asarray(x, dtype=float)[N_DOF:], self.accelerations(x, z0, u)))
