"""``play``: paced publishing of a recorded drive (schedule with a fake clock; DDS end to end)."""
import os
from pathlib import Path
import subprocess
import sys
import time

import numpy as np
import pytest
from driveby_common import drive_bag as db

ROOT = Path(__file__).resolve().parents[1]
PLAY = ROOT / 'ros2_ws/install/modeshape_estimator/lib/modeshape_estimator/play'


class FakeTime:
    """Stands in for ``time`` in play_cli: sleeping advances the clock exactly."""

    def __init__(self):
        self.now = 100.0
        self.stall_at = {}

    def monotonic(self):
        return self.now

    def sleep(self, s):
        assert s >= 0
        self.now += s


class Recorder:
    def __init__(self, clock, stall_after=None, stall_s=0.0):
        self.clock = clock
        self.sent = []
        self.clocks = []
        self.stall_after = stall_after
        self.stall_s = stall_s

    def publish_raw(self, topic, data):
        self.sent.append((self.clock.now, topic, data))
        if self.stall_after is not None and len(self.sent) == self.stall_after:
            self.clock.now += self.stall_s      # the process was descheduled

    def publish_clock(self, t_ns):
        self.clocks.append((self.clock.now, t_ns))

    def wait_for_acks(self, timeout_s):
        return True


class SlowSubscriber(Recorder):
    """Acknowledges each batch ``ack_s`` seconds after the wait starts."""

    def __init__(self, clock, ack_s):
        super().__init__(clock)
        self.ack_s = ack_s
        self.waits = []          # messages published since the previous wait, at each wait

    def publish_raw(self, topic, data):
        super().publish_raw(topic, data)
        self.unacked = getattr(self, 'unacked', 0) + 1

    def wait_for_acks(self, timeout_s):
        self.waits.append(self.unacked)
        self.unacked = 0
        self.clock.now += self.ack_s
        return True


def _messages(n=400, rate_hz=1000):
    t_ns = 5 * 10**9 + np.arange(n, dtype=np.int64) * (10**9 // rate_hz)
    return [('/vehicle/imu', int(t), b'%d' % i) for i, t in enumerate(t_ns)], t_ns


def test_schedule_follows_bag_time_divided_by_rate(monkeypatch):
    from modeshape_estimator import play_cli
    fake = FakeTime()
    monkeypatch.setattr(play_cli, 'time', fake)
    msgs, t_ns = _messages()
    node = Recorder(fake)
    done = play_cli.play(node, iter(msgs), rate=4.0, clock_hz=100.0)
    assert done.count == len(msgs) and done.shifts == 0
    wall = np.array([s[0] for s in node.sent])
    np.testing.assert_allclose(wall - wall[0], (t_ns - t_ns[0]) * 1e-9 / 4.0, atol=1e-12)
    assert [s[2] for s in node.sent] == [m[2] for m in msgs]
    clock_wall = np.array([c[0] for c in node.clocks])
    clock_t = np.array([c[1] for c in node.clocks])
    np.testing.assert_array_equal(np.diff(clock_t), 10**7)     # every 10 ms of bag time
    assert clock_t[0] == t_ns[0] and clock_t[-1] <= t_ns[-1] < clock_t[-1] + 10**7
    np.testing.assert_allclose(clock_wall - wall[0], (clock_t - t_ns[0]) * 1e-9 / 4.0,
                               atol=1e-12)


def test_no_burst_after_a_stall(monkeypatch):
    """A long stall shifts the schedule; a short one is caught up within --max-lag."""
    from modeshape_estimator import play_cli
    nominal = 1e-3
    for stall_s, bunched in ((0.3, 0), (0.02, 20)):
        fake = FakeTime()
        monkeypatch.setattr(play_cli, 'time', fake)
        msgs, t_ns = _messages()
        node = Recorder(fake, stall_after=100, stall_s=stall_s)
        play_cli.play(node, iter(msgs), rate=1.0, clock_hz=0.0, max_lag_s=0.05)
        gaps = np.diff([s[0] for s in node.sent])
        late = gaps > 2 * nominal
        assert late.sum() == 1 and gaps[late][0] == pytest.approx(stall_s)
        # messages sent back to back (catching up): none after a long stall, at most
        # max_lag / period after a short one
        assert np.sum(gaps < 0.5 * nominal) == pytest.approx(bunched, abs=1)
        assert np.sum(gaps < 0.5 * nominal) <= 0.05 / nominal


def test_catch_up_burst_is_capped(monkeypatch):
    """After a stall that --max-lag would let it catch up, at most max_burst go at once."""
    from modeshape_estimator import play_cli
    fake = FakeTime()
    monkeypatch.setattr(play_cli, 'time', fake)
    msgs, _ = _messages(n=1000)
    node = Recorder(fake, stall_after=100, stall_s=0.3)
    done = play_cli.play(node, iter(msgs), rate=1.0, clock_hz=0.0, max_lag_s=10.0,
                         max_burst=50)
    assert done.count == 1000 and done.shifts == 1
    gaps = np.diff([s[0] for s in node.sent])
    assert np.sum(gaps == 0) == 50            # 50 caught up back to back, then paced again
    assert np.sum(gaps > 2e-3) == 1 and np.allclose(gaps[101 + 50:], 1e-3)


def test_acknowledgements_pace_the_player_and_it_warns_once(monkeypatch):
    """A subscriber slower than the schedule slows the player down; nothing runs ahead."""
    from modeshape_estimator import play_cli
    fake = FakeTime()
    monkeypatch.setattr(play_cli, 'time', fake)
    msgs, _ = _messages(n=1000)                   # 1 ms apart
    node = SlowSubscriber(fake, ack_s=0.2)
    slow = []
    done = play_cli.play(node, iter(msgs), rate=1.0, clock_hz=0.0, ack_every=100,
                         on_slow=slow.append)
    assert done.count == 1000 and done.slowed
    assert node.waits == [100] * 10              # never more than one batch unacknowledged
    # first batch: 99 gaps of 1 ms paced, then the 0.2 s wait: 100 messages in 0.299 s
    assert slow == [pytest.approx(100 / (0.099 + 0.2))]
    wall = np.array([s[0] for s in node.sent])
    # each of the 9 waits inside the drive turns one 1 ms gap into 0.2 s
    assert wall[-1] - wall[0] == pytest.approx(0.999 + 9 * (0.2 - 0.001))
    fast = SlowSubscriber(FakeTime(), ack_s=0.01)       # within --max-lag: no warning
    monkeypatch.setattr(play_cli, 'time', fast.clock)
    slow.clear()
    done = play_cli.play(fast, iter(msgs), rate=1.0, clock_hz=0.0, ack_every=100,
                         on_slow=slow.append)
    assert not done.slowed and slow == []


class FakeGraph:
    """``unsubscribed()`` answers from a timeline of (wall time, subscribed topics)."""

    def __init__(self, clock, timeline, topics=('/a', '/b', '/c')):
        self.clock, self.timeline, self.topic_names = clock, timeline, list(topics)

    def unsubscribed(self):
        have = set()
        for t, topics in self.timeline:
            if self.clock.now >= t:
                have = set(topics)
        return [t for t in self.topic_names if t not in have]


def test_wait_for_subscribers_until_all_or_settled_or_timeout(monkeypatch):
    from modeshape_estimator import play_cli
    for timeline, waited, lonely in (
            ([(0.5, ['/a']), (0.7, ['/a', '/b', '/c'])], 0.7, []),   # all: at once
            ([(0.5, ['/a']), (0.8, ['/a', '/b'])], 0.8 + 1.0, ['/c']),  # settled 1 s
            ([], 10.0, ['/a', '/b', '/c'])):                            # none: timeout
        fake = FakeTime()
        monkeypatch.setattr(play_cli, 'time', fake)
        start = fake.now
        graph = FakeGraph(fake, [(start + t, topics) for t, topics in timeline])
        assert play_cli.wait_for_subscribers(graph, 10.0, settle_s=1.0) == lonely
        assert fake.now - start == pytest.approx(waited, abs=0.041)    # 2 polls of 20 ms


@pytest.mark.dds
def test_play_publishes_every_message_byte_for_byte(tmp_path):
    if not PLAY.exists():
        pytest.fail(f'{PLAY} is not built; run make build')
    import rclpy
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String

    n = 2000
    rng = np.random.default_rng(5)
    t_ns = 10**9 + np.arange(n, dtype=np.int64) * 10**6
    f = 9.81 + rng.normal(0, 0.01, n)
    path = tmp_path / 'drive'
    with db.DriveBagWriter(path) as bag:
        bag.write_imu(t_ns, f)
        bag.write_imu(t_ns[::2], -f[::2], topic='/vehicle/rear/imu')    # a second vehicle IMU
        bag.write_odometry(t_ns[::20], np.linspace(-1, 5, n // 20), np.full(n // 20, 2.0))
        bag.write_scenario('name: test\n')
    imu_bytes = db.encode_imu(t_ns, f)

    rear_bytes = db.encode_imu(t_ns[::2], -f[::2])

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('play_test_listener', context=ctx)
    got = {'imu': [], 'rear': [], 'odom': [], 'clock': [], 'scenario': []}
    # KEEP_ALL: the listener queues what it has not handled yet instead of dropping the oldest,
    # so on a busy machine the only way to lose a message is the player's (not acknowledged)
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_ALL)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(Imu, '/vehicle/imu', got['imu'].append, reliable, raw=True)
    node.create_subscription(Imu, '/vehicle/rear/imu', got['rear'].append, reliable, raw=True)
    node.create_subscription(Odometry, '/vehicle/odom', got['odom'].append, reliable,
                             raw=True)
    node.create_subscription(Clock, '/clock', got['clock'].append, reliable)
    node.create_subscription(String, '/bridge_sim/scenario', got['scenario'].append, latched)
    executor = rclpy.executors.SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    env = dict(os.environ)
    proc = subprocess.Popen([sys.executable, str(PLAY), str(path), '--rate', '4',
                             '--wait-for-subscribers', '30', '--linger', '1'],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (len(got['imu']) < n or len(got['rear']) < n // 2
                                               or proc.poll() is None):
            executor.spin_once(timeout_sec=0.05)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err.decode()
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    assert got['imu'] == imu_bytes, 'every Imu message arrives, in order, unchanged'
    assert got['rear'] == rear_bytes, 'every topic of the bag is played'
    assert len(got['odom']) == n // 20
    assert [m.data for m in got['scenario']] == ['name: test\n']
    clock = np.array([c.clock.sec * 10**9 + c.clock.nanosec for c in got['clock']])
    assert clock.size > 0 and np.all(np.diff(clock) > 0)
    assert clock[0] == t_ns[0] and clock[-1] <= t_ns[-1]
    # the last line reports the rate achieved: never ahead of the schedule --rate asks for
    last = err.decode().strip().splitlines()[-1]
    assert 'published' in last and '(asked 4)' in last, last
    achieved = float(last.split('achieved rate ')[1].split()[0])
    assert 0.0 < achieved <= 4.0 * 1.01, last


def test_play_rejects_bad_input_with_one_line(tmp_path):
    if not PLAY.exists():
        pytest.fail(f'{PLAY} is not built; run make build')
    for args in ([str(tmp_path / 'missing')], [str(tmp_path), '--rate', '0']):
        proc = subprocess.run([sys.executable, str(PLAY), *args], capture_output=True,
                              text=True, timeout=60)
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('play: error: '), proc.stderr


@pytest.mark.dds
def test_played_bag_feeds_the_live_estimator_like_replay(graph, ros_probe, tmp_path):
    """play -> modeshape_estimator_node (sim time) gives replay's result on the same bag."""
    import json
    from bridge_sim import simulate_cli
    from driveby_bringup.local_graph import config_file
    from bridge_sim.scenario import load_scenario
    from std_msgs.msg import String
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    scenario = load_scenario('paper_8ms')
    sensor = simulate_cli.load_sensor(None)
    bag = simulate_cli.write_drive(tmp_path / 'drive', simulate_cli.simulate_drive(
        scenario, sensor), scenario.to_yaml(), sensor)
    params_file = config_file('driveby_bringup', 'estimator.yaml')
    replay = PLAY.parent / 'replay'       # a fresh process, as the node is
    proc = subprocess.run([sys.executable, str(replay), str(bag), '--reference',
                           'simply_supported', '--config', str(params_file), '--json',
                           str(tmp_path / 'replay.json')], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    offline = json.loads((tmp_path / 'replay.json').read_text())

    out = tmp_path / 'out'
    results = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    ros_probe.node.create_subscription(String, '/modeshape_estimator_node/result',
                                       lambda m: results.append(m.data), latched)
    graph.start('modeshape_estimator', 'modeshape_estimator_node',
                name='modeshape_estimator_node',
                params_files=[params_file],
                params={'max_passages': 1, 'use_sim_time': True, 'output_dir': str(out),
                        'reference': 'simply_supported', 'idle_flush_s': 2.0})
    graph.start('modeshape_estimator', 'play', name='play',
                args=[str(bag), '--rate', '2', '--topics', '/vehicle/imu', '/vehicle/odom',
                      '--quiet'])      # waits for the estimator by default
    ros_probe.spin_until(lambda: results, 90.0, 'a result of the played drive', graph=graph,
                         alive=['modeshape_estimator_node'])
    live = json.loads(results[-1])
    assert graph.wait('play', timeout_s=30) == 0
    # the node recorded the messages as it received them: each arrived, unchanged
    got = db.read_drive(out / 'passage_000' / 'input_bag')
    src = db.read_drive(bag)
    window = (src.imu_t_ns >= got.imu_t_ns[0]) & (src.imu_t_ns <= got.imu_t_ns[-1])
    np.testing.assert_array_equal(got.imu_t_ns, src.imu_t_ns[window])
    np.testing.assert_array_equal(got.imu_f, src.imu_f[window])
    window = (src.odom_t_ns >= got.odom_t_ns[0]) & (src.odom_t_ns <= got.odom_t_ns[-1])
    np.testing.assert_array_equal(got.odom_t_ns, src.odom_t_ns[window])
    np.testing.assert_array_equal(got.odom_x_m, src.odom_x_m[window])
    # every sample arrived: the live passage is the replayed one
    for key in ('samples', 'sample_rate_hz', 'start_stamp_ns', 'end_stamp_ns', 'gaps',
                'margin_before_s', 'margin_after_s', 'resampled', 'duplicates'):
        assert live['passage'][key] == offline['passage'][key], (key, live['passage'],
                                                                 offline['passage'])
    assert [m['mode'] for m in live['modes']] == [m['mode'] for m in offline['modes']]
    for a, b in zip(live['modes'], offline['modes']):
        assert a['frequency_hz'] == pytest.approx(b['frequency_hz'], rel=1e-9)
        np.testing.assert_allclose(a['shape'], b['shape'], atol=1e-9)
