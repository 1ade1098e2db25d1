"""The vehicle model against the paper's Tables 1 and 2 and basic physics."""

import numpy as np
import pytest

from generator import ParameterError, modal_analysis, modes_by_label, presets
from generator.modal import LABELS, undamped_frequencies_hz
from generator.model import matrices

# Table 2 of the paper: undamped natural frequency (Hz) and damping ratio per mode.
TABLE2 = presets.PAPER_TABLE2


def test_paper_preset_reproduces_table2():
    # The acceptance tolerances: 1 % in frequency, 6 % in damping ratio.
    modes = modes_by_label(presets.paper())
    assert set(modes) == set(LABELS)
    for label, (f_ref, zeta_ref) in TABLE2.items():
        assert modes[label].f_undamped_hz == pytest.approx(f_ref, rel=0.01), label
        assert modes[label].zeta == pytest.approx(zeta_ref, rel=0.06), label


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
    modes = modes_by_label(presets.paper())
    for k, wheel in enumerate(("fl", "fr", "rl", "rr")):
        wheels = np.abs(modes[f"wheel_{wheel}"].dof_shape[3:])
        assert np.argmax(wheels) == k
        partner = k ^ 1  # the other wheel on the same axle
        assert wheels[partner] < 0.05 * wheels[k]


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
