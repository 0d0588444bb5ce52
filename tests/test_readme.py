"""The README's promises: the two commands first, and parameter tables that cannot drift."""
from pathlib import Path
import re
import runpy

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_readme_starts_with_the_two_commands():
    first_block = README.split('```')[1]
    assert 'make demo' in first_block and 'make test' in first_block


def test_parameter_tables_equal_the_node_descriptors():
    blocks = re.findall(r'<!-- params: (\S+)', README)
    # every node's config classes are documented
    for cls in ('bridge_sim.node:BridgeSimNodeConfig',
                'vehicle_sensor.node:VehicleSensorNodeConfig',
                'modeshape_estimator.node:EstimatorNodeConfig',
                'modeshape_estimator.pipeline:EstimatorConfig'):
        assert cls in blocks, f'README has no parameter table for {cls}'
    tool = runpy.run_path(str(ROOT / 'ros2_ws' / 'scripts' / 'readme_params.py'))
    assert tool['render'](README) == README, (
        'README parameter tables differ from the descriptors: run '
        'ros2_ws/run.sh python ros2_ws/scripts/readme_params.py')


def test_demo_options_and_sensor_presets_are_documented():
    """Every demo variable of the Makefile and every accelerometer preset has a README row."""
    from vehicle_sensor.accelerometer import PRESETS
    makefile = (ROOT / 'Makefile').read_text()
    demo_recipe = makefile.split('\ndemo:', 1)[1].split('\n\n', 1)[0]
    options = re.findall(r'--(\w+) "\$\((\w+)\)"', demo_recipe)
    assert {var for _, var in options} >= {'SENSOR', 'VEHICLE', 'JOINTS', 'SPEED'}
    for _, var in options:
        assert f'| `{var}=` |' in README, f'README demo table has no row for {var}='
    for name in PRESETS:
        assert f'| `{name}` |' in README, f'README presets table has no row for {name}'
    demo = runpy.run_path(str(ROOT / 'ros2_ws' / 'scripts' / 'demo.py'))
    assert set(demo['SENSORS']) == set(PRESETS)          # the demo offers every preset
    assert f'`{demo["DEFAULT_SENSOR"]}`, ' in README    # and its default comes first
