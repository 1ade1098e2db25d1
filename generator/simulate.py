"""Exact, fast simulation of the linear vehicle on road inputs.

Drives: exact in the frequency domain
-------------------------------------
The road generator (:mod:`generator.road`) makes every tyre's profile as a sum of
cosines at the harmonics ``f_k = k / T`` of the drive length ``T``, below the
Nyquist frequency: a periodic multisine. The steady-state response of the car
to a cosine is given by its continuous transfer function
``H(j w) = C (j w I - A)^-1 B + D + j w D_vel`` (:func:`transfer_function`), so
the response to the whole road at the sample instants is the inverse FFT of
``Y(f_k) = H(j 2 pi f_k) Z(f_k)``, with ``Z`` the road spectra that the road
generator makes anyway. Nothing is discretised: there is no hold assumption
between samples and no Euler or Runge-Kutta error, and the rear wheels' delay
of wheelbase / speed is an exact phase shift. The car starts in the periodic
steady state of its road, so the record is statistically stationary from its
first sample, with no transient to discard. The cost is one small matrix product
and one inverse FFT per channel and drive.

Sampled inputs (a measured profile, a kerb, a drive of changing speed) are
simulated exactly under a first-order hold by :func:`generator.hold.run`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from features.errors import IdentificationError
from features.preprocess import BodyGeometry
from generator.driven import driven_outputs
from generator.model import state_space, transfer_function
from generator.nonlinear import DamperSpec, correction
from generator.params import ParameterError, VehicleParams
from generator.road import RoadSpec, draw_phasors, road_profiles, track_weights, unit_phasors

MAX_NOISE = 10.0
"""Largest sensor noise (-, a fraction of each channel's RMS): beyond ten times the
signal a record holds nothing to identify (and at 1e308 it would overflow to NaN)."""


@dataclass(frozen=True)
class SensorSpec:
    """Accelerometers on the four body corners.

    Parameters
    ----------
    fs_hz : float
        Sample rate (Hz).
    noise : float
        Additive white noise, standard deviation as a fraction of each channel's
        RMS (-), at most :data:`MAX_NOISE`: 0.01 is the "1 % sensor noise" of the
        accuracy targets.
    gain : 4-tuple of float
        Per-channel gain (-), 1 for a perfectly calibrated sensor.
    highpass_hz : float
        Corner of the sensors' AC coupling, a first-order high-pass ``H(f) = j f /
        f_c / (1 + j f / f_c)`` (Hz); 0 (the default) makes them flat down to DC.
        Piezoelectric accelerometers like the paper's roll off near 0.5 Hz
        (``shared/reference/facts.md``), next to the body modes.
    noise_mps2 : float
        Additive white noise of fixed level, standard deviation (m/s^2), on top
        of ``noise``: a sensor's own noise floor does not scale with the road.
    drift_mps2 : float
        1/f (flicker) drift of the conditioning electronics, its RMS over the
        record's band from ``1 / T`` to the Nyquist frequency (m/s^2): equal
        power per octave, so most of it sits at the lowest frequencies.
    lsb_mps2 : float
        ADC resolution, one least-significant bit (m/s^2); 0: not quantised.
        A 16-bit converter over +-20 g has an LSB of 6e-3 m/s^2.
    full_scale_mps2 : float
        The sensor's range: readings clip at +- this (m/s^2); infinite: never.
    dx_m, dy_m : 4-tuple of float
        Where the sensors sit, fl, fr, rl, rr: forward of and inboard of their
        wheel centre (m); zero (the default) puts them on the corners above the
        wheels, where the paper has them.

    Noise, drift, clipping and quantisation are applied in that order, after
    the gain and the AC coupling. With all four at their defaults a drive is bit
    for bit what it was before they existed.
    """

    fs_hz: float = 200.0
    noise: float = 0.0
    gain: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    highpass_hz: float = 0.0
    noise_mps2: float = 0.0
    drift_mps2: float = 0.0
    lsb_mps2: float = 0.0
    full_scale_mps2: float = float("inf")
    dx_m: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    dy_m: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.fs_hz) and self.fs_hz > 0):
            raise ParameterError(f"fs_hz must be positive, got {self.fs_hz}")
        if not (np.isfinite(self.noise) and 0 <= self.noise <= MAX_NOISE):
            raise ParameterError(
                f"noise must lie in [0, {MAX_NOISE:g}] (a fraction of each channel's RMS), "
                f"got {self.noise}"
            )
        if len(self.gain) != 4 or not all(np.isfinite(g) and g > 0 for g in self.gain):
            raise ParameterError(f"gain needs 4 positive values, got {self.gain}")
        if not (np.isfinite(self.highpass_hz) and 0 <= self.highpass_hz < self.fs_hz / 2):
            raise ParameterError(
                f"highpass_hz must lie in [0, fs_hz / 2) (0: sensors flat to DC), got "
                f"{self.highpass_hz} at fs_hz {self.fs_hz}"
            )
        for name in ("noise_mps2", "drift_mps2", "lsb_mps2"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ParameterError(f"{name} must be finite and >= 0 (m/s^2), got {value}")
        for name in ("dx_m", "dy_m"):
            value = getattr(self, name)
            if len(value) != 4 or not all(np.isfinite(v) for v in value):
                raise ParameterError(f"{name} needs 4 finite offsets (m), got {value}")
        if not self.full_scale_mps2 > max(self.lsb_mps2, 0.0):  # NaN fails too
            raise ParameterError(
                f"full_scale_mps2 must exceed lsb_mps2 ({self.lsb_mps2:g} m/s^2), got "
                f"{self.full_scale_mps2}"
            )

    def placement(self, params: VehicleParams) -> np.ndarray | None:
        """``T`` (4 x 4): the sensors' accelerations from the corners'; None on the corners.

        The body is rigid: the inverse of the map that reads sensors as corners
        (:meth:`features.preprocess.BodyGeometry.sensor_to_corners`).
        """
        if not any(self.dx_m) and not any(self.dy_m):
            return None
        try:
            geometry = dataclasses.replace(
                BodyGeometry.of(params), sensor_dx_m=self.dx_m, sensor_dy_m=self.dy_m
            )
        except IdentificationError as exc:
            raise ParameterError(str(exc)) from None
        return np.linalg.inv(geometry.sensor_to_corners())

    def add_spectra(self, rng: np.random.Generator, measured: np.ndarray, n: int) -> None:
        """Add the relative and absolute noise and the drift to real-FFT spectra, in place.

        ``measured`` has shape (drives, 4, n // 2 + 1), ``irfft`` scaling. Each
        part draws its phases only when it is switched on, so a sensor without it
        leaves the random stream of everything after it unchanged.
        """
        if self.noise > 0:
            measured += _noise_spectra(rng, measured, self.noise, n)
        if self.noise_mps2 > 0:
            measured += _coloured_spectra(rng, measured.shape, n, self.noise_mps2, 0.0)
        if self.drift_mps2 > 0:
            measured += _coloured_spectra(rng, measured.shape, n, self.drift_mps2, -0.5)

    def digitise(self, acc: np.ndarray) -> np.ndarray:
        """Clip at the full scale, then round to the ADC's steps (m/s^2), in place."""
        if np.isfinite(self.full_scale_mps2):
            np.clip(acc, -self.full_scale_mps2, self.full_scale_mps2, out=acc)
        if self.lsb_mps2 > 0:
            acc /= self.lsb_mps2
            np.rint(acc, out=acc)
            acc *= self.lsb_mps2
        return acc

    def response(self, f_hz: np.ndarray) -> np.ndarray:
        """Complex frequency response of the four sensors (-): gain times AC coupling.

        Parameters
        ----------
        f_hz : ndarray, shape (k,)
            Frequencies (Hz).

        Returns
        -------
        ndarray, shape (4, k), complex
            Measured over true acceleration, per channel fl, fr, rl, rr.
        """
        f = np.asarray(f_hz, dtype=float)
        coupling = np.ones(f.shape, complex)
        if self.highpass_hz > 0:
            jf = 1j * f / self.highpass_hz
            coupling = jf / (1.0 + jf)
        return np.asarray(self.gain, dtype=float)[:, None] * coupling[None, :]


@dataclass(frozen=True)
class Drive:
    """A simulated drive.

    Attributes
    ----------
    acc : ndarray, shape (n, 4)
        Measured body-corner vertical accelerations (m/s^2), fl, fr, rl, rr,
        sensor response (gain, AC coupling) and noise included.
    fs_hz : float
        Sample rate (Hz).
    outputs : dict of str to ndarray (n, 4)
        Noise-free model outputs asked for, by name (``body_acc`` m/s^2,
        ``wheel_acc`` m/s^2, ``susp_defl`` m).
    road_m : ndarray, shape (n, 4) or None
        Road height under each tyre (m), when asked for (``keep_road``).
    """

    acc: np.ndarray
    fs_hz: float
    outputs: dict[str, np.ndarray] = field(repr=False)
    road_m: np.ndarray | None = field(default=None, repr=False)

    @property
    def time_s(self) -> np.ndarray:
        """Sample times from 0 (s)."""
        return np.arange(self.acc.shape[0]) / self.fs_hz


_CHUNK = 32  # drives per vectorised block: bounds memory at 60 s / 200 Hz to ~30 MB
# Drives integrated together: below a few hundred, numpy's cost per call sets the
# time-domain path's speed; 512 take ~1.2 GB of road at 60 s / 200 Hz (2.4 GB with lift-off).
_NONLINEAR_CHUNK = 512
_DRIVEN_CHUNK = 8  # drives of changing speed together: ~40 MB of road splines each

MAX_DRIVE_SAMPLES = 2**21
"""Most samples per drive (about 2.9 h at 200 Hz; its transfer function over the
2**20 frequency bins alone takes 270 MB)."""


def _noise_spectra(
    rng: np.random.Generator, spectra: np.ndarray, noise: float, n: int
) -> np.ndarray:
    """Real-FFT spectra of white sensor noise, std ``noise`` x each channel's RMS.

    The noise is a random-phase multisine: every bin between DC and Nyquist has
    the flat white-noise amplitude and a uniformly random phase (drawn in single
    precision, like the road's), so its samples are Gaussian by the central limit
    theorem and its periodogram is exactly flat. This is 5x cheaper than drawing
    Gaussian samples and indistinguishable for identification.
    """
    # Parseval for a zero-mean real signal: rms^2 = 2 sum |Y_k|^2 / n^2.
    rms = np.sqrt(2.0 * np.sum(np.abs(spectra) ** 2, axis=-1)) / n  # (chunk, channels)
    out = unit_phasors(rng, spectra.shape) * (noise * rms * np.sqrt(n))[..., None]
    out[..., 0] = 0.0
    if n % 2 == 0:
        out[..., -1] = 0.0
    return out


def _coloured_spectra(
    rng: np.random.Generator, shape: tuple[int, ...], n: int, rms: float, slope: float
) -> np.ndarray:
    """Real-FFT spectra of random-phase noise with amplitude ``f ** slope``, RMS ``rms``.

    ``slope`` 0 is white noise, -0.5 a 1/f power spectrum. The RMS is that of
    the bins from the first harmonic to below the Nyquist frequency (the DC and
    Nyquist bins stay empty), by Parseval: ``rms^2 = 2 sum |Y_k|^2 / n^2``.
    """
    k = np.arange(shape[-1], dtype=float)
    amp = np.zeros(shape[-1])
    amp[1:] = k[1:] ** slope
    if n % 2 == 0:
        amp[-1] = 0.0
    amp *= rms * n / np.sqrt(2.0 * np.sum(amp**2))
    return unit_phasors(rng, shape) * amp


def _rng(seed: int | np.random.Generator) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def simulate_drives(
    params: VehicleParams,
    n_drives: int,
    *,
    road: RoadSpec | None = None,
    sensors: SensorSpec | None = None,
    dampers: DamperSpec | None = None,
    duration_s: float = 60.0,
    outputs: tuple[str, ...] = (),
    keep_road: bool = False,
    seed: int | np.random.Generator = 0,
) -> list[Drive]:
    """Simulate ``n_drives`` independent drives of one vehicle on one kind of road.

    Parameters
    ----------
    params : VehicleParams
        The vehicle, tyre pressures included.
    n_drives : int
        Number of drives (independent road realisations and sensor noise).
    road : RoadSpec, optional
        Road class and speed (class B at 40 km/h by default).
    sensors : SensorSpec, optional
        Sample rate, noise, gains and AC coupling (200 Hz, ideal sensors by default).
    dampers : DamperSpec, optional
        Nonlinear dampers and tyre lift-off (linear by default); not with a
        ``road.speed_profile_kmh``, whose drives take the time-domain path of
        :mod:`generator.driven`. A nonlinear car
        is the exact linear response plus the departure integrated in time by
        :func:`generator.nonlinear.correction`, about 100x slower; a linear one
        takes the exact spectral path alone.
    duration_s : float
        Length of each drive (s).
    outputs : tuple of str
        Noise-free model outputs to return in :attr:`Drive.outputs` (any of
        ``body_acc``, ``wheel_acc``, ``susp_defl``; see
        :func:`generator.model.state_space`). The measured body accelerations
        :attr:`Drive.acc` are always returned.
    keep_road : bool
        Also return the road heights under the tyres.
    seed : int or numpy.random.Generator
        All randomness (road phases, noise) comes from here.

    Returns
    -------
    list of Drive
    """
    road = road or RoadSpec()
    sensors = sensors or SensorSpec()
    if not (np.isfinite(duration_s) and duration_s > 0):
        raise ParameterError(f"duration_s must be positive, got {duration_s}")
    if n_drives < 1:
        raise ParameterError(f"n_drives must be at least 1, got {n_drives}")
    n = round(duration_s * sensors.fs_hz)
    if n > MAX_DRIVE_SAMPLES:
        raise ParameterError(
            f"a drive of {duration_s:g} s at {sensors.fs_hz:g} Hz has more than "
            f"{MAX_DRIVE_SAMPLES:,} samples: simulate shorter drives"
        )
    rng = _rng(seed)
    names = ("body_acc", *[name for name in outputs if name != "body_acc"])
    track_m = params.half_track_front_m + params.half_track_rear_m
    weights = track_weights(road, n, sensors.fs_hz, params.wheelbase_m, track_m)
    f = np.fft.rfftfreq(n, 1.0 / sensors.fs_hz)
    h = transfer_function(state_space(params, outputs=names, inputs="road_disp"), f)
    # Output spectra per independent phasor set: Y = G[0] u_0 + G[1] u_1.
    g = np.matmul(h, weights).transpose(2, 1, 0)  # (2, p, nf)
    response = sensors.response(f)
    placement = sensors.placement(params)
    if road.events:  # the same obstacles in every drive: one spectrum, (4, nf)
        bumps = sum(
            e.spectra(n, sensors.fs_hz, road.speed_mps, params.wheelbase_m) for e in road.events
        )
        bump_response = np.einsum("fpm,mf->pf", h, bumps)
    nonlinear = dampers is not None and not dampers.linear
    driven = bool(road.speed_profile_kmh)
    if driven and nonlinear:
        raise ParameterError("nonlinear dampers on a drive of changing speed are not simulated")
    chunk = _NONLINEAR_CHUNK if nonlinear else _DRIVEN_CHUNK if driven else _CHUNK
    drives = []
    for first in range(0, n_drives, chunk):
        count = min(chunk, n_drives - first)
        if driven:
            timed, z = driven_outputs(params, road, count, n, sensors.fs_hz, names, rng)
            spectra = np.fft.rfft(timed, axis=-1)
        else:
            phasors = draw_phasors(rng, count, n)
            spectra = g[0] * phasors[:, 0, None] + g[1] * phasors[:, 1, None]  # (chunk, p, nf)
            z = road_profiles(weights, phasors, n, sensors.fs_hz)[0] if keep_road else None
        if road.events:
            spectra += bump_response
        if nonlinear:
            road_spectra = np.einsum("fji,bif->bjf", weights, phasors)
            if road.events:
                road_spectra += bumps
            departure = correction(params, dampers, road_spectra, n, sensors.fs_hz, outputs=names)
            spectra += np.fft.rfft(departure, axis=-1)
        measured = spectra[:, :4]
        if placement is not None:  # where the sensors sit, then what they do
            measured = np.einsum("ij,bjf->bif", placement, measured)
        measured = measured * response
        sensors.add_spectra(rng, measured, n)
        acc = sensors.digitise(np.fft.irfft(measured, n=n, axis=-1))
        model = np.fft.irfft(spectra, n=n, axis=-1) if outputs else None
        if z is not None and road.events:
            z += np.fft.irfft(bumps, n=n, axis=-1).T
        if not keep_road:
            z = None
        for k in range(acc.shape[0]):
            groups = {}
            if model is not None:
                groups = {
                    name: model[k, 4 * j : 4 * j + 4].T.copy() for j, name in enumerate(names)
                }
            drives.append(
                Drive(
                    acc=acc[k].T.copy(),
                    fs_hz=sensors.fs_hz,
                    outputs=groups,
                    road_m=None if z is None else z[k].copy(),
                )
            )
    return drives


def simulate_drive(
    params: VehicleParams,
    *,
    speed_kmh: float = 40.0,
    road_class: str = "B",
    duration_s: float = 60.0,
    fs_hz: float = 200.0,
    noise: float = 0.0,
    gain: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    highpass_hz: float = 0.0,
    outputs: tuple[str, ...] = (),
    seed: int | np.random.Generator = 0,
) -> Drive:
    """Simulate one drive (a convenience wrapper of :func:`simulate_drives`).

    Parameters are those of :class:`RoadSpec` and :class:`SensorSpec`, in km/h,
    seconds and Hz; ``seed`` feeds every random draw.

    Examples
    --------
    >>> from generator import presets
    >>> drive = simulate_drive(presets.paper().with_deflation(fl=30), duration_s=30, seed=0)
    >>> drive.acc.shape  # 30 s at 200 Hz, body corners fl, fr, rl, rr (m/s^2)
    (6000, 4)
    """
    return simulate_drives(
        params,
        1,
        road=RoadSpec(road_class=road_class, speed_kmh=speed_kmh),
        sensors=SensorSpec(fs_hz=fs_hz, noise=noise, gain=gain, highpass_hz=highpass_hz),
        duration_s=duration_s,
        outputs=outputs,
        seed=seed,
    )[0]
