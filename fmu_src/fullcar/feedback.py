"""The optimal static output feedback u = -Kc y (its runtime, ``StaticGainRuntime``, is in ``fullcar.laws``).

The paper obtains "a Kc matrix of the output feedback" for limited state feedback. Here Kc
minimizes the same expected cost per sample as the LQG and LQR designs (``fullcar.design``:
the sampled design model with the road shaping filter, discrete weights Qd, Rd, Nd, road
noise Wd and sensor noise Vd), over the gains of the static law on the LqgController's
sensors (zr1..zr4, acc5, v6, v7).

The sensors are read just before the update, so acc5 feels the force still applied:
``y_k = C x_k + D u_{k-1} + v_k`` and ``u_k = -Kc y_k`` makes ``u_k`` depend on ``u_{k-1}``.
The closed loop is therefore written exactly on ``xi = (x, u_prev)``:

    xi_{k+1} = (Abar - Bbar Kc H) xi_k + Gbar w_k - Bbar Kc v_k,
    Abar = [[Phi, 0], [0, 0]],  Bbar = [Gamma; I],  H = [C, D],  Gbar = [I; 0].

Its cost is ``J(Kc) = trace(Qcl X) + trace(Rd Kc Vd Kc')`` with X the stationary covariance
(``X = F X F' + Sigma``) and ``Qcl`` the stage weight of the loop. With S the cost-to-go
(``S = F' S F + Qcl``, the adjoint Lyapunov equation) the gradient is (Levine and Athans, 1970,
in discrete time)

    dJ/dKc = 2 [(Rd + Bbar' S Bbar) Kc (H X H' + Vd) - (Bbar' S Abar + Nbar') X H'],

so each evaluation costs two discrete Lyapunov solves. J is minimized with scipy's BFGS on
diagonally scaled gains, started from a stabilizing gain: Kc = 0 when the open loop is
stable (the passive car is). Otherwise a stabilizing gain is sought by continuation on the
loop scaled by alpha > its spectral radius (finite cost iff radius < alpha), lowering alpha
until the loop is stable; if the radius stops decreasing there is no stabilizing gain
to be found and :class:`~fullcar.design.DesignError` says so. With every state measured
(C = I, D = 0, Vd = 0) the stationarity condition is the LQR's, so the optimum is the LQR gain.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .design import DesignError, LqgSettings, SampledModel, sampled_model, solve_dlyap
from .laws import SampledLaw, StaticGainRuntime  # noqa: F401 - the runtime of these designs, also named here
from .params import VehicleParams
from .threads import single_threaded


@dataclass(frozen=True)
class OutputFeedbackProblem:
    """Minimize the expected cost per sample of u_k = -K y_k on x_{k+1} = Phi x_k + Gamma u_k + w_k.

    ``y_k = C x_k + D u_{k-1} + v_k``; cost ``E[x'Qd x + 2 x'Nd u + u'Rd u]``; ``w ~ (0, Wd)``,
    ``v ~ (0, Vd)``.
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    Qd: np.ndarray
    Rd: np.ndarray
    Nd: np.ndarray
    Wd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Vd: np.ndarray

    @classmethod
    def from_sampled(cls, sm: SampledModel, sensor_noise: bool = True) -> "OutputFeedbackProblem":
        """The problem on the design model's sensors (SENSOR_NAMES), with or without their noise."""
        Vd = sm.Vd if sensor_noise else np.zeros_like(sm.Vd)
        return cls(Phi=sm.Phi, Gamma=sm.Gamma, Qd=sm.Qd, Rd=sm.Rd, Nd=sm.Nd, Wd=sm.Wd,
                   C=sm.model.C, D=sm.model.D, Vd=Vd)

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of the gain: (inputs, measurements)."""
        return self.Gamma.shape[1], self.C.shape[0]

    def _blocks(self, scale: float = 1.0):
        n, m = self.Gamma.shape
        Abar = np.zeros((n + m, n + m))
        Abar[:n, :n] = self.Phi
        Bbar = np.vstack((self.Gamma, np.eye(m)))
        H = np.hstack((self.C, self.D))
        Qbar = np.zeros((n + m, n + m))
        Qbar[:n, :n] = self.Qd
        Nbar = np.vstack((self.Nd, np.zeros((m, m))))
        Wbar = np.zeros((n + m, n + m))
        Wbar[:n, :n] = self.Wd
        return Abar / scale, Bbar / scale, H, Qbar, Nbar, Wbar

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        """F = Abar - Bbar K H, the transition matrix of xi = (x, u_prev)."""
        Abar, Bbar, H, *_ = self._blocks()
        return Abar - Bbar @ K @ H

    def spectral_radius(self, K: np.ndarray) -> float:
        """Largest |eigenvalue| of the closed loop with gain K."""
        return float(np.max(np.abs(np.linalg.eigvals(self.closed_loop(K)))))

    def cost(self, K: np.ndarray, scale: float = 1.0) -> tuple[float, np.ndarray | None]:
        """Expected cost per sample J(K) and its gradient dJ/dK; (inf, None) if not stable.

        ``scale`` > 1 evaluates the loop scaled by 1/scale (used to find a stabilizing gain).
        """
        Abar, Bbar, H, Qbar, Nbar, Wbar = self._blocks(scale)
        R, Vd = self.Rd, self.Vd
        F = Abar - Bbar @ K @ H
        if not np.all(np.isfinite(F)) or np.max(np.abs(np.linalg.eigvals(F))) >= 1.0:
            return np.inf, None
        NKH = Nbar @ K @ H
        Qcl = Qbar - NKH - NKH.T + H.T @ K.T @ R @ K @ H
        BK = Bbar @ K
        sigma = Wbar + BK @ Vd @ BK.T
        X = solve_dlyap(F, 0.5 * (sigma + sigma.T))
        S = solve_dlyap(F.T, 0.5 * (Qcl + Qcl.T))
        J = float(np.sum(Qcl * X) + np.sum((R @ K @ Vd) * K))
        if not np.isfinite(J):
            return np.inf, None
        grad = 2.0 * ((R + Bbar.T @ S @ Bbar) @ K @ (H @ X @ H.T + Vd) - (Bbar.T @ S @ Abar + Nbar.T) @ X @ H.T)
        return J, grad

    def _diagonal_curvature(self, K: np.ndarray, scale: float) -> np.ndarray:
        """2 (R + B'SB)_ii (HXH' + Vd)_jj: the diagonal of J's Hessian in K, to scale the search."""
        Abar, Bbar, H, Qbar, Nbar, Wbar = self._blocks(scale)
        F = Abar - Bbar @ K @ H
        NKH = Nbar @ K @ H
        Qcl = Qbar - NKH - NKH.T + H.T @ K.T @ self.Rd @ K @ H
        X = solve_dlyap(F, Wbar + Bbar @ K @ self.Vd @ K.T @ Bbar.T)
        S = solve_dlyap(F.T, 0.5 * (Qcl + Qcl.T))
        r = np.diag(self.Rd + Bbar.T @ S @ Bbar)
        y = np.diag(H @ X @ H.T + self.Vd)
        h = 2.0 * np.outer(r, y)
        positive = h[h > 0]
        floor = positive.min() if positive.size else 1.0
        return np.where(h > 0, h, floor)


@dataclass(frozen=True)
class OutputFeedbackResult:
    """The optimized gain, its cost, and how the optimization went."""

    K: np.ndarray
    cost: float
    initial_cost: float
    iterations: int
    evaluations: int
    converged: bool
    gradient_norm: float  # max |dJ/dK_ij| / curvature scale, relative to the cost
    spectral_radius: float  # of the closed loop with K
    message: str


@single_threaded
def optimal_output_feedback(problem: OutputFeedbackProblem, K0: np.ndarray | None = None, *,
                            gtol: float = 1e-7, max_iterations: int = 2000) -> OutputFeedbackResult:
    """The static gain K minimizing the expected cost of u = -K y (a local minimum).

    Parameters
    ----------
    problem : OutputFeedbackProblem
    K0 : ndarray, optional
        Start gain; default zero. If it does not stabilize the loop, a stabilizing gain is
        sought first (see the module docstring).
    gtol : float
        Stop when the scaled gradient (relative to the cost) is below this.
    max_iterations : int
        BFGS iterations allowed.

    Raises
    ------
    DesignError
        If no stabilizing gain is found, or the cost is not computable.

    Examples
    --------
    Scalar x' = 0.9 x + u + w, y = x: the optimum is the LQR gain.

    >>> one = np.eye(1)
    >>> prob = OutputFeedbackProblem(0.9 * one, one, one, one, 0 * one, one, one, 0 * one, 0 * one)
    >>> round(float(optimal_output_feedback(prob).K[0, 0]), 6)
    0.537667
    """
    m, p = problem.shape
    K = np.zeros((m, p)) if K0 is None else np.array(K0, dtype=float)
    if K.shape != (m, p):
        raise DesignError(f"start gain has shape {K.shape}, expected {(m, p)}")
    try:
        with np.errstate(all="ignore"):
            K = _stabilizing_gain(problem, K)
            return _minimize(problem, K, 1.0, gtol, max_iterations)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        if isinstance(exc, DesignError):
            raise
        raise DesignError(f"output feedback design not computable: {type(exc).__name__}: {exc}") from None


def _minimize(problem: OutputFeedbackProblem, K0: np.ndarray, scale: float, gtol: float,
              max_iterations: int) -> OutputFeedbackResult:
    shape = K0.shape
    J0, _ = problem.cost(K0, scale)
    if not np.isfinite(J0):
        raise DesignError("the start gain does not stabilize the loop")
    norm = J0 if J0 > 0 else 1.0
    D = np.sqrt(problem._diagonal_curvature(K0, scale) / norm)
    count = 0

    def fun(theta):
        nonlocal count
        count += 1
        J, g = problem.cost(theta.reshape(shape) / D, scale)
        if g is None:
            return np.inf, np.zeros_like(theta)
        return J / norm, (g / D / norm).ravel()

    res = minimize(fun, (K0 * D).ravel(), jac=True, method="BFGS",
                   options={"gtol": gtol, "maxiter": max_iterations})
    K = res.x.reshape(shape) / D
    J, g = problem.cost(K, scale)
    if g is None:  # cannot happen for a BFGS iterate, which only accepts finite decreases
        raise DesignError("output feedback optimization left the stabilizing set")
    gnorm = float(np.max(np.abs(g / D / norm))) if g.size else 0.0
    radius = problem.spectral_radius(K)  # of the actual (unscaled) loop
    return OutputFeedbackResult(K=K, cost=J, initial_cost=J0, iterations=int(res.nit), evaluations=count,
                                converged=bool(gnorm <= 10 * gtol), gradient_norm=gnorm,
                                spectral_radius=radius, message=str(res.message))


def _stabilizing_gain(problem: OutputFeedbackProblem, K: np.ndarray, max_rounds: int = 40) -> np.ndarray:
    """K itself if it stabilizes the loop, else a stabilizing gain found by continuation."""
    radius = problem.spectral_radius(K)
    history = [radius]
    for _ in range(max_rounds):
        if radius < 1.0:
            return K
        alpha = radius * 1.02
        K = _minimize(problem, K, alpha, 1e-6, 500).K
        new = problem.spectral_radius(K)
        if not new < radius * (1.0 - 1e-3):
            break
        radius = new
        history.append(radius)
    if radius < 1.0:
        return K
    raise DesignError(
        "no stabilizing output feedback gain found: the closed-loop spectral radius "
        f"went {' -> '.join(f'{r:.4f}' for r in history)} and stays >= 1 (the sensors cannot "
        "stabilize the model, or an unstable mode is not observable/controllable)")


@dataclass(frozen=True)
class OutputFeedbackDesign:
    """The optimal static gain on the LqgController's sensors (SENSOR_NAMES): u_k = -K y_k."""

    sampled: SampledModel
    result: OutputFeedbackResult

    @property
    def K(self) -> np.ndarray:
        """The gain Kc (4 x 7)."""
        return self.result.K

    @property
    def expected_cost(self) -> float:
        """Expected cost per sample on the design model (with the sensor noise)."""
        return self.result.cost


@single_threaded
def design_output_feedback(p: VehicleParams, s: LqgSettings, sensor_noise: bool = True) -> OutputFeedbackDesign:
    """Design the optimal static output feedback for vehicle ``p`` with settings ``s``.

    The same cost J, sample period, road model and sensor noise as ``design_lqg``.

    Raises
    ------
    DesignError
        If the discretization fails or no stabilizing gain is found.

    Examples
    --------
    >>> d = design_output_feedback(VehicleParams(), LqgSettings())
    >>> d.K.shape, d.result.converged
    ((4, 7), True)
    """
    sm = sampled_model(p, s)
    return OutputFeedbackDesign(sampled=sm,
                                result=optimal_output_feedback(OutputFeedbackProblem.from_sampled(sm, sensor_noise)))
