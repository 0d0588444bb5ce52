"""
``make reproduce``'s "real vehicles" table: the paper's method vs ours for each target case.

The paper's bridge (30 m, FE reference at its 21 nodes, the paper's Eq. 39), the issue's
target cases, each drive one Dask task (:func:`driveby_common.engine.map_cases`):

- the 12 t truck and the 2.3 t van on a smooth road at 2 and 8 m/s; the van at 4 m/s and
  the truck at 2 m/s on ten ISO class A and ten class B roads (one passage each), and the
  truck's class B passages combined ten at a time (``groups`` groups, seeds ``10 g ..
  10 g + 9``) as :mod:`.vehicles_study` runs them: ours is the two-axle ``model`` fit from
  the FE frequencies, the paper's method is the paper's pipeline on the body sensor above
  the front axle (for the combination: on each of its passages alone);
- 10 mm x 0.3 m expansion joints at both supports: the paper's sprung mass at 2, 4 and
  8 m/s through the sensor model and the estimator's passage cutter (ours: the default
  pipeline, impulsive transients cut; the paper's method: ``cut_transients`` off), the
  truck and the van at 2 and 8 m/s (``truck_joints``, ``van_joints``); each against the
  same drive without the joints;
- the seismic-grade accelerometer (``vehicle_sensor`` preset ``seismic``) on the paper's
  vehicle over the joints and on every stream of the two-axle vehicles of
  ``tests/test_vehicles_seismic.py``, each against the same drive with ideal sensors, ours
  with its trust flag.

:func:`reproduce_studies` prints the table (:mod:`.vehicles_table`), writes it to
``out/vehicles.txt`` and draws ``out/vehicles_shapes.png`` (one case's shapes, the paper's
method vs ours vs FE).

    ros2_ws/run.sh python -m driveby_studies.vehicles_reproduce [--roads N] [--groups N]
"""
import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any, Optional, Sequence

from bridge_sim.joints import JointsConfig
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.engine import map_cases
from driveby_common.errors import DrivebyError
from modeshape_estimator.pipeline import estimate, EstimatorConfig
from modeshape_estimator.reference import fe_reference, paper_mac
from modeshape_estimator.vehicles import estimate_two_axle, streams_from_simulation
from modeshape_estimator.vehicles.from_record import model_fit_checked
from modeshape_estimator.vehicles.multipass import combine_two_axle, wheel_passage
from modeshape_estimator.vehicles.two_axle import auto_start_frequencies
import numpy as np

from .drives import fe_modes, preset_streams, sensed_passage
from .figures import new_figure, save_figure
from .vehicles_study import _one_run, _paper, _shifts, CASES, COMBINED_CASES, POSITIONS
from .vehicles_table import CaseResult, format_vehicles_table, Target

__all__ = ['JOINT_SPEEDS', 'reproduce_studies', 'ROAD_TARGETS', 'SEISMIC_CASES',
           'vehicle_results']

OURS = 'model_auto'
MODES = 3
#: The issue's targets of the road cases (scenario: target; class B one passage: none)
ROAD_TARGETS = {'truck': Target(worst=(0.99,) * 3, freq_pct=1.0),
                'truck_8ms': Target(worst=(0.99,) * 3, freq_pct=1.0),
                'van': Target(worst=(0.99,) * 3, freq_pct=1.0),
                'van_8ms': Target(worst=(0.99,) * 3, freq_pct=1.0),
                'van_rough_a_4ms': Target(worst=(0.95, 0.9, 0.8)),
                'truck_rough_a': Target(median=(0.99, 0.98, 0.95), worst=(0.95, 0.9, 0.8),
                                        freq_pct=1.0)}
#: ... and of the combined cases (the truck's class B passages, ten at a time)
COMBINED_TARGETS = {'truck_rough_b': ROAD_TARGETS['truck_rough_a']}
JOINTS = Target(same_as=0.002)          # each mode within 0.002 of the drive without joints
SEISMIC = Target(same_as=0.01, or_flagged=True)     # within 0.01 of ideal, or flagged
JOINT_SPEEDS = (2.0, 4.0, 8.0)          # the paper's vehicle over the joints, m/s
JOINT_HEIGHT_M = 0.01
#: Two-axle joint drives (scenario, speed m/s)
TWO_AXLE_JOINTS = tuple((n, v) for n in ('truck_joints', 'van_joints') for v in (2.0, 8.0))
#: Two-axle seismic drives (label, scenario, speed override or None, rough road)
SEISMIC_CASES = (('truck 2 m/s smooth', 'truck', None, False),
                 ('truck 8 m/s smooth', 'truck_8ms', None, False),
                 ('van 2 m/s smooth', 'van', None, False),
                 ('van 8 m/s smooth', 'van_8ms', None, False),
                 ('van 4 m/s class A, road 0', 'van_rough_a_4ms', None, True),
                 ('truck 2 m/s class A, road 0', 'truck_rough_a', None, True),
                 ('truck 2 m/s, 10 mm joints', 'truck_joints', None, False),
                 ('van 8 m/s, 10 mm joints', 'van_joints', 8.0, False))
NAN3 = (float('nan'),) * MODES


def _road(name, rough, seed):
    """Run one road drive: paper's and our MACs, our unloaded frequency shifts."""
    base = load_scenario(name)
    freqs, ref = fe_modes(base, MODES, POSITIONS)
    sim = simulate(replace(base, seed=seed) if rough else base)
    run = _one_run(sim, ('paper', OURS), list(freqs), ref, rough)
    return dict(paper=run['paper'][0], mine=run[OURS][0], freq=run[OURS][2])


def _group(name, per_group, g):
    """Run one group of combined passages (seeds ``per_group g ..``), and each alone."""
    base = load_scenario(name)
    freqs, ref = fe_modes(base, MODES, POSITIONS)
    wps, paper = [], []
    for seed in range(per_group * g, per_group * (g + 1)):
        sim = simulate(replace(base, seed=seed))
        paper.append(_one_run(sim, ('paper',), list(freqs), ref, True)['paper'][0])
        streams = streams_from_simulation(sim)
        try:        # start frequencies found with no FE input, as for one passage
            start = auto_start_frequencies(streams, sim.scenario.vehicle, MODES)
        except DrivebyError:
            continue
        wps.append(wheel_passage(streams, sim.scenario.vehicle, list(start), index=seed))
    try:
        modes = combine_two_axle(wps, positions_m=POSITIONS, reference=ref).modes
    except DrivebyError:
        modes = ()
    mine = [modes[k].paper_mac if k < len(modes) else np.nan for k in range(MODES)]
    return dict(paper=paper, mine=mine,
                freq=_shifts([m.frequency_hz for m in modes], freqs, MODES))


def _pipeline(passage, scenario, reference, cut):
    """Run the default pipeline (``cut_transients``): MACs, frequency errors, trust per mode."""
    cfg = EstimatorConfig(bridge_length_m=float(scenario.bridge.length_m), modes=MODES,
                          cut_transients=cut)
    try:
        got = {m.mode: m for m in estimate(passage, cfg, reference).modes}
    except DrivebyError:
        got = {}
    modes = [got.get(k) for k in range(1, MODES + 1)]
    return dict(mine=[np.nan if m is None else m.paper_mac for m in modes],
                freq=[np.nan if m is None else m.frequency_hz / reference.frequency_hz(k) - 1.0
                      for k, m in enumerate(modes, 1)],
                trusted=[m is not None and bool(m.trusted) for m in modes])


def _paper_joints(speed):
    """Run the paper's vehicle at ``speed`` with and without joints, ideal and seismic sensor."""
    out = {}
    for key, height, sensor in (('smooth', 0.0, 'ideal'), ('joints', JOINT_HEIGHT_M, 'ideal'),
                                ('seismic', JOINT_HEIGHT_M, 'seismic')):
        sc = load_scenario('paper_joints', speed_m_s=speed, seed=0,
                           joints={'height_m': height, 'length_m': 0.3})
        ref = fe_reference(sc, MODES)
        try:
            p = sensed_passage(sc, sensor)
        except DrivebyError:
            out[key] = out[key + ' paper'] = dict(mine=NAN3, freq=NAN3, trusted=(False,) * 3)
            continue
        out[key] = _pipeline(p, sc, ref, True)
        out[key + ' paper'] = _pipeline(p, sc, ref, False)
    return out


def _two_axle_joints(name, speed):
    """Run a two-axle vehicle over the joints and the same drive without them."""
    joints = replace(load_scenario(name), speed_m_s=speed)
    freqs, ref = fe_modes(joints, MODES, POSITIONS)
    run = _one_run(simulate(joints), ('paper', OURS), list(freqs), ref, False)
    smooth = _one_run(simulate(replace(joints, joints=JointsConfig())), (OURS,),
                      list(freqs), ref, False)
    return dict(paper=run['paper'][0], mine=run[OURS][0], freq=run[OURS][2],
                reference=smooth[OURS][0])


def _paper_body(sim, body_accel, freqs, ref):
    """Run the paper's pipeline on the body sensor above the front axle (NaN: not found)."""
    try:
        shapes, _ = _paper(sim, freqs, body_accel)
    except DrivebyError:
        return list(NAN3)
    return [paper_mac(shapes[k], ref[k]) if k < len(shapes) else np.nan
            for k in range(MODES)]


def _seismic(name, speed, rough):
    """Run a two-axle drive with ideal and with seismic-grade sensors; ours with its trust."""
    sc = load_scenario(name, **({} if speed is None else {'speed_m_s': speed}))
    sim = simulate(sc)
    freqs, ref = fe_modes(sc, MODES, POSITIONS)
    ideal = streams_from_simulation(sim)
    seismic = preset_streams(sim, ideal, 'seismic')
    out = {}
    for key, streams in (('ideal', ideal), ('seismic', seismic)):
        try:
            est = estimate_two_axle(streams, sc.vehicle, positions_m=POSITIONS, method='model',
                                    n_modes=MODES)
        except DrivebyError:        # not found: no shape, and nothing trusted
            out[key] = dict(mine=list(NAN3), freq=list(NAN3), trusted=[False] * MODES)
            continue
        checked = model_fit_checked(est, streams, sc.vehicle, POSITIONS)
        est = checked.estimate
        out[key] = dict(mine=[paper_mac(s, r) for s, r in zip(est.shapes.shapes, ref)],
                        freq=list(np.asarray(est.unloaded_frequencies_hz) / freqs - 1.0),
                        trusted=[t['trusted'] for t in checked.trust])
    out['paper'] = _paper_body(sim, seismic.body_accel_m_s2, list(freqs), ref)
    return out


def run_task(task):
    """Run one task of :func:`vehicle_results` (``(kind, *args)``)."""
    kind, *args = task
    return {'road': _road, 'group': _group, 'paper_joints': _paper_joints,
            'joints': _two_axle_joints, 'seismic': _seismic}[kind](*args)


def _tasks(roads, groups, cases, combined, seismic, joint_speeds, two_axle_joints):
    """Every task of the table, the slowest (the combined groups) first."""
    tasks = [('group', name, per, g) for _, name, per in combined for g in range(groups)]
    tasks += [('road', name, rough, seed) for _, name, rough in cases
              for seed in (range(roads) if rough else [0])]
    tasks += [('paper_joints', float(v)) for v in joint_speeds]
    tasks += [('joints', name, float(v)) for name, v in two_axle_joints]
    tasks += [('seismic', name, speed, rough) for _, name, speed, rough in seismic]
    return tasks


def vehicle_results(*, roads: int = 10, groups: int = 10,
                    cases: Optional[Sequence[tuple]] = None,
                    combined: Optional[Sequence[tuple]] = None,
                    seismic: Optional[Sequence[tuple]] = None,
                    joint_speeds: Sequence[float] = JOINT_SPEEDS,
                    two_axle_joints: Sequence[tuple] = TWO_AXLE_JOINTS,
                    client: Any = None) -> list:
    """
    Run the table's cases, one Dask task per drive (or group of combined passages).

    Parameters
    ----------
    roads : int
        Roads (seeds ``0 .. roads - 1``) of each rough case.
    groups : int
        Groups of combined passages (``COMBINED_CASES``' passages per group each).
    cases, combined : sequence of tuple, optional
        Road cases ``(label, scenario, rough)`` and combined ones ``(label, scenario,
        passages per group)``; default ``vehicles_study.CASES``, ``COMBINED_CASES``.
    seismic : sequence of tuple, optional
        ``(label, scenario, speed or None, rough)``; default :data:`SEISMIC_CASES`.
    joint_speeds : sequence of float
        Speeds of the paper's vehicle over the joints, m/s (ideal and seismic sensor).
    two_axle_joints : sequence of (scenario, speed)
        Two-axle drives over the joints.
    client : distributed.Client, optional
        Where the tasks run (None: here, one after the other).

    Returns
    -------
    list of CaseResult
        In the order: road cases, combined, joints (paper's vehicle, two-axle), seismic.

    """
    cases = CASES if cases is None else cases
    combined = COMBINED_CASES if combined is None else combined
    seismic = SEISMIC_CASES if seismic is None else seismic
    tasks = _tasks(roads, groups, cases, combined, seismic, joint_speeds, two_axle_joints)
    done = dict(zip(tasks, map_cases(run_task, tasks, client=client, progress=False,
                                     label='drives')))
    out = []
    for label, name, rough in cases:
        runs = [done[('road', name, rough, s)] for s in (range(roads) if rough else [0])]
        out.append(_result(label, runs, ROAD_TARGETS.get(name, Target())))
    for label, name, per in combined:
        runs = [done[('group', name, per, g)] for g in range(groups)]
        out.append(_result(label, runs, COMBINED_TARGETS.get(name, Target()),
                           paper=[p for r in runs for p in r['paper']]))
    for v in joint_speeds:
        d = done[('paper_joints', float(v))]
        out.append(_result(f'paper vehicle {v:g} m/s, 10 mm joints', [d['joints']], JOINTS,
                           paper=[d['joints paper']['mine']], reference=[d['smooth']['mine']],
                           ours='default'))
    for name, v in two_axle_joints:
        d = done[('joints', name, float(v))]
        out.append(_result(f'{name.split("_")[0]} {v:g} m/s, 10 mm joints', [d], JOINTS,
                           reference=[d['reference']]))
    for v in joint_speeds:
        d = done[('paper_joints', float(v))]
        out.append(_result(f'seismic: paper vehicle {v:g} m/s, joints', [d['seismic']],
                           SEISMIC, paper=[d['seismic paper']['mine']],
                           reference=[d['joints']['mine']], ours='default'))
    for label, name, speed, rough in seismic:
        d = done[('seismic', name, speed, rough)]
        out.append(_result(f'seismic: {label}', [d['seismic']], SEISMIC, paper=[d['paper']],
                           reference=[d['ideal']['mine']]))
    return out


def _result(label, runs, target, *, paper=None, reference=None, ours=OURS):
    """Return the :class:`CaseResult` of the runs' dicts (``mine``, ``freq``, ``paper``)."""
    def arr(rows):
        return np.array(rows, dtype=np.float64).reshape(len(rows), MODES)
    trusted = ([r['trusted'] for r in runs] if all('trusted' in r for r in runs) else None)
    return CaseResult(label, ours, arr(paper if paper is not None else
                                       [r['paper'] for r in runs]),
                      arr([r['mine'] for r in runs]), arr([r['freq'] for r in runs]),
                      target, None if reference is None else arr(reference),
                      None if trusted is None else np.array(trusted, bool))


def shapes_figure(out: Path, name: str = 'truck_rough_a', seed: int = 0) -> Path:
    """Draw ``vehicles_shapes.png``: one drive's shapes, the paper's method vs ours vs FE."""
    base = load_scenario(name)
    sim = simulate(replace(base, seed=seed))
    freqs, ref = fe_modes(base, MODES, POSITIONS)
    fine = np.linspace(0.0, float(base.bridge.length_m), 301)
    fe_fine = fe_modes(base, MODES, fine)[1]
    streams = streams_from_simulation(sim)
    est = estimate_two_axle(streams, sim.scenario.vehicle, positions_m=POSITIONS,
                            method='model', n_modes=MODES)
    paper, _ = _paper(sim, list(freqs), streams.body_accel_m_s2)
    fig, ax = new_figure(MODES)
    for k in range(MODES):
        scale = np.max(np.abs(fe_fine[k]))
        ax[k, 0].plot(fine, fe_fine[k] / scale, 'k-', lw=1.4, label='FE')
        for shape, style, what in ((paper[k], 'v--C3', "paper's method"),
                                   (np.asarray(est.shapes.shapes[k]), 'o-C0',
                                    'ours (model, frequencies found automatically)')):
            unit = shape * np.sign(shape @ ref[k]) / np.max(np.abs(shape))   # FE's sign
            ax[k, 0].plot(POSITIONS, unit, style, ms=3.5, lw=0.8,
                          label=f'{what}: Eq. 39 = {paper_mac(shape, ref[k]):.4f}')
        ax[k, 0].set_ylabel(f'mode {k + 1} (-)')
        ax[k, 0].axhline(0, color='0.7', lw=0.6)
        ax[k, 0].legend(fontsize=7, loc='best')
    ax[-1, 0].set_xlabel('chainage x (m)')
    fig.suptitle(f'{name} (road {seed}): mode shapes, paper\'s method vs ours vs FE',
                 fontsize=10)
    save_figure(fig, Path(out), 'vehicles_shapes.png')
    return Path(out) / 'vehicles_shapes.png'


def reproduce_studies(out: Optional[Path] = None, *, client: Any = None,
                      **options: Any) -> list:
    """
    Run, print and (with ``out``) write the "real vehicles" table and its figure.

    Called by ``make reproduce`` (:mod:`driveby_studies.reproduce`); ``options`` go to
    :func:`vehicle_results` (e.g. ``roads``, ``groups``). Returns its results.
    """
    results = vehicle_results(client=client, **options)
    text = ("== real vehicles: the paper's method vs ours per target case (paper-MAC, FE "
            f'reference) ==\n{format_vehicles_table(results)}\n')
    print(text, flush=True)
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / 'vehicles.txt').write_text(text)
        shapes_figure(Path(out))
    return results


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Print the table (``--roads``, ``--groups``, ``--out``, ``--workers``)."""
    from driveby_common.engine import dask_client
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    ap.add_argument('--roads', type=int, default=10, help='roads per rough case')
    ap.add_argument('--groups', type=int, default=10,
                    help='groups of 10 combined passages (class B)')
    ap.add_argument('--out', default=None, help='folder for vehicles.txt and the figure')
    ap.add_argument('--workers', type=int, default=1, help='local Dask workers (1: here)')
    args = ap.parse_args(argv)
    with dask_client(workers=args.workers if args.workers > 1 else None) as client:
        reproduce_studies(args.out, client=client, roads=args.roads, groups=args.groups)


if __name__ == '__main__':
    main()
