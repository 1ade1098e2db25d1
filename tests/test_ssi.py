"""Tests of SSI-cov, SSI-data, stabilization and :func:`features.identify.identify`.

The reference system is an analytic three-mass chain (ground - k1 - m1 - k2 -
m2 - k3 - m3, dampers in parallel) with damped poles at 1.12, 2.88 and 4.33 Hz
and damping ratios 0.052, 0.106 and 0.140. It is driven by independent white
forces on the masses and simulated exactly: with the forces held constant over
each sample interval, ``x[k+1] = expm(A h) x[k] + A^-1 (expm(A h) - I) B u[k]``
is the exact solution. The outputs are the three accelerations plus 1 % white
noise.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_lyapunov
from scipy.signal import lfilter

from features.analysis import real_shape
from features.errors import FeaturesError, IdentificationError
from features.identify import identify
from features.plots import plot_stabilization
from features.preprocess import (
    BODY,
    ROLL,
    WHEEL,
    Band,
    BodyGeometry,
    Criteria,
    band_signal,
    output_maps,
)
from features.ssi import ssi_cov, ssi_cov_from_correlations, ssi_data
from features.stabilization import mac, rigid_body_shares, span_mac
from generator import modes_by_label, presets, simulate_drive

MASSES_KG = np.array([2.0, 1.5, 1.0])
SPRINGS_N_PER_M = np.array([300.0, 400.0, 300.0])
DAMPERS_NS_PER_M = np.array([10.0, 3.0, 3.0])
FS_HZ = 20.0
FS_SIM_HZ = 40.0
DURATION_S = 6000.0

CHAIN_BAND = Band(
    name="chain",
    f_lo_hz=0.5,
    f_hi_hz=6.0,
    fs_hz=FS_HZ,
    lowpass_hz=8.0,
    highpass_hz=None,
    block_rows_s=1.0,
    lag_offset_s=0.0,
    orders=tuple(range(4, 21, 2)),
    n_modes=3,
    criteria=Criteria(
        tol_f=0.01, tol_zeta=0.05, mac_min=0.98, mac_weight=1.0, cluster_distance=0.03
    ),
)
"""The chain at 20 Hz with the classic 1 % / 5 % / MAC 0.98 stability tolerances."""

FILTERED_BAND = dataclasses.replace(CHAIN_BAND, name="filtered", highpass_hz=0.4)
"""The same band reached from 40 Hz through the FIR decimation and a 0.4 Hz high-pass."""


def _tridiagonal(values: np.ndarray) -> np.ndarray:
    out = np.diag(values + np.append(values[1:], 0.0))
    off = -values[1:]
    return out + np.diag(off, 1) + np.diag(off, -1)


def chain_state_space() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Continuous ``(A, B, C, D)``: forces (N) in, accelerations (m/s^2) out."""
    m_inv = np.diag(1.0 / MASSES_KG)
    k, c = _tridiagonal(SPRINGS_N_PER_M), _tridiagonal(DAMPERS_NS_PER_M)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-m_inv @ k, -m_inv @ c]])
    b = np.vstack([np.zeros((3, 3)), m_inv])
    return a, b, a[3:], m_inv


def chain_modes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic frequencies (Hz), damping ratios (-) and acceleration shapes (3 x 3)."""
    a, _, c, _ = chain_state_space()
    lam, vec = np.linalg.eig(a)
    keep = np.flatnonzero(lam.imag > 0)
    keep = keep[np.argsort(np.abs(lam[keep]))]
    lam = lam[keep]
    return np.abs(lam) / (2 * np.pi), -lam.real / np.abs(lam), (c @ vec[:, keep]).T


def plain(acc: np.ndarray) -> np.ndarray:
    """Every second sample: the 20 Hz record, with no filter at all."""
    return acc[::2]


@functools.cache
def chain_record(
    seed: int = 1, fs_hz: float = FS_SIM_HZ, duration_s: float = DURATION_S
) -> np.ndarray:
    """Exactly simulated accelerations (n, 3) with 1 % noise; cached per argument set."""
    a, b, c, d = chain_state_space()
    h = 1.0 / fs_hz
    ad = expm(a * h)
    bd = np.linalg.solve(a, (ad - np.eye(6)) @ b)
    rng = np.random.default_rng(seed)
    n = int(duration_s * fs_hz)
    u = rng.standard_normal((n, 3))
    # Modal form of x[k+1] = Ad x[k] + Bd u[k]: one first-order recursion per eigenvalue.
    mu, vec = np.linalg.eig(ad)
    forcing = u @ np.linalg.solve(vec, bd).T
    eta = np.column_stack([lfilter([0.0, 1.0], [1.0, -m], forcing[:, r]) for r, m in enumerate(mu)])
    y = (eta @ (c @ vec).T).real + u @ d.T
    return y + 0.01 * y.std(axis=0) * rng.standard_normal(y.shape)


def _assert_modes_match(f_hz: np.ndarray, zeta: np.ndarray, shapes: np.ndarray | None) -> None:
    f_ref, z_ref, s_ref = chain_modes()
    assert f_hz.shape == (3,), f"expected 3 modes, got {f_hz}"
    np.testing.assert_array_less(np.abs(f_hz / f_ref - 1), 0.01)
    np.testing.assert_array_less(np.abs(zeta / z_ref - 1), 0.10)
    if shapes is not None:
        for shape, ref in zip(shapes, s_ref, strict=True):
            assert mac(shape, ref) >= 0.95


def _modes_array(modes) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (
        np.array([m.f_hz for m in modes]),
        np.array([m.zeta for m in modes]),
        np.array([m.shape for m in modes]),
    )


@pytest.mark.parametrize("method", ["cov", "data"])
def test_identifies_chain_frequencies_damping_and_shapes(method: str) -> None:
    result = identify(plain(chain_record()), FS_HZ, method=method, bands=(CHAIN_BAND,))
    _assert_modes_match(*_modes_array(result.modes))


def test_band_filter_and_decimation_do_not_bias_damping() -> None:
    """FIR decimation 40 -> 20 Hz plus the Butterworth high-pass change nothing that matters."""
    f_plain, z_plain, _ = _modes_array(
        identify(plain(chain_record()), FS_HZ, bands=(CHAIN_BAND,)).modes
    )
    f_filt, z_filt, s_filt = _modes_array(
        identify(chain_record(), FS_SIM_HZ, bands=(FILTERED_BAND,)).modes
    )
    _assert_modes_match(f_filt, z_filt, s_filt)
    np.testing.assert_allclose(f_filt, f_plain, rtol=0.005)
    np.testing.assert_allclose(z_filt, z_plain, rtol=0.05)


def test_highpass_poles_are_rejected() -> None:
    """A high-pass at 2 Hz adds poles at 2 Hz; none may be selected as a mode."""
    band = dataclasses.replace(FILTERED_BAND, highpass_hz=2.0, f_lo_hz=2.5)
    freqs = np.array([m.f_hz for m in identify(chain_record(), FS_SIM_HZ, bands=(band,)).modes])
    f_ref, _, _ = chain_modes()
    assert freqs.size == 2
    np.testing.assert_allclose(freqs, f_ref[1:], rtol=0.01)


def _exact_correlations(max_lag: int) -> np.ndarray:
    """``R_0 ... R_max_lag`` of the sampled chain (forces held over each sample)."""
    a, b, c, d = chain_state_space()
    ad = expm(a / FS_HZ)
    bd = np.linalg.solve(a, (ad - np.eye(6)) @ b)
    sigma = solve_discrete_lyapunov(ad, bd @ bd.T)
    g = ad @ sigma @ c.T + bd @ d.T
    lags = [c @ sigma @ c.T + d @ d.T]
    lags += [c @ np.linalg.matrix_power(ad, k - 1) @ g for k in range(1, max_lag + 1)]
    return np.stack(lags)


@pytest.mark.parametrize("weighted", [False, True], ids=["unweighted", "cva"])
@pytest.mark.parametrize("lag_offset", [0, 3])
def test_ssi_cov_is_exact_on_exact_correlations(lag_offset: int, weighted: bool) -> None:
    """From the true correlations ``C A^(k-1) G`` the method returns the true model,
    with or without CVA weights (any invertible weighting spans the same space; an
    error in undoing the weights would show in the poles, shapes and ``G``)."""
    r = _exact_correlations(40)
    result = ssi_cov_from_correlations(
        r, FS_HZ, 10, orders=(6,), lag_offset=lag_offset, cva_correlations=r if weighted else None
    )
    if weighted:
        assert np.all(result.singular_values <= 1 + 1e-9)  # canonical correlations
    model = result.models[0]
    f_ref, z_ref, s_ref = chain_modes()
    upper = model.mu.imag > 0
    np.testing.assert_allclose(model.f_hz[upper], f_ref, rtol=1e-7)
    np.testing.assert_allclose(model.zeta[upper], z_ref, rtol=1e-6)
    for shape, ref in zip(model.shapes[:, upper].T, s_ref, strict=True):
        assert mac(shape, ref) == pytest.approx(1.0, abs=1e-9)
    rebuilt = model.C @ np.linalg.matrix_power(model.A, 4) @ model.G
    np.testing.assert_allclose(rebuilt, r[5], rtol=1e-6, atol=1e-9 * np.abs(r[5]).max())


def test_skipped_lags_do_not_enter_the_model() -> None:
    """With a lag offset, ``G`` is fitted to the lags the model came from only.

    Lags up to the offset may hold what is not a free decay of the system (a
    coloured input's own decay); spoiling them must change nothing.
    """
    r = _exact_correlations(40)
    spoiled = r.copy()
    spoiled[1:4] += np.random.default_rng(0).standard_normal(spoiled[1:4].shape) * np.abs(r).max()
    for corr in (r, spoiled):
        model = ssi_cov_from_correlations(corr, FS_HZ, block_rows=10, orders=(6,), lag_offset=3)
        rebuilt = model.models[0].C @ model.models[0].G
        np.testing.assert_allclose(rebuilt, r[1], rtol=1e-6, atol=1e-9 * np.abs(r[1]).max())


@pytest.mark.parametrize("fn", [ssi_cov, ssi_data])
def test_models_reproduce_measured_correlations(fn) -> None:
    """``C A^(k-1) G`` of a good model order matches the sample correlations."""
    y = plain(chain_record())[:20000]
    y = y - y.mean(axis=0)
    model = fn(y, FS_HZ, block_rows=20, orders=(6,)).models[0]
    m = y.shape[0] - 3
    r3 = y[3 : 3 + m].T @ y[:m] / m
    rebuilt = model.C @ model.A @ model.A @ model.G
    np.testing.assert_allclose(rebuilt, r3, atol=0.1 * np.abs(r3).max())


def _one_mode_record(seed: int, f_hz: float, zeta: float, fs_hz: float, n: int) -> np.ndarray:
    """Displacement of one mode under white noise held over each sample (exact)."""
    w = 2 * np.pi * f_hz
    a = np.array([[0.0, 1.0], [-(w**2), -2 * zeta * w]])
    ad = expm(a / fs_hz)
    bd = np.linalg.solve(a, (ad - np.eye(2)) @ np.array([0.0, 1.0]))
    u = np.random.default_rng(seed).standard_normal(n)
    x = np.zeros(2)
    y = np.empty(n)
    for k in range(n):
        y[k] = x[0]
        x = ad @ x + bd * u[k]
    return (y - y.mean())[:, None]


def test_cva_weighting_scatters_less_on_a_heavily_damped_mode() -> None:
    # The paper car's bounce pole (1.09 Hz, zeta 0.21) alone, at the body band's
    # 10 Hz and 8 block rows, 120 s. On 200 seeds (benchmarks/ssi_efficiency.py)
    # the median frequency error is 2.7 % unweighted and 1.9 % with CVA, against
    # 1.1 % for an efficient estimator. Required: a clear gain on 40 seeds.
    truth = modes_by_label(presets.paper())["bounce"]
    errors: dict[str, list[float]] = {"none": [], "cva": []}
    for seed in range(40):
        y = _one_mode_record(seed, truth.f_hz, truth.zeta, 10.0, 1200)
        for weighting, found in errors.items():
            model = ssi_cov(y, 10.0, 8, orders=(2,), weighting=weighting).models[0]
            found.append(abs(model.f_hz[np.argmax(model.mu.imag)] / truth.f_hz - 1))
    assert np.median(errors["cva"]) < 0.85 * np.median(errors["none"])


def test_cva_weighting_copes_with_dependent_channels_and_refuses_bad_input() -> None:
    # A duplicated channel makes the weights' covariance singular; the ridge
    # (CVA_RIDGE) keeps the chain's poles where they are.
    y = plain(chain_record())[:20000]
    y = y - y.mean(axis=0)
    model = ssi_cov(np.column_stack([y, y[:, :1]]), FS_HZ, 20, orders=(6,), weighting="cva")
    upper = model.models[0].mu.imag > 0
    np.testing.assert_allclose(model.models[0].f_hz[upper], chain_modes()[0], rtol=0.01)
    with pytest.raises(IdentificationError, match="unknown weighting 'pca'"):
        ssi_cov(y, FS_HZ, block_rows=10, weighting="pca")
    with pytest.raises(IdentificationError, match="carry a signal"):
        ssi_cov(np.zeros((4000, 2)), FS_HZ, block_rows=10, weighting="cva")
    with pytest.raises(ValueError, match="weighting must be one of"):
        dataclasses.replace(CHAIN_BAND, weighting="pca")


def test_identification_is_deterministic() -> None:
    acc = plain(chain_record())[:20000]
    first, second = (identify(acc, FS_HZ, bands=(CHAIN_BAND,)) for _ in range(2))
    assert len(first.modes) == len(second.modes) > 0
    for a, b in zip(first.modes, second.modes, strict=True):
        assert (a.f_hz, a.zeta, a.order, a.index) == (b.f_hz, b.zeta, b.order, b.index)
        np.testing.assert_array_equal(a.shape, b.shape)
    models = zip(first.bands[0].ssi.models, second.bands[0].ssi.models, strict=True)
    for ma, mb in models:
        np.testing.assert_array_equal(ma.A, mb.A)


def test_mac_properties() -> None:
    rng = np.random.default_rng(0)
    a = rng.standard_normal(4) + 1j * rng.standard_normal(4)
    assert mac(a, (0.3 - 2j) * a) == pytest.approx(1.0)
    assert mac(np.array([1.0, 0, 0, 0]), np.array([0, 1.0, 0, 0])) == 0.0
    assert mac(np.stack([a, a.conj()]), np.stack([a])).shape == (2, 1)
    basis = np.array([[1.0, 1, 0, 0], [1.0, -1, 0, 0]])
    assert span_mac(np.array([1.0, 0.2j, 0, 0]), basis) == pytest.approx(1.0)


def test_plot_stabilization_writes_png(tmp_path) -> None:
    acc = chain_record()[:40000]
    result = identify(
        acc, FS_SIM_HZ, bands=(dataclasses.replace(CHAIN_BAND, fs_hz=40.0), FILTERED_BAND)
    )
    path = plot_stabilization(result, tmp_path / "stab.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _record_with_nan() -> np.ndarray:
    acc = np.random.default_rng(0).standard_normal((24000, 4))
    acc[100, 2] = np.nan
    return acc


def _noise(n: int) -> np.ndarray:
    return np.random.default_rng(1).standard_normal((n, 4))


@pytest.mark.parametrize(
    ("acc", "fs_hz", "method", "bands", "match"),
    [
        (_record_with_nan(), 200.0, "cov", (BODY, WHEEL), "NaN"),
        (_noise(400), 200.0, "cov", (BODY, WHEEL), "needs at least"),
        (_noise(24000), 40.0, "cov", (WHEEL,), "Nyquist"),
        (_noise(24000), 200.0, "svd", (BODY,), "unknown SSI method"),
        (np.ones(24000), 200.0, "cov", (BODY,), "shape"),
        (_noise(24000), -1.0, "cov", (BODY,), "fs_hz"),
        (np.ones((24000, 4)), 200.0, "cov", (BODY,), "channel 0 carries no signal"),
        (_noise(24000) * 1e-160, 200.0, "cov", (BODY, WHEEL), "carries no signal"),
    ],
)
def test_bad_input_raises_identification_error(acc, fs_hz, method, bands, match) -> None:
    with pytest.raises(IdentificationError, match=match) as info:
        identify(acc, fs_hz, method=method, bands=bands)
    assert isinstance(info.value, FeaturesError) and isinstance(info.value, ValueError)


def test_ssi_rejects_orders_above_the_block_rows() -> None:
    y = plain(chain_record())[:4000]
    with pytest.raises(IdentificationError, match="exceeds"):
        ssi_cov(y, FS_HZ, block_rows=4, orders=(20,))


def test_wheel_space_makes_the_wheel_templates_nearly_orthogonal() -> None:
    from features.labels import BodyGeometry
    from features.stabilization import wheel_scores

    geometry = BodyGeometry()
    w, p = geometry.to_wheel_space(), geometry.from_wheel_space()
    np.testing.assert_allclose(w @ p, np.eye(3), atol=1e-12)
    templates = geometry.wheel_templates()
    scores = wheel_scores(templates, geometry)
    np.testing.assert_allclose(np.diag(scores), 1.0, atol=1e-12)
    off = scores[~np.eye(4, dtype=bool)]
    np.testing.assert_allclose(off, 1 / 9, atol=1e-12)
    # In corner coordinates the diagonal templates fl/rr overlap far more.
    assert mac(templates[0], templates[3]) > 0.5


def test_map_outputs_keeps_poles_and_maps_correlations() -> None:
    from features.ssi import map_outputs, ssi_cov

    y = plain(chain_record())[:, :3]
    result = ssi_cov(y, FS_HZ, block_rows=10, orders=(6,))
    p = np.array([[1.0, 0.5, 0.0], [0.0, 1.0, -1.0], [2.0, 0.0, 1.0], [0.3, 0.3, 0.3]])
    mapped = map_outputs(result, p)
    np.testing.assert_allclose(mapped.models[0].mu, result.models[0].mu)
    model, orig = mapped.models[0], result.models[0]
    r3 = model.C @ np.linalg.matrix_power(model.A, 2) @ model.G
    np.testing.assert_allclose(
        r3, p @ orig.C @ np.linalg.matrix_power(orig.A, 2) @ orig.G @ p.T, atol=1e-10
    )
    np.testing.assert_allclose(mapped.r0, p @ result.r0 @ p.T, rtol=1e-12)


def test_axle_decoupling_zeroes_only_the_front_rear_cross_correlations() -> None:
    from features.preprocess import axle_decoupled

    geometry = BodyGeometry()
    r = np.random.default_rng(3).standard_normal((5, 4, 4))
    x = geometry.to_axle_space()
    before, after = x @ r @ x.T, x @ axle_decoupled(r, geometry) @ x.T
    tol = 1e-12 * np.abs(before).max()  # forces are O(1e3) N per m/s^2: round-off
    np.testing.assert_allclose(after[:, 0, 1], 0.0, atol=tol)
    np.testing.assert_allclose(after[:, 1, 0], 0.0, atol=tol)
    keep = ~np.array([[0, 1, 0], [1, 0, 0], [0, 0, 0]], dtype=bool)
    np.testing.assert_allclose(after[:, keep], before[:, keep], atol=tol)
    # What remains is rigid-body motion: nothing in the warp pattern.
    np.testing.assert_allclose(axle_decoupled(r, geometry) @ geometry.warp(), 0.0, atol=1e-10)


def test_axle_decoupling_puts_the_rear_wheel_hops_at_their_frequency() -> None:
    # The rear wheels ride the front road 0.25 s later (40 km/h); without the
    # decoupling their labels often sat on poles at the front pair's frequency,
    # 6 % lower. On twelve 120 s drives (1 % noise) the rear labels' median
    # frequency error against the model must be below 1 % with it and less than
    # half of that without it (measured: 0.28 % against 1.5 %, all 24 found).
    from features.analysis import analyse

    ref = modes_by_label(presets.paper())
    errors: dict[bool, list[float]] = {True: [], False: []}
    for seed in range(12):
        acc = simulate_drive(presets.paper(), duration_s=120.0, noise=0.01, seed=seed).acc
        for decouple, found in errors.items():
            wheel = dataclasses.replace(WHEEL, decouple_axles=decouple)
            modes = analyse(acc, 200.0, bands=(BODY, ROLL, wheel)).by_label()
            found.extend(
                abs(modes[w].f_hz / ref[w].f_hz - 1) for w in ("wheel_rl", "wheel_rr") if w in modes
            )
    assert WHEEL.decouple_axles and len(errors[True]) >= 22
    assert np.median(errors[True]) < 0.01
    assert np.median(errors[True]) < 0.5 * np.median(errors[False])


def test_wheel_band_finds_a_deflated_front_wheel_lowered() -> None:
    # 40 % deflation lowers the front-left hop pole by 14 % (10.705 -> 9.216 Hz).
    # On twenty 60 s drives (seeds 1-20, road shared with the healthy drive) the
    # label must be found in both drives of at least 16 pairs and the deflated
    # wheel's frequency lowered by more than 5 % in the median (measured: 17
    # pairs, median ratio 0.942; the weakest case of benchmarks/wheel_detection.py,
    # found in 87 % of deflated drives; two pairs are not lowered at all, so
    # single drives are no test).
    from features.analysis import analyse
    from generator import presets, simulate_drive

    ratios = []
    for seed in range(1, 21):
        healthy = analyse(simulate_drive(presets.paper(), duration_s=60.0, seed=seed).acc, 200.0)
        faulty_params = presets.paper().with_deflation(fl=40)
        faulty = analyse(simulate_drive(faulty_params, duration_s=60.0, seed=seed).acc, 200.0)
        ok, bad = healthy.by_label().get("wheel_fl"), faulty.by_label().get("wheel_fl")
        if ok is not None and bad is not None:
            ratios.append(bad.f_hz / ok.f_hz)
    assert len(ratios) >= 16
    assert np.median(ratios) < 0.95


@pytest.mark.parametrize("fs_hz", [200.0, 256.0, 500.0])
@pytest.mark.parametrize("band", [BODY, WHEEL], ids=lambda b: b.name)
def test_band_signal_keeps_the_amplitude_at_any_input_rate(band: Band, fs_hz: float) -> None:
    # A sine inside the band must come out of band_signal with its amplitude,
    # whatever the resampling ratio (200 -> 10 Hz is 1/20, 256 -> 10 Hz is 5/128,
    # 500 -> 200 Hz is 2/5). Tolerance 1 %: the FIR ripple is far smaller and the
    # Butterworth high-pass of the wheel band passes 12 Hz at 0.9999.
    f_sine = 0.5 * (band.f_lo_hz + band.f_hi_hz)
    t = np.arange(round(60 * fs_hz)) / fs_hz
    y = band_signal(np.sin(2 * np.pi * f_sine * t)[:, None], fs_hz, band)
    middle = y[y.shape[0] // 4 : 3 * y.shape[0] // 4, 0]
    assert np.sqrt(2) * middle.std() == pytest.approx(1.0, rel=0.01)


def test_left_right_sums_hold_no_roll_and_differences_no_heave_or_pitch() -> None:
    geometry = BodyGeometry()
    heave, pitch, roll = (
        np.array(p, dtype=float) for p in ([1, 1, 1, 1], [1, 1, -1, -1], [1, -1, 1, -1])
    )
    sums, differences = (
        output_maps("symmetric", geometry)[0],
        output_maps("antisymmetric", geometry)[0],
    )
    np.testing.assert_allclose(sums @ roll, 0.0, atol=1e-15)
    np.testing.assert_allclose(differences @ heave, 0.0, atol=1e-15)
    np.testing.assert_allclose(differences @ pitch, 0.0, atol=1e-15)
    for space in ("symmetric", "antisymmetric"):
        w, p = output_maps(space, geometry)
        np.testing.assert_allclose(w @ p, np.eye(2), atol=1e-15)


@functools.cache
def _body_modes_of_20_drives() -> dict[str, np.ndarray]:
    """(frequency error, damping error, MAC) of bounce and pitch from BODY on seeds 0-19."""
    truth = modes_by_label(presets.paper())
    found: dict[str, list[tuple[float, float, float]]] = {"bounce": [], "pitch": []}
    for seed in range(20):
        acc = simulate_drive(presets.paper(), duration_s=120, noise=0.01, seed=seed).acc
        for mode in identify(acc, 200.0, bands=(BODY,)).modes:
            np.testing.assert_allclose(mode.shape[0], mode.shape[1], rtol=1e-9)  # left = right
            label = ("bounce", "pitch")[int(np.argmax(rigid_body_shares(mode.shape)[0, :2]))]
            ref = truth[label]
            found[label].append(
                (
                    mode.f_hz / ref.f_hz - 1,
                    mode.zeta / ref.zeta - 1,
                    mac(real_shape(mode.shape), np.array(list(ref.shape.values()))),
                )
            )
    return {label: np.array(rows) for label, rows in found.items()}


@pytest.mark.parametrize("label", ["bounce", "pitch"])
def test_bounce_and_pitch_meet_the_detection_damping_and_shape_targets(label: str) -> None:
    # Issue #3 on 20 drives of 120 s (paper car, class B, 40 km/h, 1 % noise):
    # found in at least 95 %, median damping error within 20 %, median MAC at
    # least 0.95. Measured: found 20/20 each, damping 8.8 / 12.1 %, MAC 0.960 / 0.968.
    rows = _body_modes_of_20_drives()[label]
    assert len(rows) >= 19
    assert np.median(np.abs(rows[:, 1])) < 0.20
    assert np.median(rows[:, 2]) >= 0.95


@pytest.mark.xfail(strict=True, reason="issue #3: body frequencies 3.0 % off (median), not 2 %")
@pytest.mark.parametrize("label", ["bounce", "pitch"])
def test_bounce_and_pitch_meet_the_frequency_target(label: str) -> None:
    # Measured on these drives: 3.0 % (bounce) and 3.1 % (pitch); on 100 drives
    # 2.6 % and 3.8 % (benchmarks/ssi_accuracy.py). Strict: passing would be news.
    assert np.median(np.abs(_body_modes_of_20_drives()[label][:, 0])) < 0.02


def test_roll_is_found_in_the_left_right_differences() -> None:
    # In the corner channels corner-space SSI found the weakly excited, heavily
    # damped roll (1.63 Hz, zeta 0.31) in 70-75 % of 120 s drives at 40 km/h; in
    # the left-right differences (ROLL, antisymmetric space) in 40 of 40, median
    # frequency error 8 %. Required here: 9 of 10 drives, median error below 15 %,
    # every shape a pure roll (the differences hold no heave or pitch).
    truth = modes_by_label(presets.paper())["roll"]
    errors = []
    for seed in range(10):
        acc = simulate_drive(presets.paper(), duration_s=120, noise=0.01, seed=seed).acc
        modes = identify(acc, 200.0, bands=(ROLL,)).modes
        assert len(modes) <= 1
        if modes:
            assert rigid_body_shares(modes[0].shape)[0, 2] > 0.95
            errors.append(abs(modes[0].f_hz / truth.f_hz - 1))
    assert len(errors) >= 9
    assert np.median(errors) < 0.15


def test_cva_weighting_would_put_the_roll_further_off_at_highway_speed() -> None:
    # Why ROLL stays unweighted although CVA scatters less on one mode under white
    # noise (the test above): on the road the roll at 90 km/h came out worse. On
    # these 10 drives of 120 s, identified alone (no sensor gains): 2.5 % off
    # unweighted, 3.0 % with CVA (100 drives: 2.4 and 4.7 %).
    truth = modes_by_label(presets.paper())["roll"]
    errors: dict[str, list[float]] = {"none": [], "cva": []}
    for seed in range(10):
        acc = simulate_drive(
            presets.paper(), speed_kmh=90, duration_s=120, noise=0.01, seed=seed
        ).acc
        for weighting, found in errors.items():
            band = dataclasses.replace(ROLL, weighting=weighting)
            found.extend(
                abs(m.f_hz / truth.f_hz - 1) for m in identify(acc, 200.0, bands=(band,)).modes
            )
    assert ROLL.weighting == "none" and len(errors["cva"]) == len(errors["none"]) == 10
    assert np.median(errors["cva"]) > np.median(errors["none"])


def test_skipping_the_first_lags_takes_out_most_of_the_roll_damping_bias() -> None:
    # The left-right difference of the road heights is a coloured input (corner
    # near 2 Hz at 40 km/h), so the first lags hold its decay on top of the roll's
    # and the roll comes out too lightly damped: on these 10 drives the median
    # damping error is -24 % with every lag and -12 % with the first 0.2 s
    # skipped (100 drives: -27 % and -15 %). The bound 0.2 is the damping
    # target; the comparison needs a clear gap.
    truth = modes_by_label(presets.paper())["roll"]
    errors: dict[float, list[float]] = {0.0: [], ROLL.lag_offset_s: []}
    for seed in range(10):
        acc = simulate_drive(presets.paper(), duration_s=120, noise=0.01, seed=seed).acc
        for offset, found in errors.items():
            modes = identify(
                acc, 200.0, bands=(dataclasses.replace(ROLL, lag_offset_s=offset),)
            ).modes
            found.extend(m.zeta / truth.zeta - 1 for m in modes)
    with_offset, without = np.abs(errors[ROLL.lag_offset_s]), np.abs(errors[0.0])
    assert ROLL.lag_offset_s > 0 and len(with_offset) >= 9
    assert np.median(with_offset) < 0.2
    assert np.median(with_offset) < 0.7 * np.median(without)


def _with_resonance(acc: np.ndarray, f_hz: float, zeta: float, shape: np.ndarray) -> np.ndarray:
    """``acc`` (at 200 Hz) plus a narrow-band process, white noise through one resonance
    of ``f_hz`` and ``zeta``, in the corner pattern ``shape``."""
    fs_hz = 200.0
    r = np.exp(-zeta * 2 * np.pi * f_hz / fs_hz)
    theta = 2 * np.pi * f_hz * np.sqrt(1 - zeta**2) / fs_hz
    x = lfilter(
        [1.0],
        [1.0, -2 * r * np.cos(theta), r**2],
        np.random.default_rng(7).standard_normal(len(acc)),
    )
    return acc + np.outer(x / x.std() * 0.3 * acc.std(), shape)


@pytest.mark.parametrize("zeta_min, rejected", [(WHEEL.criteria.zeta_min, True), (0.0, False)])
def test_wheel_band_rejects_a_lightly_damped_road_feature(zeta_min: float, rejected: bool) -> None:
    # A narrow feature of a road's input makes a lightly damped pole that output-only
    # SSI cannot tell from a mode (before the wheel band's damping floor, a pole at
    # 19.3 Hz with zeta 0.04, stable over 10 orders, in one drive of the default
    # study was labelled wheel_fl). Here such a process, in the front-left wheel's
    # corner pattern at 30 % of the record's RMS, is added to a drive. SSI finds it
    # at every order; with the floor (zeta_min 0.1) none of its poles is physical
    # and the four wheel modes stay at the wheel hop (< 13 Hz); without the floor
    # (the test's control) its poles count as physical.
    from features.analysis import analyse

    acc = simulate_drive(presets.paper(), duration_s=120.0, noise=0.01, seed=2).acc
    acc = _with_resonance(acc, 19.3, 0.04, BodyGeometry().wheel_templates()[0])
    criteria = dataclasses.replace(WHEEL.criteria, zeta_min=zeta_min)
    analysis = analyse(
        acc, 200.0, bands=(BODY, ROLL, dataclasses.replace(WHEEL, criteria=criteria))
    )
    st = analysis.identification.rigid_band().stabilization
    light = (st.f_hz > 18.5) & (st.f_hz < 20.0) & (st.zeta < 0.1)
    assert light.sum() >= 10
    assert bool(st.physical[light].any()) is not rejected
    hops = [m.f_hz for m in analysis.modes if m.label is not None and m.label.startswith("wheel")]
    assert len(hops) == 4 and max(hops) < 13.0


@pytest.mark.parametrize("space", ["corner", "wheel", "symmetric", "antisymmetric"])
def test_band_output_count_is_that_of_its_output_map(space: str) -> None:
    band = dataclasses.replace(BODY, space=space)
    maps = output_maps(space, BodyGeometry())
    assert band.n_outputs(4) == (4 if maps is None else maps[0].shape[0])
    assert band.n_outputs(3) == 3


def test_correlation_estimates_against_explicit_sums() -> None:
    # output_correlations: every lag over the same n - max_lag pairs; biased_correlations:
    # all n - k pairs over n, whose block Toeplitz matrix is positive semi-definite.
    from features.ssi import _cva_factor, biased_correlations, output_correlations

    y = np.array([[1.0, 0.0], [2.0, 1.0], [0.0, -1.0], [-1.0, 3.0], [2.0, 2.0]])
    n, max_lag = len(y), 2
    same = [
        sum(np.outer(y[t + k], y[t]) for t in range(n - max_lag)) / (n - max_lag) for k in range(3)
    ]
    np.testing.assert_allclose(output_correlations(y, max_lag), same)
    biased = [sum(np.outer(y[t + k], y[t]) for t in range(n - k)) / n for k in range(3)]
    np.testing.assert_allclose(biased_correlations(y, max_lag), biased)
    short = np.random.default_rng(2).standard_normal((12, 2))
    _cva_factor(biased_correlations(short, 5), 6)  # Cholesky of a PSD Toeplitz: no error


def test_lags_past_the_toeplitz_matrix_do_not_enter_g() -> None:
    """With a lag offset ``G`` is fitted to lags ``k0 + 1 ... k0 + 2 i - 1`` only."""
    r = _exact_correlations(40)
    spoiled = r.copy()
    spoiled[23:] += np.random.default_rng(0).standard_normal(spoiled[23:].shape) * np.abs(r).max()
    model = ssi_cov_from_correlations(spoiled, FS_HZ, block_rows=10, orders=(6,), lag_offset=3)
    rebuilt = model.models[0].C @ model.models[0].G
    np.testing.assert_allclose(rebuilt, r[1], rtol=1e-6, atol=1e-9 * np.abs(r[1]).max())


def test_rigid_body_shares_of_a_known_mix() -> None:
    # (1.5, 1.5, 0.5, 0.5) = heave + pitch / 2 in corner units: energy shares 4 : 1.
    np.testing.assert_allclose(
        rigid_body_shares(np.array([1.5, 1.5, 0.5, 0.5]))[0], [0.8, 0.2, 0, 0], atol=1e-12
    )
