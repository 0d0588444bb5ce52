"""Named scenarios, YAML round trips, overrides and validation messages."""
import numpy as np
import pytest
import yaml

from bridge_sim.beam import BeamModel
from bridge_sim.closed_form import ss_frequencies_hz
from bridge_sim.errors import ConfigError, ScenarioError
from bridge_sim.scenario import list_scenarios, load_scenario, Scenario
from bridge_sim.traffic import draw_traffic, TABLE_2, TrafficConfig

NAMED = ('paper_2ms', 'paper_4ms', 'paper_8ms', 'paper_traffic', 'paper_rough_a', 'two_span')


def test_named_scenarios_exist_and_round_trip():
    assert set(NAMED) <= set(list_scenarios())
    for name in list_scenarios():
        sc = load_scenario(name)
        assert sc.name == name
        assert Scenario.from_dict(sc.to_dict()) == sc
        assert Scenario.from_yaml(sc.to_yaml()) == sc
        assert yaml.safe_load(sc.to_yaml()) == sc.to_dict()


def test_paper_parameters():
    for name, speed in (('paper_2ms', 2.0), ('paper_4ms', 4.0), ('paper_8ms', 8.0)):
        sc = load_scenario(name)
        b, v = sc.bridge, sc.vehicle.axles[0]
        assert (b.length_m, b.youngs_modulus_pa, b.second_moment_m4,
                b.mass_per_length_kg_m, b.n_elements) == (30.0, 27.5e9, 0.175, 1000.0, 20)
        assert (v.mass_kg, v.stiffness_n_m, sc.dt_s, sc.speed_m_s) == (1000.0, 170e3, 1e-3,
                                                                       speed)
        assert sc.gravity_m_s2 == 9.81 and sc.roughness.road_class == 'none'
        assert not sc.traffic.enabled and b.damping is None
    f = BeamModel(load_scenario('paper_2ms').bridge).modes(1).frequencies_hz[0]
    assert f == pytest.approx(ss_frequencies_hz(1, 30.0, 27.5e9 * 0.175, 1000.0)[0], rel=1e-3)
    traffic = load_scenario('paper_traffic').traffic
    assert traffic.enabled
    assert [(t.mass_kg, t.stiffness_n_m, t.spacing_m) for t in traffic.vehicles] == [
        (1000.0, 170e3, 1.0), (1000.0, 170e3, 3.0), (1000.0, 170e3, 5.0)]
    assert traffic.vehicles == TABLE_2
    assert load_scenario('paper_rough_a').roughness.road_class == 'A'
    assert len(load_scenario('two_span').bridge.supports) == 3


def test_overrides():
    sc = load_scenario('paper_2ms', speed_m_s=4.0, roughness='c', traffic=True, seed=9,
                       damping_ratio=0.02, approach_m=12.0)
    assert sc.speed_m_s == 4.0 and sc.roughness.road_class == 'C' and sc.traffic.enabled
    assert sc.seed == 9 and sc.approach_m == 12.0
    assert sc.bridge.damping.ratios == (0.02, 0.02) and sc.bridge.damping.modes == (1, 2)
    assert load_scenario(sc, damping_ratio=0).bridge.damping is None
    assert sc.with_overrides(roughness='none').roughness.road_class == 'none'
    with pytest.raises(ScenarioError, match=r'unknown scenario override colour=.red.'):
        load_scenario('paper_2ms', colour='red')
    with pytest.raises(ConfigError, match=r'speed_m_s=-2'):
        load_scenario('paper_2ms', speed_m_s=-2)
    with pytest.raises(ConfigError, match=r"'Q'"):
        load_scenario('paper_2ms', roughness='Q')
    with pytest.raises(ConfigError, match=r"traffic.enabled='yes'"):
        load_scenario('paper_2ms', traffic='yes')


def _write(tmp_path, edit):
    d = load_scenario('paper_2ms').to_dict()
    edit(d)
    path = tmp_path / 'case.yaml'
    path.write_text(yaml.safe_dump(d))
    return path


@pytest.mark.parametrize('edit, pattern', [
    (lambda d: d.update(colour='red'), r"unknown key scenario\.colour \(value 'red'\)"),
    (lambda d: d['bridge'].update(span=3), r'unknown key bridge\.span \(value 3\)'),
    (lambda d: d['bridge'].update(n_elements=2.5), r'bridge\.n_elements=2\.5'),
    (lambda d: d['vehicle']['axles'][0].update(mass_kg=-1.0), r'vehicle\.mass_kg=-1\.0'),
    (lambda d: d['vehicle'].update(offsets_m=[0.0, 1.0]), r'offsets_m=\[0\.0, 1\.0\]'),
    (lambda d: d.update(dt_s=0.5), r'dt_s=0\.5'),
    (lambda d: d.update(speed_variation=0.95), r'speed_variation=0\.95'),
    (lambda d: d['roughness'].update(road_class='J'), r"'J'"),
    (lambda d: d['traffic'].update(speed_range_m_s=[3.0, 1.0]),
     r'speed_range_m_s\[1\]=1\.0'),
    (lambda d: d['bridge']['supports'][1].update(x_m=40.0), r'x_m=40\.0'),
    (lambda d: d.update(seed=-3), r'seed=-3'),
    (lambda d: d.pop('bridge'), r'missing key scenario\.bridge'),
])
def test_yaml_validation_names_key_and_value(tmp_path, edit, pattern):
    path = _write(tmp_path, edit)
    with pytest.raises(ScenarioError, match=pattern) as info:
        load_scenario(str(path))
    assert str(path) in str(info.value)


def test_yaml_file_loads_and_unknown_name_lists_choices(tmp_path):
    path = _write(tmp_path, lambda d: d.update(name='mine', speed_m_s=3.0))
    assert load_scenario(path).speed_m_s == 3.0
    with pytest.raises(ScenarioError, match='paper_2ms'):
        load_scenario('no_such_scenario')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('bridge: [1, 2\n')
    with pytest.raises(ScenarioError, match='does not parse'):
        load_scenario(bad)


def test_traffic_draws_are_seeded_and_in_range():
    cfg = TrafficConfig(enabled=True, speed_range_m_s=(1.5, 2.5))
    a = draw_traffic(cfg, np.random.default_rng(4))
    b = draw_traffic(cfg, np.random.default_rng(4))
    assert a == b and len(a) == 3
    assert all(1.5 <= t.speed_m_s <= 2.5 for t in a)
    assert draw_traffic(TrafficConfig(enabled=False), 0) == ()
    speeds = [t.speed_m_s for t in draw_traffic(cfg, 5)]
    assert speeds != [t.speed_m_s for t in a]
    assert a[0].chainage_m(3.0, 2.0) == pytest.approx(1.0 + a[0].speed_m_s)


def test_yaml_exponent_without_dot_is_read_as_number(tmp_path):
    # YAML 1.1 (PyYAML) reads 27.5e9 as a string; the configuration accepts it as a number.
    text = load_scenario('paper_2ms').to_yaml().replace('27500000000.0', '27.5e9')
    assert '27.5e9' in text
    path = tmp_path / 'e.yaml'
    path.write_text(text)
    assert load_scenario(path).bridge.youngs_modulus_pa == 27.5e9
