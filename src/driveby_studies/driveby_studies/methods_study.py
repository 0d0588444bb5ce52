"""
Studies of the shape methods on simulated drives (``make reproduce``, beyond the paper).

The paper's bridge and vehicle, FE reference, paper's Eq. 39 (paper-MAC); "paper" is the
pipeline's default (:func:`modeshape_estimator.pipeline.paper_pipeline`). Three studies:
smooth road per speed and speed variation (:func:`study_smooth`), ISO class A roughness
with two sprung masses over several roads (:func:`study_roughness`), and bridge damping
with speed variation and accelerometer noise (:func:`study_accuracy_table`);
:func:`reproduce_studies` prints and writes their tables and figures.

Which method works when (measured by these studies): on a smooth road with an ideal sensor
the paper gives 0.99998+ at 2-8 m/s, ``contact_ls`` >= 0.9999 also without margins (where
the paper's band-pass drops to 0.9956 / 0.9998 / 0.9996 at 8 m/s); with margins of 0.3 s
(16 m/s, 5 m run-in) the baseline takes mode 1 for the vehicle frequency (0.008). On a
rough road one sensor does not separate the road from the bridge (the baseline's automatic
peak picking fails on all 10 roads; with search bands 0.19 / 0.18 / 0.94 median); two
sprung masses with ``residual_fm`` reach median 1.0000 / 0.9999 / 1.0000. With bridge
damping 2 %, modes 2-3 are not resolved by any method here (< 0.81).
"""
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any, Optional, Sequence

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.engine import map_cases
from modeshape_estimator.errors import EstimatorError
from modeshape_estimator.pipeline import estimate_shapes, paper_pipeline
from modeshape_estimator.reference import paper_mac
from modeshape_estimator.shapes import as_vehicle, get as get_method
from modeshape_estimator.shapes.fusion import fuse_shapes
from modeshape_estimator.shapes.residual import recommend_spacing
import numpy as np

from .drives import fe_modes, noisy_accel, simulated_passage
from .figures import comparison_figure
from .tables import compare_table, format_table

__all__ = ['OURS', 'reproduce_studies', 'study_accuracy_table', 'study_roughness',
           'study_smooth']


def _summary(rows, key, macs):
    m = np.array(macs)
    for i in range(m.shape[1]):
        rows.append(dict(key, mode=i + 1, median=float(np.median(m[:, i])),
                         worst=float(np.min(m[:, i])), n=int(m.shape[0])))


def study_accuracy_table(*, speeds_m_s: Sequence[float] = (2.0, 4.0, 8.0, 16.0),
                         noise_ug_rthz: Sequence[float] = (1.0, 10.0, 100.0),
                         damping_ratio: float = 0.02, speed_variation: float = 0.2,
                         methods: Sequence[str] = ('paper', 'contact_ls', 'contact_fm'),
                         seeds: Sequence[int] = (0, 1, 2), scenario: str = 'paper_2ms',
                         n_modes: int = 3, grid_points: int = 21, band_factor: float = 1.0,
                         margin_s: float = 1.0, client: Any = None) -> list:
    """
    Paper-MAC per mode for each method, speed and accelerometer noise density.

    Each drive is simulated once per speed (``bridge_sim``; bridge damping
    ``damping_ratio``, speed varying sinusoidally by ``+/- speed_variation`` over the run,
    smooth road), then seen through ``vehicle_sensor``'s accelerometer with white noise of
    each density (one draw per seed). Coarse frequencies are those of the FE model (each
    method refines them); ``band_factor`` is passed to ``estimate_shapes`` (default 1,
    the setting for noisy sensors). The run starts and ends ``max(5 m, margin_s v)`` off
    the bridge (see :func:`study_smooth`). Each speed is one task of
    :func:`driveby_common.engine.map_cases` (on ``client``, a Dask client; None: here).
    Returns rows (dicts) with ``method, speed_m_s, noise_ug_rthz, mode, median, worst, n``;
    :func:`format_table` prints them.
    """
    one_speed = partial(_accuracy_speed, scenario=scenario, damping_ratio=damping_ratio,
                        speed_variation=speed_variation, margin_s=float(margin_s),
                        n_modes=n_modes, grid_points=grid_points, noises=tuple(noise_ug_rthz),
                        seeds=tuple(seeds), methods=tuple(methods), band_factor=band_factor)
    speeds = [float(v) for v in speeds_m_s]
    rows = []
    for v, per_noise in zip(speeds, map_cases(one_speed, speeds, client=client,
                                              progress=False, label='speeds')):
        for nd, macs in zip(noise_ug_rthz, per_noise):
            for m in methods:
                _summary(rows, dict(method=m, speed_m_s=float(v), noise_ug_rthz=float(nd)),
                         macs[m])
    return rows


def _accuracy_speed(v, *, scenario, damping_ratio, speed_variation, margin_s, n_modes,
                    grid_points, noises, seeds, methods, band_factor):
    """One speed of :func:`study_accuracy_table`: per noise density, {method: MAC rows}."""
    off = max(5.0, margin_s * v)
    sc = load_scenario(scenario, speed_m_s=v, damping_ratio=damping_ratio,
                       speed_variation=speed_variation, approach_m=off, exit_m=off)
    sim = simulate(sc)
    pos = np.linspace(0.0, sc.bridge.length_m, grid_points)
    freqs, ref = fe_modes(sc, n_modes, pos)
    veh = sc.vehicle.axles[0]
    out = []
    for nd in noises:
        macs = {m: [] for m in methods}
        for seed in seeds:
            p = simulated_passage(sim, accel_m_s2=noisy_accel(sim, nd, seed))
            for m in methods:
                try:
                    est = estimate_shapes(m, p, veh, freqs, pos, band_factor=band_factor)
                    macs[m].append([paper_mac(est.shapes[i], ref[i]) for i in range(n_modes)])
                except EstimatorError:
                    macs[m].append([0.0] * n_modes)
        out.append(macs)
    return out


def study_roughness(*, seeds: Sequence[int] = range(10), speed_m_s: float = 2.0,
                    road_class: str = 'A', spacing_m: Optional[float] = None,
                    methods: Sequence[str] = ('paper', 'contact_ls', 'fusion', 'residual_ls',
                                              'residual_fm'),
                    fusion_speeds_m_s: Sequence[float] = (2.0, 2.5, 3.0),
                    scenario: str = 'paper_rough_a', n_modes: int = 3,
                    grid_points: int = 21, client: Any = None) -> list:
    """
    Paper-MAC per mode on rough roads (one road per seed), ideal sensor.

    The test vehicle is two equal sprung masses ``spacing_m`` apart (default
    ``recommend_spacing`` for the FE frequencies); single-sensor methods use the first.
    ``fusion`` fuses ``contact_ls`` shapes of passages at ``fusion_speeds_m_s`` over the same
    road. ``paper`` is the pipeline's (``pipeline.paper_pipeline``: automatic peak picking,
    search bands around the FE frequencies where it fails); the others start from the FE
    frequencies. Each road is one task of :func:`driveby_common.engine.map_cases` (on
    ``client``; None: here). Returns rows with ``method, spacing_m, peaks, mode, median,
    worst, n`` (``peaks``: 'auto k/n' = automatic picking worked on k of n roads, or
    'given').
    """
    base = load_scenario(scenario, roughness=road_class)
    length = base.bridge.length_m
    pos = np.linspace(0.0, length, grid_points)
    freqs, ref = fe_modes(base, n_modes, pos)
    if spacing_m is None:
        spacing_m, _ = recommend_spacing(freqs, speed_m_s, min_m=0.5, max_m=4.0)
    axle = base.vehicle.axles[0]
    ax = axle.to_dict() if hasattr(axle, 'to_dict') else dict(as_vehicle(axle)._asdict())
    two = {'axles': [ax, ax], 'offsets_m': [0.0, float(spacing_m)]}
    one_road = partial(_rough_road, base=base, speed_m_s=float(speed_m_s), two=two,
                       methods=tuple(methods), fusion_speeds_m_s=tuple(fusion_speeds_m_s),
                       freqs=freqs, pos=pos, ref=ref, n_modes=n_modes)
    done = map_cases(one_road, [int(seed) for seed in seeds], client=client, progress=False,
                     label='roads')
    macs = {m: [one[m] for one, _ in done] for m in methods}
    auto = sum(picked for _, picked in done)
    rows = []
    n = len(macs[methods[0]])
    for m in methods:
        picking = f'auto {auto}/{n}' if m == 'paper' else 'given'
        _summary(rows, dict(method=m, spacing_m=float(spacing_m), peaks=picking), macs[m])
    return rows


def _rough_road(seed, *, base, speed_m_s, two, methods, fusion_speeds_m_s, freqs, pos, ref,
                n_modes):
    """One road of :func:`study_roughness`: ({method: MACs}, automatic picking worked)."""
    axle = base.vehicle.axles[0]
    sc = load_scenario(base, seed=seed, speed_m_s=speed_m_s, vehicle=two)
    p2 = simulated_passage(simulate(sc))
    p1 = replace(p2, accel_m_s2=p2.accel_m_s2[:, 0], chainage_m=p2.chainage_m[:, 0])
    macs, auto = {}, False
    for m in methods:
        if m == 'paper':
            res, picking = paper_pipeline(p1, freqs, pos)
            auto = picking == 'auto'
            macs[m] = [paper_mac(np.asarray(res.modes[i].shape), ref[i])
                       for i in range(n_modes)]
        elif m == 'fusion':
            shapes = []
            for v in fusion_speeds_m_s:
                pv = simulated_passage(simulate(
                    load_scenario(base, seed=seed, speed_m_s=float(v))))
                shapes.append(estimate_shapes('contact_ls', pv, axle, freqs, pos).shapes)
            fused = [fuse_shapes([s[i] for s in shapes]).mean for i in range(n_modes)]
            macs[m] = [paper_mac(fused[i], ref[i]) for i in range(n_modes)]
        else:
            out = estimate_shapes(m, p2 if get_method(m).masses == 2 else p1, axle,
                                  freqs, pos)
            macs[m] = [paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)]
    return macs, auto


def study_smooth(*, speeds_m_s: Sequence[float] = (2.0, 4.0, 8.0, 16.0),
                 speed_variations: Sequence[float] = (0.0, 0.2),
                 methods: Sequence[str] = ('paper', 'speed', 'amplification', 'contact',
                                           'contact_ls'),
                 scenario: str = 'paper_2ms', n_modes: int = 3, grid_points: int = 21,
                 margin_s: float = 1.0, client: Any = None) -> list:
    """
    Paper-MAC per mode on a smooth road with an ideal sensor, per speed and speed variation.

    The run starts and ends ``max(5 m, margin_s v)`` off the bridge: the paper baseline
    identifies the vehicle frequency from these margins (with the scenario's 5 m, 0.3 s at
    16 m/s, it cannot, takes bridge mode 1 for the vehicle and loses it: paper-MAC 0.008).
    Each drive is one task of :func:`driveby_common.engine.map_cases` (on ``client``;
    None: here). Rows: ``method, speed_m_s, speed_variation, mode, median, worst, n`` (one
    drive each, so median = worst).
    """
    one_drive = partial(_smooth_drive, scenario=scenario, margin_s=float(margin_s),
                        grid_points=grid_points, n_modes=n_modes, methods=tuple(methods))
    cases = [(float(v), float(var)) for var in speed_variations for v in speeds_m_s]
    rows = []
    for (v, var), macs in zip(cases, map_cases(one_drive, cases, client=client,
                                               progress=False, label='drives')):
        for m in methods:
            _summary(rows, dict(method=m, speed_m_s=v, speed_variation=var), [macs[m]])
    return rows


def _smooth_drive(case, *, scenario, margin_s, grid_points, n_modes, methods):
    """One drive of :func:`study_smooth` (``case``: speed, speed variation): {method: MACs}."""
    v, var = case
    off = max(5.0, margin_s * v)
    sc = load_scenario(scenario, speed_m_s=v, speed_variation=var, approach_m=off, exit_m=off)
    pos = np.linspace(0.0, sc.bridge.length_m, grid_points)
    freqs, ref = fe_modes(sc, n_modes, pos)
    p = simulated_passage(simulate(sc))
    macs = {}
    for m in methods:
        out = estimate_shapes(m, p, sc.vehicle.axles[0], freqs, pos)
        macs[m] = [paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)]
    return macs


#: Methods compared with the paper in each study's summary ("ours": the best of them)
OURS = {'smooth': ('contact_ls',), 'rough': ('residual_fm', 'residual_ls', 'fusion'),
        'accuracy': ('contact_fm', 'contact_ls')}


def reproduce_studies(out: Optional[Path] = None, *, smooth: Optional[dict] = None,
                      rough: Optional[dict] = None, accuracy: Optional[dict] = None,
                      client: Any = None) -> dict:
    """
    Run, print and (with ``out``) write the studies of the methods beyond the paper.

    Called by ``make reproduce`` (:mod:`driveby_studies.reproduce`): smooth road per speed
    (and +/- 20 % speed), ISO class A with two sprung masses over 10 roads, and the
    damping / speed / sensor-noise table. Each study gives ``out/methods_<key>.txt`` (all
    rows and the summary "paper's method vs ours", :func:`compare_table`) and
    ``out/methods_<key>.png`` (:func:`comparison_figure`). ``smooth``, ``rough`` and
    ``accuracy`` are keyword arguments of the study functions (e.g. fewer seeds); their
    cases run on ``client`` (a Dask client; None: here). Returns ``{key: rows}``.
    """
    studies = [
        ('smooth', 'Smooth road, ideal sensor (paper-MAC, FE reference)', study_smooth,
         smooth, ('speed_m_s', 'speed_variation')),
        ('rough', 'ISO 8608 class A, 2 m/s, two sprung masses, one road per seed',
         study_roughness, rough, ()),
        ('accuracy', 'Bridge damping 2 %, speed +/- 20 %, accelerometer noise (ug/rtHz)',
         study_accuracy_table, accuracy, ('speed_m_s', 'noise_ug_rthz')),
    ]
    done = {}
    for key, title, fn, kw, group in studies:
        rows = fn(**{'client': client, **(kw or {})})
        done[key] = rows
        text = (f'== methods: {title} ==\n{format_table(rows)}\n\n'
                f"-- paper's method vs ours (ours: best of {', '.join(OURS[key])}) --\n"
                f'{compare_table(rows, group, OURS[key])}\n')
        print(text, flush=True)
        if out is not None:
            Path(out).mkdir(parents=True, exist_ok=True)
            (Path(out) / f'methods_{key}.txt').write_text(text)
            path = Path(out) / f'methods_{key}.png'
            comparison_figure(rows, group, title).savefig(path, dpi=100)
            print(f'  wrote {path}', flush=True)
    return done
