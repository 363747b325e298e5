"""Closed loops of the linear sampled controllers: covariance, expected cost and RMS values.

Every linear controller of the family is a sampled system: at sample k it takes a
measurement of the plant, ``m_k = Mx x_k + Mu u_{k-1} (+ v_k)``, where ``x`` is the design
model's state (vehicle state and road z0, 18 entries) and ``u_{k-1}`` the force still applied
(acc5 feels it: direct feedthrough), and sets

    u_k        = Cc zeta_k + Dm m_k + Du u_{k-1}
    zeta_{k+1} = Azz zeta_k + Azm m_k + Azu u_{k-1}

(``zeta``: the controller's own state, empty for static laws). With the plant
``x_{k+1} = Phi x_k + Gamma u_k + w_k`` the closed loop has the state
``eta = (x, zeta, u_prev)`` and ``eta_{k+1} = F eta_k + Gw w_k + Gv v_k``.

Two ways to evaluate a loop:

* on the **design model** (road = the shaping filter states, noise Wd, optional sensor noise
  Vd): the stationary covariance at the sample instants from a discrete Lyapunov equation,
  the expected cost per sample ``J = E[x'Qd x + 2 x'Nd u + u'Rd u]`` and the RMS values;
* on a **measured road** (:class:`~fullcar.road.RoadSettings`, e.g. an ISO 8608 track as the
  RoadInput FMU generates it, with the front-rear delay and left/right coherence): the road is
  exogenous, the loop's exact sampled response to each sinusoid of the road's line spectrum is
  summed (``road_rms``). This predicts what a co-simulation with a linear plant records.

RMS values are those at the sample instants, the plant's communication points: body heave
acceleration as measured just before the update (``acc5_k = C x_k + D u_{k-1}``), suspension
deflections, tire deflections ``z_i - z0_i`` and forces ``u_k``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .design import N_AUG, SENSOR_NAMES, LqgDesign, LqrDesign, SampledModel, solve_dlyap
from .linear import linearize
from .model import N_CORNER, N_STATE
from .params import VehicleParams
from .road import RoadSettings, iso8608_psd
from .skyhook import SKYHOOK_INPUTS, skyhook_gain
from .threads import single_threaded

# Performance outputs in the order of RmsValues' per-corner arrays.
PERFORMANCE_NAMES: tuple[str, ...] = (
    ("acc5",) + tuple(f"zr{i + 1}" for i in range(N_CORNER))
    + tuple(f"tire{i + 1}" for i in range(N_CORNER)) + tuple(f"u{i + 1}" for i in range(N_CORNER)))


@dataclass(frozen=True)
class LinearController:
    """A linear sampled controller (see the module docstring); ``noisy``: its sensors have noise Vd."""

    Mx: np.ndarray  # (nm, 18) measurement from the design state
    Mu: np.ndarray  # (nm, 4) measurement from the force still applied
    Dm: np.ndarray  # (4, nm)
    Du: np.ndarray  # (4, 4)
    Cc: np.ndarray  # (4, nz)
    Azz: np.ndarray  # (nz, nz)
    Azm: np.ndarray  # (nz, nm)
    Azu: np.ndarray  # (nz, 4)
    noisy: bool = False

    @classmethod
    def static(cls, Mx: np.ndarray, Mu: np.ndarray, gain: np.ndarray, noisy: bool = False) -> "LinearController":
        """The law u_k = gain m_k (no controller state)."""
        m = gain.shape[1]
        return cls(Mx=Mx, Mu=Mu, Dm=gain, Du=np.zeros((N_CORNER, N_CORNER)), Cc=np.zeros((N_CORNER, 0)),
                   Azz=np.zeros((0, 0)), Azm=np.zeros((0, m)), Azu=np.zeros((0, N_CORNER)), noisy=noisy)


def passive_controller() -> LinearController:
    """Zero force."""
    return LinearController.static(np.zeros((0, N_AUG)), np.zeros((0, N_CORNER)), np.zeros((N_CORNER, 0)))


def lqr_controller(d: LqrDesign) -> LinearController:
    """Full-state LQR: u_k = -K x_k with the whole design state measured exactly."""
    return LinearController.static(np.eye(N_AUG), np.zeros((N_AUG, N_CORNER)), -d.K)


def sensor_feedback_controller(sm: SampledModel, K: np.ndarray) -> LinearController:
    """Static output feedback u_k = -K y_k on the sensors (SENSOR_NAMES), with their noise."""
    return LinearController.static(sm.model.C, sm.model.D, -K, noisy=True)


def skyhook_controller(p: VehicleParams, c_sky: float, c_ground: float) -> LinearController:
    """The active skyhook/groundhook law (``fullcar.skyhook``) on its plant outputs v1..v7, vr1..vr4."""
    lm = linearize(p)
    rows = lm.output_rows(SKYHOOK_INPUTS)
    Mx = np.hstack((lm.C[rows], lm.Dr[rows]))
    return LinearController.static(Mx, lm.Du[rows], skyhook_gain(p, c_sky, c_ground))


def lqg_controller(d: LqgDesign) -> LinearController:
    """The LQG law of ``LqgRuntime`` (current estimator): zeta is the a-priori estimate.

    x_post = (I - MC) zeta + M (y - D u_prev), u = -K x_post, zeta' = (Phi - Gamma K) x_post.
    """
    I = np.eye(N_AUG)
    C, D, M, K = d.model.C, d.model.D, d.M, d.K
    closed = d.Phi - d.Gamma @ K
    return LinearController(Mx=C, Mu=D, Dm=-K @ M, Du=K @ M @ D, Cc=-K @ (I - M @ C),
                            Azz=closed @ (I - M @ C), Azm=closed @ M, Azu=-closed @ M @ D, noisy=True)


@dataclass(frozen=True)
class ClosedLoop:
    """eta_{k+1} = F eta_k + Gw w_k + Gv v_k; u_k = U eta_k + Uv v_k; eta = (x (18), zeta, u_prev)."""

    sampled: SampledModel
    controller: LinearController
    F: np.ndarray
    Gw: np.ndarray
    Gv: np.ndarray
    U: np.ndarray
    Uv: np.ndarray

    @property
    def spectral_radius(self) -> float:
        """Largest |eigenvalue| of F (< 1: stable)."""
        return float(np.max(np.abs(np.linalg.eigvals(self.F)))) if self.F.size else 0.0

    def performance_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(Cp, Dpv) with performance outputs p_k = Cp eta_k + Dpv v_k (PERFORMANCE_NAMES order)."""
        am = self.sampled.model
        n = self.F.shape[0]
        up = slice(n - N_CORNER, n)
        i_acc = SENSOR_NAMES.index("acc5")
        Cp = np.zeros((len(PERFORMANCE_NAMES), n))
        Cp[0, :N_AUG] = am.C[i_acc]
        Cp[0, up] = am.D[i_acc]
        Cp[1:5, :N_AUG] = am.C[:N_CORNER]
        Cp[5:9, :N_AUG] = am.Cz[1 + N_CORNER:1 + 2 * N_CORNER]
        Cp[9:13] = self.U
        Dpv = np.zeros((len(PERFORMANCE_NAMES), self.Gv.shape[1]))
        Dpv[9:13] = self.Uv
        return Cp, Dpv


def closed_loop(sm: SampledModel, ctrl: LinearController) -> ClosedLoop:
    """The closed loop of controller ``ctrl`` on the sampled design model ``sm``."""
    nz, nm = ctrl.Azz.shape[0], ctrl.Mx.shape[0]
    n = N_AUG + nz + N_CORNER
    x, z, up = slice(0, N_AUG), slice(N_AUG, N_AUG + nz), slice(N_AUG + nz, n)
    U = np.zeros((N_CORNER, n))
    U[:, x] = ctrl.Dm @ ctrl.Mx
    U[:, z] = ctrl.Cc
    U[:, up] = ctrl.Dm @ ctrl.Mu + ctrl.Du
    Uv = ctrl.Dm if ctrl.noisy else np.zeros((N_CORNER, nm))
    F = np.zeros((n, n))
    F[x, x] = sm.Phi
    F[x] += sm.Gamma @ U
    F[z, x] = ctrl.Azm @ ctrl.Mx
    F[z, z] = ctrl.Azz
    F[z, up] = ctrl.Azm @ ctrl.Mu + ctrl.Azu
    F[up] = U
    Gw = np.zeros((n, N_AUG))
    Gw[x] = np.eye(N_AUG)
    Gv = np.zeros((n, nm))
    if ctrl.noisy:
        Gv[x] = sm.Gamma @ ctrl.Dm
        Gv[z] = ctrl.Azm
        Gv[up] = ctrl.Dm
    return ClosedLoop(sampled=sm, controller=ctrl, F=F, Gw=Gw, Gv=Gv, U=U, Uv=Uv)


def _sensor_noise(loop: ClosedLoop, sensor_noise: bool) -> np.ndarray:
    nm = loop.Gv.shape[1]
    if not (sensor_noise and loop.controller.noisy):
        return np.zeros((nm, nm))
    if nm != len(SENSOR_NAMES):
        raise ValueError("sensor noise Vd is defined for the sensors SENSOR_NAMES only")
    return loop.sampled.Vd


@single_threaded
def covariance(loop: ClosedLoop, sensor_noise: bool = True) -> np.ndarray:
    """Stationary covariance of eta at the sample instants (discrete Lyapunov equation).

    Raises
    ------
    ValueError
        If the loop is not stable.
    """
    radius = loop.spectral_radius
    if not radius < 1.0:
        raise ValueError(f"closed loop not stable: spectral radius {radius:.6f} >= 1")
    Vd = _sensor_noise(loop, sensor_noise)
    sigma = loop.Gw @ loop.sampled.Wd @ loop.Gw.T + loop.Gv @ Vd @ loop.Gv.T
    X = solve_dlyap(loop.F, 0.5 * (sigma + sigma.T))
    return 0.5 * (X + X.T)


@single_threaded
def expected_cost(loop: ClosedLoop, sensor_noise: bool = True) -> float:
    """Expected cost per sample E[x'Qd x + 2 x'Nd u + u'Rd u] on the design model.

    The same quantity as trace(S Wd) for a full-state gain (it omits the same
    control-independent intersample noise cost), so costs of different controllers compare.
    """
    sm = loop.sampled
    n = loop.F.shape[0]
    E = np.zeros((N_AUG, n))
    E[:, :N_AUG] = np.eye(N_AUG)
    U = loop.U
    q = E.T @ sm.Qd @ E + E.T @ sm.Nd @ U + U.T @ sm.Nd.T @ E + U.T @ sm.Rd @ U
    Vd = _sensor_noise(loop, sensor_noise)
    return float(np.sum(q * covariance(loop, sensor_noise)) + np.trace(loop.Uv.T @ sm.Rd @ loop.Uv @ Vd))


@single_threaded
def design_rms(loop: ClosedLoop, sensor_noise: bool = False) -> np.ndarray:
    """RMS of the performance outputs (PERFORMANCE_NAMES) at the sample instants, design road model."""
    Cp, Dpv = loop.performance_matrices()
    X = covariance(loop, sensor_noise)
    Vd = _sensor_noise(loop, sensor_noise)
    var = np.einsum("ij,jk,ik->i", Cp, X, Cp) + np.einsum("ij,jk,ik->i", Dpv, Vd, Dpv)
    return np.sqrt(np.maximum(var, 0.0))


# --------------------------------------------------------------------------------------
# Measured road: exogenous road, exact sampled response to each road sinusoid
# --------------------------------------------------------------------------------------

ROAD = slice(N_STATE, N_AUG)  # road columns of the design state


def road_line_spectrum(road: RoadSettings) -> tuple[np.ndarray, np.ndarray]:
    """Temporal frequencies [Hz] and variance per line of one track of a stochastic road.

    The RoadInput FMU synthesizes a track of length L as a sum of cosines on the bins
    n_k = k / L [cycles/m] with variance psd(n_k) / L each (``fullcar.road``); at speed v a
    line is at f_k = v n_k. Only the stochastic profiles have such a spectrum.
    """
    if road.profile not in ("iso8608", "white_noise"):
        raise ValueError(f"road profile {road.profile!r} is not stochastic (need iso8608 or white_noise)")
    points = round(road.road_length / road.spatial_step)
    length = points * road.spatial_step
    n = np.arange(points // 2 + 1) / length
    if road.profile == "iso8608":
        band = (n >= road.n_min) & (n <= road.n_max)
        psd = iso8608_psd(n[band], road.iso_class)
    else:
        band = (n > 0.0) & (n <= road.white_noise_bandwidth / road.speed)
        psd = np.full(np.count_nonzero(band), road.white_noise_rms**2 * length / np.count_nonzero(band))
    return road.speed * n[band], psd / length


def _road_operator(sm: SampledModel, omega: np.ndarray) -> np.ndarray:
    """Gr(w) = int_0^T e^{A(T-s)} Br e^{jws} ds for the vehicle (14 states): (n_w, 14, 4).

    x_{k+1} = Phi x_k + Gamma u_k + Gr(w) Z e^{jw t_k} exactly for the road z0(t) = Z e^{jwt}.
    With A = W diag(lam) W^-1: Gr = W diag((e^{jwT} - e^{lam T}) / (jw - lam)) W^-1 Br.
    """
    A = sm.model.A[:N_STATE, :N_STATE]
    Br = sm.model.A[:N_STATE, ROAD]
    T = sm.settings.sample_period
    lam, W = np.linalg.eig(A)
    WiBr = np.linalg.solve(W, Br)
    jw = 1j * omega[:, None]
    factor = (np.exp(jw * T) - np.exp(lam[None, :] * T)) / (jw - lam[None, :])
    return W @ (factor[:, :, None] * WiBr[None])


@single_threaded
def frequency_response(loop: ClosedLoop, omega: np.ndarray) -> np.ndarray:
    """Sampled response of the performance outputs to a road sinusoid at each wheel: (n_w, 13, 4).

    The loop of ``loop``'s controller with the road states removed and the road exogenous,
    measured by the controller as it is (Mx's road columns) and driving the plant exactly.
    """
    sm = loop.sampled
    n = loop.F.shape[0]
    keep = np.r_[0:N_STATE, N_AUG:n]
    F = loop.F[np.ix_(keep, keep)]
    B0 = loop.F[keep, ROAD].copy()
    B0[:N_STATE] -= sm.Phi[:N_STATE, ROAD]  # the design model's filter coupling; replaced by Gr(w)
    Cp, _ = loop.performance_matrices()
    Ck, Dr = Cp[:, keep], Cp[:, ROAD]
    Gr = _road_operator(sm, omega)
    z = np.exp(1j * omega * sm.settings.sample_period)
    lam, V = np.linalg.eig(F)
    CV = Ck @ V
    if np.linalg.cond(V) < 1e8:
        Vi = np.linalg.inv(V)
        VB = (Vi @ B0)[None] + Vi[:, :N_STATE] @ Gr  # (n_w, n, 4)
        VB *= (1.0 / (z[:, None] - lam[None, :]))[:, :, None]
        return CV @ VB + Dr[None]
    B = B0[None].astype(complex).repeat(len(omega), axis=0)
    B[:, :N_STATE] += Gr
    out = np.empty((len(omega), Ck.shape[0], N_CORNER), dtype=complex)
    eye = np.eye(F.shape[0])
    for i0 in range(0, len(omega), 256):
        sl = slice(i0, i0 + 256)
        sol = np.linalg.solve(z[sl, None, None] * eye[None] - F[None], B[sl])
        out[sl] = np.einsum("pi,wik->wpk", Ck, sol) + Dr[None]
    return out


@single_threaded
def road_rms(loop: ClosedLoop, road: RoadSettings) -> np.ndarray:
    """Expected RMS of the performance outputs at the sample instants on a stochastic road.

    The road as the RoadInput FMU makes it: a line spectrum per track (``road_line_spectrum``),
    the right track ``c * left + sqrt(1 - c^2) * other`` (c = ``road.coherence``), the rear wheels
    on the front track delayed by wheelbase / speed. Expectation over the random phases; a run
    over one road period (road_length / speed) with a linear plant reproduces it up to the
    cross terms of the random phases and the co-simulation's holding of the road over each step.
    """
    f, var = road_line_spectrum(road)
    omega = 2.0 * math.pi * f
    h = frequency_response(loop, omega)
    c = road.coherence
    s = math.sqrt(max(0.0, 1.0 - c * c))
    delay = np.exp(-1j * omega * road.wheelbase / road.speed)
    one = np.ones_like(delay)
    left = np.stack([one, c * one, delay, c * delay], axis=1)  # (n_w, 4)
    other = np.stack([0 * one, s * one, 0 * delay, s * delay], axis=1)
    total = np.zeros(h.shape[1])
    for track in (left, other):
        resp = np.einsum("wpk,wk->wp", h, track)
        total += var @ np.abs(resp) ** 2
    return np.sqrt(total)


__all__ = ["ClosedLoop", "LinearController", "PERFORMANCE_NAMES", "closed_loop", "covariance", "design_rms",
           "expected_cost", "frequency_response", "lqg_controller", "lqr_controller", "passive_controller",
           "road_line_spectrum", "road_rms", "sensor_feedback_controller", "skyhook_controller"]
