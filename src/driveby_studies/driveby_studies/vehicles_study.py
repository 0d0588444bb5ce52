"""
Two-axle test vehicles: what the estimator reaches per target case, beside the paper's method.

Cases (the paper's bridge, FE reference at 21 nodes, paper's Eq. 39, ideal sensors, one
passage per road): the 12 t truck and the 2.3 t van on a smooth road at 2 and 8 m/s, the
van on ISO class A and B at 4 m/s and the truck on class A and B at 2 m/s (several roads,
one seed each), and the truck on class B at 2 m/s with ``model_combined``: groups of
10 passages, each over its own road draw, fitted together by
:func:`modeshape_estimator.vehicles.multipass.combine_two_axle` (``--roads`` groups).
Methods: ``paper`` is :func:`modeshape_estimator.pipeline.paper_pipeline` on the
single body sensor above the front axle (as a user gets it); the others are
:func:`modeshape_estimator.vehicles.estimate_two_axle` with that shape method on the wheels'
contact signals (``contact``: the front wheel, the paper's envelope; ``residual_ls``:
front minus rear wheel, the road cancelled, frequencies identified on that residual;
``model``: the model-based fit, the bridge's modes driven by the measured wheel forces,
fitted to both wheels at once, :mod:`modeshape_estimator.vehicles.model_fit`; on a rough
road the loaded frequencies come from the front-minus-rear residual and the fit reads the
front wheel minus the rear one at the same chainage, the road cancelled); ``model_auto``:
the same fit with no FE input, its start frequencies found with no search bands and the
road's presence read from the data (:mod:`modeshape_estimator.vehicles.identify`; its
shifts are still reported against the FE frequencies); ``model_axles``: ``model_auto`` from
the two axle accelerometers alone (the body above each axle from them through the
suspensions, :func:`modeshape_estimator.vehicles.body_from_axles`). The table gives
per case, method and mode the median and the worst MAC, the identified loaded (coupled)
frequency's shift from the FE one (the heavy-vehicle effect, ``shift_pct``) and, for
``model``, the unloaded frequency's (``unloaded_pct``, the median; ``unloaded_worst_pct``,
the largest magnitude over the roads).

With the vehicles' dampers the bridge's mode 1 decays along the crossing (the vehicle acts
as a damper; the paper's envelope assumes a constant amplitude), which bounds mode 1 of
the envelope methods on a smooth road at 2 m/s; the model-based fit reads that decay from
the measured wheel forces (targets asserted in ``tests/test_vehicles_model.py``).

Run: ``ros2_ws/run.sh python -m driveby_studies.vehicles_study [--roads N] [--methods ...]``.
"""
import argparse
from dataclasses import replace
from typing import Optional, Sequence

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.errors import DrivebyError
from modeshape_estimator.pipeline import paper_pipeline
from modeshape_estimator.reference import paper_mac
from modeshape_estimator.vehicles import estimate_two_axle, streams_from_simulation
import numpy as np

from .drives import fe_modes, simulated_passage
from .tables import format_table

__all__ = ['CASES', 'COMBINED_CASES', 'METHODS', 'study_combined', 'study_vehicles', 'main']

#: (label, scenario, rough) of the target cases
CASES = (('truck 2 m/s smooth', 'truck', False), ('truck 8 m/s smooth', 'truck_8ms', False),
         ('van 2 m/s smooth', 'van', False), ('van 8 m/s smooth', 'van_8ms', False),
         ('van 4 m/s class A', 'van_rough_a_4ms', True),
         ('truck 2 m/s class A', 'truck_rough_a', True),
         ('van 4 m/s class B', 'van_rough_b_4ms', True),
         ('truck 2 m/s class B', 'truck_rough_b', True))

#: (label, scenario, passages per group) of the many-passage cases: each group combines
#: that many passages, each over its own road draw (seeds ``n g .. n g + n - 1``)
COMBINED_CASES = (('truck 2 m/s class B, 10 passages combined', 'truck_rough_b', 10),)

POSITIONS = np.linspace(0.0, 30.0, 21)

#: Default methods of the study
METHODS = ('paper', 'contact', 'residual_ls', 'model', 'model_auto')


def _paper(sim, freqs, body_accel=None):
    """
    Run the paper's pipeline on the first body sensor (above the front axle).

    ``body_accel``: the body sensors' records (N, s) to use instead of the simulation's
    ideal ones.
    """
    if body_accel is None:
        body_accel = streams_from_simulation(sim, axle_sensors=False).body_accel_m_s2
    p = simulated_passage(sim, accel_m_s2=body_accel[:, 0])
    res = paper_pipeline(p, freqs, POSITIONS)[0]
    return [np.asarray(m.shape) for m in res.modes], [m.frequency_hz for m in res.modes]


def _one_run(sim, methods, freqs, ref, rough):
    """Per method: (macs, loaded shifts, unloaded shifts) per mode; NaN where not known."""
    out = {}
    for method in methods:
        unloaded = []
        try:
            if method == 'paper':
                shapes, f = _paper(sim, freqs)
            elif method in ('model_auto', 'model_axles'):
                est = estimate_two_axle(
                    streams_from_simulation(sim, body_sensors=method == 'model_auto'),
                    sim.scenario.vehicle, positions_m=POSITIONS, method='model')
                shapes, f = list(est.shapes.shapes), list(est.frequencies_hz)
                unloaded = list(est.unloaded_frequencies_hz)
            else:
                est = estimate_two_axle(streams_from_simulation(sim), sim.scenario.vehicle,
                                        frequencies_hz=freqs, positions_m=POSITIONS,
                                        method=method,
                                        identify='residual' if method == 'residual_ls' or (
                                            method == 'model' and rough) else 'front',
                                        cancel_road=rough)
                shapes, f = list(est.shapes.shapes), list(est.frequencies_hz)
                if est.unloaded_frequencies_hz is not None:
                    unloaded = list(est.unloaded_frequencies_hz)
        except DrivebyError:
            shapes, f = [], []
        macs = [paper_mac(s, r) if k < len(shapes) else np.nan
                for k, (s, r) in enumerate(zip(shapes + [None] * len(ref), ref))]
        out[method] = (macs, _shifts(f, freqs, len(ref)), _shifts(unloaded, freqs, len(ref)))
    return out


def _shifts(found, freqs, n):
    """Relative shifts of the found frequencies from ``freqs`` (NaN past the found ones)."""
    return [found[k] / freqs[k] - 1.0 if k < len(found) else np.nan for k in range(n)]


def _pct(values):
    """Median of the finite values in %, or 'n/a'."""
    return f'{100 * np.nanmedian(values):+.2f}' if np.any(np.isfinite(values)) else 'n/a'


def _worst_pct(values):
    """Largest magnitude of the finite values in % (to 0.001), or NaN."""
    ok = np.isfinite(values)
    return round(float(100 * np.max(np.abs(values[ok]))), 3) if ok.any() else float('nan')


def study_vehicles(*, roads: int = 10,
                   methods: Sequence[str] = METHODS,
                   cases: Optional[Sequence[tuple]] = None) -> list:
    """
    Run the target cases; return one row per case, method and mode.

    Parameters
    ----------
    roads : int
        Roads (seeds 0..roads-1) of the rough cases.
    methods : sequence of str
        ``'paper'`` and/or shape methods of :func:`estimate_two_axle`.
    cases : sequence of (label, scenario, rough), optional
        Default :data:`CASES`.

    Returns
    -------
    list of dict
        Keys ``case``, ``method``, ``mode``, ``shift_pct`` (median identified loaded
        frequency's shift, %), ``unloaded_pct`` (the model's unloaded frequency's, %, or
        'n/a'), ``unloaded_worst_pct`` (its largest magnitude over the roads, %, or NaN),
        ``median``, ``worst``, ``n`` (MAC over the roads).

    """
    rows = []
    for label, name, rough in cases or CASES:
        base = load_scenario(name)
        freqs, ref = fe_modes(base, 3, POSITIONS)
        runs = [_one_run(simulate(replace(base, seed=s) if rough else base), methods,
                         list(freqs), ref, rough) for s in (range(roads) if rough else [0])]
        for method in methods:
            macs = np.array([r[method][0] for r in runs])
            shifts = np.array([r[method][1] for r in runs])
            unloaded = np.array([r[method][2] for r in runs])
            for k in range(ref.shape[0]):
                ok = np.isfinite(macs[:, k])
                rows.append(dict(case=label, method=method, mode=k + 1,
                                 shift_pct=_pct(shifts[:, k]),
                                 unloaded_pct=_pct(unloaded[:, k]),
                                 unloaded_worst_pct=_worst_pct(unloaded[:, k]),
                                 median=float(np.median(macs[ok, k])) if ok.any() else 0.0,
                                 worst=float(np.min(np.where(ok, macs[:, k], 0.0))),
                                 n=int(macs.shape[0])))
    return rows


def study_combined(*, groups: int = 10, cases: Optional[Sequence[tuple]] = None) -> list:
    """
    Run the many-passage cases (:func:`modeshape_estimator.vehicles.multipass.combine_two_axle`).

    Parameters
    ----------
    groups : int
        Groups of passages per case (median and worst over the groups' estimates).
    cases : sequence of (label, scenario, passages per group), optional
        Default :data:`COMBINED_CASES`.

    Returns
    -------
    list of dict
        Rows as :func:`study_vehicles`, method ``model_combined``, ``n`` the groups.

    """
    from modeshape_estimator.vehicles.multipass import combine_two_axle, wheel_passage
    rows = []
    for label, name, per_group in cases or COMBINED_CASES:
        base = load_scenario(name)
        freqs, ref = fe_modes(base, 3, POSITIONS)
        macs, loaded, unloaded = [], [], []
        for g in range(groups):
            wps = []
            for seed in range(per_group * g, per_group * (g + 1)):
                sim = simulate(replace(base, seed=seed))
                wps.append(wheel_passage(streams_from_simulation(sim), sim.scenario.vehicle,
                                         list(freqs), index=seed))
            try:
                modes = combine_two_axle(wps, positions_m=POSITIONS, reference=ref).modes
            except DrivebyError:
                modes = ()
            macs.append([modes[k].paper_mac if k < len(modes) else np.nan
                         for k in range(ref.shape[0])])
            loaded.append(_shifts([m.loaded_frequency_hz for m in modes], freqs, ref.shape[0]))
            unloaded.append(_shifts([m.frequency_hz for m in modes], freqs, ref.shape[0]))
        macs, loaded, unloaded = np.array(macs), np.array(loaded), np.array(unloaded)
        for k in range(ref.shape[0]):
            ok = np.isfinite(macs[:, k])
            rows.append(dict(case=label, method='model_combined', mode=k + 1,
                             shift_pct=_pct(loaded[:, k]), unloaded_pct=_pct(unloaded[:, k]),
                             unloaded_worst_pct=_worst_pct(unloaded[:, k]),
                             median=float(np.median(macs[ok, k])) if ok.any() else 0.0,
                             worst=float(np.min(np.where(ok, macs[:, k], 0.0))),
                             n=int(macs.shape[0])))
    return rows


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Print the table (``--roads``, ``--methods``, ``--cases`` as scenario names)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--roads', type=int, default=10)
    ap.add_argument('--methods', nargs='+', default=list(METHODS))
    ap.add_argument('--cases', nargs='+', default=None)
    args = ap.parse_args(argv)
    cases = [c for c in CASES if args.cases is None or c[1] in args.cases]
    combined = [c for c in COMBINED_CASES if args.cases is None or c[1] in args.cases]
    rows = study_vehicles(roads=args.roads, methods=args.methods, cases=cases) if cases else []
    if combined and 'model' in args.methods:
        rows += study_combined(groups=args.roads, cases=combined)
    print(format_table(rows))


if __name__ == '__main__':
    main()
