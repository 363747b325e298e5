"""Road elevations under the four tires: zero, white noise, ISO 8608, bump and sine.

Corners follow DESIGN.md: 1 front left, 2 front right, 3 rear left, 4 rear right. At time
``t`` the front axle is at distance ``x = speed * t`` along the road and the rear axle at
``x - wheelbase``, so the rear wheels see the front track delayed by ``wheelbase / speed``.

Stochastic tracks (``white_noise``, ``iso8608``) are synthesized once, on a spatial grid, by
an inverse real FFT with random phases; evaluating them costs two table look-ups per wheel.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np

from .params import ParameterError

ROAD_PROFILES: tuple[str, ...] = ("zero", "white_noise", "iso8608", "bump", "sine")
BUMP_SIDES: tuple[str, ...] = ("both", "left", "right")

ISO8608_N0 = 0.1  # [cycles/m] reference spatial frequency of ISO 8608
ISO8608_WAVINESS = 2.0
# Geometric mean of Gd(n0) per road class [m^3], ISO 8608 Table 1 (factor 4 between classes).
ISO8608_GD0: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}

_STOCHASTIC = ("white_noise", "iso8608")
# Two float64 tracks of this many points take 160 MB; beyond that a setting is surely a typo.
_MAX_GRID_POINTS = 10_000_000


def iso8608_psd(n: np.ndarray | float, iso_class: str) -> np.ndarray:
    """One-sided displacement PSD of an ISO 8608 road class.

    ``Gd(n) = Gd(n0) * (n / n0) ** -2`` with ``n0 = 0.1`` cycles/m and ``Gd(n0)`` the class's
    geometric mean value (:data:`ISO8608_GD0`).

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m], > 0.
    iso_class : str
        Road class, ``"A"`` .. ``"H"``.

    Returns
    -------
    numpy.ndarray
        ``Gd(n)`` [m^3, i.e. m^2 / (cycles/m)], same shape as ``n``. At a speed ``v`` the
        temporal PSD is ``Gd(f / v) / v`` [m^2/Hz].

    Examples
    --------
    >>> float(iso8608_psd(0.2, "C"))
    6.4e-05
    """
    if iso_class not in ISO8608_GD0:
        raise ParameterError(f"road setting iso_class = {iso_class!r} must be one of {', '.join(ISO8608_GD0)}")
    n = np.asarray(n, dtype=float)
    return ISO8608_GD0[iso_class] * (n / ISO8608_N0) ** -ISO8608_WAVINESS


def _finite(name: str, value: object) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"road setting {name} = {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"road setting {name} = {value!r} is not finite")
    if abs(x) > 1e12:
        # beyond this the synthesis overflows and the error would not name the setting
        raise ParameterError(f"road setting {name} = {value!r} is implausibly large (> 1e12)")
    return x


def _choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ParameterError(f"road setting {name} = {value!r} must be one of {', '.join(allowed)}")


@dataclass(frozen=True)
class RoadSettings:
    """What road to generate and how the car drives over it.

    Parameters
    ----------
    profile : str
        One of :data:`ROAD_PROFILES`.
    speed : float
        Forward speed [m/s], > 0.
    wheelbase : float
        Distance between the axles [m], >= 0; the rear track is the front one delayed by
        ``wheelbase / speed``.
    seed : int
        Seed of ``numpy.random.default_rng`` for the stochastic profiles, >= 0.
    coherence : float
        Left/right coherence ``c`` in [0, 1] of the stochastic profiles: the right track is
        ``c * left + sqrt(1 - c**2) * w`` with ``w`` a second track of the same PSD,
        independent of the left one. So the expected left/right correlation coefficient is
        ``c`` (0 independent, 1 identical), the expected PSD of the right track is the
        target, and the squared coherence function is ``c**2`` at every frequency.
        The left track does not depend on ``c``.
    iso_class : str
        ISO 8608 class ``"A"`` .. ``"H"`` (profile ``iso8608``).
    n_min, n_max : float
        Spatial band [cycles/m] of the ``iso8608`` track; the PSD is zero outside it.
    white_noise_rms : float
        RMS elevation [m] of ``white_noise``.
    white_noise_bandwidth : float
        [Hz] ``white_noise`` has a flat temporal PSD ``rms**2 / bandwidth`` from 0 to this
        frequency at ``speed`` (flat spatial PSD up to ``bandwidth / speed`` cycles/m).
    bump_height : float
        [m] peak of ``bump``; negative for a pothole.
    bump_length : float
        [m] length of ``bump``, > 0.
    bump_position : float
        [m] distance of the bump's start ahead of the front axle's start position. The shape
        is ``h * (1 - cos(2 pi d / L)) / 2`` for ``0 <= d <= L`` (``d`` measured from the
        start), 0 elsewhere, also behind the start.
    bump_sides : str
        ``"both"``, ``"left"`` (corners 1, 3) or ``"right"`` (corners 2, 4).
    sine_amplitude : float
        [m] amplitude of ``sine``, >= 0.
    sine_frequency : float
        [Hz] temporal frequency of ``sine`` at ``speed``, >= 0 (wavelength ``speed / frequency``).
    sine_phase_right : float
        [rad] phase of the right track's sine relative to the left one.
    sine_sweep_rate : float
        [Hz/s] linear frequency sweep of ``sine``: at the point the front axle passes at time
        ``tau = x / speed >= 0`` the frequency is ``sine_frequency + sine_sweep_rate * tau``
        (phase ``2 pi (f0 tau + rate tau^2 / 2)``); behind the start it is ``sine_frequency``.
        0 (the default) is a pure sine.
    road_length : float
        [m] length of a stochastic track, a whole multiple of ``spatial_step``. The FFT
        synthesis is periodic, so the road repeats with this period: beyond its end, and
        behind its start (the rear wheels at t = 0), the elevation is the periodic continuation.
    spatial_step : float
        [m] grid of the stochastic tracks; elevations between grid points are interpolated
        linearly.

    Examples
    --------
    >>> RoadSettings(profile="iso8608", iso_class="B", speed=25.0).iso_class
    'B'
    """

    profile: str = "zero"
    speed: float = 20.0
    wheelbase: float = 2.8
    seed: int = 0
    coherence: float = 0.0
    iso_class: str = "C"
    n_min: float = 0.011
    n_max: float = 2.83
    white_noise_rms: float = 0.01
    white_noise_bandwidth: float = 20.0
    bump_height: float = 0.05
    bump_length: float = 1.0
    bump_position: float = 10.0
    bump_sides: str = "both"
    sine_amplitude: float = 0.01
    sine_frequency: float = 1.0
    sine_phase_right: float = 0.0
    sine_sweep_rate: float = 0.0
    road_length: float = 2000.0
    spatial_step: float = 0.01

    def __post_init__(self) -> None:
        _choice("profile", self.profile, ROAD_PROFILES)
        _choice("iso_class", self.iso_class, tuple(ISO8608_GD0))
        _choice("bump_sides", self.bump_sides, BUMP_SIDES)
        try:
            seed = operator.index(self.seed)
        except TypeError:
            raise ParameterError(f"road setting seed = {self.seed!r} must be an integer >= 0") from None
        if isinstance(self.seed, bool) or seed < 0:
            raise ParameterError(f"road setting seed = {self.seed!r} must be an integer >= 0")
        object.__setattr__(self, "seed", int(seed))

        # (name, lower bound, bound allowed, unit)
        bounds = (
            ("speed", 0.0, False, "m/s"),
            ("wheelbase", 0.0, True, "m"),
            ("coherence", 0.0, True, "-"),
            ("n_min", 0.0, False, "cycles/m"),
            ("n_max", 0.0, False, "cycles/m"),
            ("white_noise_rms", 0.0, True, "m"),
            ("white_noise_bandwidth", 0.0, False, "Hz"),
            ("bump_height", -math.inf, True, "m"),
            ("bump_length", 0.0, False, "m"),
            ("bump_position", -math.inf, True, "m"),
            ("sine_amplitude", 0.0, True, "m"),
            ("sine_frequency", 0.0, True, "Hz"),
            ("sine_phase_right", -math.inf, True, "rad"),
            ("sine_sweep_rate", 0.0, True, "Hz/s"),
            ("road_length", 0.0, False, "m"),
            ("spatial_step", 0.0, False, "m"),
        )
        for name, low, inclusive, unit in bounds:
            x = _finite(name, getattr(self, name))
            if x < low or (x == low and not inclusive):
                raise ParameterError(f"road setting {name} = {x!r} must be {'>=' if inclusive else '>'} {low} [{unit}]")
            object.__setattr__(self, name, x)
        if self.coherence > 1.0:
            raise ParameterError(f"road setting coherence = {self.coherence!r} must be in [0, 1]")
        if self.n_max <= self.n_min:
            raise ParameterError(f"road setting n_max = {self.n_max!r} must be > n_min = {self.n_min!r} [cycles/m]")
        if self.profile in _STOCHASTIC:
            self._check_grid()

    def _check_grid(self) -> None:
        # Only the stochastic profiles use the grid, so only they are held to it.
        points = _grid_points(self)
        if abs(points * self.spatial_step - self.road_length) > 1e-9 * self.road_length or points < 2:
            raise ParameterError(
                f"road setting road_length = {self.road_length!r} must be a whole multiple (>= 2) "
                f"of spatial_step = {self.spatial_step!r} [m]"
            )
        if points > _MAX_GRID_POINTS:
            raise ParameterError(
                f"road setting road_length = {self.road_length!r} / spatial_step = {self.spatial_step!r} "
                f"gives {points} grid points, more than {_MAX_GRID_POINTS}"
            )
        nyquist = 0.5 / self.spatial_step
        if self.profile == "iso8608":
            name, top = "n_max", self.n_max
            lowest = max(1, math.ceil(self.n_min * self.road_length))
        else:
            name, top = "white_noise_bandwidth", self.white_noise_bandwidth / self.speed
            lowest = 1
        if top >= nyquist:
            raise ParameterError(
                f"road setting {name}: top spatial frequency {top!r} cycles/m must be below the grid's "
                f"Nyquist frequency 1/(2*spatial_step) = {nyquist!r} cycles/m"
            )
        if math.floor(top * self.road_length) < lowest:
            raise ParameterError(
                f"road setting road_length = {self.road_length!r} m is too short to hold a spatial "
                f"frequency in the band of {name} (resolution 1/road_length cycles/m)"
            )


def _grid_points(settings: RoadSettings) -> int:
    return round(settings.road_length / settings.spatial_step)


def _synthesize(settings: RoadSettings) -> tuple[np.ndarray, np.ndarray]:
    """Left and right tracks on the grid (one period each) of a stochastic profile."""
    points = _grid_points(settings)
    length = points * settings.spatial_step
    n = np.arange(points // 2 + 1) / length  # rfft bins [cycles/m]
    if settings.profile == "iso8608":
        band = (n >= settings.n_min) & (n <= settings.n_max)
        psd = np.zeros_like(n)
        psd[band] = iso8608_psd(n[band], settings.iso_class)
    else:
        band = (n > 0.0) & (n <= settings.white_noise_bandwidth / settings.speed)
        # Level rms^2/n_max up to the rounding of the band to whole bins; this exact form
        # makes the RMS over one period equal white_noise_rms.
        psd = np.where(band, settings.white_noise_rms**2 * length / np.count_nonzero(band), 0.0)

    # Both phase sets are always drawn, in this order, so a track depends only on the
    # settings and the seed, and the left track not even on the coherence.
    rng = np.random.default_rng(settings.seed)
    phase_left = rng.uniform(0.0, 2.0 * np.pi, n.size)
    phase_other = rng.uniform(0.0, 2.0 * np.pi, n.size)

    # Bin k carries variance psd_k / length, i.e. a cosine of amplitude A_k = sqrt(2 psd_k / length);
    # irfft divides by N and folds bin k with bin -k, hence |X_k| = N A_k / 2.
    magnitude = points * np.sqrt(2.0 * psd / length) / 2.0
    left = np.fft.irfft(magnitude * np.exp(1j * phase_left), points)
    other = np.fft.irfft(magnitude * np.exp(1j * phase_other), points)
    c = settings.coherence
    right = c * left + math.sqrt(1.0 - c * c) * other
    return left, right


class RoadProfile:
    """Elevations ``z01..z04`` of the road under the four tires as functions of time.

    Parameters
    ----------
    settings : RoadSettings, optional
        The road; default ``RoadSettings()`` (flat).

    Notes
    -----
    Stochastic tracks are periodic with period ``road_length``, so the rear wheels at
    ``x - wheelbase < 0`` stand on the end of the track, which joins its start smoothly.
    The bump is zero everywhere outside ``[bump_position, bump_position + bump_length]``,
    the sine continues to ``x < 0``.

    Examples
    --------
    >>> road = RoadProfile(RoadSettings(profile="bump", speed=10.0, wheelbase=2.0))
    >>> road.elevations(1.05).round(3).tolist()   # front axle over the bump's centre
    [0.05, 0.05, 0.0, 0.0]
    >>> road.elevations_at(np.array([1.05, 1.25])).shape
    (2, 4)
    """

    def __init__(self, settings: RoadSettings | None = None):
        self.settings = s = RoadSettings() if settings is None else settings
        self._speed = s.speed
        self._wheelbase = s.wheelbase
        if s.profile in _STOCHASTIC:
            left, right = _synthesize(s)
            # One extra point repeating the first, so interpolation never needs a second modulo.
            self._tracks = np.stack([np.append(left, left[0]), np.append(right, right[0])])
            self._tracks.setflags(write=False)
            self._points = left.size
            self._step = s.spatial_step
            # memoryview indexing yields Python floats, several times cheaper than numpy scalars.
            self._left = memoryview(self._tracks[0])
            self._right = memoryview(self._tracks[1])
            self._scalar, self._vector = self._grid_scalar, self._grid_vector
        elif s.profile == "bump":
            self._left_gain = 0.0 if s.bump_sides == "right" else 1.0
            self._right_gain = 0.0 if s.bump_sides == "left" else 1.0
            self._scalar, self._vector = self._bump_scalar, self._bump_vector
        elif s.profile == "sine":
            self._wavenumber = 2.0 * math.pi * s.sine_frequency / s.speed  # [rad/m]
            self._scalar, self._vector = self._sine_scalar, self._sine_vector
        else:
            self._scalar, self._vector = self._zero_scalar, self._zero_vector

    def elevations(self, t: float) -> np.ndarray:
        """Road elevations under the four tires at one time.

        Parameters
        ----------
        t : float
            Time [s]; the front axle is at ``speed * t``.

        Returns
        -------
        numpy.ndarray
            ``[z01, z02, z03, z04]`` [m], shape (4,).
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f"road time t = {t!r} is not finite")
        x = self._speed * t
        return np.array(self._scalar(x, x - self._wheelbase))

    def elevations_at(self, times: np.ndarray) -> np.ndarray:
        """Road elevations under the four tires at many times.

        Parameters
        ----------
        times : array_like
            Times [s], one-dimensional.

        Returns
        -------
        numpy.ndarray
            Shape ``(len(times), 4)``; column ``i`` is ``z0{i+1}`` [m].
        """
        times = np.asarray(times, dtype=float)
        if times.ndim != 1:
            raise ValueError(f"road times must be one-dimensional, got shape {times.shape}")
        if not np.all(np.isfinite(times)):
            raise ValueError("road times contain a non-finite value")
        x = self._speed * times
        return self._vector(x, x - self._wheelbase)

    # Each evaluator gets the front and rear axle positions and returns z01..z04.

    def _zero_scalar(self, xf: float, xr: float) -> tuple[float, ...]:
        return (0.0, 0.0, 0.0, 0.0)

    def _zero_vector(self, xf: np.ndarray, xr: np.ndarray) -> np.ndarray:
        return np.zeros((xf.size, 4))

    def _grid_scalar(self, xf: float, xr: float) -> tuple[float, ...]:
        left, right, points, step = self._left, self._right, self._points, self._step
        u = xf / step
        i = math.floor(u)
        f = u - i
        i %= points
        uf = xr / step
        j = math.floor(uf)
        g = uf - j
        j %= points
        return (
            left[i] + f * (left[i + 1] - left[i]),
            right[i] + f * (right[i + 1] - right[i]),
            left[j] + g * (left[j + 1] - left[j]),
            right[j] + g * (right[j + 1] - right[j]),
        )

    def _grid_vector(self, xf: np.ndarray, xr: np.ndarray) -> np.ndarray:
        # The same operations in the same order as _grid_scalar, so both give identical values.
        u = np.stack([xf, xr]) / self._step
        i = np.floor(u)
        f = u - i
        i = i.astype(np.int64) % self._points
        out = np.empty((xf.size, 4))
        for col, (track, axle) in enumerate(((0, 0), (1, 0), (0, 1), (1, 1))):
            z = self._tracks[track]
            k = i[axle]
            out[:, col] = z[k] + f[axle] * (z[k + 1] - z[k])
        return out

    def _bump_scalar(self, xf: float, xr: float) -> tuple[float, ...]:
        s = self.settings
        front = rear = 0.0
        d = xf - s.bump_position
        if 0.0 <= d <= s.bump_length:
            front = 0.5 * s.bump_height * (1.0 - math.cos(2.0 * math.pi * d / s.bump_length))
        d = xr - s.bump_position
        if 0.0 <= d <= s.bump_length:
            rear = 0.5 * s.bump_height * (1.0 - math.cos(2.0 * math.pi * d / s.bump_length))
        return (self._left_gain * front, self._right_gain * front, self._left_gain * rear, self._right_gain * rear)

    def _bump_vector(self, xf: np.ndarray, xr: np.ndarray) -> np.ndarray:
        s = self.settings
        d = np.stack([xf, xr], axis=1) - s.bump_position
        z = np.where(
            (d >= 0.0) & (d <= s.bump_length),
            0.5 * s.bump_height * (1.0 - np.cos(2.0 * np.pi * d / s.bump_length)),
            0.0,
        )
        return z[:, [0, 0, 1, 1]] * np.array([self._left_gain, self._right_gain] * 2)

    def _sine_phase(self, x: float) -> float:
        # the sweep term needs the distance as time along the track, and only ahead of the start
        tau = max(x, 0.0) / self._speed
        return self._wavenumber * x + math.pi * self.settings.sine_sweep_rate * tau * tau

    def _sine_scalar(self, xf: float, xr: float) -> tuple[float, ...]:
        a, phi = self.settings.sine_amplitude, self.settings.sine_phase_right
        pf, pr = self._sine_phase(xf), self._sine_phase(xr)
        return (a * math.sin(pf), a * math.sin(pf + phi), a * math.sin(pr), a * math.sin(pr + phi))

    def _sine_vector(self, xf: np.ndarray, xr: np.ndarray) -> np.ndarray:
        a, k, phi = self.settings.sine_amplitude, self._wavenumber, self.settings.sine_phase_right
        rate = math.pi * self.settings.sine_sweep_rate / self._speed**2
        pf = k * xf + rate * np.maximum(xf, 0.0) ** 2
        pr = k * xr + rate * np.maximum(xr, 0.0) ** 2
        phase = np.stack([pf, pf + phi, pr, pr + phi], axis=1)
        return a * np.sin(phase)
