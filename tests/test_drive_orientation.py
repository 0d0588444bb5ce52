"""
The paper's drive the other way round and from a tilted IMU gives the same shapes.

The paper's bridge and vehicle at 4 m/s (``bridge_sim`` scenario ``paper_4ms``), ideal
sensor. A drive in the other direction: for this symmetric simply supported span, the same
simulated drive with its odometry mapped to ``x' = L - x`` is the vehicle driving from
chainage L to 0; its shapes, reported in bridge chainage, mirrored back (``x -> L - x``)
must equal the forward ones (the paper's Eq. 39 measure, within 1e-3). An IMU mounted
with y up, or rolled 30 degrees about x: the specific force rotated into the sensor
frame must give the same shapes within 1e-4 and the rotation's tilt within 0.1 degree.
"""
import numpy as np
import pytest

from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference, paper_mac
from modeshape_estimator.result import EstimationResult


@pytest.fixture(scope='module')
def drive():
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    scenario = load_scenario('paper_4ms')
    sim = simulate(scenario)
    t_ns = np.round(sim.time_s * 1e9).astype(np.int64)
    f = sim.body_acc_m_s2[:, 0] + sim.gravity_m_s2            # ideal accelerometer, z up
    ref = fe_reference(scenario, 3)
    length = scenario.bridge.length_m
    (p,) = extract_passages(t_ns, f, t_ns, sim.chainage_m[:, 0], sim.speed_m_s,
                            bridge_length_m=length)
    return dict(t_ns=t_ns, f=f, x=sim.chainage_m[:, 0], v=sim.speed_m_s, length=length,
                ref=ref, forward=estimate(p, EstimatorConfig(), ref))


def test_the_drive_in_the_other_direction_gives_the_mirrored_shapes(drive):
    d = drive
    L = d['length']
    (p,) = extract_passages(d['t_ns'], d['f'], d['t_ns'], L - d['x'], d['v'],
                            bridge_length_m=L)
    assert p.ok and p.direction == 'reverse'
    r = estimate(p, EstimatorConfig(), d['ref'])
    assert r.passage.direction == 'reverse' and d['forward'].passage.direction == 'forward'
    assert [m.mode for m in r.modes] == [m.mode for m in d['forward'].modes] == [1, 2, 3]
    for fwd, rev in zip(d['forward'].modes, r.modes):
        x = np.asarray(rev.positions_m)
        assert x[0] == 0.0 and x[-1] == pytest.approx(L)      # bridge chainage
        mirrored = np.interp(L - x, x, np.asarray(rev.shape))
        assert paper_mac(mirrored, np.asarray(fwd.shape)) >= 1 - 1e-3
        assert rev.frequency_hz == pytest.approx(fwd.frequency_hz, rel=1e-3)


def rotation(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == 'x':
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@pytest.mark.parametrize('name, rot, tilt', [
    ('y up', rotation('x', 90.0), 90.0),
    ('30 deg about x', rotation('x', 30.0), 30.0),
    ('30 deg about x, yawed 40 deg', rotation('x', 30.0) @ rotation('z', 40.0), 30.0)])
def test_an_imu_mounted_any_way_up_gives_the_same_shapes(drive, name, rot, tilt):
    d = drive
    f = d['f']
    # the bridge-frame specific force (z up) seen by a sensor rotated by ``rot``
    sensor = np.column_stack([np.zeros_like(f), np.zeros_like(f), f]) @ rot
    assert not np.allclose(sensor[:, 2], f)
    if name == 'y up':
        assert np.allclose(sensor[:, :1], 0) and np.allclose(sensor[:, 1], f, atol=1e-12)
    (p,) = extract_passages(d['t_ns'], sensor, d['t_ns'], d['x'], d['v'],
                            bridge_length_m=d['length'])
    assert p.ok and p.tilt_deg == pytest.approx(tilt, abs=0.1)
    r = estimate(p, EstimatorConfig(), d['ref'])
    assert r.passage.tilt_deg == pytest.approx(tilt, abs=0.1)
    assert any('tilted' in w for w in r.warnings)
    for fwd, m in zip(d['forward'].modes, r.modes):
        assert paper_mac(np.asarray(m.shape), np.asarray(fwd.shape)) >= 1 - 1e-4
    back = EstimationResult.from_json(r.to_json())
    assert back.passage.tilt_deg == pytest.approx(tilt, abs=0.1)
    assert back.passage.direction == 'forward'


def test_a_single_axis_drive_reports_no_tilt(drive):
    doc = drive['forward'].to_dict()['passage']
    assert doc['tilt_deg'] is None and doc['direction'] == 'forward'
    assert list(doc)[-2:] == ['direction', 'tilt_deg']       # new keys after the old ones
