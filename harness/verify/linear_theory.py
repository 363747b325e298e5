"""Section 3: the linear plant in co-simulation against linear systems theory.

Two checks on the LINEAR plant (``[plant] linear = true``), passive and active (LQG):

1. **Frequency response** road -> body heave acceleration ``acc5``. Discrete sine roads
   (``profile = "sine"``, ``sine_sweep_rate = 0``), the same on all four wheels
   (``wheelbase = 0``: the rear wheels are not delayed, so the excitation is pure heave);
   amplitude and phase of ``acc5`` by a least-squares sine fit after the transient.
2. **Stationary covariance** under the band-limited ``white_noise`` road: the variance of
   body, suspension, tire and actuator signals against the frequency-domain integral of
   ``|H|^2`` times the road's PSD, within the sampling error of the run length.

Which theory, and why it is the right one
-----------------------------------------
The co-simulation is a sampled-data loop with a known timing, so the exact theory is a
discrete-time linear system at the communication step ``h`` (:func:`sampled_loop`). The
master steps the components in Gauss-Seidel order road -> controller -> plant (the
controller's forces do not feed through its inputs, so it goes first in its cycle with
the plant). During the step ``[t_k, t_k + h]`` the plant therefore holds the road value
``z0(t_{k+1})`` (the road has already stepped) and the force ``u_k``, which the controller
computed from the sensor values of ``t_k``. The linear plant is advanced exactly by its
zero-order-hold transition matrix, and the LQG controller is the current-estimator form
of :mod:`fullcar.design`. With the road sampled at ``t_k`` as input and the recorded
outputs at ``t_k`` as output, the loop is linear and time-invariant in discrete time;
for a road made of sines below the Nyquist frequency ``1 / (2 h)`` its frequency response
``H_d(exp(j w h))`` is exact, and so is the output variance of a band-limited road.

The continuous-time transfer function ``H_c(j w)`` (python-control ``ss`` of
:func:`fullcar.linear.linearize`) is the physics without the hold. The held road leads
the continuous one by half a step (it is the value at the end of the step), so
``H_d ~ H_c exp(j w h / 2)`` for ``w h << 1``: the co-simulated phase leads by
``180 f h`` degrees (2.7 deg at 15 Hz for ``h = 1 ms``) and the gain changes only to
second order. Halving ``h`` halves the lead (checked). There is no continuous-time
counterpart of the active loop: the controller *is* a 1 kHz discrete system (the sample
period equals ``h`` here), and a full-state "LQR" curve would describe a loop that does
not run (the LQG sees seven sensors, estimates the road with a shaping filter the true
road does not follow, and acts one sample after it measures), so the active theory is
the sampled plant closed with the LQG's own matrices ``Phi, Gamma, C, K, M``.

The road of the covariance check is a random-phase multisine (FFT synthesis) with a
flat one-sided PSD ``G = rms^2 / B`` on ``(0, B]``; the left and right tracks are
independent (``coherence = 0``) and ``wheelbase = 0``. Sampled at ``h`` it is still
exactly that PSD, so the output variance is ``integral_0^B G (|H_L|^2 + |H_R|^2) df``
with ``H_L, H_R`` the sampled loop's responses to the left and right track. The white-
noise idealization of the same PSD level (two-sided intensity ``rms^2 / (2 B)``) is
solved by Lyapunov equations for comparison: continuous for the passive car, discrete
(white sequence of variance ``rms^2 / (2 B h)``) for the sampled loops. It is close for
outputs whose ``|H|^2`` has decayed by ``B`` and wrong for the tire deflection, which
follows the road up to any frequency (infinite for continuous white noise).

Sampling error
--------------
The mean square over a window ``T`` of a stationary Gaussian signal with one-sided PSD
``G_y`` has relative standard deviation ``sigma = sqrt(integral G_y^2 df / T) /
integral G_y df`` (``= sqrt(2 T_c / T)`` with the correlation time ``T_c = integral over all tau of
R^2 dtau / R(0)^2``). Our road is a random-phase multisine with fixed line amplitudes, periodic
with the window (``road_length = speed * T``); its estimate has no amplitude
fluctuation, so the Gaussian value is an upper bound (for an output driven equally by
both tracks, sqrt 2 too large). The check is ``|var / var_theory - 1| <= 3 sigma``.
A second, sharp check removes the sampling error: the periodic steady state of the
theory's transfer function for the recorded road (FFT over the window) must give the
co-simulated variance to the residual transient.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import control
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.linalg import solve_continuous_lyapunov, solve_discrete_lyapunov

from fullcar.design import SENSOR_NAMES, LqgDesign, LqgSettings, design_lqg
from fullcar.linear import FORCE_INPUTS, OUTPUT_NAMES, linearize
from fullcar.model import N_CORNER, N_STATE
from fullcar.params import VehicleParams

from harness.run import ensure_fmus, run_controller
from harness.scenario import Scenario, from_data

__all__ = [
    "CONTROLLERS",
    "COVARIANCE_SIGNALS",
    "CovarianceCheck",
    "CovarianceSignal",
    "FR_FREQUENCIES",
    "FrequencyPoint",
    "LOOP_OUTPUTS",
    "continuous_plant",
    "covariance_check",
    "fit_sine",
    "frequency_point",
    "loop_for",
    "make_section",
    "modal_settle_time",
    "modes",
    "periodic_variance",
    "road_variance",
    "sampled_loop",
    "standard_loop",
    "seed_spread",
    "track_responses",
    "white_noise_variance",
]

CONTROLLERS: tuple[str, ...] = ("passive", "lqg")
FR_FREQUENCIES: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0)  # [Hz]
STEP = 1e-3  # [s] communication step = the controller's sample period
SPEED = 20.0  # [m/s]
SINE_AMPLITUDE = 1e-3  # [m]; the plant is linear, the level only has to stay clear of u_max
NOISE_RMS = 5e-3  # [m] white-noise road, each track
NOISE_BANDWIDTH = 100.0  # [Hz] well above the wheel-hop modes (about 10 Hz)
SPATIAL_STEP = 0.01  # [m]; speed * STEP is two grid steps, so road samples fall on grid points

# Outputs of the sampled loop: the plant's (OUTPUT_NAMES) and the forces u1..u4.
LOOP_OUTPUTS: tuple[str, ...] = OUTPUT_NAMES + FORCE_INPUTS

# Tolerances (see the module docstring for where each comes from).
FR_TOL_SAMPLED = 1e-6  # relative complex error of acc5 against the exact sampled theory
FR_TRANSIENT_TOL = 1e-7  # the settle time leaves at most this relative transient
FR_TOL_CONT_GAIN = 2e-3  # |gain / continuous gain - 1| with the hold, f <= 15 Hz, h = 1 ms
FR_TOL_CONT_PHASE = 0.1  # [deg] |phase - continuous phase - 180 f h| (the hold's lead removed)
COV_SIGMAS = 3.0  # stochastic check: |var / theory - 1| <= 3 sigma
COV_TOL_PERIODIC = 1e-4  # periodic steady state of the recorded road against co-simulation
COV_SETTLE = 6.0  # [s] > 15 time constants of every visibly excited mode (0.39 s and less)
SPREAD_SEEDS = 50  # road seeds over which the spread of the variance estimate is measured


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


# --------------------------------------------------------------------------------------
# Theory
# --------------------------------------------------------------------------------------


def continuous_plant(p: VehicleParams) -> control.StateSpace:
    """The linearized plant from the road z01..z04 to every plant output (OUTPUT_NAMES), u = 0.

    Examples
    --------
    >>> sys = continuous_plant(VehicleParams())
    >>> sys.ninputs, sys.noutputs
    (4, 33)
    """
    lm = linearize(p)
    return control.ss(lm.A, lm.Br, lm.C, lm.Dr, inputs=[f"z0{i + 1}" for i in range(N_CORNER)],
                      outputs=list(OUTPUT_NAMES))


def sampled_loop(p: VehicleParams, h: float, design: LqgDesign | None = None) -> control.StateSpace:
    """The co-simulation as a discrete-time system at step ``h``: road samples in, recorded outputs out.

    Input ``r_k = z0(t_k)`` (four wheels); outputs LOOP_OUTPUTS at ``t_k`` as the recorder sees
    them. Over ``[t_k, t_{k+1}]`` the plant holds ``r_{k+1}`` and ``u_k``, so with the exact
    discretization ``(Ad, Bdr, Bdu)`` of python-control's ``c2d``,

        x_{k+1} = Ad x_k + Bdr r_{k+1} + Bdu u_k,     y_k = C x_k + Dr r_k + Du u_{k-1},

    written in standard form with ``xi_k = x_k - Bdr r_k``. With ``design`` (the LQG, whose
    sample period must be ``h``) the controller closes the loop: innovation
    ``e_k = y_s,k - C_d xp_k - D_d u_{k-1}`` (the ``u_{k-1}`` terms cancel, the plant being the
    design model), ``u_k = -K (xp_k + M e_k)``, ``xp_{k+1} = Phi (xp_k + M e_k) + Gamma u_k``;
    the state is ``(xi, xp, u_{k-1})``. Without ``design`` the forces are zero (passive).

    Examples
    --------
    >>> p = VehicleParams()
    >>> sampled_loop(p, 1e-3).nstates, sampled_loop(p, 1e-3, design_lqg(p, LqgSettings())).nstates
    (14, 36)
    """
    lm = linearize(p)
    cont = control.ss(lm.A, np.hstack((lm.Br, lm.Bu)), np.eye(N_STATE), np.zeros((N_STATE, 2 * N_CORNER)))
    disc = control.c2d(cont, h, "zoh")
    Ad, Bdr, Bdu = disc.A, disc.B[:, :N_CORNER], disc.B[:, N_CORNER:]
    n_out = len(OUTPUT_NAMES)
    names = {"inputs": [f"z0{i + 1}" for i in range(N_CORNER)], "outputs": list(LOOP_OUTPUTS)}
    if design is None:
        C = np.vstack((lm.C, np.zeros((N_CORNER, N_STATE))))
        D = np.vstack((lm.C @ Bdr + lm.Dr, np.zeros((N_CORNER, N_CORNER))))
        return control.ss(Ad, Ad @ Bdr, C, D, h, **names)

    if not math.isclose(design.settings.sample_period, h, rel_tol=1e-12):
        raise ValueError(f"sampled_loop: the LQG sample period {design.settings.sample_period} s "
                         f"must equal the step h = {h} s")
    sens = lm.output_rows(SENSOR_NAMES)
    Cs, Dsr = lm.C[sens], lm.Dr[sens]
    Phi, Gam, Cd, K, M = design.Phi, design.Gamma, design.model.C, design.K, design.M
    n, na = N_STATE, Phi.shape[0]
    # posterior estimate xp + M e = Px s + Pr r, with s = (xi, xp, u_prev)
    Px = np.hstack((M @ Cs, np.eye(na) - M @ Cd, np.zeros((na, N_CORNER))))
    Pr = M @ (Cs @ Bdr + Dsr)
    Kx, Kr = -K @ Px, -K @ Pr  # u_k = Kx s_k + Kr r_k
    N = n + na + N_CORNER
    A = np.zeros((N, N))
    B = np.zeros((N, N_CORNER))
    A[:n, :n] = Ad
    A[:n] += Bdu @ Kx
    B[:n] = Ad @ Bdr + Bdu @ Kr
    A[n:n + na] = Phi @ Px + Gam @ Kx
    B[n:n + na] = Phi @ Pr + Gam @ Kr
    A[n + na:] = Kx
    B[n + na:] = Kr
    C = np.zeros((n_out + N_CORNER, N))
    D = np.zeros((n_out + N_CORNER, N_CORNER))
    C[:n_out, :n] = lm.C
    C[:n_out, n + na:] = lm.Du
    D[:n_out] = lm.C @ Bdr + lm.Dr
    C[n_out:, n + na:] = np.eye(N_CORNER)
    return control.ss(A, B, C, D, h, **names)


def loop_for(scenario: Scenario, controller: str) -> control.StateSpace:
    """The exact sampled loop of ``scenario`` run with ``controller`` (``passive`` or ``lqg``)."""
    p = scenario.vehicle_params()
    if controller == "passive":
        return sampled_loop(p, scenario.step)
    params = scenario.component_parameters()["controller"]
    settings = LqgSettings(**{k: params[k] for k in LqgSettings.__dataclass_fields__ if k in params})
    design_vehicle = VehicleParams.from_mapping({k: params[k] for k in p.as_dict()})
    return sampled_loop(p, scenario.step, design_lqg(design_vehicle, settings))


@lru_cache(maxsize=8)
def standard_loop(controller: str, step: float = STEP) -> control.StateSpace:
    """The sampled loop of this section's runs: paper vehicle, default LQG settings at ``step``, speed SPEED."""
    return loop_for(_scenario("linear-theory", 1.0, {"profile": "sine"}, ["plant.acc5"], step), controller)


def _response(sys: control.StateSpace, f: np.ndarray) -> np.ndarray:
    """Frequency response (outputs, inputs, len(f)) at frequencies ``f`` [Hz] (python-control)."""
    f = np.atleast_1d(np.asarray(f, dtype=float))
    return np.asarray(sys.frequency_response(2.0 * np.pi * f).complex).reshape(sys.noutputs, sys.ninputs, f.size)


def heave_response(sys: control.StateSpace, f: Sequence[float] | np.ndarray, output: str = "acc5") -> np.ndarray:
    """Response of ``output`` to the same road under all four wheels, at ``f`` [Hz]."""
    row = list(sys.output_labels).index(output)
    return _response(sys, np.asarray(f))[row].sum(axis=0)


def track_responses(sys: control.StateSpace, f: np.ndarray, delay: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Responses (outputs, len(f)) to the left track (wheels 1, 3) and the right one (2, 4).

    The rear wheels see their track ``delay = wheelbase / speed`` later.
    """
    H = _response(sys, f)
    lag = np.exp(-2j * np.pi * np.asarray(f) * delay)
    return H[:, 0] + H[:, 2] * lag, H[:, 1] + H[:, 3] * lag


@dataclass(frozen=True)
class RoadVariance:
    """Theoretical variance of each output (LOOP_OUTPUTS order) under a flat band-limited road."""

    variance: np.ndarray
    psd_square_integral: np.ndarray  # integral of G_y^2 df, for the sampling error

    def sampling_sigma(self, window: float) -> np.ndarray:
        """Relative standard deviation of a mean square over ``window`` seconds (Gaussian bound)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.sqrt(self.psd_square_integral / window) / self.variance


def road_variance(sys: control.StateSpace, rms: float, bandwidth: float, coherence: float = 0.0,
                  delay: float = 0.0, points: int = 20001) -> RoadVariance:
    """Output variances for tracks of one-sided PSD ``rms**2 / bandwidth`` on ``(0, bandwidth]``.

    The right track is ``coherence * left + sqrt(1 - coherence**2) * other``, so the output PSD
    is ``G (|H_L + c H_R|^2 + (1 - c^2) |H_R|^2)``; it is integrated by Simpson's rule on
    ``points`` (odd) equally spaced frequencies.

    Examples
    --------
    >>> v = road_variance(sampled_loop(VehicleParams(), 1e-3), 5e-3, 100.0)
    >>> float(np.sqrt(v.variance[OUTPUT_NAMES.index("z5")])) < 5e-3
    True
    """
    from scipy.integrate import simpson

    f = np.linspace(0.0, bandwidth, points)
    hl, hr = track_responses(sys, f, delay)
    g = rms**2 / bandwidth
    c = coherence
    gy = g * (np.abs(hl + c * hr) ** 2 + (1.0 - c * c) * np.abs(hr) ** 2)
    return RoadVariance(variance=simpson(gy, x=f, axis=1), psd_square_integral=simpson(gy**2, x=f, axis=1))


def _track_covariance(coherence: float) -> np.ndarray:
    c = coherence
    side = np.array([[1.0, c], [c, 1.0]])
    return np.kron(np.ones((2, 2)), side)  # wheels (1, 2, 3, 4) = (L, R, L, R), no rear delay


def white_noise_variance(sys: control.StateSpace, level: float, coherence: float = 0.0) -> np.ndarray:
    """Output variances (LOOP_OUTPUTS order) under white-noise tracks by a Lyapunov equation.

    ``level`` is the flat one-sided PSD ``G`` [m^2/Hz] of each track (two-sided intensity
    ``G / 2``); front and rear wheels see the same track at once (no wheelbase delay).
    Continuous ``sys``: ``A P + P A' + B W B' = 0``; outputs with a direct road term (tire
    force, wheel acceleration) have infinite variance. Discrete ``sys`` (step ``h``): the
    tracks are white sequences of variance ``G / (2 h)``, i.e. the same PSD level up to the
    Nyquist frequency, and ``P = A P A' + B W B'``.
    """
    S = _track_covariance(coherence)
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    if sys.isctime():
        W = 0.5 * level * S
        P = solve_continuous_lyapunov(A, -B @ W @ B.T)
        var = np.einsum("ij,jk,ik->i", C, P, C)
        var[np.any(np.abs(D) > 0.0, axis=1)] = np.inf
        return var
    W = level / (2.0 * sys.dt) * S
    P = solve_discrete_lyapunov(A, B @ W @ B.T)
    return np.einsum("ij,jk,ik->i", C, P, C) + np.einsum("ij,jk,ik->i", D, W, D)


@dataclass(frozen=True)
class Mode:
    """One mode of a discrete loop: eigenvalue, time constant [s], frequency [Hz], visibility."""

    eigenvalue: complex
    time_constant: float
    frequency: float
    residue: float  # largest |C v||w B| relative to the output's gain at 1 Hz


def modes(sys: control.StateSpace) -> list[Mode]:
    """The modes of a discrete loop, slowest first, with their relative residues."""
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    gain = np.abs(_response(sys, np.array([1.0]))[..., 0]).max(axis=1)
    visible = gain > 1e-9 * gain.max()  # outputs that respond at all (not the zero forces of passive)
    out = []
    for i, z in enumerate(lam):
        r = np.abs(np.outer(C @ V[:, i], W[i] @ B)).max(axis=1)[visible] / gain[visible]
        mag = abs(z)
        tau = 0.0 if mag == 0.0 else (-sys.dt / math.log(mag) if mag < 1.0 else math.inf)
        out.append(Mode(complex(z), tau, abs(np.angle(z)) / (2 * np.pi * sys.dt), float(r.max())))
    return sorted(out, key=lambda m: -m.time_constant)


def modal_settle_time(sys: control.StateSpace, output: str, frequency: float, tol: float = FR_TRANSIENT_TOL,
                      limit: float = 60.0) -> float:
    """Time after which the start transient of a heave sine at ``frequency`` is below ``tol``.

    The loop starts at rest and the road at ``sin(0) = 0``; the transient of mode ``i`` is
    bounded by ``|c v_i| |w_i b| / |exp(j w h) - lambda_i| |lambda_i|^k`` relative to the
    steady-state amplitude ``|H_d|`` (``b`` the heave input, ``c`` the output's row).
    """
    A, B = np.asarray(sys.A), np.asarray(sys.B).sum(axis=1)
    row = np.asarray(sys.C)[list(sys.output_labels).index(output)]
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    z = np.exp(2j * np.pi * frequency * sys.dt)
    amp = np.abs(row @ V) * np.abs(W @ B) / np.abs(z - lam)
    gain = abs(heave_response(sys, [frequency], output)[0])
    k = np.arange(0, int(limit / sys.dt) + 1, max(1, int(0.05 / sys.dt)))
    with np.errstate(divide="ignore"):
        logmag = np.log(np.maximum(np.abs(lam), 1e-300))
    bound = (amp[None, :] * np.exp(np.outer(k, logmag))).sum(axis=1) / gain
    ok = np.nonzero(bound <= tol)[0]
    return float(k[ok[0]] * sys.dt) if ok.size else limit


# --------------------------------------------------------------------------------------
# Co-simulation
# --------------------------------------------------------------------------------------


def _scenario(name: str, stop_time: float, road: dict, record: Sequence[str], step: float = STEP) -> Scenario:
    return from_data({
        "stop_time": stop_time, "step": step, "output_interval": step, "settle_time": 0.0,
        "record": list(record),
        "road": {"speed": SPEED, "wheelbase": 0.0, **road},
        "plant": {"linear": True},
        "controller": {"sample_period": step},
    }, name)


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
    scenario = _scenario(f"linear-fr-{controller}-{frequency:g}Hz", (n_settle + n_window) * step, road, record, step)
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

    @property
    def passed(self) -> bool:
        return bool(np.all(np.abs(self.ratio - 1.0) <= COV_SIGMAS * self.sigma))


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
    scenario = _scenario(f"linear-cov-{controller}", (n_settle + n_window) * STEP,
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


# --------------------------------------------------------------------------------------
# Figures and the section
# --------------------------------------------------------------------------------------

_COLORS = {"passive": "tab:blue", "lqg": "tab:red"}
_LABELS = {"passive": "passive", "lqg": "active (LQG)"}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=120)
    return path


def figure_frequency_response(points: Sequence[FrequencyPoint], p: VehicleParams = VehicleParams(),
                              step: float = STEP) -> Figure:
    """Gain, phase and error of acc5 / z0: theory lines, co-simulation markers."""
    f = np.logspace(np.log10(0.3), np.log10(25.0), 600)
    fig = Figure(figsize=(8.0, 8.5))
    ax_g, ax_p, ax_e = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.6]})
    cont = heave_response(continuous_plant(p), f)
    ax_g.loglog(f, np.abs(cont), color="0.3", lw=2.5, alpha=0.5, label="passive, continuous theory $H_c(j\\omega)$")
    ax_p.semilogx(f, np.degrees(np.angle(cont)), color="0.3", lw=2.5, alpha=0.5)
    for ctrl in CONTROLLERS:
        pts = [q for q in points if q.controller == ctrl and math.isclose(q.step, step)]
        if not pts:
            continue
        hd = heave_response(standard_loop(ctrl, step), f)
        c = _COLORS[ctrl]
        ax_g.loglog(f, np.abs(hd), color=c, lw=1.2,
                    label=f"{_LABELS[ctrl]}, sampled-data theory $H_d(e^{{j\\omega h}})$")
        ax_p.semilogx(f, np.degrees(np.angle(hd)), color=c, lw=1.2)
        fq = np.array([q.frequency for q in pts])
        meas = np.array([q.measured for q in pts])
        ax_g.loglog(fq, np.abs(meas), "o", mfc="none", color=c, ms=8, mew=1.5, label=f"{_LABELS[ctrl]}, co-simulation")
        ax_p.semilogx(fq, np.degrees(np.angle(meas)), "o", mfc="none", color=c, ms=8, mew=1.5)
        ax_e.semilogx(fq, [q.error_sampled for q in pts], "o-", color=c, ms=5,
                      label=f"{_LABELS[ctrl]}: |co-sim − $H_d$| / |$H_d$|")
        if ctrl == "passive":
            ax_e.semilogx(fq, [abs(q.measured - q.continuous) / abs(q.continuous) for q in pts], "s--", color=c,
                          mfc="none", ms=5, label="passive: |co-sim − $H_c$| / |$H_c$| (hold)")
    ax_e.set_yscale("log")
    ax_e.axhline(FR_TOL_SAMPLED, color="k", ls=":", lw=1)
    ax_g.set_ylabel("|acc5 / z0|  [(m/s²)/m]")
    ax_p.set_ylabel("phase [deg]")
    ax_e.set_ylabel("relative error")
    ax_e.set_xlabel("frequency [Hz]")
    ax_g.set_title(f"Linear plant, heave road (all wheels in phase) → body acceleration; h = {step * 1e3:g} ms")
    ax_g.legend(fontsize=8, loc="lower right")
    ax_e.legend(fontsize=7, loc="center left")
    for ax in (ax_g, ax_p, ax_e):
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    return fig


def figure_covariance(checks: Sequence[CovarianceCheck]) -> Figure:
    """Top: rms of co-simulation relative to theory with the 3-sigma sampling band and the seed spread.
    Bottom: the sharp check, co-simulated variance against the periodic steady state of the recorded road."""
    fig = Figure(figsize=(9.0, 7.0))
    ax, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.6]})
    signals = max((c.signals for c in checks), key=len) if checks else ()
    labels = [s.short for s in signals]
    x = np.arange(len(labels))
    width = 0.8 / max(1, len(checks))
    for i, chk in enumerate(checks):
        idx = [labels.index(s.short) for s in chk.signals]
        xs = x[idx] + (i - (len(checks) - 1) / 2) * width
        c = _COLORS[chk.controller]
        # rms relative deviation is about half the variance's
        ax.bar(xs, np.sqrt(chk.ratio) - 1.0, width * 0.85, color=c, alpha=0.75,
               label=f"{_LABELS[chk.controller]}: rms co-sim / rms theory − 1 ({chk.window:g} s)")
        ax.errorbar(xs, np.zeros_like(xs), yerr=COV_SIGMAS * chk.sigma / 2.0, fmt="none", ecolor="k", capsize=4,
                    lw=1, label=f"±{COV_SIGMAS:g}σ bound (tolerance)" if i == 0 else None)
        ax.errorbar(xs, np.zeros_like(xs), yerr=chk.spread / 2.0, fmt="none", ecolor="0.55", capsize=0, lw=5,
                    alpha=0.6, label=f"±1 std over {SPREAD_SEEDS} road seeds" if i == 0 else None)
        ax2.semilogy(xs, np.maximum(chk.periodic_error, 1e-16), "o", color=c, label=_LABELS[chk.controller])
    ax.axhline(0.0, color="k", lw=0.8)
    ax2.axhline(COV_TOL_PERIODIC, color="k", ls=":", lw=1, label="tolerance")
    ax2.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("relative rms difference")
    ax2.set_ylabel("|var / var_periodic − 1|")
    ax.set_title("Stationary covariance, band-limited white-noise road: co-simulation vs theory", fontsize=10)
    ax2.set_title("co-simulation vs theory on the recorded road (periodic steady state)", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    ax2.legend(fontsize=7, loc="upper right")
    for a_ in (ax, ax2):
        a_.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def _fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "–"
    if math.isinf(x):
        return "∞"
    return f"{x:.{digits}g}"


def _fr_table(points: Sequence[FrequencyPoint]) -> str:
    lines = ["| loop | f [Hz] | gain co-sim | gain sampled theory | phase co-sim [deg] | phase theory [deg] "
             "| \\|error\\| vs sampled | settle / window [s] |",
             "|---|---|---|---|---|---|---|---|"]
    for q in points:
        lines.append(f"| {_LABELS[q.controller]} | {q.frequency:g} | {abs(q.measured):.5g} | {abs(q.sampled):.5g} "
                     f"| {np.degrees(np.angle(q.measured)):.3f} | {np.degrees(np.angle(q.sampled)):.3f} "
                     f"| {q.error_sampled:.1e} | {q.settle:.2f} / {q.window:.2f} |")
    return "\n".join(lines)


def _hold_table(points: Sequence[FrequencyPoint]) -> str:
    lines = ["| h [ms] | f [Hz] | gain co-sim / continuous − 1 | phase co-sim − continuous [deg] "
             "| hold lead 180 f h [deg] "
             "| difference [deg] |",
             "|---|---|---|---|---|---|"]
    for q in points:
        if q.continuous is None:
            continue
        lines.append(f"| {q.step * 1e3:g} | {q.frequency:g} | {q.gain_ratio_continuous - 1:+.2e} "
                     f"| {q.phase_lead_continuous:+.4f} | {q.hold_lead:.4f} "
                     f"| {q.phase_lead_continuous - q.hold_lead:+.4f} |")
    return "\n".join(lines)


def _cov_table(chk: CovarianceCheck) -> str:
    lines = [f"**{_LABELS[chk.controller]}** ({chk.window:g} s window after {chk.settle:g} s; realized rms of "
             f"z01 {chk.road_rms * 1e3:.4f} mm; {chk.saturated} saturated samples; "
             f"co-simulation {chk.wall_time:.1f} s wall)\n",
             "| signal | rms co-sim | rms theory | rms, continuous plant | rms, white-noise Lyapunov "
             "| var ratio − 1 | σ bound | z = (ratio − 1)/σ | seed spread / σ | periodic steady state \\|Δvar\\| |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for i, s in enumerate(chk.signals):
        d = s.display
        rms = [math.sqrt(v) * d if np.isfinite(v) else v
               for v in (chk.measured[i], chk.theory[i], chk.continuous[i], chk.white_lyapunov[i])]
        lines.append(f"| {s.label} [{s.display_unit}] | {rms[0]:.5g} | {rms[1]:.5g} | {_fmt(rms[2], 5)} "
                     f"| {_fmt(rms[3], 5)} | {chk.ratio[i] - 1:+.4f} | {chk.sigma[i]:.4f} | {chk.z_score[i]:+.2f} "
                     f"| {_fmt(chk.spread[i] / chk.sigma[i], 2)} | {chk.periodic_error[i]:.1e} |")
    return "\n".join(lines)


def _verdict(ok: bool) -> str:
    return "**pass**" if ok else "**FAIL**"


def make_section(figures_dir: Path, quick: bool = False) -> str:
    """Run the checks, write ``linear_frequency_response.png`` and ``linear_covariance.png``, return markdown.

    ``quick``: frequencies 1, 5, 10 Hz, one hold run, 20 s covariance windows (about 1 min);
    otherwise the full grid FR_FREQUENCIES and 200 s windows (about 4 min).
    """
    figures_dir = Path(figures_dir)
    ensure_fmus()
    t_start = time.perf_counter()
    freqs = (1.0, 5.0, 10.0) if quick else FR_FREQUENCIES
    points = [frequency_point(c, f) for c in CONTROLLERS for f in freqs]
    half = [frequency_point("passive", f, step=STEP / 2) for f in ((10.0,) if quick else (5.0, 10.0, 15.0))]
    window = 20.0 if quick else 200.0
    checks = [covariance_check(c, window=window) for c in CONTROLLERS]
    runtime = time.perf_counter() - t_start

    _save(figure_frequency_response(points), figures_dir / "linear_frequency_response.png")
    _save(figure_covariance(checks), figures_dir / "linear_covariance.png")

    slow = [m for m in modes(standard_loop("lqg")) if m.time_constant > 1.0]
    fr_ok = all(q.error_sampled <= FR_TOL_SAMPLED and q.saturated == 0 for q in points)
    hold_pts = [q for q in points + half if q.continuous is not None]
    hold_ok = all(abs(q.gain_ratio_continuous - 1) <= FR_TOL_CONT_GAIN
                  and abs(q.phase_lead_continuous - q.hold_lead) <= FR_TOL_CONT_PHASE for q in hold_pts)
    cov_ok = all(c.passed for c in checks)
    per_ok = all(np.all(c.periodic_error <= COV_TOL_PERIODIC) and c.saturated == 0 for c in checks)
    worst_fr = max(q.error_sampled for q in points)
    worst_per = max(float(np.max(c.periodic_error)) for c in checks)
    worst_z = max(float(np.max(np.abs(c.z_score))) for c in checks)
    spread_ratio = max(float(np.nanmax(c.spread / c.sigma)) for c in checks)
    g = NOISE_RMS**2 / NOISE_BANDWIDTH

    return f"""
Linear plant (`[plant] linear = true`), communication step h = {STEP * 1e3:g} ms, equal to the LQG's sample
period; speed {SPEED:g} m/s; paper vehicle and default LQG settings. Source of truth: linear systems theory with
python-control (`ss`, `c2d`, `frequency_response`) and scipy's Lyapunov solvers, on the analytic linearization
`fullcar.linear.linearize` and the LQG's own matrices from `fullcar.design.design_lqg` (Phi, Gamma, C, K, M).
Code: `harness/verify/linear_theory.py`; tests: `tests/verification/test_linear_theory.py`.
{"*Quick run: 3 frequencies, 20 s covariance windows.*" if quick else ""}

**Which theory, and why.** The co-simulation is a sampled-data loop; its exact theory is a discrete-time
system at the step h (`sampled_loop`). The master steps road → controller → plant (the controller's forces do
not feed through, so it steps first in its loop with the plant). Over [t_k, t_k+1] the plant therefore holds the
road value z0(t_k+1) and the force u_k that the controller computed from the sensors at t_k, and the linear plant
is advanced by its exact zero-order-hold matrices. With the road sampled at t_k as input, the loop is
time-invariant in discrete time, and its frequency response H_d(e^jωh) is exact for sine roads below the Nyquist
frequency (500 Hz); so is the variance it gives for a band-limited road. The continuous transfer function
H_c(jω) is the physics without the hold. The held road is the value at the end of the step, half a step ahead on
average: H_d ≈ H_c·e^(jωh/2)·sinc(fh), a phase lead of 180·f·h degrees and a remainder of second order in h.
The active loop has no continuous counterpart: the LQG is a 1 kHz discrete compensator whose estimator models the
road by a shaping filter the true road does not follow, and a full-state LQR curve would describe a loop that
does not run. Its theory is the sampled plant closed by the LQG's matrices (36 states: plant, estimate, last force).

### Frequency response road → acc5 (heave)

Sine road of {SINE_AMPLITUDE * 1e3:g} mm on all four wheels in phase (`profile = "sine"`,
`sine_sweep_rate = 0`, `wheelbase = 0`, so the rear wheels are not delayed and the excitation is pure heave).
The start is discarded for a time computed from the loop's modes (`modal_settle_time`: the transient bound
falls below {FR_TRANSIENT_TOL:g} of the response); acc5 is then fitted by least squares (cos, sin, constant) over
whole periods (at least 4 and 2 s).

![frequency response](figures/linear_frequency_response.png)

{_fr_table(points)}

Tolerance against the exact sampled-data theory: relative complex error ≤ {FR_TOL_SAMPLED:g} (transient bound
and rounding); worst {worst_fr:.1e}: {_verdict(fr_ok)} (no sample saturated).

**The hold: passive co-simulation against the continuous theory.** The difference from H_c is the hold's
half-step lead; halving h halves the lead and quarters the remainder. Tolerance: gain within
{FR_TOL_CONT_GAIN:g} of H_c, phase within
{FR_TOL_CONT_PHASE:g} deg of H_c's plus 180·f·h (what remains, the sinc(fh) droop and the aliased images, is
second order in h): {_verdict(hold_ok)}.

{_hold_table(hold_pts)}

The slowest modes of the active loop belong to the Kalman filter: time constants
{", ".join(f"{m.time_constant:.3g} s" for m in slow)} (the absolute level of body and road, which the relative
sensors see only weakly). In the closed loop they are almost cancelled (largest residue relative to an output's
gain {max(m.residue for m in slow):.1e}), so they barely show in any output; the settle-time bound includes them.

### Stationary covariance under a band-limited white-noise road

Road: `white_noise`, rms {NOISE_RMS * 1e3:g} mm per track, bandwidth B = {NOISE_BANDWIDTH:g} Hz, above every mode
(wheel hop is near 10 Hz): a flat one-sided PSD G = rms²/B = {g:.3g} m²/Hz, i.e. two-sided intensity
rms²/(2B) = {g / 2:.3g} m²/Hz. Left and right tracks independent (`coherence = 0`), `wheelbase = 0`,
`road_length = speed × window`, so the road (a random-phase multisine) is periodic with the averaging window.

* **Theory** (the tolerance's reference): the exact variance ∫₀^B G (|H_L|² + |H_R|²) df of the sampled loop's
  responses H_L, H_R to the left and right track (Simpson's rule, 20001 points).
* For comparison: the same integral with the continuous plant (passive; the hold's effect), and the white-noise
  idealization of the same PSD level by a Lyapunov equation: `solve_continuous_lyapunov` on the continuous
  plant (passive), `solve_discrete_lyapunov` on the sampled LQG loop with white sequences of variance
  rms²/(2Bh). It is close where |H|² has died out by B and wrong for the tire deflection, which follows the
  road at every frequency (infinite for continuous white noise). Tire deflection is Ft/a1 (linear tire).
* **Sampling error.** The mean square over T of a Gaussian signal with PSD G_y has relative standard deviation
  σ = √(∫G_y² df / T) / ∫G_y df = √(2 T_c / T), with the correlation time T_c = ∫₋∞^∞ R(τ)² dτ / R(0)². Our road's lines have
  fixed amplitudes and the window is one road period, so only the random phases between the left and right
  tracks remain: σ is an upper bound. The column "seed spread / σ" is the actual spread of the estimate over
  {SPREAD_SEEDS} road seeds (periodic steady state of the theory, no co-simulation): at most
  {spread_ratio:.2f} σ.
  Check: |var/var_theory − 1| ≤ {COV_SIGMAS:g}σ; largest |z| = {worst_z:.2f}: {_verdict(cov_ok)}.
* **Sharp check, no sampling error:** the theory's transfer function applied to the recorded road (FFT over the
  window, periodic steady state, `periodic_variance`) must reproduce the co-simulated variance within
  {COV_TOL_PERIODIC:g} (the residual start transient); worst {worst_per:.1e}: {_verdict(per_ok)}.

![covariance](figures/linear_covariance.png)

{_cov_table(checks[0])}

{_cov_table(checks[1])}

Run time of this section: {runtime:.0f} s ({len(points) + len(half)} sine runs, {len(checks)} noise runs of
{COV_SETTLE + window:g} s simulated time).
"""
