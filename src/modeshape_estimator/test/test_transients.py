"""Impulsive transients: contact operator, inverse, detection and removal on closed forms."""
import numpy as np
import pytest
from scipy import signal

from modeshape_estimator.errors import ConfigError, IdentificationError
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import simply_supported_reference
from modeshape_estimator.shapes import passage_from_arrays
from modeshape_estimator.transients import (body_acceleration, contact_acceleration,
                                            detect_transients, fit_sprung_mass,
                                            remove_transients)

FS = 1000.0
F_V = 2.0           # sprung-mass frequency, Hz
SPEED = 4.0         # m/s
LENGTH = 30.0       # bridge, m
MARGIN = 5.0        # approach and exit, m
HEIGHT, BUMP = 0.01, 0.3    # bump height and length, m


def _drive():
    """Time (s), chainage (m), entry and exit indices of a constant-speed drive."""
    t = np.arange(0.0, (LENGTH + 2 * MARGIN) / SPEED, 1.0 / FS)
    x = SPEED * t - MARGIN
    return t, x, int(np.searchsorted(x, 0.0)), int(np.searchsorted(x, LENGTH))


def _bump_road(x):
    """Raised-cosine bumps at both supports: elevation (m) and its second derivative (1/m)."""
    z, d2 = np.zeros_like(x), np.zeros_like(x)
    k = 2.0 * np.pi / BUMP
    for xj in (0.0, LENGTH):
        s = x - xj
        inside = np.abs(s) < 0.5 * BUMP
        z += np.where(inside, 0.5 * HEIGHT * (1.0 + np.cos(k * s)), 0.0)
        d2 += np.where(inside, -0.5 * HEIGHT * k ** 2 * np.cos(k * s), 0.0)
    return z, d2


def _sprung_mass_accel(t, u):
    """Body acceleration of an undamped sprung mass over the contact path u(t) (lsim)."""
    w2 = (2.0 * np.pi * F_V) ** 2
    # a = s^2 w^2 / (s^2 + w^2) u = w^2 u - w^4 / (s^2 + w^2) u
    _, y, _ = signal.lsim(([w2 ** 2], [1.0, 0.0, w2]), u, t)
    return w2 * u - y


def _bridge_part(t, x, f_hz=5.0, amp=2e-3):
    """Return a bridge-like component: amp sin(pi x / L) cos(2 pi f t) on the deck, zero off it."""
    on = (x >= 0.0) & (x <= LENGTH)
    return np.where(on, amp * np.sin(np.pi * x / LENGTH) * np.cos(2 * np.pi * f_hz * t), 0.0)


def test_contact_operator_annihilates_free_vibration():
    t = np.arange(0.0, 10.0, 1.0 / FS)
    a = 1.5 * np.cos(2 * np.pi * F_V * t + 0.3)
    u = contact_acceleration(a, FS, F_V)
    # the central difference's own error: (pi f_v / fs)^2 / 3 of the amplitude
    assert np.max(np.abs(u)) <= 1.5 * (np.pi * F_V / FS) ** 2


def test_contact_acceleration_of_a_bump_is_the_road_curvature():
    t, x, _, _ = _drive()
    z, d2 = _bump_road(x)
    a = _sprung_mass_accel(t, z)
    u = contact_acceleration(a, FS, F_V)
    truth = SPEED ** 2 * d2
    peak = np.max(np.abs(truth))
    assert peak == pytest.approx(0.5 * HEIGHT * (2 * np.pi / BUMP) ** 2 * SPEED ** 2)
    # the curvature jumps at the bump's edges; the second difference smears a jump over the
    # samples on either side of it
    jump = np.abs(np.diff(truth, prepend=truth[0])) > 0.05 * peak
    inner = ~np.convolve(jump, np.ones(5), mode='same').astype(bool)
    assert np.max(np.abs(u - truth)[inner]) <= 0.02 * peak
    far = np.ones(t.size, bool)
    for xj in (0.0, LENGTH):
        far &= np.abs(x - xj) > BUMP
    assert np.max(np.abs(u[far])) <= 1e-3 * peak


def test_body_acceleration_inverts_the_contact_operator_away_from_f_v():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 12.0, 1.0 / FS)
    win = signal.windows.tukey(t.size, 0.3)
    x = win * sum(rng.uniform(0.5, 1.0) * np.cos(2 * np.pi * f * t + rng.uniform(0, 6))
                  for f in (4.5, 15.3, 34.3))
    y = body_acceleration(contact_acceleration(x, FS, F_V), FS, F_V, notch_hz=0.2)
    assert np.max(np.abs(y - x)) <= 1e-3 * np.max(np.abs(x))


def test_body_acceleration_zeroes_the_band_around_f_v():
    # a Hann-windowed tone 0.05 Hz off f_v: main lobe +/- 2 / 60 s, inside the zeroed band
    t = np.arange(0.0, 60.0, 1.0 / FS)
    tone = signal.windows.hann(t.size) * np.cos(2 * np.pi * (F_V + 0.05) * t)
    y = body_acceleration(tone, FS, F_V, notch_hz=0.2)
    assert np.max(np.abs(y)) <= 1e-2
    with pytest.raises(ConfigError, match='notch_hz'):
        body_acceleration(tone, FS, F_V, notch_hz=0.0)


def test_no_transient_in_a_smooth_noisy_record():
    t, x, i0, i1 = _drive()
    rng = np.random.default_rng(7)
    a = _bridge_part(t, x) + 1e-4 * rng.standard_normal(t.size)
    assert detect_transients(a, FS, i0, i1, vehicle_hz=F_V) == []
    cleaned = remove_transients(a, FS, i0, i1, x, vehicle_hz=F_V,
                                exclusion_half_width_hz=0.4)
    assert cleaned.transients == () and cleaned.notes == ()
    assert cleaned.accel_m_s2 is not None and np.array_equal(cleaned.accel_m_s2, a)
    with pytest.raises(ConfigError, match='vehicle_hz'):
        detect_transients(a, FS, i0, i1, vehicle_hz=0.0)


def test_bumps_found_where_they_are_and_removed_with_the_ringing():
    t, x, i0, i1 = _drive()
    z, _ = _bump_road(x)
    bridge = _bridge_part(t, x)
    a = _sprung_mass_accel(t, z) + bridge
    ringing = np.max(np.abs(a[i0 + 200:i1 - 200]))
    assert ringing > 100 * np.max(np.abs(bridge))        # the ringing dwarfs the bridge
    cleaned = remove_transients(a, FS, i0, i1, x, vehicle_hz=F_V,
                                exclusion_half_width_hz=0.4)
    assert len(cleaned.transients) == 2
    for tr, xj in zip(cleaned.transients, (0.0, LENGTH)):
        # the cut covers the bump (+/- half its length) and a few samples more
        assert tr.start_m <= xj - 0.5 * BUMP + 1e-9 and tr.end_m >= xj + 0.5 * BUMP - 1e-9
        assert tr.end_m - tr.start_m <= BUMP + 10 * SPEED / FS
    assert 'impulsive road transient' in cleaned.notes[0]
    # in the bridge component's band (what the estimator looks at) the record is the bridge's
    sos = signal.butter(4, [3.5, 6.5], btype='bandpass', fs=FS, output='sos')
    err = signal.sosfiltfilt(sos, cleaned.accel_m_s2 - bridge)
    assert np.max(np.abs(err[i0:i1])) <= 0.005 * np.max(np.abs(bridge))


def test_the_cut_keeps_the_deck_deflection_under_the_bump():
    # the contact point also follows the deck's deflection line (-d sin^2(pi x / L) on the
    # deck, its curvature switched on at the support): the cut takes the bumps out and keeps
    # the response to the deflection
    t, x, i0, i1 = _drive()
    z, _ = _bump_road(x)
    on = (x >= 0.0) & (x <= LENGTH)
    deck = np.where(on, -2e-3 * np.sin(np.pi * x / LENGTH) ** 2, 0.0)
    a_deck = _sprung_mass_accel(t, deck)
    cleaned = remove_transients(_sprung_mass_accel(t, z + deck), FS, i0, i1, x,
                                vehicle_hz=F_V, exclusion_half_width_hz=0.4)
    assert len(cleaned.transients) == 2
    # the sprung mass fitted to its free vibration off the bridge: the one simulated
    assert cleaned.fitted and cleaned.vehicle_hz == pytest.approx(F_V, rel=1e-4)
    assert cleaned.damping_ratio < 1e-4
    # the drive without bumps through the same band stop around f_v
    f_v = cleaned.vehicle_hz
    same = body_acceleration(contact_acceleration(a_deck, FS, f_v), FS, f_v, notch_hz=0.2)
    # the cut keeps the slow part (below 1 Hz: within 1 %; zeroing the cuts instead loses
    # ~10 %); above f_v the curvature's switching on at the supports is rounded off
    err = cleaned.accel_m_s2 - same
    slow = signal.butter(4, 1.0, fs=FS, output='sos')
    assert np.max(np.abs(signal.sosfiltfilt(slow, err))) <= 0.01 * np.max(
        np.abs(signal.sosfiltfilt(slow, same)))
    assert np.max(np.abs(err)) <= 0.1 * np.max(np.abs(same))


@pytest.mark.parametrize('zeta', [0.0, 0.05, 0.2])
def test_sprung_mass_fitted_to_its_damped_free_vibration(zeta):
    # closed form: a = g + A exp(-zeta w t) cos(w_d t + p), w_d = w sqrt(1 - zeta^2)
    w = 2 * np.pi * F_V
    t = np.arange(0.0, 0.8, 1.0 / FS)        # 1.6 periods, as after a fast exit
    a = 9.81 + 1.5 * np.exp(-zeta * w * t) * np.cos(w * np.sqrt(1 - zeta ** 2) * t + 0.4)
    f_v, z = fit_sprung_mass(a, FS, [(0, t.size)], vehicle_hz=1.05 * F_V)
    assert f_v == pytest.approx(F_V, rel=1e-4)
    assert z == pytest.approx(zeta, abs=1e-4)
    # less than one period, or a frequency 10 % off the first value: no fit
    assert fit_sprung_mass(a, FS, [(0, 300)], vehicle_hz=F_V) is None
    assert fit_sprung_mass(a, FS, [(0, t.size)], vehicle_hz=1.2 * F_V) is None


def test_damped_contact_operator_annihilates_the_damped_free_vibration():
    zeta = 0.1
    w = 2 * np.pi * F_V
    t = np.arange(0.0, 5.0, 1.0 / FS)
    a = 1.5 * np.exp(-zeta * w * t) * np.cos(w * np.sqrt(1 - zeta ** 2) * t)
    u = contact_acceleration(a, FS, F_V, damping_ratio=zeta)
    # the rigid road under the wheel once the lag's unknown initial state has died out
    # (5 time constants 2 zeta / w); the bilinear lag is exact to O((w / fs)^2)
    settled = int(np.ceil(5 * 2 * zeta / w * FS))
    assert np.max(np.abs(u[settled:])) <= 50 * (w / FS) ** 2 * 1.5
    undamped = contact_acceleration(a, FS, F_V)
    assert np.max(np.abs(undamped[settled:])) >= 2 * zeta * 1.5 * 0.5


def test_a_change_of_road_slope_is_no_bump():
    # the road kinks upward by 2 % at 10 m (onto a deck deflected by traffic, say): an
    # impulse of the contact acceleration of one sign, detected but not cut
    t, x, i0, i1 = _drive()
    kink = 0.02 * np.maximum(x - 10.0, 0.0)
    a = _sprung_mass_accel(t, kink) + _bridge_part(t, x)
    assert detect_transients(a, FS, i0, i1, vehicle_hz=F_V)
    cleaned = remove_transients(a, FS, i0, i1, x, vehicle_hz=F_V,
                                exclusion_half_width_hz=0.4)
    assert cleaned.transients == ()
    assert np.array_equal(cleaned.accel_m_s2, a)


def test_the_pipeline_cuts_the_bumps_unless_told_not_to():
    # the sprung mass over bumps at both supports, a 5 Hz half-sine mode on the deck: with
    # the cut (default) the pipeline finds the mode and its shape; with cut_transients off
    # (the record as measured, the paper's method) the ringing buries it
    t, x, i0, i1 = _drive()
    z, _ = _bump_road(x)
    a = _sprung_mass_accel(t, z) + _bridge_part(t, x)
    p = passage_from_arrays(FS, a, x, np.full(t.size, SPEED), i0, i1, LENGTH,
                            source='synthetic')
    ref = simply_supported_reference(LENGTH, 1)
    res = estimate(p, EstimatorConfig(modes=1), ref)
    assert any('impulsive road transient' in w for w in res.warnings)
    (mode,) = res.modes
    assert mode.frequency_hz == pytest.approx(5.0, abs=0.1 * SPEED / LENGTH)
    assert mode.paper_mac >= 0.999
    with pytest.raises(IdentificationError, match='no spectral peak'):
        estimate(p, EstimatorConfig(modes=1, cut_transients=False), ref)
