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


def make_drive(path, n=N_IMU, seed=0):
    """Write a paper-like drive: 30 m bridge at 2 m/s, 1 kHz Imu, 100 Hz odometry."""
    from vehicle_sensor import drive_bag as db
    rng = np.random.default_rng(seed)
    fs_hz, speed_m_s, length_m = 1000.0, 2.0, 30.0
    t_s = np.arange(n) / fs_hz
    x_m = speed_m_s * t_s - (n / fs_hz * speed_m_s - length_m) / 2.0
    # a decaying bridge mode at 3.9 Hz, the vehicle at 2.1 Hz, and sensor noise
    f = (9.81 + 2.3e-3 * np.sin(np.pi * np.clip(x_m / length_m, 0, 1))
         * np.sin(2 * np.pi * 3.9 * t_s) + 1e-2 * np.sin(2 * np.pi * 2.1 * t_s)
         + rng.normal(0.0, 2.4e-4, n))
    t_ns = 10**9 + np.round(t_s * 1e9).astype(np.int64)
    scenario = None
    try:
        import yaml
        from bridge_sim.scenario import load_scenario
        scenario = yaml.safe_dump(load_scenario('paper').to_dict(), sort_keys=False)
    except Exception as exc:  # noqa: B902 - the benchmark still runs without a scenario
        print(f'(no scenario in the bench drive: {exc})')
    with db.DriveBagWriter(path) as bag:
        bag.write_imu(t_ns, f)
        bag.write_odometry(t_ns[::10], x_m[::10], np.full(n // 10, speed_m_s))
        if scenario:
            bag.write_scenario(scenario)
    return length_m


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


def main():
    """Run the benchmark; return 0 (figures are printed, no pass/fail on timings)."""
    from modeshape_estimator import replay_cli
    from vehicle_sensor import drive_bag as db
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'bench_drive'
        make_drive(path)
        size_mb = sum(p.stat().st_size for p in path.iterdir()) / 1e6
        db.read_drive(path)                       # warm caches (typestore, imports)
        naive_s, naive = _best(lambda: naive_decode(path))
        fast_s, rec = _best(lambda: db.read_drive(path))
        assert np.array_equal(naive[1], rec.imu_z) and np.array_equal(naive[3], rec.odom_x_m)

        def run_replay():
            out = io.StringIO()
            code = replay_cli.main([str(path), '--bridge-length', '30'], stdout=out)
            if code != 0:
                raise RuntimeError(f'replay exited {code}: {out.getvalue()}')
            return out.getvalue()

        run_replay()
        replay_s, table = _best(run_replay)
    n = rec.imu_t_ns.size
    print(f'drive: {n} Imu + {rec.odom_t_ns.size} Odometry messages, {size_mb:.2f} MB MCAP')
    print(f'decode naive (rosbags deserialize_cdr per message): {naive_s * 1e3:8.1f} ms '
          f'{n / naive_s:10.0f} Imu msg/s')
    print(f'decode read_drive (vectorised):                     {fast_s * 1e3:8.1f} ms '
          f'{n / fast_s:10.0f} Imu msg/s   x{naive_s / fast_s:.1f} vs naive')
    print(f'replay (open, decode, estimate, table):             {replay_s * 1e3:8.1f} ms '
          f'{n / replay_s:10.0f} Imu msg/s   goal {GOAL_MSG_S:.0f}: '
          f'{"met" if n / replay_s >= GOAL_MSG_S else "NOT met"}')
    print(f'estimate part (replay - decode):                    '
          f'{(replay_s - fast_s) * 1e3:8.1f} ms')
    print('table printed by replay:')
    print(table.rstrip())
    return 0


if __name__ == '__main__':
    sys.exit(main())
