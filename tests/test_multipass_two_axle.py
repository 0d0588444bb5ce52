"""
Many passages of a two-axle vehicle combined (``vehicles.multipass``, ``replay --combine``).

(a) Synthetic records with a known, asymmetric shape: one mode driven by two wheels'
forces, integrated independently (``scipy.integrate.solve_ivp``), independent white noise
on every passage and wheel (the road's residual); half the passages cross from ``L`` to 0.
The combination recovers the shape better than any one of its passages alone, and the
frequency within its own standard error; reading a reverse crossing the wrong way round
would mirror the asymmetric shape.
(b) The 12 t truck at 2 m/s on ISO class B roads (one road draw per passage, seeds
``10 g .. 10 g + 9`` for group ``g``; a wheel path wanders, so each passage meets its own
profile), 10 passages combined, FE reference at 21 nodes, paper's Eq. 39: the issue's
targets, median >= 0.99 / 0.98 / 0.95 and worst >= 0.95 / 0.9 / 0.8 per mode, and the
unloaded frequencies within 1 % of the FE ones, on 5 of the 10 groups (all 10 in
``driveby_studies.vehicles_study``).
(c) ``replay --combine`` on a folder of two-axle bags: the in-process combination of the
same passages, and the same bytes on two Dask workers.
"""
import dataclasses
from dataclasses import replace
import io
import json

from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from modeshape_estimator import replay_cli
from modeshape_estimator.errors import ConfigError, InsufficientDataError
from modeshape_estimator.fleet import replay_fleet, ReplayOptions
from modeshape_estimator.pipeline import EstimatorConfig
from modeshape_estimator.reference import fe_reference, paper_mac
from modeshape_estimator.vehicles import streams_from_simulation, WheelRecord
from modeshape_estimator.vehicles.multipass import (combine_two_axle, WheelPassage,
                                                    wheel_passage)
import numpy as np
import pytest
from scipy.integrate import solve_ivp

L, MASS = 30.0, 1000.0                # deck length, m; mass per length, kg/m
F_HZ, ZETA = 4.0, 0.01                # the synthetic mode
WEIGHTS = np.array([6.0e4, 6.0e4])    # static wheel loads, N
POS = np.linspace(0.0, L, 21)


def _psi(x):
    """Mass-normalised shape of the synthetic mode (asymmetric), zero off the deck."""
    on = (x >= 0.0) & (x <= L)
    s = np.sqrt(2.0 / (MASS * L))
    return np.where(on, s * (np.sin(np.pi * x / L) + 0.3 * np.sin(2 * np.pi * x / L)), 0.0)


def _synthetic(rng, reverse, noise):
    """One passage: wheels 4 m apart at 4 m/s, forces with a random dynamic part."""
    fs, v, d = 500.0, 4.0, 4.0
    t = np.arange(int((L + 2 * d + 8.0) / v * fs)) / fs
    front = -2.0 + v * t
    x = np.stack([front, front - d], axis=1)
    if reverse:
        x = L - x
    phase, amp = rng.uniform(0, 2 * np.pi, 2), rng.uniform(2e3, 6e3, 2)

    def force(tt):
        return WEIGHTS + amp * np.sin(2 * np.pi * 2.3 * tt + phase)

    def wheels(tt):
        f = -2.0 + v * tt
        xx = np.array([f, f - d])
        return L - xx if reverse else xx

    w = 2 * np.pi * F_HZ

    def rhs(tt, y):
        return [y[1], -np.sum(_psi(wheels(tt)) * force(tt)) - 2 * ZETA * w * y[1] - w * w * y[0]]

    r = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12,
                  max_step=1.0 / fs).y[0]
    u = _psi(x) * r[:, None]
    acc = np.gradient(np.gradient(u, 1 / fs, axis=0), 1 / fs, axis=0)
    acc = acc + noise * np.std(acc) * rng.standard_normal(acc.shape)
    forces = np.stack([force(tt) for tt in t])
    rec = WheelRecord(fs, L - x if reverse else x, forces, acc, L)
    return WheelPassage(rec, reverse, np.array([F_HZ * 1.01]), None, 'synthetic', len(t))


def test_combined_passages_recover_a_known_shape_better_than_each_alone():
    rng = np.random.default_rng(7)
    passages = [_synthetic(rng, k % 2 == 1, 2.0) for k in range(6)]
    truth = _psi(POS)
    kw = dict(positions_m=POS, reference=truth[None], cancel_road=False)
    alone = [combine_two_axle([p], **kw).modes[0] for p in passages]
    both = combine_two_axle(passages, **kw)
    m = both.modes[0]
    assert both.n_passages == 6 and both.mirrored == 3
    # independent errors: the combination's 1 - MAC ~ the passages' mean over N (factor 2
    # allowed for a draw of six), and its standard error covers the truth
    err = [1.0 - a.paper_mac for a in alone]
    assert 1.0 - m.paper_mac < 2.0 * np.mean(err) / len(passages), (m.paper_mac, err)
    assert 1.0 - m.paper_mac < np.median(err) / 2.0, (m.paper_mac, err)
    dev = np.abs(np.asarray(m.shape) - truth / np.max(np.abs(truth)))[1:-1]
    assert np.all(dev < 4.0 * np.asarray(m.std)[1:-1]), (dev, m.std)
    assert m.paper_mac > paper_mac(np.asarray(m.shape), truth[::-1]) + 0.01
    assert abs(m.frequency_hz - F_HZ) < 4.0 * m.frequency_std_hz
    # the scale too: |psi| of the mass-normalised shape, kg^-1/2
    assert np.max(m.envelope) == pytest.approx(np.max(np.abs(truth)), rel=0.05)


def test_combining_what_is_not_a_two_axle_passage_is_one_line():
    with pytest.raises(InsufficientDataError, match='no two-axle passage'):
        combine_two_axle([])
    with pytest.raises(ConfigError, match='WheelPassage'):
        combine_two_axle([object()])


@pytest.fixture(scope='module')
def class_b():
    base = load_scenario('truck_rough_b')
    fe = fe_reference(base, 3)
    freqs = [fe.frequency_hz(k) for k in (1, 2, 3)]
    groups = []
    for g in range(5):
        wps = []
        for s in range(10 * g, 10 * g + 10):
            sim = simulate(replace(base, seed=s))
            wps.append(wheel_passage(streams_from_simulation(sim), sim.scenario.vehicle,
                                     freqs, index=s))
        groups.append(combine_two_axle(wps, positions_m=POS, reference=fe.shapes_at(POS)))
    return freqs, groups


def test_class_b_ten_passages_combined_reach_the_targets(class_b):
    freqs, groups = class_b
    macs = np.array([[m.paper_mac for m in c.modes] for c in groups])
    assert macs.shape == (5, 3)
    assert np.all(np.median(macs, axis=0) >= [0.99, 0.98, 0.95]), macs
    assert np.all(macs.min(axis=0) >= [0.95, 0.9, 0.8]), macs
    for c in groups:
        assert not c.warnings          # every passage found its loaded frequencies
        for m, f in zip(c.modes, freqs):
            assert abs(m.frequency_hz / f - 1.0) < 0.01


def _replay(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope='module')
def truck_bags(tmp_path_factory):
    """Three drives of the truck over class B roads (one road draw each), and a fourth
    whose bag lacks the rear axle's accelerometer."""
    from bridge_sim import simulate_cli
    root = tmp_path_factory.mktemp('trucks')
    sensor = simulate_cli.load_sensor('ideal')
    for s in range(4):
        scenario = replace(load_scenario('truck_rough_b'), seed=s)
        drive = simulate_cli.simulate_drive(scenario, sensor)
        if s == 3:
            drive = dataclasses.replace(drive, streams=tuple(
                x for x in drive.streams if x.name != 'axle_rear'))
        simulate_cli.write_drive(root / f'truck_{s}', drive, scenario.to_yaml(), sensor)
    return root


def test_replay_combine_of_two_axle_bags_is_the_in_process_combination(truck_bags, tmp_path):
    main = '/vehicle/body_front/imu'
    code, out, err = _replay(truck_bags, '--imu-topic', main, '--combine',
                             '--json', tmp_path / 's.json')
    assert code == 0, err
    assert 'two-axle passage(s)' in out
    doc = json.loads((tmp_path / 's.json').read_text())
    bags = replay_cli.expand_bags([truck_bags])
    outcomes = replay_fleet(bags, ReplayOptions(imu_topic=main), EstimatorConfig(),
                            each=False, progress=False)
    passages = [p for o in outcomes for p in o.passages]
    # the bag without axle_rear gives a single-sensor passage, left out with a warning
    assert [isinstance(p, WheelPassage) for p in passages] == [True, True, True, False]
    here = combine_two_axle(passages[:3], positions_m=POS, reference=outcomes[0].reference)
    warning = '1 passage(s) without every accelerometer of the two-axle vehicle left out'
    here = dataclasses.replace(here, warnings=here.warnings + (warning,))
    assert json.loads(json.dumps(here.to_dict())) == doc
    assert f'combined: {warning}' in out
    # FE shapes from three passages (the paper's Eq. 39), unloaded frequencies within 1 %
    fe = fe_reference(load_scenario('truck_rough_b'), 3)
    for m in here.modes:
        assert m.paper_mac >= 0.95 and abs(m.frequency_hz / fe.frequency_hz(m.mode) - 1) < 0.01
    code_p, out_p, err_p = _replay(truck_bags, '--imu-topic', main, '--combine',
                                   '--workers', 2, '--json', tmp_path / 'p.json')
    assert (code_p, out_p, err_p) == (code, out, err)
    assert (tmp_path / 'p.json').read_bytes() == (tmp_path / 's.json').read_bytes()


def test_a_combined_mode_is_json_safe():
    m = combine_two_axle([_synthetic(np.random.default_rng(1), False, 0.5)],
                         positions_m=POS, cancel_road=False).modes[0]
    doc = json.loads(json.dumps(dataclasses.replace(m, condition=float('inf')).to_dict(),
                                allow_nan=False))
    assert doc['condition'] is None and doc['mac'] is None
