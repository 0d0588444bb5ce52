"""
Figures of the studies: the paper's method against ours, and the paper's figure helpers.

:func:`comparison_figure` plots ``1 - paper-MAC`` per mode and case (log scale; lower is
better); :func:`new_figure`, :func:`save_figure` and :func:`shape_figure` draw the
counterparts of the paper's Figs. 5-12 for ``make reproduce``. Matplotlib's object API
(no pyplot state), so figures can be made from any thread.
"""
from pathlib import Path
from typing import Sequence

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from modeshape_estimator.reference import simply_supported
import numpy as np

__all__ = ['comparison_figure', 'new_figure', 'save_figure', 'shape_figure']


_CASE_LABEL = {'speed_m_s': '{:g} m/s', 'speed_variation': '+/-{:.0%}',
               'noise_ug_rthz': '{:g} ug/rtHz'}


def comparison_figure(rows: Sequence[dict], group: Sequence[str], title: str) -> Figure:
    """
    Figure "paper's method vs ours": ``1 - paper-MAC`` (log scale; lower is better) per mode.

    One panel per mode; x: the cases (``group`` keys, or the methods when there is no
    group); one line per method through the medians, the worst case dashed.
    """
    modes = sorted({r['mode'] for r in rows})
    methods = list(dict.fromkeys(r['method'] for r in rows))
    cases = list(dict.fromkeys(tuple(r[k] for k in group) for r in rows)) if group else [()]
    fig = Figure(figsize=(max(6.0, 1.1 * len(cases) + 3.0), 2.4 * len(modes) + 0.8))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(modes), 1, squeeze=False)[:, 0]
    floor = 1e-6

    def err(v):
        return max(1.0 - v, floor)
    for ax, mode in zip(axes, modes):
        for j, m in enumerate(methods):
            sel = {tuple(r[k] for k in group): r for r in rows
                   if r['mode'] == mode and r['method'] == m}
            style = dict(color='k', lw=2.0) if m == 'paper' else dict(color=f'C{j}', lw=1.2)
            if group:
                xs = [i for i, c in enumerate(cases) if c in sel]
                med = [err(sel[cases[i]]['median']) for i in xs]
                worst = [err(sel[cases[i]]['worst']) for i in xs]
                ax.semilogy(xs, med, 'o-', ms=3.5, label=m, **style)
                if any(sel[cases[i]]['n'] > 1 for i in xs):
                    ax.semilogy(xs, worst, 'v--', ms=3.0, alpha=0.6, **style)
            else:
                r = sel.get(())
                if r is not None:
                    ax.bar(j, err(r['median']), color=style['color'], label=m)
                    ax.plot([j], [err(r['worst'])], 'v', color='k', ms=5)
        if group:
            ax.set_xticks(range(len(cases)))
            ax.set_xticklabels(['\n'.join(_CASE_LABEL.get(k, k + ' {:g}').format(c)
                                          for k, c in zip(group, cs)) for cs in cases],
                               fontsize=7)
        else:
            ax.set_xticks(range(len(methods)))
            ax.set_xticklabels(methods, fontsize=7)
            ax.set_yscale('log')
        ax.set_ylim(floor / 2, 2.0)
        ax.axhline(1e-3, color='0.6', lw=0.6, ls=':')
        ax.set_ylabel(f'mode {mode}: 1 - MAC')
        ax.legend(fontsize=6, ncol=3, loc='best')
    axes[0].set_title(f"{title}\npaper's method (black) vs ours; dashed / v: worst case",
                      fontsize=9)
    fig.tight_layout()
    return fig


def new_figure(rows: int, cols: int = 1, *, width: float = 7.0,
               height_per_row: float = 2.2) -> tuple:
    """Return (figure, axes array (rows, cols)) with an Agg canvas."""
    fig = Figure(figsize=(width, height_per_row * rows + 0.6))
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, squeeze=False)


def save_figure(fig: Figure, out: Path, name: str) -> None:
    """Write ``fig`` as ``out / name`` (PNG, 110 dpi) and say so."""
    fig.tight_layout()
    path = out / name
    fig.savefig(path, dpi=110)
    print(f'  wrote {path}')


def shape_figure(out: Path, name: str, title: str, cases: Sequence[tuple]) -> None:
    """
    Write the estimated shapes of ``cases`` beside the simply supported theory (3 modes).

    ``cases`` holds (label, case) pairs; a case has ``scenario`` and ``result``
    (``EstimationResult`` or None).
    """
    fig, ax = new_figure(3)
    length = cases[0][1].scenario.bridge.length_m
    xf = np.linspace(0, length, 301)
    theory = simply_supported(length, 3, xf)
    for k in range(3):
        ax[k, 0].plot(xf, theory[k] / np.max(np.abs(theory[k])), 'k-', lw=1.4,
                      label='theory sin(n pi x/L)')
        for j, (label, c) in enumerate(cases):
            if c.result is None or len(c.result.modes) <= k:
                continue
            m = c.result.modes[k]
            ax[k, 0].plot(m.positions_m, m.shape, 'o--', ms=3.5, lw=0.8, color=f'C{j}',
                          label=f'{label}: Eq. 39 = {m.paper_mac:.5f}')
        ax[k, 0].set_ylabel(f'mode {k + 1} (-)')
        ax[k, 0].axhline(0, color='0.7', lw=0.6)
        ax[k, 0].legend(fontsize=7, loc='best')
    ax[-1, 0].set_xlabel('chainage x (m)')
    fig.suptitle(title, fontsize=10)
    save_figure(fig, out, name)
