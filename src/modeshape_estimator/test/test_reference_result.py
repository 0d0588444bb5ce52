"""MAC measures, reference shapes, and the result JSON schema round trip."""
import json
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from modeshape_estimator.errors import ConfigError, ResultFormatError
from modeshape_estimator.reference import (fe_reference, mac, paper_mac, ReferenceModes,
                                           simply_supported, simply_supported_reference)
from modeshape_estimator.result import (EstimationResult, GapInfo, ModeResult, PassageInfo,
                                        SCHEMA)


def test_mac_of_identical_and_orthogonal_vectors():
    x = np.linspace(0.0, 30.0, 21)
    s = simply_supported(30.0, 4, x)
    for i in range(4):
        assert mac(s[i], s[i]) == pytest.approx(1.0)
        assert paper_mac(s[i], -3.0 * s[i]) == pytest.approx(1.0)
        for j in range(4):
            if i != j:     # discrete sine transform: exactly orthogonal on the 21 nodes
                assert mac(s[i], s[j]) < 1e-28
                assert paper_mac(s[i], s[j]) < 1e-14
    assert mac(np.zeros(5), np.ones(5)) == 0.0
    with pytest.raises(ConfigError):
        mac(np.ones(3), np.ones(4))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=4, max_size=12), st.floats(0.1, 10.0),
       st.integers(0, 2 ** 31))
def test_paper_mac_is_the_square_root_of_mac(values, scale, seed):
    a = np.asarray(values)
    b = np.random.default_rng(seed).normal(size=a.size)
    if np.linalg.norm(a) < 1e-6:
        return
    assert paper_mac(a, b) ** 2 == pytest.approx(mac(a, b), rel=1e-9, abs=1e-15)
    assert mac(scale * a, b) == pytest.approx(mac(a, b), rel=1e-9, abs=1e-15)
    assert 0.0 <= mac(a, b) <= 1.0 + 1e-12


def test_simply_supported_closed_form():
    x = np.linspace(0.0, 30.0, 31)
    s = simply_supported(30.0, 3, x)
    assert s.shape == (3, 31)
    assert np.allclose(s[1], np.sin(2 * np.pi * x / 30.0))
    ref = simply_supported_reference(30.0, 3)
    r = ref.shapes_at(x)
    assert np.allclose(np.max(np.abs(r), axis=1), 1.0)
    assert np.allclose(r[2], np.sin(3 * np.pi * x / 30.0), atol=1e-12)


def test_fe_reference_of_the_paper_bridge_matches_the_closed_form():
    ref = fe_reference('paper_2ms', 3)
    x = np.linspace(0.0, 30.0, 21)
    fe = ref.shapes_at(x)
    ss = simply_supported(30.0, 3, x)
    ei, m, length = 27.5e9 * 0.175, 1000.0, 30.0
    for n in range(1, 4):
        assert paper_mac(fe[n - 1], ss[n - 1]) > 0.99999
        f_exact = (n * np.pi / length) ** 2 * np.sqrt(ei / m) / (2 * np.pi)
        assert ref.frequency_hz(n) == pytest.approx(f_exact, rel=5e-3)
    # tabulated shapes wrap the same way
    tab = ReferenceModes.from_arrays(x, fe, ref.frequencies_hz)
    assert np.allclose(tab.shapes_at(x), fe)


def sample_result(mac_value=0.9991, source='live'):
    pos = tuple(np.linspace(0.0, 30.0, 5).tolist())
    modes = tuple(ModeResult(mode=n, frequency_hz=3.83 * n ** 2, positions_m=pos,
                             shape=tuple(np.sin(n * np.pi * np.array(pos) / 30).tolist()),
                             envelope=(0.0, 1e-3, 2e-3, 1e-3, 0.0), mac=mac_value,
                             paper_mac=None if mac_value is None else math.sqrt(mac_value),
                             band_hz=(1.0, 2.0), snr=1e4, reference_shape=None)
                  for n in (1, 2))
    p = PassageInfo(id=3, start_stamp_ns=1_700_000_000_123_456_789,
                    end_stamp_ns=1_700_000_015_123_456_789, samples=15001,
                    sample_rate_hz=1000.0, speed_mean_m_s=2.0, speed_std_m_s=0.0,
                    bridge_length_m=30.0, gaps=(GapInfo(1_700_000_001_000_000_000, 0.012),),
                    source=source)
    return EstimationResult(passage=p, vehicle_frequency_hz=2.075, modes=modes,
                            warnings=('a plain sentence.',), vehicle_frequency_source='given')


def test_json_round_trip_and_schema():
    r = sample_result()
    text = r.to_json()
    d = json.loads(text)
    assert d['schema'] == SCHEMA
    assert list(d) == ['schema', 'passage', 'vehicle_frequency_hz', 'vehicle_frequency_source',
                       'modes', 'warnings']
    for key in ('id', 'start_stamp_ns', 'end_stamp_ns', 'samples', 'sample_rate_hz',
                'speed_mean_m_s', 'speed_std_m_s', 'bridge_length_m', 'gaps', 'source'):
        assert key in d['passage']
    for key in ('mode', 'frequency_hz', 'positions_m', 'shape', 'envelope', 'mac', 'paper_mac'):
        assert key in d['modes'][0]
    assert d['passage']['start_stamp_ns'] == 1_700_000_000_123_456_789     # exact int
    back = EstimationResult.from_json(text)
    assert back == r
    assert back.to_json() == text
    # without a reference: nulls, and still a round trip
    r2 = sample_result(mac_value=None, source='/bags/drive_1')
    assert json.loads(r2.to_json())['modes'][0]['mac'] is None
    assert EstimationResult.from_json(r2.to_json()) == r2


def test_json_nan_becomes_null_and_readers_ignore_extensions():
    r = sample_result()
    p = PassageInfo(**{**r.passage.__dict__, 'speed_std_m_s': float('nan')})
    r3 = EstimationResult(p, None, r.modes, (), None)
    d = json.loads(r3.to_json())             # strict JSON: no NaN token
    assert d['passage']['speed_std_m_s'] is None and d['vehicle_frequency_hz'] is None
    d['modes'][0]['future_field'] = [1, 2, 3]
    d['future_top'] = {'x': 1}
    assert EstimationResult.from_dict(d).modes[0] == r3.modes[0]


def test_json_errors_are_typed():
    with pytest.raises(ResultFormatError, match='schema'):
        EstimationResult.from_dict({'schema': 'other/v9'})
    with pytest.raises(ResultFormatError, match='missing key'):
        EstimationResult.from_dict({'schema': SCHEMA, 'passage': {}})
    with pytest.raises(ResultFormatError, match='not valid JSON'):
        EstimationResult.from_json('{')
