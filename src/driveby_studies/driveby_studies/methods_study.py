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
from pathlib import Path
from typing import Optional, Sequence

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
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
                         margin_s: float = 1.0) -> list:
    """
    Paper-MAC per mode for each method, speed and accelerometer noise density.

    Each drive is simulated once per speed (``bridge_sim``; bridge damping
    ``damping_ratio``, speed varying sinusoidally by ``+/- speed_variation`` over the run,
    smooth road), then seen through ``vehicle_sensor``'s accelerometer with white noise of
    each density (one draw per seed). Coarse frequencies are those of the FE model (each
    method refines them); ``band_factor`` is passed to ``estimate_shapes`` (default 1,
    the setting for noisy sensors). The run starts and ends ``max(5 m, margin_s v)`` off
    the bridge (see :func:`study_smooth`). Returns rows (dicts) with ``method, speed_m_s,
    noise_ug_rthz, mode, median, worst, n``; :func:`format_table` prints them.
    """
    rows = []
    for v in speeds_m_s:
        off = max(5.0, float(margin_s) * float(v))
        sc = load_scenario(scenario, speed_m_s=float(v), damping_ratio=damping_ratio,
                           speed_variation=speed_variation, approach_m=off, exit_m=off)
        sim = simulate(sc)
        length = sc.bridge.length_m
        pos = np.linspace(0.0, length, grid_points)
        freqs, ref = fe_modes(sc, n_modes, pos)
        veh = sc.vehicle.axles[0]
        for nd in noise_ug_rthz:
            macs = {m: [] for m in methods}
            for seed in seeds:
                acc = noisy_accel(sim, nd, seed)
                p = simulated_passage(sim, accel_m_s2=acc)
                for m in methods:
                    try:
                        out = estimate_shapes(m, p, veh, freqs, pos, band_factor=band_factor)
                        macs[m].append([paper_mac(out.shapes[i], ref[i])
                                        for i in range(n_modes)])
                    except EstimatorError:
                        macs[m].append([0.0] * n_modes)
            for m in methods:
                _summary(rows, dict(method=m, speed_m_s=float(v), noise_ug_rthz=float(nd)),
                         macs[m])
    return rows


def study_roughness(*, seeds: Sequence[int] = range(10), speed_m_s: float = 2.0,
                    road_class: str = 'A', spacing_m: Optional[float] = None,
                    methods: Sequence[str] = ('paper', 'contact_ls', 'fusion', 'residual_ls',
                                              'residual_fm'),
                    fusion_speeds_m_s: Sequence[float] = (2.0, 2.5, 3.0),
                    scenario: str = 'paper_rough_a', n_modes: int = 3,
                    grid_points: int = 21) -> list:
    """
    Paper-MAC per mode on rough roads (one road per seed), ideal sensor.

    The test vehicle is two equal sprung masses ``spacing_m`` apart (default
    ``recommend_spacing`` for the FE frequencies); single-sensor methods use the first.
    ``fusion`` fuses ``contact_ls`` shapes of passages at ``fusion_speeds_m_s`` over the same
    road. ``paper`` is the pipeline's (``pipeline.paper_pipeline``: automatic peak picking,
    search bands around the FE frequencies where it fails); the others start from the FE
    frequencies. Returns rows with ``method, spacing_m, peaks, mode, median, worst, n``
    (``peaks``: 'auto k/n' = automatic picking worked on k of n roads, or 'given').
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
    macs = {m: [] for m in methods}
    auto = 0
    for seed in seeds:
        sc = load_scenario(base, seed=int(seed), speed_m_s=float(speed_m_s), vehicle=two)
        p2 = simulated_passage(simulate(sc))
        p1 = replace(p2, accel_m_s2=p2.accel_m_s2[:, 0], chainage_m=p2.chainage_m[:, 0])
        for m in methods:
            if m == 'paper':
                res, picking = paper_pipeline(p1, freqs, pos)
                auto += picking == 'auto'
                macs[m].append([paper_mac(np.asarray(res.modes[i].shape), ref[i])
                                for i in range(n_modes)])
                continue
            if m == 'fusion':
                shapes = []
                for v in fusion_speeds_m_s:
                    pv = simulated_passage(simulate(
                        load_scenario(base, seed=int(seed), speed_m_s=float(v))))
                    shapes.append(estimate_shapes('contact_ls', pv, axle, freqs, pos).shapes)
                fused = [fuse_shapes([s[i] for s in shapes]).mean for i in range(n_modes)]
                macs[m].append([paper_mac(fused[i], ref[i]) for i in range(n_modes)])
                continue
            out = estimate_shapes(m, p2 if get_method(m).masses == 2 else p1, axle,
                                  freqs, pos)
            macs[m].append([paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)])
    rows = []
    n = len(macs[methods[0]])
    for m in methods:
        picking = f'auto {auto}/{n}' if m == 'paper' else 'given'
        _summary(rows, dict(method=m, spacing_m=float(spacing_m), peaks=picking), macs[m])
    return rows


def study_smooth(*, speeds_m_s: Sequence[float] = (2.0, 4.0, 8.0, 16.0),
                 speed_variations: Sequence[float] = (0.0, 0.2),
                 methods: Sequence[str] = ('paper', 'speed', 'amplification', 'contact',
                                           'contact_ls'),
                 scenario: str = 'paper_2ms', n_modes: int = 3, grid_points: int = 21,
                 margin_s: float = 1.0) -> list:
    """
    Paper-MAC per mode on a smooth road with an ideal sensor, per speed and speed variation.

    The run starts and ends ``max(5 m, margin_s v)`` off the bridge: the paper baseline
    identifies the vehicle frequency from these margins (with the scenario's 5 m, 0.3 s at
    16 m/s, it cannot, takes bridge mode 1 for the vehicle and loses it: paper-MAC 0.008).
    Rows: ``method, speed_m_s, speed_variation, mode, median, worst, n`` (one drive each, so
    median = worst).
    """
    rows = []
    for var in speed_variations:
        for v in speeds_m_s:
            off = max(5.0, float(margin_s) * float(v))
            sc = load_scenario(scenario, speed_m_s=float(v), speed_variation=float(var),
                               approach_m=off, exit_m=off)
            pos = np.linspace(0.0, sc.bridge.length_m, grid_points)
            freqs, ref = fe_modes(sc, n_modes, pos)
            p = simulated_passage(simulate(sc))
            for m in methods:
                out = estimate_shapes(m, p, sc.vehicle.axles[0], freqs, pos)
                _summary(rows, dict(method=m, speed_m_s=float(v), speed_variation=float(var)),
                         [[paper_mac(out.shapes[i], ref[i]) for i in range(n_modes)]])
    return rows


#: Methods compared with the paper in each study's summary ("ours": the best of them)
OURS = {'smooth': ('contact_ls',), 'rough': ('residual_fm', 'residual_ls', 'fusion'),
        'accuracy': ('contact_fm', 'contact_ls')}


def reproduce_studies(out: Optional[Path] = None, *, smooth: Optional[dict] = None,
                      rough: Optional[dict] = None, accuracy: Optional[dict] = None) -> dict:
    """
    Run, print and (with ``out``) write the studies of the methods beyond the paper.

    Called by ``make reproduce`` (:mod:`driveby_studies.reproduce`): smooth road per speed
    (and +/- 20 % speed), ISO class A with two sprung masses over 10 roads, and the
    damping / speed / sensor-noise table. Each study gives ``out/methods_<key>.txt`` (all
    rows and the summary "paper's method vs ours", :func:`compare_table`) and
    ``out/methods_<key>.png`` (:func:`comparison_figure`). ``smooth``, ``rough`` and
    ``accuracy`` are keyword arguments of the study functions (e.g. fewer seeds). Returns
    ``{key: rows}``.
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
        rows = fn(**(kw or {}))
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
