"""
``sweep``: simulate, estimate and score a grid (or a Monte Carlo draw) of drives on Dask.

Each axis flag takes one or more values; the cases are every combination of them
(:func:`~driveby_studies.sweep.grid_cases`) or ``--monte-carlo N`` random draws
(:func:`~driveby_studies.sweep.monte_carlo_cases`). The drives run serially here, on a
local Dask cluster (``--workers N``) or on an existing one (``--scheduler ADDRESS``), and
give ``OUT/sweep.csv`` (one row per drive, the parameters as columns), ``OUT/summary.csv``
(per setting over the seeds), two plots and the summary table on stdout.

Exit codes: 0 when at least one drive was estimated, 1 when none was, 2 for a bad option
(one line on stderr).
"""
import argparse
from pathlib import Path
import sys

from driveby_common.errors import DrivebyError

from . import sweep
from . import sweep_report

#: flag -> (DriveCase field, value type)
AXES = {
    'scenario': ('scenario', str),
    'speed': ('speed_m_s', float),
    'road': ('road_class', str),
    'seeds': ('seed', None),
    'sensor': ('sensor', str),
    'damping': ('damping_ratio', float),
    'traffic': ('traffic_rate_hz', float),
    'vehicle_mass': ('vehicle_mass_kg', float),
    'vehicle_stiffness': ('vehicle_stiffness_n_m', float),
    'passes': ('passes', int),
}


def seed_list(text: str) -> list:
    """
    Return the seeds of ``'3'`` or of an inclusive range ``'0-9'``.

    Parameters
    ----------
    text : str
        One seed or ``FIRST-LAST``.

    Returns
    -------
    list of int

    Raises
    ------
    argparse.ArgumentTypeError
        Not an integer or a range with FIRST <= LAST.

    """
    first, _, last = text.partition('-')
    try:
        lo, hi = int(first), int(last or first)
    except ValueError:
        msg = f'seed {text!r} is not an integer or a range FIRST-LAST'
        raise argparse.ArgumentTypeError(msg) from None
    if hi < lo:
        msg = f'seed range {text!r} must have FIRST <= LAST'
        raise argparse.ArgumentTypeError(msg)
    return list(range(lo, hi + 1))


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``sweep``."""
    p = argparse.ArgumentParser(
        prog='sweep', description='Simulate, estimate and score a parameter grid of drives '
        '(scenario x speed x road x seed x sensor x damping x traffic x vehicle x passes).')
    p.add_argument('--scenario', nargs='+', help='named scenarios or YAML files '
                   '(default paper_8ms)')
    p.add_argument('--speed', nargs='+', type=float, metavar='M_S', help='speeds, m/s')
    p.add_argument('--road', nargs='+', metavar='CLASS',
                   help="ISO 8608 road classes A..H or 'none'")
    p.add_argument('--seeds', nargs='+', type=seed_list, metavar='SEED',
                   help='road / traffic / sensor noise seeds, or ranges FIRST-LAST (default 0)')
    p.add_argument('--sensor', nargs='+', metavar='SENSOR',
                   help="'default' (vehicle_sensor_node defaults), 'ideal' or YAML files")
    p.add_argument('--damping', nargs='+', type=float, metavar='RATIO',
                   help='bridge damping ratios (0 = undamped)')
    p.add_argument('--traffic', nargs='+', type=float, metavar='PER_S',
                   help='random traffic arrival rates per lane, 1/s (0 = off)')
    p.add_argument('--vehicle-mass', nargs='+', type=float, metavar='KG',
                   help="test vehicle's sprung mass, kg")
    p.add_argument('--vehicle-stiffness', nargs='+', type=float, metavar='N_M',
                   help="test vehicle's suspension stiffness, N/m")
    p.add_argument('--passes', nargs='+', type=int, metavar='N',
                   help='crossings per drive (more than one are combined; default 1)')
    p.add_argument('--modes', type=int, default=3, help='bridge modes (default 3)')
    p.add_argument('--monte-carlo', type=int, metavar='N',
                   help='draw N drives at random from the axes (numeric axes with two '
                   'values: uniform between them) instead of the full grid')
    p.add_argument('--mc-seed', type=int, default=0, help='seed of the Monte Carlo draws')
    p.add_argument('--out', default='sweep_out', metavar='DIR',
                   help='output folder (default sweep_out)')
    p.add_argument('--no-plots', action='store_true', help='write no plots')
    p.add_argument('--batch', type=int, default=None, metavar='N',
                   help='drives per Dask task (default: about 16 tasks per worker, at most '
                   '50 drives a task; more spread the scheduling cost)')
    where = p.add_mutually_exclusive_group()
    where.add_argument('--workers', type=int, metavar='N',
                       help='run on a local Dask cluster of N worker processes')
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='run on the Dask cluster at ADDRESS (tcp://host:8786)')
    return p


def cases_from_args(args: argparse.Namespace) -> list:
    """
    Return the drives the command line asks for.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed ``sweep`` options.

    Returns
    -------
    list of DriveCase

    Raises
    ------
    SweepError
        A value a case rejects.

    """
    axes = {}
    for flag, (field, _) in AXES.items():
        values = getattr(args, flag)
        if values is None:
            continue
        if flag == 'seeds':
            values = [s for chunk in values for s in chunk]
        axes[field] = values
    base = sweep.DriveCase(modes=args.modes)
    if args.monte_carlo is not None:
        return sweep.monte_carlo_cases(axes, args.monte_carlo, seed=args.mc_seed, base=base)
    return sweep.grid_cases(axes, base=base)


def main(argv=None, *, stdout=None, stderr=None) -> int:
    """Entry point of ``sweep``; returns the exit code."""
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    args = build_parser().parse_args(argv)
    try:
        if args.workers is not None and args.workers < 1:
            msg = f'--workers={args.workers} must be >= 1 (worker processes)'
            raise sweep.SweepError(msg)
        cases = cases_from_args(args)
        rows = sweep.run_sweep(cases, workers=args.workers, scheduler=args.scheduler,
                               batch=args.batch)
        out = Path(args.out)
        table = sweep_report.write_table(rows, out / 'sweep.csv')
        summary = sweep_report.summarise(rows)
        sweep_report.write_summary(summary, out / 'summary.csv')
        if not args.no_plots:
            sweep_report.plot_sweep(rows, out)
    except (DrivebyError, OSError) as exc:
        print(f'sweep: error: {exc}', file=stderr)
        return 2
    print(sweep_report.format_summary(summary), file=stdout)
    ok = sum(r['status'] == 'ok' for r in rows)
    print(f'{ok} of {len(rows)} drive(s) estimated; table {table}', file=stdout)
    for r in rows:
        if r['status'] == 'error':
            print(f'sweep: error: {r["reason"]}', file=stderr)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
