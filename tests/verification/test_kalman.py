"""The LQG controller's Kalman filter on co-simulated data (harness.verify.kalman).

Sources of truth: (a) the designed filter itself, ``LqgRuntime`` on ``design_lqg`` with the
FMU's parameters, replayed offline on the FMU's recorded inputs; (b) Kalman filter theory:
on open-loop data (u = 0) with the designed sensor noise added offline, the innovations of a
filter whose model matches the truth are white with covariance C P C' + V and the NEES
e' P+^-1 e has the mean dim. Where the ISO 8608 road differs from the design road model the
expected values come from the exact error dynamics (``predicted_statistics``) and from an
ensemble of offline repetitions of the experiment (exact discretization of the linear plant).
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.verify import kalman

# The section's whiteness test looks at lags 1..20: the bound 2/sqrt(N) holds per lag, and 20
# lags of 1 ms span the body's fastest closed-loop dynamics (specified in the section).
LAGS = 20
N_SENSORS = 7  # zr1..zr4, acc5, v6, v7: the LQG's measurements (the controller FMU's inputs)
FAST_STOP = 20.0  # [s] 15 s kept after settling: 15000 samples
SLOW_STOP = 90.0


@pytest.fixture(scope="module")
def replay(fmus):
    return kalman.replay_check(stop_time=3.0)


@pytest.fixture(scope="module")
def consistency(fmus):
    return kalman.consistency_check(FAST_STOP, realizations=20)


def test_replay_reproduces_the_fmu_force(replay):
    """The recorded inputs through the offline filter give the FMU's force: same filter, same gain."""
    assert replay.samples >= 2999
    assert replay.max_u > 10.0  # the controller acts
    assert replay.max_u_error <= 1e-12 * replay.max_u
    assert replay.inputs_vs_plant == 0.0


def test_replay_innovations_are_smaller_without_sensor_noise(replay):
    """Exact measurements: each innovation variance is below the filter's C P C' + V."""
    assert np.all(replay.innovation_ratio < 0.5)


def test_offline_truth_is_the_co_simulated_plant(consistency):
    """The exact ZOH of the linear plant with the road held at each step's end reproduces the plant FMU."""
    assert consistency.truth_model_error < 1e-12


def test_innovation_covariance(consistency):
    """Per sensor, innovation variance / (C P C' + V) = 1 within 4 standard errors; NIS mean 7."""
    c = consistency
    # the road differs from the design model, but not where the innovations see it
    assert np.all(np.abs(c.innovation_ratio_predicted - 1.0) < 0.01)
    assert np.all(np.abs(c.innovation_ratio - c.innovation_ratio_predicted) < 4 * c.innovation_ratio_se + 1e-3)
    assert abs(c.nis - 7.0) < 4 * c.nis_se + 0.02


def test_innovations_are_white(consistency):
    """Autocorrelation at lags 1..20: about 95 % inside +-2/sqrt(N) (>= 88 %: 5 binomial sigmas below)."""
    c = consistency
    assert c.autocorr.shape == (N_SENSORS, LAGS)
    assert c.inside_fraction >= 0.88
    assert np.max(np.abs(c.autocorr)) < 3 * c.bound


def test_nees_of_the_relative_states(consistency):
    """Deflections, wheel velocities, pitch and roll rates: NEES mean = 10 within its sampling error,
    also as the ensemble of repeated experiments expects."""
    m, se, stationary, dim = consistency.nees["relative"]
    assert dim == 10
    assert abs(stationary - dim) < 0.05 * dim
    assert abs(m - dim) < 4 * se
    ens = consistency.ensemble
    assert abs(m - ens.nees_mean["relative"]) < 3 * ens.nees_std["relative"]


def test_nees_of_the_full_state_is_what_the_real_road_gives(consistency):
    """The full 18-state NEES lies where the ensemble of the same experiment puts it, well below 18:
    the filter is pessimistic about the states it knows from its road model alone."""
    c = consistency
    ens = c.ensemble
    for name in ("full", "vehicle", "low-frequency"):
        m, _, _, dim = c.nees[name]
        assert abs(m - ens.nees_mean[name]) < 3 * ens.nees_std[name], name
        assert ens.nees_mean[name] + 3 * ens.nees_std[name] < dim, name


def test_filter_error_dynamics_has_slow_modes(consistency):
    """Why the full NEES is not stationary in seconds: error time constants of minutes."""
    assert consistency.slow_time_constants[0] > 60.0


def test_default_band_starves_the_accelerometer():
    """The section's claim: with the ISO default n_max = 2.83 cycles/m, acc5's innovation variance is
    ~7 % below C P C' + V; with n_max = 49 it is within 1 %."""
    design = kalman.design_for()
    for n_max, low, high in ((2.83, 0.90, 0.96), (49.0, 0.99, 1.01)):
        pred = kalman.predicted_statistics(design, {**kalman.KALMAN_ROAD, "n_max": n_max})
        ratio = pred.innovation[4, 4] / pred.filter_innovation[4, 4]
        assert low < ratio < high, (n_max, ratio)


@pytest.mark.slow
def test_long_record(fmus):
    """90 s: the same statistics with a longer record and more repetitions."""
    c = kalman.consistency_check(SLOW_STOP, realizations=30)
    assert np.all(np.abs(c.innovation_ratio - 1.0) < 4 * c.innovation_ratio_se + 0.01)
    assert abs(c.nis - 7.0) < 4 * c.nis_se + 0.02
    assert c.inside_fraction >= 0.88
    m, se, _, dim = c.nees["relative"]
    assert abs(m - dim) < 4 * se
    for name in ("full", "vehicle", "low-frequency"):
        m, _, _, dim = c.nees[name]
        assert abs(m - c.ensemble.nees_mean[name]) < 3 * c.ensemble.nees_std[name], name
