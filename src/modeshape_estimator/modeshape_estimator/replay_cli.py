"""
``replay``: run the estimator on a recorded drive (rosbag2, MCAP or sqlite3) and print a table.

The bag is read with :func:`driveby_common.drive_bag.read_drive` (vectorised decode); every
crossing of the bridge in it is cut with
:func:`~modeshape_estimator.passage.extract_passages` and estimated with
:func:`~modeshape_estimator.pipeline.estimate` - the same core the live node runs. The
bridge length and the reference modes come from the ``/bridge_sim/scenario`` message a
simulated drive carries, unless flags say otherwise; a field recording needs
``--bridge-length``.

Exit codes: 0 when at least one passage was estimated, 1 when the bag holds no passage that
could be estimated, 2 for a bag that cannot be used or a bad option (one line on stderr).
"""
import argparse
import json
from pathlib import Path
import sys

from driveby_common import drive_bag
from driveby_common.errors import DrivebyError
import yaml

from .errors import EstimatorError
from .pipeline import METHOD_CHOICES

REFERENCES = ('scenario', 'simply_supported', 'none')


class ReplayError(EstimatorError):
    """The ``replay`` command line cannot be carried out."""


def build_parser():
    """Return the argument parser of ``replay``."""
    parser = argparse.ArgumentParser(
        prog='replay',
        description='Estimate bridge frequencies and mode shapes from recorded drives '
        '(rosbag2 bags with sensor_msgs/Imu and nav_msgs/Odometry).')
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='bag directory, .mcap or .db3 file, or a folder of bags')
    parser.add_argument('--bridge-length', type=float, metavar='M',
                        help="bridge length in m (default: the bag's scenario)")
    parser.add_argument('--reference', choices=REFERENCES,
                        help='reference shapes for MAC: the FE modes of the scenario in the '
                        'bag, sin(n pi x / L), or none (default: scenario if the bag has '
                        'one, else simply_supported)')
    parser.add_argument('--modes', type=int, metavar='N',
                        help='number of bridge modes (default 3)')
    parser.add_argument('--config', metavar='FILE.yaml',
                        help='estimator parameters (EstimatorConfig keys, or the '
                        'modeshape_estimator_node parameter file)')
    parser.add_argument('--method', choices=METHOD_CHOICES,
                        help="shape estimation method (default paper: the seed paper's "
                        'band-pass + Hilbert envelope); the contact methods take the '
                        "vehicle from the bag's scenario or from --config "
                        '(vehicle_mass_kg, vehicle_stiffness_n_m)')
    parser.add_argument('--combine', action='store_true',
                        help='combine all complete passages of all bags into one many-passage '
                        'estimate (multipass.combine_passages: a damped bridge kept vibrating '
                        'by traffic) instead of estimating each passage alone')
    parser.add_argument('--json', metavar='FILE',
                        help='write the result document(s) (one passage: the '
                        'modeshape_estimator/result/v1 object; several: a list of them)')
    parser.add_argument('--plots', metavar='DIR',
                        help='write shapes.png and spectrum.png per passage into DIR')
    parser.add_argument('--imu-topic', default=drive_bag.IMU_TOPIC,
                        help=f'sensor_msgs/Imu topic (default {drive_bag.IMU_TOPIC})')
    parser.add_argument('--odom-topic', default=drive_bag.ODOM_TOPIC,
                        help=f'nav_msgs/Odometry topic (default {drive_bag.ODOM_TOPIC})')
    return parser


def _load_config(args):
    from .pipeline import EstimatorConfig
    data = {}
    if args.config:
        path = Path(args.config)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except OSError as exc:
            msg = f'--config {path}: {exc.strerror or exc}'
            raise ReplayError(msg) from None
        except yaml.YAMLError as exc:
            msg = f'--config {path}: YAML does not parse ({str(exc).splitlines()[0]})'
            raise ReplayError(msg) from None
        if not isinstance(data, dict):
            msg = f'--config {path}: expected a mapping'
            raise ReplayError(msg)
        for key in list(data):
            if isinstance(data[key], dict) and 'ros__parameters' in data[key]:
                # a node parameter file: keep the estimator's keys, not the node's own
                known = set(EstimatorConfig.__dataclass_fields__)
                data = {k: v for k, v in data[key]['ros__parameters'].items() if k in known}
                break
    if args.modes is not None:
        data = dict(data, modes=args.modes)
    return EstimatorConfig.from_dict(data) if data else EstimatorConfig()


def _scenario(text, path):
    if text is None:
        return None
    from bridge_sim.errors import BridgeSimError
    from bridge_sim.scenario import Scenario
    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)    # libyaml: ~10x faster
    try:
        return Scenario.from_dict(yaml.load(text, Loader=loader))
    except yaml.YAMLError as exc:
        msg = f'{path}: the stored scenario is not YAML ({str(exc).splitlines()[0]})'
        raise ReplayError(msg) from None
    except BridgeSimError as exc:
        msg = f'{path}: the stored scenario does not load ({exc})'
        raise ReplayError(msg) from None


def _reference(kind, scenario, length_m, n_modes, path):
    from .reference import fe_reference, simply_supported_reference
    if kind is None:
        kind = 'scenario' if scenario is not None else 'simply_supported'
    if kind == 'none':
        return None, 'none'
    if kind == 'scenario':
        if scenario is None:
            msg = f'{path}: --reference scenario but the bag holds no /bridge_sim/scenario'
            raise ReplayError(msg)
        return fe_reference(scenario, n_modes), f'FE modes of scenario {scenario.name}'
    return (simply_supported_reference(length_m, n_modes),
            f'simply supported, L = {length_m:g} m')


def _fmt(value, spec):
    return '-' if value is None else format(value, spec)


def replay_bag(path, args, config, *, each=True):
    """
    Read one bag and estimate every complete passage (``each``).

    Returns (rows, results, notes, complete passages, reference).
    """
    from .passage import extract_passages
    from .pipeline import estimate
    rec = drive_bag.read_drive(path, imu_topic=args.imu_topic, odom_topic=args.odom_topic)
    scenario = _scenario(rec.scenario_yaml, path)
    if args.bridge_length is not None:
        length_m = float(args.bridge_length)
    elif scenario is not None:
        length_m = float(scenario.bridge.length_m)
    else:
        msg = f'{path}: no /bridge_sim/scenario in the bag; pass --bridge-length M'
        raise ReplayError(msg)
    if length_m != config.bridge_length_m:
        config = _with(config, bridge_length_m=length_m)
    if args.method is not None and args.method != config.method:
        config = _with_method(config, args.method, scenario, path)
    reference, ref_name = _reference(args.reference, scenario, length_m, config.modes, path)
    passages = extract_passages(rec.imu_t_ns, rec.imu_z, rec.odom_t_ns, rec.odom_x_m,
                                rec.odom_v_m_s, bridge_length_m=length_m,
                                config=config.passage, source=str(path))
    notes = [f'{path}: {rec.imu_t_ns.size} Imu samples at {rec.imu_rate_hz:.6g} Hz, '
             f'{rec.odom_t_ns.size} odometry, bridge {length_m:g} m, reference: {ref_name}']
    notes += [f'{path}: {w}' for w in rec.warnings]
    rows, results, complete = [], [], []
    for p in passages:
        if not p.ok:
            rows.append((str(path), p.index, None, None, None, None, None,
                         f'{p.status}: {p.reason}'))
            continue
        complete.append(p)
        if not each:
            continue
        try:
            result = estimate(p, config, reference)
        except EstimatorError as exc:
            rows.append((str(path), p.index, None, None, None, None, None,
                         f'not estimated: {exc}'))
            continue
        results.append(result)
        notes.append(f'{path}: passage {p.index}: {p.samples} samples on the bridge at '
                     f'{p.fs_hz:.6g} Hz, speed {p.speed_mean_m_s:.3f} +/- '
                     f'{p.speed_std_m_s:.3f} m/s')
        for m in result.modes:
            rows.append((str(path), p.index, m.mode, m.frequency_hz, m.reference_frequency_hz,
                         m.mac, m.paper_mac, ''))
        for w in result.warnings:
            notes.append(f'{path}: passage {p.index}: {w}')
    if not passages:
        notes.append(f'{path}: no crossing of the bridge (chainage 0 to {length_m:g} m) in '
                     f'{args.odom_topic}')
    return rows, results, notes, complete, reference


def combine(passages, config, reference, stdout):
    """Many-passage estimate of ``passages``; print its table and return the result."""
    from .multipass import combine_passages, MultiPassConfig
    if not passages:
        msg = 'no complete passage to combine'
        raise ReplayError(msg)
    lengths = sorted({p.bridge_length_m for p in passages})
    if len(lengths) > 1:
        msg = f'--combine needs one bridge; the bags give lengths {lengths} m'
        raise ReplayError(msg)
    mp_config = MultiPassConfig(modes=config.modes, grid_points=config.grid_points)
    result = combine_passages(passages, mp_config, reference)
    head = (f'{"mode":>4}  {"frequency_hz":>12}  {"MAC":>7}  {"paper_Eq39":>10}  '
            f'{"passages":>8}')
    print(head, file=stdout)
    print('-' * len(head), file=stdout)
    for m in result.modes:
        print(f'{m.mode:>4}  {m.frequency_hz:>12.4f}  {_fmt(m.mac, "7.4f"):>7}  '
              f'{_fmt(m.paper_mac, "10.4f"):>10}  {m.n_passages:>8}', file=stdout)
    print(f'combined {result.n_passages} passage(s)', file=stdout)
    for w in result.warnings:
        print(f'combined: {w}', file=stdout)
    return result


def expand_bags(paths):
    """
    Return the bags named on the command line, a folder of bags expanded (sorted).

    A folder is a bag itself when it holds ``metadata.yaml`` or a ``.mcap`` / ``.db3`` file;
    otherwise its sub-folders that are bags are taken. A folder with neither is kept, so
    that reading it reports why it is not a bag.
    """
    def is_bag(d):
        return (d / 'metadata.yaml').is_file() or any(
            f.suffix in ('.mcap', '.db3') for f in d.iterdir() if f.is_file())

    out = []
    for p in map(Path, paths):
        if p.is_dir() and not is_bag(p):
            subs = sorted(d for d in p.iterdir() if d.is_dir() and is_bag(d))
            out += subs or [p]
        else:
            out.append(p)
    return out


def _with_method(config, method, scenario, path):
    changes = {'method': method}
    if config.vehicle_mass_kg <= 0 and scenario is not None:
        axle = scenario.vehicle.axles[0]
        changes.update(vehicle_mass_kg=float(axle.mass_kg),
                       vehicle_stiffness_n_m=float(axle.stiffness_n_m),
                       vehicle_damping_n_s_m=float(axle.damping_n_s_m))
    try:
        return _with(config, **changes)
    except EstimatorError as exc:
        msg = f'{path}: --method {method}: {exc}'
        raise ReplayError(msg) from None


def _with(config, **changes):
    import dataclasses
    return dataclasses.replace(config, **changes)


def format_table(rows):
    """Return the result table as text (one line per passage and mode)."""
    head = (f'{"passage":>7}  {"mode":>4}  {"frequency_hz":>12}  {"reference_hz":>12}  '
            f'{"MAC":>7}  {"paper_Eq39":>10}  bag')
    lines = [head, '-' * len(head)]
    for bag, index, mode, f_hz, ref_hz, mac, pmac, note in rows:
        if mode is None:
            lines.append(f'{index:>7}  {"-":>4}  {"-":>12}  {"-":>12}  {"-":>7}  {"-":>10}  '
                         f'{bag}  ({note})')
        else:
            lines.append(f'{index:>7}  {mode:>4}  {f_hz:>12.4f}  {_fmt(ref_hz, "12.4f"):>12}  '
                         f'{_fmt(mac, "7.4f"):>7}  {_fmt(pmac, "10.4f"):>10}  {bag}')
    return '\n'.join(lines)


def _write_json(path, doc):
    try:
        Path(path).write_text(json.dumps(doc, indent=2, allow_nan=False) + '\n')
    except (OSError, ValueError) as exc:
        msg = f'--json {path}: {getattr(exc, "strerror", None) or exc}'
        raise ReplayError(msg) from None


def _error_doc(reason, source, index=None):
    """Return the result document of a passage (or a run) that could not be estimated."""
    from .result import SCHEMA
    return {'schema': SCHEMA, 'passage': {'id': index, 'source': str(source)}, 'modes': [],
            'warnings': [], 'error': str(reason)}


def _write_outputs(args, results, rows=()):
    if args.json:
        docs = [r.to_dict() for r in results]
        # passages that could not be estimated are in the JSON too, with their reason
        docs += [_error_doc(note, bag, index) for bag, index, mode, *_, note in rows
                 if mode is None and note]
        _write_json(args.json, docs[0] if len(docs) == 1 else docs)
    if args.plots:
        from . import plots
        root = Path(args.plots)
        for k, result in enumerate(results):
            folder = root if len(results) == 1 else root / f'result_{k:03d}'
            try:
                folder.mkdir(parents=True, exist_ok=True)
                plots.plot_shapes(result, folder / 'shapes.png')
                plots.plot_spectrum(result, folder / 'spectrum.png')
            except OSError as exc:
                msg = f'--plots {folder}: {exc.strerror or exc}'
                raise ReplayError(msg) from None


def main(argv=None, *, stdout=None, stderr=None):
    """Entry point of ``replay``; returns the exit code."""
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    args = build_parser().parse_args(argv)
    try:
        if args.bridge_length is not None and not args.bridge_length > 0:
            msg = f'--bridge-length={args.bridge_length} must be > 0 (metres)'
            raise ReplayError(msg)
        config = _load_config(args)
        rows, results, notes, passages, reference = [], [], [], [], None
        for bag in expand_bags(args.bags):
            r, res, n, complete, ref = replay_bag(bag, args, config,
                                                  each=not args.combine)
            rows += r
            results += res
            notes += n
            passages += complete
            reference = ref if reference is None else reference
        if args.combine:
            for note in notes:
                print(note, file=stdout)
            combined = combine(passages, config, reference, stdout)
            if args.json:
                _write_json(args.json, combined.to_dict())
            return 0
        print(format_table(rows), file=stdout)
        for note in notes:
            print(note, file=stdout)
        _write_outputs(args, results, rows)
    except (DrivebyError, ValueError) as exc:
        # ValueError: a config error of a lower layer not typed as ours
        print(f'replay: error: {exc}', file=stderr)
        if args.json:
            try:
                _write_json(args.json, _error_doc(exc, ' '.join(args.bags)))
            except (EstimatorError, OSError):
                pass            # the one-line reason above is what counts
        return 2
    if not results:
        print('replay: error: no passage could be estimated (see the table)', file=stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
