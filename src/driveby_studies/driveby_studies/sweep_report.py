"""
Outputs of a sweep: the table (CSV, parameters as columns), summary statistics, plots.

The table has one row per drive (:func:`driveby_studies.sweep.run_case`). The summary
groups the drives by every parameter except the seed (the repeats of one setting) and
gives, per mode, the share of drives estimated, the mean and standard deviation of the
frequency error against the FE reference and the mean and worst MAC. The plots show the
paper's MAC (Eq. 39) against speed, one line per setting, and the distribution of the
frequency errors.
"""
import csv
import math
from pathlib import Path
from typing import Any, Dict, List, Sequence

import numpy as np

from .sweep import columns, PARAMETERS

#: Parameters that do not define a setting of the summary (repeats differ only by them).
REPEAT_KEYS = ('seed',)


def write_table(rows: Sequence[Dict[str, Any]], path: Any) -> Path:
    """
    Write the rows as CSV (header: parameters, status, then the figures of each mode).

    Parameters
    ----------
    rows : sequence of dict
        Sweep rows.
    path : path-like
        The CSV file (its folder is created).

    Returns
    -------
    pathlib.Path

    """
    return _write_csv(rows, list(columns(rows)), path)


def _write_csv(rows, names, path):
    """Write ``rows`` (dicts) under the header ``names``; None as an empty cell."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open('w', newline='') as f:
        writer = csv.DictWriter(f, fieldnames=names, extrasaction='ignore')
        writer.writeheader()
        for row in rows:
            writer.writerow({k: '' if row.get(k) is None else row[k] for k in names})
    return path


def _setting(row):
    return tuple((k, row[k]) for k in PARAMETERS if k not in REPEAT_KEYS)


def _finite(values):
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def summarise(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """
    Return one summary row per setting (all parameters but the seed), in first-seen order.

    Parameters
    ----------
    rows : sequence of dict
        Sweep rows.

    Returns
    -------
    list of dict
        The setting's parameters, ``drives``, ``estimated`` (status ok) and per mode k
        ``f{k}_error_pct_mean``, ``f{k}_error_pct_std``, ``mac{k}_mean``, ``mac{k}_min``,
        ``paper_mac{k}_mean`` (None without an estimate).

    """
    groups: Dict[tuple, list] = {}
    for row in rows:
        groups.setdefault(_setting(row), []).append(row)
    out = []
    for key, members in groups.items():
        s = dict(key)
        s.update(drives=len(members), estimated=sum(r['status'] == 'ok' for r in members))
        for k in range(1, int(s['modes']) + 1):
            err = _finite(r.get(f'f{k}_error_pct') for r in members)
            macs = _finite(r.get(f'mac{k}') for r in members)
            pmacs = _finite(r.get(f'paper_mac{k}') for r in members)
            s[f'f{k}_error_pct_mean'] = float(np.mean(err)) if err else None
            s[f'f{k}_error_pct_std'] = float(np.std(err)) if err else None
            s[f'mac{k}_mean'] = float(np.mean(macs)) if macs else None
            s[f'mac{k}_min'] = float(np.min(macs)) if macs else None
            s[f'paper_mac{k}_mean'] = float(np.mean(pmacs)) if pmacs else None
        out.append(s)
    return out


def write_summary(summary: Sequence[Dict[str, Any]], path: Any) -> Path:
    """Write the summary rows as CSV (columns of the first row with the most modes)."""
    names = list(max(summary, key=len)) if summary else list(PARAMETERS)
    return _write_csv(summary, names, path)


def format_summary(summary: Sequence[Dict[str, Any]]) -> str:
    """Return the summary as a short text table (varying parameters, drives, MAC, error)."""
    varying = [k for k in PARAMETERS if k not in REPEAT_KEYS
               and len({s[k] for s in summary}) > 1]
    n_modes = max((int(s['modes']) for s in summary), default=0)
    head = [*varying, 'drives', 'ok'] + [f'{h}{k}' for k in range(1, n_modes + 1)
                                         for h in ('err%', 'MAC')]
    lines = ['  '.join(f'{h:>10}' for h in head)]
    for s in summary:
        cells = [str(s[k]) for k in varying] + [str(s['drives']), str(s['estimated'])]
        for k in range(1, n_modes + 1):
            for name in (f'f{k}_error_pct_mean', f'mac{k}_mean'):
                v = s.get(name)
                cells.append('-' if v is None else f'{v:.4f}')
        lines.append('  '.join(f'{c:>10}' for c in cells))
    return '\n'.join(lines)


def plot_sweep(rows: Sequence[Dict[str, Any]], folder: Any) -> List[Path]:
    """
    Write ``paper_mac_vs_speed.png`` and ``frequency_error.png`` into ``folder``.

    Parameters
    ----------
    rows : sequence of dict
        Sweep rows.
    folder : path-like
        Output folder (created).

    Returns
    -------
    list of pathlib.Path

    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    n_modes = max((int(r['modes']) for r in rows), default=1)
    varying = [k for k in PARAMETERS if k not in REPEAT_KEYS + ('speed_m_s',)
               and len({r[k] for r in rows}) > 1]
    fig, axes = plt.subplots(1, n_modes, figsize=(4 * n_modes, 3.5), squeeze=False)
    lines: Dict[tuple, list] = {}
    for r in rows:
        lines.setdefault(tuple(r[k] for k in varying), []).append(r)
    for k, ax in enumerate(axes[0], start=1):
        for key, members in lines.items():
            speeds = sorted({r['speed_m_s'] for r in members if r['speed_m_s'] is not None})
            means = [np.mean(_finite(r.get(f'paper_mac{k}') for r in members
                                     if r['speed_m_s'] == v) or [np.nan]) for v in speeds]
            label = ', '.join(f'{n}={v}' for n, v in zip(varying, key)) or 'all'
            ax.plot(speeds, means, 'o-', label=label)
        ax.set_xlabel('speed (m/s)')
        ax.set_ylabel(f'paper MAC (Eq. 39), mode {k}')
        ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize='small')
    fig.tight_layout()
    shapes = folder / 'paper_mac_vs_speed.png'
    fig.savefig(shapes, dpi=100)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for k in range(1, n_modes + 1):
        err = _finite(r.get(f'f{k}_error_pct') for r in rows)
        if err:
            ax.hist(err, bins=30, alpha=0.6, label=f'mode {k}')
    ax.set_xlabel('frequency error against FE (%)')
    ax.set_ylabel('drives')
    ax.legend(fontsize='small')
    fig.tight_layout()
    errors = folder / 'frequency_error.png'
    fig.savefig(errors, dpi=100)
    plt.close(fig)
    return [shapes, errors]
