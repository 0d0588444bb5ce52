"""
Parameter sweeps over simulated drives: grid or Monte Carlo cases, each one Dask task.

A :class:`DriveCase` names one drive by its parameters (scenario, speed, road class and
seed, sensor, bridge damping, traffic, vehicle, number of passes). :func:`run_case`
simulates it with the sensor models (``bridge_sim.simulate_cli.simulate_drive``, the same
path as the ``simulate`` command), cuts the passages, estimates them (one pass:
``pipeline.estimate``; several: the many-passage ``multipass.combine_passages``) and
scores the result against the FE modes of the scenario: one flat row of parameters and
figures. :func:`run_sweep` maps :func:`run_case` over the cases with
:func:`driveby_common.engine.map_cases`, serially or on Dask; a case is a handful of
numbers and a row a few dozen, so a worker holds one drive at a time. A drive that cannot
be estimated is a row with its status and reason, not a stopped sweep.
"""
import dataclasses
import itertools
import time
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from driveby_common.engine import CaseError, map_cases
from driveby_common.errors import DrivebyError

#: Sensor names a case accepts besides a YAML file: the ``vehicle_sensor_node`` defaults
#: (noisy accelerometer and odometry) and ideal sensors.
SENSORS = ('default', 'ideal')
#: Figures of each mode in a row (``f1_hz``, ``mac1``, ...).
MODE_FIGURES = ('f{k}_hz', 'f{k}_ref_hz', 'f{k}_error_pct', 'mac{k}', 'paper_mac{k}')
#: Result columns of every row after the case's parameters.
STATUS_COLUMNS = ('status', 'reason', 'n_passages', 'task_s')


class SweepError(DrivebyError):
    """A sweep cannot be set up: a bad axis value or option."""


@dataclasses.dataclass(frozen=True)
class DriveCase:
    """
    One simulated drive of a sweep (None: the scenario's own value).

    Attributes
    ----------
    scenario : str
        Named scenario or YAML file (``bridge_sim.scenario.load_scenario``).
    speed_m_s : float or None
        Vehicle speed, m/s.
    road_class : str or None
        ISO 8608 road class ``'A'`` .. ``'H'`` or ``'none'``.
    seed : int
        Seed of the road, traffic and ambient draws and of the sensor noise.
    sensor : str
        ``'default'``, ``'ideal'`` or a sensor YAML file (``simulate --sensor``).
    damping_ratio : float or None
        Bridge damping ratio (Rayleigh, both fitted modes); 0 = undamped.
    traffic_rate_hz : float or None
        Arrival rate of the random traffic stream per lane, 1/s; 0 = off.
    vehicle_mass_kg, vehicle_stiffness_n_m : float or None
        Sprung mass and suspension stiffness of the test vehicle's first axle.
    passes : int
        Crossings of the drive (independent draws); more than one are combined.
    modes : int
        Bridge modes to identify and score.

    """

    scenario: str = 'paper_8ms'
    speed_m_s: Optional[float] = None
    road_class: Optional[str] = None
    seed: int = 0
    sensor: str = 'default'
    damping_ratio: Optional[float] = None
    traffic_rate_hz: Optional[float] = None
    vehicle_mass_kg: Optional[float] = None
    vehicle_stiffness_n_m: Optional[float] = None
    passes: int = 1
    modes: int = 3

    def __post_init__(self):
        """Check the values that the simulator would only reject late."""
        if isinstance(self.passes, bool) or not isinstance(self.passes, int) or \
                not 1 <= self.passes <= 10000:
            msg = f'passes={self.passes!r} must be an integer in [1, 10000]'
            raise SweepError(msg)
        if isinstance(self.modes, bool) or not isinstance(self.modes, int) or \
                not 1 <= self.modes <= 20:
            msg = f'modes={self.modes!r} must be an integer in [1, 20]'
            raise SweepError(msg)
        for name in ('speed_m_s', 'vehicle_mass_kg', 'vehicle_stiffness_n_m'):
            value = getattr(self, name)
            if value is not None and not value > 0:
                msg = f'{name}={value!r} must be > 0'
                raise SweepError(msg)

    def scenario_overrides(self) -> Dict[str, Any]:
        """Return the ``load_scenario`` overrides of this case (its non-None values)."""
        out = {'seed': int(self.seed), 'redraw_per_pass': self.passes > 1}
        for key, name in (('speed_m_s', 'speed_m_s'), ('roughness', 'road_class'),
                          ('damping_ratio', 'damping_ratio'),
                          ('traffic_stream', 'traffic_rate_hz')):
            if getattr(self, name) is not None:
                out[key] = getattr(self, name)
        return out


PARAMETERS = tuple(f.name for f in dataclasses.fields(DriveCase))


def grid_cases(axes: Dict[str, Sequence[Any]], *, base: Optional[DriveCase] = None
               ) -> List[DriveCase]:
    """
    Return every combination of the axis values (the last axis varies fastest).

    Parameters
    ----------
    axes : dict
        ``DriveCase`` field name -> the values it takes (order as given).
    base : DriveCase, optional
        Values of the fields that are not axes (default ``DriveCase()``).

    Returns
    -------
    list of DriveCase

    Raises
    ------
    SweepError
        An unknown axis, an empty axis or a value a case rejects.

    """
    base = DriveCase() if base is None else base
    _check_axes(axes)
    names = list(axes)
    return [dataclasses.replace(base, **dict(zip(names, values)))
            for values in itertools.product(*(tuple(axes[n]) for n in names))]


def monte_carlo_cases(axes: Dict[str, Sequence[Any]], n: int, *, seed: int = 0,
                      base: Optional[DriveCase] = None) -> List[DriveCase]:
    """
    Return ``n`` cases drawn at random from the axes (reproducible for one ``seed``).

    A numeric axis with two or more values is drawn uniformly between its smallest and
    largest value (``speed_m_s``, ``damping_ratio``, ``traffic_rate_hz``, vehicle); the
    ``seed`` axis, ``passes`` and the names are drawn from the values listed. Without a
    ``seed`` axis each case gets its own road and noise seed.

    Parameters
    ----------
    axes : dict
        ``DriveCase`` field name -> the values (or range ends) it takes.
    n : int
        Number of drives (>= 1).
    seed : int
        Seed of the draws.
    base : DriveCase, optional
        Values of the fields that are not axes.

    Returns
    -------
    list of DriveCase

    Raises
    ------
    SweepError
        ``n`` < 1, an unknown or empty axis.

    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        msg = f'monte carlo n={n!r} must be an integer >= 1'
        raise SweepError(msg)
    base = DriveCase() if base is None else base
    _check_axes(axes)
    rng = np.random.default_rng(seed)
    continuous = ('speed_m_s', 'damping_ratio', 'traffic_rate_hz', 'vehicle_mass_kg',
                  'vehicle_stiffness_n_m')
    out = []
    for i in range(n):
        values = {}
        for name, options in axes.items():
            options = tuple(options)
            if name in continuous and len(options) > 1 and None not in options:
                values[name] = float(rng.uniform(min(options), max(options)))
            else:
                values[name] = options[int(rng.integers(len(options)))]
        values.setdefault('seed', int(rng.integers(2 ** 31)))
        out.append(dataclasses.replace(base, **values))
    return out


def _check_axes(axes):
    for name, values in axes.items():
        if name not in PARAMETERS:
            msg = f'unknown sweep axis {name!r}; allowed: {", ".join(PARAMETERS)}'
            raise SweepError(msg)
        if len(tuple(values)) == 0:
            msg = f'sweep axis {name!r} has no values'
            raise SweepError(msg)


def _scenario(case):
    from bridge_sim.scenario import load_scenario
    sc = load_scenario(case.scenario, **case.scenario_overrides())
    if case.vehicle_mass_kg is None and case.vehicle_stiffness_n_m is None:
        return sc
    vehicle = sc.vehicle.to_dict()
    axle = dict(vehicle['axles'][0])
    if case.vehicle_mass_kg is not None:
        axle['mass_kg'] = float(case.vehicle_mass_kg)
    if case.vehicle_stiffness_n_m is not None:
        axle['stiffness_n_m'] = float(case.vehicle_stiffness_n_m)
    vehicle['axles'] = [axle] + list(vehicle['axles'][1:])
    return load_scenario(sc, vehicle=vehicle)


def _sensor(case):
    from bridge_sim import simulate_cli
    return simulate_cli.load_sensor(None if case.sensor == 'default' else case.sensor,
                                    seed=int(case.seed))


def estimate_drive(case: DriveCase) -> Tuple[Any, Any, int]:
    """
    Simulate the drive of ``case`` and estimate its modes.

    Parameters
    ----------
    case : DriveCase
        The drive.

    Returns
    -------
    tuple
        ``(modes, reference, n_passages)``: the estimated modes (``mode``,
        ``frequency_hz``, ``mac``, ``paper_mac``), the FE reference of the scenario and the
        number of complete passages used.

    Raises
    ------
    DrivebyError
        The scenario or sensor does not load, or the drive cannot be estimated.

    """
    from bridge_sim import simulate_cli
    from modeshape_estimator.errors import InsufficientDataError
    from modeshape_estimator.multipass import combine_passages, MultiPassConfig
    from modeshape_estimator.passage import extract_passages
    from modeshape_estimator.pipeline import estimate, EstimatorConfig
    from modeshape_estimator.reference import fe_reference
    scenario = _scenario(case)
    drive = simulate_cli.simulate_drive(scenario, _sensor(case), passes=case.passes)
    length_m = float(scenario.bridge.length_m)
    config = EstimatorConfig(bridge_length_m=length_m, modes=case.modes)
    cut = extract_passages(drive.imu_t_ns, drive.imu_f_m_s2, drive.odom_t_ns, drive.odom_x_m,
                           drive.odom_v_m_s, bridge_length_m=length_m, config=config.passage,
                           source=f'sweep:{case.scenario}:seed={case.seed}')
    passages = [p for p in cut if p.ok]
    if not passages:
        msg = 'no complete passage in the simulated drive'
        raise InsufficientDataError(msg)
    reference = fe_reference(scenario, case.modes)
    if case.passes == 1:
        modes = estimate(passages[0], config, reference).modes
    else:
        mp = MultiPassConfig(modes=case.modes, grid_points=config.grid_points)
        modes = combine_passages(passages, mp, reference).modes
    return modes, reference, len(passages)


def _blank_row(case, status, reason):
    row = {name: getattr(case, name) for name in PARAMETERS}
    row.update(status=status, reason=reason, n_passages=0, task_s=None)
    for k in range(1, case.modes + 1):
        row.update({f.format(k=k): None for f in MODE_FIGURES})
    return row


def run_case(case: DriveCase) -> Dict[str, Any]:
    """
    Simulate, estimate and score one drive: a row of parameters and figures.

    Parameters
    ----------
    case : DriveCase
        The drive.

    Returns
    -------
    dict
        The case's fields, ``status`` (``'ok'`` or ``'failed'``), ``reason`` (why not
        estimated), ``n_passages``, ``task_s`` (wall time of the task, s) and per mode k
        ``f{k}_hz``, ``f{k}_ref_hz`` (FE), ``f{k}_error_pct`` (100 (f - f_ref) / f_ref),
        ``mac{k}`` and ``paper_mac{k}`` (None where a mode was not found).

    """
    started = time.perf_counter()
    try:
        modes, reference, n_passages = estimate_drive(case)
    except (DrivebyError, ValueError) as exc:
        row = _blank_row(case, 'failed', str(exc))
        row['task_s'] = time.perf_counter() - started
        return row
    row = _blank_row(case, 'ok', '')
    row['n_passages'] = n_passages
    for m in modes:
        if m.mode > case.modes:
            continue
        f_ref = reference.frequency_hz(m.mode)
        row[f'f{m.mode}_hz'] = float(m.frequency_hz)
        row[f'f{m.mode}_ref_hz'] = f_ref
        row[f'f{m.mode}_error_pct'] = (100.0 * (m.frequency_hz - f_ref) / f_ref
                                       if f_ref else None)
        row[f'mac{m.mode}'] = m.mac
        row[f'paper_mac{m.mode}'] = m.paper_mac
    row['task_s'] = time.perf_counter() - started
    return row


def run_sweep(cases: Sequence[DriveCase], *, client: Any = None,
              workers: Optional[int] = None, scheduler: Optional[str] = None,
              progress: Any = True, batch: Optional[int] = None) -> List[Dict[str, Any]]:
    """
    Run every case (``batch`` per task, serially or on Dask); rows in the order of ``cases``.

    Parameters
    ----------
    cases : sequence of DriveCase
        The drives.
    client, workers, scheduler
        Where to run (:func:`driveby_common.engine.map_cases`); none: serially here.
    progress : bool or file-like
        Progress bar over the drives.
    batch : int or None
        Drives per Dask task (spreads the scheduler's cost over several short drives;
        None: :func:`driveby_common.engine.auto_batch`).

    Returns
    -------
    list of dict
        :func:`run_case` rows; a task that failed unexpectedly (a worker lost for good)
        gives a row with status ``'error'`` and the exception in ``reason``.

    """
    cases = list(cases)
    done = map_cases(run_case, cases, client=client, workers=workers, scheduler=scheduler,
                     progress=progress, errors='capture', label='drives', batch=batch)
    return [_blank_row(c, 'error', d.describe()) if isinstance(d, CaseError) else d
            for c, d in zip(cases, done)]


def columns(rows: Sequence[Dict[str, Any]]) -> Iterator[str]:
    """Yield the table's columns: parameters, status, then the figures of each mode."""
    yield from PARAMETERS
    yield from STATUS_COLUMNS
    n_modes = max((int(r['modes']) for r in rows), default=0)
    for k in range(1, n_modes + 1):
        for f in MODE_FIGURES:
            yield f.format(k=k)
