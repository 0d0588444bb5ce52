"""
``sweep``: grid and Monte Carlo cases, rows scored against closed forms, Dask == serial.

The paper's bridge (L = 30 m, EI = 27.5e9 x 0.175 N m^2, m = 1000 kg/m, pinned ends) has
f_n = (n pi / L)^2 sqrt(EI / m) / (2 pi); the FE reference of each row must give it and an
ideal sensor's estimate must come within the accuracy the paper reports (about 1 %).
"""
import csv
import io
import math

from driveby_studies import sweep, sweep_cli, sweep_report
from driveby_common.engine import dask_client
import pytest

L_M, EI_NM2, M_KG_M = 30.0, 27.5e9 * 0.175, 1000.0


def f_closed_hz(n):
    """Simply supported beam frequency of mode ``n``, Hz."""
    return (n * math.pi / L_M) ** 2 * math.sqrt(EI_NM2 / M_KG_M) / (2.0 * math.pi)


@pytest.fixture(scope='module')
def client():
    """A client of a local cluster of 2 single-threaded worker processes (the engine's)."""
    with dask_client(workers=2) as c:
        yield c


def _without_timing(rows):
    return [{k: v for k, v in r.items() if k != 'task_s'} for r in rows]


def test_grid_is_the_product_of_the_axes_last_fastest():
    cases = sweep.grid_cases({'speed_m_s': [6.0, 8.0], 'seed': [0, 1, 2],
                              'sensor': ['ideal', 'default']}, base=sweep.DriveCase(modes=2))
    assert len(cases) == 2 * 3 * 2
    assert [(c.speed_m_s, c.seed, c.sensor) for c in cases[:3]] == [
        (6.0, 0, 'ideal'), (6.0, 0, 'default'), (6.0, 1, 'ideal')]
    assert len(set(cases)) == len(cases) and all(c.modes == 2 for c in cases)


def test_monte_carlo_draws_within_the_ranges_reproducibly():
    axes = {'speed_m_s': [4.0, 12.0], 'sensor': ['ideal', 'default'], 'passes': [1, 3]}
    a = sweep.monte_carlo_cases(axes, 200, seed=7)
    assert a == sweep.monte_carlo_cases(axes, 200, seed=7)
    assert a != sweep.monte_carlo_cases(axes, 200, seed=8)
    speeds = [c.speed_m_s for c in a]
    assert all(4.0 <= v <= 12.0 for v in speeds) and len(set(speeds)) == 200
    assert {c.sensor for c in a} == {'ideal', 'default'} and {c.passes for c in a} == {1, 3}
    assert len({c.seed for c in a}) > 190                 # own road and noise per drive


@pytest.mark.parametrize('axes, words', [
    ({'speed': [8.0]}, ["'speed'", 'speed_m_s']),
    ({'speed_m_s': []}, ['speed_m_s', 'no values']),
    ({'passes': [0]}, ['passes=0', '[1, 10000]']),
    ({'speed_m_s': [-2.0]}, ['speed_m_s=-2.0', '> 0']),
])
def test_bad_axes_name_the_value(axes, words):
    with pytest.raises(sweep.SweepError) as info:
        sweep.grid_cases(axes)
    assert all(w in str(info.value) for w in words), info.value


def test_small_grid_on_the_cluster_equals_serial_and_the_closed_form(client):
    cases = sweep.grid_cases({'speed_m_s': [6.0, 8.0], 'sensor': ['ideal'],
                              'scenario': ['paper_8ms', 'no_such_scenario']},
                             base=sweep.DriveCase(modes=2))
    par = sweep.run_sweep(cases, client=client, progress=False)
    ser = sweep.run_sweep(cases, progress=False)
    assert _without_timing(par) == _without_timing(ser)
    assert [r['speed_m_s'] for r in par] == [c.speed_m_s for c in cases]
    ok = [r for r in par if r['scenario'] == 'paper_8ms']
    failed = [r for r in par if r['scenario'] == 'no_such_scenario']
    assert all(r['status'] == 'failed' and 'no_such_scenario' in r['reason'] for r in failed)
    for r in ok:
        assert r['status'] == 'ok' and r['n_passages'] == 1
        for k in (1, 2):
            assert r[f'f{k}_ref_hz'] == pytest.approx(f_closed_hz(k), rel=2e-3)
            assert r[f'f{k}_hz'] == pytest.approx(f_closed_hz(k), rel=1.5e-2)
            assert r[f'f{k}_error_pct'] == pytest.approx(
                100.0 * (r[f'f{k}_hz'] - r[f'f{k}_ref_hz']) / r[f'f{k}_ref_hz'])
            assert r[f'mac{k}'] > 0.99


def test_command_writes_the_table_summary_and_plots(tmp_path):
    out, err = io.StringIO(), io.StringIO()
    code = sweep_cli.main(['--speed', '6', '8', '--seeds', '0-1', '--sensor', 'ideal',
                           '--modes', '1', '--out', str(tmp_path)], stdout=out, stderr=err)
    assert code == 0, err.getvalue()
    with (tmp_path / 'sweep.csv').open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert [(float(r['speed_m_s']), int(r['seed'])) for r in rows] == [
        (6.0, 0), (6.0, 1), (8.0, 0), (8.0, 1)]
    assert {'scenario', 'road_class', 'sensor', 'passes', 'f1_hz', 'mac1'} <= set(rows[0])
    with (tmp_path / 'summary.csv').open() as f:
        summary = list(csv.DictReader(f))
    assert [int(s['drives']) for s in summary] == [2, 2]          # the two seeds pooled
    for s, speed in zip(summary, ('6.0', '8.0')):
        mine = [float(r['f1_error_pct']) for r in rows if r['speed_m_s'] == speed]
        assert float(s['f1_error_pct_mean']) == pytest.approx(sum(mine) / 2)
    for name in ('paper_mac_vs_speed.png', 'frequency_error.png'):
        assert (tmp_path / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert '4 of 4 drive(s) estimated' in out.getvalue()


@pytest.mark.parametrize('argv, words', [
    (['--seeds', '5-2'], ['5-2', 'FIRST <= LAST']),
    (['--passes', '0'], ['passes=0']),
    (['--workers', '0'], ['--workers=0', '>= 1']),
])
def test_bad_options_are_one_line(tmp_path, argv, words, capsys):
    err = io.StringIO()
    try:
        code = sweep_cli.main([*argv, '--out', str(tmp_path)], stdout=io.StringIO(),
                              stderr=err)
        text = err.getvalue()
    except SystemExit as exc:                 # argparse's own usage error
        code, text = exc.code, capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and all(w in text for w in words), text


def test_summary_pools_only_the_seeds():
    rows = [dict(dict.fromkeys(sweep.PARAMETERS), scenario='s', seed=i, modes=1, status='ok',
                 speed_m_s=v, f1_error_pct=e, mac1=m, paper_mac1=m)
            for i, (v, e, m) in enumerate([(6.0, 1.0, 0.9), (6.0, 3.0, 0.7), (8.0, -1.0, 1.0)])]
    s = sweep_report.summarise(rows)
    assert [(x['speed_m_s'], x['drives']) for x in s] == [(6.0, 2), (8.0, 1)]
    assert s[0]['f1_error_pct_mean'] == pytest.approx(2.0)
    assert s[0]['f1_error_pct_std'] == pytest.approx(1.0)
    assert s[0]['mac1_min'] == pytest.approx(0.7)
