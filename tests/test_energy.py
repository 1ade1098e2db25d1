"""Modal energy: the decomposition is exact, and it moves the paper's way on simulated drives."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from features.analysis import analyse
from features.energy import energy_shares, mode_variance, own_fractions
from features.recording import read_recording
from features.ssi import SsiResult, _model
from generator import RoadSpec, presets, simulate_drive
from study import model_modes


def test_mode_variances_add_up_to_the_models_lag_zero_correlation():
    # For R_k = C A^(k-1) G the modal terms extrapolated to lag 0 must sum to
    # diag(C A^-1 G) exactly (an algebraic identity of the eigendecomposition).
    rng = np.random.default_rng(0)
    poles = np.exp((-0.3 + 1j * np.array([0.8, 1.7, 2.5])) * 0.1)
    blocks = [np.array([[p.real, -p.imag], [p.imag, p.real]]) for p in poles]
    a = np.zeros((6, 6))
    for k, b in enumerate(blocks):
        a[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = b
    t = rng.standard_normal((6, 6))
    a = t @ a @ np.linalg.inv(t)
    c, g = rng.standard_normal((4, 6)), rng.standard_normal((6, 4))
    model = _model(6, a, c, g, 10.0)
    ssi = SsiResult("cov", 10.0, 4, 0, np.ones(6), np.eye(4), (model,))
    upper = np.flatnonzero(model.mu.imag > 0)
    total = sum(mode_variance(ssi, 6, int(i)) for i in upper)
    np.testing.assert_allclose(total, np.diag(c @ np.linalg.solve(a, g)), rtol=1e-9)


def test_front_left_deflation_raises_the_bounce_energy_share():
    # The model's bounce share rises by about 0.6 points at 40 % front-left
    # deflation (docs/paper-reproduction.md, Figure 7 analogue). On paired drives
    # (same road, same noise) SSI must see a rise in nearly every pair.
    rises = []
    for seed in range(8):
        healthy = analyse(
            simulate_drive(presets.paper(), duration_s=120, noise=0.01, seed=seed).acc, 200.0
        )
        faulty = analyse(
            simulate_drive(
                presets.paper().with_deflation(fl=40), duration_s=120, noise=0.01, seed=seed
            ).acc,
            200.0,
        )
        h, f = healthy.by_label().get("bounce"), faulty.by_label().get("bounce")
        if h is not None and f is not None:
            rises.append(f.energy_pct - h.energy_pct)
    rises = np.array(rises)
    assert rises.size >= 6
    assert np.mean(rises > 0) >= 0.8
    assert 0.1 < np.median(rises) < 3.0


def test_bounce_energy_share_matches_the_exact_model():
    # The model's bounce share on this road comes from its modal split of the
    # transfer function and the road cross-spectrum (study.model_modes):
    # 9.3 %. SSI's single-drive scatter is about 1.7 points, so the mean of 16
    # drives of 120 s has a standard error of about 0.45 points, on top of a bias
    # of +0.5 to +0.9 points (seeds 200-239 and 100-123: the bounce, identified
    # from the left-right sums, keeps some of the pitch's share); tolerance 1.5
    # points (about 16 % of the share).
    car, road = presets.paper(), RoadSpec(road_class="B", speed_kmh=40.0)
    exact = model_modes(car, road, fs_hz=200.0, duration_s=120.0, noise=0.01)["bounce"]
    shares = []
    for seed in range(16):
        acc = simulate_drive(car, duration_s=120, noise=0.01, seed=100 + seed).acc
        shares.append(analyse(acc, 200.0).by_label()["bounce"].energy_pct)
    assert abs(np.mean(shares) - exact.energy_pct) < 1.5, (np.mean(shares), exact.energy_pct)


def test_energy_that_two_modes_share_enters_the_residual_once():
    # Two modes estimated from the same three poles (a healthy axle's in-phase hop
    # claimed by both wheels) and one mode with poles of its own.
    stab = SimpleNamespace(
        order=np.arange(8), members=(np.array([0, 1, 2]), np.array([0, 1, 2]), np.array([5, 6]))
    )
    own = own_fractions(stab)
    np.testing.assert_allclose(own, [0.5, 0.5, 1.0])
    variances = [np.array([1.0, 1.0]), np.array([1.0, 1.0]), np.array([0.5, 0.5])]
    shares, residual = energy_shares(variances, 10.0, own)
    np.testing.assert_allclose(shares, [20.0, 20.0, 10.0])
    assert abs(residual - (100.0 - 20.0 - 10.0)) < 1e-12


def test_own_shares_of_the_listed_modes_and_the_residual_sum_to_100():
    # The example drive (front-left 30 % low) has two wheel modes that share poles,
    # so their plain shares overlap and only the own shares add up.
    rec = read_recording(Path(__file__).parents[1] / "examples/drive_fl30.csv")
    analysis = analyse(rec.acc, rec.fs_hz)
    own = np.array([m.energy_own_pct for m in analysis.modes])
    plain = np.array([m.energy_pct for m in analysis.modes])
    assert (own < plain - 1.0).any()
    assert abs(own.sum() + analysis.residual_pct - 100.0) < 1e-9


def test_own_fractions_split_a_shared_pole_between_the_modes_that_claim_it():
    # Two groups of three poles share pole 2: each mode owns (1 + 1 + 1/2) / 3 = 5/6.
    from types import SimpleNamespace

    from features.energy import own_fractions

    shared = SimpleNamespace(order=np.zeros(5), members=[np.array([0, 1, 2]), np.array([2, 3, 4])])
    np.testing.assert_allclose(own_fractions(shared), [5 / 6, 5 / 6])
    merged = SimpleNamespace(order=np.zeros(3), members=[np.array([0, 1, 2])] * 2)
    np.testing.assert_allclose(own_fractions(merged), [0.5, 0.5])
