"""
Many-passage study of the damped paper bridge under traffic, against one passage.

Simulated drives (``bridge_sim``) cut as an ideal sensor would record them, combined with
:func:`modeshape_estimator.multipass.combine_passages` for growing numbers of passages,
beside the single-passage paper method (``pipeline.estimate``) on every passage; the
summary table, the convergence plot and the JSON record that ``make reproduce`` writes.
Simulation and estimation meet here, not in the estimator's library.
"""
from dataclasses import dataclass
import json
import os
from pathlib import Path
from typing import Optional

import numpy as np

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.engine import map_cases
from modeshape_estimator.errors import EstimatorError, InsufficientDataError
from modeshape_estimator.multipass import combine_passages, MultiPassConfig
from modeshape_estimator.passage import extract_passages
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference

__all__ = ['StudyResult', 'passage_from_simulation', 'passages_from_simulations',
           'plot_convergence', 'reproduce_studies', 'study_damped_traffic']


def passage_from_simulation(sim, *, config=None):
    """
    Cut the passage of a ``bridge_sim`` run as an ideal sensor and odometer would record it.

    The IMU is the ideal specific force of the sensor's sprung mass at the simulation
    rate; the odometry is the true chainage and speed at the same stamps. Returns the one
    complete :class:`~modeshape_estimator.passage.Passage` (``extract_passages``).
    """
    t_ns = sim.t_ns
    sc = sim.scenario
    source = f'{sc.name}:seed={sc.seed}:pass={sim.pass_index}'
    found = [p for p in extract_passages(t_ns, sim.specific_force_m_s2, t_ns,
                                         sim.chainage_m[:, 0], sim.speed_m_s,
                                         bridge_length_m=sc.bridge.length_m, config=config,
                                         source=source) if p.ok]
    if len(found) != 1:
        msg = f'simulated run {source} gives {len(found)} complete passages, expected 1'
        raise InsufficientDataError(msg)
    return found[0]


def passages_from_simulations(scenario, n_passes, *, first_pass=0, config=None):
    """Simulate passes ``first_pass ..`` of ``scenario`` (independent draws) and cut them."""
    return [passage_from_simulation(simulate(scenario, pass_index=i), config=config)
            for i in range(first_pass, first_pass + int(n_passes))]


@dataclass(frozen=True)
class StudyResult:
    """
    Output of :func:`study_damped_traffic` (arrays over seeds, passages and modes).

    ``paper_mac_vs_n[s, m, n - 1]``: accuracy (paper Eq. 39) of the many-passage estimate
    of mode ``m + 1`` from the first ``n`` passages of seed ``seeds[s]``;
    ``single_paper_mac[s, m, p]``: the single-passage paper method (``pipeline.estimate``)
    on passage ``p`` (nan where it found no such mode); ``passes_to_target[s, m]``: the
    smallest N from which the estimate stays >= ``target`` (nan if never).
    """

    scenario: str
    seeds: tuple
    passes: int
    target: float
    paper_mac_vs_n: np.ndarray
    single_paper_mac: np.ndarray
    passes_to_target: np.ndarray
    bootstrap_paper_mac: np.ndarray
    magnitude_paper_mac: Optional[np.ndarray] = None

    def table(self):
        """Return the printed summary (median and worst over seeds) as text."""
        n_modes = self.paper_mac_vs_n.shape[1]
        lines = [f'{self.scenario}: {len(self.seeds)} seeds x {self.passes} passages; '
                 f'paper measure |a.b|/(|a||b|) against the FE modes at the 21 nodes',
                 'mode | many-passage N=%d: median  worst | N to >= %.2f: median  worst | '
                 'single passage: median  worst | |shape| only, N=%d: median' % (
                     self.passes, self.target, self.passes),
                 '       (single passage: median over seeds of the per-seed median; worst '
                 'passage of all)']
        for m in range(n_modes):
            final = self.paper_mac_vs_n[:, m, -1]
            need = self.passes_to_target[:, m]
            single = self.single_paper_mac[:, m, :]
            with np.errstate(all='ignore'):
                s_med = np.nanmedian(np.nanmedian(single, axis=1))
                s_worst = np.nanmin(single)
            need_med = np.nanmedian(need) if np.any(np.isfinite(need)) else float('nan')
            need_worst = np.max(need) if np.all(np.isfinite(need)) else float('nan')
            mag = (float(np.median(self.magnitude_paper_mac[:, m]))
                   if self.magnitude_paper_mac is not None else float('nan'))
            lines.append(f'  {m + 1}  |      {np.median(final):.4f}  {np.min(final):.4f}    |'
                         f'      {need_med:5.1f}  {need_worst:5.1f}      |'
                         f'      {s_med:.4f}  {s_worst:.4f}  |     {mag:.4f}')
        lines.append('N to target = nan: not reached within the passages (worst: some seed '
                     'did not reach it).')
        return '\n'.join(lines)

    def to_dict(self):
        """Return a JSON-safe mapping."""
        def clean(a):
            return [None if not np.isfinite(v) else float(v) for v in np.ravel(a)]
        return {'scenario': self.scenario, 'seeds': list(self.seeds), 'passes': self.passes,
                'target': self.target, 'shape_paper_mac_vs_n': list(self.paper_mac_vs_n.shape),
                'paper_mac_vs_n': clean(self.paper_mac_vs_n),
                'single_paper_mac': clean(self.single_paper_mac),
                'passes_to_target': clean(self.passes_to_target),
                'bootstrap_paper_mac': clean(self.bootstrap_paper_mac),
                'magnitude_paper_mac': (None if self.magnitude_paper_mac is None
                                        else clean(self.magnitude_paper_mac))}


def _passes_to_target(curve, target):
    above = np.asarray(curve) >= target
    if not above[-1]:
        return float('nan')
    bad = np.flatnonzero(~above)
    return float(bad[-1] + 2) if bad.size else 1.0


def plot_convergence(study, path):
    """
    Write a PNG of accuracy against the number of passages (one panel per mode).

    Median and worst over seeds of the many-passage estimate, each seed thin, and the
    single-passage paper method (median and worst passage) as horizontal lines.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    curves = study.paper_mac_vs_n
    n_modes = curves.shape[1]
    n = np.arange(1, curves.shape[2] + 1)
    fig, axes = plt.subplots(1, n_modes, figsize=(4.2 * n_modes, 3.6), squeeze=False)
    for m, ax in enumerate(axes[0]):
        for c in curves[:, m]:
            ax.plot(n, c, color='0.8', lw=0.7)
        ax.plot(n, np.median(curves[:, m], axis=0), 'C0', lw=2, label='many-passage, median')
        ax.plot(n, np.min(curves[:, m], axis=0), 'C0--', lw=1.2, label='many-passage, worst')
        single = study.single_paper_mac[:, m, :]
        if np.any(np.isfinite(single)):
            ax.axhline(np.nanmedian(single), color='C3', lw=1.5, label='single passage, median')
            ax.axhline(np.nanmin(single), color='C3', ls='--', lw=1, label='single, worst')
            ax.text(0.98, 0.04, f'single passage: median {np.nanmedian(single):.2f}, '
                    f'worst {np.nanmin(single):.2f}', transform=ax.transAxes, ha='right',
                    fontsize=7, color='C3')
        ax.axhline(study.target, color='k', ls=':', lw=1)
        ax.set_ylim(max(0.0, min(0.8, float(np.nanmin(curves[:, m, -1])) - 0.05)), 1.001)
        ax.set_xlabel('number of passages N')
        ax.set_title(f'mode {m + 1}')
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel('|a.b| / (|a||b|)  (paper Eq. 39)')
    axes[0][0].legend(fontsize=7, loc='lower right')
    fig.suptitle(f'{study.scenario}: accuracy against number of passages '
                 f'({len(study.seeds)} seeds)')
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _study_seed(args):
    """One seed of :func:`study_damped_traffic` (a process-pool task)."""
    scenario, seed, passes, cfg, single = args
    sc = load_scenario(scenario, seed=seed)
    ref = fe_reference(sc, cfg.modes)
    ps = passages_from_simulations(sc, passes)
    res = combine_passages(ps, cfg, ref)
    curves = np.full((cfg.modes, passes), np.nan)
    singles = np.full((cfg.modes, passes), np.nan)
    boot = np.full((cfg.modes, 3), np.nan)
    mags = np.full(cfg.modes, np.nan)
    for m in res.modes:
        curves[m.mode - 1] = m.paper_mac_vs_n
        boot[m.mode - 1] = m.bootstrap_paper_mac
        mags[m.mode - 1] = m.magnitude_paper_mac
    if single:
        ecfg = EstimatorConfig(bridge_length_m=sc.bridge.length_m, modes=cfg.modes)
        for j, p in enumerate(ps):
            try:
                one = estimate(p, ecfg, ref)
            except EstimatorError:
                continue
            for m in one.modes:
                if m.paper_mac is not None and m.mode <= cfg.modes:
                    singles[m.mode - 1, j] = m.paper_mac
    summary = '  '.join(f'mode {m.mode} {m.paper_mac:.4f}' for m in res.modes)
    return curves, singles, boot, mags, summary


def _report_seeds(seeds, outs, verbose):
    rows = []
    for seed, (c, s, b, g, summary) in zip(seeds, outs):
        if verbose:
            print(f'seed {seed}: N={c.shape[1]} {summary}', flush=True)
        rows.append((c, s, b, g))
    return rows


def study_damped_traffic(*, seeds=tuple(range(10)), passes=50, scenario='paper_damped_traffic',
                         config=None, target=0.99, single=True, out_dir=None, verbose=True,
                         jobs=None, client=None):
    """
    Many passages over the damped paper bridge under traffic, against one passage.

    For each seed: ``passes`` simulated passages with independent traffic
    (``pass_index`` 0..passes-1, ideal sensor and odometer), combined with
    :func:`combine_passages` (accuracy against the FE modes at the 21 nodes as a function of
    N), and the single-passage paper method (``pipeline.estimate``) on every passage.
    Prints :meth:`StudyResult.table`; with ``out_dir`` writes ``multipass_convergence.png``
    and ``multipass_study.json`` there. Seeds run as Dask tasks on a local cluster of
    ``jobs`` processes (default: one per core; ``driveby_common.engine.map_cases``), or on
    ``client`` (a Dask client) when given. Returns the :class:`StudyResult`.
    """
    seeds = tuple(int(s) for s in seeds)
    if config is None:
        # frequencies searched within +/-12 % of the FE model's (model-guided picking)
        ref0 = fe_reference(load_scenario(scenario), 3)
        bands = [v for f in ref0.frequencies_hz for v in (0.88 * f, 1.12 * f)]
        config = MultiPassConfig(bootstrap=100, search_bands_hz=tuple(bands))
    cfg = config
    curves = np.full((len(seeds), cfg.modes, passes), np.nan)
    singles = np.full((len(seeds), cfg.modes, passes), np.nan)
    boot = np.full((len(seeds), cfg.modes, 3), np.nan)
    mags = np.full((len(seeds), cfg.modes), np.nan)
    workers = max(1, min(len(seeds), os.cpu_count() or 1, int(jobs or os.cpu_count() or 1)))
    args = [(scenario, seed, int(passes), cfg, bool(single)) for seed in seeds]
    # one Dask task per seed on a local cluster of ``workers`` processes (serial for one)
    local = workers if workers > 1 and client is None else None
    outs = map_cases(_study_seed, args, client=client, workers=local, progress=False,
                     label='seeds')
    rows = _report_seeds(seeds, outs, verbose)
    for i, (c, s, b, g) in enumerate(rows):
        curves[i], singles[i], boot[i], mags[i] = c, s, b, g
    need = np.array([[_passes_to_target(curves[i, m], target) if np.all(np.isfinite(
        curves[i, m])) else np.nan for m in range(cfg.modes)] for i in range(len(seeds))])
    study = StudyResult(scenario, seeds, int(passes), float(target), curves, singles, need,
                        boot, mags)
    if verbose:
        print(study.table(), flush=True)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        plot_convergence(study, out / 'multipass_convergence.png')
        (out / 'multipass_study.json').write_text(json.dumps(study.to_dict()))
    return study


def reproduce_studies(out, *, client=None):
    """
    ``make reproduce`` hook: the damped-traffic study (10 seeds x 50 passages).

    Writes ``multipass_convergence.png`` and ``multipass_study.json`` into ``out`` and
    prints the table (many passages beside the single-passage paper method). The seeds
    run on ``client`` (a Dask client) when given, else here, one after the other.
    """
    print('\n== Damped bridge under traffic: many passages vs one ==', flush=True)
    return study_damped_traffic(seeds=tuple(range(10)), passes=50, out_dir=out,
                                client=client, jobs=1 if client is None else None)
