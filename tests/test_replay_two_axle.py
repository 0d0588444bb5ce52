"""
``replay`` of two-axle drives: every accelerometer and the vehicle model, or a fall-back.

Simulated drives of the paper's bridge (30 m, FE reference at 21 nodes) by the 12 t truck
and the 2.3 t van at 8 m/s, ideal sensors, all four accelerometers recorded. Targets (those
of the library estimate, ``tests/test_vehicles_model.py``): Eq. 39 MAC >= 0.99 per mode
against the FE modes and the unloaded frequency within 1 % of the FE one. The truck weighs
0.8 of the deck's modal mass, so its loaded mode 1 lies more than 2 % above the FE one (a
first-order estimate from its apparent mass gives ~5 %). A bag without one of the streams
gets exactly the single-sensor estimate of the same passage, with a warning naming the
missing topic. Without ``--imu-topic`` (the bag has no ``/vehicle/imu``) the passages are
cut from the vehicle's first body accelerometer; a crossing in the other direction and a
class A road need no option and no FE input either. A NaN in a stream outside the passage
leaves it alone; one during the passage falls back, naming the stream.
"""
import dataclasses
import io
import json

from bridge_sim import simulate_cli
from bridge_sim.scenario import load_scenario
from driveby_common import drive_bag
from modeshape_estimator import replay_cli
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference, paper_mac
import numpy as np
import pytest
import yaml

MAIN = '/vehicle/body_front/imu'
NOTE = 'two-axle model-based estimate from 4 accelerometers'


def _replay(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def _write(folder, scenario, *, drop=(), scenario_yaml=None):
    sensor = simulate_cli.load_sensor('ideal')
    drive = simulate_cli.simulate_drive(scenario, sensor)
    kept = tuple(s for s in drive.streams if s.name not in drop)
    return simulate_cli.write_drive(folder, dataclasses.replace(drive, streams=kept),
                                    scenario_yaml or scenario.to_yaml(), sensor)


@pytest.fixture(scope='module', params=['truck_8ms', 'van_8ms'])
def replayed(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    scenario = load_scenario(request.param)
    bag = _write(tmp / 'bag', scenario)
    code, out, err = _replay(bag, '--imu-topic', MAIN, '--json', tmp / 'r.json')
    return request.param, scenario, code, out, err, json.loads((tmp / 'r.json').read_text())


def test_every_accelerometer_gives_the_fe_shapes_and_unloaded_frequencies(replayed):
    name, scenario, code, out, err, doc = replayed
    assert code == 0, err
    fe = fe_reference(scenario, 3)
    assert [m['mode'] for m in doc['modes']] == [1, 2, 3]
    for m in doc['modes']:
        k = m['mode']
        truth = fe.shapes_at(np.asarray(m['positions_m']))[k - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= 0.99, (name, k)
        assert m['paper_mac'] >= 0.99, (name, k)
        f_fe = fe.frequency_hz(k)
        assert abs(m['unloaded_frequency_hz'] / f_fe - 1.0) < 0.01, (name, k)
        assert m['frequency_shift_hz'] == pytest.approx(
            m['frequency_hz'] - m['unloaded_frequency_hz'])
    if name.startswith('truck'):
        assert doc['modes'][0]['frequency_hz'] / fe.frequency_hz(1) - 1.0 > 0.02


def test_the_estimate_says_what_it_used(replayed):
    _, _, _, out, _, doc = replayed
    assert any(w.startswith(NOTE) for w in doc['warnings'])
    assert NOTE in out
    for m in doc['modes']:
        assert m['trust']['residual'] < 1.0 and m['trusted'] is True


def test_a_missing_stream_falls_back_to_the_single_sensor_estimate(tmp_path):
    scenario = load_scenario('truck_8ms')
    bag = _write(tmp_path / 'bag', scenario, drop=('axle_rear',))
    code, out, err = _replay(bag, '--imu-topic', MAIN, '--json', tmp_path / 'r.json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert NOTE not in out
    assert any('/vehicle/axle_rear/imu' in w and 'single-sensor estimate' in w
               for w in doc['warnings'])
    rec = drive_bag.read_drive(bag, imu_topic=MAIN)
    config = EstimatorConfig()
    (passage,) = extract_passages(rec.imu_t_ns, rec.imu_f, rec.odom_t_ns, rec.odom_x_m,
                                  rec.odom_v_m_s, bridge_length_m=30.0,
                                  config=config.passage, source=str(bag))
    alone = estimate(passage, config, fe_reference(scenario, 3)).to_dict()
    assert json.loads(json.dumps(alone['modes'])) == doc['modes']
    assert doc['warnings'][:-1] == alone['warnings']


def test_vehicle_file_replaces_the_scenario_vehicle(tmp_path):
    # the bag's scenario names the paper's sprung mass; --vehicle gives the van that drove
    van = load_scenario('van_8ms')
    text = yaml.safe_load(van.to_yaml())
    file = tmp_path / 'van.yaml'
    file.write_text(yaml.safe_dump({'vehicle': text['vehicle']}))
    text['vehicle'] = yaml.safe_load(load_scenario('paper_8ms').to_yaml())['vehicle']
    bag = _write(tmp_path / 'bag', van, scenario_yaml=yaml.safe_dump(text))
    code, out, err = _replay(bag, '--imu-topic', MAIN)
    assert code == 0 and NOTE not in out, err
    code, out, err = _replay(bag, '--imu-topic', MAIN, '--vehicle', file, '--json',
                             tmp_path / 'r.json')
    assert code == 0 and NOTE in out, err
    fe = fe_reference(van, 3)
    for m in json.loads((tmp_path / 'r.json').read_text())['modes']:
        assert abs(m['unloaded_frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01


@pytest.mark.parametrize('content, says', [(None, 'no such file'),
                                           ('[1, 2]', 'expected a mapping'),
                                           ('model: rocket', 'not a known vehicle model')])
def test_a_bad_vehicle_file_is_one_line(tmp_path, content, says):
    file = tmp_path / 'v.yaml'
    if content is not None:
        file.write_text(content)
    bag = _write(tmp_path / 'bag', load_scenario('van_8ms'))
    code, out, err = _replay(bag, '--imu-topic', MAIN, '--vehicle', file)
    assert code == 2
    assert says in err and len(err.strip().splitlines()) == 1, err


def test_a_stream_that_stops_early_falls_back_naming_it(tmp_path):
    scenario = load_scenario('van_8ms')
    sensor = simulate_cli.load_sensor('ideal')
    drive = simulate_cli.simulate_drive(scenario, sensor)
    half = drive.streams[3].imu_t_ns.size // 2       # axle_rear stops mid-way
    cut = drive.streams[3]._replace(imu_t_ns=drive.streams[3].imu_t_ns[:half],
                                    imu_f_m_s2=drive.streams[3].imu_f_m_s2[:half])
    bag = simulate_cli.write_drive(tmp_path / 'bag', dataclasses.replace(
        drive, streams=drive.streams[:3] + (cut,)), scenario.to_yaml(), sensor, truth=False)
    code, out, err = _replay(bag, '--imu-topic', MAIN, '--json', tmp_path / 'r.json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'r.json').read_text())
    notes = [w for w in doc['warnings'] if 'two-axle estimate failed' in w]
    assert NOTE not in out and len(notes) == 1, out
    assert '/vehicle/axle_rear/imu leaves' in notes[0]
    assert 'single-sensor estimate' in notes[0]


def test_without_the_main_topic_the_first_body_accelerometer_is_chosen(tmp_path):
    # a two-axle bag holds /vehicle/NAME/imu only: replay cuts the passages from the first
    # body accelerometer of the vehicle (its order), says so, and gives the same estimate
    # as --imu-topic naming that topic
    scenario = load_scenario('van_8ms')
    bag = _write(tmp_path / 'bag', scenario)
    first = [a.name for a in scenario.vehicle.accelerometers if a.on == 'body'][0]
    topic = f'/vehicle/{first}/imu'
    code, out, err = _replay(bag, '--json', tmp_path / 'auto.json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'auto.json').read_text())
    chosen = [w for w in doc['warnings'] if w.startswith('no /vehicle/imu in the bag')]
    assert len(chosen) == 1 and topic in chosen[0], doc['warnings']
    assert NOTE in out
    code, _, err = _replay(bag, '--imu-topic', topic, '--json', tmp_path / 'given.json')
    assert code == 0, err
    given = json.loads((tmp_path / 'given.json').read_text())
    assert doc['modes'] == given['modes']
    assert [w for w in doc['warnings'] if w not in chosen] == given['warnings']


def test_a_named_missing_topic_is_still_one_line(tmp_path):
    bag = _write(tmp_path / 'bag', load_scenario('van_8ms'))
    code, _, err = _replay(bag, '--imu-topic', '/vehicle/nothing/imu')
    assert code == 2 and '/vehicle/nothing/imu' in err
    assert len(err.strip().splitlines()) == 1, err


def test_a_backward_crossing_gives_the_fe_shapes_in_bridge_chainage(tmp_path):
    # the truck's drive mirrored (odometry x -> L - x, speed negated): on this symmetric
    # simply supported span it is the truck driving from chainage L to 0, the rear wheel a
    # wheelbase above the front one; the two-axle estimate (not the single-sensor
    # fall-back) gives the FE shapes at the bridge's chainages and the unloaded frequencies
    scenario = load_scenario('truck_8ms')
    length = scenario.bridge.length_m
    sensor = simulate_cli.load_sensor('ideal')
    drive = simulate_cli.simulate_drive(scenario, sensor)
    back = dataclasses.replace(drive, odom_x_m=length - drive.odom_x_m,
                               odom_v_m_s=-drive.odom_v_m_s,
                               truth_x_m=length - drive.truth_x_m,
                               truth_v_m_s=-drive.truth_v_m_s)
    bag = simulate_cli.write_drive(tmp_path / 'bag', back, scenario.to_yaml(), sensor)
    code, out, err = _replay(bag, '--json', tmp_path / 'r.json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert doc['passage']['direction'] == 'reverse'
    assert NOTE in out and not any('single-sensor' in w for w in doc['warnings'])
    fe = fe_reference(scenario, 3)
    assert [m['mode'] for m in doc['modes']] == [1, 2, 3]
    for m in doc['modes']:
        x = np.asarray(m['positions_m'])
        assert x[0] == 0.0 and x[-1] == pytest.approx(length)
        truth = fe.shapes_at(x)[m['mode'] - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= 0.99, m['mode']
        assert abs(m['unloaded_frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01


def test_a_class_a_road_needs_no_option_and_no_fe_input(tmp_path):
    # the truck on its ISO class A road, replayed with no option: the main stream chosen,
    # the frequencies found with no bands on the road-cancelled residual (the road found
    # in the data), the fit on the wheels' residual; the issue's class A worst-road MAC
    # targets and the unloaded frequencies within 1 % of the FE ones
    scenario = load_scenario('truck_rough_a')
    bag = _write(tmp_path / 'bag', scenario)
    code, out, err = _replay(bag, '--json', tmp_path / 'r.json')
    assert code == 0, err
    doc = json.loads((tmp_path / 'r.json').read_text())
    assert NOTE in out
    assert any('road-cancelled residual' in w and 'automatic frequencies' in w
               for w in doc['warnings']), doc['warnings']
    fe = fe_reference(scenario, 3)
    assert [m['mode'] for m in doc['modes']] == [1, 2, 3]
    for m, worst in zip(doc['modes'], (0.95, 0.9, 0.8)):
        truth = fe.shapes_at(np.asarray(m['positions_m']))[m['mode'] - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= worst, m['mode']
        assert abs(m['unloaded_frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01


def _with_samples(drive, k, t_ns, f):
    """``drive`` with stream ``k``'s samples replaced by stamps ``t_ns`` and values ``f``."""
    s = drive.streams[k]._replace(imu_t_ns=t_ns, imu_f_m_s2=f)
    return dataclasses.replace(drive, streams=drive.streams[:k] + (s,) + drive.streams[k + 1:])


def test_a_nan_outside_the_passage_leaves_it_alone_and_one_inside_is_named(tmp_path):
    # an accelerometer that went on recording after the drive, with NaN samples there (a
    # sensor fault in another stretch of the recording): the passage's estimate is the one
    # of the clean bag; one NaN during the passage falls back, naming the stream
    scenario = load_scenario('van_8ms')
    sensor = simulate_cli.load_sensor('ideal')
    drive = simulate_cli.simulate_drive(scenario, sensor)
    s = drive.streams[3]
    dt = int(s.imu_t_ns[1] - s.imu_t_ns[0])
    later = s.imu_t_ns[-1] + 30 * 10**9 + dt * np.arange(1, 101)
    tail = np.full((later.size,) + s.imu_f_m_s2.shape[1:], np.nan)
    docs = {}
    for name, d in (('clean', drive),
                    ('nan_after', _with_samples(drive, 3, np.r_[s.imu_t_ns, later],
                                                np.concatenate([s.imu_f_m_s2, tail]))),
                    ('nan_during', _with_samples(drive, 3, s.imu_t_ns, np.where(
                        (np.arange(s.imu_t_ns.size) == s.imu_t_ns.size // 2).reshape(
                            (-1,) + (1,) * (s.imu_f_m_s2.ndim - 1)), np.nan, s.imu_f_m_s2)))):
        bag = simulate_cli.write_drive(tmp_path / name, d, scenario.to_yaml(), sensor,
                                       truth=False)
        code, out, err = _replay(bag, '--imu-topic', MAIN, '--json', tmp_path / f'{name}.json')
        assert code == 0, err
        docs[name] = (out, json.loads((tmp_path / f'{name}.json').read_text()))
    assert NOTE in docs['clean'][0] and NOTE in docs['nan_after'][0]
    for a, b in zip(docs['clean'][1]['modes'], docs['nan_after'][1]['modes']):
        for key in ('shape', 'unloaded_frequency_hz', 'trusted'):
            assert a[key] == b[key], (a['mode'], key)
    out, doc = docs['nan_during']
    notes = [w for w in doc['warnings'] if 'two-axle estimate failed' in w]
    assert NOTE not in out and len(notes) == 1, out
    assert '/vehicle/axle_rear/imu holds 1 non-finite sample(s) during the passage' in notes[0]


def test_a_vehicle_with_axle_accelerometers_only_gives_the_fe_shapes(tmp_path):
    # no body accelerometer: the passages are cut from the front axle's stream and the
    # body above each axle is derived from the axles through the suspensions
    scenario = load_scenario('truck_8ms')
    text = yaml.safe_load(scenario.to_yaml())
    text['vehicle']['accelerometers'] = [a for a in text['vehicle']['accelerometers']
                                         if a['on'] == 'axle']
    bag = _write(tmp_path / 'bag', scenario, drop=('body_front', 'body_rear'),
                 scenario_yaml=yaml.safe_dump(text))
    code, out, err = _replay(bag, '--json', tmp_path / 'r.json')
    assert code == 0, err
    assert 'two-axle model-based estimate from 2 accelerometers' in out, out
    fe = fe_reference(scenario, 3)
    modes = json.loads((tmp_path / 'r.json').read_text())['modes']
    assert [m['mode'] for m in modes] == [1, 2, 3]
    for m in modes:
        truth = fe.shapes_at(np.asarray(m['positions_m']))[m['mode'] - 1]
        assert paper_mac(np.asarray(m['shape']), truth) >= 0.99, m['mode']
        assert abs(m['unloaded_frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01


def test_replay_combine_mixes_a_forward_and_a_backward_two_axle_crossing(tmp_path):
    # the truck's drive at 2 m/s and the same drive mirrored (the truck from chainage L to
    # 0): the backward one alone and both combined give the FE shapes and unloaded
    # frequencies
    scenario = load_scenario('truck')
    length = scenario.bridge.length_m
    sensor = simulate_cli.load_sensor('ideal')
    drive = simulate_cli.simulate_drive(scenario, sensor)
    back = dataclasses.replace(drive, odom_x_m=length - drive.odom_x_m,
                               odom_v_m_s=-drive.odom_v_m_s,
                               truth_x_m=length - drive.truth_x_m,
                               truth_v_m_s=-drive.truth_v_m_s)
    for name, d in (('forward', drive), ('backward', back)):
        simulate_cli.write_drive(tmp_path / 'fleet' / name, d, scenario.to_yaml(), sensor)
    fe = fe_reference(scenario, 3)
    for bags, n in (([tmp_path / 'fleet' / 'backward'], 1), ([tmp_path / 'fleet'], 2)):
        code, out, err = _replay(*bags, '--combine', '--json', tmp_path / 'c.json')
        assert code == 0, err
        assert f'{n} two-axle passage(s)' in out, out
        doc = json.loads((tmp_path / 'c.json').read_text())
        assert [m['mode'] for m in doc['modes']] == [1, 2, 3]
        for m in doc['modes']:
            truth = fe.shapes_at(np.asarray(m['positions_m']))[m['mode'] - 1]
            assert paper_mac(np.asarray(m['shape']), truth) >= 0.99, (bags, m['mode'])
            assert abs(m['frequency_hz'] / fe.frequency_hz(m['mode']) - 1.0) < 0.01
