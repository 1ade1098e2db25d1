"""The vehicle model against the paper's Tables 1 and 2 and basic physics."""

import numpy as np
import pytest

from generator import ParameterError, modal_analysis, modes_by_label, presets
from generator.modal import LABELS, undamped_frequencies_hz
from generator.model import matrices

# Table 2 of the paper: undamped natural frequency (Hz) and damping ratio per mode.
TABLE2 = presets.PAPER_TABLE2


def test_paper_preset_reproduces_table2():
    # The preset's residuals are at most 0.06 % in frequency (presets.py); 0.1 % allowed,
    # so a mass 0.2 % off (or the rear's 40.5 kg wheels, 0.5 % low) fails. Damping
    # without the tyre damping, which Table 2 evidently leaves out: at most 1.9 % above
    # (the paper's own rounding of its parameters); 2.5 % allowed. With it the wheel
    # hops sit 3.7-5.5 % above Table 2 and the body modes are all but unchanged.
    modes = modes_by_label(presets.paper())
    undamped_tyres = modes_by_label(presets.paper().replace(tyre_damping_ns_per_m=(0.0,) * 4))
    assert set(modes) == set(LABELS)
    for label, (f_ref, zeta_ref) in TABLE2.items():
        assert modes[label].f_undamped_hz == pytest.approx(f_ref, rel=1e-3), label
        assert undamped_tyres[label].zeta == pytest.approx(zeta_ref, rel=0.025), label
        excess = modes[label].zeta / zeta_ref - 1
        if label.startswith("wheel"):
            assert 0.03 < excess < 0.06, (label, excess)
        else:
            assert excess == pytest.approx(undamped_tyres[label].zeta / zeta_ref - 1, abs=5e-4)


def test_rear_wheels_of_40_5_kg_leave_the_rear_hop_low():
    # facts.md: Table 1's 40.5 kg rear wheels put the rear hop 0.5 % below Table 2.
    wheels = presets.paper().replace(unsprung_mass_kg=(45.9, 45.9, 40.5, 40.5))
    f = modes_by_label(wheels)["wheel_rl"].f_undamped_hz
    assert f / TABLE2["wheel_rl"][0] - 1 == pytest.approx(-0.005, abs=0.001)


def _asymmetric_car():
    # Every corner different, l1 != l2 and w_f != w_r, so that a swapped lever arm,
    # track or wheel shows in the matrices.
    return presets.paper().replace(
        sprung_mass_kg=1500.0,
        pitch_inertia_kgm2=2100.0,
        roll_inertia_kgm2=400.0,
        unsprung_mass_kg=(44.0, 46.0, 39.0, 41.0),
        spring_n_per_m=(21000.0, 22000.0, 19000.0, 20000.0),
        damper_ns_per_m=(1300.0, 1450.0, 1350.0, 1500.0),
        tyre_stiffness_n_per_m=(185000.0, 190000.0, 195000.0, 200000.0),
        tyre_damping_ns_per_m=(40.0, 50.0, 60.0, 70.0),
        cg_to_front_m=1.2,
        cg_to_rear_m=1.6,
        half_track_front_m=0.76,
        half_track_rear_m=0.66,
    )


def _newton_forces(p, q, qd, zr, zrd):
    """Generalised forces from Newton's and Euler's laws, written out per corner.

    Equations 1-11 of the paper: the body corner over wheel i is at
    z_s - l1 theta +- (w_f / 2) phi (front) or z_s + l2 theta +- (w_r / 2) phi (rear),
    left +; suspension force F_i = k_i (z_si - z_ui) + c_i (z_si' - z_ui') pulls the
    body down and the wheel up, tyre force k_ti (z_ri - z_ui) + c_ti (z_ri' - z_ui').
    """
    zs, th, ph = q[:3]
    arm = (-p.cg_to_front_m, -p.cg_to_front_m, p.cg_to_rear_m, p.cg_to_rear_m)
    side = (p.half_track_front_m, -p.half_track_front_m, p.half_track_rear_m, -p.half_track_rear_m)
    k_t, c_t = p.tyre_stiffness_actual_n_per_m, p.tyre_damping_actual_ns_per_m
    out = np.zeros(7)
    for i in range(4):
        corner = zs + arm[i] * th + side[i] * ph
        corner_rate = qd[0] + arm[i] * qd[1] + side[i] * qd[2]
        f_susp = p.spring_n_per_m[i] * (corner - q[3 + i]) + p.damper_ns_per_m[i] * (
            corner_rate - qd[3 + i]
        )
        out[0] -= f_susp
        out[1] -= arm[i] * f_susp
        out[2] -= side[i] * f_susp
        out[3 + i] = f_susp + k_t[i] * (zr[i] - q[3 + i]) + c_t[i] * (zrd[i] - qd[3 + i])
    return out


def test_matrices_are_newtons_laws_on_an_asymmetric_car():
    # Independent reference: the forces of the scalar equations of motion, corner by
    # corner, for random states and road inputs; linear, so exact to rounding.
    p = _asymmetric_car().with_deflation(rl=25)
    m = matrices(p)
    rng = np.random.default_rng(0)
    masses = (p.sprung_mass_kg, p.pitch_inertia_kgm2, p.roll_inertia_kgm2, *p.unsprung_mass_kg)
    np.testing.assert_array_equal(m.M, np.diag(masses))
    for _ in range(5):
        q, qd = rng.standard_normal(7), rng.standard_normal(7)
        zr, zrd = rng.standard_normal(4), rng.standard_normal(4)
        ours = -m.K @ q - m.C @ qd + m.F_k @ zr + m.F_c @ zrd
        np.testing.assert_allclose(ours, _newton_forces(p, q, qd, zr, zrd), rtol=1e-12, atol=1e-6)


def test_raising_the_road_under_one_wheel_lifts_that_wheel_most():
    # Statics: K q = F_k z_r. A 1 cm step under wheel i lifts wheel i by nearly 1 cm
    # (its tyre is 9x stiffer than its spring) and the other wheels far less.
    m = matrices(_asymmetric_car())
    for i in range(4):
        q = np.linalg.solve(m.K, m.F_k @ (0.01 * np.eye(4)[i]))
        wheels = q[3:]
        assert wheels[i] > 0.008, (i, wheels)
        assert np.all(np.abs(np.delete(wheels, i)) < 0.3 * wheels[i]), (i, wheels)
        corners = m.G @ q
        assert np.argmax(corners) == i, (i, corners)


def test_damped_pole_frequencies_lie_above_undamped_for_body_modes():
    # facts.md: |lambda| / 2 pi is 1-2.4 % above the undamped frequency for the body modes.
    modes = modes_by_label(presets.paper())
    for label in ("bounce", "pitch", "roll"):
        ratio = modes[label].f_hz / modes[label].f_undamped_hz
        assert 1.005 < ratio < 1.03, (label, ratio)


def test_table1_preset_is_table1_as_printed():
    p = presets.table1()
    assert p.sprung_mass_kg == 1480
    assert p.unsprung_mass_kg == (40.5,) * 4
    assert p.spring_n_per_m == (21500, 21500, 19500, 19500)
    assert p.damper_ns_per_m == (1400,) * 4
    assert p.tyre_stiffness_n_per_m == (190900,) * 4
    assert (p.pitch_inertia_kgm2, p.roll_inertia_kgm2) == (360, 2200)
    assert (p.cg_to_front_m, p.cg_to_rear_m) == (1.4, 1.4)
    assert (p.half_track_front_m, p.half_track_rear_m) == (0.7, 0.7)


def test_undamped_frequencies_match_eig_of_minv_k():
    # Independent reference: the eigenvalues of M^-1 K by a non-symmetric solver.
    m = matrices(presets.paper())
    ref = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(m.M, m.K)).real)) / (2 * np.pi)
    np.testing.assert_allclose(undamped_frequencies_hz(presets.paper()), ref, rtol=1e-10)


def test_matrices_are_symmetric_and_positive_definite():
    m = matrices(presets.paper().with_deflation(fl=30))
    for name in ("K", "C"):
        mat = getattr(m, name)
        np.testing.assert_allclose(mat, mat.T, atol=1e-9)
        assert np.all(np.linalg.eigvalsh(mat) > 0), name


@pytest.mark.parametrize("wheel", ["fl", "fr", "rl", "rr"])
def test_deflation_lowers_own_wheel_hop_monotonically(wheel):
    base = presets.paper()
    label = f"wheel_{wheel}"
    previous = None
    for pct in range(0, 51, 5):
        modes = modes_by_label(base.with_deflation({wheel: pct}))
        assert set(modes) == set(LABELS)
        f = modes[label].f_hz
        if previous is not None:
            assert f < previous[label] - 1e-3, (pct, label)
            for body in ("bounce", "pitch", "roll"):
                # Body modes fall too, but only slightly (facts.md: ~0.1 % per 10 %).
                assert modes[body].f_hz <= previous[body] + 1e-9, (pct, body)
        previous = {k: v.f_hz for k, v in modes.items()}
    start = modes_by_label(base)
    end = modes_by_label(base.with_deflation({wheel: 50}))
    assert 0.80 < end[label].f_hz / start[label].f_hz < 0.90
    for body in ("bounce", "pitch", "roll"):
        assert 0.98 < end[body].f_hz / start[body].f_hz < 1.0


def test_deflated_wheel_mode_is_localised_on_its_corner():
    modes = modes_by_label(presets.paper().with_deflation(rl=30))
    shape = modes["wheel_rl"].dof_shape
    wheel_part = np.abs(shape[3:])
    assert np.argmax(wheel_part) == 2
    # At 30 % the rl hop (~10.3 Hz) nears the front pair (10.7 Hz) and borrows a little
    # front-wheel motion through the body; it stays dominated by its own wheel.
    assert wheel_part[2] > 5 * np.delete(wheel_part, 2).max()


def test_symmetric_axle_pair_is_reported_in_a_wheel_localised_basis():
    # The localised shape combines the in-phase and anti-phase hops of an axle, whose
    # poles lie 0.002-0.013 Hz apart (at most 0.1 % of 11 Hz): it must still nearly solve the
    # quadratic eigenproblem (lambda^2 M + lambda C + K) phi = 0 with its pole, the
    # residual about 2 |d lambda| / |lambda| = 0.2 % of |K phi|; 1 % allowed. A
    # combination with any other mode (20-300 % apart) leaves a residual of order 1.
    p = presets.paper()
    m = matrices(p)
    modes = modes_by_label(p)
    for k, wheel in enumerate(("fl", "fr", "rl", "rr")):
        mode = modes[f"wheel_{wheel}"]
        phi, lam = mode.dof_shape, mode.eigenvalue
        wheels = np.abs(phi[3:])
        assert np.argmax(wheels) == k
        residual = (lam**2 * m.M + lam * m.C + m.K) @ phi
        assert np.linalg.norm(residual) < 0.01 * np.linalg.norm(m.K @ phi), wheel


def test_tyre_damping_keeps_its_damping_ratio_as_the_tyre_deflates():
    # params.py: c_t ~ sqrt(k_t), so that c_t / (2 sqrt(k_t m_u)) is pressure-independent.
    p = presets.paper().with_deflation(fl=20)
    k_ratio = p.tyre_stiffness_actual_n_per_m[0] / p.tyre_stiffness_n_per_m[0]
    c_ratio = p.tyre_damping_actual_ns_per_m[0] / p.tyre_damping_ns_per_m[0]
    assert k_ratio == pytest.approx(1 - 0.7098 * 0.2)
    assert c_ratio == pytest.approx(np.sqrt(k_ratio), rel=1e-12)
    assert p.tyre_damping_actual_ns_per_m[1] == p.tyre_damping_ns_per_m[1]


def test_body_mode_shapes_follow_their_names():
    modes = modes_by_label(presets.paper())
    b, p, r = (np.array(list(modes[m].shape.values())) for m in ("bounce", "pitch", "roll"))
    assert np.all(b > 0)
    assert np.sign(p[0]) == np.sign(p[1]) == -np.sign(p[2]) == -np.sign(p[3])
    assert np.sign(r[0]) == np.sign(r[2]) == -np.sign(r[1]) == -np.sign(r[3])


def test_modal_analysis_sorted_by_damped_frequency():
    f = [m.f_hz for m in modal_analysis(presets.paper().with_deflation(fr=20))]
    assert f == sorted(f)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"sprung_mass_kg": -1.0}, "sprung_mass_kg"),
        ({"spring_n_per_m": (21500, 0, 19500, 19500)}, "spring_n_per_m[fr]"),
        ({"deflation_pct": (0, 0, 100, 0)}, "deflation_pct[rl]"),
        ({"tyre_damping_ns_per_m": (0, 0, 0, -5)}, "tyre_damping_ns_per_m[rr]"),
        ({"unsprung_mass_kg": (40, 40, 40)}, "unsprung_mass_kg"),
        ({"roll_inertia_kgm2": float("nan")}, "roll_inertia_kgm2"),
    ],
)
def test_bad_parameters_raise_clear_errors(change, field):
    with pytest.raises(ParameterError, match=field.replace("[", r"\[").replace("]", r"\]")):
        presets.paper().replace(**change)


def test_unknown_wheel_name_is_refused():
    with pytest.raises(ParameterError, match="unknown wheel 'front'"):
        presets.paper().with_deflation(front=10)


def test_parameter_error_is_a_value_error():
    assert issubclass(ParameterError, ValueError)


def test_magic_formula_law_lowers_stiffness_by_pfz1_per_unit_pressure():
    p = presets.paper().with_deflation(fl=40)
    # facts.md: 40 % pressure loss -> 28.4 % stiffness loss with PFZ1 = 0.7098.
    assert p.tyre_stiffness_actual_n_per_m[0] / p.tyre_stiffness_n_per_m[0] == pytest.approx(
        1 - 0.7098 * 0.4
    )
    assert p.tyre_stiffness_actual_n_per_m[1] == p.tyre_stiffness_n_per_m[1]
    assert p.pressure_bar[0] == pytest.approx(2.2 * 0.6)
