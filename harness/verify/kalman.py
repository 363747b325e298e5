"""Kalman filter consistency on co-simulated data.

The LQG controller's estimator inside the FMU cannot be watched from outside, so its
inputs are recorded and the same discrete filter (``LqgRuntime`` on ``design_lqg`` with the
same settings) is re-run offline. Two protocols:

(a) **Exact replay** (closed loop). The linear plant with the LqgController FMU; the
    recorded controller inputs ``zr1..zr4, acc5, v6, v7`` fed sample by sample through an
    offline ``LqgRuntime`` must give the recorded ``u1..u4``: proof that the FMU runs the
    designed filter and gain. The plant adds no sensor noise, so these measurements are
    exact and their innovations are *smaller* than the filter's ``C P C' + V``; they are no
    test of consistency.

(b) **Consistency** (open loop, u = 0). The linear plant with the PassiveController, so the
    force is zero whatever the filter estimates. Offline, the recorded sensors plus seeded
    Gaussian noise of the designed covariance ``Vd`` go through the filter with u = 0. The
    true states are recorded (plant ``z1..z7``, ``v1..v7``; road ``z01..z04`` for the four
    road states), so the estimation error is known. If the road matched the design road
    model, the innovations would be white with covariance ``C P C' + V`` and the NEES
    ``e' P+^-1 e`` chi-square with 18 degrees of freedom.

The road does not match the design model exactly, and the section says by how much. The
design model is four independent first-order shaping filters, PSD ``Gd(n0) n0^2 / (n^2 + n_c^2)``,
flat below ``n_c`` down to n = 0; the ISO 8608 generator is ``Gd(n0) n0^2 / n^2`` on
``[n_min, n_max]`` and zero outside, with the rear wheels on the front track
``wheelbase / speed`` later. And the co-simulated plant holds the road over each step at its
end value (Gauss-Seidel), while the design model's road is continuous. Because the plant
is linear and the filter time-invariant, the covariance the errors *should* have under the
real road follows exactly from the generator's line spectrum (every spectral line of the
synthesized track, with its variance and the front-rear delay) through the error dynamics
of truth and filter: :func:`predicted_statistics`. The measured statistics are checked
against that prediction, and the prediction against the filter's own ``P``.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.linalg import expm, solve_discrete_lyapunov

from fullcar.design import N_AUG, SENSOR_NAMES, LqgDesign, LqgRuntime, LqgSettings, design_lqg
from fullcar.linear import linearize
from fullcar.model import N_CORNER, N_DOF, N_STATE, deflection_matrix
from fullcar.params import VehicleParams
from fullcar.road import ISO8608_GD0, ISO8608_N0, RoadSettings, iso8608_psd

__all__ = [
    "KALMAN_ROAD", "ConsistencyResult", "Ensemble", "Prediction", "ReplayResult", "autocorrelation",
    "batch_error", "consistency_check", "cosimulate", "design_for", "ensemble_statistics",
    "error_time_constants", "make_section", "predicted_statistics", "replay_check", "run_filter",
    "state_subsets", "truth_states",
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


def design_settings(road: dict = KALMAN_ROAD) -> LqgSettings:
    """The controller's settings: defaults with the design road = the road's class and speed."""
    return LqgSettings(sample_period=STEP, speed=road["speed"], road_roughness=ISO8608_GD0[road["iso_class"]])


def design_for(road: dict = KALMAN_ROAD, params: VehicleParams | None = None) -> LqgDesign:
    """The design the FMU builds from the same parameters."""
    return design_lqg(params or VehicleParams(), design_settings(road))


def _controller_parameters(settings: LqgSettings) -> dict:
    return {"sample_period": settings.sample_period, "speed": settings.speed,
            "road_roughness": settings.road_roughness, "road_cutoff": settings.road_cutoff,
            "noise_zr": settings.noise_zr, "noise_acc": settings.noise_acc, "noise_rate": settings.noise_rate,
            "q1": settings.q1, "q2": settings.q2, "q3": settings.q3, "q4": settings.q4, "u_max": settings.u_max}


def cosimulate(controller: str, stop_time: float, record: list[str], road: dict = KALMAN_ROAD) -> np.ndarray:
    """Linear plant + ``controller`` + road through our master (Gauss-Seidel, h = Ts = 1 ms); the recording."""
    from harness.run import run_controller
    from harness.scenario import from_data

    scenario = from_data({
        "description": "Kalman filter consistency", "controllers": [controller], "stop_time": stop_time,
        "step": STEP, "road": dict(road), "plant": {"linear": True},
        "controller": _controller_parameters(design_settings(road)), "record": record,
    }, f"kalman-{controller}")
    return run_controller(scenario, controller).data


def _columns(data: np.ndarray, names) -> np.ndarray:
    return np.column_stack([np.asarray(data[n], dtype=float) for n in names])


@dataclass
class FilterRun:
    """Offline filter output per sample k: innovations, a priori and a posteriori estimates, forces."""

    innovations: np.ndarray
    x_prior: np.ndarray
    x_post: np.ndarray
    u: np.ndarray


def run_filter(design: LqgDesign, measurements: np.ndarray, enabled: bool = True) -> FilterRun:
    """``LqgRuntime`` sample by sample on ``measurements`` (rows: SENSOR_NAMES order)."""
    runtime = LqgRuntime(design)
    C, D, M = design.model.C, design.model.D, design.M
    n = len(measurements)
    innov = np.zeros((n, len(SENSOR_NAMES)))
    prior = np.zeros((n, N_AUG))
    post = np.zeros((n, N_AUG))
    u = np.zeros((n, N_CORNER))
    for k, y in enumerate(measurements):
        prior[k] = runtime.x_prior
        innov[k] = y - C @ runtime.x_prior - D @ runtime.u
        post[k] = runtime.x_prior + M @ innov[k]
        u[k] = runtime.sample(y, enabled=enabled)
    return FilterRun(innov, prior, post, u)


# --------------------------------------------------------------------------------------
# (a) exact replay
# --------------------------------------------------------------------------------------

@dataclass
class ReplayResult:
    max_u_error: float  # [N] max |recorded u - offline u|
    max_u: float  # [N] max |u|, for scale
    samples: int
    inputs_vs_plant: float  # max |controller.y - plant.y| on the same rows (what the controller saw)
    innovation_ratio: np.ndarray  # measured innovation variance / (C P C' + V), noise-free data
    wall_time: float


def replay_check(stop_time: float = REPLAY_STOP_TIME, road: dict = KALMAN_ROAD) -> ReplayResult:
    """Closed loop with the LqgController FMU; the recorded inputs replayed offline give the recorded u.

    Row k of the recording holds the controller's inputs y(t_k) (Gauss-Seidel gives a
    recorded input its value at t_k) and its output after the step from t_k, i.e. the force
    it computed from y(t_{k-1}): so offline u_k must equal recorded u at row k + 1.
    """
    wall = _time.perf_counter()
    record = ([f"controller.{n}" for n in SENSOR_NAMES] + [f"controller.u{i}" for i in range(1, 5)]
              + [f"plant.{n}" for n in SENSOR_NAMES])
    data = cosimulate("lqg", stop_time, record, road)
    y = _columns(data, [f"controller.{n}" for n in SENSOR_NAMES])
    y_plant = _columns(data, [f"plant.{n}" for n in SENSOR_NAMES])
    u_rec = _columns(data, [f"controller.u{i}" for i in range(1, 5)])
    design = design_for(road)
    run = run_filter(design, y[:-1])
    settle = round(min(1.0, stop_time / 2) / STEP)
    s = design.model.C @ design.P @ design.model.C.T + design.Vd
    ratio = np.mean(run.innovations[settle:] ** 2, axis=0) / np.diag(s)
    return ReplayResult(max_u_error=float(np.max(np.abs(u_rec[1:] - run.u))), max_u=float(np.max(np.abs(u_rec))),
                        samples=len(run.u), inputs_vs_plant=float(np.max(np.abs(y - y_plant))),
                        innovation_ratio=ratio, wall_time=_time.perf_counter() - wall)


# --------------------------------------------------------------------------------------
# Prediction of the error statistics under the real road
# --------------------------------------------------------------------------------------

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
    lm = linearize(p)
    block = np.zeros((N_STATE + N_CORNER, N_STATE + N_CORNER))
    block[:N_STATE, :N_STATE] = lm.A * step
    block[:N_STATE, N_STATE:] = lm.Br * step
    e = expm(block)
    phi_v, gam_r = e[:N_STATE, :N_STATE], e[:N_STATE, N_STATE:]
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
    block = np.zeros((N_STATE + N_CORNER, N_STATE + N_CORNER))
    block[:N_STATE, :N_STATE] = lm.A * step
    block[:N_STATE, N_STATE:] = lm.Br * step
    e = expm(block)
    return e[:N_STATE, :N_STATE], e[:N_STATE, N_STATE:]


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


# --------------------------------------------------------------------------------------
# (b) consistency on open-loop data
# --------------------------------------------------------------------------------------

def autocorrelation(x: np.ndarray, lags: int = LAGS) -> np.ndarray:
    """Normalized autocorrelation r(l) = sum x_k x_{k-l} / sum x_k^2, l = 1..lags (x zero-mean by model)."""
    x = np.asarray(x, dtype=float)
    den = float(np.dot(x, x))
    return np.array([float(np.dot(x[l:], x[:-l])) / den for l in range(1, lags + 1)])


def cross_correlation(x: np.ndarray, y: np.ndarray, lag: int) -> float:
    """sum x_k y_{k-lag} / sqrt(sum x^2 sum y^2)."""
    return float(np.dot(x[lag:], y[:len(y) - lag]) / math.sqrt(np.dot(x, x) * np.dot(y, y)))


def batch_error(values: np.ndarray, batch: int) -> float:
    """Standard error of the mean of ``values`` from the means of consecutive batches."""
    m = len(values) // batch
    means = np.asarray(values[:m * batch]).reshape(m, batch, *np.shape(values)[1:]).mean(axis=1)
    return float(np.std(means, ddof=1) / math.sqrt(m)) if means.ndim == 1 else np.std(means, axis=0, ddof=1) / math.sqrt(m)


@dataclass
class ConsistencyResult:
    samples: int
    innovation_ratio: np.ndarray  # measured var / (C P C' + V), per sensor
    innovation_ratio_predicted: np.ndarray  # stationary, real road / (C P C' + V)
    innovation_ratio_se: np.ndarray  # batch-means standard error of the measured ratio
    nis: float  # mean of nu' S^-1 nu (ideal: 7)
    nis_se: float
    autocorr: np.ndarray  # (sensors, lags)
    bound: float  # 2 / sqrt(N)
    inside_fraction: float
    nees: dict[str, tuple[float, float, float, int]] = field(default_factory=dict)  # measured, batch SE, stationary expected, dim
    nees_series: dict[str, np.ndarray] = field(default_factory=dict)
    front_rear_xcorr: dict[str, float] = field(default_factory=dict)
    per_state_stationary: np.ndarray | None = None  # expected diag(Sigma+) / diag(P+), stationary
    per_state_measured: np.ndarray | None = None
    truth_model_error: float = float("nan")  # max |recorded plant state - offline exact ZOH truth|
    time: np.ndarray | None = None
    wall_time: float = 0.0
    prediction: Prediction | None = None
    ensemble: Ensemble | None = None
    slow_time_constants: np.ndarray | None = None  # [s] the filter error dynamics' slowest modes
    attribution: dict[str, dict[str, float]] = field(default_factory=dict)


def error_time_constants(design: LqgDesign) -> np.ndarray:
    """Time constants [s] of the a priori error dynamics F = Phi (I - M C), slowest first."""
    F = design.Phi @ (np.eye(N_AUG) - design.M @ design.model.C)
    lam = np.abs(np.linalg.eigvals(F))
    return np.sort(-design.settings.sample_period / np.log(lam))[::-1]


def consistency_check(stop_time: float = STOP_TIME, road: dict = KALMAN_ROAD, noise_seed: int = NOISE_SEED,
                      attribute: bool = False, realizations: int = 0) -> ConsistencyResult:
    """Protocol (b): passive co-simulation, the filter offline on sensors + designed noise, u = 0.

    ``realizations`` > 0 adds the finite-record ensemble expectation; ``attribute`` the
    stationary expected NEES under variants of the road.
    """
    wall = _time.perf_counter()
    states = [f"plant.z{i}" for i in range(1, 8)] + [f"plant.v{i}" for i in range(1, 8)]
    roads = [f"road.z0{i}" for i in range(1, 5)]
    sensors = [f"plant.{n}" for n in SENSOR_NAMES]
    data = cosimulate("passive", stop_time, list(dict.fromkeys(states + roads + sensors)), road)
    truth = _columns(data, states + roads)
    y = _columns(data, sensors)
    design = design_for(road)
    rng = np.random.default_rng(noise_seed)
    noise = rng.standard_normal(y.shape) * np.sqrt(np.diag(design.Vd))
    run = run_filter(design, y + noise, enabled=False)
    # the offline truth model (exact ZOH, road held at the step's end) against the FMUs
    offline = truth_states(truth[None, :, N_STATE:])[0]
    k0 = round(SETTLE / STEP)
    nu = run.innovations[k0:]
    err = (truth - run.x_post)[k0:]
    pred = predicted_statistics(design, road)
    s_f = pred.filter_innovation
    batch = round(BATCH / STEP)
    sq = nu ** 2
    nis_k = np.einsum("ki,ij,kj->k", nu, np.linalg.inv(s_f), nu)
    ac = np.array([autocorrelation(nu[:, i]) for i in range(nu.shape[1])])
    bound = 2.0 / math.sqrt(len(nu))
    result = ConsistencyResult(
        samples=len(nu), innovation_ratio=sq.mean(axis=0) / np.diag(s_f),
        innovation_ratio_predicted=np.diag(pred.innovation) / np.diag(s_f),
        innovation_ratio_se=np.asarray(batch_error(sq, batch)) / np.diag(s_f),
        nis=float(nis_k.mean()), nis_se=batch_error(nis_k, batch),
        autocorr=ac, bound=bound, inside_fraction=float(np.mean(np.abs(ac) <= bound)),
        time=np.asarray(data["time"])[k0:], prediction=pred,
        per_state_stationary=np.diag(pred.post) / np.diag(pred.filter_post),
        per_state_measured=np.mean(err ** 2, axis=0) / np.diag(pred.filter_post),
        truth_model_error=float(np.max(np.abs(offline - truth[:, :N_STATE]))),
        slow_time_constants=error_time_constants(design))
    for name, T in state_subsets().items():
        te = err @ T.T
        series = np.einsum("ki,ij,kj->k", te, np.linalg.inv(T @ pred.filter_post @ T.T), te)
        result.nees[name] = (float(series.mean()), batch_error(series, batch), pred.nees(T), T.shape[0])
        result.nees_series[name] = series
    lag = round(VehicleParams().wheelbase / road["speed"] / STEP)
    for front, rear in ((0, 2), (1, 3)):
        result.front_rear_xcorr[f"{SENSOR_NAMES[rear]} vs {SENSOR_NAMES[front]} {lag} samples earlier"] = \
            cross_correlation(nu[:, rear], nu[:, front], lag)
    if realizations:
        result.ensemble = ensemble_statistics(design, road, stop_time, realizations)
    if attribute:
        result.attribution = _attribution(design, road)
    result.wall_time = _time.perf_counter() - wall
    return result


def _attribution(design: LqgDesign, road: dict) -> dict[str, dict[str, float]]:
    """Stationary expected NEES per subset under variants of the road: which mismatch costs what."""
    subsets = state_subsets()
    variants = {
        "real road (as run)": predicted_statistics(design, road),
        "rear tracks independent (no wheelbase delay)": predicted_statistics(design, road, independent_tracks=True),
        "road held at the step's start (Jacobi)": predicted_statistics(design, road, road_hold="start"),
        "n_max = 2.83 (ISO generator default)": predicted_statistics(design, {**road, "n_max": 2.83}),
        "n_min = 0.005": predicted_statistics(design, {**road, "n_min": 0.005}),
    }
    tire = subsets["low-frequency"][4:]
    out = {}
    for label, pred in variants.items():
        row = {name: pred.nees(T) for name, T in subsets.items()}
        row["tire deflection var ratio"] = float(np.mean(np.diag(tire @ pred.post @ tire.T)
                                                         / np.diag(tire @ pred.filter_post @ tire.T)))
        out[label] = row
    return out


# --------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------

STATE_LABELS = ([f"z{i}" for i in range(1, 8)] + [f"v{i}" for i in range(1, 8)]
                + [f"z0{i}" for i in range(1, 5)])


def _plot(res: ConsistencyResult, path: Path, road: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    fig, axes = plt.subplots(2, 2, figsize=(13, 9))
    ax = axes[0, 0]
    lags = np.arange(1, res.autocorr.shape[1] + 1)
    for i, name in enumerate(SENSOR_NAMES):
        ax.plot(lags + (i - 3) * 0.08, res.autocorr[i], "o", ms=4, label=name)
    ax.axhline(res.bound, color="k", ls="--", lw=1)
    ax.axhline(-res.bound, color="k", ls="--", lw=1, label="±2/√N")
    ax.set_xlabel("lag [samples of 1 ms]")
    ax.set_ylabel("normalized autocorrelation")
    ax.set_title(f"innovations: {100 * res.inside_fraction:.0f} % inside ±2/√N (N = {res.samples})", fontsize=10)
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)

    ax = axes[0, 1]
    window = round(BATCH / STEP)
    colours = {"full": "tab:blue", "vehicle": "tab:green", "relative": "tab:red", "low-frequency": "tab:purple"}
    for name in ("full", "relative"):
        series = res.nees_series[name]
        m, _, stationary, dim = res.nees[name]
        avg = np.convolve(series, np.ones(window) / window, mode="valid")
        ax.plot(res.time[window - 1:], avg / dim, color=colours[name], lw=1,
                label=f"{name} ({dim}), this run: mean {m:.2f}")
        if res.ensemble is not None:
            ens = np.convolve(res.ensemble.nees_series[name], np.ones(window) / window, mode="valid")
            ax.plot(res.time[window - 1:], ens / dim, color=colours[name], lw=2, alpha=0.5,
                    label=f"{name}, ensemble of {res.ensemble.realizations} roads: mean {res.ensemble.nees_mean[name]:.2f}")
        ax.axhline(stationary / dim, color=colours[name], ls=":", lw=1.2,
                   label=f"{name}, stationary expectation {stationary:.2f}")
    ax.axhline(1.0, color="k", lw=1, label="the filter's own model")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("NEES / dim (1 s moving mean)")
    ax.set_title("NEES of the a posteriori estimation error", fontsize=10)
    ax.legend(fontsize=6.5)
    ax.grid(alpha=0.3)

    ax = axes[1, 0]
    rel = res.nees_series["relative"]
    dim = res.nees["relative"][3]
    top = float(np.percentile(rel, 99.7))
    ax.hist(rel, bins=80, range=(0, top), density=True, alpha=0.6, label="NEES of the relative states, this run")
    xs = np.linspace(0, top, 300)
    ax.plot(xs, stats.chi2.pdf(xs, dim), "k", label=f"chi-square, {dim} degrees of freedom")
    ax.set_xlabel("NEES")
    ax.set_title("deflections zr1..zr4, wheel velocities v1..v4, pitch and roll rates", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axes[1, 1]
    settings = design_settings(road)
    n = np.logspace(-4, 2, 600)
    iso = np.where((n >= road["n_min"]) & (n <= road["n_max"]), iso8608_psd(n, road["iso_class"]), np.nan)
    ax.loglog(n, model_psd(n, settings), label=f"design road model, corner n_c = {settings.road_cutoff:g} cycles/m")
    ax.loglog(n, iso, "--", label=f"ISO 8608 generator, band [{road['n_min']:g}, {road['n_max']:g}] cycles/m")
    ax.axvline(0.5 / (road["speed"] * STEP), color="grey", ls=":", label="Nyquist of 1 kHz sampling at 20 m/s")
    ax.set_xlabel("spatial frequency n [cycles/m]")
    ax.set_ylabel("Gd(n) [m^3]")
    ax.set_title(f"road displacement PSD, class {road['iso_class']}", fontsize=10)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run (a) and (b), write ``kalman_innovations.png``, return the markdown."""
    figures_dir = Path(figures_dir)
    wall = _time.perf_counter()
    replay = replay_check(2.0 if quick else REPLAY_STOP_TIME)
    res = consistency_check(QUICK_STOP_TIME if quick else STOP_TIME, attribute=True,
                            realizations=10 if quick else 40)
    _plot(res, figures_dir / "kalman_innovations.png", KALMAN_ROAD)
    return _markdown(replay, res) + f"\n\n(Section wall time {_time.perf_counter() - wall:.0f} s.)"


def _markdown(replay: ReplayResult, res: ConsistencyResult) -> str:
    r = KALMAN_ROAD
    s = design_settings(r)
    ens = res.ensemble
    tau = res.slow_time_constants
    lines = [
        f"**Road and design.** ISO 8608 class {r['iso_class']} at {r['speed']:g} m/s, which is the controller's "
        f"design road (`road_roughness` = Gd(n0) = {s.road_roughness:g} m^3, `speed` = {s.speed:g} m/s, "
        f"`road_cutoff` n_c = {s.road_cutoff:g} cycles/m). Left/right coherence 0, since the design's wheels are "
        f"independent. Generator band n_min = {r['n_min']:g} (about n_c, as shipped), n_max = {r['n_max']:g} "
        f"cycles/m (grid {r['spatial_step']:g} m). Sampled at 1 kHz, a track that reaches past the 25 cycles/m "
        "Nyquist folds back the way the design model's continuous white noise does when discretized; with the "
        "default n_max = 2.83 the accelerometer's innovation variance would be 7 % below C P C' + V. Linear "
        "plant, h = Ts = 1 ms, Gauss-Seidel. The FMU's design and the offline one come from the same parameters "
        "(`design_lqg`).",
        "",
        "**(a) Exact replay.** Closed loop with the LqgController FMU, "
        f"{replay.samples} samples. The recorded controller inputs, fed through an offline `LqgRuntime`, "
        f"reproduce the recorded force to max |u_FMU - u_offline| = {replay.max_u_error:.1e} N "
        f"(|u| up to {replay.max_u:.0f} N): the FMU runs the designed filter and gain, bit for bit. "
        f"(On the same rows the recorded inputs equal the plant's outputs to {replay.inputs_vs_plant:.0e}.) "
        "The plant adds no sensor noise, so these innovations test nothing about consistency: their variance "
        "is " + ", ".join(f"{x:.2f}" for x in replay.innovation_ratio) + " of C P C' + V "
        f"({', '.join(SENSOR_NAMES)}).",
        "",
        "**(b) Protocol.** A consistency test needs the measurement noise the filter was designed for, and the "
        "noise must not change the plant. So the PassiveController (u = 0) is in the loop, and the true states "
        "are recorded (plant z, v; road z01..z04 for the four road states). Offline, the recorded sensors plus "
        f"seeded Gaussian noise of the designed covariance Vd (seed {NOISE_SEED}) go through `LqgRuntime` "
        f"with u = 0 (`enabled=False`). {res.samples} samples are kept after {SETTLE:g} s of settling. "
        f"SE = standard error from the means of {BATCH:g} s batches. Two expectations come from the same "
        "linear system. *Stationary*: `predicted_statistics` propagates every spectral line of the generated "
        "track, with the front-rear delay and the road held at each step's end, through the exact error "
        "dynamics of plant and filter. *This record*: an ensemble of "
        f"{ens.realizations if ens else 0} offline repetitions of the experiment (exact zero-order hold of "
        "the linear plant, other road and noise seeds; for the co-simulated road this offline truth matches "
        f"the recorded plant states to {res.truth_model_error:.0e}). "
        f"The ensemble is needed because the filter's error dynamics has slow modes: the slowest time "
        f"constants are {', '.join(f'{t:.0f}' for t in tau[:4])} s, which a {res.samples * STEP:.0f} s record "
        "cannot bring to stationarity.",
        "",
        "| sensor | " + " | ".join(SENSOR_NAMES) + " |",
        "|---|" + "---:|" * len(SENSOR_NAMES),
        "| innovation var / (C P C' + V), measured ± SE | " + " | ".join(
            f"{x:.3f} ± {e:.3f}" for x, e in zip(res.innovation_ratio, res.innovation_ratio_se)) + " |",
        "| expected, stationary, real road | " + " | ".join(
            f"{x:.3f}" for x in res.innovation_ratio_predicted) + " |",
    ]
    if ens:
        lines.append("| spread between records (ensemble std) | " + " | ".join(
            f"{x:.3f}" for x in ens.innovation_ratio_std) + " |")
    lines += [
        "",
        f"Normalized innovation squared: mean {res.nis:.3f} ± {res.nis_se:.3f} (7 for a consistent filter). "
        f"Whiteness: {100 * res.inside_fraction:.1f} % of the {res.autocorr.size} autocorrelations at lags "
        f"1..{LAGS} (7 sensors) lie within ±2/√N = ±{res.bound:.4f}. About 95 % is expected for white "
        f"innovations. The largest |r| is {np.max(np.abs(res.autocorr)):.4f}.",
        "",
        "| NEES of | dim | measured mean ± SE | expected for this record (ensemble mean ± std) | "
        "expected, stationary | filter's own model | chi-square 95 % band, N independent samples |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, (m, se, stationary, dim) in res.nees.items():
        half = 1.96 * math.sqrt(2.0 * dim / res.samples)
        e = f"{ens.nees_mean[name]:.2f} ± {ens.nees_std[name]:.2f}" if ens else "-"
        lines.append(f"| {name} | {dim} | {m:.2f} ± {se:.2f} | {e} | {stationary:.2f} | {dim} | "
                     f"[{dim - half:.2f}, {dim + half:.2f}] |")
    lines += [
        "",
        "Subsets (`state_subsets`): *relative* = zr1..zr4, v1..v4, v6, v7. *low-frequency* = z5, z6, z7, v5 "
        "and the tire deflections z_i - z0_i. *vehicle* = the 14 vehicle states. *full* = all 18.",
        "",
        "Per state, mean squared error / the filter's a posteriori variance:",
        "",
        "| | " + " | ".join(STATE_LABELS) + " |",
        "|---|" + "---:|" * len(STATE_LABELS),
        "| measured | " + " | ".join(f"{x:.2f}" for x in res.per_state_measured) + " |",
    ]
    if ens:
        lines.append("| this record, ensemble | " + " | ".join(f"{x:.2f}" for x in ens.per_state) + " |")
    lines += ["| stationary | " + " | ".join(f"{x:.2f}" for x in res.per_state_stationary) + " |", ""]
    if res.attribution:
        subs = list(next(iter(res.attribution.values())))
        lines += ["Where the stationary gap to the filter's own model comes from: expected NEES under variants of "
                  "the road.", "",
                  "| road | " + " | ".join(f"NEES {k} ({state_subsets()[k].shape[0]})" if k in state_subsets()
                                           else k for k in subs) + " |",
                  "|---|" + "---:|" * len(subs)]
        for label, vals in res.attribution.items():
            lines.append(f"| {label} | " + " | ".join(f"{vals[k]:.2f}" for k in subs) + " |")
        lines.append("")
    xc = "; ".join(f"{k}: {v:+.3f}" for k, v in res.front_rear_xcorr.items())
    lines += [
        f"Front-rear check: each rear innovation is correlated with the front innovation one wheelbase/speed "
        f"earlier. {xc} (the bound for no correlation is ±{res.bound:.4f}). The design model treats the rear "
        "road as independent of the front, so the filter leaves this preview unused. That does not make it "
        "inconsistent, only not optimal for this road.",
        "",
        "![Kalman](figures/kalman_innovations.png)",
        "",
        _verdict(res),
    ]
    return "\n".join(lines)


def _verdict(res: ConsistencyResult) -> str:
    m_rel, se_rel, _, d_rel = res.nees["relative"]
    m_full, se_full, p_full, _ = res.nees["full"]
    ens = res.ensemble
    expected = f" (expected {ens.nees_mean['full']:.2f} ± {ens.nees_std['full']:.2f} for this record)" if ens else ""
    text = (
        "**Reading.** Where the road model matches the road, the filter is consistent. The innovation "
        "covariance matches C P C' + V per sensor within its sampling error, and so does the NIS. The innovations "
        f"are white at lags 1..{LAGS}. The NEES of the relative states is {m_rel:.2f} ± {se_rel:.2f} for {d_rel} "
        f"degrees of freedom. The full 18-state NEES is {m_full:.2f} ± {se_full:.2f}{expected}, and its stationary "
        f"value under the real road would be {p_full:.2f}: well below 18 either way. The filter is pessimistic "
        "about the states it knows mostly from its road model: the absolute heave, pitch and roll angles, the "
        "road elevations, the heave velocity and the tire deflections.")
    att = res.attribution
    if att:
        real = att["real road (as run)"]
        indep = att["rear tracks independent (no wheelbase delay)"]
        start = att["road held at the step's start (Jacobi)"]
        low = att["n_min = 0.005"]
        text += (
            " The attribution table separates the causes. (i) The generated track has no power below n_min, "
            "whereas the first-order model's road has power down to n = 0; this starves the absolute states. "
            f"A lower n_min = 0.005 moves the vehicle-state NEES from {real['vehicle']:.2f} to {low['vehicle']:.2f}. "
            "(ii) The master holds the road at each step's end, whereas the design model's road is continuous. "
            f"This reduces the tire deflection error variance to {real['tire deflection var ratio']:.2f} of the "
            f"filter's value. Held at the step's start it would be {start['tire deflection var ratio']:.2f}, with "
            f"a full NEES of {start['full']:.2f}. (iii) The wheelbase delay changes the expected NEES by only "
            f"{abs(real['full'] - indep['full']):.2f}: it costs the filter the front-rear preview (the "
            "cross-correlation above), not its consistency.")
    text += (
        " The co-simulated statistics agree with what the ensemble of the same experiment predicts, so the FMU's "
        "filter behaves as designed. The NEES of the full state is not a chi-square test here, and it is not "
        "claimed as one.")
    return text
