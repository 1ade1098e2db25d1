"""The drive simulator against scipy's lsim, the model's transfer function, and statics."""

import numpy as np
import pytest
import scipy.signal
from scipy.signal import welch

from generator import (
    RoadSpec,
    SensorSpec,
    discretise,
    presets,
    run,
    simulate_drive,
    simulate_drives,
)
from generator.model import state_space
from generator.params import ParameterError
from generator.road import track_weights
from generator.simulate import transfer_function

FS = 200.0


def _lsim(ss, u, x0=None):
    t = np.arange(u.shape[0]) / FS
    return scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), u, t, X0=x0, interp=True)[1]


def test_run_equals_lsim_for_random_inputs_and_initial_state():
    ss = state_space(presets.paper(), outputs=("body_acc", "susp_defl"), inputs="road_disp")
    rng = np.random.default_rng(0)
    u = np.cumsum(rng.standard_normal((3000, 4)), axis=0) * 1e-3
    x0 = rng.standard_normal(14) * 1e-3
    y = run(discretise(ss, 1 / FS), u, x0=x0)
    ref = _lsim(ss, u, x0)
    scale = np.abs(ref).max(axis=0)
    assert np.max(np.abs(y - ref) / scale) < 1e-8


def test_displacement_only_realisation_has_the_papers_transfer_function():
    # H_disp(s) must equal H_z(s) + s H_zdot(s) of the (z, z') input form.
    params = presets.paper()
    a = state_space(params, inputs="road_disp_vel")
    b = state_space(params, inputs="road_disp")
    for f in (0.5, 1.1, 10.7, 40.0):
        s = 2j * np.pi * f
        ha = a.C @ np.linalg.solve(s * np.eye(14) - a.A, a.B) + a.D
        hb = b.C @ np.linalg.solve(s * np.eye(14) - b.A, b.B) + b.D
        np.testing.assert_allclose(hb, ha[:, :4] + s * ha[:, 4:], rtol=1e-9, atol=1e-12)


def _fine(z, factor):
    """A periodic multisine below Nyquist and its rate, at ``factor`` x the sample rate.

    Both are exact: such a signal is known between its samples.
    """
    n = z.shape[0]
    spectrum = np.fft.rfft(z, axis=0) * factor
    omega = 2j * np.pi * np.fft.rfftfreq(n, 1 / FS)[:, None]
    fine = np.fft.irfft(spectrum, n * factor, axis=0)
    return fine, np.fft.irfft(spectrum * omega, n * factor, axis=0)


def test_drive_equals_lsim_on_a_finely_sampled_road():
    # The road is a multisine below Nyquist, known exactly between its samples.
    # lsim's first-order hold on that road sampled 16x finer (3.2 kHz) errs by
    # sinc^2(f / 3200 Hz): measured 7e-5 of each output's peak, and 4x less at 32x
    # (the hold's h^2 convergence to this exact response). The tolerance, 5e-4, is
    # failed by the 200 Hz hold the simulator used before (7 % low at 30 Hz). lsim
    # starts from rest over two periods and is compared over the second, once the
    # transient has decayed (bounce: exp(-zeta omega T) ~ 3e-13). The road-rate
    # feedthrough D_vel of wheel_acc (the tyre damper) is added from the exact rate.
    params = presets.paper().with_deflation(fl=25)
    names = ("body_acc", "wheel_acc", "susp_defl")
    drive = simulate_drives(params, 1, duration_s=20, keep_road=True, outputs=names, seed=3)[0]
    factor = 16
    ss = state_space(params, outputs=names, inputs="road_disp")
    z, z_dot = (np.tile(x, (2, 1)) for x in _fine(drive.road_m, factor))
    t = np.arange(z.shape[0]) / (FS * factor)
    ref = scipy.signal.lsim((ss.A, ss.B, ss.C, ss.D), z, t, interp=True)[1] + z_dot @ ss.D_vel.T
    ref = ref[z.shape[0] // 2 :: factor]
    y = np.hstack([drive.outputs[name] for name in names])
    scale = np.abs(ref).max(axis=0)
    assert np.max(np.abs(y - ref) / scale) < 5e-4


def test_periodic_run_equals_lsim_after_its_transient():
    # run(periodic=True) starts in the periodic steady state of a sampled input
    # held linear between samples: lsim (the same hold) from rest over two periods
    # must match it over the second.
    ss = state_space(presets.paper(), outputs=("body_acc", "susp_defl"), inputs="road_disp")
    n = 4000
    u = np.cumsum(np.random.default_rng(1).standard_normal((n, 4)), axis=0) * 1e-3
    u -= np.arange(n)[:, None] / n * (u[-1] - u[0])  # no jump from the last sample to the first
    y = run(discretise(ss, 1 / FS), u, periodic=True)
    ref = _lsim(ss, np.tile(u, (2, 1)))[n:]
    scale = np.abs(ref).max(axis=0)
    assert np.max(np.abs(y - ref) / scale) < 1e-8


def test_run_adds_the_road_rate_feedthrough_of_wheel_acc():
    # A road cosine at 2 Hz, sampled at 2 kHz, must give the wheel acceleration of the
    # continuous transfer function, whose road-rate term c_t z_r' / m_u (9 % of it
    # here) run() has to include. The hold's own error on this output is the
    # attenuation (pi f h)^2 / 3 of the road seen by the tyre spring, against the
    # small wheel acceleration: k_t h^2 / (12 m_u) = 9e-5 (0.9 % at 200 Hz, hence the
    # fine step); tolerance 2e-3 of the amplitude.
    ss = state_space(presets.paper(), outputs=("wheel_acc",), inputs="road_disp")
    fs, f0 = 2000.0, 2.0
    t = np.arange(2000) / fs
    u = np.zeros((t.size, 4))
    u[:, 0] = 0.01 * np.cos(2 * np.pi * f0 * t)
    y = run(discretise(ss, 1 / fs), u, periodic=True)
    h = transfer_function(ss, np.array([f0]))[0, :, 0]
    expected = 0.01 * np.real(h[None, :] * np.exp(2j * np.pi * f0 * t)[:, None])
    assert np.max(np.abs(y - expected)) < 2e-3 * np.abs(expected).max()


def test_transfer_function_equals_the_resolvent_with_its_feedthroughs():
    ss = state_space(presets.paper(), outputs=("body_acc", "wheel_acc"), inputs="road_disp")
    f = np.array([0.5, 1.1, 10.7, 40.0])
    h = transfer_function(ss, f)
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        ref = ss.C @ np.linalg.solve(s * np.eye(14) - ss.A, ss.B) + ss.D + s * ss.D_vel
        np.testing.assert_allclose(h[k], ref, rtol=1e-9, atol=1e-12)


def _continuous_psd(params, road, f):
    """Body-acceleration PSD from the continuous transfer function and the road spectrum."""
    ss = state_space(params, inputs="road_disp_vel")
    track = params.half_track_front_m + params.half_track_rear_m
    s_u = road.input_psd(f, params.wheelbase_m, track)
    out = np.empty((f.size, 4))
    for k, fk in enumerate(f):
        s = 2j * np.pi * fk
        h_all = ss.C @ np.linalg.solve(s * np.eye(14) - ss.A, ss.B) + ss.D
        h = h_all[:, :4] + s * h_all[:, 4:]
        out[k] = np.real(np.diag(h @ s_u[k] @ h.conj().T))
    return out


@pytest.mark.parametrize("speed", [40.0, 90.0])
def test_body_acceleration_psd_matches_transfer_function_times_road_psd(speed):
    params = presets.paper().with_deflation(rr=30)
    road = RoadSpec(road_class="C", speed_kmh=speed)
    drives = simulate_drives(params, 24, road=road, duration_s=60, seed=11)
    f, p = welch(np.stack([d.acc for d in drives]), fs=FS, nperseg=1024, axis=1)
    p = p.mean(axis=0)
    # Compare band averages (+-0.3 Hz) around the body and wheel-hop modes.
    # Statistics: 24 drives x 22 half-overlapping segments x ~3 bins: the estimate's
    # relative standard error is ~3 %; the Hann window's smoothing of these broad
    # (zeta > 0.2) peaks biases it by < 2 %. Tolerance 10 %.
    for fc in (1.1, 1.3, 1.6, 4.0, 10.0, 11.4):
        band = (f > fc - 0.3) & (f < fc + 0.3)
        expected = _continuous_psd(params, road, f[band]).mean(axis=0)
        measured = p[band].mean(axis=0)
        np.testing.assert_allclose(measured, expected, rtol=0.10, err_msg=f"{fc} Hz")


def test_constant_road_offset_gives_no_acceleration_at_steady_state():
    params = presets.paper()
    ss = state_space(params, outputs=("body_acc", "susp_defl"), inputs="road_disp")
    u = np.full((4000, 4), 0.02)  # the car stands on a 2 cm plateau
    y = run(discretise(ss, 1 / FS), u)
    np.testing.assert_allclose(y[-1], 0.0, atol=1e-9)  # acc and deflection both settle to 0
    one = np.zeros((4000, 4))
    one[:, 0] = 0.02  # one wheel on a 2 cm block: body tilts, accelerations vanish
    y = run(discretise(ss, 1 / FS), one)
    np.testing.assert_allclose(y[-1, :4], 0.0, atol=1e-9)
    assert abs(y[-1, 4]) > 1e-3  # a static deflection remains at that corner


def test_same_seed_same_drive_and_different_seed_different_drive():
    params = presets.paper()
    a = simulate_drive(params, duration_s=5, noise=0.01, seed=7).acc
    b = simulate_drive(params, duration_s=5, noise=0.01, seed=7).acc
    c = simulate_drive(params, duration_s=5, noise=0.01, seed=8).acc
    assert a.tobytes() == b.tobytes()
    assert not np.allclose(a, c)


def test_body_acceleration_magnitude_is_that_of_a_car():
    # facts.md: body accelerations on class A-B roads at 40 km/h are of order 0.05-0.5 m/s^2.
    rms = np.sqrt(np.mean(simulate_drive(presets.paper(), road_class="A", seed=0).acc ** 2))
    assert 0.05 < rms < 0.5


def test_noise_and_gain_are_applied_per_channel():
    params = presets.paper()
    clean = simulate_drive(params, duration_s=10, seed=4).acc
    gained = simulate_drives(
        params, 1, duration_s=10, sensors=SensorSpec(gain=(1, 2, 1, 0.5)), seed=4
    )[0].acc
    np.testing.assert_allclose(gained, clean * [1, 2, 1, 0.5])
    noisy = simulate_drive(params, duration_s=10, noise=0.1, seed=4).acc
    ratio = np.std(noisy - clean, axis=0) / np.sqrt(np.mean(clean**2, axis=0))
    np.testing.assert_allclose(ratio, 0.1, rtol=0.05)


def test_ac_coupling_is_a_first_order_high_pass_in_steady_state():
    # Reference: scipy's lsim of s / (s + 2 pi f_c) driven by three periods of the
    # flat sensors' drive (the simulated drive is periodic), resampled 8x by
    # scipy.signal.resample (exact for a periodic band-limited record) so that lsim's
    # linear interpolation between samples errs by under 1e-4 of the RMS (at 200 Hz
    # it errs by 2e-3). The last period is the steady state: after two periods of
    # 10 s the transient has decayed by e^-63.
    params, fc, up = presets.paper(), 0.5, 8
    flat = simulate_drive(params, duration_s=10, seed=4).acc
    coupled = simulate_drive(params, duration_s=10, highpass_hz=fc, seed=4).acc
    n = flat.shape[0]
    t = np.arange(3 * n * up) / (FS * up)
    for k in range(4):
        x = np.tile(scipy.signal.resample(flat[:, k], n * up), 3)
        hp = ([1.0, 0.0], [1.0, 2 * np.pi * fc])
        ref = scipy.signal.lsim(hp, x, t, interp=True)[1][-n * up :: up]
        rms = np.sqrt(np.mean(flat[:, k] ** 2))
        np.testing.assert_allclose(coupled[:, k], ref, atol=1e-4 * rms)
    # The body band loses about a tenth of its amplitude at the 1.1 Hz bounce.
    assert 0.7 < np.std(coupled) / np.std(flat) < 0.99


def test_sensor_noise_is_white_and_added_after_the_ac_coupling():
    # The noise is the sensor's output noise: white down to DC (not high-passed with
    # the acceleration), a fraction of the coupled channel's RMS (the same road and
    # the same noise draws with and without it: the difference is the noise itself).
    params = presets.paper()
    clean = simulate_drive(params, duration_s=60, highpass_hz=0.5, seed=4).acc
    noisy = simulate_drive(params, duration_s=60, highpass_hz=0.5, noise=0.1, seed=4).acc
    noise = noisy - clean
    ratio = np.std(noise, axis=0) / np.sqrt(np.mean(clean**2, axis=0))
    # A random-phase multisine of exact amplitude: 0.1 to 1e-4 (of the flat sensors'
    # RMS, 2 % higher, it would be 0.102).
    np.testing.assert_allclose(ratio, 0.1, rtol=1e-3)
    spectrum = np.abs(np.fft.rfft(noise, axis=0)) ** 2
    f = np.fft.rfftfreq(noise.shape[0], 1 / FS)
    low = spectrum[(f > 0) & (f < 0.5)].mean(axis=0)
    high = spectrum[(f > 5) & (f < 50)].mean(axis=0)
    np.testing.assert_allclose(low / high, 1.0, rtol=0.3)  # 29 bins: +-0.2 at 1 sigma


@pytest.mark.parametrize("highpass_hz", [-0.1, np.nan, 100.0])
def test_ac_coupling_corner_must_lie_below_nyquist(highpass_hz):
    with pytest.raises(ParameterError, match="highpass_hz"):
        SensorSpec(fs_hz=200.0, highpass_hz=highpass_hz)


def test_rear_wheels_follow_front_track_delayed_by_wheelbase_over_speed():
    params = presets.paper()
    speed = 36.0  # 10 m/s: the 2.8 m wheelbase is 0.28 s = 56 samples
    drive = simulate_drives(
        params, 1, road=RoadSpec(speed_kmh=speed), duration_s=10, keep_road=True, seed=2
    )[0]
    z = drive.road_m
    np.testing.assert_allclose(z[56:, 2], z[:-56, 0], atol=1e-12)
    np.testing.assert_allclose(z[56:, 3], z[:-56, 1], atol=1e-12)
    assert not np.allclose(z[:, 0], z[:, 1])


def test_road_classes_are_the_iso_8608_geometric_means():
    # facts.md: G_d(0.1 cycles/m) in 1e-6 m^3 is A 16, B 64, C 256, D 1024, E 4096,
    # F 16384, G 65536, H 262144 (not the class limits at half and twice these), and
    # the displacement PSD falls as n^-2 (waviness 2).
    means = dict(zip("ABCDEFGH", (16, 64, 256, 1024, 4096, 16384, 65536, 262144), strict=True))
    for cls, gd in means.items():
        road = RoadSpec(road_class=cls)
        psd = road.displacement_psd(np.array([0.05, 0.1, 0.2, 1.0]))
        np.testing.assert_allclose(psd, gd * 1e-6 * np.array([4.0, 1.0, 0.25, 0.01]), rtol=1e-12)


def test_waviness_tilts_the_road_about_n0_and_its_default_is_todays_road():
    # ISO 8608: G_d(n) = G_d(n0) (n / n0)^-w. With w = 2.5 the PSD at 0.1 cycles/m is
    # the class's and a decade above it is 10^-2.5 of that (exactly, bar rounding).
    road = RoadSpec(road_class="C", waviness=2.5)
    psd = road.displacement_psd(np.array([0.1, 1.0, 0.01]))
    np.testing.assert_allclose(psd, 256e-6 * np.array([1.0, 10**-2.5, 10**2.5]), rtol=1e-12)
    # The default drive is bit for bit the drive of a road without the field set.
    kw = {"duration_s": 5.0, "seed": 3}
    plain = simulate_drives(presets.paper(), 1, road=RoadSpec(road_class="C"), **kw)[0].acc
    same = simulate_drives(presets.paper(), 1, road=RoadSpec("C", waviness=2.0), **kw)[0].acc
    tilted = simulate_drives(presets.paper(), 1, road=RoadSpec("C", waviness=2.3), **kw)[0].acc
    assert np.array_equal(plain, same) and not np.allclose(plain, tilted)
    with pytest.raises(ParameterError, match="waviness"):
        RoadSpec(waviness=0.0)


@pytest.mark.parametrize(
    ("model", "law"), [("ammon", lambda x: 1 / (1 + x**2)), ("exponential", lambda x: 0.5**x)]
)
def test_generated_tracks_have_the_iso_psd_and_the_left_right_coherency(model, law):
    # From the road heights themselves (not from the generator's weights): the FFT bin
    # k of a periodic profile is A_k n / 2 for a cosine of amplitude A_k, and ISO 8608
    # harmonic superposition has A_k^2 = 2 G_d(n_k) dn with dn = 1 / (v T). Reference:
    # class C, G_d = 256e-6 (n / 0.1)^-2 m^3, and the coherency of the simulator's
    # Ammon/Bormann-type law, gamma = 1 / (1 + (n B / 0.25)^2) with B = 1.4 m, or the
    # exponential one, gamma = 2^-(n B / 0.25), written out here. Over
    # 40 drives x 67 bins in 0.1-0.4 cycles/m the right track's mean power scatters by
    # about 1 % and the mean coherency by 0.01; 5 % and 0.04 allowed.
    speed, duration, n_drives = 40.0, 20.0, 40
    drives = simulate_drives(
        presets.paper(),
        n_drives,
        road=RoadSpec(road_class="C", speed_kmh=speed, coherence_model=model),
        duration_s=duration,
        keep_road=True,
        seed=5,
    )
    v = speed / 3.6
    z = np.stack([d.road_m for d in drives])  # (drives, samples, 4)
    spectra = np.fft.rfft(z, axis=1) * 2 / z.shape[1]  # bin amplitude A_k
    n = np.fft.rfftfreq(z.shape[1], 1 / FS) / v
    band = (n > 0.1) & (n < 0.4)
    iso = 256e-6 * (n[band] / 0.1) ** -2
    expected_power = 2 * iso / (v * duration)
    power = np.abs(spectra[:, band]) ** 2
    np.testing.assert_allclose(power[:, :, 0] / expected_power, 1.0, rtol=1e-5)  # fl: exact
    np.testing.assert_allclose((power / expected_power[:, None]).mean(axis=(0, 1)), 1.0, rtol=0.05)
    gamma = law(n[band] * 1.4 / 0.25)
    left, right = spectra[:, band, 0], spectra[:, band, 1]
    coherency = (left * right.conj()).real / expected_power
    assert abs(np.mean(coherency - gamma)) < 0.04
    low, high = n[band] < 0.2, n[band] >= 0.2  # (ammon) gamma 0.55-0.76 and 0.16-0.55
    assert abs(np.mean((coherency - gamma)[:, low])) < 0.04
    assert abs(np.mean((coherency - gamma)[:, high])) < 0.04


@pytest.mark.parametrize("speed_kmh", [1e-3, 1e6])
def test_a_road_with_no_content_in_the_sampled_band_is_refused(speed_kmh):
    # 0.01-10 cycles/m at 0.001 km/h lies below 1 / (10 s); at 1e6 km/h above 100 Hz.
    with pytest.raises(ParameterError, match="holds no harmonic"):
        simulate_drive(presets.paper(), speed_kmh=speed_kmh, duration_s=10)


def test_a_harmonic_on_the_band_edge_belongs_to_the_band():
    # 0.01 cycles/m is the 20th harmonic of a 60 s drive at 120 km/h (2 km of road);
    # f / v puts it a rounding error below the edge, and it used to be left out.
    road = RoadSpec(speed_kmh=120.0)
    n = 12000
    weights = track_weights(road, n, FS, 2.8, 1.4)
    f = np.fft.rfftfreq(n, 1.0 / FS)
    edge = 20
    assert f[edge] / road.speed_mps < road.band_cycles_per_m[0]  # the rounding
    expected = np.sqrt(2.0 * road.displacement_psd(np.array([0.01]))[0] * FS / n / road.speed_mps)
    assert abs(weights[edge, 0, 0]) == pytest.approx(expected * n / 2, rel=1e-6)
    assert weights[edge - 1, 0, 0] == 0


def test_the_road_rate_is_the_derivative_of_the_road_height():
    # Against numpy's finite differences, with the road's content kept below 11 Hz
    # (20 km/h, up to 2 cycles/m) so that the central differences are accurate.
    from generator.road import draw_phasors, road_profiles

    fs, n = 200.0, 4000
    spec = RoadSpec(speed_kmh=20.0, band_cycles_per_m=(0.01, 2.0))
    weights = track_weights(spec, n, fs, 2.8, 1.4)
    z, z_dot = road_profiles(weights, draw_phasors(np.random.default_rng(0), 1, n), n, fs)
    differences = np.gradient(z[0], 1 / fs, axis=0)
    for k in range(4):
        assert np.corrcoef(differences[:, k], z_dot[0, :, k])[0, 1] > 0.99


@pytest.mark.parametrize("coherence_cycles", [0.0, -1.0, np.nan])
def test_a_left_right_coherence_length_must_be_positive(coherence_cycles):
    with pytest.raises(ParameterError, match="coherence_cycles"):
        RoadSpec(coherence_cycles=coherence_cycles)


def test_an_unknown_coherence_model_is_refused():
    with pytest.raises(ParameterError, match="coherence_model"):
        RoadSpec(coherence_model="gaussian")
