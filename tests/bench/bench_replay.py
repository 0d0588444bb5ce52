"""
Benchmark of ``replay`` on a 15,000-sample drive: bag open -> decode -> estimate -> table.

Goal: >= 100,000 Imu messages per second on one core (decode plus estimate). Printed beside
it: the same decode done the naive way (rosbags ``Reader`` and ``deserialize_cdr`` per
message) and the ratio. Run with ``make bench`` or
``ros2_ws/run.sh python tests/bench/bench_replay.py``.
"""
import io
from pathlib import Path
import sys
import tempfile
import time

import numpy as np

N_IMU = 15_000
GOAL_MSG_S = 100_000.0
REPEATS = 5


def make_drive(path):
    """Simulate the paper's bridge crossed at 4 m/s with 15 m approach and exit (15 s, 1 kHz)."""
    from bridge_sim import simulate_cli
    from bridge_sim.scenario import load_scenario
    scenario = load_scenario('paper_2ms', speed_m_s=4.0, approach_m=15.0, exit_m=14.996)
    sensor = simulate_cli.load_sensor(None)
    drive = simulate_cli.simulate_drive(scenario, sensor)
    simulate_cli.write_drive(path, drive, scenario.to_yaml(), sensor, truth=False)
    return drive.imu_t_ns.size


def naive_decode(path):
    """Decode Imu and Odometry the naive way: one ``deserialize_cdr`` call per message."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    t, f, ot, ox, ov = [], [], [], [], []
    with Reader(path) as reader:
        conns = [c for c in reader.connections if c.topic in ('/vehicle/imu', '/vehicle/odom')]
        for conn, _, data in reader.messages(connections=conns):
            msg = store.deserialize_cdr(data, conn.msgtype)
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
            if conn.topic == '/vehicle/imu':
                t.append(stamp)
                f.append(msg.linear_acceleration.z)
            else:
                ot.append(stamp)
                ox.append(msg.pose.pose.position.x)
                ov.append(msg.twist.twist.linear.x)
    return np.array(t), np.array(f), np.array(ot), np.array(ox), np.array(ov)


def _best(fn, repeats=REPEATS):
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def _one_core():
    """Pin this process to one CPU (Linux); return (description, CPUs to restore)."""
    import os
    try:
        before = os.sched_getaffinity(0)
        cpu = min(before)
        os.sched_setaffinity(0, {cpu})
        return f'pinned to CPU {cpu}', before
    except (AttributeError, OSError):
        return 'not pinned', None


def main():
    """Run the benchmark on one core; return 0 (figures are printed, no pass/fail)."""
    import os
    pinned, before = _one_core()
    try:
        return _run(pinned)
    finally:
        if before is not None:
            os.sched_setaffinity(0, before)


def _run(pinned):
    from modeshape_estimator import replay_cli
    from driveby_common import drive_bag as db
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'bench_drive'
        n_made = make_drive(path)
        assert n_made == N_IMU, n_made
        size_mb = sum(p.stat().st_size for p in path.iterdir()) / 1e6
        db.read_drive(path)                       # warm caches (typestore, imports)
        naive_s, naive = _best(lambda: naive_decode(path))
        fast_s, rec = _best(lambda: db.read_drive(path))
        assert np.array_equal(naive[1], rec.imu_z) and np.array_equal(naive[3], rec.odom_x_m)

        def run_replay():
            out = io.StringIO()
            code = replay_cli.main([str(path)], stdout=out)
            if code != 0:
                raise RuntimeError(f'replay exited {code}: {out.getvalue()}')
            return out.getvalue()

        run_replay()
        replay_s, table = _best(run_replay)
    n = rec.imu_t_ns.size
    print(f'drive: {n} Imu + {rec.odom_t_ns.size} Odometry messages, {size_mb:.2f} MB MCAP; '
          f'best of {REPEATS}, one process {pinned}')
    print(f'decode naive (rosbags deserialize_cdr per message): {naive_s * 1e3:8.1f} ms '
          f'{n / naive_s:10.0f} Imu msg/s')
    print(f'decode read_drive (vectorised):                     {fast_s * 1e3:8.1f} ms '
          f'{n / fast_s:10.0f} Imu msg/s   x{naive_s / fast_s:.1f} vs naive')
    print(f'replay (open, decode, estimate, table):             {replay_s * 1e3:8.1f} ms '
          f'{n / replay_s:10.0f} Imu msg/s   goal {GOAL_MSG_S:.0f}: '
          f'{"met" if n / replay_s >= GOAL_MSG_S else "NOT met"}')
    estimate_s = replay_s - fast_s
    naive_replay_s = naive_s + estimate_s
    print(f'estimate part (replay - decode):                    {estimate_s * 1e3:8.1f} ms')
    print(f'replay with the naive decode (naive + estimate):    {naive_replay_s * 1e3:8.1f} ms '
          f'{n / naive_replay_s:10.0f} Imu msg/s   replay is x{naive_replay_s / replay_s:.1f} '
          'faster')
    print('table printed by replay:')
    print(table.rstrip())
    return 0


if __name__ == '__main__':
    sys.exit(main())
