"""Typed configuration: dataclass metadata -> validated configs, ROS descriptors, tables."""
from dataclasses import dataclass
import os
import re
import subprocess
import sys
from typing import Tuple

import pytest

from vehicle_sensor.accelerometer import AccelerometerConfig
from driveby_common.errors import ParameterError
from driveby_common.config import (build_config, check_fields, config_from_dict, config_to_dict,
                                   markdown_table, nested, param, param_specs)


@dataclass(frozen=True)
class Inner:
    gain: float = param(1.0, 'Gain of the inner stage', lo=0.0, hi=10.0)

    def __post_init__(self):
        check_fields(self)


@dataclass(frozen=True)
class Outer:
    order: int = param(4, 'Filter order', lo=1, hi=12)
    mode: str = param('low', 'Filter kind', choices=('low', 'high'))
    enabled: bool = param(True, 'Switch | with a pipe')
    weights: Tuple[float, ...] = param((1.0, 2.0), 'Weights', lo=0.0)
    seed: int = param(0, 'Seed', lo=0, read_only=True)
    inner: Inner = nested(Inner, 'Inner stage')

    def __post_init__(self):
        check_fields(self)
        if self.mode == 'high' and self.order > 8:
            msg = f'order={self.order} is too high for mode high; allowed [1, 8]'
            raise ParameterError(msg)


def test_specs_flatten_nested_fields():
    specs = {s.name: s for s in param_specs(Outer)}
    assert list(specs) == ['order', 'mode', 'enabled', 'weights', 'seed', 'inner.gain']
    assert specs['inner.gain'].kind == 'float' and specs['inner.gain'].hi == 10.0
    assert specs['weights'].kind == 'float[]' and specs['weights'].lo == 0.0
    assert specs['seed'].read_only and not specs['order'].read_only
    assert [s.name for s in param_specs(Inner, 'stage')] == ['stage.gain']


@pytest.mark.parametrize('values, pattern', [
    ({'inner.gain': 11.0}, r"'inner\.gain'.*11\.0.*out of range.*\[0\.0, 10\.0\]"),
    ({'order': 0}, r"'order'.*0.*\[1, 12\]"),
    ({'order': 4.5}, r"'order'.*4\.5.*not of type integer"),
    ({'mode': 'band'}, r"'mode'.*'band'.*one of 'low', 'high'"),
    ({'enabled': 1}, r"'enabled'.*1.*not of type bool"),
    ({'weights': (1.0, -2.0)}, r"'weights'.*-2\.0.*\[0\.0, inf\]"),
    ({'inner.gain': float('nan')}, r"'inner\.gain'.*nan"),
    ({'mode': 'high', 'order': 10}, r'order=10.*\[1, 8\]'),
])
def test_bad_value_names_parameter_value_and_range(values, pattern):
    with pytest.raises(ParameterError, match=pattern):
        build_config(Outer, values)


def test_build_normalises_and_ignores_foreign_names():
    cfg = build_config(Outer, {'inner.gain': 3, 'weights': [0, 1.5], 'other_node.x': 'y'})
    assert cfg.inner.gain == 3.0 and isinstance(cfg.inner.gain, float)
    assert cfg.weights == (0.0, 1.5)
    assert cfg == Outer(inner=Inner(gain=3.0), weights=(0.0, 1.5))
    pref = build_config(Inner, {'a.gain': 2.0, 'gain': 9.0}, prefix='a')
    assert pref.gain == 2.0


def test_dict_round_trip_and_unknown_keys():
    cfg = Outer(order=2, inner=Inner(gain=0.5))
    data = config_to_dict(cfg)
    assert data['inner'] == {'gain': 0.5} and data['weights'] == [1.0, 2.0]
    assert config_from_dict(Outer, data) == cfg
    with pytest.raises(ParameterError, match=r"unknown key 'gian'.*allowed: gain"):
        config_from_dict(Outer, {'inner': {'gian': 1.0}})


def test_markdown_table_lists_every_parameter():
    table = markdown_table(Outer)
    rows = [line for line in table.splitlines()[2:]]
    cells = [[c.strip() for c in re.split(r'(?<!\\)\|', row)[1:-1]] for row in rows]
    assert [c[0] for c in cells] == [f'`{s.name}`' for s in param_specs(Outer)]
    by_name = {c[0].strip('`'): c for c in cells}
    assert by_name['order'][1:4] == ['integer', '`4`', '[1, 12]']
    assert by_name['mode'][3] == "one of 'low', 'high'"
    assert by_name['weights'][1:3] == ['double[]', '`[1.0, 2.0]`']
    assert by_name['enabled'][2] == '`true`' and 'with a pipe' in by_name['enabled'][4]
    assert by_name['seed'][4].endswith('(read-only)')
    assert len(markdown_table(AccelerometerConfig).splitlines()) == 2 + len(
        param_specs(AccelerometerConfig))


def test_command_line_prints_the_tables(capsys):
    from driveby_common.config import main

    assert main(['vehicle_sensor.accelerometer:AccelerometerConfig', '--prefix', 'acc']) == 0
    assert capsys.readouterr().out == markdown_table(AccelerometerConfig, 'acc')


def test_core_modules_import_without_rclpy():
    code = ('import sys\n'
            'for name in ("rclpy", "rcl_interfaces", "sensor_msgs", "nav_msgs"):\n'
            '    sys.modules[name] = None\n'
            'from driveby_common import config\n'
            'from vehicle_sensor import accelerometer, position\n'
            'print(config.markdown_table(accelerometer.AccelerometerConfig)[:11])\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=os.environ, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith('| parameter')


# --- the rclpy path, in a fresh context (no topic traffic) ---

def make_node(ctx, overrides):
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    params = [Parameter(name, value=value) for name, value in overrides.items()]
    return Node('ros_params_test', context=ctx, parameter_overrides=params)


def test_declare_config_reads_overrides_and_sets_descriptors(ros_context):
    from driveby_ros.params import declare_config

    node = make_node(ros_context, {'inner.gain': 2.5, 'mode': 'high'})
    try:
        cfg = declare_config(node, Outer)
        assert cfg == Outer(mode='high', inner=Inner(gain=2.5))
        gain = node.describe_parameter('inner.gain')
        assert gain.description == 'Gain of the inner stage'
        assert (gain.floating_point_range[0].from_value,
                gain.floating_point_range[0].to_value) == (0.0, 10.0)
        order = node.describe_parameter('order')
        assert (order.integer_range[0].from_value, order.integer_range[0].to_value) == (1, 12)
        assert node.describe_parameter('seed').read_only
        assert 'low' in node.describe_parameter('mode').additional_constraints
        assert list(node.get_parameter('weights').value) == [1.0, 2.0]
    finally:
        node.destroy_node()


@pytest.mark.parametrize('overrides, pattern', [
    ({'inner.gain': 12.0}, r"'inner\.gain'.*12\.0.*\[0\.0, 10\.0\]"),
    ({'inner.gain': 3}, r"'inner\.gain'.*double"),
    ({'mode': 'band'}, r"'mode'.*'band'.*one of"),
])
def test_declare_config_rejects_bad_override(ros_context, overrides, pattern):
    from driveby_ros.params import declare_config

    node = make_node(ros_context, overrides)
    try:
        with pytest.raises(ParameterError, match=pattern):
            declare_config(node, Outer)
    finally:
        node.destroy_node()


def test_watch_config_rejects_invalid_and_reports_valid_changes(ros_context):
    from rclpy.parameter import Parameter

    from driveby_ros.params import declare_config, watch_config

    node = make_node(ros_context, {})
    seen = []
    try:
        declare_config(node, Outer)
        watch_config(node, Outer, seen.append)
        bad = node.set_parameters([Parameter('inner.gain', value=20.0)])[0]
        assert not bad.successful and 'inner.gain' in bad.reason
        bad = node.set_parameters([Parameter('mode', value='band')])[0]
        assert not bad.successful and "'band'" in bad.reason and 'one of' in bad.reason
        node.set_parameters([Parameter('order', value=10)])
        cross = node.set_parameters([Parameter('mode', value='high')])[0]
        assert not cross.successful and 'order=10' in cross.reason
        assert not node.set_parameters([Parameter('seed', value=3)])[0].successful
        assert node.get_parameter('mode').value == 'low'
        ok = node.set_parameters([Parameter('inner.gain', value=5.0)])[0]
        assert ok.successful
        assert seen[-1] == Outer(order=10, inner=Inner(gain=5.0))
        assert len(seen) == 2                                 # order=10, then gain=5.0
    finally:
        node.destroy_node()
