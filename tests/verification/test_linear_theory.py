"""Section 3 of docs/verification.md: the linear plant in co-simulation against linear theory.

Sources of truth: closed forms (static gain 1, a fitted sine), python-control's discretization and
frequency response, scipy's Lyapunov solvers. Fast tests: theory cross-checks, the heave frequency
response at 1, 5 and 10 Hz (passive and LQG) and a 20 s passive covariance run. Slow tests: the full
frequency grid, the hold's convergence in h and 200 s covariance runs, passive and LQG.
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest

from fullcar.design import LqgSettings, design_lqg
from fullcar.linear import OUTPUT_NAMES, linearize
from fullcar.params import VehicleParams
from harness.verify import linear_checks as lc
from harness.verify import linear_theory as lt

FAST_FREQUENCIES = (1.0, 5.0, 10.0)
# Tolerances, each with its reason:
# the sine run discards its start until the modal transient bound is below 1e-7 of the
# response; with the least-squares fit and rounding the exact sampled theory must match to 1e-6
FR_TOL_SAMPLED = 1e-6
# against the continuous theory, after removing the hold's half-step lead 180 f h: the remainder
# (the sinc(f h) droop, (pi f h)^2 / 6 = 3.7e-4 at 15 Hz and h = 1 ms, and the aliased images) is
# second order in h; 2e-3 in gain and 0.1 deg in phase bound it up to 15 Hz
FR_TOL_CONT_GAIN = 2e-3
FR_TOL_CONT_PHASE = 0.1  # [deg]
# the variance estimate over one window: the Gaussian sampling sigma is an upper bound for the
# multisine road (test_sampling_sigma_bounds_the_spread_over_road_seeds), 3 sigma is the band
COV_SIGMAS = 3.0
# the periodic steady state of the recorded road leaves only the start transient, which has
# decayed over 6 s (> 15 time constants of every visibly excited mode) to below 1e-4
COV_TOL_PERIODIC = 1e-4
NOISE_RMS = 5e-3  # [m] the section's white-noise road, each track (what the road is asked for)
BODY = ("z5", "z6", "z7", "zr1", "zr3")  # outputs whose |H|^2 decays fast enough for white noise


# ------------------------------------------------------------------ theory against theory


def test_sampled_plant_matches_the_controllers_discretization():
    # python-control's c2d and the design's Van Loan discretization, independently
    p = VehicleParams()
    d = design_lqg(p, LqgSettings())
    sys = lt.sampled_loop(p, 1e-3)
    lm = linearize(p)
    ad = control.c2d(control.ss(lm.A, lm.Bu, np.eye(14), 0), 1e-3, "zoh")
    np.testing.assert_allclose(d.Phi[:14, :14], sys.A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d.Gamma[:14], ad.B, rtol=1e-10, atol=1e-18)


@pytest.mark.parametrize("controller", lt.CONTROLLERS)
def test_static_heave_gain_is_one(controller):
    # closed form: on a static heave road the whole car rises with it, springs unloaded
    loop = lt.standard_loop(controller)
    f = [1e-4]
    assert abs(lt.heave_response(loop, f, "z5")[0] - 1.0) < 1e-5
    assert abs(lt.heave_response(loop, f, "zr1")[0]) < 1e-5
    assert abs(lt.heave_response(loop, f, "acc5")[0]) < 1e-5
    cont = lt.continuous_plant(VehicleParams())
    assert lt.heave_response(cont, [0.0], "z5")[0] == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("controller, rtol", [("passive", 1e-10), ("lqg", 1e-5)])
def test_band_integral_at_nyquist_equals_discrete_lyapunov(controller, rtol):
    # a road flat up to the Nyquist frequency, sampled, is a white sequence: the frequency
    # integral and the discrete Lyapunov equation must agree (LQG: its near-cancelled modes of
    # up to 533 s are narrower than the frequency grid, a few 1e-6)
    loop = lt.standard_loop(controller)
    rms, nyquist = 5e-3, 0.5 / loop.dt
    band = lt.road_variance(loop, rms, nyquist, points=25001).variance
    white = lt.white_noise_variance(loop, rms**2 / nyquist)
    live = white > 0.0  # the passive loop's zero forces
    np.testing.assert_allclose(band[live], white[live], rtol=rtol)


def test_continuous_band_integral_tends_to_continuous_lyapunov():
    # continuous plant: integral over (0, B] -> white-noise Lyapunov as B grows, for outputs
    # whose |H|^2 falls fast; acc5 and the tire deflection keep a tail (or are infinite)
    cont = lt.continuous_plant(VehicleParams())
    rms, bandwidth = 5e-3, 300.0
    band = lt.road_variance(cont, rms, bandwidth, points=30001).variance
    white = lt.white_noise_variance(cont, rms**2 / bandwidth)
    rows = [OUTPUT_NAMES.index(n) for n in BODY]
    np.testing.assert_allclose(band[rows], white[rows], rtol=3e-5)
    assert np.isinf(white[OUTPUT_NAMES.index("Ft1")])


def test_fit_sine_recovers_amplitude_and_phase():
    t = np.arange(0.0, 3.0, 1e-3)
    y = 2.5 * np.cos(2 * np.pi * 3.0 * t + 0.7) + 0.1
    Y, resid = lc.fit_sine(t, y, 3.0)
    assert abs(Y - 2.5 * np.exp(0.7j)) < 1e-12
    assert resid < 1e-12


def test_sampling_sigma_bounds_the_spread_over_road_seeds():
    # the Gaussian sampling error is an upper bound for our multisine road; for an output
    # driven alike by both tracks the spread is about 1/sqrt(2) of it
    loop = lt.standard_loop("passive")
    rows = [list(lt.LOOP_OUTPUTS).index(n) for n in ("z5", "acc5", "z7", "Ft1")]
    band = lt.road_variance(loop, NOISE_RMS, lt.NOISE_BANDWIDTH)
    sigma = band.sampling_sigma(20.0)[rows]
    spread = lc.seed_spread(loop, rows, band.variance[rows], 20.0, seeds=range(40))
    assert np.all(spread < sigma)
    assert 0.5 < spread[0] / sigma[0] < 0.9  # z5


# ------------------------------------------------------------------ co-simulation


def _check_point(q: lc.FrequencyPoint) -> None:
    assert q.saturated == 0
    assert q.error_sampled <= FR_TOL_SAMPLED, (q.frequency, q.measured, q.sampled)
    if q.continuous is not None:
        assert abs(q.gain_ratio_continuous - 1.0) <= FR_TOL_CONT_GAIN
        assert abs(q.phase_lead_continuous - q.hold_lead) <= FR_TOL_CONT_PHASE


@pytest.mark.parametrize("controller", lt.CONTROLLERS)
@pytest.mark.parametrize("frequency", FAST_FREQUENCIES)
def test_heave_frequency_response_matches_sampled_theory(fmus, controller, frequency):
    _check_point(lc.frequency_point(controller, frequency))


def _check_covariance(chk: lc.CovarianceCheck) -> None:
    assert chk.saturated == 0
    assert chk.road_rms == pytest.approx(NOISE_RMS, rel=1e-9)  # the window is one road period
    bad = [(s.label, r - 1, sg) for s, r, sg in zip(chk.signals, chk.ratio, chk.sigma)
           if abs(r - 1) > COV_SIGMAS * sg]
    assert not bad, bad
    np.testing.assert_array_less(chk.periodic_error, COV_TOL_PERIODIC)


def test_passive_covariance_within_sampling_error(fmus):
    _check_covariance(lc.covariance_check("passive", window=20.0, spread=False))


# ------------------------------------------------------------------ slow


@pytest.mark.slow
@pytest.mark.parametrize("controller", lt.CONTROLLERS)
@pytest.mark.parametrize("frequency", [f for f in lt.FR_FREQUENCIES if f not in FAST_FREQUENCIES])
def test_heave_frequency_response_full_grid(fmus, controller, frequency):
    _check_point(lc.frequency_point(controller, frequency))


@pytest.mark.slow
@pytest.mark.parametrize("frequency", (5.0, 15.0))
def test_hold_lead_halves_with_the_step(fmus, frequency):
    coarse = lc.frequency_point("passive", frequency, step=lt.STEP)
    fine = lc.frequency_point("passive", frequency, step=lt.STEP / 2)
    for q in (coarse, fine):
        _check_point(q)
    assert fine.phase_lead_continuous == pytest.approx(coarse.phase_lead_continuous / 2, rel=0.05)
    # what remains after the lead is second order in h
    rest = [abs(q.measured / q.continuous * np.exp(-1j * math.radians(q.hold_lead)) - 1) for q in (coarse, fine)]
    assert rest[1] < 0.35 * rest[0]


@pytest.mark.slow
@pytest.mark.parametrize("controller", lt.CONTROLLERS)
def test_covariance_long_run(fmus, controller):
    _check_covariance(lc.covariance_check(controller, window=200.0, spread=False))


@pytest.mark.slow
def test_make_section_writes_figures(fmus, tmp_path):
    md = lt.make_section(tmp_path, quick=True)
    assert (tmp_path / "linear_frequency_response.png").stat().st_size > 10_000
    assert (tmp_path / "linear_covariance.png").stat().st_size > 10_000
    assert "**FAIL**" not in md and md.count("**pass**") == 4
