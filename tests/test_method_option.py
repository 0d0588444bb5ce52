"""The ``method`` option of the pipeline (EstimatorConfig, ROS parameter, ``replay --method``)."""
import numpy as np
import pytest

from modeshape_estimator.errors import ConfigError
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig, METHOD_CHOICES
from modeshape_estimator.reference import fe_reference

VEHICLE = dict(vehicle_mass_kg=1000.0, vehicle_stiffness_n_m=170e3)


@pytest.fixture(scope='module')
def passage_8ms():
    from bridge_sim.scenario import load_scenario
    from bridge_sim.simulation import simulate
    scenario = load_scenario('paper_8ms')
    sim = simulate(scenario)
    passages = extract_passages(sim.t_ns, sim.specific_force_m_s2, sim.t_ns,
                                sim.chainage_m[:, 0], sim.speed_m_s, bridge_length_m=30.0)
    return passages[0], fe_reference(scenario, 3)


def test_every_online_method_is_a_registered_method():
    from modeshape_estimator import shapes
    assert set(METHOD_CHOICES) == set(shapes.names(masses=1))
    assert set(shapes.names(masses=2)) == {'residual_ls', 'residual_fm'}


def test_contact_methods_need_the_vehicle():
    with pytest.raises(ConfigError, match='vehicle_mass_kg'):
        EstimatorConfig(method='contact_ls')
    with pytest.raises(ConfigError, match='method'):
        EstimatorConfig(method='no_such_method', **VEHICLE)


@pytest.mark.parametrize('method', ['contact_ls', 'contact_fm'])
def test_method_option_changes_the_shapes_and_keeps_them_right(passage_8ms, method):
    # 8 m/s, smooth, ideal sensor: the contact-point methods reach >= 0.9999 (paper Eq. 39)
    # against the FE modes (methods.py, measured 0.99993 / 0.999999 / 0.99999)
    passage, ref = passage_8ms
    base = estimate(passage, EstimatorConfig(), ref)
    r = estimate(passage, EstimatorConfig(method=method, **VEHICLE), ref)
    assert any(method in w for w in r.warnings)
    for m, b in zip(r.modes, base.modes):
        assert m.paper_mac >= 0.9999
        assert not np.allclose(m.shape, b.shape, atol=1e-9, rtol=0)


def test_replay_method_takes_the_vehicle_from_the_bag(tmp_path, capsys):
    from pathlib import Path
    from modeshape_estimator.replay_cli import main
    bag = Path(__file__).resolve().parents[1] / 'bags' / 'paper_2ms_ideal'
    out = tmp_path / 'r.json'
    assert main([str(bag), '--method', 'contact_ls', '--json', str(out)]) == 0
    import json
    doc = json.loads(out.read_text())
    assert any('contact_ls' in w for w in doc['warnings'])
    assert all(m['paper_mac'] >= 0.9999 for m in doc['modes'])


def test_replay_takes_a_folder_of_bags(tmp_path):
    import shutil
    from pathlib import Path
    from modeshape_estimator.replay_cli import expand_bags, main
    bags = Path(__file__).resolve().parents[1] / 'bags'
    for name in ('paper_2ms_ideal', 'paper_8ms'):
        shutil.copytree(bags / name, tmp_path / name)
    assert expand_bags([tmp_path]) == [tmp_path / 'paper_2ms_ideal', tmp_path / 'paper_8ms']
    assert expand_bags([bags / 'paper_8ms']) == [bags / 'paper_8ms']
    out = tmp_path / 'r.json'
    assert main([str(tmp_path), '--json', str(out)]) == 0
    import json
    docs = json.loads(out.read_text())
    assert len(docs) == 2


@pytest.mark.parametrize('method', ['speed', 'amplification'])
def test_paper_corrections_need_no_vehicle(passage_8ms, method):
    # Eq. 35 / Eqs. 36-38 act on the baseline's own envelope: no vehicle parameters, and at
    # 8 m/s on a smooth road they change the shapes only slightly (R_A = 1 at constant speed
    # up to the measured speed's ripple; R_m ~ 1 + 8 S_n^2 away from the supports)
    passage, ref = passage_8ms
    base = estimate(passage, EstimatorConfig(), ref)
    r = estimate(passage, EstimatorConfig(method=method), ref)
    assert any(method in w for w in r.warnings)
    for m, b in zip(r.modes, base.modes):
        assert m.paper_mac >= 0.9998
        assert m.frequency_hz == b.frequency_hz


PLUGIN = '''
import numpy as np
from modeshape_estimator import shapes


@shapes.register('sine_test', summary='test: closed-form sine shapes',
                 description='test method: sin(n pi x / L)', needs_vehicle=False)
def sine(req):
    length = req.passage.bridge_length_m
    s = [np.sin(n * np.pi * req.positions_m / length) for n in req.numbers()]
    return shapes.RawShapes([2.0 * f for f in req.frequencies_hz], s, [np.abs(v) for v in s])
'''

DRIVER = '''
import dataclasses, json, sys
sys.path.insert(0, sys.argv[1])
import sine_plugin  # noqa: registers 'sine_test' before the configuration is built
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig, METHOD_CHOICES
field = {f.name: f for f in dataclasses.fields(EstimatorConfig)}['method']
sim = simulate(load_scenario('paper_8ms'))
p = extract_passages(sim.t_ns, sim.specific_force_m_s2, sim.t_ns, sim.chainage_m[:, 0],
                     sim.speed_m_s, bridge_length_m=30.0)[0]
base = estimate(p, EstimatorConfig())
res = estimate(p, EstimatorConfig(method='sine_test'))
print(json.dumps(dict(
    choices=list(field.metadata['choices']), module_choices=list(METHOD_CHOICES),
    description=field.metadata['description'],
    shapes=[m.shape for m in res.modes], positions=[m.positions_m for m in res.modes],
    freqs=[m.frequency_hz for m in res.modes], base=[m.frequency_hz for m in base.modes],
    warnings=list(res.warnings))))
'''


def test_a_registered_method_is_a_choice_and_estimate_dispatches_to_it(tmp_path):
    # one new module registering one callable: the parameter's choices and description
    # name it, and estimate() runs it (closed-form shapes, doubled frequencies)
    import json
    import subprocess
    import sys
    (tmp_path / 'sine_plugin.py').write_text(PLUGIN)
    out = subprocess.run([sys.executable, '-c', DRIVER, str(tmp_path)], capture_output=True,
                         text=True, timeout=300, check=True).stdout
    doc = json.loads(out.strip().splitlines()[-1])
    assert 'sine_test' in doc['choices'] and doc['choices'] == doc['module_choices']
    assert 'sine_test (test: closed-form sine shapes)' in doc['description']
    assert any("method 'sine_test'" in w for w in doc['warnings'])
    assert len(doc['shapes']) == len(doc['base']) >= 1
    for n, (shape, x) in enumerate(zip(doc['shapes'], doc['positions']), start=1):
        truth = np.sin(n * np.pi * np.asarray(x) / 30.0)
        truth = truth / np.max(np.abs(truth))
        assert np.allclose(shape, truth, atol=1e-12)
    assert np.allclose(doc['freqs'], 2.0 * np.asarray(doc['base']), rtol=1e-12)


def test_registry_refuses_a_second_method_of_one_name():
    from modeshape_estimator import shapes
    with pytest.raises(ConfigError, match='registered already'):
        shapes.register('paper', summary='x', description='x')
    with pytest.raises(ConfigError, match='masses=3'):
        shapes.register('three_masses', summary='x', description='x', masses=3)
    assert 'three_masses' not in shapes.names()


def test_parameter_text_comes_from_the_registry():
    import dataclasses
    from modeshape_estimator import shapes
    field = {f.name: f for f in dataclasses.fields(EstimatorConfig)}['method']
    assert field.metadata['description'] == shapes.describe()
    assert field.metadata['choices'] == METHOD_CHOICES == shapes.names(masses=1)
    for name in shapes.names():
        assert name in field.metadata['description']
