"""Mode selection on hand-built pole tables: every criterion of the diagram does its part.

The models are block-diagonal: each mode is a 2 x 2 rotation block with the
discrete eigenvalue ``exp(lambda / fs)`` of a chosen frequency and damping ratio,
and a real shape in ``C``; real poles fill each model up to its order (they have
no conjugate and never enter the diagram). So every pole's frequency, damping
ratio and shape is known exactly.
"""

import numpy as np
import pytest

from features.energy import cluster_variances, mode_variance
from features.preprocess import Band, Criteria
from features.ssi import SsiResult, _model
from features.stabilization import stabilize

FS = 20.0
SHAPE = np.array([1.0, 0.6, -0.3])
OTHER = np.array([0.2, -1.0, 0.7])


def _result(orders: list[list[tuple[float, float, np.ndarray]]], scale=None) -> SsiResult:
    """One model per entry of ``orders``, filled up with real poles so that the orders ascend.

    ``orders[k]`` lists the ``(f_hz, zeta, shape)`` of model ``k``'s modes; model
    ``k`` has order ``2 * (max modes) + 2 + k`` so that orders ascend. ``scale[k]``
    multiplies model ``k``'s ``G`` (the modal variances), default 1.
    """
    rng = np.random.default_rng(0)
    width = 2 * max(len(m) for m in orders) + 2
    models = []
    for k, modes in enumerate(orders):
        n = width + k
        a, c = np.zeros((n, n)), rng.standard_normal((SHAPE.size, n))
        for j, (f_hz, zeta, shape) in enumerate(modes):
            lam = 2 * np.pi * f_hz * (-zeta + 1j * np.sqrt(1 - zeta**2))
            mu = np.exp(lam / FS)
            a[2 * j : 2 * j + 2, 2 * j : 2 * j + 2] = [[mu.real, -mu.imag], [mu.imag, mu.real]]
            c[:, 2 * j], c[:, 2 * j + 1] = shape, 0.0
        for j in range(2 * len(modes), n):
            a[j, j] = 0.5 - 0.01 * j
        g = rng.standard_normal((n, SHAPE.size)) * (1.0 if scale is None else scale[k])
        models.append(_model(n, a, c, g, FS))
    return SsiResult("cov", FS, 8, 0, np.ones(width), np.eye(SHAPE.size), tuple(models))


def _band(n_modes: int = 2, **criteria) -> Band:
    return Band(
        name="test",
        f_lo_hz=1.0,
        f_hi_hz=5.0,
        fs_hz=FS,
        lowpass_hz=6.0,
        highpass_hz=None,
        block_rows_s=1.0,
        lag_offset_s=0.0,
        orders=(2,),
        n_modes=n_modes,
        criteria=Criteria(**criteria),
    )


@pytest.mark.parametrize(
    ("zeta", "limits", "physical"),
    [
        (0.45, {}, True),
        (0.55, {}, False),
        (0.55, {"zeta_max": 0.6}, True),
        (0.05, {"zeta_min": 0.1}, False),
        (0.15, {"zeta_min": 0.1}, True),
    ],
)
def test_damping_limits_decide_which_poles_are_physical(zeta, limits, physical):
    # The body modes' damping ratios are 0.21-0.31: a cap of 0.5 keeps them, and the
    # cap and floor must act on the pole's own damping ratio (and a 6 Hz pole is
    # outside the band's 1-5 Hz window whatever its damping).
    stab = stabilize(_result([[(2.0, zeta, SHAPE), (6.0, 0.2, OTHER)]] * 3), _band(**limits))
    in_band = stab.f_hz < 5.0
    assert stab.physical[in_band].tolist() == [physical] * 3
    assert not stab.physical[~in_band].any()


@pytest.mark.parametrize(("zeta_next", "stable"), [(0.22, True), (0.42, False)])
def test_a_pole_is_stable_only_with_its_damping_within_tolerance(zeta_next, stable):
    # Same frequency and shape at two orders; tol_zeta = 0.5 compares the ratio of
    # the damping ratios: 0.20 / 0.22 is within it, 0.20 / 0.42 (52 % off) is not.
    stab = stabilize(_result([[(2.0, 0.2, SHAPE)], [(2.0, zeta_next, SHAPE)]]), _band())
    assert stab.stable.tolist() == [False, stable]
    loose = stabilize(
        _result([[(2.0, 0.2, SHAPE)], [(2.0, zeta_next, SHAPE)]]), _band(tol_zeta=2.0)
    )
    assert loose.stable.tolist() == [False, True]


@pytest.mark.parametrize(("min_support", "found"), [(0.5, [2.0]), (0.4, [2.0, 3.0])])
def test_support_is_counted_in_orders_and_rounded_up(min_support, found):
    # Five models; the 2 Hz mode is in models 0-3 (stable in 3 orders), the 3 Hz mode
    # in models 2-4 (stable in 2). min_support 0.5 of 5 orders asks for ceil(2.5) = 3
    # orders, 0.4 for 2.
    a, b = (2.0, 0.2, SHAPE), (3.0, 0.25, OTHER)
    stab = stabilize(_result([[a], [a], [a, b], [a, b], [b]]), _band(min_support=min_support))
    assert [m.f_hz for m in stab.modes] == pytest.approx(found)


def test_a_mode_is_the_median_of_its_poles_and_points_to_the_nearest_one():
    # Six orders of one wandering mode; the first order's pole has no predecessor, so
    # the mode is the five stable ones: f median 2.015 Hz, zeta median 0.21. The pole
    # nearest those medians in |f / f_med - 1| + |zeta / zeta_med - 1| is the fifth
    # model's (2.005 Hz, 0.21: distance 0.005, against 0.095 for 2.015 Hz, 0.19).
    f = [2.00, 2.02, 2.01, 2.03, 2.005, 2.015]
    z = [0.20, 0.22, 0.18, 0.25, 0.21, 0.19]
    ssi = _result([[(fk, zk, SHAPE)] for fk, zk in zip(f, z, strict=True)])
    (mode,) = stabilize(ssi, _band(n_modes=1)).modes
    assert mode.f_hz == pytest.approx(2.015, rel=1e-9)
    assert mode.zeta == pytest.approx(0.21, rel=1e-9)
    assert mode.n_poles == 5
    assert mode.f_spread_hz == pytest.approx(np.std(f[1:]), rel=1e-9)
    assert mode.zeta_spread == pytest.approx(np.std(z[1:]), rel=1e-9)
    assert mode.order == ssi.models[4].order
    model = ssi.models[4]
    assert model.f_hz[mode.index] == pytest.approx(2.005, rel=1e-9)
    np.testing.assert_allclose(mode.shape.real, SHAPE, atol=1e-12)


def test_a_modes_variance_is_the_median_over_its_poles():
    # The same pole at five orders with G scaled 1, 3, 2, 5, 4: the mode's variance is
    # the channel-wise median of the five poles' variances, not their mean.
    a = (2.0, 0.2, SHAPE)
    ssi = _result([[a]] * 5, scale=[1.0, 3.0, 2.0, 5.0, 4.0])
    stab = stabilize(ssi, _band(n_modes=1))
    (group,) = stab.members
    per_pole = [mode_variance(ssi, int(stab.order[p]), int(stab.index[p])) for p in group]
    (variance,) = cluster_variances(ssi, stab)
    np.testing.assert_allclose(variance, np.median(per_pole, axis=0), rtol=1e-12)
    assert not np.allclose(variance, np.mean(per_pole, axis=0), rtol=1e-3)
