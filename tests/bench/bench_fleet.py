"""
Benchmark of fleet replay and of a drive sweep on Dask, serial and parallel in one run.

Replay: a folder of ``--bags`` simulated drives (default 200, one passage each) replayed
serially in this process and on a 2-worker ``LocalCluster`` (batch 1 and the default
batch), in alternating pairs; goal >= 1.7x on 2 cores for the median pair.
Printed: per-passage cost, the scheduler overhead per task (empty tasks on the same
cluster), the cluster start-up, and the machine's load (it may be shared).
Combine: ``--combine-bags`` drives of two passes each over the damped bridge under random
traffic (default 8, 16 passages) cut and combined by ``replay --combine``'s path, serially
and on the same cluster (the passages stay on the workers): wall times, ratio, and the
bytes that reach the client against the passages' raw sample bytes.
Sweep: ``--drives`` drives (default 100; ``--drives 1000`` for the full size) of a Monte
Carlo over speed and sensor on the same cluster: wall time, drives/s, mean task cost, the
peak memory of each worker, and the projection to a 100-core cluster from the measured
task cost and overhead. Run with ``make bench`` or
``ros2_ws/run.sh python tests/bench/bench_fleet.py [--bags N] [--combine-bags N]
[--drives N]``.
"""
import argparse
import functools
import importlib
import os
from pathlib import Path
import resource
import tempfile
import time

GOAL_SPEEDUP = 1.7
REPEATS = 3
WORKERS = 2
CORES_PROJECTED = 100


def make_fleet(root, n):
    """Write ``n`` drives of the paper's bridge (8-10 m/s, default sensor, own seeds)."""
    from bridge_sim import simulate_cli
    from bridge_sim.scenario import load_scenario
    paths = []
    for i in range(n):
        scenario = load_scenario('paper_8ms', speed_m_s=8.0 + 2.0 * (i % 5) / 5, seed=i)
        sensor = simulate_cli.load_sensor(None, seed=i)
        drive = simulate_cli.simulate_drive(scenario, sensor)
        paths.append(simulate_cli.write_drive(root / f'drive_{i:04d}', drive,
                                              scenario.to_yaml(), sensor, truth=False))
    return paths


def _noop(case):
    return case


def _peak_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _cpu_s():
    return time.process_time()


def _worker_cpu_s(client):
    """Sum of the CPU time the worker processes have used so far, s."""
    return sum(client.run(_cpu_s).values())


def _load():
    return ', '.join(f'{v:.2f}' for v in os.getloadavg())


def _warm(client):
    """Import the estimator and the sweep on every worker (not timed)."""
    for name in ('modeshape_estimator.fleet', 'driveby_studies.sweep'):
        client.run(importlib.import_module, name)


def _comparable(outcomes):
    return [(o.path, o.rows, o.notes, o.error, [r.to_dict() for r in o.results])
            for o in outcomes]


def overhead_per_task_s(client, n, batch=1):
    """Wall time per empty case of ``n`` on the cluster (submission, scheduling, gather)."""
    from driveby_common.engine import map_cases
    t0 = time.perf_counter()
    map_cases(_noop, range(n), client=client, progress=False, batch=batch)
    return (time.perf_counter() - t0) / n


def _spin(seconds):
    t0, c0 = time.perf_counter(), time.process_time()
    while time.perf_counter() - t0 < seconds:
        pass
    return time.process_time() - c0


def cpu_available(seconds=2.0):
    """CPU seconds per second that 1 and 2 busy processes get now (the shared machine)."""
    from concurrent.futures import ProcessPoolExecutor
    with ProcessPoolExecutor(2) as pool:
        one = pool.submit(_spin, seconds).result() / seconds
        two = sum(f.result() for f in [pool.submit(_spin, seconds) for _ in range(2)])
    return one, two / seconds


def bench_replay(client, root, n_bags):
    """Time the serial and the cluster replay of the fleet folder; return their ratio."""
    from driveby_common.engine import auto_batch
    from modeshape_estimator import fleet
    from modeshape_estimator.fleet import ReplayOptions
    from modeshape_estimator.pipeline import EstimatorConfig
    from modeshape_estimator.replay_cli import expand_bags
    t0 = time.perf_counter()
    make_fleet(root, n_bags)
    print(f'fleet of {n_bags} bags written in {time.perf_counter() - t0:.1f} s')
    bags = expand_bags([root])
    options, config = ReplayOptions(), EstimatorConfig()
    # as ``replay`` without --plots: the results come back without their spectra
    replay_fleet = functools.partial(fleet.replay_fleet, keep_spectra=False)
    replay_fleet(bags[:2], options, config, progress=False)          # warm this process
    replay_fleet(bags[:2 * WORKERS], options, config, client=client, progress=False)
    print(f'load average before: {_load()}')

    def timed(batch=False):
        w0, c0, t0 = _worker_cpu_s(client), time.process_time(), time.perf_counter()
        kw = {} if batch is False else dict(client=client, batch=batch)
        got = replay_fleet(bags, options, config, progress=False, **kw)
        return (got, time.perf_counter() - t0, time.process_time() - c0,
                _worker_cpu_s(client) - w0)

    # serial and parallel alternate, pair by pair: the machine's speed drifts between runs
    pairs, runs = [], {}
    for rep in range(REPEATS):
        serial, t_serial, cpu_serial, _ = timed()
        for batch in ((1, None) if rep == 0 else (None,)):
            got, t_par, cpu_client, cpu_workers = timed(batch)
            runs[batch] = (t_serial, t_par, cpu_client, cpu_workers,
                           _comparable(got) == _comparable(serial))
        pairs.append((t_serial, runs[None][1]))
    print(f'load average after: {_load()}')
    passages = sum(len(o.results) for o in serial)
    over = overhead_per_task_s(client, n_bags)
    print(f'replay {n_bags} bags ({passages} passages estimated)')
    print(f'  serial            {t_serial:8.2f} s   {1e3 * t_serial / n_bags:7.1f} ms/passage   '
          f'CPU {cpu_serial:.2f} s ({cpu_serial / t_serial:.2f} of 1 core obtained)')
    for batch, (t_ser, t_par, cpu_client, cpu_workers, same) in runs.items():
        name = f'batch {batch}' if batch else f'batch auto ({auto_batch(n_bags, WORKERS)})'
        print(f'  {WORKERS} workers, {name:<15} {t_par:6.2f} s   '
              f'{1e3 * t_par / n_bags:7.1f} ms/passage   speed-up {t_ser / t_par:.2f} x; '
              f'results identical: {same}')
        print(f'      CPU: workers {cpu_workers:.2f} s + client/scheduler {cpu_client:.2f} s; '
              f'workers obtained {cpu_workers / t_par:.2f} of {WORKERS} cores')
    ratios = sorted(ts / tp for ts, tp in pairs)
    ratio = ratios[len(ratios) // 2]
    print(f'  default (auto batch), {REPEATS} alternating serial/parallel pairs: speed-ups '
          f'{", ".join(f"{r:.2f}" for r in ratios)} x, median {ratio:.2f} x (goal >= '
          f'{GOAL_SPEEDUP} x: {"met" if ratio >= GOAL_SPEEDUP else "NOT met"})')
    print(f'  scheduler overhead {1e3 * over:7.2f} ms/task (empty tasks), '
          f'{100 * over * n_bags / runs[1][1]:.1f} % of the batch-1 parallel wall time')
    return ratio


def make_traffic_fleet(root, n):
    """Write ``n`` drives of two passes of ``paper_damped_traffic`` (own seeds)."""
    from bridge_sim import simulate_cli
    from bridge_sim.scenario import load_scenario
    for i in range(n):
        scenario = load_scenario('paper_damped_traffic', seed=i)
        sensor = simulate_cli.load_sensor(None, seed=i)
        drive = simulate_cli.simulate_drive(scenario, sensor, passes=2)
        simulate_cli.write_drive(root / f'traffic_{i:03d}', drive, scenario.to_yaml(), sensor,
                                 truth=False)


def _combined(bags, client):
    """Cut the bags and combine their passages as ``replay --combine`` does; the result."""
    from modeshape_estimator import fleet
    from modeshape_estimator.multipass import combine_passages, MultiPassConfig
    from modeshape_estimator.pipeline import EstimatorConfig
    outcomes = fleet.replay_fleet(bags, fleet.ReplayOptions(), EstimatorConfig(), each=False,
                                  client=client, progress=False)
    passages = [p for o in outcomes for p in o.passages]
    return combine_passages(passages, MultiPassConfig(), outcomes[0].reference), passages


class _Received:
    """Count what the client fetches from the cluster (``Client._gather``), pickled bytes."""

    def __enter__(self):
        import cloudpickle
        from distributed import Client
        self.bytes, self._orig = 0, Client._gather
        orig = self._orig

        async def spy(client, futures, *args, **kwargs):
            got = await orig(client, futures, *args, **kwargs)
            self.bytes += len(cloudpickle.dumps(got))
            return got

        Client._gather = spy
        return self

    def __exit__(self, *exc):
        from distributed import Client
        Client._gather = self._orig


def bench_combine(client, root, n_bags):
    """Time the serial and the cluster combination of a traffic fleet; bytes to the client."""
    from modeshape_estimator.replay_cli import expand_bags
    t0 = time.perf_counter()
    make_traffic_fleet(root, n_bags)
    print(f'traffic fleet of {n_bags} bags written in {time.perf_counter() - t0:.1f} s')
    bags = expand_bags([root])
    _combined(bags[:3], None)                         # warm this process and the workers
    _combined(bags[:3], client)
    print(f'load average before: {_load()}')
    c0, t0 = time.process_time(), time.perf_counter()
    serial, passages = _combined(bags, None)
    t_serial, cpu_serial = time.perf_counter() - t0, time.process_time() - c0
    with _Received() as received:
        w0, c0, t0 = _worker_cpu_s(client), time.process_time(), time.perf_counter()
        parallel, _ = _combined(bags, client)
        t_par, cpu_client = time.perf_counter() - t0, time.process_time() - c0
        cpu_workers = _worker_cpu_s(client) - w0
    print(f'load average after: {_load()}')
    raw = sum(a.nbytes for p in passages for a in (p.accel_m_s2, p.chainage_m, p.speed_m_s))
    same = parallel.to_dict() == serial.to_dict()
    print(f'combine {len(passages)} traffic passages ({n_bags} bags, read, cut and combined)')
    print(f'  serial            {t_serial:8.2f} s   CPU {cpu_serial:.2f} s')
    print(f'  {WORKERS} workers         {t_par:8.2f} s   speed-up {t_serial / t_par:.2f} x; '
          f'results identical: {same}')
    print(f'      CPU: workers {cpu_workers:.2f} s + client/scheduler {cpu_client:.2f} s '
          f'(serial {cpu_serial:.2f} s); workers obtained {cpu_workers / t_par:.2f} of '
          f'{WORKERS} cores')
    print(f'  to the client     {received.bytes / 1e6:8.3f} MB against {raw / 1e6:.3f} MB of raw '
          f'samples in the passages ({received.bytes / raw:.3f} of them)')
    return t_serial / t_par


def bench_sweep(client, n_drives):
    """Monte Carlo sweep of ``n_drives`` on the cluster; wall, drives/s, memory, projection."""
    from driveby_studies import sweep
    cases = sweep.monte_carlo_cases({'speed_m_s': [6.0, 12.0], 'sensor': ['default', 'ideal']},
                                    n_drives, seed=1, base=sweep.DriveCase(modes=2))
    sweep.run_sweep(cases[:2 * WORKERS], client=client, progress=False)     # warm
    client.run(lambda: None)
    print(f'load average before: {_load()}')
    t0 = time.perf_counter()
    rows = sweep.run_sweep(cases, client=client, progress=False)
    wall = time.perf_counter() - t0
    print(f'load average after: {_load()}')
    ok = sum(r['status'] == 'ok' for r in rows)
    cost = sum(r['task_s'] for r in rows) / len(rows)
    over = overhead_per_task_s(client, n_drives)
    over_10 = overhead_per_task_s(client, n_drives, batch=10)
    rss = client.run(_peak_rss_mb)
    projected = n_drives * cost / CORES_PROJECTED + n_drives * over
    projected_10 = n_drives * cost / CORES_PROJECTED + n_drives * over_10
    print(f'sweep {n_drives} drives on {WORKERS} workers ({ok} estimated)')
    print(f'  wall              {wall:8.2f} s   {n_drives / wall:7.2f} drives/s')
    print(f'  task cost         {1e3 * cost:8.1f} ms/drive (mean, measured in the task)')
    print(f'  overhead          {1e3 * over:8.2f} ms/task (empty tasks)')
    print(f'  worker peak RSS   {max(rss.values()):8.1f} MB (max over {len(rss)} workers; '
          f'goal < 1024 MB)')
    print(f'  projection to {CORES_PROJECTED} cores: {projected:.2f} s '
          f'({n_drives / projected:.0f} drives/s) = drives x cost / cores + drives x '
          f'overhead (a single scheduler dispatches the tasks one by one)')
    print(f'  with --batch 10   overhead {1e3 * over_10:.2f} ms/drive -> projection '
          f'{projected_10:.2f} s ({n_drives / projected_10:.0f} drives/s)')


def main():
    """Run both benchmarks on one 2-worker local cluster; print figures and ratios."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--bags', type=int, default=200, help='bags of the replay (default 200)')
    p.add_argument('--combine-bags', type=int, default=8,
                   help='traffic drives of two passes for the combination (default 8)')
    p.add_argument('--drives', type=int, default=100, help='drives of the sweep (default 100)')
    args = p.parse_args()
    from driveby_common.engine import dask_client
    print(f'cpus: {os.cpu_count()}, load average: {_load()}')
    one, two = cpu_available()
    print(f'CPU obtained now: 1 busy process {one:.2f} cpu-s/s, 2 busy processes {two:.2f} '
          f'cpu-s/s together: the best speed-up 2 workers can reach now is {two / one:.2f} x')
    t0 = time.perf_counter()
    with dask_client(workers=WORKERS) as client:        # the cluster replay --workers starts
        print(f'cluster of {WORKERS} workers started in {time.perf_counter() - t0:.2f} s')
        _warm(client)
        with tempfile.TemporaryDirectory() as tmp:
            for name in ('replay', 'combine'):
                (Path(tmp) / name).mkdir()
            bench_replay(client, Path(tmp) / 'replay', args.bags)
            bench_combine(client, Path(tmp) / 'combine', args.combine_bags)
        bench_sweep(client, args.drives)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
