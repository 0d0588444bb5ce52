"""
``replay``: run the estimator on a recorded drive (rosbag2, MCAP or sqlite3) and print a table.

The bag is read with :func:`driveby_common.drive_bag.read_drive` (vectorised decode); every
crossing of the bridge in it is cut with
:func:`~modeshape_estimator.passage.extract_passages` and estimated with
:func:`~modeshape_estimator.pipeline.estimate` - the same core the live node runs. The
bridge length and the reference modes come from the ``/bridge_sim/scenario`` message a
simulated drive carries, unless flags say otherwise; a field recording needs
``--bridge-length``. A two-axle vehicle (the scenario's or ``--vehicle FILE.yaml``) whose
accelerometers are all recorded is estimated from all of them with its model
(:mod:`~modeshape_estimator.vehicles.from_record`); the main ``--imu-topic`` (one of them)
gives the passage cut; without it and without ``/vehicle/imu`` in the bag, the vehicle's
first recorded body accelerometer does (:func:`~modeshape_estimator.fleet.read_bag`, said in
every result's warnings).

Many bags (a fleet folder, a glob) are replayed by :mod:`modeshape_estimator.fleet`, one
task per bag: serially, on a local Dask cluster (``--workers N``) or on an existing one
(``--scheduler ADDRESS``), with the same table and documents either way. A bag that cannot
be used is reported (one line on stderr, an error document in ``--json``) and the others
go on. ``--combine`` on a cluster leaves each bag's passages on the worker that read it and
combines them from per-passage partial results (``multipass.combine_passages``): the same
output as the serial combination, without the samples coming back to this process. For a
two-axle vehicle whose every accelerometer is in the bags, ``--combine`` fits one bridge
model to all its passages (:func:`~.vehicles.multipass.combine_two_axle`, the same partial
sums on a cluster); its passages without one of the streams are left out, with a warning.

Exit codes: 0 when at least one passage was estimated, 1 when the bags hold no passage that
could be estimated, 2 for a bad option or when no passage was estimated and a bag could not
be used (one line on stderr per such bag).
"""
import argparse
import dataclasses
import glob
import json
from pathlib import Path
import sys

from driveby_common import drive_bag
from driveby_common.engine import dask_client
from driveby_common.errors import DrivebyError

from .errors import EstimatorError
from .fleet import (read_yaml, REFERENCES, replay_bag, replay_fleet, ReplayError,
                    ReplayOptions)
from .pipeline import METHOD_CHOICES

__all__ = ['build_parser', 'combine', 'expand_bags', 'format_table', 'main', 'replay_bag',
           'ReplayError']


def build_parser():
    """Return the argument parser of ``replay``."""
    parser = argparse.ArgumentParser(
        prog='replay',
        description='Estimate bridge frequencies and mode shapes from recorded drives '
        '(rosbag2 bags with sensor_msgs/Imu and nav_msgs/Odometry).')
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='bag directory, .mcap or .db3 file, a folder of bags, or a '
                        "quoted glob of them ('fleet/*')")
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
    parser.add_argument('--vehicle', metavar='FILE.yaml',
                        help="the test vehicle (a scenario's vehicle: block, or a scenario); "
                        "default: the bag's scenario's. A two_axle vehicle whose "
                        'accelerometers are all in the bag is estimated from all of them '
                        'with its model (loaded and unloaded frequencies)')
    parser.add_argument('--combine', action='store_true',
                        help='combine all complete passages of all bags into one many-passage '
                        'estimate (multipass.combine_passages: a damped bridge kept vibrating '
                        'by traffic; a two-axle vehicle with every accelerometer: one bridge '
                        'model fitted to all its passages, vehicles.multipass) instead of '
                        'estimating each passage alone')
    parser.add_argument('--json', metavar='FILE',
                        help='write the result document(s) (one passage: the '
                        'modeshape_estimator/result/v1 object; several: a list of them)')
    parser.add_argument('--plots', metavar='DIR',
                        help='write shapes.png and spectrum.png per passage into DIR')
    parser.add_argument('--imu-topic', default=drive_bag.IMU_TOPIC,
                        help=f'sensor_msgs/Imu topic (default {drive_bag.IMU_TOPIC}; without '
                        f'it, a two-axle vehicle\'s first body accelerometer, or its first '
                        f'one without one on the body)')
    parser.add_argument('--odom-topic', default=drive_bag.ODOM_TOPIC,
                        help=f'nav_msgs/Odometry topic (default {drive_bag.ODOM_TOPIC})')
    where = parser.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, metavar='N',
                       help='estimate the bags in parallel on a local Dask cluster of N '
                       'worker processes (default: one after the other in this process)')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='estimate the bags on the Dask cluster at ADDRESS '
                       '(tcp://host:8786)')
    parser.add_argument('--batch', type=int, default=None, metavar='N',
                        help='bags per Dask task (default: about 16 tasks per worker, at '
                        'most 50 bags a task; batching spreads the scheduling cost over '
                        'short passages; with --combine every bag is a task, its passages '
                        'stay on its worker)')
    return parser


def _load_config(args):
    from .pipeline import EstimatorConfig
    data = {}
    if args.config:
        path = Path(args.config)
        data = read_yaml('--config', path) or {}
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


def _fmt(value, spec):
    return '-' if value is None else format(value, spec)


def combine(passages, config, reference, stdout):
    """
    Many-passage estimate of ``passages``; print its table and return the result.

    ``passages`` are ``Passage`` objects or, from a cluster, ``RemotePassage`` handles of
    passages its workers hold (the stages then run there).
    """
    from .multipass import combine_passages, MultiPassConfig
    if not passages:
        msg = 'no complete passage to combine'
        raise ReplayError(msg)
    lengths = sorted({p.bridge_length_m for p in passages})
    if len(lengths) > 1:
        msg = f'--combine needs one bridge; the bags give lengths {lengths} m'
        raise ReplayError(msg)
    two = [p for p in passages if _kind(p) == 'two_axle']
    if two:
        return _combine_two_axle(two, len(passages) - len(two), config, reference, stdout)
    mp_config = MultiPassConfig(modes=config.modes, grid_points=config.grid_points)
    result = combine_passages(passages, mp_config, reference)
    _print_table(stdout, f'{"mode":>4}  {"frequency_hz":>12}  {"MAC":>7}  {"paper_Eq39":>10}  '
                 f'{"passages":>8}',
                 [f'{m.mode:>4}  {m.frequency_hz:>12.4f}  {_fmt(m.mac, "7.4f"):>7}  '
                  f'{_fmt(m.paper_mac, "10.4f"):>10}  {m.n_passages:>8}' for m in result.modes])
    print(f'combined {result.n_passages} passage(s)', file=stdout)
    for w in result.warnings:
        print(f'combined: {w}', file=stdout)
    return result


def _print_table(stdout, head, lines):
    """Print a header, a rule and the lines."""
    print(head, file=stdout)
    print('-' * len(head), file=stdout)
    for line in lines:
        print(line, file=stdout)


def _kind(p):
    """``'two_axle'`` for a two-axle vehicle's passage (here or on a worker), else 'single'."""
    summary = getattr(p, 'summary', None)
    if summary is not None:
        return summary.kind
    from .vehicles.multipass import WheelPassage
    return 'two_axle' if isinstance(p, WheelPassage) else 'single'


def _combine_two_axle(passages, skipped, config, reference, stdout):
    """``--combine`` of a two-axle vehicle's passages: one model fitted to all of them."""
    import numpy as np
    from .vehicles.multipass import combine_two_axle
    length = passages[0].bridge_length_m
    result = combine_two_axle(passages, reference=reference,
                              positions_m=np.linspace(0.0, length, config.grid_points))
    if skipped:
        result = dataclasses.replace(result, warnings=result.warnings + (
            f'{skipped} passage(s) without every accelerometer of the two-axle vehicle '
            f'left out',))
    _print_table(stdout, f'{"mode":>4}  {"unloaded_hz":>12}  {"loaded_hz":>10}  {"MAC":>7}  '
                 f'{"paper_Eq39":>10}  {"passages":>8}',
                 [f'{m.mode:>4}  {m.frequency_hz:>12.4f}  {m.loaded_frequency_hz:>10.4f}  '
                  f'{_fmt(m.mac, "7.4f"):>7}  {_fmt(m.paper_mac, "10.4f"):>10}  '
                  f'{m.n_passages:>8}' for m in result.modes])
    print(f'combined {result.n_passages} two-axle passage(s) ({result.mirrored} in reverse): '
          f'one bridge model fitted to all (vehicles.multipass)', file=stdout)
    for w in result.warnings:
        print(f'combined: {w}', file=stdout)
    return result


def expand_bags(paths):
    """
    Return the bags named on the command line, folders and globs expanded (sorted).

    A folder is a bag itself when it holds ``metadata.yaml`` or a ``.mcap`` / ``.db3`` file;
    otherwise its sub-folders that are bags are taken. A folder with neither is kept, so
    that reading it reports why it is not a bag. A name that does not exist but holds
    ``*``, ``?`` or ``[`` is a glob (for shells that leave it, and for cluster paths);
    one that matches nothing is kept, so that reading it reports it.
    """
    def is_bag(d):
        return (d / 'metadata.yaml').is_file() or any(
            f.suffix in ('.mcap', '.db3') for f in d.iterdir() if f.is_file())

    out = []
    for p in _globbed(paths):
        if p.is_dir() and not is_bag(p):
            subs = sorted(d for d in p.iterdir() if d.is_dir() and is_bag(d))
            out += subs or [p]
        else:
            out.append(p)
    return out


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


def _globbed(paths):
    for text in map(str, paths):
        matches = (sorted(glob.glob(text)) if not Path(text).exists()
                   and any(c in text for c in '*?[') else [])
        yield from map(Path, matches or [text])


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


def _write_outputs(args, results, rows=(), failed=()):
    if args.json:
        docs = [r.to_dict() for r in results]
        # passages that could not be estimated are in the JSON too, with their reason
        docs += [_error_doc(note, bag, index) for bag, index, mode, *_, note in rows
                 if mode is None and note]
        docs += [_error_doc(o.error, o.path) for o in failed]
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


def _check_args(args):
    if args.bridge_length is not None and not args.bridge_length > 0:
        msg = f'--bridge-length={args.bridge_length} must be > 0 (metres)'
        raise ReplayError(msg)
    if args.vehicle is not None and not Path(args.vehicle).is_file():
        msg = f'--vehicle {args.vehicle}: no such file (give a YAML file with a vehicle: block)'
        raise ReplayError(msg)
    if args.workers is not None and args.workers < 1:
        msg = f'--workers={args.workers} must be >= 1 (worker processes)'
        raise ReplayError(msg)


def _replay_all(args, config, stderr, *, client=None):
    """Replay every bag (serially, on Dask, on ``client``); failed bags reported on ``stderr``."""
    where = (dict(client=client) if client is not None else
             dict(workers=args.workers, scheduler=args.scheduler))
    outcomes = replay_fleet(expand_bags(args.bags), ReplayOptions.from_args(args), config,
                            each=not args.combine, batch=args.batch,
                            keep_spectra=bool(args.plots), **where)
    rows, results, notes, passages, reference, failed = [], [], [], [], None, []
    for o in outcomes:
        if o.error is not None:
            print(f'replay: error: {o.error}', file=stderr)
            failed.append(o)
            notes.append(f'not replayed: {o.error}')
            continue
        rows += o.rows
        results += o.results
        notes += o.notes
        passages += o.passages
        reference = o.reference if reference is None else reference
    return rows, results, notes, passages, reference, failed


def _combine_all(args, config, stdout, stderr):
    """``--combine``: cut every bag (on a cluster the passages stay there) and combine."""
    with dask_client(workers=args.workers, scheduler=args.scheduler) as client:
        _, _, notes, passages, reference, failed = _replay_all(args, config, stderr,
                                                               client=client)
        for note in notes:
            print(note, file=stdout)
        if failed and not passages:
            return 2
        combined = combine(passages, config, reference, stdout)
    if args.json:
        _write_json(args.json, combined.to_dict())
    return 0


def main(argv=None, *, stdout=None, stderr=None):
    """Entry point of ``replay``; returns the exit code."""
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    args = build_parser().parse_args(argv)
    try:
        _check_args(args)
        config = _load_config(args)
        if args.combine:
            return _combine_all(args, config, stdout, stderr)
        rows, results, notes, _, _, failed = _replay_all(args, config, stderr)
        print(format_table(rows), file=stdout)
        for note in notes:
            print(note, file=stdout)
        _write_outputs(args, results, rows, failed)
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
        if failed:
            return 2
        print('replay: error: no passage could be estimated (see the table)', file=stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
