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
from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import control
import numpy as np
from scipy.linalg import solve_continuous_lyapunov, solve_discrete_lyapunov

from fullcar.assembly import settings_from_parameters
from fullcar.design import SENSOR_NAMES, LqgDesign, LqgSettings, design_lqg
from fullcar.linear import FORCE_INPUTS, OUTPUT_NAMES, linearize
from fullcar.model import N_CORNER, N_STATE
from fullcar.params import VehicleParams

from harness.scenario import Scenario, from_data

__all__ = [
    "CONTROLLERS", "FR_FREQUENCIES", "LOOP_OUTPUTS", "Mode", "RoadVariance", "continuous_plant",
    "heave_response", "linear_scenario", "loop_for", "modal_settle_time", "modes", "road_variance",
    "sampled_loop", "standard_loop", "track_responses", "white_noise_variance",
]

CONTROLLERS: tuple[str, ...] = ("passive", "lqg")
FR_FREQUENCIES: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0, 10.0, 15.0)  # [Hz]
STEP = 1e-3  # [s] communication step = the controller's sample period
SPEED = 20.0  # [m/s]
SINE_AMPLITUDE = 1e-3  # [m]; the plant is linear, the level only has to stay clear of u_max
NOISE_RMS = 5e-3  # [m] white-noise road, each track
NOISE_BANDWIDTH = 100.0  # [Hz] well above the wheel-hop modes (about 10 Hz)
SPATIAL_STEP = 0.01  # [m]; speed * STEP is two grid steps, so road samples fall on grid points
SETTLE_TRANSIENT = 1e-7  # a sine run discards its start until the transient bound is below this
COV_SETTLE = 6.0  # [s] > 15 time constants of every visibly excited mode (0.39 s and less)
SPREAD_SEEDS = 50  # road seeds over which the spread of the variance estimate is measured

# Outputs of the sampled loop: the plant's (OUTPUT_NAMES) and the forces u1..u4.
LOOP_OUTPUTS: tuple[str, ...] = OUTPUT_NAMES + FORCE_INPUTS


def linear_scenario(name: str, stop_time: float, road: dict, record: Sequence[str], step: float = STEP) -> Scenario:
    """A run of this section: linear plant, h = the LQG's sample period, rear wheels not delayed."""
    return from_data({
        "stop_time": stop_time, "step": step, "output_interval": step, "settle_time": 0.0,
        "record": list(record),
        "road": {"speed": SPEED, "wheelbase": 0.0, **road},
        "plant": {"linear": True},
        "controller": {"sample_period": step},
    }, name)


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
    settings, design_vehicle = settings_from_parameters(params, LqgSettings, VehicleParams, ignore=("active",))
    return sampled_loop(p, scenario.step, design_lqg(design_vehicle, settings))


@lru_cache(maxsize=8)
def standard_loop(controller: str, step: float = STEP) -> control.StateSpace:
    """The sampled loop of this section's runs: paper vehicle, default LQG settings at ``step``, speed SPEED."""
    return loop_for(linear_scenario("linear-theory", 1.0, {"profile": "sine"}, ["plant.acc5"], step), controller)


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


def modal_settle_time(sys: control.StateSpace, output: str, frequency: float, tol: float = SETTLE_TRANSIENT,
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


def make_section(figures_dir, quick: bool = False) -> str:
    """Run the section's checks and return its markdown (:func:`harness.verify.linear_report.make_section`)."""
    from .linear_report import make_section as _make_section

    return _make_section(figures_dir, quick)
