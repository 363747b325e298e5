"""Sampled-data LQG design for the active suspension: LQR + Kalman filter.

Our reading of the paper (which gives the weights q1..q4 of Table 3 but not J):

    J = integral of  q1 z5''^2 + q2 sum zr_i^2 + q3 sum (z_i - z0_i)^2 + q4 sum u_i^2  dt

(body heave acceleration, suspension working space, tire deflection, actuator force).
Body acceleration depends on u, so J has cross terms x'Nu. The design model is the
linearized vehicle augmented with a road shaping filter at each wheel,

    z0_i' = -wc z0_i + w_i,   E[w_i(t) w_i(t')] = W delta(t - t'),

W = 2 pi^2 Gd(n0) n0^2 v matches the ISO 8608 displacement PSD Gd(n) = Gd(n0)(n/n0)^-2 at
speed v above the corner wc = 2 pi v n_c. The controller is sampled with period Ts and
holds u in between, so the continuous cost and noise are discretized exactly on the
zero-order-hold model (Van Loan) and the gains come from discrete Riccati equations
(python-control ``dlqr`` and ``dlqe``).

The pieces are shared by the controller family: ``sampled_model`` (the discretized design
model with its cost and noise), ``lqr_gain`` (the regulator, also the full-state LQR of
``design_lqr``), ``kalman_gain`` (the filter) and ``solve_dlyap`` (a balanced Lyapunov solver
for closed loops that mix metres and newtons); ``fullcar.feedback`` designs the static output
feedback and ``fullcar.loops`` evaluates any of them on the same model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import control
import numpy as np
from scipy.linalg import expm, matrix_balance, solve_discrete_lyapunov

from .linear import linearize
from .lqg_runtime import LqgRuntime  # noqa: F401 - the runtime of this design, also named here
from .lqg_settings import SENSOR_NAMES, LqgSettings
from .model import N_CORNER, N_STATE
from .params import VehicleParams
from .threads import single_threaded
from .zoh import zoh, zoh_block

N_AUG = N_STATE + N_CORNER  # vehicle states plus one road state per wheel


class DesignError(ValueError):
    """The controller design is not computable, not observable or not stabilizing."""


@dataclass(frozen=True)
class AugmentedModel:
    """Continuous design model: x_a = (vehicle state, z0), x_a' = A x_a + B u + G w; y = C x_a + D u."""

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Cz: np.ndarray  # performance outputs (acc5, zr, tire deflection, u)
    Dz: np.ndarray
    Qz: np.ndarray  # their weights


def augmented_model(p: VehicleParams, s: LqgSettings) -> AugmentedModel:
    """The linear vehicle with the road shaping filter, sensors and performance outputs."""
    lm = linearize(p)
    A = np.zeros((N_AUG, N_AUG))
    A[:N_STATE, :N_STATE] = lm.A
    A[:N_STATE, N_STATE:] = lm.Br
    A[N_STATE:, N_STATE:] = -s.road_corner * np.eye(N_CORNER)
    B = np.vstack((lm.Bu, np.zeros((N_CORNER, N_CORNER))))
    G = np.vstack((np.zeros((N_STATE, N_CORNER)), np.eye(N_CORNER)))

    def rows(names):
        idx = lm.output_rows(names)
        return np.hstack((lm.C[idx], lm.Dr[idx])), lm.Du[idx]

    C, D = rows(SENSOR_NAMES)
    c_acc, d_acc = rows(["acc5"])
    c_zr, d_zr = rows([f"zr{i + 1}" for i in range(N_CORNER)])
    c_tire = np.hstack((np.eye(N_CORNER), np.zeros((N_CORNER, N_STATE - N_CORNER)), -np.eye(N_CORNER)))
    Cz = np.vstack((c_acc, c_zr, c_tire, np.zeros((N_CORNER, N_AUG))))
    Dz = np.vstack((d_acc, d_zr, np.zeros((N_CORNER, N_CORNER)), np.eye(N_CORNER)))
    Qz = np.diag([s.q1] + [s.q2] * N_CORNER + [s.q3] * N_CORNER + [s.q4] * N_CORNER)
    return AugmentedModel(A=A, B=B, G=G, C=C, D=D, Cz=Cz, Dz=Dz, Qz=Qz)


def _van_loan(F: np.ndarray, W: np.ndarray, tau: float) -> np.ndarray:
    """integral over [0, tau] of e^{F't} W e^{Ft} dt by one block exponential (short tau only)."""
    n = F.shape[0]
    big = np.zeros((2 * n, 2 * n))
    big[:n, :n] = -F.T
    big[:n, n:] = W
    big[n:, n:] = F
    e = expm(big * tau)
    return e[n:, n:].T @ e[:n, n:]


@single_threaded
def gramian_integral(F: np.ndarray, W: np.ndarray, T: float) -> np.ndarray:
    """integral over [0, T] of e^{F't} W e^{Ft} dt, accurate for any T.

    The block exponential of Van Loan (1978) holds a block growing like e^{-F T}, which
    swamps the result in rounding error once the fastest decaying mode has decayed; so it is
    evaluated on T / 2^k with ||F|| T / 2^k <= 1/2 and doubled back up with
    G(2 tau) = G(tau) + e^{F' tau} G(tau) e^{F tau}.
    """
    norm = float(np.linalg.norm(F, 1))
    k = max(0, math.ceil(math.log2(max(norm * T / 0.5, 1.0))))
    tau = T / 2**k
    g = _van_loan(F, W, tau)
    e = expm(F * tau)
    for _ in range(k):
        g = g + e.T @ g @ e
        e = e @ e
    return 0.5 * (g + g.T)


@single_threaded
def zoh_cost(A: np.ndarray, B: np.ndarray, W: np.ndarray, T: float):
    """Exact discretization of x' = Ax + Bu (u held) and of the cost integral of [x;u]' W [x;u].

    Returns Phi, Gamma and the discrete weights Q, R, N with
    sum_k x_k'Q x_k + 2 x_k'N u_k + u_k'R u_k = integral of the continuous cost (Van Loan, 1978).
    """
    n = B.shape[0]
    Phi, Gamma = zoh(A, B, T)
    wd = gramian_integral(zoh_block(A, B), W, T)
    return Phi, Gamma, wd[:n, :n], wd[n:, n:], wd[:n, n:]


@single_threaded
def zoh_noise(A: np.ndarray, GWG: np.ndarray, T: float) -> np.ndarray:
    """Covariance over one period of the state driven by white noise of intensity GWG (Van Loan)."""
    return gramian_integral(A.T, GWG, T)


@dataclass(frozen=True)
class LqgDesign:
    """Discrete LQG gains on the augmented model at the sample period.

    The current-estimator form is used: x_{k|k} = x_{k|k-1} + M (y_k - C x_{k|k-1} - D u_{k-1}),
    u_k = -K x_{k|k}, x_{k+1|k} = Phi x_{k|k} + Gamma u_k.
    """

    settings: LqgSettings
    model: AugmentedModel
    Phi: np.ndarray
    Gamma: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    Nd: np.ndarray
    K: np.ndarray
    S: np.ndarray  # LQR Riccati solution
    M: np.ndarray  # measurement-update gain
    P: np.ndarray  # a priori error covariance
    Wd: np.ndarray  # discrete process noise covariance
    Vd: np.ndarray  # discrete sensor noise covariance

    @property
    def posterior_covariance(self) -> np.ndarray:
        """Error covariance after the measurement update, (I - M C) P."""
        return (np.eye(N_AUG) - self.M @ self.model.C) @ self.P


@single_threaded
def observability_rank(A: np.ndarray, C: np.ndarray, rtol: float = 1e-9) -> int:
    """Dimension of the observable subspace by the PBH test, n minus the unobservable modes.

    A mode with eigenvalue lam is unobservable where [lam I - A; C] loses rank; the rank
    drop is counted from its singular values (relative tolerance ``rtol``). Unlike the
    stacked observability matrix, this stays well conditioned for fast sampling.
    """
    n = A.shape[0]
    scale = max(float(np.linalg.norm(A, 2)), float(np.linalg.norm(C, 2)), 1e-300)
    lost = 0
    for lam in _distinct(np.linalg.eigvals(A)):
        pencil = np.vstack((lam * np.eye(n) - A, C.astype(complex)))
        sv = np.linalg.svd(pencil, compute_uv=False)
        lost += int(np.sum(sv < rtol * scale))
    return n - lost


def _distinct(values: np.ndarray, tol: float = 1e-9) -> list[complex]:
    out: list[complex] = []
    for v in values:
        if all(abs(v - w) > tol * max(1.0, abs(w)) for w in out):
            out.append(complex(v))
    return out


@single_threaded
def design_lqg(p: VehicleParams, s: LqgSettings) -> LqgDesign:
    """Design the sampled LQG controller for vehicle ``p`` with settings ``s``.

    Raises
    ------
    DesignError
        If the design model is not observable from the sensors, a Riccati equation has no
        stabilizing solution, or the closed loop is not stable.

    Examples
    --------
    >>> d = design_lqg(VehicleParams(), LqgSettings())
    >>> d.K.shape
    (4, 18)
    """
    try:
        with np.errstate(all="ignore"):  # overflow is detected and reported below, not warned
            return _design(p, s)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, DesignError):
            raise
        raise DesignError(f"design not computable: {type(exc).__name__}: {exc}") from None


@dataclass(frozen=True)
class SampledModel:
    """The design model at the sample period: zero-order-hold transition, discrete cost and noise.

    Shared by every sampled design (LQG, full-state LQR, static output feedback), so they
    optimize the same discrete cost ``sum x'Qd x + 2 x'Nd u + u'Rd u`` under the same road
    noise ``Wd`` (and, where sensors are used, the same sensor noise ``Vd``).
    """

    settings: LqgSettings
    model: AugmentedModel
    Phi: np.ndarray
    Gamma: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    Nd: np.ndarray
    Wd: np.ndarray  # discrete process (road) noise covariance
    Vd: np.ndarray  # discrete sensor noise covariance (SENSOR_NAMES order)


def cost_weight(am: AugmentedModel) -> np.ndarray:
    """Continuous weight W of [x; u] in J: [Cz Dz]' Qz [Cz Dz]."""
    czd = np.hstack((am.Cz, am.Dz))
    return czd.T @ am.Qz @ czd


@single_threaded
def sampled_model(p: VehicleParams, s: LqgSettings) -> SampledModel:
    """Discretize the design model of vehicle ``p`` with settings ``s`` (Van Loan, exact ZOH).

    Raises
    ------
    DesignError
        If the discretization at ``s.sample_period`` fails or is not finite.

    Examples
    --------
    >>> sm = sampled_model(VehicleParams(), LqgSettings())
    >>> sm.Phi.shape, sm.Vd.shape
    ((18, 18), (7, 7))
    """
    try:
        with np.errstate(all="ignore"):
            return _sampled_model(p, s)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, DesignError):
            raise
        raise DesignError(f"design not computable: {type(exc).__name__}: {exc}") from None


def _sampled_model(p: VehicleParams, s: LqgSettings) -> SampledModel:
    am = augmented_model(p, s)
    T = s.sample_period
    try:
        Phi, Gamma, Qd, Rd, Nd = zoh_cost(am.A, am.B, cost_weight(am), T)
        Wd = zoh_noise(am.A, s.road_intensity * am.G @ am.G.T, T)
    except (ValueError, np.linalg.LinAlgError, OverflowError) as exc:
        raise DesignError(f"discretization at sample_period = {T} s failed: {exc}") from None
    if not np.all(np.isfinite(Phi)) or not np.all(np.isfinite(Qd)):
        raise DesignError(f"discretization at sample_period = {T} s is not finite")
    sigma = [s.noise_zr] * N_CORNER + [s.noise_acc, s.noise_rate, s.noise_rate]
    return SampledModel(settings=s, model=am, Phi=Phi, Gamma=Gamma, Qd=Qd, Rd=Rd, Nd=Nd, Wd=Wd,
                        Vd=np.diag(np.square(sigma)))


@single_threaded
def lqr_gain(sm: SampledModel) -> tuple[np.ndarray, np.ndarray]:
    """Optimal full-state gain K (u = -K x) and its cost-to-go matrix S on the sampled model.

    python-control's ``dlqr`` gives K; scipy's DARE solver behind it is inaccurate in the
    uncontrollable road block near the unit circle, so the cost of the gain is evaluated
    exactly from a Lyapunov equation and one policy-improvement step (Hewer) polishes K.

    Raises
    ------
    DesignError
        If the Riccati equation has no stabilizing solution or it is not finite.
    """
    Phi, Gamma, Qd, Rd, Nd = sm.Phi, sm.Gamma, sm.Qd, sm.Rd, sm.Nd
    try:
        K, _, _ = control.dlqr(Phi, Gamma, Qd, Rd, Nd)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise DesignError(f"Riccati equation has no stabilizing solution: {exc}") from None
    K = np.asarray(K)
    S = _gain_cost(Phi, Gamma, Qd, Rd, Nd, K)
    K = np.linalg.solve(Rd + Gamma.T @ S @ Gamma, Gamma.T @ S @ Phi + Nd.T)
    S = _gain_cost(Phi, Gamma, Qd, Rd, Nd, K)
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(S))):
        raise DesignError("Riccati solution is not finite")
    return K, S


@single_threaded
def kalman_gain(sm: SampledModel) -> tuple[np.ndarray, np.ndarray]:
    """Measurement-update gain M and a-priori error covariance P of the current estimator.

    Raises
    ------
    DesignError
        If the filter Riccati equation has no stabilizing solution or it is not finite.
    """
    am = sm.model
    try:
        _, P, _ = control.dlqe(sm.Phi, np.eye(N_AUG), am.C, sm.Wd + 1e-18 * np.eye(N_AUG), sm.Vd)
    except (ValueError, np.linalg.LinAlgError, control.ControlArgument) as exc:
        raise DesignError(f"Riccati equation has no stabilizing solution: {exc}") from None
    P = np.asarray(P)
    if not np.all(np.isfinite(P)):
        raise DesignError("Riccati solution is not finite")
    return P @ am.C.T @ np.linalg.inv(am.C @ P @ am.C.T + sm.Vd), P


def _design(p: VehicleParams, s: LqgSettings) -> LqgDesign:
    sm = _sampled_model(p, s)
    am, Phi, T = sm.model, sm.Phi, s.sample_period
    rank = observability_rank(Phi, am.C)
    if rank < N_AUG:
        raise DesignError(
            f"design model not observable from sensors {', '.join(SENSOR_NAMES)} "
            f"at sample_period = {T} s: rank {rank} of {N_AUG}")
    M, P = kalman_gain(sm)
    K, S = lqr_gain(sm)
    design = LqgDesign(settings=s, model=am, Phi=Phi, Gamma=sm.Gamma, Qd=sm.Qd, Rd=sm.Rd, Nd=sm.Nd,
                       K=K, S=S, M=M, P=P, Wd=sm.Wd, Vd=sm.Vd)
    radius = float(np.max(np.abs(np.linalg.eigvals(closed_loop_matrix(design)))))
    if not radius < 1.0:
        raise DesignError(f"closed loop not stable: spectral radius {radius:.6f} >= 1")
    return design


@dataclass(frozen=True)
class LqrDesign:
    """Full-state discrete LQR on the sampled design model: u_k = -K x_k, x = (vehicle state, road z0).

    ``K`` is the regulator gain of the LQG design with the same settings (the separation
    principle: LQG = this K applied to the Kalman estimate).
    """

    sampled: SampledModel
    K: np.ndarray  # 4 x 18
    S: np.ndarray  # cost-to-go of K (Lyapunov)

    @property
    def expected_cost(self) -> float:
        """Expected cost per sample on the design model, trace(S Wd)."""
        return float(np.trace(self.S @ self.sampled.Wd))


@single_threaded
def design_lqr(p: VehicleParams, s: LqgSettings) -> LqrDesign:
    """Design the sampled full-state LQR for vehicle ``p`` (the sensor noise settings are unused).

    Raises
    ------
    DesignError
        If the discretization fails, the Riccati equation has no stabilizing solution, or the
        closed loop is not stable.

    Examples
    --------
    >>> d = design_lqr(VehicleParams(), LqgSettings())
    >>> d.K.shape
    (4, 18)
    """
    try:
        with np.errstate(all="ignore"):
            sm = _sampled_model(p, s)
            K, S = lqr_gain(sm)
            radius = float(np.max(np.abs(np.linalg.eigvals(sm.Phi - sm.Gamma @ K))))
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, DesignError):
            raise
        raise DesignError(f"design not computable: {type(exc).__name__}: {exc}") from None
    if not radius < 1.0:
        raise DesignError(f"closed loop not stable: spectral radius {radius:.6f} >= 1")
    return LqrDesign(sampled=sm, K=K, S=S)


@single_threaded
def solve_dlyap(F: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """X with X = F X F' + Q (discrete Lyapunov equation), solved on the balanced F.

    Closed loops mix states of very different scale (metres and newtons); scipy's solver
    then loses many digits. A diagonal similarity by powers of two (LAPACK's balancing,
    exact in floating point) equilibrates F first: with F = T Fb T^-1, X = T Xb T and
    Xb = Fb Xb Fb' + T^-1 Q T^-1. The result is symmetrized.
    """
    if F.size == 0:
        return np.zeros_like(Q)
    _, (t, _) = matrix_balance(F, permute=False, separate=True)
    Fb = F / t[:, None] * t[None, :]
    Xb = solve_discrete_lyapunov(Fb, Q / t[:, None] / t[None, :])
    X = Xb * t[:, None] * t[None, :]
    return 0.5 * (X + X.T)


def _gain_cost(Phi, Gamma, Q, R, N, K) -> np.ndarray:
    """S with x'Sx the cost-to-go of u = -Kx: a discrete Lyapunov equation."""
    acl = Phi - Gamma @ K
    q = Q - N @ K - K.T @ N.T + K.T @ R @ K
    S = solve_discrete_lyapunov(acl.T, 0.5 * (q + q.T))
    return 0.5 * (S + S.T)


def closed_loop_matrix(d: LqgDesign) -> np.ndarray:
    """Transition matrix of (true state, a priori estimate) under the LQG law on the design model.

    The known D u_{k-1} term of the measurement cancels in the innovation.
    """
    Phi, Gam, C, K, M = d.Phi, d.Gamma, d.model.C, d.K, d.M
    n = N_AUG
    # u_k = -K (xh + M (C x + D u_{k-1} - C xh - D u_{k-1})) = -K (I - M C) xh - K M C x
    ux = -K @ M @ C
    uh = -K @ (np.eye(n) - M @ C)
    top = np.hstack((Phi + Gam @ ux, Gam @ uh))
    bottom = np.hstack((Phi @ M @ C + Gam @ ux, Phi @ (np.eye(n) - M @ C) + Gam @ uh))
    return np.vstack((top, bottom))
