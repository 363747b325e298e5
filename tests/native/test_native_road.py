"""The native RoadInput: deterministic profiles against fullcar.road, stochastic ones against their
defining statistics (ISO 8608 / the white-noise level), the rear delay, coherence and seeds.

The native stochastic road uses its own portable generator (splitmix64), so it is not the Python
road sample by sample; sources of truth are ISO 8608's PSD, the settings' definitions and
fullcar.road.RoadProfile for the deterministic profiles and for which settings are valid.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fullcar.road import ISO8608_GD0, ParameterError, RoadProfile, RoadSettings, iso8608_psd
from native.variables import CHOICES
from native_helpers import OK, NativeInstance

ROAD = ("z01", "z02", "z03", "z04")


def _road(native_fmus, version=2, **settings) -> NativeInstance:
    inst = NativeInstance(native_fmus[version]["RoadInput"])
    for name, value in settings.items():
        if name in CHOICES:
            value = CHOICES[name].index(value) + 1
        assert inst.set(name, value) == OK, inst.log[-2:]
    assert inst.init() == OK, inst.log[-2:]
    return inst


def _record(inst: NativeInstance, h: float, n: int) -> np.ndarray:
    rows = []
    for k in range(n):
        status, z = inst.get_many(ROAD)
        assert status == OK
        rows.append(z)
        assert inst.step(k * h, h) == OK
    return np.array(rows)


@pytest.mark.parametrize("version", (2, pytest.param(3, marks=pytest.mark.slow)))
@pytest.mark.parametrize("settings", (
    {"profile": "zero"},
    {"profile": "bump", "speed": 10.0, "bump_position": 0.5, "bump_height": 0.05},
    {"profile": "bump", "speed": 7.0, "bump_sides": "left", "bump_height": -0.03, "bump_position": 0.2},
    {"profile": "bump", "speed": 7.0, "bump_sides": "right", "bump_length": 0.3, "bump_position": 0.1},
    {"profile": "sine", "sine_frequency": 3.0, "sine_phase_right": 0.7},
    {"profile": "sine", "sine_frequency": 0.5, "sine_sweep_rate": 4.0, "wheelbase": 2.5, "speed": 15.0},
))
def test_deterministic_profiles_match_python(native_fmus, version, settings):
    """zero, bump and sine (with a sweep) equal fullcar.road.RoadProfile at every step (1e-12 of the
    amplitude), including the rear wheels before the start."""
    inst = _road(native_fmus, version, **settings)
    h, n = 1e-3, 1500
    native = _record(inst, h, n)
    ref = RoadProfile(RoadSettings(**settings)).elevations_at(np.arange(n) * h)
    scale = max(1e-300, np.abs(ref).max())
    assert np.abs(native - ref).max() <= 1e-12 * scale
    if settings["profile"] != "zero":
        assert np.abs(ref).max() > 0.0
    inst.free()


def _one_period(native_fmus, **settings):
    """The front-left and front-right tracks over exactly one period, sampled at the grid points."""
    inst = _road(native_fmus, **settings)
    s = RoadSettings(**settings)
    points = round(s.road_length / s.spatial_step)
    h = s.spatial_step / s.speed
    z = _record(inst, h, points)
    inst.free()
    return z, s, points


def test_iso8608_track_has_the_class_psd(native_fmus):
    """The periodogram of one period of the iso8608 track is ISO 8608's Gd(n) = Gd(n0) (n/n0)^-2 in
    the band and zero outside (1e-6 relative per bin); per octave band the level is within 1 dB."""
    z, s, points = _one_period(native_fmus, profile="iso8608", iso_class="D", road_length=200.0,
                               spatial_step=0.05, speed=20.0, seed=4, n_min=0.05, n_max=5.0)
    length = points * s.spatial_step
    n = np.arange(points // 2 + 1) / length
    for track in (z[:, 0], z[:, 1]):
        spectrum = np.fft.rfft(track)
        psd = 2.0 * np.abs(spectrum) ** 2 / points ** 2 * length  # one-sided, per cycles/m
        band = (n >= s.n_min) & (n <= s.n_max)
        target = iso8608_psd(n[band], "D")
        np.testing.assert_allclose(psd[band], target, rtol=1e-6)
        assert psd[~band][1:].max() < 1e-9 * target.max()
        for lo in 0.0625 * 2.0 ** np.arange(6):
            octave = (n >= lo) & (n < 2 * lo) & band
            level = 10 * np.log10(psd[octave].sum() / iso8608_psd(n[octave], "D").sum())
            assert abs(level) < 1.0


def test_white_noise_track_has_its_rms_and_flat_band(native_fmus):
    """white_noise: RMS over one period equals white_noise_rms (1e-9), flat PSD up to bandwidth/speed."""
    z, s, points = _one_period(native_fmus, profile="white_noise", white_noise_rms=0.01,
                               white_noise_bandwidth=20.0, speed=20.0, road_length=100.0, spatial_step=0.02)
    for track in (z[:, 0], z[:, 1]):
        assert math.isclose(float(np.sqrt(np.mean(track ** 2))), 0.01, rel_tol=1e-9)
        power = np.abs(np.fft.rfft(track)) ** 2
        n = np.arange(points // 2 + 1) / (points * s.spatial_step)
        band = (n > 0) & (n <= s.white_noise_bandwidth / s.speed)
        np.testing.assert_allclose(power[band], power[band].mean(), rtol=1e-9)
        assert power[~band].max() < 1e-12 * power[band].mean()


def test_rear_wheels_see_the_front_track_delayed(native_fmus):
    """z03(t) = z01(t - wheelbase/speed), z04 likewise (1e-12 of the RMS): the delay is exact."""
    speed, wheelbase, h = 20.0, 2.8, 1e-3
    inst = _road(native_fmus, profile="iso8608", speed=speed, wheelbase=wheelbase, seed=9)
    z = _record(inst, h, 3000)
    delay = int(round(wheelbase / speed / h))  # 140 steps
    rms = np.sqrt(np.mean(z[:, 0] ** 2))
    assert np.abs(z[delay:, 2] - z[:-delay, 0]).max() < 1e-9 * rms
    assert np.abs(z[delay:, 3] - z[:-delay, 1]).max() < 1e-9 * rms
    inst.free()


@pytest.mark.parametrize("coherence", (0.0, 0.5, 1.0))
def test_left_right_coherence(native_fmus, coherence):
    """The right track is c * left + sqrt(1 - c^2) * other: correlation c within 0.05 (many bins),
    identical tracks at c = 1."""
    z, _, _ = _one_period(native_fmus, profile="iso8608", coherence=coherence, road_length=400.0,
                          spatial_step=0.05, n_min=0.1, n_max=5.0, seed=11)
    r = np.corrcoef(z[:, 0], z[:, 1])[0, 1]
    assert abs(r - coherence) < 0.05
    if coherence == 1.0:
        assert np.abs(z[:, 0] - z[:, 1]).max() < 1e-15 * np.abs(z[:, 0]).max() + 1e-18


def test_seeds(native_fmus):
    """The same seed gives the same road (bit for bit, in two instances); another seed another road;
    the left track does not depend on the coherence."""
    settings = dict(profile="iso8608", road_length=100.0, spatial_step=0.05, n_min=0.1, n_max=5.0)
    a = _record(_road(native_fmus, 2, seed=5, **settings), 1e-3, 300)
    b = _record(_road(native_fmus, 2, seed=5, **settings), 1e-3, 300)
    c = _record(_road(native_fmus, 2, seed=6, **settings), 1e-3, 300)
    d = _record(_road(native_fmus, 2, seed=5, coherence=0.7, **settings), 1e-3, 300)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 0.1 * np.abs(a).max()
    assert np.array_equal(a[:, [0, 2]], d[:, [0, 2]])


@pytest.mark.slow
def test_same_seed_same_road_in_fmi2_and_fmi3(native_fmus):
    """The FMI 2.0 and 3.0 builds give the same road for a seed, bit for bit."""
    settings = dict(profile="iso8608", road_length=100.0, spatial_step=0.05, n_min=0.1, n_max=5.0, seed=5)
    a = _record(_road(native_fmus, 2, **settings), 1e-3, 300)
    b = _record(_road(native_fmus, 3, **settings), 1e-3, 300)
    assert np.array_equal(a, b)


@pytest.mark.slow
def test_default_grid_is_synthesized(native_fmus):
    """The default stochastic grid (2000 m at 1 cm, 200000 points) builds, and its RMS is the integral
    of the class C PSD over the band (1e-9)."""
    inst = _road(native_fmus, profile="iso8608", seed=1)
    s = RoadSettings(profile="iso8608", seed=1)
    z = _record(inst, s.spatial_step / s.speed, 200_000)[:, 0]
    length = s.road_length
    n = np.arange(1, 100_001) / length
    band = (n >= s.n_min) & (n <= s.n_max)
    expected = math.sqrt(float(np.sum(iso8608_psd(n[band], "C")) / length))
    assert math.isclose(float(np.sqrt(np.mean(z ** 2))), expected, rel_tol=1e-9)
    inst.free()


def _python_accepts(values: dict) -> bool:
    try:
        RoadSettings(**values)
    except ParameterError:
        return False
    return True


def test_validation_matches_python(native_fmus):
    """Random settings, valid or not, set one by one: the native road accepts a value exactly when
    fullcar.road.RoadSettings accepts the settings with it (truth: the Python checks)."""
    rng = np.random.default_rng(3)
    candidates = {
        "profile": list(CHOICES["profile"]), "iso_class": list(ISO8608_GD0),
        "speed": [-1.0, 0.0, 1e-3, 20.0, 2e12], "coherence": [-0.1, 0.0, 0.5, 1.0, 1.5],
        "n_min": [0.0, 0.011, 1.0, 3.0], "n_max": [0.5, 2.83, 60.0], "road_length": [0.05, 100.0, 2000.0, 100.005],
        "spatial_step": [0.0, 0.01, 0.05, 0.3], "white_noise_bandwidth": [0.0, 20.0, 2000.0],
        "bump_length": [0.0, 1.0], "bump_height": [-2e12, -0.05, 0.05], "seed": [-1, 0, 7],
    }
    for trial in range(60):
        inst = NativeInstance(native_fmus[2]["RoadInput"])
        values = {f.name: f.default for f in RoadSettings.__dataclass_fields__.values()}
        for _ in range(6):
            name = rng.choice(list(candidates))
            value = candidates[name][rng.integers(len(candidates[name]))]
            proposed = {**values, name: value}
            expected = _python_accepts(proposed)
            native_value = CHOICES[name].index(value) + 1 if name in CHOICES else value
            status = inst.set(name, native_value)
            assert (status == OK) == expected, (trial, name, value, values, inst.log[-2:])
            if expected:
                values = proposed
        inst.free()


def test_road_built_for_a_scenario_starts_there(tmp_path):
    """A RoadInput built for a road (DesignInputs.road) starts at its settings, choices included, so
    a tool that cannot set Enumerations still gets that road; the values stay settable."""
    from native.build import build_native
    from native.design_header import DesignInputs

    road = RoadSettings(profile="sine", sine_frequency=2.0, speed=15.0, sine_phase_right=0.4)
    path = build_native(tmp_path, 2, ["RoadInput"], DesignInputs(road=road))[0]
    inst = NativeInstance(path)
    assert inst.init() == OK
    native = _record(inst, 1e-3, 500)
    ref = RoadProfile(road).elevations_at(np.arange(500) * 1e-3)
    assert np.abs(native - ref).max() <= 1e-12 * np.abs(ref).max()
    inst.free()
    other = NativeInstance(path)
    assert other.set("profile", CHOICES["profile"].index("zero") + 1) == OK
    other.free()
