"""Trust figure on synthetic components with a known SNR, decay and coherence."""
import math

import numpy as np
import pytest

from modeshape_estimator.errors import ConfigError
from modeshape_estimator.trust import mode_trust, Trust

L, V, FS, F = 30.0, 2.0, 200.0, 5.0
N0 = int(3 * FS)                      # 3 s margins
N_BR = int(L / V * FS)
T = (np.arange(N_BR + 2 * N0) - N0) / FS
X = V * T
ON = (X >= 0) & (X <= L)
BAND = (F - 0.5, F + 0.5)


def trust(sig, **kw):
    return mode_trust(sig, FS, BAND, frequency_hz=F, entry_index=N0, exit_index=N0 + N_BR,
                      **kw)


def shape(n=1):
    return np.where(ON, np.abs(np.sin(n * np.pi * X / L)), 0.0) * np.where(
        np.sin(n * np.pi * X / L) >= 0, 1.0, -1.0)


def test_snr_of_a_tone_in_white_noise_matches_its_definition():
    """Steady tone of amplitude a, white noise sigma: SNR = (a^2 / 2) / (2 sigma^2 / fs B)."""
    rng = np.random.default_rng(0)
    for target_db in (10.0, 30.0):
        sigma = math.sqrt(0.5 / (10 ** (target_db / 10) * 2.0 / FS * 1.0))
        sig = np.cos(2 * np.pi * F * T + 0.4) + sigma * rng.standard_normal(T.size)
        tr = trust(sig, damping_ratio=0.0)
        assert tr.snr_db == pytest.approx(target_db, abs=1.5)
    assert not trust(0.3 * rng.standard_normal(T.size)).trusted
    low = trust(np.cos(2 * np.pi * F * T) * ON + 3.0 * rng.standard_normal(T.size))
    assert not low.trusted and 'noise floor' in low.reason


def test_undamped_free_vibration_is_trusted_only_without_assumed_damping():
    sig = shape(2) * np.cos(2 * np.pi * F * T)
    ok = trust(sig, damping_ratio=0.0)
    assert ok.trusted and ok.coherence > 0.99 and ok.decay == pytest.approx(1.0, abs=0.02)
    assert ok.expected_decay == 1.0
    # 2 % damping would have decayed a free vibration to exp(-0.02 w T) = 7.8e-5; this one
    # keeps its level, so something else sustains it
    kept = trust(sig, damping_ratio=0.02)
    assert not kept.trusted and 'sustained' in kept.reason
    assert kept.expected_decay == pytest.approx(math.exp(-0.02 * 2 * math.pi * F * 15.0),
                                                rel=0.02)


def test_decaying_free_vibration_is_flagged_with_its_decay():
    """Decay measured from the thirds equals exp(-zeta w T) within 15 % (symmetric shape)."""
    zeta = 0.002
    sig = shape(1) * np.exp(-zeta * 2 * np.pi * F * T) * np.cos(2 * np.pi * F * T)
    tr = trust(sig, damping_ratio=zeta)
    expected = math.exp(-zeta * 2 * np.pi * F * 15.0)
    assert tr.decay == pytest.approx(expected, rel=0.15)
    assert tr.expected_decay == pytest.approx(expected, rel=0.02)
    assert not tr.trusted and 'decays' in tr.reason
    slight = trust(shape(1) * np.exp(-0.0002 * 2 * np.pi * F * T) * np.cos(2 * np.pi * F * T),
                   damping_ratio=0.0002)
    assert slight.trusted and slight.decay > 0.9


def test_randomly_excited_component_is_flagged_as_random():
    """A wandering phase (OU amplitude, correlation 2 s) gives a low carrier coherence."""
    rng = np.random.default_rng(3)
    a = np.exp(-1 / FS / 2.0)
    amp = np.empty(T.size, complex)
    amp[0] = 1.0
    xi = (rng.standard_normal(T.size) + 1j * rng.standard_normal(T.size)) * math.sqrt(
        (1 - a * a) / 2)
    for k in range(1, T.size):
        amp[k] = a * amp[k - 1] + xi[k]
    sig = np.real(shape(1) * amp * np.exp(2j * np.pi * F * T))
    tr = trust(sig, damping_ratio=0.0)
    assert tr.coherence < 0.9 and not tr.trusted and 'random' in tr.reason
    assert isinstance(tr, Trust) and tr.to_dict()['trusted'] is False


def test_bad_inputs_are_named():
    sig = np.zeros(T.size)
    with pytest.raises(ConfigError, match='band_hz'):
        mode_trust(sig, FS, (5.0, 4.0))
    with pytest.raises(ConfigError, match='exit_index'):
        mode_trust(sig, FS, BAND, entry_index=10, exit_index=5)
    with pytest.raises(ConfigError, match='damping_ratio'):
        mode_trust(sig, FS, BAND, damping_ratio=-0.1)


def test_step_fit_trust_rules():
    from modeshape_estimator.trust import step_fit_trust, Trust
    flagged = Trust(19.0, 2.0, False, 'carrier coherence 0.75 < 0.9', 0.75, 1.0)
    # threshold 20 dB less 10 log10(3) for a fit band three times the shape's
    good = step_fit_trust(flagged, 16.0, 2, band_ratio=3.0)
    assert good.trusted and good.fit_db == 16.0 and '2 steps' in good.reason
    assert good.coherence == 0.75 and good.snr_db == 19.0        # kept for the record
    assert not step_fit_trust(flagged, 14.9, 2, band_ratio=3.0).trusted
    assert not step_fit_trust(flagged, 19.0, 1, band_ratio=1.0).trusted
    # damping that predicts a decay the fit does not hold keeps the flag at any fit
    damped = Trust(30.0, 1.0, False, 'decay expected', 0.99, 0.2)
    out = step_fit_trust(damped, 40.0, 1, band_ratio=3.0)
    assert not out.trusted and 'no decay' in out.reason
    assert out.to_dict()['fit_db'] == 40.0
