"""The Kalman filter check's experiment and its theory (verification section 4).

The experiment (:data:`KALMAN_ROAD`, the step, the settling time) and what linear theory
expects of it: the error combinations whose NEES is reported (:func:`state_subsets`), the
stationary error covariances under the real road (:func:`predicted_statistics`) and the
statistics of a record of the same length over an ensemble of offline repetitions
(:func:`ensemble_statistics`, on the exact zero-order hold of the linear plant,
:func:`truth_matrices`). The measurements are in :mod:`harness.verify.kalman`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_lyapunov

from fullcar.design import N_AUG, SENSOR_NAMES, LqgDesign, LqgSettings
from fullcar.linear import linearize
from fullcar.model import N_CORNER, N_DOF, N_STATE, deflection_matrix
from fullcar.params import VehicleParams
from fullcar.road import ISO8608_N0, RoadSettings, iso8608_psd
from fullcar.zoh import zoh

__all__ = [
    "KALMAN_ROAD", "Ensemble", "Prediction", "ensemble_statistics", "model_psd", "predicted_statistics",
    "road_samples", "state_subsets", "truth_matrices", "truth_states",
]

STEP = 1e-3  # [s] communication step = controller sample period (the shipped 1 ms)
SPEED = 20.0  # [m/s] the design speed
ISO_CLASS = "C"
# The road for the filter: ISO class C at the design speed and roughness, left/right
# independent (coherence 0, as the design model's independent wheels). n_max = 49 cycles/m
# (the grid's Nyquist is 50): sampled every 2 cm at 1 kHz, the track's content above
# 500 Hz folds back, as the continuous white noise of the design model does when it is
# discretized; with the ISO default n_max = 2.83 the track has none of it and the
# accelerometer's innovation variance falls 7 % short of C P C' + V.
KALMAN_ROAD: dict = {"profile": "iso8608", "iso_class": ISO_CLASS, "speed": SPEED, "coherence": 0.0,
                     "n_min": 0.011, "n_max": 49.0, "spatial_step": 0.01, "road_length": 2000.0,
                     "seed": 7}
SETTLE = 5.0  # [s] dropped at the start: the plant starts at rest on a road that is not flat
STOP_TIME = 30.0
QUICK_STOP_TIME = 20.0
REPLAY_STOP_TIME = 5.0
NOISE_SEED = 11
LAGS = 20
BATCH = 1.0  # [s] batch length for the standard error of the means


def state_subsets(params: VehicleParams | None = None) -> dict[str, np.ndarray]:
    """Linear maps T from the 18 design states to the error combinations whose NEES is reported.

    ``full``: all 18. ``vehicle``: the 14 vehicle states. ``relative`` (10): suspension
    deflections zr1..zr4, wheel velocities v1..v4, pitch and roll rates v6, v7: what the
    sensors see and where the road model matches the road. ``low-frequency`` (8): what the
    filter knows only from its road model at low frequency or via the held road: body
    heave, pitch and roll angles, heave velocity v5, tire deflections z_i - z0_i.
    """
    p = params or VehicleParams()
    eye = np.eye(N_AUG)
    T = np.zeros((N_CORNER, N_AUG))
    T[:, :N_DOF] = deflection_matrix(p)
    tire = np.zeros((N_CORNER, N_AUG))
    for i in range(N_CORNER):
        tire[i, i], tire[i, N_STATE + i] = 1.0, -1.0
    rel = np.vstack((T, eye[N_DOF:N_DOF + 4], eye[[N_DOF + 5, N_DOF + 6]]))
    low = np.vstack((eye[[4, 5, 6, N_DOF + 4]], tire))
    return {"full": eye, "vehicle": eye[:N_STATE], "relative": rel, "low-frequency": low}


@dataclass
class Prediction:
    """Covariances under the real road: a priori, a posteriori error, innovations; and the filter's."""

    prior: np.ndarray
    post: np.ndarray
    innovation: np.ndarray
    filter_post: np.ndarray  # (I - M C) P
    filter_innovation: np.ndarray  # C P C' + V

    def nees(self, T: np.ndarray) -> float:
        """Expected NEES of the combinations T e under the real road: tr((T P+ T')^-1 T Sigma+ T')."""
        return float(np.trace(np.linalg.solve(T @ self.filter_post @ T.T, T @ self.post @ T.T)))


def _road_lines(road: RoadSettings) -> tuple[np.ndarray, np.ndarray]:
    """Spatial frequencies [cycles/m] and variances [m^2] of the generator's spectral lines."""
    points = round(road.road_length / road.spatial_step)
    n = np.arange(points // 2 + 1) / (points * road.spatial_step)
    n = n[(n >= road.n_min) & (n <= road.n_max)]
    return n, iso8608_psd(n, road.iso_class) / road.road_length


def predicted_statistics(design: LqgDesign, road: dict = KALMAN_ROAD, step: float = STEP,
                         independent_tracks: bool = False, road_hold: str = "end",
                         params: VehicleParams | None = None) -> Prediction:
    """Steady-state error covariances of the filter (u = 0) on the linear plant driven by the real road.

    Truth: ``x_{k+1} = Phi_v x_k + Gamma_r r_{k+1}`` (the plant's exact zero-order hold with
    the road held at the step's end, as Gauss-Seidel gives it; ``road_hold="start"``: r_k),
    augmented with the road samples ``r_k`` as the four road states. With ``F = Phi (I - M C)``
    the a priori error obeys ``e_{k+1} = F e_k + w_k - Phi M n_k`` with the road-driven
    ``w_k = X_{k+1} - Phi X_k``, a linear filter of the road. The road is a sum of cosines
    (the generator's lines, random phases), so the covariance is the sum over lines of
    ``var_l * Re(g g^*)`` with ``g`` the response at the line's sampled frequency (aliasing
    included), the rear wheels' line multiplied by ``exp(-i w d)``, ``d`` = wheelbase/speed in
    samples. The sensor-noise part solves a discrete Lyapunov equation.
    """
    p = params or VehicleParams()
    rs = RoadSettings(**{"wheelbase": p.wheelbase, **road})
    phi_v, gam_r = truth_matrices(step, p)
    Phi, M, C, P, V = design.Phi, design.M, design.model.C, design.P, design.Vd
    phi_xr = Phi[:N_STATE, N_STATE:]
    a = Phi[N_STATE:, N_STATE:]
    F = Phi @ (np.eye(N_AUG) - M @ C)
    n, var = _road_lines(rs)
    omega = 2.0 * np.pi * rs.speed * n * step  # rad/sample
    delay = rs.wheelbase / rs.speed / step
    sigma = np.zeros((N_AUG, N_AUG))
    eye = np.eye(N_AUG)
    for s in range(0, omega.size, 4000):
        w, v = omega[s:s + 4000], var[s:s + 4000]
        z = np.exp(1j * w)[:, None, None]
        bw = np.zeros((w.size, N_AUG, N_CORNER), dtype=complex)
        bw[:, :N_STATE] = (z if road_hold == "end" else 1.0) * gam_r - phi_xr
        bw[:, N_STATE:] = z * np.eye(N_CORNER) - a
        H = np.linalg.solve(z * eye - F, bw)  # (lines, 18, 4): road corner -> a priori error
        if independent_tracks:
            gains = [H[:, :, c] for c in range(N_CORNER)]
        else:
            lag = np.exp(-1j * w * delay)[:, None]
            gains = [H[:, :, side] + H[:, :, side + 2] * lag for side in (0, 1)]  # left, right tracks
        for g in gains:
            sigma += np.einsum("k,ki,kj->ij", v, g, g.conj()).real
    sigma += solve_discrete_lyapunov(F, Phi @ M @ V @ M.T @ Phi.T)
    sigma = 0.5 * (sigma + sigma.T)
    imc = eye - M @ C
    post = imc @ sigma @ imc.T + M @ V @ M.T
    return Prediction(prior=sigma, post=0.5 * (post + post.T), innovation=C @ sigma @ C.T + V,
                      filter_post=design.posterior_covariance, filter_innovation=C @ P @ C.T + V)


def model_psd(n: np.ndarray, settings: LqgSettings) -> np.ndarray:
    """Spatial displacement PSD [m^3] of the design road model: Gd(n0) n0^2 / (n^2 + n_c^2)."""
    return settings.road_roughness * ISO8608_N0**2 / (n**2 + settings.road_cutoff**2)


# --------------------------------------------------------------------------------------
# Finite-record expectation: an ensemble of roads and noise, offline
# --------------------------------------------------------------------------------------

def truth_matrices(step: float = STEP, params: VehicleParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order hold of the linear plant: x_{k+1} = Phi_v x_k + Gamma_r r (road held)."""
    lm = linearize(params or VehicleParams())
    return zoh(lm.A, lm.Br, step)


def road_samples(road: dict, seeds, times: np.ndarray, params: VehicleParams | None = None) -> np.ndarray:
    """Road elevations (realizations, samples, 4) of the generator for each seed."""
    from fullcar.road import RoadProfile

    p = params or VehicleParams()
    return np.stack([RoadProfile(RoadSettings(**{"wheelbase": p.wheelbase, **road, "seed": int(s)}))
                     .elevations_at(times) for s in seeds])


def truth_states(roads: np.ndarray, step: float = STEP) -> np.ndarray:
    """Plant states (realizations, samples, 14) from rest, the road held at each step's end (Gauss-Seidel)."""
    phi_v, gam_r = truth_matrices(step)
    x = np.zeros((roads.shape[0], roads.shape[1], N_STATE))
    for k in range(roads.shape[1] - 1):
        x[:, k + 1] = x[:, k] @ phi_v.T + roads[:, k + 1] @ gam_r.T
    return x


@dataclass
class Ensemble:
    """Expected statistics of one record (same length, same start) over independent roads and noise."""

    realizations: int
    nees_mean: dict[str, float]  # ensemble mean of the record's mean NEES
    nees_std: dict[str, float]  # spread of the record's mean NEES between realizations
    per_state: np.ndarray  # ensemble mean of mean(e_i^2) / P+_ii
    innovation_ratio_std: np.ndarray  # spread of the record's innovation variance ratio
    nees_series: dict[str, np.ndarray]  # ensemble mean NEES per sample


def ensemble_statistics(design: LqgDesign, road: dict = KALMAN_ROAD, stop_time: float = STOP_TIME,
                        realizations: int = 40, seed: int = 1000) -> Ensemble:
    """The filter (u = 0) on ``realizations`` offline copies of the experiment: exact linear plant, other road seeds.

    The filter's slowest error modes decay in minutes (see the section), so over a record of
    tens of seconds the NEES of the states they touch has not reached its stationary value;
    this gives the value and spread to expect for the record actually run.
    """
    n = round(stop_time / STEP) + 1
    k0 = round(SETTLE / STEP)
    times = np.arange(n) * STEP
    seeds = [seed + i for i in range(realizations)]
    roads = road_samples(road, seeds, times)
    phi_v, gam_r = truth_matrices()
    x = np.zeros((realizations, N_STATE))
    rng = np.random.default_rng(seed)
    sigma = np.sqrt(np.diag(design.Vd))
    C, M, Phi = design.model.C, design.M, design.Phi
    subsets = state_subsets()
    ppost = design.posterior_covariance
    s_f = C @ design.P @ C.T + design.Vd
    prior = np.zeros((realizations, N_AUG))
    outer = np.zeros((realizations, N_AUG, N_AUG))
    nu2 = np.zeros((realizations, len(SENSOR_NAMES)))
    shown = ("full", "relative")
    inv = {k: np.linalg.inv(subsets[k] @ ppost @ subsets[k].T) for k in shown}
    series = {k: np.zeros(n - k0) for k in shown}
    for k in range(n):
        y = x @ C[:, :N_STATE].T + rng.standard_normal((realizations, len(SENSOR_NAMES))) * sigma
        nu = y - prior @ C.T
        post = prior + nu @ M.T
        if k >= k0:
            err = np.concatenate((x, roads[:, k]), axis=1) - post
            outer += err[:, :, None] * err[:, None, :]
            nu2 += nu ** 2
            for name in shown:
                te = err @ subsets[name].T
                series[name][k - k0] = float(np.mean(np.einsum("ri,ij,rj->r", te, inv[name], te)))
        prior = post @ Phi.T
        if k + 1 < n:
            x = x @ phi_v.T + roads[:, k + 1] @ gam_r.T  # the road held at the step's end
    outer /= n - k0
    means, stds = {}, {}
    for name, T in subsets.items():
        w = T.T @ np.linalg.inv(T @ ppost @ T.T) @ T
        vals = np.einsum("ij,rji->r", w, outer)
        means[name], stds[name] = float(vals.mean()), float(vals.std(ddof=1))
    per_state = np.mean(np.diagonal(outer, axis1=1, axis2=2), axis=0) / np.diag(ppost)
    ratio = nu2 / (n - k0) / np.diag(s_f)
    return Ensemble(realizations, means, stds, per_state, ratio.std(axis=0, ddof=1), series)
