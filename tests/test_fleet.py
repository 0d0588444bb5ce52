"""
Batch replay and the task engine on a real Dask ``LocalCluster`` (2 worker processes).

The parallel run must give the serial run's table and documents byte for byte, report a
bag that cannot be used as an error document without stopping the others, and survive a
worker process that dies in the middle of a task (its task is rerun elsewhere). A
many-passage combination on the cluster must give the serial one's output while only
partial results, never the passages' samples, come back to the client.
"""
import io
import json
import os
from pathlib import Path
import sys
from typing import NamedTuple

import cloudpickle
from driveby_common.engine import auto_batch, CaseError, dask_client, EngineError, map_cases
from modeshape_estimator import replay_cli
from modeshape_estimator.fleet import replay_fleet, ReplayError, ReplayOptions
from modeshape_estimator.multipass import combine_passages, MultiPassConfig, RemotePassage
from modeshape_estimator.multipass_components import spectrum_length
from modeshape_estimator.multipass_partials import DaskStages, LocalStages
from modeshape_estimator.passage import Passage
from modeshape_estimator.pipeline import EstimatorConfig
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
BAGS = ('paper_8ms', 'paper_rough_a', 'paper_traffic')

# the helpers below are sent to the workers by value (this test module is not importable)
cloudpickle.register_pickle_by_value(sys.modules[__name__])


@pytest.fixture(scope='module')
def client():
    """A client of a local cluster of 2 single-threaded worker processes (the engine's)."""
    with dask_client(workers=2) as c:
        yield c


@pytest.fixture(scope='module')
def fleet(tmp_path_factory):
    """A fleet folder: three recorded drives and one bag whose storage is not readable."""
    root = tmp_path_factory.mktemp('fleet')
    for name in BAGS:
        (root / name).symlink_to(ROOT / 'bags' / name)
    broken = root / 'zz_broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    return root


@pytest.fixture(scope='module')
def traffic_fleet(tmp_path_factory):
    """Three drives of two passes over the damped bridge under random traffic; a broken bag."""
    from bridge_sim import simulate_cli
    from bridge_sim.scenario import load_scenario
    root = tmp_path_factory.mktemp('traffic')
    for i in range(3):
        scenario = load_scenario('paper_damped_traffic', seed=i)
        sensor = simulate_cli.load_sensor(None, seed=i)
        drive = simulate_cli.simulate_drive(scenario, sensor, passes=2)
        simulate_cli.write_drive(root / f'traffic_{i}', drive, scenario.to_yaml(), sensor,
                                 truth=False)
    broken = root / 'zz_broken'
    broken.mkdir()
    (broken / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    return root


def _replay(argv):
    out, err = io.StringIO(), io.StringIO()
    code = replay_cli.main([str(a) for a in argv], stdout=out, stderr=err)
    return code, out.getvalue(), err.getvalue()


def test_parallel_replay_of_a_folder_equals_the_serial_run(fleet, tmp_path):
    code, out, err = _replay([fleet, '--json', tmp_path / 'serial.json'])
    code_p, out_p, err_p = _replay([fleet, '--workers', 2, '--batch', 2,
                                    '--json', tmp_path / 'par.json'])
    assert (code, out, err) == (code_p, out_p, err_p)
    assert (tmp_path / 'serial.json').read_bytes() == (tmp_path / 'par.json').read_bytes()
    # the broken bag is one line on stderr and one error document, the passage of the rough
    # road that has no clear peak (bags/README.md) another; the others are estimated
    assert code == 0
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('replay: error: ') and 'zz_broken' in err
    docs = json.loads((tmp_path / 'serial.json').read_text())
    estimated = [d for d in docs if d['modes']]
    assert [Path(d['passage']['source']).name for d in estimated] == [BAGS[0], BAGS[2]]
    failed = {Path(d['passage']['source']).name: d['error'] for d in docs if d.get('error')}
    assert sorted(failed) == ['paper_rough_a', 'zz_broken']
    assert failed['paper_rough_a'].startswith('not estimated: no spectral peak')
    assert failed['zz_broken'] in lines[0]


def test_combine_on_a_running_cluster_equals_the_serial_combination(fleet, client, tmp_path):
    bags = [fleet / 'paper_traffic'] * 3
    code, out, err = _replay([*bags, '--combine', '--modes', 1, '--json', tmp_path / 's.json'])
    assert code == 0, err
    code_p, out_p, _ = _replay([*bags, '--combine', '--modes', 1, '--scheduler',
                                client.scheduler.address, '--json', tmp_path / 'p.json'])
    assert code_p == 0 and out_p == out
    assert (tmp_path / 's.json').read_bytes() == (tmp_path / 'p.json').read_bytes()
    assert json.loads((tmp_path / 's.json').read_text())['n_passages'] == 3


def test_combine_on_two_workers_equals_the_serial_combination(traffic_fleet, tmp_path):
    code, out, err = _replay([traffic_fleet, '--combine', '--json', tmp_path / 's.json'])
    code_p, out_p, err_p = _replay([traffic_fleet, '--combine', '--workers', 2,
                                    '--json', tmp_path / 'p.json'])
    assert (code, out, err) == (code_p, out_p, err_p)
    assert (tmp_path / 's.json').read_bytes() == (tmp_path / 'p.json').read_bytes()
    # the broken bag is reported and the six passages of the others are combined
    assert code == 0 and err.count('replay: error: ') == 1 and 'zz_broken' in err
    doc = json.loads((tmp_path / 's.json').read_text())
    assert doc['n_passages'] == 6 and len(doc['passage_ids']) == 6
    # the FE mode 1 of the damped bridge (paper Eq. 39 measure), from six passages only
    assert doc['modes'][0]['mode'] == 1 and doc['modes'][0]['paper_mac'] > 0.9


def _walk(value):
    """Yield ``value`` and everything it holds (sequences, mappings, object attributes)."""
    yield value
    if isinstance(value, (list, tuple)):
        items = value
    elif isinstance(value, dict):
        items = list(value.values())
    elif hasattr(value, '__dict__') and not isinstance(value, type):
        items = list(vars(value).values())
    else:
        return
    for item in items:
        yield from _walk(item)


def test_combine_on_a_cluster_brings_back_partials_not_samples(traffic_fleet, client,
                                                               monkeypatch):
    from distributed import Client
    bags = replay_cli.expand_bags([traffic_fleet])
    cfg = MultiPassConfig(bootstrap=20)
    received = []
    gather = Client._gather

    async def spy(self, futures, *args, **kwargs):
        """Client._gather: what every result and gather of the client fetches."""
        got = await gather(self, futures, *args, **kwargs)
        received.append(got)
        return got

    monkeypatch.setattr(Client, '_gather', spy)
    remote = replay_fleet(bags, ReplayOptions(), EstimatorConfig(), each=False,
                          client=client, progress=False)
    handles = [p for o in remote for p in o.passages]
    assert len(handles) == 6 and all(isinstance(p, RemotePassage) for p in handles)
    on_cluster = combine_passages(handles, cfg).to_dict()
    monkeypatch.undo()
    local = replay_fleet(bags, ReplayOptions(), EstimatorConfig(), each=False, progress=False)
    passages = [p for o in local for p in o.passages]
    assert on_cluster == combine_passages(passages, cfg).to_dict()
    # no passage and no array of a record's length came back, only partial results
    objects = list(_walk(received))
    assert not any(isinstance(x, Passage) for x in objects)
    records = {p.accel_m_s2.size for p in passages}
    assert not any(isinstance(x, np.ndarray) and x.size in records for x in objects)
    sample_bytes = sum(a.nbytes for p in passages
                       for a in (p.accel_m_s2, p.chainage_m, p.speed_m_s))
    got_bytes = len(cloudpickle.dumps(received))
    # all of it but the one summed power spectrum (half the FFT length, float64) is small
    n_max = max(p.exit_index - p.entry_index for p in passages)
    spectrum_bytes = 8 * (spectrum_length(n_max) // 2 + 1)
    assert got_bytes - spectrum_bytes < 0.02 * sample_bytes, (got_bytes, sample_bytes)


class _Holder(NamedTuple):
    """What holds passages on a worker (a bag's outcome); here numbers stand for them."""

    passages: tuple


def _value(p):
    return p


def _add(acc, x):
    return x if acc is None else acc + x


def test_dask_stages_sum_in_passage_order_as_the_serial_loop(client):
    """Floating sums depend on their order: the cluster's must be the loop's, exactly."""
    rng = np.random.default_rng(3)
    values = list(rng.standard_normal(100) * 10.0 ** rng.integers(-8, 17, 100))
    # holders of 1 to 4 consecutive values, more of them than one fold task takes
    ends = [int(e) for e in np.cumsum(rng.integers(1, 5, 100)) if e < 100] + [100]
    spans = list(zip([0] + ends[:-1], ends))
    holders = client.scatter([_Holder(tuple(values[a:b])) for a, b in spans])
    handles = [RemotePassage(h, j, None) for h, (a, b) in zip(holders, spans)
               for j in range(b - a)]
    stages = DaskStages(client)
    mapped = stages.map(_value, handles)
    assert stages.gather(mapped) == values
    (got,) = stages.gather([stages.fold(_add, mapped)])
    want = LocalStages().fold(_add, values)
    loop = 0.0
    for v in values:
        loop += v
    assert got == want == loop
    assert sum(sorted(values)) != loop             # another order gives other bits here


def test_cut_for_a_combination_needs_an_open_client(fleet):
    with pytest.raises(ReplayError, match='workers=2.*open client='):
        replay_fleet([fleet / 'paper_8ms'], ReplayOptions(), EstimatorConfig(), each=False,
                     workers=2)


def test_fleet_outcomes_follow_the_bag_order_with_a_progress_bar(fleet, client):
    bags = [fleet / 'zz_broken', fleet / 'paper_8ms', fleet / 'missing', fleet / 'paper_8ms']
    bar = io.StringIO()
    config = EstimatorConfig(modes=2)
    got = replay_fleet(bags, ReplayOptions(reference='none'), config, client=client,
                       progress=bar)
    assert [o.path for o in got] == [str(b) for b in bags]
    assert [o.error is None for o in got] == [False, True, False, True]
    assert 'missing' in got[2].error
    assert got[1].rows == got[3].rows and len(got[1].results) == 1
    assert all(m.mac is None for m in got[1].results[0].modes)
    assert bar.getvalue().rstrip().splitlines()[-1].split('] ')[1].startswith('4/4')


def _square_or_fail(x):
    if x < 0:
        msg = f'x={x} must be >= 0'
        raise ValueError(msg)
    return x * x


def test_map_cases_keeps_the_order_and_reports_a_failing_case(client):
    cases = list(range(20)) + [-3] + list(range(20, 25))
    got = map_cases(_square_or_fail, cases, client=client, errors='capture')
    assert got[:20] == [x * x for x in range(20)] and got[21:] == [x * x for x in range(20, 25)]
    assert got[20] == CaseError(20, 'ValueError', 'x=-3 must be >= 0')
    assert map_cases(_square_or_fail, cases, errors='capture') == got        # serial loop
    assert map_cases(_square_or_fail, cases, client=client, errors='capture', batch=4) == got
    with pytest.raises(ValueError, match='x=-3'):
        map_cases(_square_or_fail, cases, client=client)


def test_auto_batch_keeps_every_worker_busy_to_the_end():
    for n_cases in (0, 1, 31, 32, 200, 1000, 10 ** 6):
        for n_workers in (1, 2, 100):
            b = auto_batch(n_cases, n_workers)
            tasks = -(-n_cases // b)
            assert 1 <= b <= 50
            # never fewer than 16 tasks a worker while batching; one case a task otherwise
            assert b == 1 or tasks >= 16 * n_workers
    got = map_cases(_square_or_fail, list(range(100)), workers=None)
    assert got == [x * x for x in range(100)]


def test_results_without_spectra_give_the_same_documents(fleet):
    bags = [fleet / 'paper_8ms']
    kept = replay_fleet(bags, ReplayOptions(), EstimatorConfig(), progress=False)
    light = replay_fleet(bags, ReplayOptions(), EstimatorConfig(), progress=False,
                         keep_spectra=False)
    assert kept[0].results[0].spectrum is not None and light[0].results[0].spectrum is None
    assert [r.to_dict() for r in kept[0].results] == [r.to_dict() for r in light[0].results]


def _die_once(case):
    """Kill the worker process the first time case 1 runs (a marker file remembers)."""
    marker, x = case
    if x == 1 and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()))
        os._exit(1)
    return x + 100, os.getpid()


def test_a_killed_workers_task_is_rerun(client, tmp_path):
    marker = str(tmp_path / 'killed')
    got = map_cases(_die_once, [(marker, x) for x in range(6)], client=client, batch=2)
    assert [v for v, _ in got] == [100, 101, 102, 103, 104, 105]
    killed_pid = int(Path(marker).read_text())
    assert got[1][1] != killed_pid               # case 1 finished in another process


@pytest.mark.parametrize('kwargs, words', [
    (dict(workers=0), ['workers=0', '>= 1']),
    (dict(workers=2, scheduler='tcp://127.0.0.1:8786'), ['one of', 'workers, scheduler']),
    (dict(errors='ignore'), ["errors='ignore'", 'raise']),
    (dict(retries=-1), ['retries=-1', '>= 0']),
    (dict(batch=0), ['batch=0', '>= 1']),
])
def test_bad_engine_options_name_the_value(kwargs, words):
    with pytest.raises(EngineError) as info:
        map_cases(abs, [1], **kwargs)
    assert all(w in str(info.value) for w in words), info.value


def test_bad_workers_flag_is_one_line(fleet):
    code, _, err = _replay([fleet / 'paper_8ms', '--workers', 0])
    assert code == 2 and err.strip() == 'replay: error: --workers=0 must be >= 1 (worker ' \
        'processes)'
