"""
Soak benchmark: many passages through the live graph, nothing lost (``make bench``).

bridge_sim_node (``passes: N``) -> vehicle_sensor_node -> modeshape_estimator_node, as
separate processes on a private DDS domain (:class:`driveby_bringup.local_graph.LocalGraph`),
with the YAML files of the drive launch; the estimator exits by itself after
``max_passages: N``. A probe node counts the results on ``~/result`` and
``passages_estimated`` on ``/diagnostics``. Every second the resident memory (``VmRSS`` of
``/proc/<pid>/status``) of each of the three node processes is sampled.

Printed: passages published by the simulator / estimated / with gaps or warnings about
lost samples, the memory of each node after the first passage and its largest value later
(growth; a leak shows as growth that rises with N - the target is < 20 MB) and the wall
time. ``--passes N`` (default 100), ``--rtf`` (default 4: the
documented lossless pace of the chain is about 5 on an idle 2-core machine, the estimator
adds a subscriber), ``--scenario`` (default ``paper_8ms``: 5 s of 1 kHz samples per
passage, so 100 passages take ~2 minutes at factor 4). Nothing is asserted: the exit code
is 1 when a passage was lost or a node grew by 20 MB or more, so ``make bench`` shows it.
Once bridge_sim_node has exited, the soak waits at most ``--linger`` s (default 60) for a
new result or diagnostics count: an estimator still waiting for passages that never come
(lost) ends the run then, instead of at ``--timeout``. The simulator's achieved real-time
factor is printed, with the sensor node's input holds (back-pressure) and the load average.
``--busy K`` keeps K cores busy with other processes (``python3 -c 'while True: pass'``)
for the whole run: the chain then runs slower, and must still lose nothing.
"""
import argparse
import json
import os
import subprocess
import sys
import time

GROWTH_LIMIT_MB = 20.0
NODES = ('bridge_sim_node', 'vehicle_sensor_node', 'modeshape_estimator_node')


def rss_mb(pid):
    """Return the resident set size (MB) of ``pid`` from /proc, or None if it is gone."""
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as fh:
            for line in fh:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def start_busy(count):
    """Start ``count`` processes that each keep one core busy; return them."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(count)]


def stop_busy(procs):
    """Stop the processes of :func:`start_busy` (each by its own handle)."""
    for proc in procs:
        proc.kill()
        proc.wait()


def run(passes, rtf, scenario, timeout_s, linger_s=60.0):
    """Run the soak; return a dict of figures."""
    import rclpy
    from driveby_bringup.local_graph import config_file, LocalGraph
    from diagnostic_msgs.msg import DiagnosticArray
    from driveby_ros.qos import latched_qos
    from std_msgs.msg import String
    from driveby_ros.runtime import make_executor

    est = 'modeshape_estimator_node'
    drive_yaml = config_file('driveby_bringup', 'drive.yaml')
    results, estimated = [], [0]
    with LocalGraph() as graph:
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=graph.domain_id)
        node = rclpy.create_node('soak_probe', context=context)
        executor = make_executor(context)
        executor.add_node(node)

        def on_diag(msg):
            for s in msg.status:
                if s.name.startswith(est):
                    v = {kv.key: kv.value for kv in s.values}
                    estimated[0] = max(estimated[0], int(v.get('passages_estimated', 0)))

        node.create_subscription(String, f'/{est}/result',
                                 lambda m: results.append(json.loads(m.data)), latched_qos())
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 50)

        def spin(seconds):
            until = time.monotonic() + seconds
            while time.monotonic() < until:
                executor.spin_once(timeout_sec=0.01)
        try:
            graph.start('modeshape_estimator', est, name=est,
                        params_files=[config_file('driveby_bringup', 'estimator.yaml'),
                                      drive_yaml],
                        params={'max_passages': passes, 'reference': f'scenario:{scenario}'})
            graph.start('vehicle_sensor', 'vehicle_sensor_node', name='vehicle_sensor_node',
                        params_files=[config_file('driveby_bringup', 'vehicle_sensor.yaml'),
                                      drive_yaml])
            deadline = time.monotonic() + 60.0
            while not (node.count_subscribers('/vehicle/imu') >= 1
                       and node.count_publishers('/vehicle/imu') >= 1):
                if time.monotonic() > deadline:
                    raise RuntimeError('estimator / vehicle_sensor_node did not come up')
                spin(0.2)
            graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                        params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'),
                                      drive_yaml],
                        params={'scenario': scenario, 'passes': passes,
                                'real_time_factor': rtf})
            pids = {n: graph.processes[n].pid for n in NODES}
            first, peak = {}, {n: 0.0 for n in NODES}
            t_start = time.monotonic()
            t_first = None
            last_sample = 0.0
            deadline = t_start + timeout_s
            sim = graph.processes['bridge_sim_node']
            quiet_since, seen = None, None
            while graph.processes[est].returncode is None and time.monotonic() < deadline:
                spin(0.1)
                now = time.monotonic()
                if sim.returncode is not None:      # the simulator is done: results may stop
                    progress = (len(results), estimated[0])
                    if quiet_since is None or progress != seen:
                        quiet_since, seen = now, progress
                    elif now - quiet_since > linger_s:
                        break
                if now - last_sample >= 1.0:
                    last_sample = now
                    for n, pid in pids.items():
                        mb = rss_mb(pid)
                        if mb is None:
                            continue
                        if results and n not in first:
                            first[n] = mb
                        if n in first:
                            peak[n] = max(peak[n], mb)
                    if results and t_first is None:
                        t_first = now
            spin(1.0)
            wall_s = time.monotonic() - t_start
            code = graph.processes[est].returncode
            achieved = [ln.strip() for ln in sim.lines if 'achieved real-time factor' in ln]
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=context)
    # the sensor node logs its totals when it stops (the graph stopped it above)
    held = [ln.strip() for ln in graph.processes['vehicle_sensor_node'].lines
            if 'input held' in ln]
    gaps = sum(1 for r in results if r['passage']['gaps'])
    lossy = sum(1 for r in results
                if any('gap' in w or 'non-finite' in w for w in r['warnings']))
    return {'passes': passes, 'results': len(results), 'estimated': estimated[0],
            'with_gaps': gaps, 'with_loss_warnings': lossy, 'first_mb': first, 'peak_mb': peak,
            'wall_s': wall_s, 'estimator_exit': code,
            'simulator': achieved[-1].split(']: ')[-1] if achieved else 'no final line',
            'sensor': held[-1].split(']: ')[-1] if held else 'input never held'}


def main(argv=None):
    """Run the soak and print its figures; return 1 if something was lost or leaked."""
    parser = argparse.ArgumentParser(prog='bench_soak', description=__doc__.splitlines()[0])
    parser.add_argument('--passes', type=int, default=100)
    parser.add_argument('--rtf', type=float, default=4.0)
    parser.add_argument('--scenario', default='paper_8ms')
    parser.add_argument('--timeout', type=float, default=1800.0, help='wall-clock limit, s')
    parser.add_argument('--linger', type=float, default=60.0,
                        help='wait for a new result after the simulator exited, s')
    parser.add_argument('--busy', type=int, default=0, metavar='K',
                        help='keep K cores busy with other processes during the run')
    args = parser.parse_args([] if argv is None else argv)
    load_before = os.getloadavg()[0]
    busy = start_busy(args.busy)
    try:
        f = run(args.passes, args.rtf, args.scenario, args.timeout, args.linger)
        load_after = os.getloadavg()[0]
    finally:
        stop_busy(busy)
    print(f'soak: {args.passes} passes of {args.scenario} at real_time_factor {args.rtf:g} '
          f'({args.busy} core(s) kept busy; load average {load_before:.2f} before, '
          f'{load_after:.2f} at the end): '
          f'{f["results"]} results received, passages_estimated {f["estimated"]}, '
          f'{f["with_gaps"]} with gaps, {f["with_loss_warnings"]} with loss warnings; '
          f'estimator exit code {f["estimator_exit"]}; wall {f["wall_s"]:.1f} s')
    print(f'  bridge_sim_node: {f["simulator"]}')
    print(f'  vehicle_sensor_node: {f["sensor"]}')
    worst = 0.0
    for n in NODES:
        a, b = f['first_mb'].get(n), f['peak_mb'].get(n)
        if a is None:
            print(f'  {n:26s} VmRSS not sampled (no passage finished)')
            continue
        worst = max(worst, b - a)
        print(f'  {n:26s} VmRSS after passage 1 {a:7.1f} MB, peak later {b:7.1f} MB, '
              f'growth {b - a:+6.1f} MB (limit {GROWTH_LIMIT_MB:g})')
    ok = (f['results'] == args.passes and f['with_gaps'] == 0 and worst < GROWTH_LIMIT_MB)
    print(f'  ratio estimated / passes = {f["results"] / max(args.passes, 1):.3f}; '
          f'{"nothing lost" if ok else "LOSS OR GROWTH"}')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
