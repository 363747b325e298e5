"""Verification section 3, co-simulated: the linear plant's runs measured against the theory.

Heave sine roads give the frequency response road -> ``acc5`` (:func:`frequency_point`); a
band-limited white-noise road gives the stationary variances (:func:`covariance_check`).
Each returns the measured values next to the theory of :mod:`harness.verify.linear_theory`,
as data; how close is close enough is the tests' and the report's business.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Sequence

import control
import numpy as np

from fullcar.model import N_CORNER
from fullcar.params import VehicleParams

from harness.run import run_controller

from .linear_theory import (COV_SETTLE, FR_FREQUENCIES, LOOP_OUTPUTS, NOISE_BANDWIDTH, NOISE_RMS, OUTPUT_NAMES, SINE_AMPLITUDE,
                            SPATIAL_STEP, SPEED, SPREAD_SEEDS, STEP, _response, continuous_plant, heave_response,
                            linear_scenario, modal_settle_time, road_variance, standard_loop, white_noise_variance)

__all__ = ["COVARIANCE_SIGNALS", "CovarianceCheck", "CovarianceSignal", "FrequencyPoint", "LinearSettings", "LinearStudy",
           "covariance_check", "covariance_signals", "fit_sine", "frequency_point", "periodic_variance", "run_study",
           "seed_spread"]


@dataclass(frozen=True)
class CovarianceSignal:
    """A recorded signal of the covariance check: name, how to get it, unit and scale for tables."""

    label: str
    record: str  # component.variable recorded
    row: str  # row in LOOP_OUTPUTS
    scale: float  # the signal is scale * recorded value
    unit: str
    display: float  # table shows display * rms
    display_unit: str
    short: str  # axis label
    active_only: bool = False


def _tire(corner: int, p: VehicleParams) -> float:
    return 1.0 / (p.a11 if corner <= 2 else p.a31)


def covariance_signals(p: VehicleParams) -> tuple[CovarianceSignal, ...]:
    """The signals compared in the covariance check (tire deflection = Ft / a1, linear plant)."""
    return (
        CovarianceSignal("body heave z5", "plant.z5", "z5", 1.0, "m", 1e3, "mm", "heave z5"),
        CovarianceSignal("heave acceleration acc5", "plant.acc5", "acc5", 1.0, "m/s2", 1.0, "m/s²", "acc5"),
        CovarianceSignal("pitch z6", "plant.z6", "z6", 1.0, "rad", 1e3, "mrad", "pitch z6"),
        CovarianceSignal("roll z7", "plant.z7", "z7", 1.0, "rad", 1e3, "mrad", "roll z7"),
        CovarianceSignal("suspension deflection zr1", "plant.zr1", "zr1", 1.0, "m", 1e3, "mm", "zr1"),
        CovarianceSignal("suspension deflection zr3", "plant.zr3", "zr3", 1.0, "m", 1e3, "mm", "zr3"),
        CovarianceSignal("tire deflection z1 - z01", "plant.Ft1", "Ft1", _tire(1, p), "m", 1e3, "mm", "tire 1"),
        CovarianceSignal("tire deflection z3 - z03", "plant.Ft3", "Ft3", _tire(3, p), "m", 1e3, "mm", "tire 3"),
        CovarianceSignal("actuator force u1", "controller.u1", "u1", 1.0, "N", 1.0, "N", "u1", active_only=True),
    )


COVARIANCE_SIGNALS = covariance_signals(VehicleParams())


def fit_sine(t: np.ndarray, y: np.ndarray, frequency: float) -> tuple[complex, float]:
    """Least-squares ``y ~ Re(Y exp(j w t)) + c``; returns ``Y`` and the rms residual."""
    w = 2.0 * np.pi * frequency
    X = np.column_stack((np.cos(w * t), np.sin(w * t), np.ones_like(t)))
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ coef
    return complex(coef[0], -coef[1]), float(np.sqrt(np.mean(resid**2)))


@dataclass(frozen=True)
class FrequencyPoint:
    """Co-simulated and theoretical heave response acc5 / z0 at one frequency."""

    controller: str
    frequency: float  # [Hz]
    step: float  # [s]
    measured: complex  # [(m/s2)/m]
    sampled: complex  # exact sampled-data theory
    continuous: complex | None  # continuous-time theory (passive only)
    settle: float  # [s] discarded start
    window: float  # [s] fitted
    fit_residual: float  # rms residual of the fit relative to the amplitude
    saturated: int  # LQG samples clipped by u_max (must be 0)
    wall_time: float

    @property
    def error_sampled(self) -> float:
        """|measured - sampled| / |sampled|."""
        return abs(self.measured - self.sampled) / abs(self.sampled)

    @property
    def gain_ratio_continuous(self) -> float:
        return abs(self.measured) / abs(self.continuous)

    @property
    def phase_lead_continuous(self) -> float:
        """[deg] phase of measured relative to the continuous theory, wrapped to (-180, 180]."""
        return float(np.degrees(np.angle(self.measured / self.continuous)))

    @property
    def hold_lead(self) -> float:
        """[deg] the hold's expected lead, half a step: 180 f h."""
        return 180.0 * self.frequency * self.step


def frequency_point(controller: str, frequency: float, step: float = STEP, amplitude: float = SINE_AMPLITUDE,
                    min_window: float = 2.0, min_periods: int = 4) -> FrequencyPoint:
    """Co-simulate a heave sine road at ``frequency`` and fit acc5 (see the module docstring)."""
    road = {"profile": "sine", "sine_frequency": frequency, "sine_amplitude": amplitude,
            "sine_sweep_rate": 0.0, "sine_phase_right": 0.0}
    loop = standard_loop(controller, step)
    settle = math.ceil(modal_settle_time(loop, "acc5", frequency) / step) * step
    periods = max(min_periods, math.ceil(min_window * frequency))
    n_window = round(periods / (frequency * step))
    n_settle = round(settle / step)
    record = ["plant.acc5", "road.z01", "controller.saturated_samples"]
    scenario = linear_scenario(f"linear-fr-{controller}-{frequency:g}Hz", (n_settle + n_window) * step, road, record, step)
    t0 = time.perf_counter()
    data = run_controller(scenario, controller).data
    wall = time.perf_counter() - t0
    sl = slice(n_settle, n_settle + n_window + 1)
    t, y = data["time"][sl], data["plant.acc5"][sl]
    Y, resid = fit_sine(t, y, frequency)
    # the road is a * sin(w t) = Re(-j a exp(j w t))
    measured = Y / (-1j * amplitude)
    sampled = complex(heave_response(loop, [frequency])[0])
    continuous = None
    if controller == "passive":
        continuous = complex(heave_response(continuous_plant(scenario.vehicle_params()), [frequency])[0])
    return FrequencyPoint(controller, frequency, step, measured, sampled, continuous, n_settle * step,
                          n_window * step, resid / abs(Y), int(data["controller.saturated_samples"][-1]), wall)


@dataclass
class CovarianceCheck:
    """Co-simulated variances under the white-noise road against theory, one controller.

    Arrays are per signal (``signals``), variances in the signal's unit squared.
    """

    controller: str
    window: float  # [s] averaging window (one road period)
    settle: float  # [s] discarded start
    signals: tuple[CovarianceSignal, ...]
    measured: np.ndarray  # co-simulation: mean square over the window
    theory: np.ndarray  # band-limited road, exact sampled loop
    continuous: np.ndarray  # band-limited road, continuous plant (passive; nan for the LQG)
    white_lyapunov: np.ndarray  # white-noise idealization (continuous passive / discrete LQG loop)
    periodic: np.ndarray  # theory's transfer function on the recorded road (periodic steady state)
    sigma: np.ndarray  # relative std of the variance estimate (Gaussian bound)
    spread: np.ndarray  # std of var / theory - 1 over SPREAD_SEEDS road seeds (periodic steady state)
    saturated: int
    wall_time: float
    road_rms: float  # realized rms of z01 over the window

    @property
    def ratio(self) -> np.ndarray:
        return self.measured / self.theory

    @property
    def z_score(self) -> np.ndarray:
        return (self.ratio - 1.0) / self.sigma

    @property
    def periodic_error(self) -> np.ndarray:
        return np.abs(self.measured / self.periodic - 1.0)


def periodic_variance(sys: control.StateSpace, rows: Sequence[int], road: np.ndarray,
                      bandwidth: float) -> np.ndarray:
    """Mean square of the outputs ``rows`` in the periodic steady state for one period of ``road``.

    ``road`` holds samples ``(n, 4)`` at the loop's step over exactly one period; the response
    is ``irfft(H_d(f) rfft(road))`` with ``H_d`` evaluated up to ``bandwidth`` (the road has no
    content above it).
    """
    n = road.shape[0]
    spectrum = np.fft.rfft(road, axis=0)
    f = np.fft.rfftfreq(n, sys.dt)
    keep = f <= 1.01 * bandwidth
    H = _response(sys, f[keep])[list(rows)]  # (outputs, 4, bins)
    Y = np.zeros((len(rows), f.size), complex)
    Y[:, keep] = np.einsum("oib,bi->ob", H, spectrum[keep])
    return np.mean(np.fft.irfft(Y, n, axis=1) ** 2, axis=1)


def _noise_road(window: float, seed: int, rms: float, bandwidth: float) -> dict:
    return {"profile": "white_noise", "white_noise_rms": rms, "white_noise_bandwidth": bandwidth,
            "coherence": 0.0, "seed": seed, "road_length": SPEED * window, "spatial_step": SPATIAL_STEP}


def seed_spread(sys: control.StateSpace, rows: Sequence[int], theory: np.ndarray, window: float,
                rms: float = NOISE_RMS, bandwidth: float = NOISE_BANDWIDTH,
                seeds: Sequence[int] = range(100, 100 + SPREAD_SEEDS)) -> np.ndarray:
    """Standard deviation over road seeds of ``var / theory - 1`` (periodic steady state, no co-simulation).

    The roads come from :class:`fullcar.road.RoadProfile` with the settings the road FMU gets;
    this measures the real spread of the estimate that ``RoadVariance.sampling_sigma`` bounds.
    """
    from fullcar.road import RoadProfile, RoadSettings

    n = round(window / sys.dt)
    t = np.arange(n) * sys.dt
    # the response at the road's bins is the same for every seed: evaluate it once
    f = np.fft.rfftfreq(n, sys.dt)
    keep = f <= 1.01 * bandwidth
    H = _response(sys, f[keep])[list(rows)]
    ratios = []
    for seed in seeds:
        settings = RoadSettings(speed=SPEED, wheelbase=0.0, **_noise_road(window, seed, rms, bandwidth))
        spectrum = np.fft.rfft(RoadProfile(settings).elevations_at(t), axis=0)
        Y = np.zeros((len(rows), f.size), complex)
        Y[:, keep] = np.einsum("oib,bi->ob", H, spectrum[keep])
        ratios.append(np.mean(np.fft.irfft(Y, n, axis=1) ** 2, axis=1) / theory - 1.0)
    return np.std(np.array(ratios), axis=0, ddof=1)


def covariance_check(controller: str, window: float = 20.0, seed: int = 1, rms: float = NOISE_RMS,
                     bandwidth: float = NOISE_BANDWIDTH, settle: float = COV_SETTLE,
                     spread: bool = True) -> CovarianceCheck:
    """Co-simulate the white-noise road for ``settle + window`` s and compare variances with theory.

    The road is periodic with the window (``road_length = speed * window``), its tracks are
    independent and ``wheelbase = 0``. With ``spread`` the seed spread of the estimate is
    measured too (:func:`seed_spread`); otherwise that column is nan.
    """
    n_window = round(window / STEP)
    n_settle = round(settle / STEP)
    window = n_window * STEP
    p = VehicleParams()
    signals = tuple(s for s in covariance_signals(p) if controller == "lqg" or not s.active_only)
    record = sorted({s.record for s in signals} | {f"road.z0{i + 1}" for i in range(N_CORNER)}
                    | {"controller.saturated_samples"})
    scenario = linear_scenario(f"linear-cov-{controller}", (n_settle + n_window) * STEP,
                         _noise_road(window, seed, rms, bandwidth), record)
    loop = standard_loop(controller, STEP)
    rows = [list(LOOP_OUTPUTS).index(s.row) for s in signals]
    scale2 = np.array([s.scale for s in signals]) ** 2

    t0 = time.perf_counter()
    data = run_controller(scenario, controller).data
    wall = time.perf_counter() - t0
    sl = slice(n_settle, n_settle + n_window)
    measured = np.array([np.mean((s.scale * data[s.record][sl]) ** 2) for s in signals])
    road = np.column_stack([data[f"road.z0{i + 1}"][sl] for i in range(N_CORNER)])

    band = road_variance(loop, rms, bandwidth)
    level = rms**2 / bandwidth
    theory = band.variance[rows] * scale2
    if controller == "passive":
        cont = continuous_plant(p)
        crow = [list(OUTPUT_NAMES).index(s.row) for s in signals]
        continuous = road_variance(cont, rms, bandwidth).variance[crow] * scale2
        white = white_noise_variance(cont, level)[crow] * scale2
    else:
        continuous = np.full(len(signals), np.nan)
        white = white_noise_variance(loop, level)[rows] * scale2
    periodic = periodic_variance(loop, rows, road, bandwidth) * scale2
    spread_values = (seed_spread(loop, rows, band.variance[rows], window, rms, bandwidth) if spread
                     else np.full(len(signals), np.nan))
    return CovarianceCheck(controller, window, n_settle * STEP, signals, measured, theory, continuous, white,
                           periodic, band.sampling_sigma(window)[rows], spread_values,
                           int(data["controller.saturated_samples"][-1]), wall,
                           road_rms=float(np.sqrt(np.mean(road[:, 0] ** 2))))


@dataclass(frozen=True)
class LinearSettings:
    """The section's runs: sine frequencies (both loops), passive frequencies at h/2, noise window."""

    frequencies: tuple[float, ...] = FR_FREQUENCIES  # [Hz]
    half_step_frequencies: tuple[float, ...] = (5.0, 10.0, 15.0)  # [Hz]
    window: float = 200.0  # [s] covariance averaging window
    quick: bool = False

    @classmethod
    def quick_run(cls) -> "LinearSettings":
        """1, 5, 10 Hz, one run at h/2, 20 s windows (about 1 min)."""
        return cls((1.0, 5.0, 10.0), (10.0,), 20.0, quick=True)


@dataclass(frozen=True)
class LinearStudy:
    """Every run of the section: sine points at h and h/2, one covariance check per controller."""

    settings: LinearSettings
    points: tuple[FrequencyPoint, ...]
    half_step: tuple[FrequencyPoint, ...]
    checks: tuple[CovarianceCheck, ...]
    wall_time: float


def run_study(settings: LinearSettings = LinearSettings(), controllers: Sequence[str] = ("passive", "lqg")) -> LinearStudy:
    """The sine runs of both loops, the passive ones at h/2 and the white-noise runs."""
    started = time.perf_counter()
    points = tuple(frequency_point(c, f) for c in controllers for f in settings.frequencies)
    half = tuple(frequency_point("passive", f, step=STEP / 2) for f in settings.half_step_frequencies)
    checks = tuple(covariance_check(c, window=settings.window) for c in controllers)
    return LinearStudy(settings, points, half, checks, time.perf_counter() - started)
