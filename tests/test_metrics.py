"""Tests of harness.metrics, each against a closed form, a published table or an independent solver."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from harness.errors import HarnessError
from harness.metrics import (
    METRIC_DESCRIPTIONS,
    METRIC_INPUTS,
    SignalError,
    actuator_force_stats,
    dynamic_load_ratio,
    lift_off_fraction,
    mean_power,
    peak,
    psd,
    ride_metrics,
    rms,
    vdv,
    weighted,
    weighted_rms,
    weighting_filter,
    weighting_gain,
    working_space,
)

DT = 1e-3  # the harness's typical communication step


def _grid(duration: float, dt: float = DT) -> np.ndarray:
    """t = k*dt, k = 0..n-1, built from a step count as the master does."""
    return np.arange(int(round(duration / dt))) * dt


# ---------------------------------------------------------------- sample statistics


def test_rms_and_peak_of_sine():
    """Closed form: a sine of amplitude A over whole periods has RMS A/sqrt(2) and peak A.

    5 Hz at 1 ms puts a crest on the grid (t = 0.05 s) and 2 s are 10 whole periods, for
    which the sample mean of sin^2 is exactly 1/2.
    """
    t = _grid(2.0)
    x = 2.5 * np.sin(2 * np.pi * 5.0 * t)
    assert rms(x) == pytest.approx(2.5 / math.sqrt(2), rel=1e-12)
    assert peak(x) == pytest.approx(2.5, rel=1e-12)
    assert working_space(x) == pytest.approx({"rms": 2.5 / math.sqrt(2), "peak": 2.5}, rel=1e-12)
    assert actuator_force_stats(-x) == pytest.approx({"rms": 2.5 / math.sqrt(2), "peak": 2.5}, rel=1e-12)


# ------------------------------------------------------------- ISO 2631-1 weightings

# ISO 2631-1:1997 Table 3, weighting factors x1000 at the one-third-octave centre frequencies.
TABLE3_FREQ = [0.1, 0.125, 0.16, 0.2, 0.25, 0.315, 0.4, 0.5, 0.63, 0.8, 1.0, 1.25, 1.6, 2.0, 2.5,
               3.15, 4.0, 5.0, 6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0]
TABLE3 = {
    "k": [31.2, 48.6, 79.0, 121, 182, 263, 352, 418, 459, 477, 482, 484, 494, 531, 631,
          804, 967, 1039, 1054, 1036, 988, 902, 768, 636, 513, 405, 314, 246, 186, 132],
    "d": [62.4, 97.3, 158, 243, 365, 530, 713, 853, 944, 992, 1011, 1008, 968, 890, 776,
          642, 512, 409, 323, 253, None, 161, 125, 100, 80.0, 63.2, 49.4, 38.8, 29.5, 21.1],
    "e": [62.5, 97.5, 159, 245, 368, 536, 723, 862, 939, 941, 880, 772, 632, 512, 409,
          323, 253, 202, 160, 125, 100, 80.1, 62.5, 50.0, 39.9, 31.6, 24.7, 19.4, 14.8, 10.5],
}

# ISO 2631-1:1997 Table 3 filter parameters, restated here so the test does not read the module's.
ANNEX_A = {
    "k": dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, q4=0.63, f5=2.37, q5=0.91, f6=3.35, q6=0.91),
    "d": dict(f1=0.4, f2=100.0, f3=2.0, f4=2.0, q4=0.63),
    "e": dict(f1=0.4, f2=100.0, f3=1.0, f4=1.0, q4=0.63),
}


def _annex_a_gain(kind: str, f: np.ndarray) -> np.ndarray:
    """|H_h H_l H_t H_s| written out as ISO 2631-1 Annex A states the four factors."""
    p = ANNEX_A[kind]
    s = 2j * np.pi * f
    w = {k: 2 * np.pi * v for k, v in p.items() if k.startswith("f")}
    h = 1 / (1 + np.sqrt(2) * w["f1"] / s + (w["f1"] / s) ** 2)
    h *= 1 / (1 + np.sqrt(2) * s / w["f2"] + (s / w["f2"]) ** 2)
    h *= (1 + s / w["f3"]) / (1 + s / (p["q4"] * w["f4"]) + (s / w["f4"]) ** 2)
    if "f5" in p:
        h *= ((1 + s / (p["q5"] * w["f5"]) + (s / w["f5"]) ** 2)
              / (1 + s / (p["q6"] * w["f6"]) + (s / w["f6"]) ** 2) * (w["f5"] / w["f6"]) ** 2)
    return np.abs(h)


@pytest.mark.parametrize("kind", ["k", "d", "e"])
def test_weighting_gain_is_the_annex_a_formula(kind):
    """Closed form: ISO 2631-1 Annex A, H = H_h H_l H_t H_s, evaluated independently."""
    f = np.logspace(-2, 3, 400)
    assert weighting_gain(kind, f) == pytest.approx(_annex_a_gain(kind, f), rel=1e-10)


@pytest.mark.parametrize("kind", ["k", "d", "e"])
def test_weighting_filter_polynomials_give_the_gain(kind):
    """Closed form: the (b, a) polynomials evaluated by scipy.signal.freqs give the same |H|."""
    b, a = weighting_filter(kind)
    f = np.logspace(-1, 2, 50)
    _, h = signal.freqs(b, a, worN=2 * np.pi * f)
    assert np.abs(h) == pytest.approx(weighting_gain(kind, f), rel=1e-8)


@pytest.mark.parametrize("kind", ["k", "d", "e"])
def test_weighting_gain_matches_table_3(kind):
    """ISO 2631-1:1997 Table 3 (factors x1000, three significant digits): within 1 %.

    The rounding to three digits is at most 0.5 %. Wd at 10 Hz is left out: the value
    in circulation, 212, is off the smooth curve of its neighbours (253 at 8 Hz, 161 at
    12.5 Hz; the filter gives 202, and 2 x We(10 Hz) = 200), a misprint.
    """
    pairs = [(f, v) for f, v in zip(TABLE3_FREQ, TABLE3[kind]) if v is not None]
    f = np.array([p[0] for p in pairs])
    table = np.array([p[1] for p in pairs]) / 1000.0
    assert weighting_gain(kind, f) == pytest.approx(table, rel=0.01)


def test_weighting_gain_spot_values():
    """ISO 2631-1 Table 3 spot values: Wk(1 Hz) 0.482, Wk(4 Hz) 0.967, Wk(6.3 Hz) 1.054, We(1 Hz) 0.880."""
    assert weighting_gain("k", 1.0) == pytest.approx(0.482, abs=0.0015)
    assert weighting_gain("Wk", 4.0) == pytest.approx(0.967, abs=0.0015)
    assert weighting_gain("k", 6.3) == pytest.approx(1.054, abs=0.0015)
    assert weighting_gain("We", 1.0) == pytest.approx(0.880, abs=0.0015)
    assert weighting_gain("k", 0.0) == 0.0


@pytest.mark.parametrize("kind", ["k", "e"])
@pytest.mark.parametrize("freq", [1.0, 5.0, 10.0])
def test_weighted_rms_of_sine(kind, freq):
    """Closed form: in steady state a sine A sin(2 pi f t) comes out with amplitude A |W(f)|,
    so a_w = A/sqrt(2) |W(f)|.

    The first 10 s (> 15 time constants of the 0.4 Hz high-pass) are left out; the next
    10 s are whole periods. Tolerance 0.2 %: the first-order-hold loss sinc^2(f dt) is
    below 0.04 % at 10 Hz and 1 kHz.
    """
    t = _grid(20.0)
    amplitude = 1.7
    acc = amplitude * np.sin(2 * np.pi * freq * t)
    expected = amplitude / math.sqrt(2) * weighting_gain(kind, freq)
    assert weighted_rms(t, acc, kind, settle_time=10.0) == pytest.approx(expected, rel=2e-3)


@pytest.mark.parametrize("kind", ["k", "d", "e"])
def test_weighted_equals_lsim(kind):
    """Independent solver: scipy.signal.lsim of the analog filter with the input interpolated
    linearly between samples is the same system as the module's first-order-hold filter."""
    rng = np.random.default_rng(7)
    t = _grid(2.0)
    acc = rng.standard_normal(t.size)
    _, y_ref, _ = signal.lsim(weighting_filter(kind), acc, t, interp=True)
    y = weighted(t, acc, kind)
    assert np.max(np.abs(y - y_ref)) < 1e-9 * np.max(np.abs(y_ref))


def test_vdv_of_sine_unweighted():
    """Closed form: for a = A sin over whole periods, mean(a^4) = 3/8 A^4, so
    VDV = (3/8)^(1/4) A T^(1/4) (the sampled sum is exact for > 4 samples a period)."""
    t = _grid(8.0)
    amplitude = 1.3
    acc = amplitude * np.sin(2 * np.pi * 2.0 * t)
    expected = (3 / 8) ** 0.25 * amplitude * 8.0 ** 0.25
    assert vdv(t, acc, kind=None) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("freq", [1.0, 5.0])
def test_vdv_of_sine_weighted(freq):
    """Closed form: steady-state weighted amplitude A_w = A |Wk(f)| over T = 10 s gives
    VDV = (3/8)^(1/4) A_w T^(1/4); transient excluded as in test_weighted_rms_of_sine."""
    t = _grid(20.0)
    amplitude = 2.0
    acc = amplitude * np.sin(2 * np.pi * freq * t)
    a_w = amplitude * weighting_gain("k", freq)
    expected = (3 / 8) ** 0.25 * a_w * 10.0 ** 0.25
    assert vdv(t, acc, "k", settle_time=10.0) == pytest.approx(expected, rel=2e-3)


# ------------------------------------------------------------------- tire and actuator


def test_dynamic_load_ratio_of_sine():
    """Closed form: Ft = F sin(...) over whole periods has RMS F/sqrt(2), ratio F/(sqrt(2) S)."""
    t = _grid(1.0)
    ft = 600.0 * np.sin(2 * np.pi * 3.0 * t)
    assert dynamic_load_ratio(ft, 3000.0) == pytest.approx(600.0 / math.sqrt(2) / 3000.0, rel=1e-12)


def test_lift_off_fraction_counts_ft_at_or_above_static_load():
    """Constructed: contact force S - Ft <= 0 in 2 of 5 samples (equality counts as lift-off)."""
    static = 1000.0
    ft = np.array([0.0, 500.0, 1000.0, 1500.0, -2000.0])
    assert lift_off_fraction(ft, static) == pytest.approx(0.4)
    assert lift_off_fraction(-ft, static) == pytest.approx(0.2)  # compression never lifts off


def test_lift_off_fraction_of_sine():
    """Closed form: 2S sin(theta) >= S for theta in [pi/6, 5pi/6], a third of each period."""
    t = _grid(10.0)
    static = 2500.0
    ft = 2 * static * np.sin(2 * np.pi * 1.0 * t)
    assert lift_off_fraction(ft, static) == pytest.approx(1 / 3, abs=2e-3)


def test_mean_power_sign_of_a_damper():
    """Closed form: u = c vr is a damper; it absorbs c mean(vr^2) = c V^2/2 (whole periods),
    so the injected power is negative; u = -c vr injects the same amount."""
    t = _grid(2.0)
    c, amplitude = 1500.0, 0.3
    vr = amplitude * np.sin(2 * np.pi * 2.0 * t)
    absorbed = c * amplitude ** 2 / 2
    damper = mean_power(c * vr, vr)
    assert damper["injected"] == pytest.approx(-absorbed, rel=1e-12)
    assert damper["absolute"] == pytest.approx(absorbed, rel=1e-12)
    assert mean_power(-c * vr, vr)["injected"] == pytest.approx(absorbed, rel=1e-12)


def test_mean_power_in_quadrature_is_zero_on_average():
    """Closed form: a force 90 degrees out of phase with vr (a spring) does no net work,
    while its mean absolute power is F V / pi."""
    t = _grid(2.0)
    vr = np.sin(2 * np.pi * 2.0 * t)
    u = 100.0 * np.cos(2 * np.pi * 2.0 * t)
    power = mean_power(u, vr)
    assert power["injected"] == pytest.approx(0.0, abs=1e-9)
    assert power["absolute"] == pytest.approx(100.0 / math.pi, rel=1e-3)


# ------------------------------------------------------------------------------- PSD


def test_psd_of_white_noise():
    """Closed form: white noise of variance s^2 sampled at fs has the flat one-sided PSD
    2 s^2 / fs; Parseval: the PSD integrates to the variance. 5 % (about 60 averages)."""
    rng = np.random.default_rng(3)
    t = _grid(60.0)
    sigma = 0.7
    x = sigma * rng.standard_normal(t.size)
    f, pxx = psd(t, x)
    assert f[0] == 0.0 and f[-1] == pytest.approx(500.0)
    assert np.mean(pxx[1:-1]) == pytest.approx(2 * sigma ** 2 * DT, rel=0.05)
    assert np.sum(pxx) * (f[1] - f[0]) == pytest.approx(np.var(x), rel=0.05)


def test_psd_of_sine_peaks_at_its_frequency():
    """Closed form: a 12 Hz sine puts its power, A^2/2, in the 12 Hz bin region."""
    t = _grid(20.0)
    f, pxx = psd(t, 3.0 * np.sin(2 * np.pi * 12.0 * t), nperseg=2000)
    assert f[np.argmax(pxx)] == pytest.approx(12.0)
    assert np.sum(pxx) * (f[1] - f[0]) == pytest.approx(4.5, rel=0.01)


# ------------------------------------------------------------------------ ride_metrics


def _synthetic_run(duration: float = 5.0) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(11)
    t = _grid(duration)
    series = {name: 0.01 * np.sin(2 * np.pi * (1.0 + 0.3 * k) * t) + 1e-3 * rng.standard_normal(t.size)
              for k, name in enumerate(METRIC_INPUTS)}
    return t, series


def test_ride_metrics_full_set_matches_descriptions():
    """Closed form: with every input and static loads, the keys are exactly METRIC_DESCRIPTIONS,
    and each value is the single-purpose function applied to its series."""
    t, series = _synthetic_run()
    loads = (3000.0, 3000.0, 2500.0, 2500.0)
    m = ride_metrics(t, series, loads)
    assert set(m) == set(METRIC_DESCRIPTIONS)
    assert all(math.isfinite(v) for v in m.values())
    assert m["rms_z5"] == rms(series["z5"])
    assert m["peak_zr3"] == peak(series["zr3"])
    assert m["wrms_heave_wk"] == pytest.approx(weighted_rms(t, series["acc5"], "k"), rel=1e-12)
    assert m["wrms_pitch_we"] == pytest.approx(weighted_rms(t, series["acc6"], "e"), rel=1e-12)
    assert m["vdv_roll_we"] == pytest.approx(vdv(t, series["acc7"], "e"), rel=1e-12)
    assert m["load_ratio_3"] == dynamic_load_ratio(series["Ft3"], 2500.0)
    assert m["power_in_u2"] == mean_power(series["u2"], series["vr2"])["injected"]
    assert m["power_in_u"] == pytest.approx(sum(m[f"power_in_u{i}"] for i in range(1, 5)), rel=1e-12)
    assert m["peak_zr_max"] == max(m[f"peak_zr{i}"] for i in range(1, 5))
    for unit, description in METRIC_DESCRIPTIONS.values():
        assert unit and description


def test_ride_metrics_skips_what_is_missing():
    """Constructed: absent series, or absent static loads, leave their keys out; unknown names are ignored."""
    t, series = _synthetic_run()
    for name in ("acc7", "Ft3", "u4", "vr1"):
        del series[name]
    series["v1"] = np.full(t.size, np.nan)  # not a metric input: must not be read
    m = ride_metrics(t, series, None)
    assert all(math.isfinite(v) for v in m.values())
    assert set(m) <= set(METRIC_DESCRIPTIONS)
    for key in ("wrms_roll_we", "vdv_roll_we", "rms_Ft3", "rms_u4", "power_in_u1", "load_ratio_1", "lift_off_max"):
        assert key not in m
    for key in ("wrms_heave_wk", "wrms_pitch_we", "rms_Ft4", "rms_u1", "power_in_u2", "power_in_u"):
        assert key in m
    assert m["power_in_u"] == pytest.approx(m["power_in_u2"] + m["power_in_u3"], rel=1e-12)
    assert ride_metrics(t, {}, None) == {}


def test_ride_metrics_accepts_a_structured_array_and_settle_time():
    """Constructed: a recorder-style structured array gives the same numbers as a dict;
    settle_time drops the first samples from every metric."""
    t, series = _synthetic_run(2.0)
    names = ["zr1", "acc5"]
    rec = np.zeros(t.size, dtype=[(n, float) for n in names])
    for n in names:
        rec[n] = series[n]
    assert ride_metrics(t, rec) == ride_metrics(t, {n: series[n] for n in names})
    settled = ride_metrics(t, rec, settle_time=1.0)
    assert settled["rms_zr1"] == rms(series["zr1"][1000:])


# ----------------------------------------------------------------------------- errors


def test_signal_error_is_a_value_error():
    """Design: harness errors derive from HarnessError and the built-in a caller expects."""
    assert issubclass(SignalError, ValueError) and issubclass(SignalError, HarnessError)


def test_non_uniform_time_is_rejected():
    """Constructed: one step of 2 ms in a 1 ms grid."""
    t = _grid(1.0)
    t[500:] += DT
    with pytest.raises(ValueError, match="not uniformly sampled"):
        weighted_rms(t, np.zeros(t.size), "k")
    with pytest.raises(ValueError, match="not uniformly sampled"):
        ride_metrics(t, {"z5": np.zeros(t.size)})


def test_decreasing_time_is_rejected():
    """Constructed: t runs backwards once."""
    t = np.array([0.0, 0.001, 0.0005, 0.003])
    with pytest.raises(ValueError, match="strictly increasing"):
        psd(t, np.zeros(4))


def test_length_mismatch_is_rejected():
    """Constructed: signal one sample shorter than t, or u shorter than vr."""
    t = _grid(1.0)
    with pytest.raises(ValueError, match="length mismatch: t has 1000 samples, acc has 999"):
        vdv(t, np.zeros(999))
    with pytest.raises(ValueError, match="length mismatch"):
        mean_power(np.zeros(10), np.zeros(11))
    with pytest.raises(ValueError, match="length mismatch: t has 1000 samples, zr2 has 10"):
        ride_metrics(t, {"zr2": np.zeros(10)})


def test_nan_is_rejected_and_named():
    """Constructed: a NaN sample; the message names the signal and the index."""
    x = np.zeros(100)
    x[42] = np.nan
    with pytest.raises(ValueError, match=r"x contains NaN or inf \(first at index 42"):
        rms(x)
    with pytest.raises(ValueError, match="acc contains NaN"):
        weighted(_grid(0.1), x, "e")
    with pytest.raises(ValueError, match="Ft2 contains NaN"):
        ride_metrics(_grid(0.1), {"Ft2": x}, (1.0, 1.0, 1.0, 1.0))


def test_other_bad_arguments_are_rejected():
    """Constructed: empty signal, unknown weighting, non-positive static load, too few loads."""
    with pytest.raises(ValueError, match="empty"):
        peak([])
    with pytest.raises(ValueError, match="unknown frequency weighting 'x'"):
        weighting_gain("x", 1.0)
    with pytest.raises(ValueError, match="static_load must be finite and > 0"):
        lift_off_fraction([1.0], 0.0)
    with pytest.raises(ValueError, match="one load per corner"):
        ride_metrics(_grid(0.1), {"Ft1": np.zeros(100)}, (1.0, 2.0))
    with pytest.raises(ValueError, match="settle_time"):
        weighted_rms(_grid(0.1), np.zeros(100), "k", settle_time=1.0)
