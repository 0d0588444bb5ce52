"""
Two-axle drives with the real sensor models (issue #16): the position sensor's noise.

The live truck demo (seismic accelerometers, the default position sensor: 50 Hz, 1 cm)
gave mode 2 a MAC of 0.22 where ideal sensors give 0.9998: the chainage reports' noise,
interpolated linearly onto the IMU clock, put broadband forcing into every band of the
model-based fit (:mod:`modeshape_estimator.vehicles.chainage`). Checked here:

* :func:`smooth_chainage` against the true chainage of a vehicle whose speed varies by 10 %
  over the record: exact reports are kept (a cubic spline through samples of a smooth curve
  is closer to it than the linear interpolant); noisy reports are averaged (the error below
  half the noise, i.e. over four reports or more) and the error above 2 Hz (below every
  bridge band of the paper's bridge: mode 1 is 3.8 Hz) is at least 10 dB below the raw
  interpolant's; a straight line is returned as it is.
* the truck at 8 m/s simulated with the seismic preset and the default position sensor and
  replayed: every mode within 0.01 of the ideal-sensor replay's MAC and trusted, and the
  timing check finding the anti-alias filter's group delay to half a sample (its own
  resolution, :mod:`modeshape_estimator.vehicles.timing`).
"""
import io
import json

from bridge_sim import simulate_cli
from bridge_sim.scenario import load_scenario
from modeshape_estimator import replay_cli
from modeshape_estimator.vehicles.chainage import report_indices, smooth_chainage
import numpy as np
import pytest
from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig

FS_HZ, RATE_HZ, NOISE_M = 1000.0, 50.0, 0.01
T_S = 5.5


def _truth(t):
    """Chainage at 8 m/s +/- 10 % (one cycle over the record), m."""
    return -10.0 + 8.0 * t + 0.8 * T_S / (2.0 * np.pi) * np.sin(2.0 * np.pi * t / T_S)


def _reported(noise_m, seed):
    t = np.arange(int(T_S * FS_HZ)) / FS_HZ
    # reports off the IMU grid, beyond both ends of the record (as the cutter holds them)
    tr = np.arange(-0.1, T_S + 0.1, 1.0 / RATE_HZ) + 3.0e-4
    xr = _truth(tr) + noise_m * np.random.default_rng(seed).standard_normal(tr.size)
    return t, tr, np.interp(t, tr, xr)


def _band_error(err, fs_hz, low_hz):
    f = np.fft.rfftfreq(err.size, 1.0 / fs_hz)
    return float(np.sqrt(np.sum(np.abs(np.fft.rfft(err))[f > low_hz] ** 2)))


def test_the_reports_are_found_at_the_kinks():
    t, tr, raw = _reported(NOISE_M, 0)
    inside = tr[(tr > t[0]) & (tr < t[-1])]
    idx = report_indices(raw)
    assert idx.size == inside.size
    assert np.max(np.abs(t[idx] - inside)) <= 1.0 / FS_HZ


def test_exact_reports_are_kept():
    t, _, raw = _reported(0.0, 0)
    smooth = smooth_chainage(raw, FS_HZ)
    assert np.max(np.abs(smooth - _truth(t))) <= np.max(np.abs(raw - _truth(t)))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_noisy_reports_are_averaged_out_of_the_bands(seed):
    t, _, raw = _reported(NOISE_M, seed)
    smooth = smooth_chainage(raw, FS_HZ)
    err_raw, err = raw - _truth(t), smooth - _truth(t)
    assert np.sqrt(np.mean(err ** 2)) < NOISE_M / 2.0
    assert _band_error(err, FS_HZ, 2.0) < _band_error(err_raw, FS_HZ, 2.0) / np.sqrt(10.0)


def test_a_straight_line_is_left_as_it_is():
    x = -10.0 + 8.0 * np.arange(5000) / FS_HZ
    assert np.array_equal(smooth_chainage(x, FS_HZ), x)
    nan = x.copy()
    nan[10] = np.nan
    assert np.array_equal(smooth_chainage(nan, FS_HZ), nan, equal_nan=True)


def _replayed(tmp, scenario, sensor):
    drive = simulate_cli.simulate_drive(scenario, sensor)
    bag = simulate_cli.write_drive(tmp / 'bag', drive, scenario.to_yaml(), sensor)
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(bag), '--json', str(tmp / 'r.json')], stdout=out, stderr=err)
    assert code == 0, err.getvalue()
    return json.loads((tmp / 'r.json').read_text())


def test_the_truck_with_real_sensors_gives_the_ideal_sensors_shapes(tmp_path):
    scenario = load_scenario('truck_8ms')
    ideal = _replayed(tmp_path / 'ideal', scenario, simulate_cli.load_sensor('ideal'))
    default = simulate_cli.load_sensor(None)
    assert not default.position.ideal and default.position.noise_m > 0.0
    seismic = simulate_cli.SensorSetup(AccelerometerConfig.preset('seismic'),
                                       default.position)
    real = _replayed(tmp_path / 'real', scenario, seismic)
    assert [m['mode'] for m in real['modes']] == [1, 2, 3]
    for m, m0 in zip(real['modes'], ideal['modes']):
        assert abs(m['paper_mac'] - m0['paper_mac']) <= 0.01, m['mode']
        assert abs(m['mac'] - m0['mac']) <= 0.01, m['mode']
        assert m['trusted'] is True, (m['mode'], m['trust'])
    delay_s = Accelerometer(seismic.accelerometer, 1000.0, 0).group_delay_s
    note = [w for w in real['warnings'] if 'set imu_delay_s=' in w]
    assert note, real['warnings']
    found_s = float(note[0].split('set imu_delay_s=')[1].rstrip(')'))
    assert abs(found_s - delay_s) <= 0.5 / 1000.0
