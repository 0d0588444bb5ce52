"""
bridge_sim_node: the simulated bridge crossing, published paced over ROS 2.

Each pass of a scenario is computed up front with :func:`bridge_sim.simulation.simulate`
and then published at ``real_time_factor`` times real time:

- ``/bridge_sim/imu`` (``sensor_msgs/Imu``, frame ``vehicle_imu``): ideal specific force
  at the sensor (vertical acceleration of the first sprung mass plus gravity), one message
  per simulation step;
- ``/bridge_sim/odom`` (``nav_msgs/Odometry``, frame ``bridge``): true chainage of the
  first axle and speed, at ``odom_rate_hz`` (every k-th step);
- ``/clock`` (``rosgraph_msgs/Clock``): the simulation time, at ``clock_rate_hz``.

Stamps are simulation time (``start_time_s`` + time within the drive; passes follow each
other without overlap). This node is the clock source, so it never uses sim time itself.

Pacing and QoS: publishers are RELIABLE, KEEP_LAST ``qos_depth`` (default 10000: 10 s of
the paper's 1 kHz stream; a RELIABLE writer drops what a reader has not acknowledged once
its history is full, so the depth is how far a subscriber may lag); subscribers should use
the same QoS (:func:`drive_qos`) with a depth of a few seconds of data. The node publishes in
batches every ``publish_period_s`` of wall time, never more than ``min(qos_depth / 4, 500)``
messages per batch; if it falls behind it slows down (it logs that once) instead of
bursting.

Lossless rate: on the paper's case (1 kHz steps) one simulated second is 1000 Imu + 100
Odometry + 100 Clock messages, so ``real_time_factor`` 5 is about 6000 msg/s
(:data:`MAX_LOSSLESS_MSG_S`), what the Python chain behind it takes with margin on a 2-core
machine: measured (``tests/bench/bench_graph_rate.py`` and the whole drive graph with the
estimator), the paper passage arrives complete at the estimator up to factor 7, where this
node (about 8 % of a core per simulated second) starts to fall behind; vehicle_sensor_node
(batched, EventsExecutor) needs about 5 % of a core per simulated second, the one-call-per-
message node before it 40 % (lossless only up to 2-3). Other load on the machine lowers the
limit, so the tests run at 1.0 and the demo at 1.5. Higher factors are accepted up to
:data:`MAX_RTF`, with a warning; a subscriber that falls behind by more than its queue depth
loses samples (the estimator reports them as gaps).
"""
from __future__ import annotations

from dataclasses import dataclass
import sys
import time

from nav_msgs.msg import Odometry
import numpy as np
from rclpy.clock import Clock as RosClock, ClockType
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from bridge_sim.errors import BridgeSimError, ConfigError
from bridge_sim.scenario import load_scenario
from bridge_sim.simulation import simulate
from driveby_common.errors import DrivebyError
from driveby_ros.convert import clock_msg, imu_msg, odom_msg
from driveby_ros.runtime import run_node
from driveby_common.config import check_fields, param
from driveby_ros.params import declare_config, watch_config
from driveby_ros.qos import drive_qos

NODE_NAME = 'bridge_sim_node'
MAX_LOSSLESS_MSG_S = 6000.0
"""Total message rate (all three topics) that Python subscribers here take without loss."""
MAX_RTF = 50.0
"""Largest accepted ``real_time_factor``."""
MAX_BATCH = 500
"""Most messages of a topic published in one batch (a catch-up after a stall)."""


@dataclass(frozen=True)
class BridgeSimNodeConfig:
    """Parameters of ``bridge_sim_node`` (YAML: ``config/bridge_sim.yaml``)."""

    scenario: str = param('paper_2ms', 'Scenario name (see bridge_sim.scenario.list_scenarios) or '
                          'path of a scenario YAML file', read_only=True)
    speed_m_s: float = param(0.0, 'Test vehicle speed override in m/s; 0 = the scenario\'s',
                             lo=0.0, hi=100.0, read_only=True)
    roughness: str = param('', 'Road roughness override: none or ISO 8608 class A-H; empty = '
                           'the scenario\'s', choices=('', 'none', 'A', 'B', 'C', 'D', 'E',
                                                       'F', 'G', 'H'), read_only=True)
    traffic: str = param('', 'Accompanying traffic override: none, paper (Table 2); empty = '
                         'the scenario\'s', choices=('', 'none', 'paper'), read_only=True)
    seed: int = param(-1, 'Seed of the roughness and traffic draws; -1 = the scenario\'s',
                      lo=-1, hi=2 ** 31 - 1, read_only=True)
    passes: int = param(1, 'Number of crossings to publish, each with approach and exit',
                        lo=1, hi=100_000, read_only=True)
    redraw_per_pass: bool = param(False, 'New roughness / traffic draws for every pass; '
                                  'otherwise every pass repeats the first',
                                  read_only=True)
    real_time_factor: float = param(1.0, 'Simulated seconds per wall-clock second (4.0 = four '
                                    'times faster than real time)', lo=0.01, hi=MAX_RTF)
    odom_rate_hz: float = param(100.0, 'Rate of /bridge_sim/odom in Hz (rounded to a whole '
                                'number of simulation steps)', lo=0.1, hi=1.0e6,
                                read_only=True)
    clock_rate_hz: float = param(100.0, 'Rate of /clock in simulated Hz', lo=1.0, hi=1.0e6,
                                 read_only=True)
    start_time_s: float = param(1.0, 'Simulation time of the first sample in s (sim time 0 '
                                'means "no clock yet" to ROS tools)', lo=0.0, hi=1.0e9,
                                read_only=True)
    publish_period_s: float = param(0.01, 'Wall-clock period of the publishing batches in s',
                                    lo=0.001, hi=1.0, read_only=True)
    qos_depth: int = param(10000, 'History depth of the RELIABLE, KEEP_LAST publishers (how '
                           'far a subscriber may lag without loss); at most a quarter of it, '
                           'and at most 500, is published per batch', lo=8, hi=1_000_000,
                           read_only=True)
    wait_for_subscribers: int = param(0, 'Before publishing, wait until /bridge_sim/imu and '
                                      '/bridge_sim/odom each have this many subscribers (0 = '
                                      'start at once)', lo=0, hi=1000, read_only=True)
    wait_timeout_s: float = param(30.0, 'Longest wait for subscribers in s; then the node '
                                  'starts anyway with a warning', lo=0.0, hi=3600.0,
                                  read_only=True)
    settle_s: float = param(0.5, 'Pause after the subscribers matched, so that they match '
                            'this node too, in s', lo=0.0, hi=60.0, read_only=True)
    progress_period_s: float = param(2.0, 'Wall-clock period of the progress log line in s',
                                     lo=0.1, hi=3600.0)
    imu_frame_id: str = param('vehicle_imu', 'frame_id of /bridge_sim/imu', read_only=True)
    odom_frame_id: str = param('bridge', 'frame_id of /bridge_sim/odom', read_only=True)
    child_frame_id: str = param('vehicle', 'child_frame_id of /bridge_sim/odom',
                                read_only=True)

    def __post_init__(self):
        check_fields(self, ConfigError)


def scenario_overrides(config: BridgeSimNodeConfig) -> dict:
    """Return the keyword overrides of :func:`bridge_sim.scenario.load_scenario`."""
    overrides = {}
    if config.speed_m_s > 0.0:
        overrides['speed_m_s'] = config.speed_m_s
    if config.roughness:
        overrides['roughness'] = config.roughness
    if config.traffic:
        overrides['traffic'] = config.traffic == 'paper'
    if config.seed >= 0:
        overrides['seed'] = config.seed
    if config.redraw_per_pass:
        overrides['redraw_per_pass'] = True
    return overrides


def load_node_scenario(config: BridgeSimNodeConfig):
    """Return the scenario the node runs (name or file plus the parameter overrides)."""
    return load_scenario(config.scenario, **scenario_overrides(config))


@dataclass(frozen=True)
class PassStream:
    """The samples of one pass, ready to publish (plain numpy, no messages)."""

    t_ns: np.ndarray
    """Stamps of every simulation step, int64 ns (sim time)."""
    specific_force_m_s2: np.ndarray
    """Ideal vertical specific force at the sensor (gravity included)."""
    chainage_m: np.ndarray
    """Chainage of the test vehicle's first axle (0 at the entry support)."""
    speed_m_s: np.ndarray
    odom_every: int
    """Odometry is published for steps ``0, odom_every, 2 * odom_every, ...``."""
    clock_every: int
    length_m: float
    """Bridge length (for progress)."""

    @property
    def end_ns(self) -> int:
        """Stamp of the last sample."""
        return int(self.t_ns[-1])


def pass_stream(result, *, t0_ns: int, odom_rate_hz: float, clock_rate_hz: float,
                length_m: float) -> PassStream:
    """
    Turn a :class:`~bridge_sim.simulation.SimulationResult` into a :class:`PassStream`.

    ``t0_ns`` is the sim-time stamp given to ``result.time_s == 0``.
    """
    time_s = np.asarray(result.time_s, dtype=np.float64)
    if time_s.ndim != 1 or time_s.size < 2:
        msg = f'simulation result has {time_s.size} steps; need at least 2'
        raise BridgeSimError(msg)
    dt_s = float(np.median(np.diff(time_s)))
    t_ns = t0_ns + np.round(time_s * 1e9).astype(np.int64)
    force = np.asarray(result.specific_force_m_s2, dtype=np.float64)
    chain = np.asarray(result.chainage_m, dtype=np.float64)[:, 0]
    speed = np.broadcast_to(np.asarray(result.speed_m_s, dtype=np.float64), time_s.shape)
    odom_every = max(1, int(round(1.0 / (odom_rate_hz * dt_s))))
    clock_every = max(1, int(round(1.0 / (clock_rate_hz * dt_s))))
    return PassStream(t_ns=t_ns, specific_force_m_s2=force,
                      chainage_m=chain, speed_m_s=np.array(speed), odom_every=odom_every,
                      clock_every=clock_every, length_m=float(length_m))


def messages_per_sim_second(stream: PassStream) -> float:
    """Total messages (Imu + Odometry + Clock) published per simulated second."""
    dt_s = float(np.median(np.diff(stream.t_ns))) * 1e-9
    return (1.0 + 1.0 / stream.odom_every + 1.0 / stream.clock_every) / dt_s


class Pacer:
    """
    Decide how many samples are due at each wall-clock tick (no ROS, testable).

    Sim time advances ``rtf`` times as fast as the wall clock from an anchor; at most
    ``max_batch`` samples are released per tick. When the cap bites, the anchor moves so that
    the stream slows down instead of bursting later.
    """

    def __init__(self, t_ns: np.ndarray, rtf: float, max_batch: int):
        self.t_ns = t_ns
        self.rtf = float(rtf)
        self.max_batch = int(max_batch)
        self.next_index = 0
        self.behind = False
        self._anchor_wall = None
        self._anchor_sim_ns = None

    def set_rtf(self, rtf: float, now_s: float) -> None:
        """Change the factor from now on (re-anchors, no jump)."""
        if self._anchor_wall is not None:
            self._reanchor(now_s)
        self.rtf = float(rtf)

    def _reanchor(self, now_s: float) -> None:
        self._anchor_wall = now_s
        idx = min(self.next_index, self.t_ns.size - 1)
        self._anchor_sim_ns = int(self.t_ns[idx]) - (
            int(self.t_ns[idx] - self.t_ns[idx - 1]) if idx > 0 else 0)

    def due(self, now_s: float) -> slice:
        """Return the slice of samples to publish at wall time ``now_s`` (may be empty)."""
        if self._anchor_wall is None:
            self._anchor_wall = now_s
            self._anchor_sim_ns = int(self.t_ns[0])
        target_ns = self._anchor_sim_ns + int((now_s - self._anchor_wall) * self.rtf * 1e9)
        stop = int(np.searchsorted(self.t_ns, target_ns, side='right'))
        start = self.next_index
        if stop - start > self.max_batch:
            stop = start + self.max_batch
            self.behind = True
            self.next_index = stop
            self._reanchor(now_s)
        else:
            self.next_index = max(stop, start)
        return slice(start, self.next_index)

    @property
    def done(self) -> bool:
        """Return True once every sample was released."""
        return self.next_index >= self.t_ns.size


class BridgeSimNode(Node):
    """
    Publish the passes of a scenario paced on the wall clock.

    Construct (parameters are declared and checked, the scenario is loaded), then call
    :meth:`start` with the QoS profile chosen by the caller and spin; ``done`` turns True
    once the last pass was published and acknowledged. Keyword arguments go to
    ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).
    """

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.config = declare_config(self, BridgeSimNodeConfig, error_cls=ConfigError)
        if self.get_parameter('use_sim_time').value:
            msg = ('use_sim_time=true is not allowed for bridge_sim_node: it is the /clock '
                   'source and stamps with simulation time itself')
            raise ConfigError(msg)
        self.done = False
        self.scenario = load_node_scenario(self.config)
        self._result = None
        self._warned_behind = False
        self._stream = None
        self._pacer = None
        self._pass_index = 0
        self._t0_ns = int(round(self.config.start_time_s * 1e9))
        self._state = 'idle'
        self._wait_started = None
        self._settle_until = None
        self._last_progress = None
        self._published = 0
        watch_config(self, BridgeSimNodeConfig, self._on_config, error_cls=ConfigError)

    # --- set-up ---

    def start(self, qos: QoSProfile) -> None:
        """Compute the first pass, create the publishers and start the publishing timer."""
        cfg = self.config
        self._imu_pub = self.create_publisher(Imu, '/bridge_sim/imu', qos)
        self._odom_pub = self.create_publisher(Odometry, '/bridge_sim/odom', qos)
        self._clock_pub = self.create_publisher(Clock, '/clock', qos)
        self._max_batch = max(1, min(qos.depth // 4, MAX_BATCH))
        self._prepare_pass(0)
        rate = messages_per_sim_second(self._stream) * cfg.real_time_factor
        self.get_logger().info(
            f'scenario {cfg.scenario!r}: {cfg.passes} pass(es) of '
            f'{(self._stream.end_ns - int(self._stream.t_ns[0])) * 1e-9:.2f} s sim time, '
            f'bridge {self._stream.length_m:g} m, real_time_factor {cfg.real_time_factor:g} '
            f'({rate:.0f} msg/s)')
        self._check_rate(cfg.real_time_factor)
        self._wait_started = time.monotonic()
        self._state = 'waiting' if cfg.wait_for_subscribers > 0 else 'publishing'
        self._timer = self.create_timer(cfg.publish_period_s, self._tick,
                                        clock=RosClock(clock_type=ClockType.STEADY_TIME))

    def _prepare_pass(self, index: int) -> None:
        if index == 0 or self.config.redraw_per_pass or self._result is None:
            t_start = time.monotonic()
            self._result = simulate(self.scenario, pass_index=index)
            self.get_logger().info(
                f'pass {index + 1}/{self.config.passes}: simulated in '
                f'{time.monotonic() - t_start:.1f} s')
        length_m = float(self.scenario.bridge.length_m)
        self._stream = pass_stream(self._result, t0_ns=self._t0_ns,
                                   odom_rate_hz=self.config.odom_rate_hz,
                                   clock_rate_hz=self.config.clock_rate_hz,
                                   length_m=length_m)
        dt_ns = int(np.median(np.diff(self._stream.t_ns)))
        self._t0_ns = self._stream.end_ns + dt_ns
        self._pass_index = index
        self._pacer = Pacer(self._stream.t_ns, self.config.real_time_factor, self._max_batch)

    def _check_rate(self, rtf: float) -> None:
        rate = messages_per_sim_second(self._stream) * rtf
        if rate > MAX_LOSSLESS_MSG_S:
            self.get_logger().warning(
                f'real_time_factor {rtf:g} gives {rate:.0f} msg/s, more than the '
                f'{MAX_LOSSLESS_MSG_S:.0f} msg/s Python subscribers take without loss; '
                f'lossless up to real_time_factor '
                f'{MAX_LOSSLESS_MSG_S / messages_per_sim_second(self._stream):.2g}')

    def _on_config(self, config: BridgeSimNodeConfig) -> None:
        old, self.config = self.config, config
        if config.real_time_factor != old.real_time_factor:
            if self._pacer is not None:
                self._pacer.set_rtf(config.real_time_factor, time.monotonic())
            self.get_logger().info(f'real_time_factor set to {config.real_time_factor:g}')
            if self._stream is not None:
                self._check_rate(config.real_time_factor)

    # --- publishing ---

    def _tick(self) -> None:
        now = time.monotonic()
        if self._state == 'waiting':
            self._wait(now)
            return
        if self._state != 'publishing':
            return
        cfg = self.config
        batch = self._pacer.due(now)
        self._publish(batch)
        if self._pacer.behind:
            self._pacer.behind = False
            if not self._warned_behind:
                self._warned_behind = True
                self.get_logger().warning(
                    f'cannot keep real_time_factor {cfg.real_time_factor:g}: more than '
                    f'{self._max_batch} messages due per batch; slowing down')
        if self._last_progress is None or now - self._last_progress >= cfg.progress_period_s:
            self._last_progress = now
            self._log_progress()
        if self._pacer.done:
            self._end_pass()

    def _wait(self, now: float) -> None:
        cfg = self.config
        # the writers' own count: a subscriber is matched once this node's writer has
        # matched its reader (what it sees of the graph can be ahead of that)
        count = min(self._imu_pub.get_subscription_count(),
                    self._odom_pub.get_subscription_count())
        if self._settle_until is None:
            if count >= cfg.wait_for_subscribers:
                self.get_logger().info(f'{count} subscriber(s) on /bridge_sim/imu and '
                                       '/bridge_sim/odom; starting')
                self._settle_until = now + cfg.settle_s
            elif now - self._wait_started > cfg.wait_timeout_s:
                self.get_logger().warning(
                    f'only {count} of {cfg.wait_for_subscribers} subscriber(s) on '
                    f'/bridge_sim/imu and /bridge_sim/odom after {cfg.wait_timeout_s:g} s; '
                    'starting anyway')
                self._settle_until = now
        if self._settle_until is not None and now >= self._settle_until:
            self._state = 'publishing'
            self._pacer = Pacer(self._stream.t_ns, cfg.real_time_factor, self._max_batch)

    def _publish(self, batch: slice) -> None:
        s = self._stream
        cfg = self.config
        for i in range(batch.start, batch.stop):
            t_ns = int(s.t_ns[i])
            if i % s.clock_every == 0:
                self._clock_pub.publish(clock_msg(t_ns))
            self._imu_pub.publish(imu_msg(t_ns, float(s.specific_force_m_s2[i]),
                                          cfg.imu_frame_id))
            if i % s.odom_every == 0:
                self._odom_pub.publish(odom_msg(t_ns, float(s.chainage_m[i]),
                                                float(s.speed_m_s[i]), cfg.odom_frame_id,
                                                cfg.child_frame_id))
        self._published += batch.stop - batch.start

    def _log_progress(self) -> None:
        s = self._stream
        i = max(self._pacer.next_index - 1, 0)
        x = float(s.chainage_m[i])
        pct = 100.0 * min(max(x / s.length_m, 0.0), 1.0)
        where = ('approach' if x < 0.0 else 'exit' if x > s.length_m else 'on bridge')
        self.get_logger().info(
            f'pass {self._pass_index + 1}/{self.config.passes}: chainage {x:7.2f} m of '
            f'{s.length_m:g} m ({pct:3.0f} %, {where}), sim time '
            f'{s.t_ns[i] * 1e-9:.2f} s')

    def _end_pass(self) -> None:
        s = self._stream
        if (s.t_ns.size - 1) % s.clock_every:      # the end of each pass is on /clock too
            self._clock_pub.publish(clock_msg(s.end_ns))
        self._log_progress()
        if self._pass_index + 1 < self.config.passes:
            self._prepare_pass(self._pass_index + 1)
            return
        self._state = 'finished'
        for pub in (self._imu_pub, self._odom_pub, self._clock_pub):
            pub.wait_for_all_acked(Duration(seconds=5.0))
        self.get_logger().info(
            f'done: {self.config.passes} pass(es), {self._published} Imu messages published')
        self.done = True


def main(args=None) -> int:
    """Run ``bridge_sim_node``; return 0 (done or Ctrl-C), 1 (failure) or 2 (bad config)."""
    return run_node(NODE_NAME, BridgeSimNode, lambda node: drive_qos(node.config.qos_depth),
                    executor_factory=SingleThreadedExecutor, args=args,
                    errors=((ConfigError, 2, 'invalid configuration: '),
                            (DrivebyError, 1, 'simulation failed: ')))


if __name__ == '__main__':
    sys.exit(main())
