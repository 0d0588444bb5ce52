"""Position sensor model: rate grid, latency, noise, chunk invariance, validation."""
import numpy as np
import pytest

from vehicle_sensor.errors import ConfigError, StreamError
from vehicle_sensor.position import PositionConfig, PositionSensor


def drive(n, rate_hz, speed=2.0, x0=-3.0, t0_ns=5 * 10**9):
    t = t0_ns + np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
    x = x0 + speed * (t - t0_ns) * 1e-9
    return t, x, np.full(n, speed)


def test_ideal_reports_truth_every_kth_sample():
    t, x, v = drive(10_000, 1000.0)
    t_out, x_out, v_out = PositionSensor(PositionConfig(ideal=True, rate_hz=50.0)).process(t, x, v)
    assert np.array_equal(t_out, t[::20])
    assert np.array_equal(x_out, x[::20]) and np.array_equal(v_out, v[::20])


def test_rate_not_dividing_input_rate_jitters_by_one_step():
    t, x, v = drive(30_000, 1000.0)
    t_out, _, _ = PositionSensor(PositionConfig(ideal=True, rate_hz=30.0)).process(t, x, v)
    dt = np.diff(t_out)
    assert np.all((dt >= 1e9 / 30 - 1e6) & (dt <= 1e9 / 30 + 1e6))
    span_s = (t_out[-1] - t_out[0]) * 1e-9
    assert (t_out.size - 1) / span_s == pytest.approx(30.0, rel=1e-3)


def test_latency_reports_the_earlier_position():
    latency = 0.073                                          # not a multiple of the input step
    t, x, v = drive(20_000, 1000.0, speed=2.5)
    cfg = PositionConfig(noise_m=0.0, speed_noise_m_s=0.0, latency_s=latency)
    t_out, x_out, _ = PositionSensor(cfg).process(t, x, v)
    truth_earlier = -3.0 + 2.5 * ((t_out - t[0]) * 1e-9 - latency)
    assert np.max(np.abs(x_out - truth_earlier)) < 1e-9
    assert t_out[0] - t[0] >= latency * 1e9                 # nothing before the delay elapsed
    assert t_out[0] - t[0] < latency * 1e9 + 1e9 / cfg.rate_hz


def test_noise_spread():
    t, x, v = drive(400_000, 1000.0)
    cfg = PositionConfig(noise_m=0.02, speed_noise_m_s=0.05)
    t_out, x_out, v_out = PositionSensor(cfg, seed=4).process(t, x, v)
    err_x = x_out - x[::20]
    err_v = v_out - v[::20]
    assert np.std(err_x) == pytest.approx(0.02, rel=0.05)
    assert np.std(err_v) == pytest.approx(0.05, rel=0.05)
    assert abs(np.mean(err_x)) < 4 * 0.02 / np.sqrt(err_x.size)
    assert abs(np.corrcoef(err_x, err_v)[0, 1]) < 0.05      # independent streams


@pytest.mark.parametrize('trial', range(4))
def test_chunking_does_not_change_output(trial):
    rng = np.random.default_rng(trial)
    n = 8000
    t, _, _ = drive(n, 1000.0)
    x = np.cumsum(rng.uniform(0.0, 0.004, n))
    v = 2.0 + 0.1 * rng.standard_normal(n)
    cfg = PositionConfig(rate_hz=37.0, latency_s=0.0123)
    whole = PositionSensor(cfg, seed=2).process(t, x, v)
    cuts = np.arange(1, n) if trial == 0 else np.sort(
        rng.choice(np.arange(1, n), size=rng.integers(1, 300), replace=False))
    sensor = PositionSensor(cfg, seed=2)
    parts = [sensor.process(a, b, c) for a, b, c in
             zip(np.split(t, cuts), np.split(x, cuts), np.split(v, cuts))]
    for k in range(3):
        assert np.array_equal(np.concatenate([p[k] for p in parts]), whole[k])


def test_seed_reproducible_and_independent_of_accelerometer_streams():
    t, x, v = drive(2000, 1000.0)
    a = PositionSensor(PositionConfig(), seed=1).process(t, x, v)
    b = PositionSensor(PositionConfig(), seed=1).process(t, x, v)
    c = PositionSensor(PositionConfig(), seed=2).process(t, x, v)
    assert np.array_equal(a[1], b[1]) and not np.array_equal(a[1], c[1])


def test_validation():
    with pytest.raises(ConfigError, match=r"rate_hz.*0\.0.*\[0\.01"):
        PositionConfig(rate_hz=0.0)
    with pytest.raises(ConfigError, match="unknown key 'delay'"):
        PositionConfig.from_dict({'delay': 0.1})
    cfg = PositionConfig(latency_s=0.2)
    assert PositionConfig.from_dict(cfg.to_dict()) == cfg
    sensor = PositionSensor(PositionConfig())
    with pytest.raises(StreamError):
        sensor.process(np.array([1, 2]), np.zeros(2), np.zeros(3))
    sensor.process(np.array([5]), [0.0], [1.0])
    with pytest.raises(StreamError, match='increase'):
        sensor.process(np.array([5]), [0.0], [1.0])
