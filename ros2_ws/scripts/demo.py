"""
``make demo``: one simulated drive through the whole ROS 2 graph, then the modes table.

Starts bridge_sim_node, vehicle_sensor_node and modeshape_estimator_node as separate
processes over Fast DDS on a private domain (``driveby_bringup.local_graph``, the same YAML files
as ``ros2 launch bridge_sim drive.launch.py``), with sim time, on the seed paper's case
(30 m simply supported bridge, 2 m/s, smooth road) measured by a seismic-grade force-balance
accelerometer (``--sensor seismic``, the parameter file ``sensor_seismic.yaml``; ``--sensor
mems`` shows the limit of the MEMS default of vehicle_sensor_node). Prints the vehicle's
progress while it crosses, then the identified modes (frequency, MAC, the paper's Eq. 39
measure and the paper's own value for that case) and the sensor used, and leaves in ``--out``:
``result.json``, ``shapes.png``, ``spectrum.png``, ``passage_bag/`` (the estimator's input,
as received) and ``logs/``. Exit code 0, or 1 with a one-line reason.

Options (an empty string means the default): ``--speed`` m/s, ``--roughness`` none|A..H,
``--traffic`` 1 (the paper's Table 2 traffic), ``--rtf`` real-time factor (default 1.5,
lossless with slack for other load; see bridge_sim.node), ``--sensor`` seismic|mems,
``--vehicle`` paper|van|truck and ``--joints`` 0|1 (the named scenarios ``paper_joints``,
``van``, ``van_joints``, ``truck``, ``truck_joints``; the vehicle's accelerometers are the
scenario's ``vehicle.accelerometers``).
"""
import argparse
import json
from pathlib import Path
import shutil
import sys
import time
from typing import NamedTuple, Optional

DEFAULT_RTF = 1.5
ESTIMATOR = 'modeshape_estimator_node'
ROUGHNESS = ('none', 'A', 'B', 'C', 'D', 'E', 'F', 'G', 'H')
VEHICLES = ('paper', 'van', 'truck')
SENSORS = {'seismic': 'seismic-grade force-balance accelerometer, 0.1 ug/sqrt(Hz)',
           'mems': 'MEMS accelerometer (ADXL355 class), 25 ug/sqrt(Hz)'}
DEFAULT_SENSOR = 'seismic'
# The seed paper's MAC values (its Eq. 39), modes 1-3: Table 1 (smooth road, speed in m/s),
# Sec. 5.3 (2 m/s with the Table 2 traffic) and Sec. 5.4 (2 m/s, ISO class A road).
PAPER_TABLE1 = {2.0: (0.9984, 0.9999, 0.9981), 4.0: (0.9998, 0.9955, 0.8858),
                8.0: (0.9997, 0.9790, 0.6824)}
PAPER_TRAFFIC = (0.9990, 0.999, 0.9994)
PAPER_ROUGH_A = (0.9980, 0.9858, 0.7957)


class DemoError(Exception):
    """The demo cannot run or did not produce a result (message: one line)."""


def parse_args(argv):
    """Parse the options; empty strings mean the default."""
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('--speed', default='', help='test vehicle speed, m/s (default 2)')
    p.add_argument('--roughness', default='', help='none or ISO 8608 class A-H (default none)')
    p.add_argument('--traffic', default='', help='1 = the paper\'s random traffic (default 0)')
    p.add_argument('--rtf', default='', help=f'real-time factor (default {DEFAULT_RTF})')
    p.add_argument('--sensor', default='',
                   help=f'accelerometer preset: {" or ".join(SENSORS)} (default {DEFAULT_SENSOR})')
    p.add_argument('--vehicle', default='', help='paper, van or truck (default paper)')
    p.add_argument('--joints', default='', help='1 = expansion joints at the ends (default 0)')
    p.add_argument('--out', default='out/demo', help='output folder (default out/demo)')
    args = p.parse_args(argv)
    try:
        speed = float(args.speed) if args.speed else 2.0
        rtf = float(args.rtf) if args.rtf else DEFAULT_RTF
    except ValueError as exc:
        msg = f'--speed / --rtf must be numbers: {exc}'
        raise DemoError(msg) from None
    if not 0.1 <= speed <= 40.0:
        msg = f'--speed {speed:g} m/s is outside the allowed range [0.1, 40]'
        raise DemoError(msg)
    if not 0.01 <= rtf <= 50.0:
        msg = f'--rtf {rtf:g} is outside the allowed range [0.01, 50]'
        raise DemoError(msg)
    roughness = args.roughness.strip() or 'none'
    roughness = roughness.upper() if roughness.lower() != 'none' else 'none'
    if roughness not in ROUGHNESS:
        msg = f'--roughness {args.roughness!r} must be one of {", ".join(ROUGHNESS)}'
        raise DemoError(msg)
    sensor = args.sensor.strip().lower() or DEFAULT_SENSOR
    if sensor not in SENSORS:
        msg = f'--sensor {args.sensor!r} must be one of {", ".join(SENSORS)}'
        raise DemoError(msg)
    vehicle = args.vehicle.strip().lower() or 'paper'
    if vehicle not in VEHICLES:
        msg = f'--vehicle {args.vehicle!r} must be one of {", ".join(VEHICLES)}'
        raise DemoError(msg)
    return argparse.Namespace(speed=speed, rtf=rtf, roughness=roughness,
                              traffic=_flag(args.traffic, '--traffic'), sensor=sensor,
                              vehicle=vehicle, joints=_flag(args.joints, '--joints'),
                              out=Path(args.out))


def _flag(text, option):
    """Return the boolean of a 0/1 option (empty: False)."""
    value = text.strip().lower()
    if value not in ('', '0', '1', 'true', 'false', 'yes', 'no'):
        msg = f'{option} {text!r} must be 1 or 0'
        raise DemoError(msg)
    return value in ('1', 'true', 'yes')


def choose_scenario(opts):
    """Return (scenario name, bridge_sim_node overrides, the paper's MAC values or None)."""
    if opts.vehicle != 'paper' or opts.joints:
        name = opts.vehicle + ('_joints' if opts.joints else '')
        params = {'scenario': name, 'speed_m_s': opts.speed, 'roughness': opts.roughness,
                  'traffic': 'paper' if opts.traffic else 'none'}
        return name, params, None
    if opts.roughness != 'none':
        name = 'paper_rough_a'
    elif opts.traffic:
        name = 'paper_traffic'
    else:
        name = 'paper_2ms'
    params = {'scenario': name, 'speed_m_s': opts.speed, 'roughness': opts.roughness,
              'traffic': 'paper' if opts.traffic else 'none'}
    paper = None
    if opts.roughness == 'none' and not opts.traffic:
        paper = PAPER_TABLE1.get(opts.speed)
    elif opts.speed == 2.0 and opts.traffic and opts.roughness == 'none':
        paper = PAPER_TRAFFIC
    elif opts.speed == 2.0 and not opts.traffic and opts.roughness == 'A':
        paper = PAPER_ROUGH_A
    return name, params, paper


def _clean(out):
    """Remove what a previous demo left in ``out`` (only the demo's own names)."""
    out.mkdir(parents=True, exist_ok=True)
    for name in ('result.json', 'shapes.png', 'spectrum.png'):
        (out / name).unlink(missing_ok=True)
    for name in ('passage_bag', 'logs'):
        shutil.rmtree(out / name, ignore_errors=True)
    for folder in out.glob('passage_[0-9][0-9][0-9]'):
        shutil.rmtree(folder, ignore_errors=True)


def _progress_printer():
    state = {'last': ''}

    def on_line(name, line):
        if name == 'bridge_sim_node' and 'chainage' in line:
            text = line.split(']: ', 1)[-1]
            print(f'  vehicle  {text}', flush=True)
        elif name == ESTIMATOR and '[INFO]' in line and ('passage 0' in line
                                                         or 'drive ended' in line):
            text = line.split(']: ', 1)[-1]
            if text != state['last']:
                state['last'] = text
                print(f'  estimator {text}', flush=True)
        elif '[ERROR]' in line or '[FATAL]' in line:
            print(f'  {name}: {line}', flush=True)
    return on_line


class Plan(NamedTuple):
    """What one demo run drives: the scenario and the parameters derived from it."""

    name: str
    sim_params: dict
    paper: Optional[tuple]
    scenario: object
    fe_hz: list
    vehicle_hz: float
    crossing_s: float
    accelerometers: list


def plan_drive(opts):
    """Load the scenario of ``opts``; return its :class:`Plan` or raise :class:`DemoError`."""
    from bridge_sim.beam import BeamModel
    from bridge_sim.errors import BridgeSimError
    from bridge_sim.scenario import list_scenarios, load_scenario

    name, sim_params, paper = choose_scenario(opts)
    if name not in list_scenarios():
        msg = (f'scenario {name!r} (--vehicle {opts.vehicle} --joints {int(opts.joints)}) is '
               f'not installed; named scenarios: {", ".join(list_scenarios())}')
        raise DemoError(msg)
    overrides = {'speed_m_s': opts.speed, 'traffic': opts.traffic,
                 'roughness': opts.roughness}
    try:
        scenario = load_scenario(name, **overrides)
        fe_hz = [float(f) for f in BeamModel(scenario.bridge).modes(3).frequencies_hz]
    except BridgeSimError as exc:
        raise DemoError(str(exc)) from None
    # the test vehicle's lowest natural frequency on rigid ground, known to the user
    vehicle_hz = round(float(scenario.vehicle.frequencies_hz()[0]), 4)
    crossing_s = (scenario.approach_m + scenario.bridge.length_m + scenario.exit_m) / opts.speed
    names = [a.name for a in getattr(scenario.vehicle, 'accelerometers', None) or ()]
    return Plan(name, sim_params, paper, scenario, fe_hz, vehicle_hz, crossing_s, names)


def sensor_delay_s(sensor, scenario):
    """Group delay of preset ``sensor`` at the simulator's rate (one sample per step), s."""
    from vehicle_sensor.accelerometer import Accelerometer, AccelerometerConfig
    return Accelerometer(AccelerometerConfig.preset(sensor),
                         1.0 / float(scenario.dt_s)).group_delay_s


def _start_nodes(graph, opts, plan, wait):
    """Start the estimator and the sensor node, wait for them, then start the simulator."""
    from driveby_bringup.local_graph import config_file
    drive = config_file('driveby_bringup', 'drive.yaml')
    est_params = {'max_passages': 1, 'output_dir': str(opts.out.resolve()),
                  'reference': f'scenario:{plan.name}',
                  'bridge_length_m': float(plan.scenario.bridge.length_m),
                  'vehicle_frequency_hz': plan.vehicle_hz}
    # the sensor's anti-alias filter delays its data behind its stamps: the estimator takes
    # that delay off (passage.imu_delay_s), as a user sets it for a known sensor
    est_params['passage.imu_delay_s'] = round(sensor_delay_s(opts.sensor, plan.scenario), 7)
    sensor_params, est_imu, truth_imu = {}, ['/vehicle/imu'], ['/bridge_sim/imu']
    if plan.accelerometers:
        # several accelerometers: the estimator takes every one with the vehicle's model
        # (vehicle parameter; a vehicle that is not two-axle gets the first one's estimate)
        est_params['vehicle'] = f'scenario:{plan.name}'
        sensor_params = {'accelerometers': plan.accelerometers}
        est_imu = [f'/vehicle/{n}/imu' for n in plan.accelerometers]
        truth_imu = [f'/bridge_sim/{n}/imu' for n in plan.accelerometers]
    graph.start('modeshape_estimator', ESTIMATOR, name=ESTIMATOR,
                params_files=[config_file('driveby_bringup', 'estimator.yaml'), drive],
                params=est_params)
    graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml'), drive,
                              config_file('driveby_bringup', f'sensor_{opts.sensor}.yaml')],
                params=sensor_params)
    wait(lambda node: all(node.count_subscribers(t) >= 1 for t in est_imu + truth_imu),
         60.0, 'the estimator and the sensor node to subscribe',
         (ESTIMATOR, 'vehicle_sensor_node'))
    params = dict(plan.sim_params, real_time_factor=opts.rtf, settle_s=1.0)
    graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'), drive],
                params=params)


def run(opts):
    """Run the graph once; return the result document (dict)."""
    from driveby_bringup.local_graph import LocalGraph
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from driveby_ros.qos import latched_qos

    plan = plan_drive(opts)
    sc = plan.scenario
    print(f'demo: scenario {plan.name}: {sc.bridge.length_m:g} m bridge, '
          f'{opts.speed:g} m/s, road {opts.roughness}, traffic '
          f'{"on" if opts.traffic else "off"}, sensor {opts.sensor}; real-time factor '
          f'{opts.rtf:g} (about {plan.crossing_s / opts.rtf:.0f} s of driving)', flush=True)
    out = opts.out
    _clean(out)
    results = []
    with LocalGraph(log_dir=out / 'logs', on_line=_progress_printer()) as graph:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=graph.domain_id)
        node = rclpy.create_node('demo_driver', context=ctx)
        try:
            node.create_subscription(String, f'/{ESTIMATOR}/result',
                                     lambda m: results.append(m.data), latched_qos())
            executor = SingleThreadedExecutor(context=ctx)
            executor.add_node(node)

            def wait(predicate, timeout_s, what, alive):
                deadline = time.monotonic() + timeout_s
                while not predicate(node):
                    if time.monotonic() > deadline:
                        msg = f'timed out after {timeout_s:.0f} s waiting for {what}'
                        raise DemoError(msg)
                    graph.check_alive(*alive)
                    graph.sample_shm()
                    executor.spin_once(timeout_sec=0.1)

            _start_nodes(graph, opts, plan, wait)
            estimator = graph.processes[ESTIMATOR]
            wait(lambda _: results or estimator.returncode is not None,
                 plan.crossing_s / opts.rtf + 90.0, 'the estimator\'s result',
                 ('vehicle_sensor_node',))
            executor.spin_once(timeout_sec=0.5)
            _check_estimator(graph, estimator, results)
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    result = json.loads(results[-1])
    _collect_files(out)
    _print_table(result, plan.fe_hz, plan.paper, opts.sensor)
    return result


def _check_estimator(graph, estimator, results):
    """Raise :class:`DemoError` unless the estimator gave a result and exited cleanly."""
    if not results:
        errors = [line.split(']: ', 1)[-1] for line in estimator.output().splitlines()
                  if '[ERROR]' in line or '[FATAL]' in line]
        msg = ('the estimator gave no result: '
               + (errors[-1] if errors else f'exit code {estimator.returncode}'))
        raise DemoError(msg)
    if graph.wait(ESTIMATOR, timeout_s=30.0) != 0:
        msg = f'{ESTIMATOR} exited with code {graph.processes[ESTIMATOR].returncode}'
        raise DemoError(msg)


def _collect_files(out):
    folder = out / 'passage_000'
    if not folder.is_dir():
        msg = f'the estimator wrote no passage folder in {out}'
        raise DemoError(msg)
    for name in ('result.json', 'shapes.png', 'spectrum.png'):
        if (folder / name).is_file():
            (folder / name).replace(out / name)
    if (folder / 'input_bag').is_dir():
        (folder / 'input_bag').replace(out / 'passage_bag')
    missing = [n for n in ('result.json', 'shapes.png', 'spectrum.png', 'passage_bag')
               if not (out / n).exists()]
    if not any(folder.iterdir()):
        folder.rmdir()
    if missing:
        msg = f'the estimator did not write {", ".join(missing)} (see {out / "logs"})'
        raise DemoError(msg)


def _fmt(x, spec):
    return '-' if x is None else format(x, spec)


def _print_table(result, fe_hz, paper, sensor):
    p = result['passage']
    print(f'\npassage: {p["samples"]} samples at {p["sample_rate_hz"]:g} Hz, speed '
          f'{p["speed_mean_m_s"]:.3f} m/s, {len(p["gaps"])} gap(s); vehicle frequency '
          f'{_fmt(result.get("vehicle_frequency_hz"), ".3f")} Hz')
    head = (f'{"mode":>4}  {"f (Hz)":>8}  {"FE f (Hz)":>9}  {"MAC":>7}  '
            f'{"Eq. 39":>7}  {"paper Eq. 39":>12}')
    print(head)
    print('-' * len(head))
    found = {m['mode']: m for m in result['modes']}
    for n in range(1, max([len(fe_hz)] + list(found)) + 1):
        ref = fe_hz[n - 1] if n <= len(fe_hz) else None
        pap = paper[n - 1] if paper is not None and n <= len(paper) else None
        m = found.get(n)
        if m is None:
            print(f'{n:>4}  {"-":>8}  {_fmt(ref, ".3f"):>9}  {"not identified":>16}  '
                  f'{_fmt(pap, ".4f"):>12}')
            continue
        print(f'{n:>4}  {m["frequency_hz"]:>8.3f}  {_fmt(ref, ".3f"):>9}  '
              f'{_fmt(m["mac"], ".4f"):>7}  {_fmt(m["paper_mac"], ".4f"):>7}  '
              f'{_fmt(pap, ".4f"):>12}')
    print(f'sensor: {sensor} ({SENSORS[sensor]}; parameter file sensor_{sensor}.yaml)')
    for w in result.get('warnings', []):
        print(f'warning: {w}')


def main(argv=None):
    """Entry point; returns the exit code."""
    out = None
    try:
        opts = parse_args(sys.argv[1:] if argv is None else argv)
        out = opts.out
        run(opts)
    except KeyboardInterrupt:
        print('demo interrupted; every process stopped', file=sys.stderr)
        return 130
    except DemoError as exc:
        print(f'demo failed: {exc}', file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: B902 - one line for the user, the logs hold the rest
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ''
        where = f' (logs: {out / "logs"})' if out is not None else ''
        print(f'demo failed: {type(exc).__name__}: {first}{where}', file=sys.stderr)
        return 1
    print(f'\nwrote {out}/: result.json, shapes.png, spectrum.png, passage_bag/, logs/')
    return 0


if __name__ == '__main__':
    sys.exit(main())
