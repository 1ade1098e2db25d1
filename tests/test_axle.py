"""Axle forces, their statistics and the rigid-body gain self-calibration."""

import itertools

import numpy as np
import pytest
from scipy.signal import csd

from features.analysis import analyse
from features.axle import (
    SPECTRAL_BANDS_HZ,
    WELCH_SEGMENT_S,
    axle_forces,
    axle_summary,
    band_statistics,
    resonance,
)
from features.gains import relative_gains
from features.preprocess import BODY, WHEEL, BodyGeometry, band_signal, remove_trend
from features.vector import SCHEMA, feature_vector
from generator import modes_by_label, presets, simulate_drive
from generator.model import state_space

FS = 200.0


def _response(ss, f_hz):
    s = 2j * np.pi * f_hz
    return ss.C @ np.linalg.solve(s * np.eye(ss.A.shape[0]) - ss.A, ss.B) + ss.D


ASYMMETRIC = {
    "cg_to_front_m": 1.2,
    "cg_to_rear_m": 1.6,
    "half_track_front_m": 0.76,
    "half_track_rear_m": 0.66,
}
"""A car whose lever arms and tracks differ front to rear, so that a swapped one shows."""


@pytest.mark.parametrize("asymmetric", [False, True])
@pytest.mark.parametrize("f_hz", [1.0, 8.0, 11.0, 17.0])
def test_axle_forces_are_the_suspension_forces(f_hz, asymmetric):
    # Reference: the model's own suspension deflections d = z_s - z_u, so the force
    # on the body at each corner is -(k d + c d'); the roll moment is
    # w_f/2 (F_fl - F_fr) + w_r/2 (F_rl - F_rr). The body's equations of motion
    # make the axle forces of the corner accelerations exact at any frequency
    # (a rigid body): tolerance 1e-9 relative, round-off only.
    params = presets.paper().replace(**(ASYMMETRIC if asymmetric else {}))
    geometry = BodyGeometry.of(params)
    ss = state_space(params, outputs=("body_acc", "susp_defl"))
    h = _response(ss, f_hz)
    acc, defl = h[:4], h[4:]
    k, c = np.array(params.spring_n_per_m), np.array(params.damper_ns_per_m)
    force = -(k + 2j * np.pi * f_hz * c)[:, None] * defl
    tf, tr = params.half_track_front_m, params.half_track_rear_m
    expected = np.vstack(
        [
            force[0] + force[1],
            force[2] + force[3],
            (tf * (force[0] - force[1]) + tr * (force[2] - force[3])) / (0.5 * (tf + tr)),
        ]
    )
    got = (axle_forces(acc.T.real, geometry) + 1j * axle_forces(acc.T.imag, geometry)).T
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("speed_kmh", [40.0, 100.0])
def test_axle_modes_track_the_wheel_hop_at_any_speed(speed_kmh):
    # Corner-space SSI of the wheel band loses the front wheel hop at speed (the
    # rear wheels' delayed road); the axle forces do not. Five 60 s drives, 1 %
    # noise: median within 2 % of the model's front and rear wheel-hop poles
    # (single drives scatter by about 1.5 % front, 3 % rear).
    ref = modes_by_label(presets.paper())
    front, rear = [], []
    for seed in range(5):
        acc = simulate_drive(
            presets.paper(), speed_kmh=speed_kmh, duration_s=60, noise=0.01, seed=seed
        ).acc
        summary = axle_summary(band_signal(remove_trend(acc), FS, WHEEL), FS)
        assert summary.front is not None and summary.rear is not None
        front.append(summary.front.f_hz)
        rear.append(summary.rear.f_hz)
    assert np.median(front) == pytest.approx(ref["wheel_fl"].f_hz, rel=0.02)
    assert np.median(rear) == pytest.approx(ref["wheel_rl"].f_hz, rel=0.02)


def _resonance(params, speed_kmh, seed, road_class="B"):
    acc = simulate_drive(
        params, speed_kmh=speed_kmh, road_class=road_class, duration_s=60, noise=0.01, seed=seed
    ).acc
    return resonance(axle_forces(band_signal(remove_trend(acc), FS, WHEEL)), FS)


def test_axle_resonance_shows_a_loss_common_to_all_four_tyres():
    # All four tyres 25 % low leave every ratio between the axles unchanged; the
    # wheel hops fall (the paper car's tyre law: stiffness -18 %, the model's hop
    # frequencies -8.4 % front, -8.7 % rear). Healthy drives at 40-110 km/h on roads
    # A-C: centroids within 1.5 % of each other (measured 1.3 %; 1 % scatter on the
    # wide fleet); the deflated car's lie more than 3 % below on both axles (measured
    # 6.6 % and 7.1 %), its fitted resonances too (10 %).
    car = presets.paper()
    healthy = np.array(
        [_resonance(car, v, seed, c) for v, seed, c in ((40, 0, "A"), (70, 1, "B"), (110, 2, "C"))]
    )
    low = np.array([_resonance(car.replace(deflation_pct=(25.0,) * 4), 70, 3)])
    centroid, fitted = healthy[..., 0], healthy[..., 1]
    assert np.all(centroid.max(axis=0) / centroid.min(axis=0) - 1 < 0.015)
    assert np.all(low[..., 0] / centroid.min(axis=0) - 1 < -0.03)
    assert np.all(low[..., 1] / fitted.mean(axis=0) - 1 < -0.03)


def test_relative_gains_are_recovered_and_divided_out():
    # Gains of -3 ... +4 % on the four channels: the rigid-body constraint gives
    # them back (relative, geometric mean 1) within 0.2 % on a 60 s drive with 1 %
    # noise (over the randomised fleet the error's standard deviation is 0.04 %),
    # and the features then match those of the exact sensors: balance within
    # 0.01 dB, where the uncorrected gains shift it by 0.13 dB (front gains 1.005,
    # rear 0.99 on average: 20 log10(1.005 / 0.99)).
    gains = np.array([0.97, 1.04, 1.0, 0.98])
    drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=4)
    measured = drive.acc * gains
    estimate = relative_gains(band_signal(remove_trend(measured), FS, WHEEL))
    relative = gains / np.exp(np.mean(np.log(gains)))
    np.testing.assert_allclose(estimate, relative, rtol=2e-3)
    exact = analyse(drive.acc, FS).axle.balance_db
    assert analyse(measured, FS).axle.balance_db == pytest.approx(exact, abs=0.01)
    raw = analyse(measured, FS, self_calibrate=False).axle.balance_db
    assert abs(raw - exact) > 0.1


def test_energy_shares_and_rms_are_those_of_exact_sensors_once_the_gains_are_divided_out():
    # Gains 0.85 / 1.2 / 1.2 / 0.85 (ratio 1.41, inside MAX_GAIN_RATIO) raise the
    # record's total variance by about 8 %. The modes' variances and the total both
    # come from the calibrated record, so every share stays within 0.1 points of the
    # exact sensors' (measured: at most 0.03) and the RMS within 0.5 % of the exact
    # one times the gains' geometric mean, the scale no relative calibration can
    # know (the gains are recovered within 0.2 %). Dividing the gains out of the
    # bands only would put the shares several percent low.
    gains = np.array([0.85, 1.2, 1.2, 0.85])
    drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=4)
    exact = analyse(drive.acc, FS)
    calibrated = analyse(drive.acc * gains, FS)
    shares = {m.label: m.energy_pct for m in exact.modes if m.label}
    assert len(shares) == 7
    for mode in calibrated.modes:
        if mode.label:
            assert mode.energy_pct == pytest.approx(shares[mode.label], abs=0.1), mode.label
    assert calibrated.residual_pct == pytest.approx(exact.residual_pct, abs=0.2)
    scale = np.exp(np.mean(np.log(gains)))
    np.testing.assert_allclose(calibrated.rms, exact.rms * scale, rtol=5e-3)


def test_exact_sensors_on_a_car_with_unequal_tracks_keep_unit_gains():
    # With half tracks 0.76 m (front) and 0.72 m (rear) the rigid-body constraint
    # is (t_r, -t_r, -t_f, t_f), not (1, -1, -1, 1): assuming equal tracks reads
    # exact sensors as +-2.7 % gains. With the car's geometry they stay within the
    # 0.2 % of the test above.
    car = presets.paper().replace(half_track_front_m=0.76, half_track_rear_m=0.72)
    geometry = BodyGeometry(half_track_front_m=0.76, half_track_rear_m=0.72)
    drive = simulate_drive(car, duration_s=60, noise=0.01, seed=2)
    y = band_signal(remove_trend(drive.acc), FS, WHEEL)
    np.testing.assert_allclose(relative_gains(y, geometry), 1.0, rtol=2e-3)
    assert np.max(np.abs(relative_gains(y) - 1.0)) > 0.02


@pytest.mark.parametrize(
    "mangle",
    [
        lambda y: y[:, [1, 0, 2, 3]],  # left and right front channels swapped
        lambda y: y * np.array([1.0, -1.0, 1.0, 1.0]),  # one sensor mounted upside down
        lambda y: np.random.default_rng(0).standard_normal(y.shape),  # not a rigid body
    ],
)
def test_implausible_gains_leave_the_record_as_measured(mangle):
    drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=1)
    y = mangle(band_signal(remove_trend(drive.acc), FS, WHEEL))
    assert relative_gains(y) is None


@pytest.mark.parametrize("wheel", ["fl", "rr"])
def test_band_statistics_show_a_deflation_above_the_wheel_hop(wheel):
    # Above the wheel hop the force a tyre passes grows with its stiffness; below
    # it the tyre is nearly rigid next to the suspension spring. Paired drives
    # (same roads, 1 % noise, 60 s, 40 km/h), healthy vs 40 % deflated, median of
    # three: the model effect is 1.3-1.8 dB in the balance and 0.2-0.4 in that
    # axle's side correlation in every band from 10 Hz up, about 0.2 dB in the
    # 5-8 Hz band below both hop frequencies. Thresholds at about two thirds of
    # the effect, and 0.5 dB below.
    params = presets.paper().with_deflation(**{wheel: 40.0})
    shift = []
    for seed in range(3):
        healthy = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=seed).acc
        faulty = simulate_drive(params, duration_s=60, noise=0.01, seed=seed).acc
        shift.append(analyse(faulty, FS).axle.bands - analyse(healthy, FS).axle.bands)
    shift = np.median(shift, axis=0)
    above = np.array(SPECTRAL_BANDS_HZ[:-1]) >= 10.0
    assert SPECTRAL_BANDS_HZ[:2] == (5.0, 8.0)
    axle_sign, side_sign = (-1, -1) if wheel == "fl" else (1, 1)
    side = shift[:, 1 if wheel[0] == "f" else 2]
    assert np.all(axle_sign * shift[above, 0] > 1.0)
    assert np.all(side_sign * side[above] > 0.14)
    assert abs(shift[0, 0]) < 0.5


def test_band_statistics_match_scipy_welch_cross_spectra():
    # Reference: scipy.signal.csd (Hann, half overlap, constant detrend) of the same
    # axle forces, summed over each band; the forces are high-passed, so the
    # detrending of the reference changes nothing in the bands. Round-off only.
    drive = simulate_drive(presets.paper().with_deflation(fl=30), duration_s=60, seed=1)
    forces = axle_forces(band_signal(remove_trend(drive.acc), FS, WHEEL))
    n = round(WELCH_SEGMENT_S * FS)
    f, s = csd(forces[:, :, None], forces[:, None, :], fs=FS, nperseg=n, axis=0)
    expected = []
    for lo, hi in itertools.pairwise(SPECTRAL_BANDS_HZ):
        cov = s[(f >= lo) & (f < hi)].sum(axis=0).real
        sd = np.sqrt(np.diag(cov))
        expected.append(
            [
                10 * np.log10(cov[0, 0] / cov[1, 1]),
                cov[0, 2] / sd[0] / sd[2],
                cov[1, 2] / sd[1] / sd[2],
            ]
        )
    np.testing.assert_allclose(band_statistics(forces, FS), expected, rtol=1e-9, atol=1e-12)


def test_without_a_wheel_band_the_axle_values_are_missing_and_masked():
    # Only the body band: no rigid-body band, hence no axle forces and no gains.
    # The axle modes' found masks must read 0 (not NaN), the values NaN.
    drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=0)
    analysis = analyse(drive.acc, FS, bands=(BODY,))
    assert analysis.axle is None
    values = dict(zip(SCHEMA.names, feature_vector(analysis), strict=True))
    assert values["front_axle.found"] == 0.0 and values["rear_axle.found"] == 0.0
    assert np.isnan(values["axle.balance_db"]) and np.isnan(values["axle_27_35hz.rear_side"])
    assert np.isnan(values["gain_fl"])


def test_the_feature_vector_puts_every_value_under_its_name():
    # Read back by name against the analysis' own JSON views, which key the channels and
    # the axle bands independently of the vector's layout: a deflated front-left tyre
    # makes the shapes and the band statistics asymmetric, so a permutation shows.
    drive = simulate_drive(presets.paper().with_deflation(fl=30), duration_s=60, noise=0.01, seed=3)
    analysis = analyse(drive.acc, 200.0)
    vector = dict(zip(SCHEMA.names, feature_vector(analysis), strict=True))
    modes = {m.label: m.to_dict() for m in analysis.modes if m.label is not None}
    assert len(modes) >= 5
    for label, mode in modes.items():
        assert vector[f"{label}.found"] == 1.0
        for q in ("f_hz", "zeta", "energy_pct"):
            assert vector[f"{label}.{q}"] == mode[q], (label, q)
        for corner, value in mode["shape"].items():
            assert vector[f"{label}.shape_{corner}"] == value, (label, corner)
    axle = analysis.axle.to_dict()
    for band in axle["bands"]:
        name = f"axle_{band['f_lo_hz']:g}_{band['f_hi_hz']:g}hz"
        for q in ("balance_db", "front_side", "rear_side"):
            assert vector[f"{name}.{q}"] == band[q], (name, q)
    for q in ("balance_db", "front_side", "rear_side"):
        assert vector[f"axle.{q}"] == axle[q]
    assert vector["front_axle.f_hz"] == axle["front"]["f_hz"]


def test_gains_have_geometric_mean_one_and_a_blurred_constraint_gives_none():
    # The exact mean: the product of the four gains is 1 to rounding (the arithmetic
    # mean would leave it 3e-4 off for these gains). And a null direction that does not
    # stand out: rigid-body motion plus isotropic noise keeps the warp eigenvector exact,
    # but its eigenvalue is a third of the next one, beyond MAX_NULL_RATIO (0.05).
    from features.gains import MAX_NULL_RATIO

    gains = np.array([0.97, 1.04, 1.0, 0.98])
    drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=4)
    estimate = relative_gains(band_signal(remove_trend(drive.acc * gains), FS, WHEEL))
    assert np.prod(estimate) == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(0)
    q = rng.standard_normal((20000, 3)) * [1.0, 0.5, 0.3]
    rigid = q @ BodyGeometry().corner_matrix().T
    blurred = rigid + 0.3 * rng.standard_normal(rigid.shape)
    eigenvalues = np.linalg.eigvalsh(np.cov(blurred, rowvar=False))
    assert eigenvalues[0] > MAX_NULL_RATIO * eigenvalues[1]
    assert relative_gains(blurred) is None
    assert relative_gains(rigid + 0.01 * rng.standard_normal(rigid.shape)) is not None
