"""Nonlinear dampers, tyre lift-off and the sensor chain against independent references."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from generator import ParameterError, RoadSpec, SensorSpec, presets, simulate_drives
from generator.model import StateSpace, matrices, state_space, transfer_function
from generator.nonlinear import (
    LIFTOFF_WIDTH,
    DamperSpec,
    correction,
    damper_rate_rms,
    equivalent_linear,
    static_tyre_loads,
)
from generator.road import draw_phasors, track_weights

FS = 200.0
OUTPUTS = ("body_acc", "wheel_acc", "susp_defl")
FIXTURE = Path(__file__).parent / "data" / "drives_2026_12_21.npz"


def _fixture_drives(**new_effects_off):
    return simulate_drives(
        presets.paper().with_deflation(fl=20),
        2,
        road=RoadSpec("C", 70),
        sensors=SensorSpec(noise=0.01, gain=(1, 1.02, 0.98, 1), highpass_hz=0.3, **new_effects_off),
        duration_s=4,
        outputs=("wheel_acc", "susp_defl"),
        seed=7,
        **({"dampers": DamperSpec()} if new_effects_off else {}),
    )


def test_with_every_new_effect_off_drives_are_todays():
    # The fixture was written by the simulator before the nonlinear dampers and the
    # new sensor effects existed (2026-12-21). Bit for bit on the machine that made
    # it; 1e-12 leaves room for another CPU's BLAS kernels, while any change of
    # physics or of the random stream moves samples by 1e-3 or more.
    today = np.load(FIXTURE)
    off = {"noise_mps2": 0.0, "drift_mps2": 0.0, "lsb_mps2": 0.0, "full_scale_mps2": np.inf}
    explicit, default = _fixture_drives(**off), _fixture_drives()
    for a, b in zip(explicit, default, strict=True):
        assert np.array_equal(a.acc, b.acc)
        assert np.array_equal(a.outputs["susp_defl"], b.outputs["susp_defl"])
    acc = np.stack([d.acc for d in default])
    np.testing.assert_allclose(acc, today["acc"], rtol=0, atol=1e-12 * np.abs(acc).max())
    defl = np.stack([d.outputs["susp_defl"] for d in default])
    np.testing.assert_allclose(defl, today["susp_defl"], rtol=0, atol=1e-12 * np.abs(defl).max())


def _road(road, n, n_drives=1, seed=0, params=None):
    params = params or presets.paper()
    track = params.half_track_front_m + params.half_track_rear_m
    w = track_weights(road, n, FS, params.wheelbase_m, track)
    return np.einsum("fji,bif->bjf", w, draw_phasors(np.random.default_rng(seed), n_drives, n))


def _linear_outputs(params, spectra, n):
    f = np.fft.rfftfreq(n, 1.0 / FS)
    h = transfer_function(state_space(params, outputs=OUTPUTS, inputs="road_disp"), f)
    return np.fft.irfft(np.einsum("fpm,bmf->bpf", h, spectra), n=n, axis=-1)


@dataclass(frozen=True)
class _WeakerDamper:
    """A linear 'departure' (dampers 30 % weaker): the exact answer is a linear car."""

    linear: bool = False
    tyre_liftoff: bool = False

    def departure(self, c, v):
        return -0.3 * c * v


def test_time_domain_path_reproduces_the_linear_simulator():
    # Driving the correction with a linear departure makes the answer exact: the car
    # with 0.7 c. Stated error of the path (generator/nonlinear.py): RMS 1e-4 of each
    # output's RMS at 3 substeps; the worst sample 1e-3.
    car = presets.paper()
    n = 1200
    spectra = _road(RoadSpec("C", 60), n, n_drives=2)
    nominal = _linear_outputs(car, spectra, n)
    weaker = car.replace(damper_ns_per_m=tuple(0.7 * c for c in car.damper_ns_per_m))
    exact = _linear_outputs(weaker, spectra, n)
    path = nominal + correction(car, _WeakerDamper(), spectra, n, FS, outputs=OUTPUTS)
    scale = exact.std(axis=-1)
    rms_error = np.sqrt(np.mean((path - exact) ** 2, axis=-1)) / scale
    worst = np.abs(path - exact).max(axis=-1) / scale
    assert rms_error.max() < 1e-4, rms_error.max()
    assert worst.max() < 1e-3, worst.max()
    assert (np.abs(exact - nominal).max(axis=-1) / scale).min() > 0.05  # a real change


def _newton_rhs(params, dampers, road_at):
    """The car's equations of motion written per corner, with the nonlinear forces."""
    l1, l2 = params.cg_to_front_m, params.cg_to_rear_m
    tf, tr = params.half_track_front_m, params.half_track_rear_m
    lever = np.array([-l1, -l1, l2, l2])
    side = np.array([tf, -tf, tr, -tr])
    k_s, c_s = np.array(params.spring_n_per_m), np.array(params.damper_ns_per_m)
    k_t = np.array(params.tyre_stiffness_actual_n_per_m)
    c_t = np.array(params.tyre_damping_actual_ns_per_m)
    m_u = np.array(params.unsprung_mass_kg)
    g = 9.80665
    load = g * (params.sprung_mass_kg * np.array([l2, l2, l1, l1]) / (l1 + l2) / 2 + m_u)
    eps = LIFTOFF_WIDTH * load

    def rhs(t, x):
        zs, th, ph, zu = x[0], x[1], x[2], x[3:7]
        vs, om, rl, vu = x[7], x[8], x[9], x[10:14]
        z, zd = road_at(t)
        corner_v = vs + lever * om + side * rl
        defl = zs + lever * th + side * ph - zu
        strut = k_s * defl + dampers.force(c_s, corner_v - vu)
        tyre = load + k_t * (z - zu) + c_t * (zd - vu)
        if dampers.tyre_liftoff:
            tyre = eps * np.logaddexp(0.0, tyre / eps)
        acc = np.empty(7)
        acc[0] = -strut.sum() / params.sprung_mass_kg
        acc[1] = -(lever * strut).sum() / params.pitch_inertia_kgm2
        acc[2] = -(side * strut).sum() / params.roll_inertia_kgm2
        acc[3:] = (strut + tyre - load) / m_u
        return np.concatenate([x[7:], acc])

    return rhs


def _solve_ivp_reference(params, dampers, spectra, n, warmup_s):
    """Outputs of the nonlinear car from scipy's DOP853 on the road as a sum of cosines."""
    f = np.fft.rfftfreq(n, 1.0 / FS)
    weight = np.full(f.size, 2.0 / n)
    weight[0] = 1.0 / n  # irfft's DC bin (the road's Nyquist bin is empty)

    def road_at(t):
        phase = spectra[0] * (weight * np.exp(2j * np.pi * f * t))
        return phase.real.sum(axis=-1), (phase * (2j * np.pi * f)).real.sum(axis=-1)

    # Start where the time-domain path starts: the linear car's state warmup_s early.
    ss = state_space(params)
    to_state = StateSpace(ss.A, ss.B, np.eye(14), np.zeros((14, 8)), "road_disp_vel", ("x",))
    u = np.concatenate([spectra[0], spectra[0] * (2j * np.pi * f)])
    x_spectra = np.einsum("fpm,mf->pf", transfer_function(to_state, f), u)
    x0 = (x_spectra * weight * np.exp(-2j * np.pi * f * warmup_s)).real.sum(axis=-1)
    rhs = _newton_rhs(params, dampers, road_at)
    t = np.arange(n) / FS
    sol = solve_ivp(rhs, (-warmup_s, t[-1]), x0, "DOP853", t_eval=t, rtol=1e-10, atol=1e-12)
    acc = np.array([rhs(ti, xi)[7:] for ti, xi in zip(sol.t, sol.y.T, strict=True)])
    m = matrices(params)
    defl = m.G @ sol.y[:7] - sol.y[3:7]
    return np.concatenate([(acc @ m.G.T).T, acc[:, 3:].T, defl])


@pytest.mark.parametrize(
    ("road", "dampers"),
    [
        (RoadSpec("C", 60), DamperSpec(rebound_ratio=2.0, knee_mps=0.15, blowoff_slope=0.3)),
        (RoadSpec("E", 90), DamperSpec(rebound_ratio=1.5, tyre_liftoff=True)),
    ],
)
def test_nonlinear_drive_matches_solve_ivp(road, dampers):
    # Independent reference: the corner-by-corner equations above, integrated by
    # DOP853 at rtol 1e-10 on the road evaluated as its cosines. Stated error of the
    # path: RMS 1e-4 of each output's RMS, worst sample 2e-3 (damper rates crossing
    # the 0.03 m/s change-over, a tyre leaving the road, cost the Runge-Kutta
    # steps their order there).
    car = presets.paper()
    n, warmup_s = 600, 2.0
    spectra = _road(road, n, seed=3)
    reference = _solve_ivp_reference(car, dampers, spectra, n, warmup_s)
    linear = _linear_outputs(car, spectra, n)[0]
    path = linear + correction(car, dampers, spectra, n, FS, outputs=OUTPUTS, warmup_s=warmup_s)[0]
    scale = reference.std(axis=-1)
    rms_error = np.sqrt(np.mean((path - reference) ** 2, axis=-1)) / scale
    assert rms_error.max() < 1e-4, rms_error.max()
    assert (np.abs(path - reference).max(axis=-1) / scale).max() < 2e-3
    # ... and the nonlinearity matters: the linear car is far off.
    assert (np.abs(linear - reference).max(axis=-1) / scale).max() > 0.1


def test_lifted_tyres_carry_no_force():
    # On road E at 90 km/h the paper car's linear tyres would pull the wheels down
    # (total force below zero); with lift-off the wheel is in free flight then.
    car = presets.paper()
    n = 2000
    spectra = _road(RoadSpec("E", 90), n, seed=1)
    linear = _linear_outputs(car, spectra, n)[0]
    loads = static_tyre_loads(car)
    m_u = np.array(car.unsprung_mass_kg)
    # Linear tyre force from Newton's law on the wheel: m_u a = F_tyre - F_strut.
    assert loads.sum() == pytest.approx(9.80665 * (car.sprung_mass_kg + m_u.sum()))
    lift = DamperSpec(tyre_liftoff=True)
    out = linear + correction(car, lift, spectra, n, FS, outputs=OUTPUTS)[0]
    defl, wheel_acc = out[8:12], out[4:8]
    c_s, k_s = np.array(car.damper_ns_per_m), np.array(car.spring_n_per_m)
    rate = np.gradient(defl, 1 / FS, axis=-1)
    strut = k_s[:, None] * defl + c_s[:, None] * rate
    tyre = m_u[:, None] * wheel_acc - strut + loads[:, None]
    lin_strut = k_s[:, None] * linear[8:12] + c_s[:, None] * np.gradient(linear[8:12], 1 / FS, -1)
    lin_tyre = m_u[:, None] * linear[4:8] - lin_strut + loads[:, None]
    assert lin_tyre.min() < -0.2 * loads.min()  # the linear tyre pulls
    assert tyre.min() > -0.03 * loads.min()  # the lifting one does not (gradient error)


def test_damper_characteristic_has_its_stated_coefficients_and_knee():
    c = 1500.0
    # Beyond the 0.03 m/s change-over (tanh(5) = 0.9999): 2/3 c in compression and
    # 4/3 c in rebound, mean c and ratio 2.
    asym = DamperSpec(rebound_ratio=2.0)
    np.testing.assert_allclose(
        asym.force(c, np.array([-0.15, 0.15])) / 0.15, [-c * 2 / 3, c * 4 / 3], rtol=1e-4
    )
    # Digressive: slope c through zero, 0.4 c far above the 0.2 m/s knee.
    spec = DamperSpec(knee_mps=0.2, blowoff_slope=0.4)
    assert np.gradient(spec.force(c, np.array([0.0, 1e-5])), 1e-5)[0] == pytest.approx(c, rel=1e-6)
    high = np.gradient(spec.force(c, np.array([2.0, 2.0001])), 1e-4)[0]
    assert high == pytest.approx(0.4 * c, rel=1e-3)
    assert spec.force(c, np.array([0.5]))[0] < c * 0.5
    assert DamperSpec().linear and not spec.linear
    assert not DamperSpec(tyre_liftoff=True).linear
    assert DamperSpec(knee_mps=0.1).linear  # a knee with slope 1 changes nothing
    v = np.linspace(-1, 1, 101)
    np.testing.assert_array_equal(DamperSpec().force(c, v), c * v)


@pytest.mark.parametrize(
    "change",
    [
        {"rebound_ratio": 0.9},
        {"rebound_ratio": 3.5},
        {"knee_mps": 0.0},
        {"blowoff_slope": 0.0},
        {"blowoff_slope": 1.2},
        {"transition_mps": -1.0},
    ],
)
def test_bad_damper_parameters_are_refused(change):
    with pytest.raises(ParameterError, match=next(iter(change))):
        DamperSpec(**change)


def test_asymmetry_alone_leaves_the_equivalent_damping_at_the_mean():
    car = presets.paper()
    eq = equivalent_linear(car, DamperSpec(rebound_ratio=2.0), RoadSpec("B", 60))
    np.testing.assert_allclose(eq.damper_ns_per_m, car.damper_ns_per_m, rtol=1e-9)


def test_equivalent_linear_car_matches_the_time_domain_drive():
    # A digressive damper on road C at 60 km/h works 30 % above its knee; the
    # equivalent car must carry the drive's damper-rate RMS and body-acceleration
    # power within 5 % (the band-power target). The linear car is further off.
    car = presets.paper()
    road = RoadSpec("C", 60)
    dampers = DamperSpec(rebound_ratio=1.5, knee_mps=0.15, blowoff_slope=0.4)
    nl = simulate_drives(car, 4, road=road, dampers=dampers, duration_s=30, seed=5)
    eq_car = equivalent_linear(car, dampers, road, duration_s=30)
    eq = simulate_drives(eq_car, 4, road=road, duration_s=30, seed=5)
    lin = simulate_drives(car, 4, road=road, duration_s=30, seed=5)

    def power(drives):
        return np.mean([np.var(d.acc, axis=0) for d in drives], axis=0)

    assert np.abs(power(eq) / power(nl) - 1).max() < 0.05
    assert np.abs(power(lin) / power(nl) - 1).max() > 0.08
    rms = damper_rate_rms(eq_car, road, FS, 6000)
    drive = simulate_drives(
        car, 4, road=road, dampers=dampers, duration_s=30, outputs=("susp_defl",), seed=5
    )
    measured = np.sqrt(
        np.mean([np.var(np.gradient(d.outputs["susp_defl"], 1 / FS, axis=0), 0) for d in drive], 0)
    )
    np.testing.assert_allclose(measured, rms, rtol=0.05)


def test_absolute_noise_drift_clipping_and_quantisation():
    car = presets.paper()
    base = dict(duration_s=60, seed=2)
    clean = simulate_drives(car, 1, **base)[0].acc
    noisy = simulate_drives(car, 1, sensors=SensorSpec(noise_mps2=0.05), **base)[0].acc
    np.testing.assert_allclose((noisy - clean).std(axis=0), 0.05, rtol=0.03)
    drift = simulate_drives(car, 1, sensors=SensorSpec(drift_mps2=0.2), **base)[0].acc - clean
    np.testing.assert_allclose(drift.std(axis=0), 0.2, rtol=1e-6)
    # 1/f: equal power per octave, so the 0.1-1 Hz decade holds as much as 1-10 Hz.
    f = np.fft.rfftfreq(drift.shape[0], 1 / FS)
    p = np.abs(np.fft.rfft(drift, axis=0)) ** 2
    low = p[(f >= 0.1) & (f < 1)].sum()
    high = p[(f >= 1) & (f < 10)].sum()
    assert low / high == pytest.approx(1.0, rel=0.1)
    full_scale, lsb = 0.8, 0.01
    adc = SensorSpec(lsb_mps2=lsb, full_scale_mps2=full_scale)
    read = simulate_drives(car, 1, sensors=adc, **base)[0].acc
    assert np.abs(read).max() == pytest.approx(full_scale)
    assert np.abs(clean).max() > full_scale  # the clip was exercised
    np.testing.assert_allclose(read / lsb, np.rint(read / lsb), atol=1e-9)
    inside = np.abs(clean) < full_scale - lsb
    assert np.abs(read - clean)[inside].max() <= lsb / 2 + 1e-12


@pytest.mark.parametrize(
    "change",
    [
        {"noise_mps2": -0.1},
        {"drift_mps2": np.nan},
        {"lsb_mps2": -1.0},
        {"full_scale_mps2": 0.0},
        {"lsb_mps2": 1.0, "full_scale_mps2": 0.5},
    ],
)
def test_bad_sensor_parameters_are_refused(change):
    with pytest.raises(ParameterError):
        SensorSpec(**change)
