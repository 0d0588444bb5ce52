"""
``simulate``: run a scenario offline (no DDS, faster than real time) and write a drive bag.

The same computation as the live graph, without the graph: the bridge_sim core
(:func:`bridge_sim.simulation.simulate`, one call per pass) gives the ideal specific force
and the true chainage; the vehicle_sensor models (:class:`Accelerometer`,
:class:`PositionSensor`, one streaming instance for the whole drive, as the node keeps
them) turn them into what the sensors report. Stamps, rates and frames follow
``bridge_sim_node`` and ``vehicle_sensor_node`` defaults (first sample at sim time
``--start-time``, odometry truth at ``--odom-rate``, passes back to back), so for the same
seeds the bag holds the messages the nodes would publish.

Topics written: ``/vehicle/imu``, ``/vehicle/odom`` (sensors), ``/bridge_sim/imu``,
``/bridge_sim/odom`` (truth; ``--no-truth`` leaves them out), ``/clock`` (``--clock``) and
``/bridge_sim/scenario`` (the scenario YAML, so ``replay`` needs no flags). A vehicle with
several named accelerometers gives ``/vehicle/NAME/imu`` (its own model, seed ``seed +
index``, frame ``NAME``) and ``/bridge_sim/NAME/imu`` for each instead of the single Imu
topics, as the nodes publish them. The input rate of the models is measured from the stamps
by the node's own stream monitor (:class:`vehicle_sensor.stream_monitor.StreamMonitor`).
"""
import argparse
from dataclasses import dataclass
import math
from pathlib import Path
import sys
import time
from typing import NamedTuple

import numpy as np
import yaml

from bridge_sim.errors import BridgeSimError
from bridge_sim.pass_stream import pass_stream
from driveby_common import drive_bag
from driveby_common.errors import DrivebyError
from driveby_common.bag.topics import accelerometer_topic

ROUGHNESS_CHOICES = ('none', 'A', 'B', 'C', 'D', 'E', 'F', 'G', 'H')
#: vehicle_sensor_node parameters that only concern the live node (ignored here).
NODE_ONLY_KEYS = ('input_rate_hz', 'rate_check_samples', 'gap_factor', 'qos_depth',
                  'use_sim_time', 'accelerometers', 'jump_back_s', 'lag_warn_s', 'queue_s',
                  'backpressure')


class SimulateError(BridgeSimError):
    """The ``simulate`` command line cannot be carried out."""


@dataclass(frozen=True)
class SensorSetup:
    """What ``vehicle_sensor_node`` would be configured with."""

    accelerometer: object
    position: object
    seed: int = 0
    imu_frame_id: str = drive_bag.IMU_FRAME_ID
    odom_frame_id: str = drive_bag.ODOM_FRAME_ID
    child_frame_id: str = drive_bag.ODOM_CHILD_FRAME_ID


def load_sensor(spec, *, seed=None):
    """
    Build the sensor setup from ``'ideal'``, ``None`` (defaults) or a YAML file.

    The file is either a ROS parameter file of ``vehicle_sensor_node`` (``/vehicle_sensor_node:
    ros__parameters: ...``) or the bare mapping (``seed``, ``accelerometer: {...}``,
    ``position: {...}``, frame ids).
    """
    from vehicle_sensor.accelerometer import AccelerometerConfig
    from vehicle_sensor.position import PositionConfig
    if spec == 'ideal':
        setup = SensorSetup(AccelerometerConfig(ideal=True), PositionConfig(ideal=True))
    elif spec is None:
        setup = SensorSetup(AccelerometerConfig(), PositionConfig())
    else:
        path = Path(spec)
        if not path.is_file():
            msg = f'--sensor {spec}: no such file (give a YAML file or "ideal")'
            raise SimulateError(msg)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            reason = str(exc).splitlines()[0]
            msg = f'--sensor {spec}: YAML does not parse ({reason})'
            raise SimulateError(msg) from None
        setup = _sensor_from_mapping(data, str(spec))
    if seed is not None:
        setup = SensorSetup(setup.accelerometer, setup.position, int(seed), setup.imu_frame_id,
                            setup.odom_frame_id, setup.child_frame_id)
    return setup


def _sensor_from_mapping(data, where):
    from vehicle_sensor.accelerometer import AccelerometerConfig
    from vehicle_sensor.position import PositionConfig
    if not isinstance(data, dict):
        msg = f'--sensor {where}: expected a mapping, got {type(data).__name__}'
        raise SimulateError(msg)
    for key in ('/vehicle_sensor_node', 'vehicle_sensor_node', '/**'):
        if isinstance(data.get(key), dict) and 'ros__parameters' in data[key]:
            data = data[key]['ros__parameters']
            break
    allowed = ('seed', 'accelerometer', 'position', 'imu_frame_id', 'odom_frame_id',
               'child_frame_id') + NODE_ONLY_KEYS
    for key in data:
        if key not in allowed:
            msg = (f'--sensor {where}: unknown key {key}={data[key]!r}; allowed: '
                   f'{", ".join(allowed)}')
            raise SimulateError(msg)
    seed = data.get('seed', 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        msg = f'--sensor {where}: seed={seed!r} must be a non-negative integer'
        raise SimulateError(msg)
    return SensorSetup(
        AccelerometerConfig.from_dict(data.get('accelerometer') or {}),
        PositionConfig.from_dict(data.get('position') or {}),
        seed,
        str(data.get('imu_frame_id', drive_bag.IMU_FRAME_ID)),
        str(data.get('odom_frame_id', drive_bag.ODOM_FRAME_ID)),
        str(data.get('child_frame_id', drive_bag.ODOM_CHILD_FRAME_ID)))


@dataclass(frozen=True)
class DriveArrays:
    """Everything a drive bag holds, as arrays (int64 ns stamps, SI values)."""

    truth_t_ns: np.ndarray
    truth_f_m_s2: np.ndarray
    truth_odom_t_ns: np.ndarray
    truth_x_m: np.ndarray
    truth_v_m_s: np.ndarray
    clock_t_ns: np.ndarray
    imu_t_ns: np.ndarray
    imu_f_m_s2: np.ndarray
    odom_t_ns: np.ndarray
    odom_x_m: np.ndarray
    odom_v_m_s: np.ndarray
    imu_noise_var: float
    position_var: float
    speed_var: float
    streams: tuple = ()
    """One :class:`ImuStreamArrays` per accelerometer (the ``imu_*`` / ``truth_f_*`` fields
    above are the first one's)."""


class ImuStreamArrays(NamedTuple):
    """The truth and the sensor output of one accelerometer over the drive."""

    name: str
    truth_f_m_s2: np.ndarray
    imu_t_ns: np.ndarray
    imu_f_m_s2: np.ndarray


def simulate_drive(scenario, sensor, *, passes=1, odom_rate_hz=100.0, clock_rate_hz=100.0,
                   start_time_s=1.0, progress=None):
    """
    Run ``passes`` crossings of ``scenario`` through the physics core and the sensor models.

    Pass ``k`` starts one time step after pass ``k - 1`` ended. With the scenario's
    ``redraw_per_pass`` each pass is simulated with ``pass_index=k`` (new roughness,
    traffic and ambient draws); otherwise every pass repeats the first, as
    ``bridge_sim_node`` does. Accelerometer ``k`` of the vehicle has the seed
    ``sensor.seed + k``.
    Returns :class:`DriveArrays`.
    """
    from bridge_sim.simulation import simulate
    from vehicle_sensor.position import PositionSensor

    dt_s = float(scenario.dt_s)
    position = PositionSensor(sensor.position, sensor.seed)
    parts = {name: [] for name in DriveArrays.__dataclass_fields__
             if 'var' not in name and name != 'streams'}
    t0_ns = int(round(start_time_s * 1e9))
    result = models = None
    for index in range(passes):
        started = time.perf_counter()
        if result is None or scenario.redraw_per_pass:   # as bridge_sim_node: else repeat
            result = simulate(scenario, pass_index=index)
        s = pass_stream(result, t0_ns=t0_ns, odom_rate_hz=odom_rate_hz,
                        clock_rate_hz=clock_rate_hz, length_m=scenario.bridge.length_m)
        if models is None:
            models = _accelerometers(sensor, s)
        sel = slice(None, None, s.odom_every)
        parts['truth_t_ns'].append(s.t_ns)
        parts['truth_f_m_s2'].append(s.forces_m_s2)
        parts['truth_odom_t_ns'].append(s.t_ns[sel])
        parts['truth_x_m'].append(s.chainage_m[sel])
        parts['truth_v_m_s'].append(s.speed_m_s[sel])
        clock_t = s.t_ns[::s.clock_every]
        if clock_t[-1] != s.end_ns:      # the node also stamps the end of each pass
            clock_t = np.append(clock_t, s.end_ns)
        parts['clock_t_ns'].append(clock_t)
        outs = [accel.process(s.t_ns, f) for accel, f in zip(models, s.forces_m_s2)]
        parts['imu_t_ns'].append([o[0] for o in outs])
        parts['imu_f_m_s2'].append([o[1] for o in outs])
        to, xo, vo = position.process(s.t_ns[sel], s.chainage_m[sel], s.speed_m_s[sel])
        parts['odom_t_ns'].append(to)
        parts['odom_x_m'].append(xo)
        parts['odom_v_m_s'].append(vo)
        if progress is not None:
            progress(index, passes, s.t_ns.size, float(result.time_s[-1]),
                     time.perf_counter() - started)
        t0_ns = s.end_ns + int(round(dt_s * 1e9))
    return _drive_arrays(parts, s.sensor_names, sensor)


def _accelerometers(sensor, stream):
    """One model per accelerometer, at the input rate measured as the node measures it."""
    from vehicle_sensor.accelerometer import Accelerometer, decimation_factor
    from vehicle_sensor.stream_monitor import StreamMonitor

    monitor = StreamMonitor(name='/bridge_sim/imu')
    monitor.check(stream.t_ns)
    rate_hz = monitor.rate_hz if monitor.rate_hz is not None else 1e9 / stream.dt_ns
    acc_cfg = sensor.accelerometer
    k = decimation_factor(rate_hz, acc_cfg.output_rate_hz)
    return [Accelerometer(acc_cfg, k * acc_cfg.output_rate_hz, sensor.seed + i)
            for i in range(len(stream.sensor_names))]


def _drive_arrays(parts, names, sensor):
    per_stream = ('truth_f_m_s2', 'imu_t_ns', 'imu_f_m_s2')
    columns = {key: [np.concatenate([chunk[i] for chunk in parts[key]])
                     for i in range(len(names))] for key in per_stream}
    streams = tuple(ImuStreamArrays(name, *(columns[key][i] for key in per_stream))
                    for i, name in enumerate(names))
    flat = {name: np.concatenate(chunks) for name, chunks in parts.items()
            if name not in per_stream}
    pos = sensor.position
    return DriveArrays(
        **flat, **{key: columns[key][0] for key in per_stream},
        imu_noise_var=float(sensor.accelerometer.measurement_variance_m2_s4),
        position_var=0.0 if pos.ideal else float(pos.noise_m) ** 2,
        speed_var=0.0 if pos.ideal else float(pos.speed_noise_m_s) ** 2, streams=streams)


def write_drive(path, drive, scenario_yaml, sensor, *, storage='mcap', truth=True,
                clock=False, overwrite=False, custom_data=None):
    """Write :class:`DriveArrays` to a bag with ``driveby_common.drive_bag.DriveBagWriter``."""
    odom_t = drive_bag.odometry_template(frame_id=sensor.odom_frame_id,
                                         child_frame_id=sensor.child_frame_id,
                                         position_var=drive.position_var,
                                         speed_var=drive.speed_var)
    streams = drive.streams or (ImuStreamArrays('', drive.truth_f_m_s2, drive.imu_t_ns,
                                                drive.imu_f_m_s2),)
    frames = [stream.name or sensor.imu_frame_id for stream in streams]
    with drive_bag.DriveBagWriter(path, storage=storage, overwrite=overwrite,
                                  custom_data=custom_data) as bag:
        for stream, frame in zip(streams, frames):
            bag.write_imu(stream.imu_t_ns, stream.imu_f_m_s2,
                          topic=accelerometer_topic(stream.name),
                          template=drive_bag.imu_template(frame_id=frame,
                                                          noise_var=drive.imu_noise_var))
        bag.write_odometry(drive.odom_t_ns, drive.odom_x_m, drive.odom_v_m_s, template=odom_t)
        if truth:
            for stream, frame in zip(streams, frames):
                bag.write_imu(drive.truth_t_ns, stream.truth_f_m_s2,
                              topic=accelerometer_topic(stream.name, truth=True),
                              template=drive_bag.imu_template(frame_id=frame))
            bag.write_odometry(drive.truth_odom_t_ns, drive.truth_x_m, drive.truth_v_m_s,
                               topic=drive_bag.TRUTH_ODOM_TOPIC,
                               template=drive_bag.odometry_template(
                                   frame_id=sensor.odom_frame_id,
                                   child_frame_id=sensor.child_frame_id))
        if clock:
            bag.write_clock(drive.clock_t_ns)
        bag.write_scenario(scenario_yaml)
    return Path(path)


def build_parser():
    """Return the argument parser of ``simulate``."""
    parser = argparse.ArgumentParser(
        prog='simulate',
        description='Simulate a drive across a bridge offline (no DDS, faster than real '
        'time) and write it as a rosbag2 bag: /vehicle/imu, /vehicle/odom, the truth topics '
        '/bridge_sim/imu and /bridge_sim/odom, and the scenario.')
    parser.add_argument('--scenario', default='paper_2ms',
                        help='scenario name (see --list) or YAML file (default paper_2ms)')
    parser.add_argument('--list', action='store_true', help='list the named scenarios, exit')
    parser.add_argument('--speed', type=float, metavar='M_S',
                        help="test vehicle speed in m/s (default: the scenario's)")
    parser.add_argument('--roughness', choices=ROUGHNESS_CHOICES,
                        help="road roughness: none or ISO 8608 class A-H (default: the "
                        "scenario's)")
    parser.add_argument('--traffic', nargs='?', const='paper', choices=('paper', 'none'),
                        help="accompanying traffic of the paper's Table 2 ('--traffic none' "
                        "turns it off; default: the scenario's)")
    parser.add_argument('--damping', type=float, metavar='RATIO',
                        help='bridge damping ratio (Rayleigh, both fitted modes)')
    parser.add_argument('--seed', type=int, metavar='N',
                        help="seed of the roughness and traffic draws, and of the sensor "
                        "models unless --sensor-seed (default: the scenario's / 0)")
    parser.add_argument('--sensor-seed', type=int, metavar='N',
                        help='seed of the sensor models (vehicle_sensor_node seed)')
    parser.add_argument('--sensor', metavar='FILE.yaml|ideal',
                        help='sensor parameters: a vehicle_sensor_node parameter file, or '
                        '"ideal" (no noise, bias, quantisation, latency); default: the '
                        "node's defaults")
    parser.add_argument('--passes', type=int, default=1, metavar='N',
                        help='number of crossings, back to back (default 1)')
    parser.add_argument('--redraw-per-pass', action='store_true',
                        help='new roughness / traffic / ambient draws for every pass '
                        '(otherwise every pass repeats the first)')
    parser.add_argument('--odom-rate', type=float, default=100.0, metavar='HZ',
                        help='rate of the truth odometry fed to the position sensor '
                        '(bridge_sim_node odom_rate_hz, default 100)')
    parser.add_argument('--clock', action='store_true', help='also write /clock')
    parser.add_argument('--clock-rate', type=float, default=100.0, metavar='HZ',
                        help='rate of /clock with --clock (default 100)')
    parser.add_argument('--start-time', type=float, default=1.0, metavar='S',
                        help='sim time of the first sample (default 1.0, as the node)')
    parser.add_argument('--no-truth', action='store_true',
                        help='leave out /bridge_sim/imu and /bridge_sim/odom')
    parser.add_argument('--storage', choices=drive_bag.STORAGES, default='mcap',
                        help='rosbag2 storage (default mcap, zstd-compressed chunks)')
    parser.add_argument('--out', metavar='DIR', help='bag directory to create')
    parser.add_argument('--overwrite', action='store_true', help='replace an existing bag')
    parser.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return parser


def _scenario_from_args(args):
    from bridge_sim.scenario import load_scenario
    overrides = {}
    if args.speed is not None:
        overrides['speed_m_s'] = args.speed
    if args.roughness is not None:
        overrides['roughness'] = args.roughness
    if args.traffic is not None:
        overrides['traffic'] = args.traffic == 'paper'
    if args.damping is not None:
        overrides['damping_ratio'] = args.damping
    if args.seed is not None:
        overrides['seed'] = args.seed
    if args.redraw_per_pass:
        overrides['redraw_per_pass'] = True
    return load_scenario(args.scenario, **overrides)


def _check_args(args):
    if args.out is None:
        msg = 'the bag directory is missing: give --out DIR'
        raise SimulateError(msg)
    if args.passes < 1:
        msg = f'--passes={args.passes} must be >= 1'
        raise SimulateError(msg)
    for name in ('odom_rate', 'clock_rate'):
        value = getattr(args, name)
        if not (value > 0 and math.isfinite(value)):
            msg = f'--{name.replace("_", "-")}={value} must be a positive number of Hz'
            raise SimulateError(msg)
    if not args.start_time >= 0:
        msg = f'--start-time={args.start_time} must be >= 0'
        raise SimulateError(msg)
    for name in ('seed', 'sensor_seed'):
        value = getattr(args, name)
        if value is not None and value < 0:
            msg = f'--{name.replace("_", "-")}={value} must be >= 0'
            raise SimulateError(msg)
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        msg = f'--out {out} exists already; choose another directory or pass --overwrite'
        raise SimulateError(msg)


def _list(stdout):
    from bridge_sim.scenario import list_scenarios, load_scenario
    for name in list_scenarios():
        try:
            description = load_scenario(name).description
        except BridgeSimError as exc:
            description = f'(does not load: {exc})'
        print(f'{name:20s} {description}', file=stdout)


def main(argv=None, *, stdout=None, stderr=None):
    """Entry point of ``simulate``; returns the exit code (0 ok, 2 error)."""
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    args = build_parser().parse_args(argv)
    try:
        if args.list:
            _list(stdout)
            return 0
        _check_args(args)
        scenario = _scenario_from_args(args)
        sensor_seed = args.sensor_seed if args.sensor_seed is not None else args.seed
        sensor = load_sensor(args.sensor, seed=sensor_seed)

        def progress(index, passes, steps, duration_s, wall_s):
            if not args.quiet:
                print(f'simulate: pass {index + 1}/{passes}: {steps} steps, '
                      f'{duration_s:.2f} s simulated in {wall_s:.2f} s '
                      f'({duration_s / max(wall_s, 1e-9):.0f}x real time)',
                      file=stderr, flush=True)

        started = time.perf_counter()
        drive = simulate_drive(scenario, sensor, passes=args.passes,
                               odom_rate_hz=args.odom_rate, clock_rate_hz=args.clock_rate,
                               start_time_s=args.start_time, progress=progress)
        command = ' '.join(['simulate'] + [str(a) for a in (
            sys.argv[1:] if argv is None else argv)])
        out = write_drive(args.out, drive, scenario.to_yaml(), sensor, storage=args.storage,
                          truth=not args.no_truth, clock=args.clock, overwrite=args.overwrite,
                          custom_data={'generator': command, 'scenario': scenario.name})
        if not args.quiet:
            size_mb = sum(p.stat().st_size for p in out.iterdir()) / 1e6
            print(f'simulate: wrote {out} ({drive.imu_t_ns.size} Imu, '
                  f'{drive.odom_t_ns.size} Odometry messages, {size_mb:.2f} MB, '
                  f'{args.storage}) in {time.perf_counter() - started:.1f} s',
                  file=stderr, flush=True)
    except DrivebyError as exc:
        print(f'simulate: error: {exc}', file=stderr)
        return 2
    except KeyboardInterrupt:
        print('simulate: interrupted; no bag written', file=stderr)
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
