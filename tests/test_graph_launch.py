"""
Launch files and parameter YAMLs, checked without a ROS install (no ``launch`` here).

The launch files are compiled and run against small stand-ins of ``launch`` /
``launch_ros`` that record what they are asked to start; every YAML they reference must
exist in ``driveby_bringup/config/`` (and be installed), every executable must be installed,
and every key of every YAML must be a declared parameter of its node with a value of the
right type and range (parsed YAML compared with the nodes' config dataclasses).
"""
import ast
from pathlib import Path
import sys
import types

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / 'src'
BRINGUP = SRC / 'driveby_bringup'
LAUNCH_FILES = (BRINGUP / 'launch' / 'drive.launch.py',
                BRINGUP / 'launch' / 'estimator.launch.py',
                BRINGUP / 'launch' / 'drive_truck.launch.py')
COMMON_PARAMS = {'use_sim_time': bool}


def node_specs():
    """Return ``{node name: {parameter name: ParamSpec}}`` from the config dataclasses."""
    from bridge_sim.node import BridgeSimNodeConfig
    from modeshape_estimator.node import EstimatorNodeConfig
    from modeshape_estimator.pipeline import EstimatorConfig
    from vehicle_sensor.node import VehicleSensorNodeConfig
    from driveby_common.config import param_specs
    classes = {'bridge_sim_node': (BridgeSimNodeConfig,),
               'vehicle_sensor_node': (VehicleSensorNodeConfig,),
               'modeshape_estimator_node': (EstimatorConfig, EstimatorNodeConfig)}
    return {node: {s.name: s for cls in cls_list for s in param_specs(cls)}
            for node, cls_list in classes.items()}


# --- stand-ins for launch / launch_ros: record, never run --------------------------------
class _Sub:
    def __init__(self, *args, **kwargs):
        self.args = args
        self.kwargs = kwargs


class FindPackageShare(_Sub):
    """``share/<pkg>`` stand-in: resolves to the package's source folder."""

    def resolve(self):
        return SRC / self.args[0]


class PathJoinSubstitution(_Sub):
    """Path join stand-in."""

    def resolve(self):
        parts = [p.resolve() if hasattr(p, 'resolve') else p for p in self.args[0]]
        return Path(*[str(p) for p in parts])


class LaunchConfiguration(_Sub):
    """Launch argument reference stand-in."""

    def resolve(self):
        return ('arg', self.args[0])


def _stub_modules():
    launch = types.ModuleType('launch')
    launch.LaunchDescription = lambda actions: list(actions)
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = type('DeclareLaunchArgument', (_Sub,), {})
    subs = types.ModuleType('launch.substitutions')
    subs.LaunchConfiguration = LaunchConfiguration
    subs.PathJoinSubstitution = PathJoinSubstitution
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = type('Node', (_Sub,), {})
    ros_subs = types.ModuleType('launch_ros.substitutions')
    ros_subs.FindPackageShare = FindPackageShare
    return {'launch': launch, 'launch.actions': actions, 'launch.substitutions': subs,
            'launch_ros': launch_ros, 'launch_ros.actions': ros_actions,
            'launch_ros.substitutions': ros_subs}


def run_launch_file(path, monkeypatch):
    """Execute ``generate_launch_description()`` of ``path`` with the stand-ins."""
    for name, module in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    code = compile(path.read_text(), str(path), 'exec')
    namespace = {'__name__': path.stem, '__file__': str(path)}
    exec(code, namespace)  # noqa: S102 - our own launch file, with stand-in modules
    return namespace['generate_launch_description']()


def _resolve(value, defaults):
    if isinstance(value, LaunchConfiguration):
        return defaults[value.args[0]]
    if hasattr(value, 'resolve'):
        return value.resolve()
    return value


def launched_nodes(path, monkeypatch):
    """Return ``[(package, executable, name, [parameter files / dicts], remaps)]``."""
    actions = run_launch_file(path, monkeypatch)
    defaults = {a.args[0]: _resolve(a.kwargs.get('default_value'), {})
                for a in actions if type(a).__name__ == 'DeclareLaunchArgument'}
    nodes = []
    for a in actions:
        if type(a).__name__ != 'Node':
            continue
        params = []
        for p in a.kwargs.get('parameters', []):
            if isinstance(p, dict):
                params.append({k: _resolve(v, defaults) for k, v in p.items()})
            else:
                params.append(_resolve(p, defaults))
        remaps = [(_resolve(s, defaults), _resolve(d, defaults))
                  for s, d in a.kwargs.get('remappings', [])]
        nodes.append((a.kwargs['package'], a.kwargs['executable'], a.kwargs.get('name'),
                      params, remaps))
    return nodes


def flatten(d, prefix=''):
    """Flatten nested YAML mappings to dotted ROS parameter names."""
    out = {}
    for key, value in d.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def yaml_sections(path):
    """Return ``{node name: {parameter: value}}`` of a ROS parameter file."""
    data = yaml.safe_load(Path(path).read_text())
    assert isinstance(data, dict), f'{path}: not a mapping'
    sections = {}
    for key, body in data.items():
        assert isinstance(body, dict) and set(body) == {'ros__parameters'}, \
            f'{path}: section {key!r} must hold only ros__parameters'
        sections[key.lstrip('/')] = flatten(body['ros__parameters'])
    return sections


def check_yaml(path, specs):
    """Assert every key of ``path`` is a declared parameter with a valid value."""
    from driveby_common.config import check_value
    for node, values in yaml_sections(path).items():
        assert node in specs, f'{path}: section for unknown node {node!r}'
        for name, value in values.items():
            if name in COMMON_PARAMS:
                assert isinstance(value, COMMON_PARAMS[name]), f'{path}: {node}.{name}'
                continue
            assert name in specs[node], (f'{path}: {node} declares no parameter {name!r}; '
                                         f'known: {sorted(specs[node])}')
            spec = specs[node][name]
            if spec.kind == 'float' and isinstance(value, int) and not isinstance(value, bool):
                pytest.fail(f'{path}: {node}.{name}: {value!r} is an integer but the '
                            'parameter is a double (write it with a decimal point)')
            check_value(spec, value)  # raises with the name and the allowed range


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_compiles_and_references_existing_files(path, monkeypatch):
    from driveby_bringup.local_graph import find_executable
    nodes = launched_nodes(path, monkeypatch)
    assert nodes, f'{path.name} starts no node'
    for package, executable, name, params, _ in nodes:
        assert name == executable
        find_executable(package, executable)      # installed in lib/<package>/
        files = [p for p in params if not isinstance(p, dict)]
        assert files, f'{executable} gets no parameter file'
        for f in files:
            assert Path(f).is_file(), f'{path.name}: {executable}: {f} does not exist'
            installed = (ROOT / 'ros2_ws' / 'install' / Path(f).parts[-3] / 'share'
                         / Path(f).parts[-3] / 'config' / Path(f).name)
            assert installed.is_file(), f'{f} is not installed (run make build)'
            sections = yaml_sections(f)
            assert executable in sections or Path(f).name == 'drive.yaml', \
                f'{f} has no section for {executable}'
        sim_time = [p['use_sim_time'] for p in params if isinstance(p, dict)]
        if executable == 'bridge_sim_node':
            assert not sim_time, 'the clock source must not use sim time'


def test_drive_launch_starts_the_three_nodes_with_sim_time(monkeypatch):
    nodes = launched_nodes(LAUNCH_FILES[0], monkeypatch)
    assert [n[1] for n in nodes] == ['bridge_sim_node', 'vehicle_sensor_node',
                                     'modeshape_estimator_node']
    for package, executable, _, params, _ in nodes[1:]:
        assert {'use_sim_time': 'true'} in params, executable
        # package defaults first, then the drive's params_file (later files override)
        assert Path(params[0]).name != 'drive.yaml' and Path(params[1]).name == 'drive.yaml'


def test_truck_launch_is_the_drive_with_the_truck_file(monkeypatch):
    nodes = launched_nodes(LAUNCH_FILES[2], monkeypatch)
    assert [n[1] for n in nodes] == [n[1] for n in launched_nodes(LAUNCH_FILES[0], monkeypatch)]
    for _, executable, _, params, _ in nodes:
        assert Path(params[1]).name == 'drive_truck.yaml', executable
    sections = yaml_sections(params[1])
    # the estimator's vehicle is the simulated one, whose four accelerometers are measured
    from bridge_sim.scenario import load_scenario
    scenario = load_scenario(sections['bridge_sim_node']['scenario'])
    names = [a.name for a in scenario.vehicle.accelerometers]
    assert sections['vehicle_sensor_node']['accelerometers'] == names
    assert sections['modeshape_estimator_node']['vehicle'] == f'scenario:{scenario.name}'


def test_estimator_launch_remaps_the_vehicle_topics(monkeypatch):
    (package, executable, _, _, remaps), = launched_nodes(LAUNCH_FILES[1], monkeypatch)
    assert (package, executable) == ('modeshape_estimator', 'modeshape_estimator_node')
    assert dict(remaps) == {'/vehicle/imu': '/vehicle/imu', '/vehicle/odom': '/vehicle/odom'}


@pytest.mark.parametrize('path', sorted((BRINGUP / 'config').glob('*.yaml')),
                         ids=lambda p: f'{p.parent.parent.name}/{p.name}')
def test_yaml_keys_are_declared_parameters(path):
    check_yaml(path, node_specs())


def test_yaml_check_catches_unknown_keys_and_bad_values(tmp_path):
    specs = node_specs()
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/bridge_sim_node:\n  ros__parameters:\n    real_time_factr: 2.0\n')
    with pytest.raises(AssertionError, match='real_time_factr'):
        check_yaml(bad, specs)
    bad.write_text('/bridge_sim_node:\n  ros__parameters:\n    real_time_factor: 2\n')
    with pytest.raises(pytest.fail.Exception, match='decimal point'):
        check_yaml(bad, specs)
    bad.write_text('/bridge_sim_node:\n  ros__parameters:\n    real_time_factor: -1.0\n')
    with pytest.raises(ValueError, match='real_time_factor'):
        check_yaml(bad, specs)


def test_launch_files_define_generate_launch_description():
    for path in LAUNCH_FILES:
        tree = ast.parse(path.read_text())
        names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert 'generate_launch_description' in names, path.name
