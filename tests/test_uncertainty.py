"""Per-mode uncertainty of the identification: the jackknife's intervals against the truth."""

import numpy as np

from features.analysis import analyse
from generator import modes_by_label, presets, simulate_drive

LABELS = ("bounce", "pitch", "roll", "wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")


def test_stated_95_percent_intervals_cover_the_true_frequency_at_their_rate():
    # 20 drives of 120 s (class B, 40 km/h, 1 % noise), 7 modes each: measured, 97 % of
    # the intervals f +- 1.96 std hold the car's pole (92 % for the damping ratios). The
    # nominal 95 % from 140 intervals scatters by about 2 points: [88, 99.5] % allowed,
    # so both intervals too narrow and intervals too wide to mean anything fail.
    truth = modes_by_label(presets.paper())
    hits_f, hits_z, widths = [], [], []
    for seed in range(20):
        drive = simulate_drive(presets.paper(), duration_s=120, noise=0.01, seed=seed)
        modes = analyse(drive.acc, 200.0, uncertainty=True).by_label()
        for label in LABELS:
            if label in modes:
                m, t = modes[label], truth[label]
                hits_f.append(abs(m.f_hz - t.f_hz) <= 1.96 * m.f_std_hz)
                hits_z.append(abs(m.zeta - t.zeta) <= 1.96 * m.zeta_std)
                widths.append(m.f_std_hz / t.f_hz)
    assert len(hits_f) >= 130
    assert 0.88 <= np.mean(hits_f) <= 0.995, np.mean(hits_f)
    assert 0.85 <= np.mean(hits_z) <= 0.995, np.mean(hits_z)
    assert np.median(widths) < 0.1  # informative: a few per cent, not "anything"


def test_without_asking_the_modes_have_no_uncertainty():
    drive = simulate_drive(presets.paper(), duration_s=60, noise=0.01, seed=1)
    modes = analyse(drive.acc, 200.0).modes
    assert all(np.isnan(m.f_std_hz) and np.isnan(m.zeta_std) for m in modes)
    assert all(m.to_dict()["f_std_hz"] is None for m in modes)
    data = analyse(drive.acc, 200.0, method="data", uncertainty=True).modes
    assert all(np.isnan(m.f_std_hz) for m in data)  # SSI-data: not estimated
