"""
Batch replay of a fleet of recorded drives: every bag estimated as one task, in order.

A bag is read with :func:`driveby_common.drive_bag.read_drive`; every crossing in it is
cut with :func:`~modeshape_estimator.passage.extract_passages` and estimated with
:func:`~modeshape_estimator.pipeline.estimate` (the node's core). The bags are mapped with
:func:`driveby_common.engine.map_cases`: serially here, or as Dask tasks on a local
cluster (``workers``) or an existing one (``scheduler``). A task's input is a bag path and
the (small) options; its output is a :class:`BagOutcome` (table rows, result objects,
notes). A bag that cannot be used, or a task that fails for any other reason, gives an
outcome with ``error`` set instead of stopping the batch, so the run reports it as an
error document beside the other results. Outcomes come back in the order of the bags,
so a parallel run gives the serial run's table and documents.

A two-axle test vehicle (the bag's scenario's ``vehicle:`` block, or ``vehicle`` of the
options: a YAML file holding one) whose accelerometers are all in the bag is estimated from
all of them with its model (:mod:`~modeshape_estimator.vehicles.from_record`); with a
topic missing, each passage gets the single-sensor estimate and a warning naming it.

For a many-passage combination (``each=False``) on a cluster the complete passages stay
where their bag was read: each outcome carries a
:class:`~modeshape_estimator.multipass.RemotePassage` per passage (the future of the
outcome held there, the passage's position in it and a small summary), and
``multipass.combine_passages`` runs its per-passage stages as tasks next to them, so
that only small partial results, never the samples, come back to the client.
"""
import dataclasses
from typing import Any, List, NamedTuple, Optional, Sequence, Tuple

from driveby_common import drive_bag
from driveby_common.engine import CaseError, map_cases
from driveby_common.errors import DrivebyError, MissingTopicError
import yaml

from .errors import EstimatorError
from .multipass_partials import RemotePassage, summarise

REFERENCES = ('scenario', 'simply_supported', 'none')


class ReplayError(EstimatorError):
    """A drive (or the options of its replay) cannot be used."""


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    """
    How each bag is replayed (the ``replay`` flags; attribute names as its options).

    Attributes
    ----------
    bridge_length : float or None
        Bridge length, m (None: the bag's scenario).
    reference : {'scenario', 'simply_supported', 'none'} or None
        Reference shapes for MAC (None: scenario if the bag has one, else simply supported).
    method : str or None
        Shape estimation method (None: the configuration's).
    imu_topic, odom_topic : str
        Topics of the drive.
    vehicle : str or None
        A YAML file with the test vehicle's ``vehicle:`` block (or the block itself), in
        place of the bag's scenario's (None: the scenario's, if any).

    """

    bridge_length: Optional[float] = None
    reference: Optional[str] = None
    method: Optional[str] = None
    imu_topic: str = drive_bag.IMU_TOPIC
    odom_topic: str = drive_bag.ODOM_TOPIC
    vehicle: Optional[str] = None

    @classmethod
    def from_args(cls, args: Any) -> 'ReplayOptions':
        """Return the options named like the fields of ``args`` (an argparse namespace)."""
        return cls(**{f.name: getattr(args, f.name, f.default) for f in dataclasses.fields(cls)})


class BagOutcome(NamedTuple):
    """
    What the replay of one bag gives.

    Attributes
    ----------
    path : str
        The bag.
    rows : tuple
        Table rows ``(bag, passage, mode, frequency_hz, reference_hz, mac, paper_mac,
        note)``; ``mode`` None for a passage that was not estimated (``note`` says why).
    results : tuple of EstimationResult
        One per estimated passage.
    notes : tuple of str
        Lines printed under the table.
    passages : tuple of Passage or of RemotePassage
        The complete passages (kept only when they are to be combined; on a cluster,
        handles of the passages its workers hold).
    reference : ReferenceModes or None
        Reference shapes used.
    error : str or None
        Why the bag could not be used at all (then the other fields are empty).

    """

    path: str
    rows: tuple = ()
    results: tuple = ()
    notes: tuple = ()
    passages: tuple = ()
    reference: Any = None
    error: Optional[str] = None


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


def _with_method(config, method, scenario, path):
    changes = {'method': method}
    if config.vehicle_mass_kg <= 0 and scenario is not None:
        axle = scenario.vehicle.axles[0]
        if not hasattr(axle, 'stiffness_n_m'):
            msg = (f'{path}: --method {method} needs a sprung-mass vehicle (give '
                   f'vehicle_mass_kg and vehicle_stiffness_n_m); the scenario\'s vehicle is '
                   f'{type(scenario.vehicle).__name__}')
            raise ReplayError(msg)
        changes.update(vehicle_mass_kg=float(axle.mass_kg),
                       vehicle_stiffness_n_m=float(axle.stiffness_n_m),
                       vehicle_damping_n_s_m=float(axle.damping_n_s_m))
    try:
        return dataclasses.replace(config, **changes)
    except EstimatorError as exc:
        msg = f'{path}: --method {method}: {exc}'
        raise ReplayError(msg) from None


def _bag_config(rec, path, args, config):
    """Scenario, bridge length, configuration and reference of one recorded drive."""
    scenario = _scenario(rec.scenario_yaml, path)
    if args.bridge_length is not None:
        length_m = float(args.bridge_length)
    elif scenario is not None:
        length_m = float(scenario.bridge.length_m)
    else:
        msg = f'{path}: no /bridge_sim/scenario in the bag; pass --bridge-length M'
        raise ReplayError(msg)
    if length_m != config.bridge_length_m:
        config = dataclasses.replace(config, bridge_length_m=length_m)
    if args.method is not None and args.method != config.method:
        config = _with_method(config, args.method, scenario, path)
    reference, ref_name = _reference(args.reference, scenario, length_m, config.modes, path)
    return scenario, length_m, config, reference, ref_name


def read_yaml(option: str, path: Any) -> Any:
    """
    Return the contents of the YAML file given with a command-line option.

    Parameters
    ----------
    option : str
        The option (``'--config'``), named in the messages.
    path : path-like
        The file.

    Returns
    -------
    object
        The parsed document (None for an empty file).

    Raises
    ------
    ReplayError
        If the file cannot be read or is not YAML.

    """
    from .vehicles.vehicle_file import read_yaml_file
    return read_yaml_file(f'{option} {path}', path, ReplayError)


def _vehicle_file(name):
    """Return the vehicle model of a ``--vehicle`` file (a ``vehicle:`` block or a scenario)."""
    from .vehicles.vehicle_file import load_vehicle
    return load_vehicle(name, what=f'--vehicle {name}', error_cls=ReplayError,
                        allow_scenario=False).vehicle


def _two_axle_setup(scenario, args):
    """Return (two-axle setup or None, note for a ``--vehicle`` that is not one)."""
    from .vehicles.from_record import two_axle_sensors
    name = getattr(args, 'vehicle', None)
    vehicle = (_vehicle_file(name) if name is not None else
               scenario.vehicle if scenario is not None else None)
    g = float(scenario.gravity_m_s2) if scenario is not None else 9.81
    setup = None if vehicle is None else two_axle_sensors(vehicle, gravity_m_s2=g)
    note = (f'--vehicle {name}: not a two-axle vehicle with named accelerometers; '
            f'single-sensor estimate' if name is not None and setup is None else None)
    return setup, note


def _estimator(rec, scenario, args, config, reference, chosen=None):
    """
    Return (passage -> EstimationResult function, note or None, two-axle setup).

    ``chosen`` (the main stream picked automatically, :func:`read_bag`) is added to every
    result's warnings.
    """
    from .pipeline import estimate
    setup, note = _two_axle_setup(scenario, args)
    if setup is None:
        run = (lambda p: estimate(p, config, reference))
    else:
        from .vehicles.from_record import passage_estimate

        run = (lambda p: passage_estimate(p, rec.imu_streams, setup, config, reference))
    if chosen is None:
        return run, note, setup

    def noted(p):
        result = run(p)
        return dataclasses.replace(result, warnings=(chosen,) + tuple(result.warnings))
    return noted, note, setup


def _to_combine(p, rec, setup, config, reference, notes, path):
    """
    Return what a many-passage combination takes of a complete passage.

    A two-axle vehicle's passage with every accelerometer becomes a
    :class:`~.vehicles.multipass.WheelPassage`; its loaded frequencies are picked in the
    road-cancelled contact signal near coarse ones: the reference's (e.g. the scenario's FE
    model) when it has them for every mode, else those of the one-passage start
    (:func:`~.vehicles.from_record.start_result`: found with no bands, the vehicle's modes
    kept out). Otherwise, or when that fails, the passage itself (with a note).
    """
    if setup is None:
        return p
    missing = setup.missing(rec.imu_streams)
    if missing:
        notes.append(f'{path}: passage {p.index}: without {", ".join(missing)}: '
                     f'single-sensor passage')
        return p
    from .vehicles.from_record import start_result, wheel_streams
    from .vehicles.multipass import recorded_passage
    try:
        ws = wheel_streams(p, rec.imu_streams, setup, imu_delay_s=config.passage.imu_delay_s,
                           max_gap_s=config.passage.max_gap_s)
        freqs = [None if reference is None else reference.frequency_hz(k)
                 for k in range(1, config.modes + 1)]
        if None in freqs:
            freqs = [m.frequency_hz for m in start_result(p, ws, setup, config, reference).modes]
        return recorded_passage(p, ws, setup, freqs)
    except EstimatorError as exc:
        notes.append(f'{path}: passage {p.index}: two-axle passage failed ({exc}): '
                     f'single-sensor passage')
        return p


def read_bag(path: Any, args: Any) -> Tuple[Any, Optional[str]]:
    """
    Read a bag's drive; without ``/vehicle/imu``, from a two-axle vehicle's body sensor.

    When the main Imu topic is the default one and the bag lacks it, but the vehicle (the
    bag's scenario, or ``--vehicle``) is a two-axle vehicle with named accelerometers whose
    ``/vehicle/NAME/imu`` topics are recorded, the passages are cut from its first body
    accelerometer in the vehicle's order, or its first recorded one without one on the
    body (the estimate reads every stream anyway).

    Parameters
    ----------
    path : path-like
        The bag.
    args : ReplayOptions or argparse.Namespace
        Replay options (``imu_topic``, ``odom_topic``, ``vehicle``).

    Returns
    -------
    (DriveRecord, str or None)
        The record and, when the main stream was chosen so, a note naming it.

    Raises
    ------
    DrivebyError
        As :func:`driveby_common.drive_bag.read_drive` (its ``MissingTopicError`` when no
        stream can be chosen).

    """
    try:
        return drive_bag.read_drive(path, imu_topic=args.imu_topic,
                                    odom_topic=args.odom_topic), None
    except MissingTopicError:
        if args.imu_topic != drive_bag.IMU_TOPIC:
            raise
        rec, topic, which = _main_topic(path, args)
        if topic is None:
            raise
    return rec.with_main_stream(topic), (
        f'no {drive_bag.IMU_TOPIC} in the bag: passages cut from {topic}, the first '
        f'{which} accelerometer of the two-axle vehicle')


def _main_topic(path, args):
    """
    Return the record read on some stream, the stream to cut on and what it is.

    The first recorded body accelerometer of the bag's two-axle vehicle; without one on
    the body, its first recorded accelerometer (as the live node, ``vehicles.live``);
    (record or None, None, '') when there is none.
    """
    streams = sorted(t.name for t in drive_bag.bag_topics(path)
                     if t.name.startswith('/vehicle/') and t.message_count > 0
                     and drive_bag.is_imu_stream_topic(t.name))
    if not streams:
        return None, None, ''
    rec = drive_bag.read_drive(path, imu_topic=streams[0], odom_topic=args.odom_topic)
    setup, _ = _two_axle_setup(_scenario(rec.scenario_yaml, path), args)
    recorded = [] if setup is None else [s for s in setup.sensors if s.topic in streams]
    body = [s for s in recorded if s.mount == 'body']
    if body:
        return rec, body[0].topic, 'body'
    return (rec, recorded[0].topic, 'recorded') if recorded else (rec, None, '')


def replay_bag(path: Any, args: Any, config: Any, *,
               each: bool = True) -> Tuple[list, list, list, list, Any]:
    """
    Read one bag and estimate every complete passage.

    Parameters
    ----------
    path : path-like
        The bag (directory, ``.mcap`` or ``.db3``).
    args : ReplayOptions or argparse.Namespace
        Replay options (fields of :class:`ReplayOptions`).
    config : EstimatorConfig
        Estimator parameters (its bridge length is replaced by the bag's).
    each : bool
        Estimate each passage (False: only cut them, for a many-passage combination).

    Returns
    -------
    tuple
        ``(rows, results, notes, complete passages, reference)`` as in :class:`BagOutcome`.

    Raises
    ------
    DrivebyError
        The bag cannot be read or its scenario / options cannot be used.

    """
    from .passage import extract_passages
    rec, chosen = read_bag(path, args)
    scenario, length_m, config, reference, ref_name = _bag_config(rec, path, args, config)
    estimate, note, setup = _estimator(rec, scenario, args, config, reference, chosen)
    passages = extract_passages(rec.imu_t_ns, rec.imu_f, rec.odom_t_ns, rec.odom_x_m,
                                rec.odom_v_m_s, bridge_length_m=length_m,
                                config=config.passage, source=str(path))
    notes = [f'{path}: {rec.imu_t_ns.size} Imu samples at {rec.imu_rate_hz:.6g} Hz, '
             f'{rec.odom_t_ns.size} odometry, bridge {length_m:g} m, reference: {ref_name}']
    notes += [f'{path}: {w}' for w in [*rec.warnings, *([note] if note else []),
                                       *([chosen] if chosen else [])]]
    rows, results, complete = [], [], []
    for p in passages:
        if not p.ok:
            rows.append((str(path), p.index, None, None, None, None, None,
                         f'{p.status}: {p.reason}'))
            continue
        if not each:
            complete.append(_to_combine(p, rec, setup, config, reference, notes, path))
            continue
        complete.append(p)
        try:
            result = estimate(p)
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


class BagTask(NamedTuple):
    """One task of a batch: the bag and how to replay it (small, sent to a worker)."""

    path: str
    options: ReplayOptions
    config: Any
    each: bool = True
    keep_spectra: bool = True


def replay_task(task: BagTask) -> BagOutcome:
    """
    Replay one bag; an unusable bag gives an outcome with ``error`` instead of raising.

    Parameters
    ----------
    task : BagTask
        The bag, options and estimator configuration.

    Returns
    -------
    BagOutcome

    """
    try:
        rows, results, notes, complete, reference = replay_bag(
            task.path, task.options, task.config, each=task.each)
    except (DrivebyError, ValueError) as exc:
        # ValueError: a config error of a lower layer not typed as ours
        return BagOutcome(str(task.path), error=str(exc))
    if not task.keep_spectra:
        # the spectrum (~0.2 MB a passage) is drawn by --plots only; the documents lack it
        results = [dataclasses.replace(r, spectrum=None) for r in results]
    return BagOutcome(str(task.path), tuple(rows), tuple(results), tuple(notes),
                      tuple(complete) if not task.each else (), reference)


def replay_fleet(bags: Sequence[Any], options: ReplayOptions, config: Any, *,
                 each: bool = True, client: Any = None, workers: Optional[int] = None,
                 scheduler: Optional[str] = None, progress: Any = True,
                 batch: Optional[int] = None, keep_spectra: bool = True) -> List[BagOutcome]:
    """
    Replay every bag (one task each), serially or on Dask; outcomes in the order of ``bags``.

    Parameters
    ----------
    bags : sequence of path-like
        The bags.
    options : ReplayOptions
        Replay options of every bag.
    config : EstimatorConfig
        Estimator parameters.
    each : bool
        Estimate each passage (False: keep the complete passages for a combination; with
        ``client``, as :class:`~.multipass.RemotePassage` handles of passages that stay on
        the workers while the client is open).
    client, workers, scheduler
        Where to run (:func:`driveby_common.engine.map_cases`); none: serially here.
        ``each=False`` on a cluster takes ``client`` only (the passages must outlive the
        call).
    progress : bool or file-like
        Progress bar over the bags.
    batch : int or None
        Bags per Dask task (a worker still reads and estimates one at a time; None:
        :func:`driveby_common.engine.auto_batch`). With ``each=False`` on a cluster every
        bag is a task of its own (its passages stay on the worker that read it).
    keep_spectra : bool
        Keep each result's amplitude spectrum (for plots; False sends the results back
        without it, a small fraction of their size; the result documents are the same).

    Returns
    -------
    list of BagOutcome
        A task that failed in an unexpected way (an exception of another kind, a worker
        lost for good) gives an outcome whose ``error`` names the exception.

    Raises
    ------
    EngineError
        Bad ``workers`` or an unreachable scheduler.
    ReplayError
        ``each=False`` with ``workers`` or ``scheduler`` (give an open ``client``).

    """
    tasks = [BagTask(str(b), options, config, each, keep_spectra) for b in bags]
    if not each and (workers is not None or scheduler is not None):
        msg = (f'each=False with workers={workers!r} / scheduler={scheduler!r}: the passages '
               f'stay on the workers while they are combined; give an open client= instead')
        raise ReplayError(msg)
    if not each and client is not None:
        return _cut_on_cluster(client, tasks, progress)
    done = map_cases(replay_task, tasks, client=client, workers=workers, scheduler=scheduler,
                     progress=progress, errors='capture', label='bags', batch=batch)
    return [_outcome(t, d) for t, d in zip(tasks, done)]


def _outcome(task, done):
    """Return the outcome of ``task`` from what its run gave (a :class:`CaseError`: failed)."""
    if isinstance(done, CaseError):
        return BagOutcome(task.path, error=f'{task.path}: {done.describe()}')
    return done


def _summary(p):
    """Summary of a cut passage, or of a two-axle one (its main stream's, kind marked)."""
    from .vehicles.multipass import WheelPassage
    if isinstance(p, WheelPassage):
        return summarise(p.passage)._replace(kind='two_axle')
    return summarise(p)


def _without_passages(outcome):
    """Return the outcome less its passages, and their summaries (runs on a worker)."""
    return outcome._replace(passages=()), tuple(_summary(p) for p in outcome.passages)


def _cut_on_cluster(client, tasks, progress):
    """
    Cut every bag in a task of its own; the outcomes come here, the passages stay there.

    The task that reads a bag keeps its outcome (passages included) on its worker; a
    second task there strips the passages and summarises them (what :func:`map_cases`
    gathers, with its progress bar and its failures captured). A passage's handle is the
    held outcome's future and its position in it.
    """
    held = client.map(replay_task, tasks, pure=False)
    done = map_cases(_without_passages, held, client=client, progress=progress,
                     errors='capture', label='bags', batch=1)
    out = []
    for task, outcome, d in zip(tasks, held, done):
        if isinstance(d, CaseError):
            out.append(_outcome(task, d))
            continue
        light, summaries = d
        out.append(light._replace(passages=tuple(
            RemotePassage(outcome, j, summary) for j, summary in enumerate(summaries))))
    return out
