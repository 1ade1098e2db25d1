"""Drives of changing speed: the time-domain path against the analytic spectrum and the delay."""

import numpy as np
import pytest
from scipy.signal import welch

from generator import ParameterError, RoadSpec, presets, simulate_drives
from generator.driven import distance_m
from generator.model import state_space, transfer_function
from generator.nonlinear import DamperSpec

FS = 200.0


def test_a_constant_speed_profile_has_the_spectrum_of_the_constant_speed_drive():
    # Reference: H(f) S_road(f) H(f)^H from the car's transfer function and the ISO
    # 8608 cross-spectral density, the same as the spectral simulator's own test. Welch
    # over 16 drives of 60 s scatters by about 5 % per bin; averaged over the five
    # bands below, by about 2 %: 6 % allowed. The hold and the anti-alias filter of
    # the time-domain path cost less than 1 % below 30 Hz.
    car = presets.paper()
    road = RoadSpec("C", 60, speed_profile_kmh=(60, 60))
    drives = simulate_drives(car, 16, road=road, duration_s=60, seed=1)
    f, p = welch(np.stack([d.acc for d in drives]), fs=FS, nperseg=1024, axis=1)
    h = transfer_function(state_space(car, inputs="road_disp"), f)
    track = car.half_track_front_m + car.half_track_rear_m
    s = RoadSpec("C", 60).input_psd(f, car.wheelbase_m, track)
    expected = np.einsum("fim,fmk,fik->fi", h, s, h.conj()).real
    for lo, hi in ((0.5, 2), (2, 5), (5, 9), (9, 14), (14, 30)):
        band = (f >= lo) & (f < hi)
        ratio = p.mean(axis=0)[band].sum(axis=0) / expected[band].sum(axis=0)
        np.testing.assert_allclose(ratio, 1.0, atol=0.06, err_msg=f"{lo}-{hi} Hz")


def test_the_rear_tyres_follow_a_wheelbase_behind_at_the_speed_of_the_moment():
    # Braking from 100 to 30 km/h over 60 s: the delay wheelbase / v grows from 0.10 s
    # to 0.34 s. Measured by cross-correlating front and rear road heights over 10 s
    # stretches, within 2 samples of wheelbase / v at the stretch's middle.
    car = presets.paper()
    road = RoadSpec("C", 60, speed_profile_kmh=(100, 30))
    z = simulate_drives(car, 1, road=road, duration_s=60, keep_road=True, seed=2)[0].road_m
    for start in (0, 5000, 10000):
        seg = z[start : start + 2000]
        lags = np.arange(0, 120)
        xc = [np.corrcoef(seg[: len(seg) - k, 0], seg[k:, 2])[0, 1] for k in lags]
        middle_s = (start + 1000) / FS
        v = (100 + (30 - 100) * middle_s / 60) / 3.6
        assert lags[int(np.argmax(xc))] == pytest.approx(car.wheelbase_m / v * FS, abs=2)


def test_distance_is_the_integral_of_the_speed_profile():
    road = RoadSpec("B", 50, speed_profile_kmh=(36, 72, 36))  # 10, 20, 10 m/s at 0, 30, 60 s
    t = np.array([-2.0, 0.0, 15.0, 30.0, 60.0, 61.0])
    expected = [-20.0, 0.0, 15 * 12.5, 450.0, 900.0, 910.0]
    np.testing.assert_allclose(distance_m(road, t, 60.0), expected, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize(
    ("change", "problem"),
    [
        ({"speed_profile_kmh": (60,)}, "at least 2"),
        ({"speed_profile_kmh": (60, 0)}, "5 km/h"),
        ({"speed_profile_kmh": (60, 40), "events": ()}, None),
    ],
)
def test_bad_speed_profiles_are_refused(change, problem):
    if problem is None:
        assert RoadSpec(**change).speed_profile_kmh == (60.0, 40.0)
        with pytest.raises(ParameterError, match="changing speed"):
            simulate_drives(
                presets.paper(),
                1,
                road=RoadSpec(**change),
                dampers=DamperSpec(rebound_ratio=1.5),
                duration_s=20,
            )
        return
    with pytest.raises(ParameterError, match=problem):
        RoadSpec(**change)
