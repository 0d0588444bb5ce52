"""Benchmark: highest lossless real-time factor of the live graph (``make bench``).

bridge_sim_node -> vehicle_sensor_node -> a probe, as separate processes on a private DDS
domain (:class:`driveby_bringup.local_graph.LocalGraph`), with the YAML files of the drive launch
(``bridge_sim.yaml``, ``vehicle_sensor.yaml``, ``drive.yaml``: vehicle_sensor_node's QoS depth
5000). One paper passage (2 m/s, 40 m with approach and exit: 20,001 samples of 1 ms) is
published at increasing ``real_time_factor``; the probe (raw subscription, depth 200,000, so
it never loses anything itself) counts the /vehicle/imu messages and the gaps in their stamps
(intervals other than 1 ms). A run is lossless when every one of bridge_sim's samples came
out (the default sensor keeps every 1 kHz sample) with no gap.

Printed per run: messages out / in, gaps, the achieved factor (sim span / wall span of the
received stamps; bridge_sim slows down rather than drops when it cannot keep up), and the CPU
time of vehicle_sensor_node and bridge_sim_node per simulated second (``/proc``; 1.0 = a
whole core at factor 1, so 1 / that is the factor one core would sustain). The node under
test is the current one and the one of commit :data:`BASELINE_COMMIT` (read with ``git
show`` and started as a script with the same arguments); the ratio of their highest lossless
factors is printed. First, bridge_sim_node's CPU cost of publishing every sample at its
own millisecond against batches of 10 (``publish_period_s`` 0.001 against 0.01) is printed
with its ratio. Timings depend on the load of the 2 cores; nothing is asserted.
"""
from pathlib import Path
import subprocess
import sys
import tempfile
import threading
import time

BASELINE_COMMIT = 'c223323'
"""The last commit with the per-message vehicle_sensor_node (SingleThreadedExecutor)."""
BASELINE_PATH = 'src/vehicle_sensor/vehicle_sensor/node.py'
RTFS = {'baseline': (2.0, 3.0, 4.0, 6.0), 'current': (4.0, 8.0, 16.0)}
"""Factors tried in order for each node; a node's series stops at its first lossy run."""
REPO = Path(__file__).resolve().parents[2]


def _cpu_s(pid):
    """Return user + system CPU seconds of process ``pid`` (0.0 if it is gone)."""
    import os
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as fh:
            fields = fh.read().rsplit(')', 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _start_script(graph, name, script, args):
    """Start ``python script`` as a process of ``graph`` (stopped and cleaned up with it)."""
    from driveby_bringup.local_graph import GraphProcess

    argv = [sys.executable, str(script), *args]
    popen = subprocess.Popen(argv, env=graph.env, stdin=subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                             start_new_session=True, text=True, bufsize=1)
    proc = GraphProcess(name, argv, popen, graph.log_dir / f'{name}.log')

    def pump():
        for line in popen.stdout:
            proc.lines.append(line)

    proc._reader = threading.Thread(target=pump, daemon=True)
    proc._reader.start()
    graph.processes[name] = proc
    return proc


def _baseline_script(folder):
    """Write the baseline node module to ``folder``; return its path (None without git)."""
    try:
        text = subprocess.run(['git', '-C', str(REPO), 'show',
                               f'{BASELINE_COMMIT}:{BASELINE_PATH}'], check=True,
                              capture_output=True, text=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    path = Path(folder) / 'baseline_vehicle_sensor_node.py'
    path.write_text(text)
    return path


def run_once(rtf, baseline_script=None, sim_params=None):
    """Run one passage at ``rtf`` (extra bridge_sim parameters); return the figures."""
    import numpy as np
    import rclpy
    from rclpy.event_handler import SubscriptionEventCallbacks
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu

    from driveby_bringup.local_graph import config_file, LocalGraph, ros_args
    from driveby_common.drive_bag import decode_messages, IMU_TYPE
    from driveby_ros.runtime import make_executor

    sensor_yaml = config_file('driveby_bringup', 'vehicle_sensor.yaml')
    drive_yaml = config_file('driveby_bringup', 'drive.yaml')
    with LocalGraph() as graph:
        ctx = rclpy.Context()
        rclpy.init(context=ctx, domain_id=graph.domain_id)
        probe = rclpy.create_node('bench_probe', context=ctx)
        raw = []
        qos = QoSProfile(depth=200_000, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST)
        matched = []
        sub = probe.create_subscription(
            Imu, '/vehicle/imu', raw.append, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(
                matched=lambda info: matched.append(info.current_count)))
        executor = make_executor(ctx)
        executor.add_node(probe)
        try:
            if baseline_script is None:
                sensor = graph.start('vehicle_sensor', 'vehicle_sensor_node',
                                     name='vehicle_sensor_node',
                                     params_files=[sensor_yaml, drive_yaml])
            else:
                sensor = _start_script(graph, 'vehicle_sensor_node', baseline_script, ros_args(
                    node_name='vehicle_sensor_node', params_files=[sensor_yaml, drive_yaml]))
            deadline = time.monotonic() + 30.0       # the probe matches the node's writer
            while not (matched and matched[-1] > 0) and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
                graph.check_alive('vehicle_sensor_node')
            sim = graph.start('bridge_sim', 'bridge_sim_node', name='bridge_sim_node',
                              params_files=[config_file('driveby_bringup', 'bridge_sim.yaml'),
                                            drive_yaml],
                              params=dict({'real_time_factor': float(rtf), 'settle_s': 1.0},
                                          **(sim_params or {})))
            deadline = time.monotonic() + 60.0
            cpu0, cpu1, sampled = None, [0.0, 0.0], 0.0
            arrival, seen = [], 0          # wall time of the first and the last arrival
            while sim.returncode is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
                if arrival and len(raw) != seen:
                    seen, arrival[-1] = len(raw), time.monotonic()
                if cpu0 is None and raw:
                    cpu0 = (_cpu_s(sensor.pid), _cpu_s(sim.pid))
                    arrival = [time.monotonic()] * 2
                if time.monotonic() - sampled > 0.1:      # bridge_sim's last reading
                    sampled = time.monotonic()
                    cpu1[1] = _cpu_s(sim.pid) or cpu1[1]
                if sensor.returncode is not None:
                    break
            # drain: until nothing new arrived for 1 s
            last_n, quiet_since = -1, time.monotonic()
            while time.monotonic() - quiet_since < 1.0:
                executor.spin_once(timeout_sec=0.01)
                if len(raw) != last_n:
                    last_n, quiet_since = len(raw), time.monotonic()
                    if arrival and last_n != seen:
                        arrival[-1] = quiet_since
            cpu1[0] = _cpu_s(sensor.pid)
            done = [ln for ln in sim.lines if 'Imu messages published' in ln]
            n_in = int(done[-1].split('pass(es), ')[1].split()[0]) if done else -1
        finally:
            probe.destroy_subscription(sub)
            executor.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown(context=ctx)
    t_ns = decode_messages(IMU_TYPE, raw)[0] if raw else np.zeros(0, np.int64)
    gaps = int(np.count_nonzero(np.diff(t_ns) != 1_000_000))
    wall_s = (arrival[-1] - arrival[0]) if len(arrival) > 1 else float('nan')
    sim_s = (t_ns[-1] - t_ns[0]) * 1e-9 if t_ns.size > 1 else float('nan')
    cpu0 = cpu0 or (0.0, 0.0)
    return {
        'rtf': rtf, 'n_out': int(t_ns.size), 'n_in': n_in, 'gaps': gaps,
        'lossless': n_in > 0 and t_ns.size == n_in and gaps == 0,
        'sensor_cpu': (cpu1[0] - cpu0[0]) / sim_s, 'sim_cpu': (cpu1[1] - cpu0[1]) / sim_s,
        'achieved': sim_s / wall_s,
    }


def series(label, baseline_script=None):
    """Run ``RTFS[label]`` until the first lossy run; return the highest lossless factor."""
    import numpy as np

    best, cpu = 0.0, []
    for rtf in RTFS[label]:
        t0 = time.monotonic()
        r = run_once(rtf, baseline_script)
        print(f'  {label:8s} rtf {rtf:4.1f} (achieved {r["achieved"]:5.2f}): '
              f'{r["n_out"]:6d} / {r["n_in"]:6d} msgs, {r["gaps"]:4d} gaps, '
              f'{"lossless" if r["lossless"] else "LOSSY   "}  CPU core-s per sim-s: '
              f'vehicle_sensor_node {r["sensor_cpu"]:.3f}, bridge_sim_node '
              f'{r["sim_cpu"]:.3f}  ({time.monotonic() - t0:.0f} s)', flush=True)
        cpu.append(r['sensor_cpu'])
        if not r['lossless']:
            break
        best = rtf
    return best, float(np.median(cpu))


def publishing_cost(rtf=2.0):
    """
    Print bridge_sim_node's CPU per simulated second publishing per sample and in batches.

    The same passage at the same factor, once with ``publish_period_s`` 0.001 (every 1 kHz
    sample at its own millisecond, the default) and once with 0.01 (batches of 10, the
    former default); the ratio is the price of the even pace.
    """
    cost = {}
    for period in (0.001, 0.01):
        r = run_once(rtf, sim_params={'publish_period_s': period})
        cost[period] = r['sim_cpu']
        print(f'  publish_period_s {period:5.3f} at rtf {rtf:g} (achieved '
              f'{r["achieved"]:5.2f}): bridge_sim_node {r["sim_cpu"]:.3f} core-s per sim-s, '
              f'vehicle_sensor_node {r["sensor_cpu"]:.3f}, '
              f'{"lossless" if r["lossless"] else "LOSSY"}', flush=True)
    print(f'bridge_sim_node CPU, per-sample / batches of 10: '
          f'{cost[0.001] / cost[0.01]:.2f} x')


def main():
    """Run both series and print the highest lossless factors and their ratio."""
    print(f'{__doc__.splitlines()[0]}')
    publishing_cost()
    with tempfile.TemporaryDirectory(prefix='bench_graph_rate_') as folder:
        script = _baseline_script(folder)
        current, cpu_current = series('current')
        if script is None:
            print(f'  baseline: git show {BASELINE_COMMIT} failed; no ratio')
            print(f'highest lossless real_time_factor: current {current:g}')
            return 0
        from driveby_bringup.local_graph import GraphError
        try:
            baseline, cpu_baseline = series('baseline', script)
        except GraphError as exc:       # the old module no longer imports in this tree
            print(f'  baseline ({BASELINE_COMMIT}) does not run here: '
                  f'{str(exc).splitlines()[-1]}; no ratio')
            print(f'highest lossless real_time_factor: current {current:g}')
            return 0
    ratio = current / baseline if baseline else float('inf')
    print(f'highest lossless real_time_factor tried: current {current:g} (of at most '
          f'{RTFS["current"][-1]:g}), baseline ({BASELINE_COMMIT}) {baseline:g}: ratio '
          f'{ratio:.2f}')
    print(f'vehicle_sensor_node CPU per simulated second (median): current {cpu_current:.3f}, '
          f'baseline {cpu_baseline:.3f} core-s: {cpu_baseline / cpu_current:.1f} x less')
    return 0


if __name__ == '__main__':
    sys.exit(main())
