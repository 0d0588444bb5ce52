"""ISO 8608 road profiles: spectrum, class levels, seeds, tabulation accuracy."""
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import scipy.signal

from bridge_sim.errors import ConfigError
from bridge_sim.roughness import psd_level_m3, psd_m3, RoadProfile, ROAD_CLASSES


def test_class_levels_follow_iso_8608():
    assert psd_level_m3('A') == pytest.approx(16e-6)
    assert psd_level_m3('B') == pytest.approx(64e-6)
    assert psd_level_m3('H') == pytest.approx(16e-6 * 4 ** 7)
    assert psd_level_m3('none') == 0.0
    assert psd_m3(0.2, 'A') == pytest.approx(16e-6 / 4)   # waviness 2


@pytest.mark.parametrize('road_class, seed', [('A', 7), ('C', 8)])
def test_welch_psd_matches_iso_curve(road_class, seed):
    """
    Welch PSD of the profile against G_d(n) = G_d(n0) (n / n0)^-2.

    One period (1638 m, 2^20 samples) in 63 half-overlapping Hann segments of 51 m
    (0.02 cycles/m resolution). The mean over each octave from 0.1 to 6.4 cycles/m
    holds ~80-5000 cosines, so its scatter is a few per cent: each octave must be within
    10 % of the ISO curve and the log-log slope through the octaves within 0.05 of -2.
    """
    p = RoadProfile(road_class, seed=seed, band_cycles_m=(0.01, 10.0), min_length_m=1000.0)
    x = p.start_m + np.arange(p.n_grid) * p.dx_m
    z = p.elevation_m(x)
    f, g = scipy.signal.welch(z, fs=1.0 / p.dx_m, nperseg=p.n_grid // 32)
    centres, ratios, levels = [], [], []
    for lo in 0.1 * 2.0 ** np.arange(6):
        sel = (f >= lo) & (f < 2 * lo)
        ratios.append(np.mean(g[sel]) / np.mean(psd_m3(f[sel], road_class)))
        centres.append(np.sqrt(2) * lo)
        levels.append(np.mean(g[sel]))
    np.testing.assert_allclose(ratios, 1.0, atol=0.10)
    # Slope through the octave means of the exact curve (a check of the method itself).
    exact = [np.mean(psd_m3(f[(f >= c / np.sqrt(2)) & (f < c * np.sqrt(2))], road_class))
             for c in centres]
    slope = np.polyfit(np.log(centres), np.log(levels), 1)[0]
    slope_exact = np.polyfit(np.log(centres), np.log(exact), 1)[0]
    assert slope_exact == pytest.approx(-2.0, abs=0.05)  # discrete bins, few at 0.1
    assert slope == pytest.approx(slope_exact, abs=0.05)
    # Parseval: variance equals the integral of G_d over the band (exact for the sum).
    n = p.wavenumbers_cycles_m
    assert np.var(z) == pytest.approx(np.sum(psd_m3(n, road_class)) * p.dn_cycles_m,
                                      rel=1e-6)


def test_classes_scale_by_two_in_amplitude_and_seeds_reproduce():
    x = np.linspace(-5, 40, 2001)
    a = RoadProfile('A', seed=3).elevation_m(x)
    b = RoadProfile('B', seed=3).elevation_m(x)
    np.testing.assert_allclose(b, 2 * a, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(RoadProfile('A', seed=3).elevation_m(x), a)
    assert not np.allclose(RoadProfile('A', seed=4).elevation_m(x), a)
    assert np.all(RoadProfile('none', seed=3).elevation_m(x) == 0.0)


def test_tabulated_profile_equals_direct_sum():
    p = RoadProfile('D', seed=11, start_m=-20.0, min_length_m=150.0)
    x = np.random.default_rng(0).uniform(-20, 130, 3000)
    z, dz = p.evaluate(x)
    exact = p.elevation_exact_m(x)
    assert np.max(np.abs(z - exact)) <= 1e-7 * p.rms_m
    h = 1e-5
    fd = (p.elevation_exact_m(x + h) - p.elevation_exact_m(x - h)) / (2 * h)
    assert np.max(np.abs(dz - fd)) <= 1e-4 * np.max(np.abs(fd))
    assert p.period_m >= 150.0


@settings(max_examples=25, deadline=None)
@given(start=st.floats(-50, 50), ramp=st.floats(0.5, 20), x=st.floats(-100, 100))
def test_ramp_fades_in_monotonically(start, ramp, x):
    p = RoadProfile('A', seed=1, start_m=start, ramp_start_m=start, ramp_m=ramp)
    z_ramped = p.elevation_m(np.array([x]))[0]
    z_raw = p.elevation_exact_m(np.array([x]), ramp=False)[0]
    if x <= start:
        assert z_ramped == 0.0
    elif x >= start + ramp:
        assert z_ramped == pytest.approx(z_raw, abs=1e-9)
    else:
        assert abs(z_ramped) <= abs(z_raw) + 1e-9


def test_bad_class_and_band_named():
    with pytest.raises(ConfigError, match="'Z'"):
        RoadProfile('Z')
    with pytest.raises(ConfigError, match=r'band_cycles_m\[1\]=0.005'):
        RoadProfile('A', band_cycles_m=(0.01, 0.005))
    assert ROAD_CLASSES[1:] == tuple('ABCDEFGH')
