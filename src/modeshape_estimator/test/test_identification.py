"""Frequency identification against closed forms: tones, modulated components, FM, peaks."""
import numpy as np
import pytest

from modeshape_estimator import envelope as env
from modeshape_estimator import identification as ident
from modeshape_estimator.errors import IdentificationError

FS = 1000.0
L = 30.0


@pytest.mark.parametrize('seed', range(6))
def test_a_tone_is_found_within_the_stated_resolution(seed):
    rng = np.random.default_rng(seed)
    dur = rng.uniform(3.0, 20.0)
    f = rng.uniform(2.0, 60.0)
    amp = 10 ** rng.uniform(-6, -2)
    t = np.arange(int(dur * FS)) / FS
    x = amp * np.cos(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
    spec = ident.amplitude_spectrum(x, FS)
    assert spec.resolution_hz == pytest.approx(1.0 / dur, rel=1e-3)
    k = int(np.argmax(spec.amplitude))
    f_est, a_est = ident.refine_peak(spec.freq_hz, spec.amplitude, k)
    # documented: parabolic interpolation within a few per cent of a bin (resolution / 8)
    assert abs(f_est - f) < 0.05 * spec.bin_hz
    assert a_est == pytest.approx(amp, rel=0.01)


def component(n, v, f, *, fm=0.0, phase=0.3, margin_s=3.0):
    """sin(n pi x / L) cos(theta), theta' = 2 pi (f + fm sin^2(n pi x / L)), zero off bridge."""
    t = np.arange(-margin_s, L / v + margin_s, 1.0 / FS)
    x = v * t
    on = (x >= 0) & (x <= L)
    s = np.where(on, np.sin(n * np.pi * x / L), 0.0)
    inst = f + fm * s ** 2
    theta = 2 * np.pi * np.cumsum(inst) / FS + phase
    i0 = int(np.argmax(on))
    i1 = int(on.size - np.argmax(on[::-1]))
    return t, x, s * np.cos(theta), i0, i1


@pytest.mark.parametrize('n,v,f', [(1, 2.0, 3.83), (2, 8.0, 15.3), (3, 4.0, 34.4)])
def test_carrier_fit_removes_the_shifted_line_bias(n, v, f):
    t, x, sig, i0, i1 = component(n, v, f)
    spec = ident.amplitude_spectrum(sig[i0:i1], FS)
    k = int(np.argmax(spec.amplitude))
    coarse, _ = ident.refine_peak(spec.freq_hz, spec.amplitude, k)
    if n == 2:      # an even mode shows its two shifted lines, not the centre
        assert abs(coarse - f) == pytest.approx(n * v / (2 * L), rel=0.25)
    band = env.pass_band(coarse, n, v, L, fs_hz=FS)
    y, _, _ = env.band_component(sig, FS, band, margins=(i0, sig.size - i1))
    fit = ident.fit_carrier(env.analytic_signal(y), FS, coarse, band.half_width_hz, i0, i1)
    assert fit.found
    assert abs(fit.loaded_frequency_hz - f) < 0.01 * v / L
    assert abs(fit.shift_hz) < 0.01 * v / L


def test_carrier_fit_recovers_the_frequency_drift_with_the_shape():
    # mode 1 rising by 1.3 % where its shape is largest, as the test vehicle makes it
    f0, fm, v = 3.83, 0.05, 2.0
    t, x, sig, i0, i1 = component(1, v, f0, fm=fm)
    band = env.pass_band(f0, 1, v, L, fs_hz=FS)
    y, _, _ = env.band_component(sig, FS, band, margins=(i0, sig.size - i1))
    fit = ident.fit_carrier(env.analytic_signal(y), FS, f0 + 0.03, band.half_width_hz, i0, i1)
    assert fit.frequency_hz == pytest.approx(f0, abs=2e-3)
    assert fit.shift_hz == pytest.approx(fm, rel=0.1)
    assert fit.loaded_frequency_hz == pytest.approx(f0 + fm / 2, abs=2e-3)   # mean sin^2


def test_bridge_peaks_are_the_first_modes_and_the_vehicle_is_kept_out():
    v = 2.0
    parts = [component(n, v, f)[2] * a for n, f, a in
             ((1, 3.83, 2.3e-3), (2, 15.3, 5e-5), (3, 34.4, 7e-6), (4, 60.5, 1e-6))]
    t, x, _, i0, i1 = component(1, v, 3.83)
    sig = sum(parts) + 1e-3 * np.sin(2 * np.pi * 2.07 * t)
    spec = ident.amplitude_spectrum(sig[i0:i1], FS)
    merge = ident.merge_distance_hz(3, v, L, spec.resolution_hz)
    kw = dict(min_hz=0.5, max_hz=100.0, merge_hz=merge)
    picks = ident.pick_bridge_peaks(spec, 3, exclude=[(1.8, 2.3)], **kw)
    assert np.allclose(picks.frequencies_hz, (3.83, 15.3, 34.4), atol=2 * v / L)
    assert picks.warnings == ()
    # without excluding it, the vehicle line comes first
    assert ident.pick_bridge_peaks(spec, 3, **kw).frequencies_hz[0] == pytest.approx(
        2.07, abs=spec.resolution_hz)
    # a line 1e-5 of the strongest is below the dynamic range and not picked
    weak = sig + 2e-8 * np.sin(2 * np.pi * 9.0 * t)
    s2 = ident.amplitude_spectrum(weak[i0:i1], FS)
    p2 = ident.pick_bridge_peaks(s2, 3, exclude=[(1.8, 2.3)], **kw)
    assert np.allclose(p2.frequencies_hz, (3.83, 15.3, 34.4), atol=2 * v / L)
    # search bands take one peak per band
    p3 = ident.pick_bridge_peaks(spec, 2, search_bands=((10, 20), (50, 70)), **kw)
    assert np.allclose(p3.frequencies_hz, (15.3, 60.5), atol=3 * v / L)   # shifted lines
    # a band holding only leakage gives its strongest maximum with a warning ...
    p4 = ident.pick_bridge_peaks(spec, 1, search_bands=((70, 80),), **kw)
    assert 'stands only' in p4.warnings[0]
    # ... and one with no maximum at all is an error
    with pytest.raises(IdentificationError, match='no spectral peak'):
        ident.pick_bridge_peaks(spec, 1, search_bands=((70.0, 70.0001),), **kw)


def test_vehicle_frequency_from_a_short_off_bridge_margin():
    # 0.625 s after exit: 1.3 cycles of the free vibration at 2.075 Hz, nothing before entry
    fv = np.sqrt(170e3 / 1000.0) / (2 * np.pi)
    n_on, n_after = 3750, 625
    t = np.arange(n_on + n_after) / FS
    x = np.concatenate([1e-3 * np.sin(2 * np.pi * 3.83 * t[:n_on]),
                        4e-3 * np.cos(2 * np.pi * fv * t[n_on:] + 0.7)])
    x = np.concatenate([np.zeros(625), x])
    f, source = ident.vehicle_frequency(x, FS, 625, 625 + n_on, min_hz=0.5, max_hz=400.0)
    assert source == 'off_bridge'
    assert f == pytest.approx(fv, rel=2e-3)
    assert ident.vehicle_frequency(x, FS, 625, 625 + n_on, given_hz=1.9, min_hz=0.5,
                                   max_hz=400.0) == (1.9, 'given')


@pytest.mark.parametrize('after_s', [0.15, 0.3, 0.42])
def test_vehicle_frequency_from_less_than_one_cycle_after_exit(after_s):
    # high speed over a 5 m run-out: 0.3-0.9 cycles of a clean free vibration pin the
    # frequency down (Cramer-Rao bound far below 0.5 %); 0.15 s (0.31 cycle) with noise
    # of 2 % of the amplitude does not (bound ~1 %): the bridge part is used, flagged
    fv = np.sqrt(170e3 / 1000.0) / (2 * np.pi)
    n_on, n_after = 1875, int(after_s * FS)
    t = np.arange(n_on + n_after) / FS
    x = np.concatenate([1e-3 * np.sin(2 * np.pi * 3.83 * t[:n_on]),
                        4e-3 * np.cos(2 * np.pi * fv * t[n_on:] + 0.7)])
    f, source = ident.vehicle_frequency(np.r_[np.zeros(300), x], FS, 300, 300 + n_on,
                                        min_hz=0.5, max_hz=400.0)
    assert source == 'off_bridge'
    assert f == pytest.approx(fv, rel=2e-3)
    noisy = x + np.random.default_rng(3).normal(0.0, 8e-5, x.size) * (np.arange(x.size) >= n_on)
    f, source = ident.vehicle_frequency(np.r_[np.zeros(300), noisy], FS, 300, 300 + n_on,
                                        min_hz=0.5, max_hz=400.0)
    if after_s < 0.2:
        assert source == 'passage'
    else:
        assert source == 'off_bridge'
        assert f == pytest.approx(fv, rel=0.01)


def test_noise_alone_in_the_margins_gives_no_vehicle_frequency():
    rng = np.random.default_rng(5)
    n_on, n_m = 15000, 2500
    x = rng.normal(0.0, 1e-4, n_on + 2 * n_m)
    x[n_m:n_m + n_on] += 2e-3 * np.sin(2 * np.pi * 3.83 * np.arange(n_on) / FS)
    f, source = ident.vehicle_frequency(x, FS, n_m, n_m + n_on, min_hz=0.5, max_hz=400.0)
    assert source == 'passage'                 # a guess from the bridge part, flagged
    assert f == pytest.approx(3.83, abs=0.1)


def test_weak_peaks_fill_missing_modes_with_a_warning():
    rng = np.random.default_rng(7)
    v = 2.0
    t, x, c1, i0, i1 = component(1, v, 3.83)
    c2 = component(2, v, 15.3)[2]
    noise = rng.normal(0.0, 1.0, t.size)
    spec_n = ident.amplitude_spectrum(noise[i0:i1], FS)
    floor = np.median(spec_n.amplitude)        # noise floor of the amplitude spectrum
    sig = 200 * floor * c1 + 12 * floor * c2 + noise   # mode 2 ~ 6-10 x above the floor
    spec = ident.amplitude_spectrum(sig[i0:i1], FS)
    kw = dict(min_hz=0.5, max_hz=100.0, merge_hz=ident.merge_distance_hz(
        3, v, L, spec.resolution_hz))
    picks = ident.pick_bridge_peaks(spec, 2, **kw)
    assert np.allclose(picks.frequencies_hz, (3.83, 15.3), atol=2 * v / L)
    assert ident.WEAK_SNR <= picks.snr[1] < 20.0
    assert any('weak bridge peak' in w for w in picks.warnings)
    # pure noise: nothing reaches WEAK_SNR
    with pytest.raises(IdentificationError):
        ident.pick_bridge_peaks(spec_n, 1, **kw)
