"""Accelerometer model against its definitions: density, filter gain, range, ADC, RNG."""
import numpy as np
import pytest
from scipy import signal

from vehicle_sensor.accelerometer import (Accelerometer, AccelerometerConfig,
                                          decimation_factor, G0_M_S2)
from vehicle_sensor.errors import ConfigError, StreamError

G = 9.81

# Every fault off except the one a test looks at.
CLEAN = dict(noise_density_ug_rthz=0.0, bias_ug=0.0, bias_walk_ug_rts=0.0,
             scale_factor_error=0.0, resolution_bits=0, range_g=1000.0)


def stamps(n, rate_hz, t0_ns=0):
    return t0_ns + np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)


def tone_amplitude(t_ns, y, freq_hz):
    """Least-squares amplitude of a tone of known frequency (with a constant)."""
    t = t_ns * 1e-9
    a = np.column_stack([np.sin(2 * np.pi * freq_hz * t), np.cos(2 * np.pi * freq_hz * t),
                         np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def test_noise_floor_matches_density_by_welch():
    density_ug = 25.0
    cfg = AccelerometerConfig(**{**CLEAN, 'noise_density_ug_rthz': density_ug,
                                 'resolution_bits': 20, 'range_g': 2.0})
    fs_in, n = 2000.0, 2000 * 60
    acc = Accelerometer(cfg, fs_in, seed=3)
    t_out, y = acc.process(stamps(n, fs_in), np.full(n, G))
    assert t_out.size == n // 2
    f, psd = signal.welch(y, fs=cfg.output_rate_hz, nperseg=4096)
    band = (f > 5.0) & (f < 450.0)
    asd_ug = np.sqrt(np.mean(psd[band])) / (1e-6 * G0_M_S2)
    assert asd_ug == pytest.approx(density_ug, rel=0.10)
    # and the per-sample spread is density * sqrt(fs / 2)
    assert np.std(y) == pytest.approx(cfg.noise_std_m_s2, rel=0.05)


def test_saturation_clips_at_range():
    cfg = AccelerometerConfig(**{**CLEAN, 'range_g': 2.0, 'resolution_bits': 16})
    fs, n = 1000.0, 4000
    t = stamps(n, fs)
    x = G + 40.0 * np.sin(2 * np.pi * 2.0 * t * 1e-9)      # peaks far beyond +/- 2 g
    _, y = Accelerometer(cfg, fs, seed=0).process(t, x)
    step = cfg.quantisation_step_m_s2
    limit = 2.0 * G0_M_S2
    assert step == pytest.approx(2 * limit / 2 ** 16)
    assert y.max() == pytest.approx(limit - step, abs=1e-12)
    assert y.min() == pytest.approx(-limit, abs=1e-12)
    # the clipped samples sit exactly at the end codes
    assert np.sum(y >= limit - step - 1e-12) > 100
    assert np.sum(y <= -limit + 1e-12) > 100
    unquantised = Accelerometer(cfg.replace(resolution_bits=0), fs).process(t, x)[1]
    assert unquantised.max() == limit and unquantised.min() == -limit


@pytest.mark.parametrize('fs_in, freq_hz', [(4000.0, 5.0), (1000.0, 20.0)])
def test_in_band_tone_keeps_its_amplitude(fs_in, freq_hz):
    cfg = AccelerometerConfig(ideal=True)                  # filter + decimation only
    n = int(fs_in * 6)
    t = stamps(n, fs_in)
    amp = 0.01
    x = G + amp * np.sin(2 * np.pi * freq_hz * t * 1e-9)
    t_out, y = Accelerometer(cfg, fs_in).process(t, x)
    assert np.all(np.diff(t_out) == int(1e9 / cfg.output_rate_hz))
    settled = t_out > 1e9
    assert tone_amplitude(t_out[settled], y[settled], freq_hz) == pytest.approx(amp, rel=0.01)
    assert np.mean(y[settled]) == pytest.approx(G, abs=1e-4)


def test_anti_alias_filter_suppresses_tone_above_output_nyquist():
    fs_in = 4000.0
    cfg = AccelerometerConfig(ideal=True)                  # output 1000 Hz, Nyquist 500 Hz
    n = int(fs_in * 4)
    t = stamps(n, fs_in)
    x = G + 1.0 * np.sin(2 * np.pi * 900.0 * t * 1e-9)   # would alias to 100 Hz
    t_out, y = Accelerometer(cfg, fs_in).process(t, x)
    settled = t_out > 0.5e9
    leak = tone_amplitude(t_out[settled], y[settled], 100.0)
    assert leak < 1e-3                                      # > 60 dB down
    no_filter = tone_amplitude(t[::4][settled], x[::4][settled], 100.0)
    assert no_filter == pytest.approx(1.0, rel=1e-6)       # plain decimation would alias


def test_filter_is_scipy_sosfilt_bit_for_bit():
    rng = np.random.default_rng(8)
    x = G + rng.standard_normal(5000)
    acc = Accelerometer(AccelerometerConfig(ideal=True, output_rate_hz=500.0), 1000.0)
    y = np.concatenate([acc._lowpass(c) for c in np.array_split(x, 37)])
    sos = signal.butter(8, 0.25 * 500.0, output='sos', fs=1000.0)
    expected, _ = signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos) * x[0])
    assert np.array_equal(y, expected)


@pytest.mark.parametrize('fs_in', [1000.0, 4000.0])
def test_group_delay_is_the_lag_of_a_ramp(fs_in):
    # a unity-gain linear filter passes a ramp r t as r (t - tau), tau its group delay at
    # zero frequency, once the start has died out
    cfg = AccelerometerConfig(**CLEAN)
    acc = Accelerometer(cfg, fs_in)
    t = stamps(int(fs_in * 2), fs_in)
    rate = 0.5                                              # m/s^3
    t_out, y = acc.process(t, G + rate * t * 1e-9)
    lag = (G + rate * t_out * 1e-9 - y) / rate
    assert lag[t_out > 1e9] == pytest.approx(acc.group_delay_s, rel=1e-6)
    assert 0.0 < acc.group_delay_s < 10.0 / cfg.output_rate_hz
    assert Accelerometer(AccelerometerConfig(ideal=True), 1000.0).group_delay_s == 0.0


def test_ideal_equal_rates_is_identity():
    rng = np.random.default_rng(1)
    t = stamps(500, 1000.0, t0_ns=123)
    x = G + rng.standard_normal(500)
    t_out, y = Accelerometer(AccelerometerConfig(ideal=True), 1000.0).process(t, x)
    assert np.array_equal(t_out, t) and np.array_equal(y, x)


def test_quantisation_step():
    cfg = AccelerometerConfig(**{**CLEAN, 'range_g': 2.0, 'resolution_bits': 12})
    step = cfg.quantisation_step_m_s2
    assert step == pytest.approx(4.0 * G0_M_S2 / 4096)
    fs = 1000.0
    t = stamps(3000, fs)
    x = G + np.linspace(-5.0, 5.0, t.size)
    _, y = Accelerometer(cfg, fs).process(t, x)
    _, smooth = Accelerometer(cfg.replace(resolution_bits=0), fs).process(t, x)
    codes = y / step
    assert np.max(np.abs(codes - np.rint(codes))) < 1e-9
    assert np.max(np.abs(y - smooth)) <= step / 2 + 1e-12
    assert np.unique(np.rint(codes)).size > 1000            # the ramp crosses many codes


def test_scale_and_bias():
    cfg = AccelerometerConfig(**{**CLEAN, 'scale_factor_error': 0.01, 'bias_ug': 1000.0})
    t = stamps(200, 1000.0)
    _, y = Accelerometer(cfg, 1000.0).process(t, np.full(t.size, G))
    assert y == pytest.approx(1.01 * G + 1000e-6 * G0_M_S2, abs=1e-12)


def test_bias_random_walk_grows_as_sqrt_time():
    walk_ug = 1000.0
    cfg = AccelerometerConfig(**{**CLEAN, 'bias_walk_ug_rts': walk_ug, 'output_rate_hz': 100.0})
    fs, n, runs = 100.0, 10_001, 300
    t = stamps(n, fs)
    bias = np.array([Accelerometer(cfg, fs, seed=s).process(t, np.full(n, G))[1] - G
                     for s in range(runs)])
    sigma = walk_ug * 1e-6 * G0_M_S2
    assert np.all(np.abs(bias[:, 0]) < 1e-12)               # the walk starts at zero
    for t_s in (1.0, 10.0, 100.0):
        ratio = np.var(bias[:, int(t_s * fs)]) / (sigma ** 2 * t_s)
        assert 0.7 < ratio < 1.3, (t_s, ratio)             # chi2(300): 3 sigma ~ 25 %
    # slope of log std vs log t is 1/2
    times = np.array([1.0, 3.0, 10.0, 30.0, 100.0])
    spread = np.std(bias[:, (times * fs).astype(int)], axis=0)
    slope = np.polyfit(np.log(times), np.log(spread), 1)[0]
    assert slope == pytest.approx(0.5, abs=0.1)


def test_dropouts_rate_and_burst_length():
    p, burst = 0.01, 5
    cfg = AccelerometerConfig(**{**CLEAN, 'dropout_probability': p,
                                 'dropout_burst_samples': burst})
    n = 200_000
    t = stamps(n, 1000.0)
    t_out, _ = Accelerometer(cfg, 1000.0, seed=11).process(t, np.full(n, G))
    lost = 1.0 - t_out.size / n
    expected = p * burst / (1.0 - p + p * burst)            # renewal: free run, then a burst
    assert lost == pytest.approx(expected, rel=0.1)
    index = np.round(t_out / 1e6).astype(np.int64)
    runs = np.diff(index) - 1
    runs = runs[runs > 0]
    assert runs.size > 100
    assert np.all(runs % burst == 0)                        # bursts, possibly back to back


def test_same_seed_same_output_other_seed_differs():
    cfg = AccelerometerConfig(dropout_probability=0.01, dropout_burst_samples=3)
    t = stamps(4000, 2000.0)
    x = G + np.sin(2 * np.pi * 3.0 * t * 1e-9)
    a = Accelerometer(cfg, 2000.0, seed=5).process(t, x)
    b = Accelerometer(cfg, 2000.0, seed=5).process(t, x)
    c = Accelerometer(cfg, 2000.0, seed=6).process(t, x)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not (a[0].size == c[0].size and np.array_equal(a[1], c[1]))


@pytest.mark.parametrize('trial', range(5))
def test_chunking_does_not_change_output(trial):
    rng = np.random.default_rng(100 + trial)
    cfg = AccelerometerConfig(dropout_probability=0.02, dropout_burst_samples=4,
                              bias_walk_ug_rts=50.0)
    fs, n = 4000.0, 6000
    t = stamps(n, fs, t0_ns=10**9)
    x = G + 0.5 * rng.standard_normal(n)
    whole = Accelerometer(cfg, fs, seed=9).process(t, x)
    cuts = np.sort(rng.choice(np.arange(1, n), size=rng.integers(1, 400), replace=False))
    if trial == 0:
        cuts = np.arange(1, n)                              # one sample at a time (the node)
    acc = Accelerometer(cfg, fs, seed=9)
    parts = [acc.process(tc, xc) for tc, xc in zip(np.split(t, cuts), np.split(x, cuts))]
    t_chunked = np.concatenate([p[0] for p in parts])
    y_chunked = np.concatenate([p[1] for p in parts])
    assert np.array_equal(t_chunked, whole[0])
    assert np.array_equal(y_chunked, whole[1])             # bit-identical


def test_config_validation_and_round_trip():
    with pytest.raises(ConfigError, match=r"range_g.*-1.*\[0\.01, 10000\.0\]"):
        AccelerometerConfig(range_g=-1.0)
    with pytest.raises(ConfigError, match='resolution_bits'):
        AccelerometerConfig(resolution_bits=20.5)
    with pytest.raises(ConfigError, match="unknown key 'rate'"):
        AccelerometerConfig.from_dict({'rate': 100.0})
    cfg = AccelerometerConfig.from_dict({'output_rate_hz': 500, 'ideal': True})
    assert cfg.output_rate_hz == 500.0 and isinstance(cfg.output_rate_hz, float)
    assert AccelerometerConfig.from_dict(cfg.to_dict()) == cfg
    assert AccelerometerConfig().range_m_s2 == pytest.approx(2 * G0_M_S2)


def test_rate_ratio_must_be_integer():
    assert decimation_factor(3000.0, 1000.0) == 3
    with pytest.raises(ConfigError, match=r'1500 Hz / output rate 1000 Hz = 1\.5'):
        Accelerometer(AccelerometerConfig(), 1500.0)
    with pytest.raises(ConfigError, match='not an integer'):
        Accelerometer(AccelerometerConfig(), 500.0)        # input slower than output


def test_stream_errors():
    acc = Accelerometer(AccelerometerConfig(), 1000.0)
    with pytest.raises(StreamError, match='increase'):
        acc.process(np.array([0, 2, 1]), np.full(3, G))
    acc.process(np.array([10, 20]), np.full(2, G))
    with pytest.raises(StreamError, match='previous call'):
        acc.process(np.array([20]), np.array([G]))
    with pytest.raises(StreamError, match='not finite'):
        acc.process(np.array([30]), np.array([np.nan]))
    with pytest.raises(StreamError, match='integer nanoseconds'):
        acc.process(np.array([40.0]), np.array([G]))
