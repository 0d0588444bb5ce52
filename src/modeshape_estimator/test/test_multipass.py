"""
Many-passage estimation on synthetic passages with a known shape and random excitation.

Each synthetic passage is what a sensor crossing a randomly excited bridge records: for
each mode ``Re(phi_n(x(t)) A_p(t) exp(i 2 pi f_n t))`` with ``phi_n = sin(n pi x / L)``
and ``A_p`` a stationary complex Ornstein-Uhlenbeck amplitude (correlation time
``tau``), independent per passage, plus white noise. The truth is the sine.
"""
import json

import numpy as np
import pytest

from modeshape_estimator.errors import ConfigError, InsufficientDataError
from modeshape_estimator.multipass import combine_passages, MultiPassConfig
from modeshape_estimator.passage import Passage
from modeshape_estimator.reference import paper_mac, simply_supported_reference

L, V, FS = 30.0, 2.0, 200.0
FREQS = (5.0, 12.0)


def ou_amplitude(rng, n, dt, tau):
    """Stationary complex OU process of unit mean power."""
    a = np.exp(-dt / tau)
    xi = (rng.standard_normal(n) + 1j * rng.standard_normal(n)) * np.sqrt((1 - a * a) / 2)
    out = np.empty(n, complex)
    out[0] = (rng.standard_normal() + 1j * rng.standard_normal()) / np.sqrt(2)
    for k in range(1, n):
        out[k] = a * out[k - 1] + xi[k]
    return out


def synthetic_passage(rng, index, *, tau=1.0, noise=1e-3, repeated=0.0, margin_s=3.0,
                      bounce=0.0):
    n0 = int(margin_s * FS)
    n_br = int(L / V * FS)
    n = n_br + 2 * n0
    t = (np.arange(n) - n0) / FS
    x = V * t
    on = (x >= 0) & (x <= L)
    acc = noise * rng.standard_normal(n)
    for k, f in enumerate(FREQS, start=1):
        phi = np.where(on, np.sin(k * np.pi * x / L), 0.0)
        amp = ou_amplitude(rng, n, 1.0 / FS, tau)
        acc += np.real(phi * amp * np.exp(2j * np.pi * f * t))
        if repeated:
            # what the test vehicle repeats at every passage: a decaying free vibration
            # set off at entry, on the bridge only
            free = repeated * np.exp(-0.3 * t) * np.cos(2 * np.pi * f * t + 0.3)
            acc += np.where(on, free, 0.0)
    if bounce:
        # the vehicle's own bounce (2 Hz, random phase), cut by the record's ends
        acc += bounce * np.cos(2 * np.pi * 2.0 * t + rng.uniform(0, 6.3))
    entry_ns = int(round(n0 / FS * 1e9))
    exit_ns = int(round((n0 + L / V * FS) / FS * 1e9))
    return Passage(index=index, t0_ns=0, fs_hz=FS, accel_m_s2=acc - acc.mean(), chainage_m=x,
                   speed_m_s=np.full(n, V), entry_index=n0,
                   exit_index=int(np.searchsorted(x, L, side='right')), entry_ns=entry_ns,
                   exit_ns=exit_ns, bridge_length_m=L, source='synthetic')


@pytest.fixture(scope='module')
def passages():
    rng = np.random.default_rng(11)
    return [synthetic_passage(rng, i) for i in range(40)]


@pytest.fixture(scope='module')
def reference():
    return simply_supported_reference(L, 2, FREQS)


def config(**kw):
    base = dict(modes=2, frequencies_hz=FREQS, vehicle_frequency_hz=2.0, bootstrap=100,
                seed=1)
    base.update(kw)
    return MultiPassConfig(**base)


def test_rms_and_signs_follow_the_shape_and_converge(passages, reference):
    """N = 40: paper measure >= 0.99 for both modes, mode 2's node found, gain over N = 1."""
    res = combine_passages(passages, config(), reference)
    truth = reference.shapes_at(np.linspace(0, L, 21))
    for m in res.modes:
        assert m.paper_mac >= 0.99, m.mode
        assert m.paper_mac == pytest.approx(paper_mac(m.shape, truth[m.mode - 1]))
        curve = np.array(m.paper_mac_vs_n)
        assert curve.size == 40 and m.convergence_n[-1] == 40
        # one passage carries the random amplitude; many average it out
        assert np.mean(curve[:3]) < curve[-1] - 0.01
        assert m.self_paper_mac_vs_n[-1] == pytest.approx(1.0)
    s2 = np.array(res.mode(2).shape)
    assert s2[5] > 0.5 and s2[15] < -0.5          # 7.5 m and 22.5 m: opposite lobes
    # the bootstrap band holds the truth at most interior points (95 % pointwise bands)
    for m in res.modes:
        lo, hi, tr = np.array(m.band_lo), np.array(m.band_hi), truth[m.mode - 1]
        inside = (tr[1:-1] >= lo[1:-1] - 0.02) & (tr[1:-1] <= hi[1:-1] + 0.02)
        assert inside.mean() >= 0.7, m.mode
        assert 0.9 <= m.bootstrap_paper_mac[1] <= 1.0
    # RMS of the envelope across passages: |phi| sqrt(E|A|^2) = 1 at mid-span (25 %)
    rms = np.array(res.mode(1).rms_m_s2)
    assert rms[10] == pytest.approx(1.0, rel=0.25)


def test_repeated_component_is_removed(reference):
    """A free vibration repeated at every entry biases the RMS unless it is subtracted."""
    rng = np.random.default_rng(5)
    ps = [synthetic_passage(rng, i, repeated=1.5) for i in range(30)]
    on = combine_passages(ps, config(bootstrap=0), reference)
    off = combine_passages(ps, config(bootstrap=0, remove_repeated=False), reference)
    for k in (1, 2):
        assert on.mode(k).paper_mac >= 0.98
        assert on.mode(k).paper_mac > off.mode(k).paper_mac + 0.005


def test_margin_taper_keeps_the_record_end_out_of_the_shape(reference):
    """A large out-of-band bounce stopping at the record end rings into the pass band."""
    rng = np.random.default_rng(8)
    ps = [synthetic_passage(rng, i, bounce=200.0, margin_s=1.0) for i in range(20)]
    # the support-transient fit also removes part of that ringing: keep it out here
    on = combine_passages(ps, config(bootstrap=0, support_transients=False), reference)
    off = combine_passages(ps, config(bootstrap=0, taper_margins=False,
                                      support_transients=False), reference)
    for k in (1, 2):
        assert abs(on.mode(k).shape[-1]) < 0.25
        assert abs(off.mode(k).shape[-1]) > abs(on.mode(k).shape[-1]) + 0.3
        assert on.mode(k).paper_mac >= 0.98
        assert on.mode(k).paper_mac > off.mode(k).paper_mac + 0.02


def test_frequencies_identified_from_the_averaged_spectrum(passages):
    res = combine_passages(passages[:10], config(frequencies_hz=(0.0,), bootstrap=0))
    found = [m.frequency_hz for m in res.modes]
    np.testing.assert_allclose(found, FREQS, atol=0.1)


def test_result_serialises_and_bad_inputs_are_named(passages, reference):
    res = combine_passages(passages[:3], config(bootstrap=5), reference)
    d = json.loads(json.dumps(res.to_dict()))
    assert d['schema'] == 'modeshape_estimator/multipass/v1' and d['n_passages'] == 3
    assert len(d['modes'][0]['shape']) == 21
    with pytest.raises(ConfigError, match='frequencies_hz'):
        MultiPassConfig(modes=3, frequencies_hz=(1.0, 2.0))
    with pytest.raises(ConfigError, match='bin_m'):
        MultiPassConfig(bin_m=-1.0)
    with pytest.raises(ConfigError, match='nonsense'):
        MultiPassConfig.from_dict({'nonsense': 1})
    assert MultiPassConfig.from_dict(config().to_dict()) == config()
    partial = passages[0].__class__(**{**passages[0].__dict__, 'status': 'partial',
                                       'reason': 'cut'})
    with pytest.raises(InsufficientDataError):
        combine_passages([partial], config())
    res = combine_passages([partial] + passages[:3], config(bootstrap=0))
    assert res.n_passages == 3 and any('skipped' in w for w in res.warnings)


def test_margin_taper_is_the_envelope_window_and_reaches_zero():
    """One window serves both estimators: ``phase`` 0.5 is envelope's, 0 ends exactly at 0."""
    from modeshape_estimator import envelope as env
    from modeshape_estimator.multipass_components import margin_taper
    n, i0, i1 = 50, 12, 41
    assert np.array_equal(margin_taper(n, i0, i1, phase=0.5), env.margin_taper(n, i0, i1))
    w = margin_taper(n, i0, i1, phase=0.0)
    assert w[0] == 0.0 and w[-1] == pytest.approx(0.0, abs=1e-15)
    assert np.all(w[i0:i1] == 1.0) and np.all(np.diff(w[:i0]) > 0)
    assert np.all(np.diff(w[i1:]) < 0)
    # a half cosine sampled at half-sample offsets: w[k] + w[i0 - 1 - k] = 1 on each margin
    half = margin_taper(n, i0, i1, phase=0.5)
    assert np.allclose(half[:i0] + half[:i0][::-1], 1.0, rtol=0, atol=1e-12)
    assert np.allclose(half[i1:] + half[i1:][::-1], 1.0, rtol=0, atol=1e-12)
    with pytest.raises(ConfigError, match='phase=2'):
        margin_taper(n, i0, i1, phase=2.0)


def test_config_shares_the_estimator_settings():
    """The shared settings are EstimatorConfig's own; the three that differ say why."""
    import dataclasses
    from modeshape_estimator.pipeline import EstimatorConfig
    mine = {f.name: f for f in dataclasses.fields(MultiPassConfig)}
    theirs = {f.name: f for f in dataclasses.fields(EstimatorConfig)}
    common = set(mine) & set(theirs)
    assert {'modes', 'grid_points', 'filter_order', 'settle_cycles', 'shift_factor',
            'neighbour_fraction', 'search_bands_hz', 'min_frequency_hz'} <= common
    differ = {'min_snr', 'min_relative_amplitude', 'envelope_factor'}
    for name in common - differ:
        assert mine[name].default == theirs[name].default, name
        assert dict(mine[name].metadata) == dict(theirs[name].metadata), name
    for name in differ:
        assert mine[name].default != theirs[name].default, name
        assert 'on purpose' in mine[name].metadata['description'], name


def test_summed_spectrum_of_steady_tones_shows_their_rms_amplitude(passages):
    """Passage p a tone of amplitude A_p: the averaged spectrum peaks at sqrt(mean A_p^2)."""
    from modeshape_estimator.multipass import averaged_spectrum
    amps = np.array([0.5, 1.0, 2.0, 0.25])
    f_hz = 7.3
    tones = []
    for a, p in zip(amps, passages):
        t = np.arange(p.accel_m_s2.size) / p.fs_hz
        tones.append(p.__class__(**{**p.__dict__,
                                    'accel_m_s2': a * np.sin(2 * np.pi * f_hz * t + a)}))
    spec = averaged_spectrum(tones)
    k = int(np.argmax(spec.amplitude))
    assert spec.freq_hz[k] == pytest.approx(f_hz, abs=spec.freq_hz[1])
    # Hann window, 8x zero padding: the sampled peak is within 0.5 % of the true one
    assert spec.amplitude[k] == pytest.approx(np.sqrt(np.mean(amps ** 2)), rel=5e-3)
    assert spec.resolution_hz == pytest.approx(FS / (L / V * FS), rel=1e-2)


def test_passages_here_and_on_a_cluster_are_not_mixed(passages):
    from modeshape_estimator.multipass import RemotePassage
    from modeshape_estimator.multipass_partials import summarise
    remote = RemotePassage(None, 0, summarise(passages[0]))
    assert remote.bridge_length_m == L
    with pytest.raises(ConfigError, match='mix 1 RemotePassage.*2 Passage'):
        combine_passages([remote] + passages[1:3], config())
