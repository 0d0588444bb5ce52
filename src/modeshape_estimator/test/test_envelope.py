"""Envelope pieces against closed forms: Hilbert envelope, signed shape, pass-band rule."""
from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from modeshape_estimator import envelope as env
from modeshape_estimator import identification as ident
from modeshape_estimator.reference import paper_mac

FS = 1000.0
L = 30.0


def modulated(n, v, f_hz, phase=0.4, margin_s=4.0):
    """2 sin(w t + p) sin(n pi v t / L) on the bridge (0 <= t <= L / v), zero outside."""
    t = np.arange(-margin_s, L / v + margin_s, 1.0 / FS)
    x = v * t
    on = (x >= 0) & (x <= L)
    s = np.where(on, np.sin(n * np.pi * x / L), 0.0)
    i0 = int(np.argmax(on))
    i1 = int(on.size - np.argmax(on[::-1]))
    return t, x, 2.0 * np.sin(2 * np.pi * f_hz * t + phase) * s, i0, i1


@pytest.mark.parametrize('n,v,f', [(1, 2.0, 3.8), (2, 4.0, 15.3), (3, 8.0, 34.5)])
def test_envelope_of_modulated_tone_is_abs_mode_shape(n, v, f):
    t, x, sig, i0, i1 = modulated(n, v, f)
    band = env.pass_band(f, n, v, L, fs_hz=FS)
    y, _, _ = env.band_component(sig, FS, band, margins=(i0, sig.size - i1))
    z = env.analytic_signal(y)
    pos = np.linspace(0.0, L, 21)
    a, _ = env.sample_at_chainage(np.abs(z), x, pos, i0, i1)
    truth = 2.0 * np.abs(np.sin(n * np.pi * pos / L))
    # away from the supports and the nodes (kinks of |sin| the band cannot follow)
    far = (np.abs(np.sin(n * np.pi * pos / L)) > 0.5)
    assert np.max(np.abs(a[far] - truth[far])) < 0.02
    # the envelope of the component is zero off the bridge within the filter's reach
    settle = int(3.0 / band.half_width_hz * FS)
    assert np.max(np.abs(z[:max(i0 - settle, 0)]), initial=0.0) < 1e-3


@pytest.mark.parametrize('n,v,f,phase', [(1, 2.0, 3.8, 0.3), (2, 4.0, 15.3, 2.0),
                                         (3, 2.0, 34.5, -1.2), (3, 8.0, 34.5, 3.0)])
def test_signed_shape_is_the_mode_shape_up_to_a_global_sign(n, v, f, phase):
    t, x, sig, i0, i1 = modulated(n, v, f, phase)
    band = env.pass_band(f, n, v, L, fs_hz=FS)
    y, _, _ = env.band_component(sig, FS, band, margins=(i0, sig.size - i1))
    z = env.analytic_signal(y)
    fit = ident.fit_carrier(z, FS, f + 0.3 * n * v / (2 * L), band.half_width_hz, i0, i1)
    assert fit.found
    assert fit.loaded_frequency_hz == pytest.approx(f, abs=2e-3 * v / L)
    theta = fit.phase_track(ident.weight_integral(z, FS, i0, i1), FS, i0)
    # one mirror pass (supported ends), as the estimator does
    entry = -t[0] * FS
    exit_ = (L / v - t[0]) * FS
    s1 = env.signed_component(z, theta)
    extra = env.mirror_extension(s1, theta, entry, exit_, int(3.0 / band.half_width_hz * FS))
    y2, _, _ = env.band_component(sig + extra, FS, band, margins=(i0, sig.size - i1))
    s2 = env.signed_component(env.analytic_signal(y2), theta)
    pos = np.linspace(0.0, L, 21)
    truth = np.sin(n * np.pi * pos / L)
    for s, tol in ((s1, 0.12), (s2, 0.01)):
        raw, _ = env.sample_at_chainage(s, x, pos, i0, i1)
        shape, scale = env.normalise_shape(raw)
        assert np.max(np.abs(shape - truth)) < tol
        assert abs(scale) == pytest.approx(2.0, rel=0.02)


def test_mirror_extension_is_the_odd_continuation():
    T = 10.0
    t = np.arange(-5.0, T + 5.0, 1.0 / FS)
    s = np.where((t >= 0) & (t <= T), np.sin(np.pi * t / T), 0.0)
    theta = 2 * np.pi * 5.0 * t
    reach = int(4.0 * FS)
    m = env.mirror_extension(s, theta, 5.0 * FS, (T + 5.0) * FS, reach)
    near = (t < 0) & (t > -2.0)                 # untapered half of the reach
    assert np.allclose(m[near], np.sin(np.pi * t[near] / T) * np.cos(theta[near]), atol=1e-6)
    assert np.all(m[(t >= 0) & (t <= T)] == 0.0)
    assert np.all(m[t < -4.0 - 1e-9] == 0.0)


@settings(max_examples=200, deadline=None)
@given(f=st.floats(0.5, 200.0), n=st.integers(1, 8), v=st.floats(0.2, 30.0),
       length=st.floats(5.0, 300.0),
       others=st.lists(st.floats(0.3, 300.0), max_size=4))
def test_pass_band_rule_properties(f, n, v, length, others):
    fs = 2000.0
    band = env.pass_band(f, n, v, length, neighbours_hz=others, fs_hz=fs)
    rate = v / length
    wanted = n * rate / 2 + env.ENVELOPE_FACTOR * rate
    assert band.wanted_half_width_hz == pytest.approx(wanted)
    assert 0.0 < band.lo_hz < f < band.hi_hz < fs / 2
    assert band.half_width_hz <= wanted * (1 + 1e-12)
    for g in others:
        if abs(g - f) > 1e-12:
            assert band.half_width_hz <= env.NEIGHBOUR_FRACTION * abs(g - f) + 1e-12
    if not band.limited_by:
        assert band.half_width_hz == pytest.approx(wanted)
        # both shifted lines inside, with d v / L to spare on each side
        assert band.lo_hz <= f - n * rate / 2 - env.ENVELOPE_FACTOR * rate * (1 - 1e-9)
        assert band.hi_hz >= f + n * rate / 2 + env.ENVELOPE_FACTOR * rate * (1 - 1e-9)
    # faster crossings never get a narrower band (unless clipped)
    faster = env.pass_band(f, n, 2 * v, length, neighbours_hz=others, fs_hz=fs)
    assert faster.half_width_hz >= band.half_width_hz - 1e-12 or faster.limited_by


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=40), st.floats(-1e3, 1e3))
def test_normalise_shape_convention(values, scale):
    a = np.asarray(values)
    if np.max(np.abs(a)) < 1e-6 or abs(scale) < 1e-6:
        return
    u, s = env.normalise_shape(a)
    assert np.max(np.abs(u)) == pytest.approx(1.0)
    first = np.flatnonzero(np.abs(u) >= 0.5)[0]
    assert u[first] > 0
    assert np.allclose(u * s, a)
    v, _ = env.normalise_shape(scale * a)        # any non-zero scale, either sign
    assert np.allclose(u, v, atol=1e-9)


def test_sampling_uses_the_measured_chainage_not_v_t():
    # speed varies +/-40 %: x(t) is far from v_mean t, a function of x must come back
    t = np.arange(0.0, 25.0, 1.0 / FS)
    x = 1.5 * t + 6.0 / np.pi * (1 - np.cos(np.pi * t / 10.0)) - 3.0
    i0 = int(np.argmax(x >= 0))
    i1 = int(np.argmax(x > L))
    g = np.sin(2 * np.pi * x / L) + 0.1 * x
    pos = np.linspace(0.0, L, 21)
    got, _ = env.sample_at_chainage(g, x, pos, i0, i1)
    assert np.allclose(got, np.sin(2 * np.pi * pos / L) + 0.1 * pos, atol=1e-5)
    v_mean = L / ((i1 - i0) / FS)
    naive = np.interp(i0 / FS + pos / v_mean, t, g)
    assert np.max(np.abs(naive - (np.sin(2 * np.pi * pos / L) + 0.1 * pos))) > 0.1


def drifting(n, v, f_hz, drift_rad, margin_s=4.0):
    """sin(n pi x / L) cos(w t + psi(t)): a free vibration whose phase drifts by psi(t)."""
    t = np.arange(-margin_s, L / v + margin_s, 1.0 / FS)
    x = v * t
    on = (x >= 0) & (x <= L)
    s = np.where(on, np.sin(n * np.pi * x / L), 0.0)
    psi = drift_rad * np.clip(v * t / L, 0.0, 1.0) ** 2      # frequency rising linearly
    i0 = int(np.argmax(on))
    i1 = int(on.size - np.argmax(on[::-1]))
    return t, x, s * np.cos(2 * np.pi * f_hz * t + psi), i0, i1


@pytest.mark.parametrize('n,v,f,drift', [(1, 2.0, 3.8, 3.0), (2, 2.0, 15.3, -4.0),
                                         (3, 2.0, 34.5, 2.5)])
def test_tracked_phase_follows_a_drifting_free_vibration(n, v, f, drift):
    # Other vehicles load the deck while they cross: the phase of the free vibration drifts
    # (here psi = drift (t / T)^2, a frequency rising by drift / (pi T) over the crossing).
    # Demodulated with the constant carrier, Re(w) loses cos(psi); the tracked phase gives
    # sin(n pi x / L) back, signs across the nodes included.
    t, x, sig, i0, i1 = drifting(n, v, f, drift)
    band = env.pass_band(f, n, v, L, fs_hz=FS)
    y, _, _ = env.band_component(sig, FS, band, margins=(i0, sig.size - i1))
    z = env.analytic_signal(y)
    theta = 2 * np.pi * f * t
    pos = np.linspace(0.0, L, 21)
    truth = np.sin(n * np.pi * pos / L)
    plain = env.normalise_shape(env.sample_at_chainage(
        env.signed_component(z, theta), x, pos, i0, i1)[0])[0]
    tracked = env.tracked_phase(z, theta, FS, band.half_width_hz, i0, i1)
    shape = env.normalise_shape(env.sample_at_chainage(
        env.signed_component(z, tracked), x, pos, i0, i1)[0])[0]
    assert abs(paper_mac(plain, truth)) < 0.9
    assert abs(paper_mac(shape, truth)) > 0.999
    inner = (pos > 3.0) & (pos < L - 3.0)     # the band's end rounding (no mirror here)
    assert np.max(np.abs(shape[inner] - truth[inner])) < 0.03
    # outside the bridge the correction is held: the carrier runs on
    d = tracked - theta
    assert np.allclose(d[:i0], d[i0], atol=1e-9) and np.allclose(d[i1:], d[i1 - 1], atol=1e-9)


def test_tracked_phase_keeps_a_constant_phase_component():
    # one vehicle, constant modal amplitude: the correction is a constant, the shape unchanged
    t, x, sig, i0, i1 = modulated(2, 2.0, 15.3, phase=0.7)
    band = env.pass_band(15.3, 2, 2.0, L, fs_hz=FS)
    y, _, _ = env.band_component(sig, FS, band, margins=(i0, sig.size - i1))
    z = env.analytic_signal(y)
    theta = 2 * np.pi * 15.3 * t
    d = env.tracked_phase(z, theta, FS, band.half_width_hz, i0, i1) - theta
    # sin(w t + 0.7) = cos(w t + 0.7 - pi / 2): delta = 0.7 - pi / 2 modulo pi
    inner = slice(i0 + int(2.0 * FS), i1 - int(2.0 * FS))
    err = np.angle(np.exp(2j * (d[inner] - (0.7 - np.pi / 2)))) / 2
    assert np.max(np.abs(err)) < 0.01
