"""
The "real vehicles" table of ``make reproduce``: per target case, the paper's method vs ours.

A :class:`CaseResult` holds one case's paper-MACs (the paper's Eq. 39 against the FE modes,
modes 1-3) over its drives for the paper's method and for ours, our frequency errors, and
the case's :class:`Target` (the issue's): lower bounds of the median and the worst MAC per
mode and of the largest frequency error, or the largest change of each mode's MAC against a
reference drive (the same drive without joints, or with ideal sensors), where a mode beyond
it may pass by being flagged as not trusted. :func:`target_met` decides from the MACs;
:func:`format_vehicles_table` prints one line per case. Pure: no simulation here
(:mod:`.vehicles_reproduce` runs the cases).
"""
from typing import NamedTuple, Optional, Sequence

import numpy as np

__all__ = ['CaseResult', 'format_vehicles_table', 'LEGEND', 'Target', 'target_met']

#: What the table's columns mean (printed under it)
LEGEND = (
    "paper: the paper's method (band-pass + Hilbert envelope; two-axle vehicles: the body "
    'sensor above the front axle; paper vehicle: transient cutting off); ours: two-axle '
    "'model_auto' (model fit, frequencies found automatically) / paper vehicle: the "
    'default pipeline (transients cut); combined: '
    "ours over the groups, the paper's method on each of their passages alone",
    'MAC per mode 1 / 2 / 3: median(worst) over n drives (one value for n = 1); '
    'n/a: not identified; ?: ours flagged not trusted',
    'f %: largest |frequency error| of ours over modes and drives against the FE one '
    '(two-axle: the unloaded frequency; paper vehicle: the identified one)',
    'target d: |MAC - MAC of the reference drive| per mode (no joints / ideal sensors)')


class Target(NamedTuple):
    """A case's target on our MACs (None: no such bound)."""

    median: Optional[tuple] = None      # lower bounds of the median MAC per mode
    worst: Optional[tuple] = None       # lower bounds of the worst MAC per mode
    freq_pct: Optional[float] = None    # bound on the largest |frequency error|, %
    same_as: Optional[float] = None     # bound on |MAC - reference drive's MAC| per mode
    or_flagged: bool = False            # a mode beyond ``same_as`` passes when not trusted

    def text(self) -> str:
        """Short description, e.g. ``'worst>=.95/.9/.8, f<1%'``."""
        def bounds(b):
            return '/'.join(f'{v:g}'.lstrip('0') for v in b)
        parts = []
        if self.median is not None:
            parts.append(f'med>={bounds(self.median)}')
        if self.worst is not None:
            uniform = self.median is None and len(set(self.worst)) == 1
            parts.append(f'min>={bounds(self.worst[:1])}' if uniform else
                         f'worst>={bounds(self.worst)}')
        if self.same_as is not None:
            parts.append(f'd<={self.same_as:g}'.replace('0.', '.')
                         + (' or flagged' if self.or_flagged else ''))
        if self.freq_pct is not None:
            parts.append(f'f<{self.freq_pct:g}%')
        return ', '.join(parts) if parts else '-'


class CaseResult(NamedTuple):
    """One case of the table: MACs (drives, modes) of the paper's method and of ours."""

    case: str
    ours: str                               # our method's name
    paper: np.ndarray                       # (n, modes) paper-MAC, NaN: not identified
    mine: np.ndarray                        # (n, modes) ours
    freq_err: np.ndarray                    # (n, modes) relative frequency errors, NaN
    target: Target = Target()
    reference: Optional[np.ndarray] = None  # (n, modes) ours on the reference drive
    trusted: Optional[np.ndarray] = None    # (n, modes) ours trusted (None: all)


def _filled(macs):
    """Return the MACs with a mode not identified counted as 0."""
    m = np.asarray(macs, dtype=np.float64)
    return np.where(np.isfinite(m), m, 0.0)


def target_met(result: CaseResult) -> Optional[bool]:
    """
    Return whether ``result`` meets its target (None: the case has none).

    A mode not identified counts as MAC 0; with ``or_flagged``, a mode beyond ``same_as`` of
    the reference drive passes when it is not trusted (a mode not identified passes too:
    the estimator says so). A frequency error not known fails a frequency bound.
    """
    t = result.target
    if t == Target():
        return None
    mine = _filled(result.mine)
    ok = True
    if t.median is not None:
        ok &= bool(np.all(np.median(mine, axis=0) >= np.asarray(t.median)))
    if t.worst is not None:
        ok &= bool(np.all(np.min(mine, axis=0) >= np.asarray(t.worst)))
    if t.freq_pct is not None:
        err = np.asarray(result.freq_err, dtype=np.float64)
        ok &= bool(np.all(np.isfinite(err)) and np.all(100.0 * np.abs(err) < t.freq_pct))
    if t.same_as is not None:
        off = ~(np.abs(mine - _filled(result.reference)) <= t.same_as)
        if t.or_flagged:
            trusted = (np.ones(mine.shape, bool) if result.trusted is None
                       else np.asarray(result.trusted, bool))
            off &= trusted & np.isfinite(np.asarray(result.mine, dtype=np.float64))
        ok &= not bool(np.any(off))
    return ok


def _cells(macs, trusted=None):
    """'median(worst)' per mode (one value for one drive), '?' where not trusted."""
    m = np.asarray(macs, dtype=np.float64)
    out = []
    for k in range(m.shape[1]):
        col = m[:, k]
        if not np.any(np.isfinite(col)):
            cell = 'n/a'
        elif col.size == 1:
            cell = f'{col[0]:.4f}'
        else:
            f = _filled(col)
            cell = f'{np.median(f):.4f}({np.min(f):.4f})'
        if trusted is not None and not np.all(np.asarray(trusted)[:, k]):
            cell += '?'
        out.append(cell)
    return ' / '.join(out)


def _freq(err):
    """Largest |frequency error| in %, or 'n/a'."""
    e = np.asarray(err, dtype=np.float64)
    return f'{100.0 * np.max(np.abs(e[np.isfinite(e)])):.2f}' if np.any(np.isfinite(e)) \
        else 'n/a'


def table_row(result: CaseResult) -> dict:
    """Return the printed cells of one case (keys: the table's header)."""
    met = target_met(result)
    return {'case': result.case, 'n': str(np.asarray(result.mine).shape[0]),
            'paper 1 / 2 / 3': _cells(result.paper),
            'ours': result.ours, 'ours 1 / 2 / 3': _cells(result.mine, result.trusted),
            'f %': _freq(result.freq_err), 'target': result.target.text(),
            'met': '-' if met is None else ('yes' if met else 'NO')}


def format_vehicles_table(results: Sequence[CaseResult], *, legend: bool = True) -> str:
    """Plain-text table, one line per case (and the :data:`LEGEND` under it)."""
    rows = [table_row(r) for r in results]
    if not rows:
        return ''
    head = list(rows[0])
    width = [max(len(h), *(len(r[h]) for r in rows)) for h in head]
    left = {'case', 'ours', 'target'}

    def line(cells):
        return '  '.join(c.ljust(w) if h in left else c.rjust(w)
                         for h, c, w in zip(head, cells, width)).rstrip()
    lines = [line(head)] + [line([r[h] for h in head]) for r in rows]
    if legend:
        lines += [''] + [f'  {text}' for text in LEGEND]
    return '\n'.join(lines)
