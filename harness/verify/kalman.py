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

from fullcar.design import N_AUG, SENSOR_NAMES, LqgDesign, LqgRuntime, LqgSettings, design_lqg
from fullcar.model import N_CORNER, N_STATE
from fullcar.params import VehicleParams
from fullcar.road import ISO8608_GD0

from .kalman_theory import (BATCH, ISO_CLASS, KALMAN_ROAD, LAGS, NOISE_SEED, QUICK_STOP_TIME, REPLAY_STOP_TIME,
                            SETTLE, SPEED, STEP, STOP_TIME, Ensemble, Prediction, ensemble_statistics,
                            predicted_statistics, state_subsets, truth_states)

__all__ = [
    "BATCH", "ISO_CLASS", "KALMAN_ROAD", "LAGS", "NOISE_SEED", "QUICK_STOP_TIME", "REPLAY_STOP_TIME", "SETTLE",
    "SPEED", "STEP", "STOP_TIME", "ConsistencyResult", "Ensemble", "Prediction", "ReplayResult", "autocorrelation",
    "batch_error", "consistency_check", "cosimulate", "design_for", "ensemble_statistics", "error_time_constants",
    "make_section", "predicted_statistics", "replay_check", "run_filter", "state_subsets", "truth_states",
]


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
    from harness.scenario import controller_parameter_names, from_data

    scenario = from_data({
        "description": "Kalman filter consistency", "controllers": [controller], "stop_time": stop_time,
        "step": STEP, "road": dict(road), "plant": {"linear": True},
        # each controller FMU declares only what it uses (the passive one: sample_period)
        "controller": {k: v for k, v in _controller_parameters(design_settings(road)).items()
                       if k in controller_parameter_names(controller)}, "record": record,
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




def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run (a) and (b), write ``kalman_innovations.png``, return the markdown."""
    from .kalman_report import make_section as _make_section

    return _make_section(figures_dir, quick)
