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
        # acc(q, dq, c, v, z0, u): q'' at (q + c dq, v), the integrator's hot path
        object.__setattr__(self, "stage_acceleration", _stage_acceleration(corners, self._inv_body))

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

    def acceleration_list(self, x, z0, u) -> list[float]:
        """q'' (7 floats) for state x (any sequence of 14 floats), road z0 and forces u."""
        return self.stage_acceleration(x[:N_DOF], x, 0.0, x[N_DOF:], z0, u)

    def output_list(self, x, z0, u) -> list[float]:
        """Every plant output in ``linear.OUTPUT_NAMES`` order (q, q', q'', zr, vr, Ft) as floats.

        One pass over the corners with the force laws of eqs. (4)-(6), as ``corner_forces``.
        """
        z5, z6, z7, w5, w6, w7 = x[4], x[5], x[6], x[11], x[12], x[13]
        out = list(x)  # q, q'
        acc, zrs, vrs, fts = [], [], [], []
        heave = pitch = roll = 0.0
        for (cx, cy, t1, t2, t3, s1, s3, d1, d2, inv_m), zi, wi, z0i, ui in zip(
                self._corners, x, x[N_DOF:], z0, u):
            zr = z5 + cx * z6 + cy * z7 - zi
            vr = w5 + cx * w6 + cy * w7 - wi
            fc = spring_force(zr, s1, s3) + damper_force(vr, d1, d2) + ui
            ft = tire_force(zi - z0i, t1, t2, t3)
            acc.append((fc - ft) * inv_m)
            zrs.append(zr)
            vrs.append(vr)
            fts.append(ft)
            heave += fc
            pitch += cx * fc
            roll += cy * fc
        im, ij6, ij7 = self._inv_body
        out += acc
        out += (-heave * im, -pitch * ij6, -roll * ij7)
        out += zrs
        out += vrs
        out += fts
        return out

    def accelerations(self, x, z0, u) -> np.ndarray:
        """q'' (7 entries) for state x, road z0 and actuator forces u."""
        return np.array(self.acceleration_list(x, z0, u))

    def derivatives(self, x, z0, u) -> np.ndarray:
        """dx/dt (14 entries)."""
        return np.concatenate((np.asarray(x, dtype=float)[N_DOF:], self.accelerations(x, z0, u)))


def _stage_acceleration(corners, inv_body):
    """``acc(q, dq, c, v, z0, u)``: q'' at displacements q + c dq and velocities v.

    The corner loop of ``FullCarModel.output_list`` written out for the four corners, with
    the force laws of eqs. (4)-(6) inline: the same operations in the same order (so the same
    results as ``tire_force``, ``spring_force``, ``damper_force`` and the loop), without the
    loop's per-corner unpacking, which is a quarter of the cost of this hottest function.
    """
    (x1, y1, t11, t12, t13, s11, s13, d11, d12, m1), (x2, y2, t21, t22, t23, s21, s23, d21, d22, m2), \
        (x3, y3, t31, t32, t33, s31, s33, d31, d32, m3), (x4, y4, t41, t42, t43, s41, s43, d41, d42, m4) = corners
    im, ij6, ij7 = inv_body

    def acc(q, dq, c, v, z0, u) -> list[float]:
        z5, z6, z7 = q[4] + c * dq[4], q[5] + c * dq[5], q[6] + c * dq[6]
        w5, w6, w7 = v[4], v[5], v[6]
        z = q[0] + c * dq[0]  # corner 1: front left
        zr, vr, zt = z5 + x1 * z6 + y1 * z7 - z, w5 + x1 * w6 + y1 * w7 - v[0], z - z0[0]
        f1 = zr * (s11 + s13 * zr * zr) + vr * (d11 + d12 * abs(vr)) + u[0]
        a1 = (f1 - zt * (t11 + zt * (t12 - zt * t13))) * m1
        z = q[1] + c * dq[1]  # corner 2: front right
        zr, vr, zt = z5 + x2 * z6 + y2 * z7 - z, w5 + x2 * w6 + y2 * w7 - v[1], z - z0[1]
        f2 = zr * (s21 + s23 * zr * zr) + vr * (d21 + d22 * abs(vr)) + u[1]
        a2 = (f2 - zt * (t21 + zt * (t22 - zt * t23))) * m2
        z = q[2] + c * dq[2]  # corner 3: rear left
        zr, vr, zt = z5 + x3 * z6 + y3 * z7 - z, w5 + x3 * w6 + y3 * w7 - v[2], z - z0[2]
        f3 = zr * (s31 + s33 * zr * zr) + vr * (d31 + d32 * abs(vr)) + u[2]
        a3 = (f3 - zt * (t31 + zt * (t32 - zt * t33))) * m3
        z = q[3] + c * dq[3]  # corner 4: rear right
        zr, vr, zt = z5 + x4 * z6 + y4 * z7 - z, w5 + x4 * w6 + y4 * w7 - v[3], z - z0[3]
        f4 = zr * (s41 + s43 * zr * zr) + vr * (d41 + d42 * abs(vr)) + u[3]
        a4 = (f4 - zt * (t41 + zt * (t42 - zt * t43))) * m4
        # body: sums in the loop's order, from 0.0
        return [a1, a2, a3, a4, -((((0.0 + f1) + f2) + f3) + f4) * im,
                -((((0.0 + x1 * f1) + x2 * f2) + x3 * f3) + x4 * f4) * ij6,
                -((((0.0 + y1 * f1) + y2 * f2) + y3 * f3) + y4 * f4) * ij7]
    return acc
