"""
Plain-text tables of the studies' rows: all rows, and the paper's method against ours.

A study row is a dict of case keys (method, speed, ...) with ``mode``, ``median``,
``worst`` (paper-MAC over the drives) and ``n`` (drives); :func:`format_table` prints rows,
:func:`compare_table` the paper's median and worst beside the best of the other methods.
"""
from typing import Optional, Sequence

__all__ = ['compare_table', 'format_table']


def format_table(rows: Sequence[dict], keys: Optional[Sequence[str]] = None) -> str:
    """Plain-text table of study rows (one line per row; MAC to 4 decimals)."""
    if not rows:
        return ''
    keys = keys or [k for k in rows[0] if k not in ('median', 'worst', 'n')]
    head = keys + ['median', 'worst', 'n']
    cells = [[(f'{r[k]:.4f}' if k in ('median', 'worst') else
               (f'{r[k]:g}' if isinstance(r[k], float) else str(r[k]))) for k in head]
             for r in rows]
    width = [max(len(h), *(len(c[i]) for c in cells)) for i, h in enumerate(head)]
    lines = ['  '.join(h.rjust(w) for h, w in zip(head, width))]
    lines += ['  '.join(c.rjust(w) for c, w in zip(row, width)) for row in cells]
    return '\n'.join(lines)


def _best_ours(rows, ours):
    """Row of the best of ``ours`` (by median, then worst) among ``rows``, or None."""
    cand = [r for r in rows if r['method'] in ours]
    return max(cand, key=lambda r: (r['median'], r['worst'])) if cand else None


def compare_table(rows: Sequence[dict], group: Sequence[str], ours: Sequence[str]) -> str:
    """
    Summary table of the paper's method vs the best of ``ours``.

    Per case (``group`` keys) and mode: the paper's median and worst beside the best of
    ``ours`` (its name, median, worst).
    """
    cases = {}
    for r in rows:
        cases.setdefault(tuple(r[k] for k in group) + (r['mode'],), []).append(r)
    out = []
    for case, rs in cases.items():
        paper = next((r for r in rs if r['method'] == 'paper'), None)
        best = _best_ours(rs, ours)
        if paper is None or best is None:
            continue
        row = dict(zip(list(group) + ['mode'], case))
        row.update(paper_median=paper['median'], paper_worst=paper['worst'],
                   ours=best['method'], median=best['median'], worst=best['worst'],
                   n=best['n'])
        out.append(row)
    if not out:
        return ''
    keys = [k for k in out[0] if k not in ('median', 'worst', 'n')]
    for r in out:
        r['paper_median'] = f"{r['paper_median']:.4f}"
        r['paper_worst'] = f"{r['paper_worst']:.4f}"
    return format_table(out, keys)
