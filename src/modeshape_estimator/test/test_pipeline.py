"""The estimator end to end on closed-form passages; configuration; plots."""
import re

import numpy as np
import pytest

from modeshape_estimator.errors import ConfigError
from modeshape_estimator.passage import extract_passages, PassageConfig
from modeshape_estimator.pipeline import estimate, EstimatorConfig, make_passage_buffer
from modeshape_estimator.reference import simply_supported, simply_supported_reference

NS = 1_000_000_000
L = 30.0
FREQS = (3.83, 15.3, 34.4)
AMPS = (2.3e-3, 5e-5, 7e-6)      # the paper's case at 2 m/s (DESIGN.md)


def closed_form_drive(v, *, fs=1000.0, margin_m=5.0, vehicle_hz=2.075, seed=0,
                      zeta=0.0):
    """
    Vehicle record of the closed-form model: sum_n A_n sin(n pi x / L) sin(w_n t + p_n).

    Plus the vehicle's free vibration everywhere, gravity, and odometry at 50 Hz.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(-margin_m / v, (L + margin_m) / v, 1.0 / fs)
    x = v * t
    on = (x >= 0) & (x <= L)
    f = 9.81 + 4e-3 * np.sin(2 * np.pi * vehicle_hz * t + 0.3)
    for n, (fn, an) in enumerate(zip(FREQS, AMPS), start=1):
        decay = np.exp(-zeta * 2 * np.pi * fn * np.maximum(t, 0.0))   # free vibration
        f = f + an * decay * np.where(on, np.sin(n * np.pi * x / L), 0.0) * np.sin(
            2 * np.pi * fn * t + rng.uniform(0, 2 * np.pi))
    t_ns = 5 * NS + np.round((t - t[0]) * NS).astype(np.int64)
    k = np.arange(0, t.size, int(fs / 50))
    (p,) = extract_passages(t_ns, f, t_ns[k], x[k], np.full(k.size, v), bridge_length_m=L)
    return p


@pytest.mark.parametrize('v', [2.0, 8.0])
def test_closed_form_passage_gives_frequencies_and_signed_shapes(v):
    p = closed_form_drive(v)
    ref = simply_supported_reference(L, 3, FREQS)
    r = estimate(p, EstimatorConfig(), ref)
    assert r.vehicle_frequency_source == 'off_bridge'
    assert r.vehicle_frequency_hz == pytest.approx(2.075, rel=2e-3)
    assert [m.mode for m in r.modes] == [1, 2, 3]
    pos = np.linspace(0.0, L, 21)
    for m, fn, an in zip(r.modes, FREQS, AMPS):
        assert m.frequency_hz == pytest.approx(fn, abs=0.05 * v / L)   # 5 % of 1/T
        assert m.reference_frequency_hz == fn
        assert np.allclose(m.positions_m, pos)
        truth = np.sin(m.mode * np.pi * pos / L)
        assert np.max(np.abs(np.array(m.shape) - truth)) < 0.02
        assert m.paper_mac > 0.9999 and m.mac == pytest.approx(m.paper_mac ** 2)
        # raw envelope in m/s^2: the component's amplitude times |shape|
        far = np.abs(truth) > 0.5
        assert np.allclose(np.array(m.envelope)[far], an * np.abs(truth[far]), rtol=0.03)
        assert m.band_hz[0] < fn < m.band_hz[1]


def test_array_reference_and_custom_positions():
    p = closed_form_drive(4.0)
    pos = np.linspace(3.0, 27.0, 9)
    r1 = estimate(p, None, simply_supported(L, 3, pos), positions_m=pos)
    r2 = estimate(p, None, simply_supported_reference(L, 3), positions_m=pos)
    for a, b in zip(r1.modes, r2.modes):
        assert a.paper_mac == pytest.approx(b.paper_mac, abs=1e-12)
        assert np.allclose(a.positions_m, pos)
    assert r1.modes[0].reference_frequency_hz is None
    assert estimate(p).modes[0].mac is None


def test_config_validation_names_the_value_and_range():
    with pytest.raises(ConfigError, match=r"modes.*0.*\[1"):
        EstimatorConfig(modes=0)
    with pytest.raises(ConfigError, match='bridge_length_m'):
        EstimatorConfig(bridge_length_m=-1.0)
    with pytest.raises(ConfigError, match='one .lo, hi. pair per mode'):
        EstimatorConfig(modes=3, search_bands_hz=(1.0, 2.0))
    with pytest.raises(ConfigError, match='lo < hi'):
        EstimatorConfig(modes=1, search_bands_hz=(5.0, 2.0))
    with pytest.raises(ConfigError, match='unknown key'):
        EstimatorConfig.from_dict({'mode': 3})
    with pytest.raises(ConfigError, match='min_margin_s'):
        PassageConfig(min_margin_s=10.0, max_margin_s=5.0)
    p = closed_form_drive(8.0, fs=200.0)
    with pytest.raises(ConfigError, match=r'max_frequency_hz=150.0 Hz is not below the '
                                          r'Nyquist frequency 100 Hz'):
        estimate(p, EstimatorConfig(max_frequency_hz=150.0))
    cfg = EstimatorConfig.from_dict({'modes': 2, 'passage': {'margin_fraction': 1.0}})
    assert cfg.modes == 2 and cfg.passage.margin_fraction == 1.0
    assert EstimatorConfig.from_dict(cfg.to_dict()) == cfg
    buf = make_passage_buffer(cfg)
    assert buf.length_m == cfg.bridge_length_m and buf.config == cfg.passage


def test_search_bands_and_given_vehicle_frequency():
    p = closed_form_drive(2.0)
    cfg = EstimatorConfig(modes=2, vehicle_frequency_hz=2.075,
                          search_bands_hz=(10.0, 20.0, 30.0, 40.0))
    r = estimate(p, cfg)
    assert r.vehicle_frequency_source == 'given'
    assert [round(m.frequency_hz, 2) for m in r.modes] == [15.3, 34.4]


def test_plots_are_written(tmp_path):
    from matplotlib.image import imread
    from modeshape_estimator import plots
    from modeshape_estimator.result import EstimationResult
    r = estimate(closed_form_drive(4.0), None, simply_supported_reference(L, 3))
    a = plots.plot_shapes(r, tmp_path / 'shapes.png')
    b = plots.plot_spectrum(r, tmp_path / 'spectrum.png')
    c = plots.plot_spectrum(EstimationResult.from_json(r.to_json()), tmp_path / 'no_spec.png')
    for path, (w, h) in ((a, (770, int(110 * (2.4 * 3 + 0.6)))), (b, (825, 418)),
                         (c, (825, 418))):
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        img = imread(path)
        assert img.shape[1] == w and abs(img.shape[0] - h) <= 1
        assert img[..., :3].std() > 0.05          # not a blank canvas


def test_mode_numbers_follow_the_reference_frequencies_when_a_mode_is_missed():
    p = closed_form_drive(2.0)
    # search bands that skip mode 2: the picks are modes 1 and 3 of the reference
    cfg = EstimatorConfig(modes=2, search_bands_hz=(3.0, 5.0, 30.0, 40.0))
    r = estimate(p, cfg, simply_supported_reference(L, 3, FREQS))
    assert [m.mode for m in r.modes] == [1, 3]
    assert r.modes[1].paper_mac > 0.9999
    assert [m.mode for m in estimate(p, cfg).modes] == [1, 2]     # no reference: in order


def test_a_decaying_bridge_vibration_is_reported():
    # 2 % damping: the free vibration set off at entry decays along the crossing, so the
    # envelope stops following the shape (DESIGN.md); the estimator must say so
    r = estimate(closed_form_drive(2.0, zeta=0.02), None, simply_supported_reference(L, 3))
    ratios = [m.half_energy_ratio for m in r.modes]
    assert all(q < 0.5 for q in ratios[1:])
    assert sum('energy in the second half' in w for w in r.warnings) >= 2
    # undamped: both halves alike, no such warning
    r0 = estimate(closed_form_drive(2.0), None, simply_supported_reference(L, 3))
    assert all(0.9 < m.half_energy_ratio < 1.1 for m in r0.modes)
    assert not any('energy in the second half' in w for w in r0.warnings)


def test_a_line_that_does_not_vanish_at_the_supports_is_not_a_mode():
    # a steady line switched on at entry (as the element-passing excitation of an FE deck,
    # or a road-periodic one) below mode 1: picked first by frequency, rejected by the
    # support check, and mode 1 found instead
    p = closed_form_drive(2.0)
    t = p.t_s
    line = np.zeros(t.size)
    on = p.on_bridge
    line[on] = 2e-5 * np.sin(2 * np.pi * 1.333 * t[on])
    from modeshape_estimator.passage import Passage
    import dataclasses
    q = dataclasses.replace(p, accel_m_s2=p.accel_m_s2 + line)
    assert isinstance(q, Passage)
    r = estimate(q, None, simply_supported_reference(L, 3))
    assert [round(m.frequency_hz, 1) for m in r.modes] == [3.8, 15.3, 34.4]
    assert any(re.search(r'peak at 1\.33\d* Hz rejected', w) for w in r.warnings)
    assert all(m.support_level < 0.2 for m in r.modes)
    r2 = estimate(q, EstimatorConfig(support_check=False), simply_supported_reference(L, 3))
    assert r2.modes[0].peak_frequency_hz == pytest.approx(1.333, abs=0.05)
    assert r2.modes[0].support_level > 0.3
    assert any('does not vanish at the supports' in w for w in r2.warnings)


def test_no_step_is_reported_for_a_single_vehicle():
    # the step fit (experimental, off by default) keeps a constant free vibration alone
    cfg = EstimatorConfig(amplitude_steps=True)
    for v in (2.0, 8.0):
        r = estimate(closed_form_drive(v), cfg, simply_supported_reference(L, 3))
        assert not any('free vibration of the bridge changed' in w for w in r.warnings)
        assert all(m.paper_mac > 0.9999 for m in r.modes)
