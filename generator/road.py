"""Random road profiles after ISO 8608, seen by the four tyres of a moving car.

The displacement PSD of ISO 8608 is ``G_d(n) = G_d(n0) (n / n0)^-w`` with the
reference spatial frequency ``n0 = 0.1`` cycles/m and waviness ``w = 2`` (by
default; :attr:`RoadSpec.waviness`); the class is set by ``G_d(n0)`` (geometric
class means, ``shared/reference/facts.md``).
The profile holds spatial frequencies 0.01-10 cycles/m (tyre enveloping removes
shorter waves) and, in time, below the Nyquist frequency of the simulation.

Profiles are made by harmonic superposition, ``z(x) = sum_k sqrt(2 G_d(n_k) dn)
cos(2 pi n_k x + phi_k)`` with random phases, on the frequency grid of the drive
(``dn = 1 / (v T)``), through one inverse real FFT: the profile is periodic over
the drive, which lets the simulator start the car in its stationary state.
Left and right tracks are partially coherent: the right track mixes the left
one with an independent profile per frequency, ``Z_R = gamma Z_L + sqrt(1 -
gamma^2) Z_I``, with an Ammon/Bormann-type coherence ``gamma(n) = [1 + (n B /
n_c)^2]^-1`` of the track width ``B`` (``n_c = 0.25``: tracks coherent at
wavelengths over about 20 m, independent below about 2 m). The rear wheels
follow the front ones delayed by ``wheelbase / speed``, applied exactly as a
phase shift.

The mixing is not symmetric: the left track's amplitudes are the ISO spectrum's
exactly, at every harmonic of every drive, while the right track's power per
harmonic is ``1 + 2 gamma sqrt(1 - gamma^2) cos(delta)`` times it, ``delta`` the
random phase difference of the two profiles (0 to 2 times it where
``gamma = 0.71``). On average the two tracks are alike; single drives are not
mirror-symmetric (``docs/simulator.md``, "Roads").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from generator.params import ParameterError

N0_CYCLES_PER_M = 0.1
ISO8608_GD_N0_M3: dict[str, float] = {cls: 16e-6 * 4.0**k for k, cls in enumerate("ABCDEFGH")}
"""Geometric mean of each ISO 8608 class, ``G_d(n0)`` (m^3): A 16e-6 ... H 262144e-6."""
COHERENCE_MODELS = ("ammon", "exponential")
"""Shapes of the left/right coherency (:class:`RoadSpec`)."""
BAND_EDGE_RTOL = 1e-9
"""Relative tolerance of the profile band's edges (-)."""


@dataclass(frozen=True)
class RoadEvent:
    """A discrete obstacle: a pothole (``depth_m < 0``) or a bump, such as a joint.

    The tyres see a raised-cosine profile ``depth_m (1 - cos(2 pi x / length_m)) / 2``
    over ``0 <= x <= length_m``; the front tyre on ``side`` reaches it at
    ``time_s`` and the rear one a wheelbase later. The tyre's enveloping of
    obstacles shorter than its contact patch is not modelled.

    Parameters
    ----------
    time_s : float
        When the front axle reaches the obstacle, from the start of the drive (s).
    depth_m : float
        Height of the obstacle (m): negative for a pothole (3 cm deep: -0.03).
    length_m : float
        Its length along the road (m).
    side : {"left", "right", "both"}
        Which track it lies on; "both" spans the lane (a joint).
    """

    time_s: float
    depth_m: float = -0.03
    length_m: float = 0.5
    side: str = "left"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.time_s) and self.time_s >= 0):
            raise ParameterError(f"an event's time_s must be >= 0, got {self.time_s}")
        if not (np.isfinite(self.depth_m) and 0 < abs(self.depth_m) <= 0.2):
            raise ParameterError(
                f"an event's depth_m must be non-zero, |depth| <= 0.2 m, got {self.depth_m}"
            )
        if not (np.isfinite(self.length_m) and 0.01 <= self.length_m <= 10):
            raise ParameterError(
                f"an event's length_m must lie in [0.01, 10] m, got {self.length_m}"
            )
        if self.side not in ("left", "right", "both"):
            raise ParameterError(f"an event's side must be left, right or both, got {self.side!r}")

    def spectra(
        self, n_samples: int, fs_hz: float, speed_mps: float, wheelbase_m: float
    ) -> np.ndarray:
        """Real-FFT spectra (``irfft`` scaling) of the event under fl, fr, rl, rr, (4, nf).

        The Fourier coefficients of the profile, periodic over the drive, at the
        harmonics below the Nyquist frequency (as the random road has them),
        integrated on 64 points of the raised cosine (exact to rounding: the
        integrand is smooth and vanishes with its slope at both ends).
        """
        duration = self.length_m / speed_mps
        tau = (np.arange(64) + 0.5) * duration / 64
        shape = 0.5 * self.depth_m * (1.0 - np.cos(2 * np.pi * tau / duration))
        f = np.fft.rfftfreq(n_samples, 1.0 / fs_hz)
        # X_k = n c_k, c_k = (1 / T) int z(t) exp(-i w t) dt, T = n / fs.
        front = (
            fs_hz
            * (duration / 64)
            * (shape[None, :] * np.exp(-2j * np.pi * f[:, None] * tau[None, :])).sum(axis=1)
        )
        front *= np.exp(-2j * np.pi * f * self.time_s)
        front[f >= fs_hz / 2] = 0.0
        rear = front * np.exp(-2j * np.pi * f * wheelbase_m / speed_mps)
        on = {"left": (1.0, 0.0), "right": (0.0, 1.0), "both": (1.0, 1.0)}[self.side]
        return np.stack([on[0] * front, on[1] * front, on[0] * rear, on[1] * rear])


@dataclass(frozen=True)
class RoadSpec:
    """A road and how the car drives on it.

    Parameters
    ----------
    road_class : str
        ISO 8608 class, ``A`` (smooth) to ``H``.
    speed_kmh : float
        Vehicle speed (km/h).
    band_cycles_per_m : tuple of float
        Spatial-frequency band of the profile (cycles/m).
    coherence_cycles : float
        ``n_c B`` of the left/right coherency (cycles): the product of spatial
        frequency and track width at which the coherency ``gamma``, the normalised
        cross-spectrum, is 0.5 (the magnitude-squared coherence that
        ``scipy.signal.coherence`` estimates is then ``gamma^2 = 0.25``).
    coherence_model : {"ammon", "exponential"}
        Shape of the coherency in ``x = n B / coherence_cycles``: ``"ammon"``
        (default) the Ammon/Bormann-type ``1 / (1 + x^2)``, ``"exponential"``
        ``2^-x`` (an exponential decay in wavenumber times track, with the same
        half-coherency point but a slower fall: 0.25 against 0.2 at ``x = 2``,
        0.0625 against 0.06 at 4, then far more coherence at short wavelengths).
    events : tuple of RoadEvent
        Discrete obstacles on the road, the same in every drive (none by default).
    speed_profile_kmh : tuple of float
        Speed that changes within the drive (km/h): values at equally spaced
        instants from its start to its end, linear in between (acceleration and
        braking); empty (the default): ``speed_kmh`` throughout. Such drives take
        the time-domain path of :mod:`generator.driven`.
    waviness : float
        Exponent ``w`` of the displacement PSD (-): ISO 8608's 2 by default. Real
        roads scatter around it; a larger ``w`` tilts the road's power towards long
        waves, about the reference spatial frequency ``n0``, which keeps the class.
    """

    road_class: str = "B"
    speed_kmh: float = 40.0
    band_cycles_per_m: tuple[float, float] = (0.01, 10.0)
    coherence_cycles: float = 0.25
    coherence_model: str = "ammon"
    events: tuple[RoadEvent, ...] = ()
    speed_profile_kmh: tuple[float, ...] = ()
    waviness: float = 2.0

    def __post_init__(self) -> None:
        profile = tuple(float(v) for v in self.speed_profile_kmh)
        object.__setattr__(self, "speed_profile_kmh", profile)
        if profile and (len(profile) < 2 or not all(np.isfinite(v) and v >= 5 for v in profile)):
            raise ParameterError(
                "speed_profile_kmh needs at least 2 speeds of 5 km/h or more, got "
                f"{self.speed_profile_kmh}"
            )
        if profile and self.events:
            raise ParameterError("road events on a drive of changing speed are not simulated")
        object.__setattr__(self, "road_class", str(self.road_class).upper())
        if self.road_class not in ISO8608_GD_N0_M3:
            raise ParameterError(
                f"road_class must be an ISO 8608 class A-H, got {self.road_class!r}"
            )
        if not (np.isfinite(self.speed_kmh) and self.speed_kmh > 0):
            raise ParameterError(f"speed_kmh must be positive, got {self.speed_kmh}")
        lo, hi = self.band_cycles_per_m
        if not 0 < lo < hi:
            raise ParameterError(f"band_cycles_per_m must satisfy 0 < lo < hi, got {(lo, hi)}")
        if not (np.isfinite(self.waviness) and 0 < self.waviness <= 5):
            raise ParameterError(f"waviness must lie in (0, 5], got {self.waviness}")
        if not self.coherence_cycles > 0:  # NaN too; inf is fully coherent tracks
            raise ParameterError(f"coherence_cycles must be positive, got {self.coherence_cycles}")
        if self.coherence_model not in COHERENCE_MODELS:
            raise ParameterError(
                f"coherence_model must be one of {', '.join(COHERENCE_MODELS)}, got "
                f"{self.coherence_model!r}"
            )

    @property
    def speed_mps(self) -> float:
        """Vehicle speed (m/s)."""
        return self.speed_kmh / 3.6

    def displacement_psd(self, n_cycles_per_m: np.ndarray) -> np.ndarray:
        """One-sided spatial displacement PSD ``G_d(n)`` (m^3) inside the band, 0 outside.

        The band's edges belong to it to within :data:`BAND_EDGE_RTOL`: a harmonic
        ``k / (v T)`` that lies on an edge (0.01 cycles/m is the 20th harmonic of a
        60 s drive at 120 km/h) comes out of ``f / v`` a rounding error below it.
        """
        n = np.asarray(n_cycles_per_m, dtype=float)
        lo, hi = self.band_cycles_per_m
        inside = (n >= lo * (1 - BAND_EDGE_RTOL)) & (n <= hi * (1 + BAND_EDGE_RTOL))
        gd = (
            ISO8608_GD_N0_M3[self.road_class]
            * (np.where(inside, n, 1.0) / N0_CYCLES_PER_M) ** -self.waviness
        )
        return np.where(inside, gd, 0.0)

    def coherence(self, n_cycles_per_m: np.ndarray, track_m: float) -> np.ndarray:
        """Left/right coherence ``gamma(n)`` of two tracks ``track_m`` apart (-)."""
        x = np.asarray(n_cycles_per_m) * track_m / self.coherence_cycles
        if self.coherence_model == "exponential":
            return np.exp2(-x)
        return 1.0 / (1.0 + x**2)

    def input_psd(self, f_hz: np.ndarray, wheelbase_m: float, track_m: float) -> np.ndarray:
        """Cross-spectral density matrix of the four road heights (m^2/Hz), shape (nf, 4, 4).

        One-sided, in time, for wheels ordered fl, fr, rl, rr, as the generated
        profiles have it; the reference for the simulator's physics tests.
        """
        f = np.asarray(f_hz, dtype=float)
        v = self.speed_mps
        n = f / v
        g = self.displacement_psd(n) / v
        gam = self.coherence(n, track_m)
        delay = np.exp(-2j * np.pi * f * wheelbase_m / v)
        side = np.array([[1, 0], [0, 1]], dtype=complex)[None] * g[:, None, None]
        side[:, 0, 1] = side[:, 1, 0] = gam * g
        s = np.empty((f.size, 4, 4), dtype=complex)
        s[:, :2, :2] = side
        s[:, 2:, 2:] = side
        s[:, :2, 2:] = side * delay.conj()[:, None, None]
        s[:, 2:, :2] = side * delay[:, None, None]
        return s


def unit_phasors(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Random unit phasors ``exp(i phi)``, phases uniform on [0, 2 pi), complex64.

    Phases are drawn and turned into phasors in single precision: a phase
    resolution of 4e-7 rad is physically irrelevant, and single-precision sine and
    cosine are about 20x faster.
    """
    phases = rng.random(shape, dtype=np.float32)
    phases *= np.float32(2 * np.pi)
    phasors = np.empty(shape, dtype=np.complex64)
    phasors.real = np.cos(phases)
    phasors.imag = np.sin(phases)
    return phasors


def draw_phasors(rng: np.random.Generator, n_drives: int, n_samples: int) -> np.ndarray:
    """Phasors of the two independent tracks per drive, shape (n_drives, 2, n_samples // 2 + 1)."""
    return unit_phasors(rng, (n_drives, 2, n_samples // 2 + 1))


def track_weights(
    spec: RoadSpec, n_samples: int, fs_hz: float, wheelbase_m: float, track_m: float
) -> np.ndarray:
    """How the two independent phasor sets make the four tyres' road spectra.

    The spectrum under wheel ``j`` is ``sum_i W[f, j, i] u_i(f)`` with ``u`` from
    :func:`draw_phasors`: the left track is ``A u_0``, the right ``A (gamma u_0 +
    sqrt(1 - gamma^2) u_1)``, and each rear wheel its front wheel delayed by
    ``wheelbase / speed``.

    Parameters
    ----------
    spec : RoadSpec
        Road class, speed, band and coherence.
    n_samples : int
        Samples per drive; the profiles are periodic with period ``n_samples / fs_hz``.
    fs_hz : float
        Sample rate (Hz). Harmonics at or above the Nyquist frequency are left out.
    wheelbase_m, track_m : float
        Axle distance (front-rear delay) and distance between the left and right
        tracks (m).

    Returns
    -------
    ndarray, shape (n_samples // 2 + 1, 4, 2), complex
        Weights scaled so that ``numpy.fft.irfft`` of the spectra gives road heights
        in metres at the sample instants.
    """
    if n_samples < 4:
        raise ParameterError(f"a drive needs at least 4 samples, got {n_samples}")
    v = spec.speed_mps
    f = np.fft.rfftfreq(n_samples, 1.0 / fs_hz)
    amp = np.sqrt(2.0 * spec.displacement_psd(f / v) * (fs_hz / n_samples) / v)
    amp[f >= fs_hz / 2] = 0.0
    if not np.any(amp > 0):
        lo, hi = (n * v for n in spec.band_cycles_per_m)
        raise ParameterError(
            f"at {spec.speed_kmh:g} km/h the road's band ({lo:.3g}-{hi:.3g} Hz) holds no "
            f"harmonic of a {n_samples / fs_hz:g} s drive below the Nyquist frequency "
            f"({fs_hz / 2:g} Hz): the car would not move"
        )
    amp *= n_samples / 2.0  # irfft normalisation: a cosine of amplitude A has bin A n / 2
    gam = spec.coherence(f / v, track_m)
    delay = np.exp(-2j * np.pi * f * wheelbase_m / v)
    w = np.zeros((f.size, 4, 2), dtype=complex)
    w[:, 0, 0] = amp
    w[:, 1, 0] = amp * gam
    w[:, 1, 1] = amp * np.sqrt(1.0 - gam**2)
    w[:, 2:] = w[:, :2] * delay[:, None, None]
    return w


def road_profiles(
    weights: np.ndarray, phasors: np.ndarray, n_samples: int, fs_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Road heights (m) and rates (m/s) at the sample instants, shape (n_drives, n_samples, 4)."""
    spectra = np.einsum("fji,bif->bjf", weights, phasors)
    f = np.fft.rfftfreq(n_samples, 1.0 / fs_hz)
    z = np.fft.irfft(spectra, n=n_samples, axis=-1)
    z_dot = np.fft.irfft(spectra * (2j * np.pi * f), n=n_samples, axis=-1)
    return z.transpose(0, 2, 1), z_dot.transpose(0, 2, 1)
