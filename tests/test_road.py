"""Tests of the road generators, ``fullcar.road``."""
import math

import numpy as np
import pytest
from scipy import signal

from fullcar.params import ParameterError
from fullcar.road import (
    ISO8608_GD0,
    ROAD_PROFILES,
    RoadProfile,
    RoadSettings,
    iso8608_psd,
)

# Octave bands inside the checked range 0.05 .. 2 cycles/m (the last one is shorter).
SPATIAL_BAND_EDGES = np.array([0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 2.0])


def one_period(settings: RoadSettings, rate: float) -> np.ndarray:
    """z01..z04 sampled at ``rate`` [Hz] over exactly one period of the stochastic track."""
    samples = round(settings.road_length / settings.speed * rate)
    return RoadProfile(settings).elevations_at(np.arange(samples) / rate)


def band_ratios(f: np.ndarray, estimate: np.ndarray, target: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Band-averaged estimate divided by the band-averaged target, one value per band."""
    ratios = []
    for low, high in zip(edges[:-1], edges[1:]):
        band = (f >= low) & (f < high)
        assert np.count_nonzero(band) >= 4, "too few Welch bins in a band"
        ratios.append(estimate[band].mean() / target[band].mean())
    return np.array(ratios)


def test_iso8608_psd_closed_form():
    """ISO 8608 Table 1: Gd(n0 = 0.1) = 16e-6 * 4**k m^3 for classes A.. H, waviness 2."""
    assert list(ISO8608_GD0) == list("ABCDEFGH")
    for k, iso_class in enumerate("ABCDEFGH"):
        assert ISO8608_GD0[iso_class] == pytest.approx(16e-6 * 4**k, rel=1e-12)
        n = np.array([0.05, 0.1, 0.2, 1.0])
        np.testing.assert_allclose(iso8608_psd(n, iso_class), ISO8608_GD0[iso_class] * (n / 0.1) ** -2.0, rtol=1e-12)


@pytest.mark.parametrize("iso_class", ["A", "C", "E"])
def test_iso8608_spatial_psd_matches_the_standard(iso_class):
    """Source of truth: ISO 8608 Gd(n) = Gd(n0) (n/n0)^-2, estimated with scipy.signal.welch.

    One 2000 m period sampled every 0.1 m, Welch with 409.6 m Hann segments. Measured
    (seed 0): octave-band ratios within -2 % .. +6 %, slope -2.010, level at n0 +1.4 %;
    tolerances: each octave band within +-15 %, fitted slope -2 +- 0.1, level +-15 %.
    """
    settings = RoadSettings(profile="iso8608", iso_class=iso_class, speed=1.0, wheelbase=0.0)
    z = one_period(settings, rate=10.0)[:, 0]
    n, estimate = signal.welch(z, fs=10.0, nperseg=4096)
    n, estimate = n[1:], estimate[1:]

    ratios = band_ratios(n, estimate, iso8608_psd(n, iso_class), SPATIAL_BAND_EDGES)
    np.testing.assert_allclose(ratios, 1.0, atol=0.15)

    fit = (n >= 0.05) & (n <= 2.0)
    slope, intercept = np.polyfit(np.log10(n[fit]), np.log10(estimate[fit]), 1)
    assert slope == pytest.approx(-2.0, abs=0.1)
    assert 10 ** (intercept + slope * math.log10(0.1)) == pytest.approx(ISO8608_GD0[iso_class], rel=0.15)


def test_iso8608_temporal_psd_at_speed():
    """Source of truth: a spatial PSD Gd(n) seen at speed v is G_t(f) = Gd(f/v) / v [m^2/Hz].

    Class C at 10 m/s sampled at 100 Hz; bands v * (octave bands of 0.05..2 cycles/m) within +-15 %.
    """
    speed = 10.0
    z = one_period(RoadSettings(profile="iso8608", iso_class="C", speed=speed), rate=100.0)[:, 0]
    f, estimate = signal.welch(z, fs=100.0, nperseg=4096)
    f, estimate = f[1:], estimate[1:]
    target = iso8608_psd(f / speed, "C") / speed
    np.testing.assert_allclose(band_ratios(f, estimate, target, speed * SPATIAL_BAND_EDGES), 1.0, atol=0.15)


def test_iso8608_band_limits():
    """Source of truth: the settings' band: outside [n_min, n_max] the track carries no power."""
    settings = RoadSettings(profile="iso8608", speed=1.0, wheelbase=0.0, n_min=0.1, n_max=1.0)
    z = one_period(settings, rate=10.0)[:, 0]
    power = np.abs(np.fft.rfft(z)) ** 2
    n = np.fft.rfftfreq(z.size, d=0.1)
    inside = (n >= 0.1) & (n <= 1.0)
    assert power[~inside].max() < 1e-20 * power[inside].max()


def test_white_noise_rms_and_flat_psd():
    """Source of truth: the definition of band-limited white noise (rms 0.01 m, 20 Hz at 20 m/s).

    The random-phase synthesis fixes every bin's amplitude, so over one period the RMS is the
    setting up to rounding (Parseval; measured 5e-15 relative). Welch (fs 200 Hz, 10.24 s
    segments): the PSD in 2 Hz bands from 0.5 to 18.5 Hz within +-10 % of rms^2/bandwidth
    (measured within 4 %); above 21 Hz below 1e-5 of it (measured 3e-8, Hann leakage);
    the PSD integrates to rms^2 within 3 % (measured 0.2 %).
    """
    rms, bandwidth = 0.01, 20.0
    z = one_period(RoadSettings(profile="white_noise", white_noise_rms=rms, white_noise_bandwidth=bandwidth), 200.0)
    np.testing.assert_allclose(np.sqrt(np.mean(z**2, axis=0)), rms, rtol=1e-9)

    f, estimate = signal.welch(z[:, 0], fs=200.0, nperseg=2048)
    level = rms**2 / bandwidth
    ratios = band_ratios(f, estimate, np.full_like(f, level), np.arange(0.5, 19.0, 2.0))
    np.testing.assert_allclose(ratios, 1.0, atol=0.10)
    assert estimate[f >= 21.0].max() < 1e-5 * level
    assert np.trapezoid(estimate, f) == pytest.approx(rms**2, rel=0.03)


@pytest.mark.parametrize("profile", ["white_noise", "iso8608", "sine", "bump"])
def test_rear_wheels_see_the_front_track_delayed(profile):
    """Source of truth: DESIGN.md, z03(t) = z01(t - wheelbase/speed), z04(t) = z02(t - wheelbase/speed).

    Both sides evaluate the same road position, so they agree to rounding (atol 1e-12 m),
    on a grid-aligned time grid and at arbitrary times, including x < 0 for the rear.
    """
    settings = RoadSettings(profile=profile, speed=20.0, wheelbase=2.8, coherence=0.3, bump_position=1.0)
    road = RoadProfile(settings)
    delay = settings.wheelbase / settings.speed
    rng = np.random.default_rng(1)
    for times in (np.arange(0, 4000) * 0.005, rng.uniform(0.0, 120.0, 4000)):
        now, before = road.elevations_at(times), road.elevations_at(times - delay)
        np.testing.assert_allclose(now[:, 2:], before[:, :2], rtol=0, atol=1e-12)


@pytest.mark.parametrize("coherence", [0.0, 0.5, 1.0])
def test_left_right_coherence(coherence):
    """Source of truth: right = c*left + sqrt(1-c^2)*independent has correlation coefficient c.

    White noise of 2000 independent bins: the sample correlation of two independent tracks
    has a standard deviation ~1/sqrt(2*2000) = 0.016, hence the tolerance 0.05 (3 sigma);
    c = 1 gives identical tracks; the right track keeps the RMS within 3 %.
    Measured (seed 3): r = 0.003, 0.502, 1.0; right RMS within 0.2 %.
    """
    z = one_period(RoadSettings(profile="white_noise", coherence=coherence, seed=3), rate=200.0)
    assert np.corrcoef(z[:, 0], z[:, 1])[0, 1] == pytest.approx(coherence, abs=0.05)
    assert np.sqrt(np.mean(z[:, 1] ** 2)) == pytest.approx(0.01, rel=0.03)
    if coherence == 1.0:
        assert np.array_equal(z[:, 0], z[:, 1])


def test_left_track_does_not_depend_on_coherence():
    """Source of truth: the documented synthesis (both phase sets always drawn, left first)."""
    times = np.linspace(0.0, 50.0, 501)
    tracks = [RoadProfile(RoadSettings(profile="iso8608", coherence=c)).elevations_at(times) for c in (0.0, 0.7)]
    assert np.array_equal(tracks[0][:, [0, 2]], tracks[1][:, [0, 2]])


def test_bump_closed_form():
    """Source of truth: z = h (1 - cos(2 pi d / L)) / 2 for 0 <= d <= L, 0 elsewhere.

    speed 10 m/s, start 10 m, length 1 m, wheelbase 2 m: front over the bump for t in
    [1.0, 1.1] s, peak h at 1.05 s, h/2 at a quarter length; rear 0.2 s later.
    """
    h = 0.05
    road = RoadProfile(RoadSettings(profile="bump", bump_height=h, speed=10.0, wheelbase=2.0))
    cases = {0.0: 0.0, 0.99: 0.0, 1.0: 0.0, 1.025: h / 2, 1.05: h, 1.075: h / 2, 1.1: 0.0, 1.11: 0.0, 1e4: 0.0}
    for t, front in cases.items():
        np.testing.assert_allclose(road.elevations(t), [front, front, 0.0, 0.0] if t < 1.2 else 0.0, atol=1e-12)
        np.testing.assert_allclose(road.elevations(t + 0.2)[2:], [front, front], atol=1e-12)
    times = np.linspace(-1.0, 3.0, 4001)
    z = road.elevations_at(times)
    assert z.max() == pytest.approx(h, abs=1e-12)
    assert np.all(z[(times < 1.0) | ((times > 1.1) & (times < 1.2)) | (times > 1.3)] == 0.0)


def test_pothole_on_one_side():
    """Source of truth: the settings: negative height is a pothole, bump_sides selects the track."""
    road = RoadProfile(RoadSettings(profile="bump", bump_height=-0.03, bump_sides="left", speed=10.0, wheelbase=2.0))
    z = road.elevations_at(np.linspace(0.0, 2.0, 2001))
    assert z[:, 0].min() == pytest.approx(-0.03, abs=1e-12)
    assert z[:, 2].min() == pytest.approx(-0.03, abs=1e-12)
    assert np.all(z[:, [1, 3]] == 0.0)


def test_sine_closed_form():
    """Source of truth: z = A sin(2 pi f t (+ phase on the right)), rear delayed by wheelbase/speed."""
    a, f, phase, speed, wheelbase = 0.02, 2.0, math.pi / 3, 15.0, 2.8
    settings = RoadSettings(
        profile="sine", sine_amplitude=a, sine_frequency=f, sine_phase_right=phase, speed=speed, wheelbase=wheelbase
    )
    times = np.linspace(-1.0, 5.0, 601)
    w, delayed = 2 * np.pi * f * times, 2 * np.pi * f * (times - wheelbase / speed)
    expected = a * np.sin(np.stack([w, w + phase, delayed, delayed + phase], axis=1))
    np.testing.assert_allclose(RoadProfile(settings).elevations_at(times), expected, rtol=0, atol=1e-12)
    # the wavelength is speed / frequency
    x = np.linspace(0.0, 10.0, 11)
    road = RoadProfile(settings)
    np.testing.assert_allclose(road.elevations_at(x / speed), road.elevations_at((x + speed / f) / speed), atol=1e-12)


def test_zero_profile_is_flat():
    """Source of truth: the definition of the zero profile."""
    road = RoadProfile()
    assert np.array_equal(road.elevations(3.0), np.zeros(4))
    assert np.array_equal(road.elevations_at(np.arange(5.0)), np.zeros((5, 4)))


@pytest.mark.parametrize("profile", ROAD_PROFILES)
def test_scalar_and_vector_evaluation_agree(profile):
    """Source of truth: elevations_at is elevations applied at each time (same arithmetic)."""
    road = RoadProfile(RoadSettings(profile=profile, bump_position=0.5, coherence=0.4))
    times = np.random.default_rng(2).uniform(-10.0, 200.0, 300)
    scalar = np.array([road.elevations(np.float64(t)) for t in times])
    np.testing.assert_allclose(road.elevations_at(times), scalar, rtol=0, atol=1e-15)
    assert road.elevations(times[0]).shape == (4,)


def test_stochastic_track_is_periodic():
    """Source of truth: the documented wrap: the FFT synthesis repeats every road_length."""
    settings = RoadSettings(profile="iso8608", road_length=500.0)
    road = RoadProfile(settings)
    times = np.linspace(0.0, 30.0, 301)
    period = settings.road_length / settings.speed
    np.testing.assert_allclose(road.elevations_at(times + period), road.elevations_at(times), atol=1e-12)


@pytest.mark.parametrize("profile", ["white_noise", "iso8608"])
def test_reproducible_from_the_seed(profile):
    """Source of truth: the contract: same settings and seed -> bit-identical, other seed -> different."""
    times = np.linspace(0.0, 100.0, 1001)
    first = RoadProfile(RoadSettings(profile=profile, seed=7)).elevations_at(times)
    again = RoadProfile(RoadSettings(profile=profile, seed=7)).elevations_at(times)
    other = RoadProfile(RoadSettings(profile=profile, seed=8)).elevations_at(times)
    assert np.array_equal(first, again)
    assert not np.allclose(first, other)


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"profile": "gravel"}, "profile"),
        ({"iso_class": "Z"}, "iso_class"),
        ({"speed": 0.0}, "speed"),
        ({"speed": -5.0}, "speed"),
        ({"speed": math.nan}, "speed"),
        ({"bump_height": math.nan}, "bump_height"),
        ({"white_noise_rms": math.inf}, "white_noise_rms"),
        ({"coherence": math.nan}, "coherence"),
        ({"coherence": 1.5}, "coherence"),
        ({"coherence": -0.1}, "coherence"),
        ({"bump_length": 0.0}, "bump_length"),
        ({"bump_length": -1.0}, "bump_length"),
        ({"bump_sides": "middle"}, "bump_sides"),
        ({"wheelbase": -0.1}, "wheelbase"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
        ({"speed": "fast"}, "speed"),
        ({"n_min": 3.0}, "n_max"),
        ({"profile": "white_noise", "speed": 0.1}, "white_noise_bandwidth"),
        ({"profile": "iso8608", "spatial_step": 0.5}, "n_max"),
        ({"profile": "iso8608", "road_length": 100.005}, "road_length"),
    ],
)
def test_invalid_settings_name_the_field(changes, field):
    """Source of truth: DESIGN.md "Errors": invalid parameters are rejected naming the variable."""
    with pytest.raises(ParameterError, match=field):
        RoadSettings(**changes)


def test_invalid_class_and_time_are_rejected():
    """Source of truth: DESIGN.md "Errors": bad input is rejected, not propagated as NaN."""
    with pytest.raises(ParameterError, match="iso_class"):
        iso8608_psd(0.1, "I")
    assert issubclass(ParameterError, ValueError)
    road = RoadProfile(RoadSettings(profile="iso8608"))
    with pytest.raises(ValueError, match="finite"):
        road.elevations(math.nan)
    with pytest.raises(ValueError, match="finite"):
        road.elevations_at(np.array([0.0, math.inf]))


def test_sine_sweep_instantaneous_frequency_and_rear_delay():
    """Closed form: phase 2 pi (f0 tau + r tau^2 / 2) at tau = t for the front wheels; the rear
    wheels see the same track wheelbase/speed later; scalar and vector paths agree."""
    s = RoadSettings(profile="sine", sine_amplitude=0.01, sine_frequency=0.5, sine_sweep_rate=0.975,
                     speed=20.0, wheelbase=2.8)
    road = RoadProfile(s)
    t = np.linspace(0.2, 19.0, 777)
    z = road.elevations_at(t)
    expected = 0.01 * np.sin(2 * np.pi * (0.5 * t + 0.975 * t**2 / 2))
    np.testing.assert_allclose(z[:, 0], expected, atol=1e-12)
    delay = 2.8 / 20.0
    np.testing.assert_allclose(road.elevations_at(t + delay)[:, 2], z[:, 0], atol=1e-12)
    for ti, zi in zip(t[::50], z[::50]):
        np.testing.assert_allclose(road.elevations(float(ti)), zi, atol=1e-15)
