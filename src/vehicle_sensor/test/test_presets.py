"""Accelerometer presets: one definition, the parameter files that carry it, datasheet figures."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from vehicle_sensor.accelerometer import (Accelerometer, AccelerometerConfig, G0_M_S2,
                                          PRESETS)
from vehicle_sensor.errors import ConfigError

CONFIG = Path(__file__).resolve().parents[2] / 'driveby_bringup' / 'config'


@pytest.mark.parametrize('name', sorted(PRESETS))
def test_parameter_file_carries_the_preset(name):
    doc = yaml.safe_load((CONFIG / f'sensor_{name}.yaml').read_text())
    params = doc['/vehicle_sensor_node']['ros__parameters']
    assert set(params) == {'accelerometer'}
    assert AccelerometerConfig.from_dict(params['accelerometer']) == \
        AccelerometerConfig.preset(name)


def test_mems_is_the_default_and_unknown_names_are_refused():
    assert AccelerometerConfig.preset('mems') == AccelerometerConfig()
    with pytest.raises(ConfigError, match="'quartz' is not one of mems, seismic"):
        AccelerometerConfig.preset('quartz')
    with pytest.raises(ConfigError, match='range_g'):
        AccelerometerConfig.preset('seismic', range_g=-1.0)


def test_seismic_preset_has_force_balance_figures():
    """White-noise level, full scale and resolution measured on the model's output."""
    cfg = AccelerometerConfig.preset('seismic', bias_walk_ug_rts=0.0)
    assert cfg.noise_density_ug_rthz == pytest.approx(0.1)
    assert cfg.range_g <= 2.0 and cfg.resolution_bits >= 24
    fs = cfg.output_rate_hz
    n = 200_000
    t = np.arange(n, dtype=np.int64) * int(1e9 / fs)
    sensor = Accelerometer(cfg, fs, seed=4)
    _, out = sensor.process(t, np.full(n, G0_M_S2))
    # std per sample = density * sqrt(fs / 2) (one-sided density), plus step^2 / 12
    expected = np.hypot(0.1e-6 * G0_M_S2 * np.sqrt(fs / 2.0),
                        4.0 * G0_M_S2 / 2 ** 24 / np.sqrt(12.0))
    assert np.std(out) == pytest.approx(expected, rel=0.02)
    # mean: scale error and bias on 1 g
    assert np.mean(out) == pytest.approx(G0_M_S2 * 1.0005 + 50e-6 * G0_M_S2, abs=1e-6)
    # saturation at +2 g (largest code: range - step)
    _, big = Accelerometer(cfg, fs, seed=4).process(t[:2000], np.full(2000, 3.0 * G0_M_S2))
    assert big.max() == pytest.approx(2.0 * G0_M_S2 - 4.0 * G0_M_S2 / 2 ** 24, abs=1e-9)
